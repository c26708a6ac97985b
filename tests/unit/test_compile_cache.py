"""The compile cache (deltactl/model/compile_cache.py, tools/cached_cc.py): a hit copies what a
compile of the same key stored, byte for byte, without running the compiler; anything the
output depends on changes the key; a damaged entry is compiled again; it can be turned off.

The compiler is a shell script that logs each compile and "compiles" by concatenating its
inputs and flags, so a compile takes milliseconds and every call is counted."""

import hashlib
import os
import subprocess
import sys
import threading

import pytest

from deltactl.model import compile_cache
from tests import ROOT

FAKE_CC = """#!/bin/sh
[ "$1" = --version ] && {{ echo "fake-cc {version}"; exit 0; }}
echo compile >> '{log}'
sleep {sleep}
out= prev= flags=
for a in "$@"; do
  if [ "$prev" = -o ]; then out=$a
  elif [ -f "$a" ]; then :
  elif [ "$a" != -o ]; then flags="$flags $a"; fi
  prev=$a
done
case " $flags " in *" -DFAIL "*) echo "error: asked to fail" >&2; exit 1;; esac
case " $flags " in *" -DWARN "*) echo "warning: asked to warn" >&2;; esac
{{ echo "flags:$flags"; for a in "$@"; do [ -f "$a" ] && [ "$a" != "$out" ] && cat "$a"; done; }} \\
  > "$out"
case " $flags " in *" -fstack-usage "*) echo "stack of $flags" > "${{out%.*}}.su";; esac
exit 0
"""


@pytest.fixture
def env(tmp_path, monkeypatch):
    """A cache folder of its own, the cache on, no warning given yet: the cache's folder."""
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("DELTACTL_COMPILE_CACHE", raising=False)
    monkeypatch.setattr(compile_cache, "_warned", [])
    return tmp_path / "cache" / "objects"


@pytest.fixture
def fake_cc(tmp_path):
    """``fake_cc(version="1", sleep=0) -> (cc, calls)``: the logging compiler, its compiles."""
    log = tmp_path / "cc.log"

    def make(version="1", sleep=0, name="fake-cc"):
        cc = tmp_path / name
        cc.write_text(FAKE_CC.format(version=version, log=log, sleep=sleep))
        cc.chmod(0o755)
        return str(cc), lambda: len(log.read_text().splitlines()) if log.exists() else 0

    return make


@pytest.fixture
def src(tmp_path):
    (tmp_path / "inc").mkdir()
    (tmp_path / "inc" / "unit.h").write_text("#define N 3\n")
    c = tmp_path / "unit.c"
    c.write_text('#include "inc/unit.h"\nint f(void) { return N; }\n')
    return c


def compile_to(cc, src, out, *flags):
    proc = compile_cache.run([cc, "-O2", *flags, "-c", str(src), "-o", str(out)])
    assert proc.returncode == 0, proc.stderr
    return out.read_bytes()


def test_a_hit_copies_the_stored_output_without_running_the_compiler(env, fake_cc, src, tmp_path):
    cc, calls = fake_cc()
    first = compile_to(cc, src, tmp_path / "a.o")
    assert calls() == 1 and b"int f(void)" in first
    again = compile_to(cc, src, tmp_path / "elsewhere.o")  # another output path: the same key
    assert calls() == 1 and again == first
    copy = tmp_path / "clone" / "unit.c"  # another checkout: the same bytes at another path
    copy.parent.mkdir()
    (copy.parent / "inc").mkdir()
    (copy.parent / "inc" / "unit.h").write_text("#define N 3\n")
    copy.write_bytes(src.read_bytes())
    assert compile_to(cc, copy, tmp_path / "b.o") == first and calls() == 1
    entries = sorted(p.name for p in env.iterdir())
    assert len(entries) == 2 and entries[0].endswith(".out"), entries  # the object and its digest


@pytest.mark.parametrize("change",
                         ["source", "header", "flag", "compiler version", "compiler file"])
def test_what_the_output_depends_on_changes_the_key(env, fake_cc, src, tmp_path, change):
    cc, calls = fake_cc()
    compile_to(cc, src, tmp_path / "a.o")
    flags = ()
    if change == "source":
        src.write_text(src.read_text().replace("N;", "N + 1;"))
    elif change == "header":
        (tmp_path / "inc" / "unit.h").write_text("#define N 4\n")
    elif change == "flag":
        flags = ("-DEXTRA",)
    elif change == "compiler version":
        cc, calls = fake_cc(version="2")
    else:  # a rebuilt compiler with the same version string: its size and mtime differ
        cc, calls = fake_cc(sleep="0.0")
    compile_to(cc, src, tmp_path / "b.o", *flags)
    assert calls() == 2


def test_a_damaged_entry_is_compiled_again_and_replaced(env, fake_cc, src, tmp_path):
    cc, calls = fake_cc()
    good = compile_to(cc, src, tmp_path / "a.o")
    (entry,) = env.glob("*.out")
    entry.write_bytes(good[:5] + b"X" + good[6:])  # one byte flipped: its digest no longer matches
    assert compile_to(cc, src, tmp_path / "b.o") == good and calls() == 2
    assert entry.read_bytes() == good and compile_cache.verified(entry)
    (env / (entry.name + ".sha256")).unlink()  # no digest: not used either
    assert compile_to(cc, src, tmp_path / "c.o") == good and calls() == 3


def test_a_failed_compile_stores_nothing(env, fake_cc, src, tmp_path):
    cc, calls = fake_cc()
    proc = compile_cache.run([cc, "-DFAIL", "-c", str(src), "-o", str(tmp_path / "a.o")])
    assert proc.returncode == 1 and "asked to fail" in proc.stderr
    assert not env.exists()


def test_the_make_helper_copies_the_stack_usage_file_and_replays_warnings(env, fake_cc, src,
                                                                          tmp_path):
    cc, calls = fake_cc()
    outs = []
    for d in ("one", "two"):
        (tmp_path / d).mkdir()
        cmd = [cc, "-DWARN", "-fstack-usage", "-c", str(src), "-o", str(tmp_path / d / "u.o")]
        proc = _helper(cmd)
        assert proc.returncode == 0 and proc.stderr == "warning: asked to warn\n", proc.stderr
        outs.append([(tmp_path / d / f).read_bytes() for f in ("u.o", "u.su")])
    assert calls() == 1 and outs[0] == outs[1]


def _helper(cmd, **kwargs):
    return subprocess.run([sys.executable, "-S", str(ROOT / "tools" / "cached_cc.py"), *cmd],
                          capture_output=True, text=True, **kwargs)


def test_two_processes_storing_one_key_at_once_both_succeed(env, fake_cc, src, tmp_path):
    cc, calls = fake_cc(sleep="0.3")  # long enough for both to miss, then store together
    procs = [subprocess.Popen([sys.executable, "-S", str(ROOT / "tools" / "cached_cc.py"), cc,
                               "-c", str(src), "-o", str(tmp_path / f"{i}.o")],
                              stderr=subprocess.PIPE, text=True) for i in range(2)]
    for p in procs:
        assert p.wait(timeout=30) == 0, p.stderr.read()
    assert calls() == 2 and (tmp_path / "0.o").read_bytes() == (tmp_path / "1.o").read_bytes()
    (entry,) = env.glob("*.out")
    assert compile_cache.verified(entry)
    assert not [p for p in env.iterdir() if p.name.startswith(".")]  # no temporary file left
    # and many threads storing the same entry: every store succeeds, the entry stays whole
    plan = compile_cache.prepare([cc, "-c", str(src), "-o", str(tmp_path / "0.o")])
    errors = []

    def store():
        try:
            for _ in range(20):
                plan.store()
        except Exception as exc:  # noqa: BLE001 - collected, asserted below
            errors.append(exc)

    threads = [threading.Thread(target=store) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and compile_cache.verified(entry) and not compile_cache._warned


def test_off_compiles_every_time(env, fake_cc, src, tmp_path, monkeypatch):
    monkeypatch.setenv("DELTACTL_COMPILE_CACHE", "off")
    cc, calls = fake_cc()
    assert compile_to(cc, src, tmp_path / "a.o") == compile_to(cc, src, tmp_path / "b.o")
    assert calls() == 2 and not env.exists()
    assert _helper([cc, "-c", str(src), "-o", str(tmp_path / "c.o")]).returncode == 0
    assert calls() == 3 and not env.exists()


def test_a_new_cache_folder_is_cold(env, fake_cc, src, tmp_path, monkeypatch):
    cc, calls = fake_cc()
    compile_to(cc, src, tmp_path / "a.o")
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(tmp_path / "new"))
    compile_to(cc, src, tmp_path / "b.o")
    assert calls() == 2 and list((tmp_path / "new" / "objects").glob("*.out"))


def test_an_unwritable_cache_is_one_warning_and_the_compile_goes_on(env, fake_cc, src, tmp_path,
                                                                    monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("DELTACTL_COMPILE_CACHE", str(blocker / "objects"))  # under a file
    cc, calls = fake_cc()
    for out in ("a.o", "b.o"):
        proc = _helper([cc, "-c", str(src), "-o", str(tmp_path / out)])
        assert proc.returncode == 0 and (tmp_path / out).is_file()
        lines = proc.stderr.splitlines()
        assert len(lines) == 1 and "compile cache" in lines[0], lines
        assert "compiling without it" in lines[0]
    assert calls() == 2


def test_the_loader_and_the_lockstep_build_take_another_checkouts_compiles(env, fake_cc, src,
                                                                           tmp_path, monkeypatch):
    """build_library's units and link, and a lockstep loop, with the cache folders of two
    checkouts' runs (DELTACTL_CACHE_DIR) sharing one compile cache."""
    from deltactl.model.build import build_library
    from deltactl.simulation.lockstep import _build

    cc, calls = fake_cc()
    monkeypatch.setenv("CC", cc)
    monkeypatch.setenv("DELTACTL_COMPILE_CACHE", str(tmp_path / "shared"))
    built = []
    for run in ("first", "second"):
        monkeypatch.setenv("DELTACTL_CACHE_DIR", str(tmp_path / run))
        lib = build_library([src], "unit", announce=False)
        loop = _build(src, 0, 4, ["-O3"])
        built.append((lib.read_bytes(), loop.read_bytes()))
        assert lib.parent == loop.parent == tmp_path / run
        assert hashlib.sha256(lib.read_bytes()).hexdigest() == (
            lib.with_name(lib.name + ".sha256").read_text().strip())
    assert calls() == 3 and built[0] == built[1]  # the unit, the link, the loop: once each
    assert not os.path.exists(tmp_path / "second" / "objects")
