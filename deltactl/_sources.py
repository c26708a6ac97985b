"""Hash of the derive sources, shared by ``derive`` (writes it) and the runtime (checks it)."""

import hashlib
from pathlib import Path

__all__ = ["source_hash"]


def source_hash(derive_dir):
    """SHA-256 over every ``*.py`` under ``derive_dir``: relative path and bytes, in sorted order."""
    derive_dir = Path(derive_dir)
    h = hashlib.sha256()
    for f in sorted(derive_dir.rglob("*.py")):
        h.update(f.relative_to(derive_dir).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()
