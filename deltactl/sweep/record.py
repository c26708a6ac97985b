"""``sweep.json``: the options of the sweep a folder holds, read back and checked before a resume."""

import json
import math
import numbers

from deltactl.errors import DeltactlError, InvalidInput
from deltactl.jsonio import dumps, finite
from deltactl.validation import integer, positive

__all__ = ["IDENTITY_KEYS", "read_record", "check_resume"]

#: Options that must match for a sweep to resume in the same folder.
IDENTITY_KEYS = ("controllers", "mass_mismatch", "disturbance_scale", "payload", "seed",
                 "duration", "h", "gains", "source_hash", "coulomb_friction", "rotor_inertia", "noise", "mode",
                 "control_rate")
#: Identity keys added after the first sweeps: a record without them had these values.
LATER_KEYS = {"coulomb_friction": [0.0, 0.0], "rotor_inertia": [0.0, 0.0], "noise": [0.0, 0.0],
              "mode": "continuous", "control_rate": 1000.0}


class _NotARecord(Exception):
    """Why a ``sweep.json`` is not one deltactl's sweep wrote (a phrase)."""


def _range(value, key):
    """Refuse (:class:`_NotARecord`) a recorded range that is not ``[lo, hi]`` of finite numbers."""
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value) or value[0] > value[1]):
        raise _NotARecord(f"{key} {_short(value)} is not a range [lo, hi]")


def _fields(rec):
    """Check the kinds of a record's fields (raises :class:`_NotARecord`); return its ``samples``."""
    if not isinstance(rec, dict):
        raise _NotARecord("not a JSON object")
    for key, default in LATER_KEYS.items():
        rec.setdefault(key, default)
    missing = [k for k in ("samples",) + IDENTITY_KEYS if k not in rec]
    if missing:
        raise _NotARecord(f"no {', '.join(missing)}")
    try:
        samples = integer(rec["samples"], "samples", minimum=1)
        integer(rec["seed"], "seed", minimum=0)
        positive(rec["duration"], "duration")
        positive(rec["h"], "h")
    except DeltactlError as exc:
        raise _NotARecord(str(exc)) from None
    names = rec["controllers"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise _NotARecord(f"controllers {_short(names)} is not a list of names")
    for key in ("mass_mismatch", "disturbance_scale", "payload", "coulomb_friction", "rotor_inertia", "noise"):
        _range(rec[key], key)
    if not isinstance(rec["gains"], dict):
        raise _NotARecord(f"gains {_short(rec['gains'])} is not an object")
    if rec["source_hash"] is not None and not isinstance(rec["source_hash"], str):
        raise _NotARecord(f"source_hash {_short(rec['source_hash'])} is not a string")
    return samples


def read_record(path):
    """The sweep record in ``path`` (``sweep.json``), its fields checked.

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    dict
        The record; ``samples`` is a Python ``int`` >= 1.

    Raises
    ------
    InvalidInput
        One line, if the file cannot be read, is not JSON, or lacks or mangles a
        field ("... is not a sweep record (...); choose another --out").
    """
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InvalidInput(f"{path} is not a sweep record (not UTF-8 text); choose another --out") from None
    except OSError as exc:
        raise InvalidInput(f"cannot read {path}: {exc.strerror or exc}; choose another --out") from None
    try:
        rec = json.loads(text)
        rec["samples"] = _fields(rec)
    except (ValueError, RecursionError):
        raise InvalidInput(f"{path} is not a sweep record (not JSON); choose another --out") from None
    except _NotARecord as why:
        raise InvalidInput(f"{path} is not a sweep record ({why}); choose another --out") from None
    return rec


def check_resume(out, old, new):
    """Refuse to resume the sweep ``old`` (the folder's record) with the options of ``new``.

    Parameters
    ----------
    out : path
        The folder, for messages.
    old, new : dict
        The folder's record (from :func:`read_record`) and the new one.

    Returns
    -------
    bool
        Whether ``sweep.json`` must be rewritten (the sweep grows to more samples).

    Raises
    ------
    InvalidInput
        The options differ, or the new sweep has fewer samples than the folder's.
    """
    new_id = json.loads(dumps({k: new[k] for k in IDENTITY_KEYS}))  # as it would read back
    old = dict(old, **finite({k: old[k] for k in IDENTITY_KEYS}))  # an older file's Infinity is today's null
    differ = [k for k in IDENTITY_KEYS if old[k] != new_id[k]]
    if differ:
        what = "; ".join(f"{k} {_short(old[k])} there, {_short(new_id[k])} now" for k in differ)
        raise InvalidInput(f"{out} holds a sweep with other options ({what}); rerun with the same "
                           "options to resume, or choose another --out")
    if new["samples"] < old["samples"]:
        raise InvalidInput(f"{out} holds a sweep of {old['samples']} samples; --samples {new['samples']} "
                           f"would not cover it (give >= {old['samples']} or another --out)")
    return new["samples"] != old["samples"]


def _short(v):
    """``v`` as compact JSON, cut to 40 characters, for messages."""
    text = json.dumps(v, separators=(",", ":"))
    return text if len(text) <= 40 else text[:37] + "..."
