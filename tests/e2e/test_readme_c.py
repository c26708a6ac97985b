"""The README's C lines, run literally (parsed from README.md), build a binary that runs and
prints a result.

They run in bash from a scratch folder that links the checkout's Makefile, sources and
``build/`` (``make lib`` is up to date: ``make test`` builds it first), with ``HOME`` in a
temporary folder, so ``make install PREFIX=$HOME/.local`` installs there.  Nothing sets
``LD_LIBRARY_PATH``: the binary finds the shared library by the rpath pkg-config gave it.
"""

import os
import re
import subprocess

import numpy as np

from tests import ROOT
from tests.c_build import build_lock

#: What the scratch folder links from the checkout (all make install and the C lines read).
LINKED = ("Makefile", "pyproject.toml", "generated", "examples", "build")


def readme_c_lines():
    """The lines of README.md's shell block from ``make install`` to the first ``cc`` line."""
    blocks = re.findall(r"```sh\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    block = next(b for b in blocks if "pkg-config" in b)
    lines = block.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("make install"))
    end = next(i for i, ln in enumerate(lines) if ln.startswith("cc "))
    return lines[start : end + 1]


def test_readme_c_lines_build_a_binary_that_runs(tmp_path, robot):
    lines = readme_c_lines()
    assert any("pkg-config --cflags --libs deltactl_model" in ln for ln in lines), lines
    work, home = tmp_path / "work", tmp_path / "home"
    work.mkdir()
    home.mkdir()
    (ROOT / "build").mkdir(exist_ok=True)
    for name in LINKED:
        (work / name).symlink_to(ROOT / name)
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("LD_LIBRARY_PATH", "PKG_CONFIG_PATH", "MAKEFLAGS")
    }
    env["HOME"] = str(home)
    with build_lock():  # the lines run make in the linked build/, shared by other test processes
        proc = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", "\n".join(lines)],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 0, f"{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    assert (
        home / ".local" / "lib" / "libdeltactl_model.so"
    ).exists()  # installed under the temporary HOME
    out = {}  # the program's lines ("name v1 v2 ..."), after make's
    for line in proc.stdout.splitlines():
        name, *vals = line.split() or [""]
        if name in ("theta", "dtheta", "x", "M", "g", "ddtheta"):
            out.setdefault(name, []).append([float(v) for v in vals])
    assert set(out) == {"theta", "dtheta", "x", "M", "g", "ddtheta"}, proc.stdout
    # the printed result is the model's: fk of the printed theta, and the mass matrix there
    theta = np.array(out["theta"][0])
    assert np.allclose(out["x"][0], [0, 0, 0.7], atol=1e-12)
    assert np.allclose(out["M"], robot.mass_matrix(theta), rtol=1e-12)
