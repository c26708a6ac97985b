"""Files and folders written whole or not at all, and never anything deltactl did not write.

- :func:`atomic_write`: a file through a temporary name, fsync and a rename.
- :func:`append_lines`: whole lines in one write, then fsync (resumable logs).
- :func:`check_writable`: refuse, before any work, a destination that cannot be written.
- :class:`Layout` and :func:`foreign_entries`: the names a results folder of each kind
  holds, so that ``--force`` replaces only what deltactl wrote.
- :class:`StagedFolder`: build a folder beside its destination; :meth:`StagedFolder.commit`
  swaps it in whole (an atomic exchange where the kernel offers one).
"""

import ctypes
import ctypes.util
import os
import shutil
import tempfile
from pathlib import Path

from deltactl.errors import InvalidInput

__all__ = ["atomic_write", "append_lines", "check_writable", "Layout", "foreign_entries", "StagedFolder",
           "file_mode", "dir_mode"]


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode():
    """Permissions of an ordinary new file under the process's umask."""
    return 0o666 & ~_umask()


def dir_mode():
    """Permissions of an ordinary new folder under the process's umask."""
    return 0o777 & ~_umask()


def atomic_write(path, data):
    """Write ``data`` (str or bytes) to ``path`` through a temporary file, fsync and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def append_lines(path, lines):
    """Append whole lines to ``path`` in one write, then flush and fsync."""
    with open(path, "ab") as f:
        f.write("".join(line + "\n" for line in lines).encode())
        f.flush()
        os.fsync(f.fileno())


def check_writable(dest, what="results"):
    """Refuse a destination folder that is a file, a dangling link, or under an unwritable folder.

    ``dest`` is normalised first (``a/../b`` is ``b``), so nothing is created on the way
    to a path that would then fail.  Returns the normalised path.
    """
    dest = Path(os.path.normpath(os.path.abspath(dest)))
    if dest.is_symlink() and not dest.exists():
        raise InvalidInput(f"cannot write {what} to {dest}: it is a link to {os.readlink(dest)}, "
                           "which does not exist")
    if dest.exists() and not dest.is_dir():
        raise InvalidInput(f"cannot write {what} to {dest}: it is a file, not a folder")
    parent = dest
    while not parent.exists():
        if parent.is_symlink():
            raise InvalidInput(f"cannot write {what} to {dest}: {parent} is a link to a missing folder")
        parent = parent.parent
    if not parent.is_dir():
        raise InvalidInput(f"cannot write {what} to {dest}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InvalidInput(f"cannot write {what} to {dest}: {parent} is not writable")
    return dest


class Layout:
    """The entries a results folder of one kind may hold: files by name, sub-folders by layout.

    Parameters
    ----------
    files : iterable of str
        File names deltactl writes there.
    folders : dict of str to Layout, optional
        Sub-folders deltactl writes, each with its own layout; the name ``"*"`` stands
        for any sub-folder (that holds results of its layout).
    marker : str, optional
        A file whose presence says the folder holds results of this kind.
    """

    def __init__(self, files, folders=None, marker=None):
        self.files = frozenset(files)
        self.folders = dict(folders or {})
        self.marker = marker

    def holds_results(self, folder):
        """Whether ``folder`` holds any entry of this layout."""
        folder = Path(folder)
        if not folder.is_dir():
            return False
        named = self.files | (set(self.folders) - {"*"})
        if any((folder / n).exists() or (folder / n).is_symlink() for n in named):
            return True
        sub = self.folders.get("*")
        return sub is not None and any(c.is_dir() and sub.holds_results(c) for c in folder.iterdir())

    def folder_layout(self, name):
        """The layout of the sub-folder ``name``, or None if deltactl writes no such folder."""
        return self.folders.get(name, self.folders.get("*"))


def foreign_entries(folder, layout):
    """Paths under ``folder`` that ``layout`` does not name (or name as another kind), first ones first."""
    folder = Path(folder)
    out = []
    for entry in sorted(folder.iterdir()):
        name = entry.name
        if name in layout.files and entry.is_file() and not entry.is_symlink():
            continue
        sub = layout.folder_layout(name)
        if sub is not None and entry.is_dir() and not entry.is_symlink():
            out += foreign_entries(entry, sub)
            continue
        out.append(entry)
    return out


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a, b):
    """Atomically swap two paths (Linux ``renameat2``); False where unavailable."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return rc == 0


class StagedFolder:
    """A folder built under a hidden name beside ``dest`` and swapped in whole by :meth:`commit`.

    Use as a context manager: on leaving without a commit (an error, Ctrl-C) the staged
    folder is removed and ``dest`` is untouched.

    Parameters
    ----------
    dest : path-like
        Final folder.
    layout : Layout
        What deltactl writes there; an existing ``dest`` holding anything else is refused
        (by :meth:`check`, and again at commit).
    """

    def __init__(self, dest, layout):
        self.dest = Path(os.path.normpath(os.path.abspath(dest)))
        self.layout = layout
        self.path = None

    def check(self, force):
        """Refuse an existing ``dest`` with results (unless ``force``) or with foreign entries."""
        check_writable(self.dest)
        if self.layout.holds_results(self.dest):
            if not force:
                from deltactl.errors import ResultsExist

                raise ResultsExist(f"{self.dest} already holds results; choose another --out or pass --force")
            self._refuse_foreign()
        elif self.dest.is_dir():
            self._refuse_foreign()

    def _refuse_foreign(self):
        foreign = foreign_entries(self.dest, self.layout)
        if foreign:
            kind = "folder" if foreign[0].is_dir() else "file"
            raise InvalidInput(f"{self.dest} holds {foreign[0]}, a {kind} deltactl did not write; "
                               "deltactl replaces only its own results: move it or choose another --out")

    def __enter__(self):
        # Staged in the nearest existing ancestor (same file system), so a failed run creates nothing.
        base = self.dest.parent
        while not base.exists():
            base = base.parent
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.dest.name}.partial-", dir=base))
        self.path.chmod(dir_mode())  # mkdtemp makes it private; results are ordinary folders
        return self

    def __exit__(self, *exc):
        if self.path is not None and self.path.exists():
            shutil.rmtree(self.path, ignore_errors=True)
        return False

    def commit(self):
        """Put the staged folder at ``dest``; the previous results there are removed only now."""
        if not self.dest.exists():
            self.dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(self.path, self.dest)
            return self.dest
        self._refuse_foreign()
        if _exchange(self.path, self.dest):
            shutil.rmtree(self.path)  # now the old results
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{self.dest.name}.old-", dir=self.dest.parent))
            os.replace(self.dest, old / "results")
            os.replace(self.path, self.dest)
            shutil.rmtree(old)
        return self.dest
