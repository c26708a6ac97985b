"""The limits that keep the code livable: modules of at most 400 lines, functions of at most
60 lines of code (a numpydoc docstring does not count), and nothing that points outside the
repository."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = sorted([*ROOT.glob("deltactl/**/*.py"), *ROOT.glob("derive/**/*.py")])
MODULE_LINES, FUNCTION_LINES = 400, 60


def _code_lines(node):
    body = node.body
    first = body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        start = body[1].lineno if len(body) > 1 else first.end_lineno
    else:
        start = first.lineno
    return node.end_lineno - start + 1


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_and_function_sizes(path):
    text = path.read_text()
    assert len(text.splitlines()) <= MODULE_LINES, f"{path.name}: over {MODULE_LINES} lines"
    long = [f"{n.name} ({_code_lines(n)} lines)" for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and _code_lines(n) > FUNCTION_LINES]
    assert not long, f"{path.name}: functions over {FUNCTION_LINES} lines of code: {', '.join(long)}"


def test_nothing_points_outside_the_repository():
    files = [*SOURCES, *ROOT.glob("bench/*.py"), *ROOT.glob("tools/*.py"), *ROOT.glob("examples/*"),
             ROOT / "Makefile", ROOT / "pyproject.toml"]
    offenders = [str(p.relative_to(ROOT)) for p in files if p.is_file() and "shared/" in p.read_text(errors="replace")]
    assert not offenders


def test_new_code_stays_under_100_columns():
    """ruff's E501 at 100 columns (pyproject.toml), over every file not yet wrapped."""
    import shutil
    import subprocess
    import sys

    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.fail("ruff is not installed (it is a test dependency: pip install -e '.[test]')")
    proc = subprocess.run([ruff, "check", "--select", "E501", "--quiet", "deltactl", "derive", "tests",
                           "bench", "tools"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout[-3000:]
