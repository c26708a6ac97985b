"""``make install PREFIX=...``: a prefix with spaces is one folder, an empty one is refused."""

import subprocess

from tests import ROOT
from tests.c_build import build_lock, install, run


def test_a_prefix_with_spaces_is_one_folder(tmp_path):
    prefix = tmp_path / "my prefix"
    install(prefix)
    assert (prefix / "include" / "deltactl_model.h").is_file()
    assert (prefix / "lib" / "libdeltactl_model.a").is_file()
    assert (prefix / "lib" / "libdeltactl_model.so").is_symlink()
    assert f"prefix={prefix}" in (prefix / "lib" / "pkgconfig" / "deltactl_model.pc").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my prefix"]  # no tmp/my
    assert not (ROOT / "prefix").exists()


def test_a_relative_prefix_with_spaces_is_under_the_checkout(tmp_path):
    rel = f"build/test install {tmp_path.name}"
    try:
        with build_lock():  # make runs in the shared build/
            run(["make", "-s", "install", f"PREFIX={rel}"], cwd=ROOT)
        assert (ROOT / rel / "include" / "deltactl_model.h").is_file()
    finally:
        subprocess.run(["rm", "-rf", str(ROOT / rel)])


def test_an_empty_prefix_is_refused(tmp_path):
    install(tmp_path / "p")  # the library is built
    for prefix in ("", " "):
        proc = subprocess.run(
            ["make", "-s", "install", f"PREFIX={prefix}", f"DESTDIR={tmp_path}/d"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        assert proc.returncode != 0
        assert "PREFIX is empty" in proc.stderr
        assert not (tmp_path / "d").exists()
