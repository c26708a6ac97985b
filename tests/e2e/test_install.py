"""A non-editable install works outside the checkout: generated/ is packaged as deltactl/generated."""

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests import ROOT, seed_cache

#: Local state of a checkout that is not part of the source tree.
_NOT_SOURCE = shutil.ignore_patterns(".git", ".venv", "build", "*.egg-info", "results", "__pycache__",
                                     ".pytest_cache", ".ruff_cache", ".hypothesis", "*.so", "*.o")

SCRIPT = """
import json, sys
from pathlib import Path
import deltactl
from deltactl import Delta
robot = Delta()
gen = Path(deltactl.__file__).parent / "generated"
print(json.dumps({
    "file": deltactl.__file__,
    "library": str(robot.library.path),
    "generated": sorted(p.name for p in gen.iterdir()),
    "manifest_hash": robot.library.manifest["source_hash"],
    "ik": robot.ik([0.0, 0.0, 0.7]).tolist(),
    "fk": robot.fk([0.0, 0.0, 0.0]).tolist(),
    "derive_importable": __import__("importlib.util").util.find_spec("derive") is not None,
}))
"""


def _pip_install(src, target):
    """``pip install --no-deps --target``; no build isolation, unless the env lacks the build backend."""
    base = [sys.executable, "-m", "pip", "install", "--no-deps", "--quiet", "--target", str(target), str(src)]
    tries = [base[:4] + ["--no-build-isolation"] + base[4:], base]
    logs = []
    for cmd in tries:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        if proc.returncode == 0:
            return cmd
        logs.append(f"$ {' '.join(cmd)}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        shutil.rmtree(target, ignore_errors=True)
    pytest.fail("pip install failed:\n" + "\n".join(logs))


@pytest.fixture(scope="module")
def installed(tmp_path_factory, robot):
    """(target dir, cache dir, work dir) of a fresh non-editable install.

    The source is a copy of the checkout (pip builds in the source tree and
    would leave build/ and *.egg-info there).  A tmp cache holds the session's
    compiled library under the installed C file's key, so the run builds nothing
    and the user's cache is untouched.
    """
    tmp = tmp_path_factory.mktemp("install")
    src, target, cache, work = tmp / "src", tmp / "target", tmp / "cache", tmp / "work"
    shutil.copytree(ROOT, src, ignore=_NOT_SOURCE)
    _pip_install(src, target)
    cache.mkdir()
    work.mkdir()
    seed_cache(cache, robot.library)  # keyed by the units' hashes: the installed copy's are the checkout's
    return target, cache, work


def _run(installed, code):
    target, cache, work = installed
    env = {k: v for k, v in os.environ.items() if not k.startswith("DELTACTL_") and k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(target), DELTACTL_CACHE_DIR=str(cache))
    return subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True,
                          text=True, timeout=300)


def test_installed_package_contains_generated_model(installed):
    target, _, _ = installed
    gen = target / "deltactl" / "generated"
    names = [p.name for p in (ROOT / "generated").iterdir() if p.is_file()]
    assert "deltactl_model_robot.c" in names and "deltactl_model.h" in names
    for name in names:
        assert (gen / name).is_file(), f"{name} not packaged in deltactl/generated"
        assert (gen / name).read_bytes() == (ROOT / "generated" / name).read_bytes()
    assert not (target / "derive").exists(), "derive/ is a build-time tool and must not be installed"
    assert not (target / "generated").exists()
    assert (target / "bin" / "deltactl").is_file(), "console script deltactl not installed"


def test_installed_package_runs_outside_checkout(installed):
    target, cache, work = installed
    proc = _run(installed, SCRIPT)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(target.resolve()), out["file"]
    assert not Path(out["file"]).resolve().is_relative_to(ROOT), "imported the checkout, not the install"
    assert Path(out["library"]).parent == cache
    assert set(out["generated"]) >= {"deltactl_model_robot.c", "deltactl_model.h", "manifest.json"}
    repo_manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    assert out["manifest_hash"] == repo_manifest["source_hash"]
    assert not out["derive_importable"]
    assert max(abs(v - 0.2920712528371989) for v in out["ik"]) < 1e-15  # measured 0
    assert abs(out["fk"][2] - math.sqrt(0.8 ** 2 - (0.266 + 0.3 - 0.04) ** 2)) < 1e-15  # measured 1.1e-16


def test_installed_package_reports_missing_model(installed, tmp_path):
    """The installed loader's error names the missing file (no checkout to fall back on)."""
    target, _, _ = installed
    broken = tmp_path / "broken"
    shutil.copytree(target, broken)
    (broken / "deltactl" / "generated" / "manifest.json").unlink()
    proc = _run((broken, *installed[1:]), "from deltactl import Delta; Delta()")
    assert proc.returncode != 0
    assert "GeneratedCodeError" in proc.stderr and "manifest.json" in proc.stderr
    assert str(broken / "deltactl" / "generated") in proc.stderr
