"""deltactl's tests: ``unit/``, ``model/``, ``validation/``, ``e2e/``; ``reference/`` holds the
independent numpy implementations the validation tests compare with."""

from pathlib import Path

#: The checkout's root folder.
ROOT = Path(__file__).resolve().parent.parent


def seed_cache(cache, library):
    """Copy the verified builds beside ``library.path`` (unit objects, libraries, digests) into ``cache``.

    The cache is keyed by hashes, so a copy of generated/ then loads with no compile; a
    unit that differs from the checkout's is the only one the loader compiles.
    """
    import shutil

    cache.mkdir(parents=True, exist_ok=True)
    for f in library.path.parent.iterdir():
        if f.suffix in (".o", ".so", ".sha256"):
            shutil.copy(f, cache / f.name)
    return cache
