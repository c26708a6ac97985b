"""Files and folders written whole or not at all, and never anything deltactl did not write.

- :func:`atomic_write`: a file through a temporary name, fsync and a rename.
- :func:`append_lines`: whole lines in one write, then fsync (resumable logs).
- :func:`check_writable`: refuse, before any work, a destination that cannot be written.
- :func:`replaceable_file`: ``--force`` replaces only a file of the same command.
- :class:`Layout` and :func:`foreign_entries`: the names a results folder of each kind
  holds, so that ``--force`` replaces only what deltactl wrote.
- :func:`writer_lock`: one writer per output folder or file, across processes.
- :class:`StagedFolder`: build a folder beside its destination; :meth:`StagedFolder.commit`
  swaps it in whole (an atomic exchange where the kernel offers one).
"""

import contextlib
import ctypes
import ctypes.util
import fcntl
import os
import shutil
import tempfile
import threading
from pathlib import Path

from deltactl.errors import FolderBusy, InvalidInput

__all__ = ["atomic_write", "append_lines", "check_writable", "Layout", "foreign_entries", "StagedFolder",
           "file_mode", "dir_mode", "writer_lock", "lock_file", "is_lock_file", "replaceable_file",
           "results_of", "RESULT_MARKERS"]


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


def replaceable_file(path, force, written_by, command):
    """Check that the file ``path`` may be written: absent, or ``force`` and ``command``'s.

    ``written_by(first_line)`` says whether a file's first line (str, at most 4 kB) is one
    ``command`` writes.  A link is followed (its target is written; the link stays).
    Returns the path to write.

    Raises
    ------
    InvalidInput
        For an existing file without ``force``, or one ``command`` did not write.
    """
    path = Path(os.path.abspath(path))
    if path.is_symlink() and path.exists():
        path = Path(os.path.realpath(path))
    if not (path.exists() or path.is_symlink()):
        return path
    if not force:
        raise InvalidInput(f"{path} exists; pass --force to replace it")
    try:
        with open(path, "rb") as f:
            first = f.read(4096).decode("utf-8", "replace").split("\n")[0].strip("\r\ufeff")
    except OSError:
        first = None
    if first is None or not written_by(first):
        raise InvalidInput(f"{path} is not a file of `{command}`; --force replaces only those: "
                           "move it or choose another --out")
    return path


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
    command : str, optional
        The command that writes it (``"compare"``): a folder of another command's results
        (:func:`results_of`) is refused by name.
    """

    def __init__(self, files, folders=None, marker=None, command=None):
        self.files = frozenset(files)
        self.folders = dict(folders or {})
        self.marker = marker
        self.command = command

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


#: The file that marks each command's results folder (a compare folder: also runs in sub-folders).
RESULT_MARKERS = {"comparison.json": "compare", "plan.json": "plan", "sweep.json": "sweep",
                  "identified.json": "identify", "metrics.json": "simulate"}


def results_of(folder):
    """The command whose results ``folder`` holds (``"simulate"``, ``"compare"``, ...), or None."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for marker, command in RESULT_MARKERS.items():
        if (folder / marker).is_file():
            return command
    subs = (c for c in folder.iterdir() if c.is_dir() and not c.is_symlink())
    runs = any((c / "metrics.json").is_file() for c in subs)
    return "compare" if runs else None


def foreign_entries(folder, layout):
    """Paths under ``folder`` that ``layout`` does not name (or name as another kind), first ones first."""
    folder = Path(folder)
    out = []
    for entry in sorted(folder.iterdir()):
        name = entry.name
        if is_lock_file(entry) and entry.is_file() and not entry.is_symlink():
            continue  # another writer's lock on an entry here (deltactl animate DIR/ctc)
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

    Use as a context manager: on leaving without a commit (an error, Ctrl-C, SIGTERM in the
    command line) the staged folder is removed and ``dest`` is untouched.  A ``dest`` that
    is a link to a folder is followed: the results replace the target's, the link stays.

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
        if self.dest.is_symlink() and self.dest.is_dir():
            self.dest = Path(os.path.realpath(self.dest))  # into the link's target; the link stays
        self.layout = layout
        self.path = None

    def check(self, force):
        """Refuse an existing ``dest`` with results (unless ``force``) or with foreign entries."""
        check_writable(self.dest)
        other = results_of(self.dest) if self.layout.command else None
        if other not in (None, self.layout.command):
            raise InvalidInput(f"{self.dest} holds the results of `deltactl {other}`; "
                               "choose another --out")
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
        try:
            self.path = Path(tempfile.mkdtemp(prefix=f".{self.dest.name}.partial-", dir=base))
        except OSError as exc:  # named by the destination, not by the staged folder's name
            msg = f"cannot write results to {self.dest}: {exc.strerror or exc}"
            raise InvalidInput(msg) from None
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


# -- one writer per output ----------------------------------------------------------------------

_HELD = {}  # lock file -> [fd, depth]: a process re-enters its own lock (compare --report)
_HELD_GUARD = threading.Lock()


def lock_file(dest):
    """The lock file of the output ``dest``: ``.NAME.lock`` beside it (a link is followed).

    Under a missing folder it is the lock of the first missing one, which covers ``dest``.
    """
    dest = Path(os.path.normpath(os.path.abspath(dest)))
    if os.path.islink(dest) and os.path.exists(dest):
        dest = Path(os.path.realpath(dest))
    while not dest.parent.exists() and dest.parent != dest:
        dest = dest.parent
    return dest.parent / f".{dest.name}.lock"


def _owner(fd):
    """``(pid, command)`` recorded in an open lock file (``(None, None)`` if unreadable)."""
    try:
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace").split("\n")
        return int(text[0]), text[1] or "deltactl"
    except (OSError, ValueError, IndexError):
        return None, None


def _open_locked(path, dest):
    """Open ``path`` and take its exclusive flock; the open fd, or FolderBusy naming the owner."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid, command = _owner(fd)
            os.close(fd)
            who = f"`{command}` (pid {pid})" if pid else "another deltactl process"
            raise FolderBusy(f"{dest} is being written by {who}; wait for it to finish or choose "
                             "another --out") from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:  # else its owner removed it as we opened it: lock the new one
            return fd
        os.close(fd)


@contextlib.contextmanager
def writer_lock(dest, command=None):
    """Hold the one-writer lock of the output ``dest`` (a folder or a file) while inside.

    The lock is ``fcntl.flock`` on :func:`lock_file`, which records the owner's pid and
    command: a second writer is refused in one line naming them, and the kernel releases
    the lock of an owner that dies, so a lock file left by a killed process (its pid gone)
    is taken over.  The lock file is removed on release.  Re-entrant within a process.
    A destination that cannot be written is not locked (the command refuses it).

    Raises
    ------
    FolderBusy
        If another process holds the lock.
    """
    path = lock_file(dest)
    with _HELD_GUARD:
        held = _HELD.get(path)
        if held is not None:
            held[1] += 1
    if held is not None:
        try:
            yield path
        finally:
            with _HELD_GUARD:
                held[1] -= 1
        return
    if os.path.islink(dest) and not os.path.exists(dest) or not path.parent.is_dir():
        yield None  # a dangling link, a file on the path: refused by the command
        return
    try:
        fd = _open_locked(path, Path(dest))
    except OSError:
        fd = None
    if fd is None:
        yield None  # not writable: the command's own check says so in one line
        return
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n{command or 'deltactl'}\n".encode())
        with _HELD_GUARD:
            _HELD[path] = [fd, 1]
        yield path
    finally:
        with _HELD_GUARD:
            _HELD.pop(path, None)
        with contextlib.suppress(OSError):
            os.unlink(path)  # still holding it: a waiting writer re-checks the inode
        os.close(fd)


def is_lock_file(entry):
    """Whether ``entry`` is a writer lock (``.NAME.lock``), which layouts tolerate."""
    name = Path(entry).name
    return name.startswith(".") and name.endswith(".lock") and len(name) > 6
