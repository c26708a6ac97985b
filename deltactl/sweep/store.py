"""The sweep's folder: what it may hold, ``samples.csv`` (appended a batch at a time) and its resume.

``samples.csv`` has one row per sample and controller (:data:`CSV_COLUMNS`).  A
batch's rows are appended in one write followed by fsync, so an interrupted sweep
loses at most a torn last line; :func:`prepare` drops such lines (and samples
missing a controller) by rewriting the file atomically, and returns the samples
already done, which a resumed sweep skips.
"""

import math
import re
from pathlib import Path

import numpy as np

from deltactl.contract import METRIC_KEYS
from deltactl.errors import InvalidInput
from deltactl.fileio import (
    Layout,
    append_lines,
    atomic_write,
    check_writable,
    foreign_entries,
    results_of,
)
from deltactl.jsonio import dumps
from deltactl.sweep.draws import DRAW_COLUMNS
from deltactl.sweep.record import check_resume, read_record

__all__ = ["CSV_COLUMNS", "HEADER", "SWEEP_FILES", "LAYOUT", "check_folder", "prepare", "append_rows",
           "sort_rows", "read_samples"]

#: Columns of ``samples.csv``: ``diverged`` is 0 or 1; ``diverged_at_s`` (s) is empty for a complete run.
CSV_COLUMNS = ("sample", "controller") + DRAW_COLUMNS + tuple(METRIC_KEYS) + ("diverged", "diverged_at_s")
HEADER = ",".join(CSV_COLUMNS)
#: The files a sweep writes into its folder.
SWEEP_FILES = ("sweep.json", "samples.csv", "summary.md", "summary.png")
#: Everything a sweep folder may hold (``report.html`` is written by ``deltactl report``).
LAYOUT = Layout(SWEEP_FILES + ("report.html",), marker="sweep.json", command="sweep")
#: Files of ``deltactl simulate`` and ``compare`` (a sub-folder holding ``metrics.json`` is one too).
RUN_FILES = ("metrics.json", "trajectory.csv", "figure.png", "comparison.json", "comparison.md",
             "comparison.png")
#: Temporary files of an interrupted atomic write (``.samples.csv.x8k2.partial``): harmless.
_PARTIAL = re.compile(r"\.(%s)\..+\.partial(\.png)?" % "|".join(re.escape(n) for n in LAYOUT.files))


def check_folder(out):
    """Refuse ``out`` unless it is absent, empty or a sweep's folder that can be written.

    Parameters
    ----------
    out : path

    Raises
    ------
    InvalidInput
        One line: ``out`` is a file or cannot be written, holds results of
        ``deltactl simulate``, ``compare`` or ``plan``, or anything else a sweep did not write.
    """
    check_writable(out, "the sweep")
    out = Path(out)
    if not out.is_dir():
        return
    if (out / "plan.json").is_file():
        raise InvalidInput(f"{out} holds the results of `deltactl plan`, not a sweep; choose another --out")
    if results_of(out) == "identify":
        raise InvalidInput(f"{out} holds the results of `deltactl identify`, not a sweep; "
                           "choose another --out")
    foreign = [e for e in foreign_entries(out, LAYOUT) if not (_PARTIAL.fullmatch(e.name) and e.is_file())]
    for entry in foreign:
        if entry.name in RUN_FILES or (entry.is_dir() and (entry / "metrics.json").exists()):
            raise InvalidInput(f"{out} holds {entry.name}, results of `deltactl simulate` or `compare`, "
                               "not a sweep; choose another --out")
    if foreign:
        entry = foreign[0]
        kind = "link" if entry.is_symlink() else "folder" if entry.is_dir() else "file"
        raise InvalidInput(f"{out} holds {entry.relative_to(out)}, a {kind} deltactl's sweep did not write; "
                           "choose another --out (or move it)")


def prepare(out, record, write):
    """Check ``out`` for the sweep ``record`` and, if ``write``, create it; return the samples done.

    Parameters
    ----------
    out : path
        The sweep's folder.
    record : dict
        The sweep's record (``sweep.json``): its options, ``samples`` included.
    write : bool
        False: only check (creates nothing, so a refused sweep leaves no files).
        True: create the folder, ``sweep.json`` and the header of ``samples.csv``,
        and drop torn or incomplete rows from ``samples.csv``.

    Returns
    -------
    set of int
        The samples whose rows (one per controller) are all in ``samples.csv``.

    Raises
    ------
    InvalidInput
        One line, for a folder that is not a sweep's, holds another sweep, or cannot be written.
    """
    out = Path(out)
    check_folder(out)
    meta, csv_path = out / "sweep.json", out / "samples.csv"
    rewrite_meta = True
    if meta.exists():
        rewrite_meta = check_resume(out, read_record(meta), record)
    elif csv_path.exists():
        raise InvalidInput(f"{out} holds samples.csv but no sweep.json; choose another --out")
    if write:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidInput(f"cannot create {out}: {exc.strerror or exc}") from None
        if rewrite_meta:
            atomic_write(meta, dumps(record, indent=2) + "\n")
        if not csv_path.exists():
            atomic_write(csv_path, HEADER + "\n")
    if not csv_path.exists():
        return set()
    return _load_done(csv_path, record["controllers"], record["samples"], write)


def _fmt(v):
    """A cell of ``samples.csv``: empty for None, text as is, integers plainly, floats exactly."""
    if v is None:
        return ""
    if isinstance(v, str):
        return v
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))  # shortest text that reads back to the same double


def _key(line, controllers):
    """(sample, controller) of a valid row, else None."""
    cells = line.split(",")
    if len(cells) != len(CSV_COLUMNS):
        return None
    try:
        sample = int(cells[0])
        [float(c) for c in cells[2:-1]]
        if cells[-2] not in ("0", "1") or (cells[-2] == "1") != (cells[-1] != ""):
            return None
        if cells[-1]:
            float(cells[-1])
    except ValueError:
        return None
    if sample < 0 or cells[1] not in controllers:
        return None
    return sample, cells[1]


def _read_lines(csv_path):
    """The data lines of ``csv_path`` and whether the file ends cleanly (no torn last line)."""
    try:
        text = csv_path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InvalidInput(f"{csv_path} is not a sweep's samples (not UTF-8 text); choose another --out") from None
    lines = text.split("\n")
    if lines[0] != HEADER:
        raise InvalidInput(f"{csv_path} does not have the columns of a sweep; choose another --out")
    body = lines[1:]
    # The text ends with a newline exactly when the last piece is empty; anything after the
    # last newline is a torn line of an interrupted write (or a header without its newline).
    return body[:-1], bool(body) and body[-1] == ""


def _load_done(csv_path, controllers, samples, write):
    """The samples whose every controller has a row; torn, malformed, duplicated or extra rows dropped.

    If any were dropped (and ``write``), the file is rewritten atomically without
    them, each sample's rows in ``controllers`` order.
    """
    body, clean = _read_lines(csv_path)
    by_sample = {}
    for line in body:
        key = _key(line, controllers)
        if key is None or key[0] >= samples or key[1] in by_sample.get(key[0], {}):
            clean = False
            continue
        by_sample.setdefault(key[0], {})[key[1]] = line
    done = {i for i, rows in by_sample.items() if len(rows) == len(controllers)}
    clean = clean and len(done) == len(by_sample)
    if write and not clean:
        atomic_write(csv_path, HEADER + "\n" + "".join(
            by_sample[i][c] + "\n" for i in sorted(done) for c in controllers))
    return done


def append_rows(csv_path, rows):
    """Append the rows of one batch (tuples in :data:`CSV_COLUMNS` order) in one write, then fsync."""
    append_lines(csv_path, [",".join(_fmt(v) for v in row) for row in rows])


def sort_rows(csv_path):
    """Order ``samples.csv`` by sample (batches finish in any order), rewriting it only if needed.

    A sample's rows stay in their order (the controllers' order).
    """
    body, _ = _read_lines(Path(csv_path))
    order = sorted(body, key=lambda line: int(line[:line.index(",")]))
    if order != body:
        atomic_write(csv_path, HEADER + "\n" + "".join(line + "\n" for line in order))


def read_samples(path):
    """``samples.csv`` as a dict of columns.

    Parameters
    ----------
    path : path

    Returns
    -------
    dict of numpy.ndarray
        Keyed by :data:`CSV_COLUMNS`: ``sample`` int, ``controller`` str,
        ``diverged`` bool, every other column float (``diverged_at_s`` NaN for
        complete runs); draws dimensionless or kg, metrics in their keys' units.
    """
    lines = Path(path).read_text().split("\n")
    if lines[0] != HEADER:
        raise InvalidInput(f"{path} does not have the columns of a sweep")
    cells = [line.split(",") for line in lines[1:] if line]
    cols = list(zip(*cells)) if cells else [()] * len(CSV_COLUMNS)
    table = {}
    for name, col in zip(CSV_COLUMNS, cols):
        if name == "sample":
            table[name] = np.array(col, dtype=int)
        elif name == "controller":
            table[name] = np.array(col, dtype=str)
        elif name == "diverged":
            table[name] = np.array([c == "1" for c in col], dtype=bool)
        else:
            table[name] = np.array([float(c) if c else math.nan for c in col], dtype=float)
    return table
