"""The standalone C example (examples/mass_matrix.c) builds from the generated C with strict C99 flags and agrees
with Python (the consumers of the installed library: test_c_library.py, test_c_controller.py)."""

import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
STRICT = ["-O2", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]


#: Where ``make test`` builds the example before the tests start (examples/Makefile's command).
BUILT = ROOT / "build" / "examples" / "mass_matrix"


@pytest.fixture(scope="module")
def binary():
    """examples/mass_matrix.c built by examples/Makefile (gcc, strict C99) with the robot unit of the
    generated C, into build/examples: ``make test`` builds it first, so here make finds it up to date."""
    assert shutil.which("gcc"), "gcc is needed to build the C example"
    BUILT.parent.mkdir(parents=True, exist_ok=True)
    cmd = ["make", "-s", "-C", str(EXAMPLES), "CC=gcc", f"OUT={BUILT}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"$ {shlex.join(cmd)}\n{proc.stderr}"
    assert proc.stderr == "", proc.stderr  # not even a note
    return BUILT


def _run(binary, *args):
    return subprocess.run([str(binary), *map(str, args)], capture_output=True, text=True, timeout=60)


def _parse(stdout):
    rows = [line.split() for line in stdout.strip().splitlines()]
    assert len(rows) == 3 and all(len(r) == 3 for r in rows), stdout
    return np.array([[float(v) for v in r] for r in rows])


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_default_theta_matches_python(binary, robot):
    proc = _run(binary)
    assert proc.returncode == 0, proc.stderr
    M = _parse(proc.stdout)
    want = robot.mass_matrix([0.3, 0.5, 0.2])
    assert rel_err(M, want) <= 1e-14
    assert np.array_equal(M, M.T)


def test_theta_from_argv_matches_python(binary, robot, rng, reachable):
    for theta in reachable(robot, rng, 5):
        proc = _run(binary, *(repr(float(t)) for t in theta))
        assert proc.returncode == 0, proc.stderr
        assert rel_err(_parse(proc.stdout), robot.mass_matrix(theta)) <= 1e-14


def test_output_depends_on_theta(binary):
    a = _parse(_run(binary, 0.3, 0.5, 0.2).stdout)
    b = _parse(_run(binary, 0.1, 0.5, 0.2).stdout)
    assert rel_err(a, b) > 1e-3


@pytest.mark.parametrize("args", [("a", "0.1", "0.2"), ("0.1", "nan", "0.2"), ("1", "2"),
                                  ("0.1", "0.2", "0.3x")])
def test_bad_arguments(binary, args):
    proc = _run(binary, *args)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "mass_matrix" in proc.stderr, proc.stderr


def test_makefile_builds_with_strict_flags_and_relative_paths():
    proc = subprocess.run(["make", "-n", "-B", "-C", str(EXAMPLES), "--no-print-directory"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if "mass_matrix.c" in ln]
    assert len(lines) == 1, proc.stdout
    argv = shlex.split(lines[0])
    for flag in STRICT + ["-I../generated", "../generated/deltactl_model_robot.c", "-lm"]:
        assert flag in argv, f"{flag} missing from the Makefile's build command: {lines[0]}"
    assert argv[argv.index("-o") + 1] == "mass_matrix"
    makefile = (EXAMPLES / "Makefile").read_text()
    assert str(ROOT) not in makefile and "/work" not in makefile and "/home" not in makefile


def test_example_includes_the_generated_header_and_hardcodes_paper_params(robot):
    src = (EXAMPLES / "mass_matrix.c").read_text()
    assert '#include "deltactl_model.h"' in src or '#include "../generated/deltactl_model.h"' in src
    # The hard-coded parameter vector is the paper's, in the manifest's order.
    block = src[src.index(f"PAPER_PARAMS[{len(robot.params.as_vector())}] = {{"):]
    block = block[:block.index("};")]
    values = [float(line.split(",")[0]) for line in block.splitlines()[1:] if line.strip()]
    assert values == list(robot.params.as_vector())
    for i, name in enumerate(robot.library.manifest["contract"]["parameters"]):
        assert f"p[{i}]" in block and name in block
