"""Loader failure modes: a missing, stale, corrupted, unbuildable or unloadable generated model."""

import hashlib
import json
import re
import shutil

import numpy as np
import pytest

from deltactl import Params
from deltactl.model.build import library_path
from deltactl.model.library import GeneratedCodeError, Library, build_shared_library
from tests import ROOT, seed_cache

NAME = "deltactl_model"
#: The unit holding ``gravity`` (the one the corrupted-constant test edits).
UNIT = f"{NAME}_robot.c"


def _runtime_units(gen):
    man = json.loads((gen / "manifest.json").read_text())
    return [gen / f for f, e in man["files"].items() if f.endswith(".c") and not e["derivatives"]]


def _lib_name(gen):
    """The cache file name the loader uses for the runtime library of ``gen`` (keyed by its units' hashes)."""
    return library_path(_runtime_units(gen), NAME, ".").name


@pytest.fixture
def tree(tmp_path, monkeypatch):
    """A copy of generated/ and derive/ in tmp_path, a fresh manifest hash, an empty tmp cache.

    The manifest's source hash is set to the copied derive/'s, so the copy is
    consistent whatever state the working tree is in.
    """
    from deltactl._sources import source_hash

    gen, der, cache = tmp_path / "generated", tmp_path / "derive", tmp_path / "cache"
    shutil.copytree(ROOT / "generated", gen)
    shutil.copytree(ROOT / "derive", der, ignore=shutil.ignore_patterns("__pycache__"))
    man = json.loads((gen / "manifest.json").read_text())
    man["source_hash"] = source_hash(der)
    (gen / "manifest.json").write_text(json.dumps(man))
    cache.mkdir()
    monkeypatch.setenv("DELTACTL_CACHE_DIR", str(cache))
    monkeypatch.delenv("DELTACTL_GENERATED_DIR", raising=False)
    return gen, der, cache


@pytest.fixture
def prebuilt(tree, robot):
    """``tree`` with the session's compiled library placed in the tmp cache (no compile needed)."""
    gen, der, cache = tree
    seed_cache(cache, robot.library)
    return tree


# -- missing / stale / corrupted ----------------------------------------------------------------


def test_good_copy_loads_and_verifies(prebuilt):
    gen, der, cache = prebuilt
    before = {p.name: p.stat().st_mtime_ns for p in cache.iterdir()}
    lib = Library(generated_dir=gen, derive_dir=der)
    assert lib.path.parent == cache
    assert {p.name: p.stat().st_mtime_ns for p in cache.iterdir()} == before  # the verified build, not rebuilt
    assert all(n in lib for n in lib.manifest["functions"])
    x = np.asarray(lib["ik"]([0.0, 0.0, 0.7], Params.paper().as_vector())).ravel()
    assert np.max(np.abs(x - 0.2920712528371989)) < 1e-15  # measured 0


def test_missing_manifest(tree):
    gen, der, _ = tree
    (gen / "manifest.json").unlink()
    with pytest.raises(GeneratedCodeError, match=r"missing.*manifest\.json.*`make derive`"):
        Library(generated_dir=gen, derive_dir=der)


def test_missing_c_file(tree):
    gen, der, _ = tree
    (gen / UNIT).unlink()
    with pytest.raises(GeneratedCodeError, match=rf"missing.*{UNIT}.*`make derive`"):
        Library(generated_dir=gen, derive_dir=der)


def test_stale_manifest(tree):
    gen, der, _ = tree
    f = der / "model.py"
    f.write_text(f.read_text() + "\n# edited after generation\n")
    with pytest.raises(GeneratedCodeError, match=r"stale.*`make derive`"):
        Library(generated_dir=gen, derive_dir=der)


def test_stale_manifest_found_through_env(tree, monkeypatch):
    """``$DELTACTL_GENERATED_DIR`` with a derive/ beside it: the hash is checked against that derive/."""
    gen, der, _ = tree
    (der / "new_module.py").write_text("X = 1\n")
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(gen))
    with pytest.raises(GeneratedCodeError, match=r"stale.*`make derive`"):
        Library()


def test_missing_manifest_found_through_env(tree, monkeypatch):
    gen, _, _ = tree
    (gen / "manifest.json").unlink()
    monkeypatch.setenv("DELTACTL_GENERATED_DIR", str(gen))
    with pytest.raises(GeneratedCodeError, match=re.escape(str(gen / "manifest.json"))):
        Library()


@pytest.mark.parametrize("text", ["{not json", "[]", '{"library": "deltactl_model"}', ""])
def test_corrupted_manifest(tree, text):
    gen, der, _ = tree
    (gen / "manifest.json").write_text(text)
    with pytest.raises(GeneratedCodeError, match=r"corrupted.*`make derive`"):
        Library(generated_dir=gen, derive_dir=der)


def _edit_manifest(gen, edit):
    man = json.loads((gen / "manifest.json").read_text())
    edit(man)
    (gen / "manifest.json").write_text(json.dumps(man))


def _rehash(gen):
    """Record the edited C file's and header's hashes in the manifest (a consistent but wrong set)."""
    def edit(man):
        for fname in man["files"]:
            man["files"][fname]["sha256"] = hashlib.sha256((gen / fname).read_bytes()).hexdigest()
    _edit_manifest(gen, edit)


def test_manifest_with_other_parameter_order(tree):
    gen, _, _ = tree
    _edit_manifest(gen, lambda m: m["contract"].update(parameters=m["contract"]["parameters"][::-1]))
    with pytest.raises(GeneratedCodeError, match=r"another contract \(the parameters differs.*`make derive`"):
        Library(generated_dir=gen, derive_dir=None)


def test_manifest_with_two_gains_swapped(tree):
    gen, _, _ = tree

    def swap(man):
        g = man["contract"]["gains"]["ctc"]
        g[0], g[3] = g[3], g[0]  # Kp1 <-> Kd1
    _edit_manifest(gen, swap)
    with pytest.raises(GeneratedCodeError, match=r"ctc's gain order \(Kd1, Kp2, Kp3, Kp1, .*`make derive`"):
        Library(generated_dir=gen, derive_dir=None)


def test_manifest_with_other_state_layout(tree):
    gen, _, _ = tree
    _edit_manifest(gen, lambda m: m["contract"]["state"].update(nnsmc=[["theta", 3], ["dtheta", 3]]))
    with pytest.raises(GeneratedCodeError, match=r"nnsmc's closed-loop state layout"):
        Library(generated_dir=gen, derive_dir=None)


def test_hand_edited_c_file_is_refused(tree):
    gen, _, cache = tree
    c_file = gen / UNIT
    text = c_file.read_text()
    c_file.write_text(text.replace("\n}\n", "\n}\n/* edited */\n", 1))
    with pytest.raises(GeneratedCodeError, match=r"deltactl_model_robot\.c does not match the manifest.*`make derive`"):
        Library(generated_dir=gen, derive_dir=None)
    assert not list(cache.iterdir()), "nothing may be built from a refused C file"


def _corrupt_constant(c_file, fname):
    """Change the first numeric constant of ``fname``'s body in the generated C; return (old, new)."""
    text = c_file.read_text()
    impl = re.search(rf"int {fname}\(const casadi_real\*\* arg[^{{]*\{{\s*return (casadi_f\d+)\(", text)
    assert impl, f"cannot find the wrapper of {fname}"
    start = text.index(f"static int {impl.group(1)}(const casadi_real** arg")
    end = text.index("\n}\n", start)
    m = re.search(r"=(-?\d\.\d{16}e[+-]\d\d);", text[start:end])
    assert m, f"no constant in {fname}"
    old = m.group(1)
    new = f"{float(old) * 1.01:.16e}"
    a, b = start + m.start(1), start + m.end(1)
    c_file.write_text(text[:a] + new + text[b:])
    return old, new


def test_corrupted_c_constant_is_caught_by_verification(prebuilt):
    """One constant changed in ``gravity``: its unit compiles (the others are cached), loads, and fails
    its manifest check (the robot unit alone, 6 s of CPU at -O3)."""
    gen, _, cache = prebuilt
    before = set(cache.glob("*.so"))
    units = set(cache.glob(f"{UNIT[:-2]}-*.o"))  # the checkout's (and any older build the cache kept)
    old, new = _corrupt_constant(gen / UNIT, "gravity")
    assert old != new
    _rehash(gen)
    with pytest.raises(GeneratedCodeError, match=r"compiled function gravity disagrees") as exc:
        Library(generated_dir=gen, derive_dir=None)
    assert "make derive" in str(exc.value)
    # It was really built by the system compiler (and only into the tmp cache), with its digest file,
    # and everything else still verifies.
    built = list(set(cache.glob("*.so")) - before)
    assert [p.name for p in built] == [_lib_name(gen)]
    assert len(set(cache.glob(f"{UNIT[:-2]}-*.o")) - units) == 1  # the corrupted unit, compiled
    digest = (cache / (built[0].name + ".sha256")).read_text().strip()
    assert digest == hashlib.sha256(built[0].read_bytes()).hexdigest()
    lib = Library(generated_dir=gen, derive_dir=None, verify=False)
    p = Params.paper().as_vector()
    th = [0.3, 0.5, 0.2]
    assert np.allclose(np.asarray(lib["fk"](th, p)).ravel(),
                       lib.manifest["functions"]["fk"]["check"]["outputs"][0], rtol=1e-12)


def test_c_that_does_not_compile(tree):
    gen, _, cache = tree
    c_file = gen / UNIT
    c_file.write_text("#error this generated file is broken\n" + c_file.read_text())
    _rehash(gen)
    with pytest.raises(GeneratedCodeError, match=r"failed to build .*#error.*`make derive`"):
        Library(generated_dir=gen, derive_dir=None)
    assert not list(cache.iterdir()), "a failed build must leave nothing in the cache"


def test_no_c_compiler(tree, tmp_path, monkeypatch):
    gen, der, cache = tree
    empty = tmp_path / "empty_bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(GeneratedCodeError, match=r"no C compiler"):
        Library(generated_dir=gen, derive_dir=der)
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(GeneratedCodeError, match=r"CC='/nonexistent/cc' was not found"):
        Library(generated_dir=gen, derive_dir=der)
    assert not list(cache.iterdir())


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_damaged_cached_library_is_rebuilt_not_loaded(prebuilt, damage, monkeypatch, fake_compiler, tmp_path):
    """A cached library whose bytes no longer match its recorded digest is rebuilt (loading it could crash).

    The rebuild goes through :func:`fake_compiler`, which logs the one build the loader asks
    for and copies a good library, instead of a 10-20 s compile; a real build by the system
    compiler into the cache is ``test_corrupted_c_constant_is_caught_by_verification``.
    """
    gen, der, cache = prebuilt
    so = cache / _lib_name(gen)
    good = so.read_bytes()
    data = bytearray(good)
    if damage == "truncate":
        data = data[:100_000]
    else:
        for i in range(4096, 4096 + 64):
            data[i] ^= 0xFF
    cc, log = fake_compiler(tmp_path)
    monkeypatch.setenv("CC", str(cc))
    so.write_bytes(bytes(data))
    lib = Library(generated_dir=gen, derive_dir=der)  # rebuilt and verified, no crash
    assert lib.path == so and so.read_bytes() != bytes(data)
    assert hashlib.sha256(so.read_bytes()).hexdigest() == (cache / (so.name + ".sha256")).read_text().strip()
    assert log.read_text() == "built\n" and so.read_bytes() == good


def test_library_that_matches_its_digest_but_does_not_load(tree):
    gen, der, cache = tree
    so = cache / _lib_name(gen)
    junk = b"\x7fELF this is not a shared library" + bytes(range(256))
    so.write_bytes(junk)
    (cache / (so.name + ".sha256")).write_text(hashlib.sha256(junk).hexdigest() + "\n")
    assert build_shared_library(_runtime_units(gen), name=NAME) == so  # the loader takes it as a verified build
    with pytest.raises(GeneratedCodeError, match=r"failed to load") as exc:
        Library(generated_dir=gen, derive_dir=der)
    assert str(so) in str(exc.value)


def test_generated_code_error_is_runtime_error():
    assert issubclass(GeneratedCodeError, RuntimeError)
