"""The compile cache every C compile of deltactl goes through, shared by all checkouts of a machine.

A compile's outputs (an object, a shared library, an executable; gcc's ``.su`` file with
``-fstack-usage``; what it printed on stderr) are stored under a key, and a later compile with
the same key copies them instead of running the compiler.  The key is the SHA-256 of:

- the bytes of every input file on the command line (sources, objects, ``-include`` files),
  not their paths, and of every header they ``#include "..."`` (found beside the including
  file, then in the ``-iquote`` and ``-I`` folders), recursively;
- the exact command line, with the output path and the input paths replaced by those hashes
  (the paths themselves too when an output records them: ``-g``, ``-fstack-usage``, ``__FILE__``);
- the compiler's identity: the resolved path, size and modification time of each word of the
  compiler command (``$CC`` may be ``ccache gcc``) *and* what ``$CC --version`` prints.  The
  version string survives copying a toolchain elsewhere but not every rebuild (a patched gcc
  may keep it, a wrapper script may answer it from a constant); the file's size and mtime catch
  those, so the key changes when either does: a spurious miss costs one compile, a wrong hit
  would cost a wrong library;
- the environment variables that change what gcc reads (``CPATH``, ``LIBRARY_PATH``, ...) and,
  for ``-march=native``, the CPU's flags.

System headers (``<math.h>``) are not hashed: they come with the compiler and the C library,
named by the compiler's identity.  The folder is :func:`root`: ``cache_dir()/objects``, so
``DELTACTL_CACHE_DIR`` set to a new folder is a cold start, compiles included;
``DELTACTL_COMPILE_CACHE=off`` disables the sharing (every compile runs), and
``DELTACTL_COMPILE_CACHE=DIR`` names another folder.  Each stored file carries its SHA-256
beside it (``.sha256``) and is written under a temporary name then renamed, so two processes
storing one key both succeed, and a damaged entry is compiled again (and replaced), never used.
A cache that cannot be read or written costs a one-line warning; the compile runs without it.

This module uses the standard library only: ``tools/cached_cc.py`` (make's object rules) loads
it without importing deltactl.
"""

import functools
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["cache_dir", "commit", "prepare", "root", "run", "sha256", "verified"]

#: Part of every key: raised when the layout or the key's contents change.
FORMAT = "deltactl-compile-cache 1"
#: ``DELTACTL_COMPILE_CACHE`` values that turn the cache off.
OFF = ("0", "off", "no", "false")
#: Environment variables gcc reads that can change its output.
COMPILER_ENV = ("CPATH", "C_INCLUDE_PATH", "CPLUS_INCLUDE_PATH", "LIBRARY_PATH", "COMPILER_PATH",
                "GCC_EXEC_PREFIX", "SOURCE_DATE_EPOCH")
#: Options whose next argument is their value (a path or a word, never an input).
_VALUE_OPTS = {"-o", "-I", "-iquote", "-isystem", "-idirafter", "-D", "-U", "-L", "-l", "-x", "-T",
               "-Xlinker", "-Xassembler", "-Xpreprocessor", "-u", "-z", "-e", "-isysroot",
               "--sysroot", "-include", "-imacros", "-MF", "-MT", "-MQ", "-aux-info"}
#: Options whose outputs the cache does not know: such a compile always runs.
_UNCACHEABLE = re.compile(r"^(-M|-save-temps|-fdump-|-fprofile|--coverage|-ftest-coverage|"
                          r"-fcallgraph-info|-aux-info|-Wl,-Map|-fopt-info|@)")
_INCLUDE = re.compile(rb'^[ \t]*#[ \t]*include[ \t]*(?:"([^"\n]+)"|([A-Za-z_]))', re.M)
_SOURCE_SUFFIXES = (".c", ".h", ".i", ".cc", ".cpp", ".cxx", ".hpp", ".s", ".S")
_warned = []


def sha256(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def cache_dir():
    """The cache folder and a phrase naming where it came from (for messages)."""
    env = os.environ.get("DELTACTL_CACHE_DIR")
    if env:
        return Path(env), "DELTACTL_CACHE_DIR"
    base = os.environ.get("XDG_CACHE_HOME")
    if base:
        return Path(base) / "deltactl", "XDG_CACHE_HOME"
    return Path.home() / ".cache" / "deltactl", None


def root():
    """The compile cache's folder, or None when ``DELTACTL_COMPILE_CACHE`` turns it off."""
    env = os.environ.get("DELTACTL_COMPILE_CACHE", "").strip()
    if env.lower() in OFF:
        return None
    if env and env.lower() not in ("1", "on", "yes", "true"):
        return Path(env).expanduser().absolute()
    return cache_dir()[0].expanduser().absolute() / "objects"


def verified(path):
    """A cached file is usable only if its recorded digest matches its bytes."""
    try:
        return _read_verified(path) is not None
    except OSError:
        return False


def _read_verified(path):
    """The bytes of ``path`` if its ``.sha256`` matches them, else None (missing, damaged)."""
    path = Path(path)
    try:
        want = path.with_name(path.name + ".sha256").read_text().strip()
        data = path.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        return None
    return data if hashlib.sha256(data).hexdigest() == want else None


def commit(tmp, dest):
    """Write ``tmp``'s digest beside it, then rename both into place (the file first)."""
    dfd, dtmp = tempfile.mkstemp(suffix=".sha256", dir=Path(dest).parent)
    try:
        with os.fdopen(dfd, "w") as f:
            f.write(sha256(tmp) + "\n")
        os.replace(tmp, dest)
        os.replace(dtmp, Path(dest).with_name(Path(dest).name + ".sha256"))
    finally:  # a failed rename, Ctrl-C or SIGTERM leaves no temporary digest in the cache
        if os.path.exists(dtmp):
            os.unlink(dtmp)


def warn(folder, exc):
    """One line on stderr, once per process: the cache is unusable, the compile goes on."""
    if not _warned:
        _warned.append(folder)
        why = getattr(exc, "strerror", None) or exc
        print(f"deltactl: the compile cache {folder} cannot be used ({why}); compiling without "
              "it (set DELTACTL_COMPILE_CACHE to a writable folder, or off)",
              file=sys.stderr, flush=True)


def _file_stat(word):
    path = shutil.which(word)
    if path is None:
        return word
    real = os.path.realpath(path)
    st = os.stat(real)
    return f"{word}={real}:{st.st_size}:{st.st_mtime_ns}"


@functools.lru_cache(maxsize=16)
def _version(words, stats):
    """What ``words --version`` prints (``stats`` is part of the memo's key only)."""
    try:
        proc = subprocess.run([*words, "--version"], capture_output=True, timeout=60,
                              stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return None
    return f"{proc.returncode}\n".encode() + proc.stdout + proc.stderr


def compiler_identity(words):
    """The compiler command's identity (paths, sizes, mtimes and ``--version``), or None."""
    try:
        stats = tuple(_file_stat(w) for w in words)
    except OSError:
        return None
    version = _version(tuple(words), stats)
    return None if version is None else "\n".join(stats).encode() + b"\n" + version


def _includes(path, text, dirs, h, seen):
    """Hash the ``#include "..."`` files reachable from ``path``; False if one is computed."""
    for m in _INCLUDE.finditer(text):
        if m.group(2):  # #include MACRO: the cache cannot know the file
            return False
        name = m.group(1).decode(errors="replace")
        for d in (path.parent, *dirs):
            found = d / name
            if found.is_file():
                break
        else:
            h.update(f"include {name}: not found\n".encode())
            continue
        key = os.path.realpath(found)
        h.update(f"include {name}\n".encode())
        if key in seen:
            h.update(seen[key].encode())
            continue
        data = found.read_bytes()
        seen[key] = hashlib.sha256(data).hexdigest()
        h.update(seen[key].encode())
        if not _includes(found, data, dirs, h, seen):
            return False
    return True


class Plan:
    """One compile's key, its outputs and the cache entry they are stored in."""

    def __init__(self, cmd, folder, key, output, sides):
        self.cmd, self.folder, self.key = cmd, folder, key
        self.output, self.sides = Path(output), sides  # sides: [(role, path)]
        self.stderr = ""

    def _entry(self, role):
        return self.folder / f"{self.key}.{role}"

    def fetch(self, replay=True):
        """Copy the stored outputs into place; False on a miss.

        The stored stderr is in :attr:`stderr` afterwards, and written to ours if ``replay``.
        """
        try:
            main = _read_verified(self._entry("out"))
            if main is None:
                return False
            sides = [(_read_verified(self._entry(r)), p) for r, p in self.sides]
            if any(data is None for data, _ in sides):
                return False
            err_file = self._entry("err")
            err = _read_verified(err_file) if err_file.exists() else b""
            if err is None:
                return False
            mode = self._entry("out").stat().st_mode & 0o777
            for data, path in sides:
                _write(path, data, 0o666 & ~_umask())
            _write(self.output, main, mode)
        except OSError as exc:
            warn(self.folder, exc)
            return False
        self.stderr = err.decode(errors="replace")
        if replay and self.stderr:
            sys.stderr.write(self.stderr)
            sys.stderr.flush()
        return True

    def store(self, stderr=None):
        """Store the outputs a successful compile left (the output last); a warning on failure."""
        files = [(r, p) for r, p in self.sides if p.is_file()]
        if len(files) < len(self.sides) or not self.output.is_file():
            return  # an output the cache expected is missing: keep nothing
        text = stderr.encode() if isinstance(stderr, str) else stderr
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            for role, path in files:
                self._put(role, path.read_bytes())
            if text:
                self._put("err", text)
            self._put("out", self.output.read_bytes(), self.output.stat().st_mode & 0o777)
        except OSError as exc:
            warn(self.folder, exc)

    def _put(self, role, data, mode=None):
        fd, tmp = tempfile.mkstemp(prefix=f".{self.key[:16]}-", suffix=".tmp", dir=self.folder)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            if mode is not None:
                os.chmod(tmp, mode)
            commit(tmp, self._entry(role))
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _write(path, data, mode):
    """``data`` into ``path`` through a temporary name (never a half-written output)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _words(args):
    """How many leading words of ``args`` are the compiler (``$CC`` may be ``ccache gcc``)."""
    n = 1
    while n < len(args) and not args[n].startswith("-") and not os.path.isfile(args[n]) \
            and shutil.which(args[n]):
        n += 1
    return n


def _parse(rest):
    """``(output, inputs, include dirs)`` of a compiler's arguments, or None if not cacheable.

    ``output`` is ``(index, joined)``, ``inputs`` the indices of the input files.
    """
    output, inputs, dirs, quote, i = None, [], [], [], 0
    while i < len(rest):
        a = rest[i]
        if _UNCACHEABLE.match(a):
            return None
        if a in _VALUE_OPTS and i + 1 < len(rest):
            value = rest[i + 1]
            if a == "-o":
                output = (i + 1, False)
            elif a in ("-I", "-iquote"):
                (quote if a == "-iquote" else dirs).append(Path(value))
            elif a in ("-include", "-imacros", "-T") and os.path.isfile(value):
                inputs.append(i + 1)
            i += 2
            continue
        if a.startswith("-o") and len(a) > 2:
            output = (i, True)
        elif a.startswith(("-I", "-iquote")) and len(a) > 2:
            (quote if a.startswith("-iquote") else dirs).append(Path(a[7 if a[1] == "i" else 2:]))
        elif not a.startswith("-") and os.path.isfile(a):
            inputs.append(i)
        i += 1
    if output is None:
        return None
    path = rest[output[0]][2:] if output[1] else rest[output[0]]
    if path == "-" or os.path.isdir(path):
        return None
    return output, inputs, quote + dirs


def _key_args(rest, output, inputs, digests, paths):
    """The command line as the key sees it: the output and input paths replaced.

    The input paths stay when an output records them (``-fstack-usage``, ``__FILE__``), and
    the working folder joins them with ``-g`` (the debug information names it).
    """
    args = list(rest)
    args[output[0]] = "-o<output>" if output[1] else "<output>"
    for i, digest in zip(inputs, digests):
        args[i] = f"<input {digest}>" + (f" {rest[i]}" if paths else "")
    if any(a.startswith("-g") and a != "-g0" for a in rest):
        args.append(f"<cwd {os.getcwd()}>")
    if any("native" in a for a in rest):
        args.append(f"<cpu {_cpu()}>")
    return args + [f"<env {k}={os.environ[k]}>" for k in COMPILER_ENV if k in os.environ]


def prepare(cmd):
    """The :class:`Plan` of compiler command ``cmd`` (a list); None if off or not cacheable."""
    folder = root()
    if folder is None or not cmd:
        return None
    cmd = [str(a) for a in cmd]
    n = _words(cmd)
    words, rest = cmd[:n], cmd[n:]
    parsed = _parse(rest)
    identity = compiler_identity(words) if parsed is not None else None
    if identity is None:
        return None
    output, inputs, dirs = parsed
    h = hashlib.sha256(f"{FORMAT}\n".encode() + identity)
    paths = any(a.startswith("-g") and a != "-g0" or a == "-fstack-usage" for a in rest)
    seen, digests = {}, []
    try:
        for i in inputs:
            data = Path(rest[i]).read_bytes()
            paths = paths or b"__FILE__" in data
            digests.append(hashlib.sha256(data).hexdigest())
            if rest[i].endswith(_SOURCE_SUFFIXES):
                if not _includes(Path(rest[i]), data, dirs, h, seen):
                    return None
    except OSError:
        return None
    h.update("\0".join(_key_args(rest, output, inputs, digests, paths)).encode())
    out_path = rest[output[0]][2:] if output[1] else rest[output[0]]
    sides = []
    if "-fstack-usage" in rest:
        if "-c" not in rest or len(inputs) != 1:
            return None  # gcc names several .su files after the inputs: not known here
        sides.append(("su", Path(os.path.splitext(out_path)[0] + ".su")))
    return Plan(cmd, folder, h.hexdigest(), out_path, sides)


def _cpu():
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown"
    keep = [ln for ln in text.splitlines() if ln.startswith(("flags", "model name"))]
    return hashlib.sha256("\n".join(sorted(set(keep))).encode()).hexdigest()


def run(cmd, **kwargs):
    """``subprocess.run(cmd, capture_output=True, text=True)`` through the cache.

    On a hit the compiler does not run: the stored outputs are copied into place and the
    returned process has exit code 0 and the stored stderr.  A successful compile is stored.
    """
    plan = prepare(cmd)
    if plan is not None and plan.fetch(replay=False):
        return subprocess.CompletedProcess(cmd, 0, "", plan.stderr)
    proc = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if plan is not None and proc.returncode == 0:
        plan.store(proc.stderr)
    return proc
