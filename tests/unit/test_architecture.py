"""The layout stays true to docs/architecture.md: layers without cycles and without upward imports.

Every import is counted, at module level or inside a function (a lazy import is still a
dependency).  Each package of ``deltactl/`` has a layer; a module may import its own package
and the layers below it, never a layer above, and the studies (identification, planning,
sweep) do not import one another.
"""

import ast
import functools
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "deltactl"

#: The bottom-layer modules: what every layer may use.
BOTTOM = ("_sources", "_version", "contract", "errors", "fileio", "jsonio", "progress", "validation")
#: Layer of each part of deltactl, bottom (0) to top; equal layers may not import each other.
LAYERS = {**dict.fromkeys(BOTTOM, 0), "model": 1, "control": 2, "simulation": 3, "visual": 4,
          "identification": 5, "planning": 5, "sweep": 5, "cli": 6, "__main__": 7, "": 7}


def _module_name(path):
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path, modules):
    """The deltactl modules ``path`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "deltactl" or target.startswith("deltactl."):
                for alias in node.names:
                    sub = f"{target}.{alias.name}"
                    found.add(sub if sub in modules else target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "deltactl")
    found.discard(name)
    return found


def _graph():
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: _imports(p, paths) for m, p in paths.items()}


def _part(module):
    """The layer key of a module: its package under deltactl, or its own name at the top."""
    return module.split(".")[1] if "." in module else ""


GRAPH = _graph()


def test_every_part_has_a_layer():
    assert {_part(m) for m in GRAPH} <= set(LAYERS), sorted({_part(m) for m in GRAPH} - set(LAYERS))


def test_no_upward_import_and_no_study_imports_another():
    bad = []
    for module, targets in GRAPH.items():
        mine = _part(module)
        for target in targets:
            theirs = _part(target)
            if theirs == mine and mine not in BOTTOM:
                continue
            if LAYERS[theirs] > LAYERS[mine] or (LAYERS[theirs] == LAYERS[mine] and mine not in BOTTOM):
                bad.append(f"{module} -> {target}")
    assert not bad, "imports against the layers of docs/architecture.md:\n" + "\n".join(sorted(bad))


def test_no_import_cycles():
    """A depth-first search over every module's imports finds no cycle."""
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(GRAPH.get(m, ())):
            if state.get(t) == "open":
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_the_top_of_the_package_holds_only_packages_and_the_bottom_layer():
    loose = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__", *BOTTOM))
    assert not loose, f"modules at the top of deltactl/ that belong in a package: {loose}"


def test_every_package_states_its_role():
    for init in PACKAGE.glob("*/__init__.py"):
        tree = ast.parse(init.read_text())
        doc = ast.get_docstring(tree)
        assert doc and doc.strip(), f"{init.relative_to(ROOT)} has no docstring stating its role"


def test_docs_architecture_names_every_package_and_module():
    text = (ROOT / "docs" / "architecture.md").read_text()
    for path in PACKAGE.rglob("*.py"):
        if path.name == "__init__.py" and path.parent != PACKAGE:
            assert f"{path.parent.name}/" in text, f"docs/architecture.md does not name {path.parent.name}/"
        elif path.name != "__init__.py":
            assert path.name in text, f"docs/architecture.md does not name {path.relative_to(PACKAGE)}"


@pytest.mark.parametrize("edge", [("deltactl.model.params", "deltactl.simulation.presets"),
                                  ("deltactl.model.mjcf", "deltactl.visual.report")])
def test_the_layer_check_sees_an_upward_import(edge, monkeypatch):
    """An upward edge added to the graph is reported (the check can fail)."""
    module, target = edge
    monkeypatch.setitem(GRAPH, module, GRAPH[module] | {target})
    with pytest.raises(AssertionError, match="against the layers"):
        test_no_upward_import_and_no_study_imports_another()


def test_the_cycle_check_sees_a_cycle(monkeypatch):
    monkeypatch.setitem(GRAPH, "deltactl.errors", GRAPH["deltactl.errors"] | {"deltactl.fileio"})
    with pytest.raises(AssertionError, match="import cycles"):
        test_no_import_cycles()


@functools.lru_cache(maxsize=None)
def _layer_of_file(filename):
    """The layer key of a deltactl source file, or None for any other file."""
    path = os.path.abspath(filename)
    if not path.startswith(str(PACKAGE) + os.sep):
        return None
    rel = Path(path).relative_to(PACKAGE)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem if rel.stem in BOTTOM else ""


def test_simulate_travels_down_the_layers(tmp_path):
    """``deltactl simulate``, profiled call by call: the only calls up the layers are callbacks.

    The command line hands the simulation a results writer (visual/results.py), which the
    simulation calls as each chunk is done; the engines hand the library's cache the function
    that builds a compiled loop.  Any other call from a lower layer into a higher one would be
    a climb back up the layers that the architecture rules out.
    """
    import gc
    import sys

    from deltactl.cli import main

    upward = set()

    def profile(frame, event, arg):
        if event != "call":
            return
        callee = _layer_of_file(frame.f_code.co_filename)
        caller_frame = frame.f_back
        while caller_frame is not None and _layer_of_file(caller_frame.f_code.co_filename) is None:
            caller_frame = caller_frame.f_back
        if callee is None or caller_frame is None:
            return
        caller = _layer_of_file(caller_frame.f_code.co_filename)
        if LAYERS[callee] > LAYERS[caller]:
            upward.add(f"{caller}:{caller_frame.f_code.co_name} -> {callee}:{frame.f_code.co_name}")

    # a generator an earlier test left in a reference cycle (a sweep's batches) would be closed by
    # the collector mid-run, which the profile reports as a call from whatever code is running
    gc.collect()
    sys.setprofile(profile)
    try:
        code = main(["simulate", "--controller", "ctc", "--duration", "0.02", "--out", str(tmp_path / "run")])
    finally:
        sys.setprofile(None)
    assert code == 0
    assert (tmp_path / "run" / "metrics.json").is_file()
    callbacks = {"simulation:run_horizon -> visual:add", "simulation:run_horizon -> visual:finish",
                 "model:get -> simulation:build"}
    assert upward <= callbacks, sorted(upward - callbacks)
    assert "simulation:run_horizon -> visual:add" in upward  # the profile sees the sink
