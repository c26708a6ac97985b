"""The split build (deltactl/model/build.py): one line announces a compile, only changed units
compile, and the derivative code is built only when something asks for derivatives."""

import json
import os
import re
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from deltactl.model.library import Library
from tests import ROOT, seed_cache

ANNOUNCE = re.compile(
    r"^deltactl: compiling the model \((\d) of (\d) parts in parallel\), about (\d+) s, once, "
    r"into (.+) \(not counted in the times reported\)$"
)


@pytest.fixture
def copy(tmp_path, monkeypatch):
    """A copy of generated/ (no build/model beside it), an empty cache: ``(generated, cache)``."""
    gen, cache = tmp_path / "generated", tmp_path / "cache"
    shutil.copytree(ROOT / "generated", gen)
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(cache))
    monkeypatch.delenv("DELTACTL_GENERATED_DIR", raising=False)
    return gen, cache


def _units(gen, derivatives):
    files = json.loads((gen / "manifest.json").read_text())["files"]
    return [
        f[:-2] for f, e in files.items() if f.endswith(".c") and e["derivatives"] == derivatives
    ]


def _drop(cache, *prefixes):
    for f in list(cache.iterdir()):
        if f.name.startswith(prefixes):
            f.unlink()


def test_only_a_missing_unit_compiles_and_the_build_says_so_in_one_line(
    copy, robot, fake_compiler, tmp_path, monkeypatch, capfd
):
    gen, cache = copy
    seed_cache(cache, robot.library)
    _drop(cache, "deltactl_model_robot-", f"{robot.library.path.name}")
    cc, log = fake_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    lib = Library(generated_dir=gen, verify=False)
    err = capfd.readouterr().err
    assert err.count("\n") == 1, err
    m = ANNOUNCE.match(err.strip())
    assert m and m.group(1, 2) == ("1", str(len(_units(gen, False)))), err
    assert 1 <= int(m.group(3)) <= 60 and m.group(4) == str(cache.resolve())
    assert log.read_text() == "built\nbuilt\n"  # the one unit, then the link
    assert lib.path.parent == cache
    capfd.readouterr()
    Library(generated_dir=gen, verify=False)  # cached now: silent
    assert capfd.readouterr().err == "" and log.read_text() == "built\nbuilt\n"


def test_simulate_and_compare_never_build_the_derivative_code(copy, robot, tmp_path):
    """With CC=false any compile fails: the runs must need only the cached runtime units."""
    gen, cache = copy
    seed_cache(cache, robot.library)
    _drop(cache, *(f"{u}-" for u in _units(gen, True)), "libdeltactl_model_derivatives-")
    env = {k: v for k, v in os.environ.items() if not k.startswith("DELTACTL_")}
    env.update(DELTACTL_CACHE_DIR=str(cache), DELTACTL_GENERATED_DIR=str(gen), CC="false")
    for args in (
        ["simulate", "--controller", "ctc", "--duration", "0.1", "--out", "s"],
        ["compare", "--duration", "0.1", "--out", "c"],
    ):
        proc = subprocess.run(
            [sys.executable, "-m", "deltactl", *args],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        assert "compiling" not in proc.stderr, proc.stderr
    assert not [f for f in cache.iterdir() if "derivatives" in f.name]


def test_model_function_builds_the_derivative_code_on_demand(copy, robot):
    gen, cache = copy
    seed_cache(cache, robot.library)
    _drop(cache, "libdeltactl_model_derivatives-")  # its objects are cached: a link only
    lib = Library(generated_dir=gen)
    assert not list(cache.glob("libdeltactl_model_derivatives-*.so"))  # not at load
    f = lib.model_function("fk")
    built = list(cache.glob("libdeltactl_model_derivatives-*.so"))
    assert len(built) == 1 and lib.derivative_library_path() == built[0]
    # CasADi differentiates through the derivative code (central differences agree to 1e-8)
    p, th = robot.params.as_vector(), np.array([0.3, 0.5, 0.2])
    x = ca.MX.sym("x", 3)
    J = np.asarray(ca.Function("J", [x], [ca.jacobian(f(x, p), x)])(th))
    step = 1e-6
    fd = np.column_stack(
        [
            (
                np.asarray(lib["fk"](th + step * e, p)) - np.asarray(lib["fk"](th - step * e, p))
            ).ravel()
            / (2 * step)
            for e in np.eye(3)
        ]
    )
    assert np.max(np.abs(J - fd)) < 1e-8
