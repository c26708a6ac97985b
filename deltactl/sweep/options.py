"""The sweep's options, checked before any work: ranges, controllers, times and the scheduler.

Python and numpy numbers are accepted alike (``np.int64(5)``, ``np.float32(0.1)``);
every refusal is one :class:`~deltactl.errors.InvalidInput` line naming the option.
"""

import numbers
import sys

import numpy as np

from deltactl.control.controllers import CONTROLLERS
from deltactl.errors import InvalidInput
from deltactl.validation import positive

__all__ = ["parse_range", "parse_controllers", "parse_scheduler", "seconds"]


def _num(value):
    """A real number as ``float``; a float32 (or float16) as the decimal it prints as (0.1, not 0.10000000149).

    Raises ``TypeError`` for anything else (bools included).
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(value)
    if isinstance(value, np.floating) and np.finfo(value.dtype).bits < 64:
        return float(str(value))
    return float(value)


def seconds(value, name):
    """A positive finite time (s) as ``float`` (numpy scalars too, float32 at its printed value).

    Raises
    ------
    InvalidInput
        One line naming ``name``.
    """
    positive(value, name)
    return _num(value)


def _pair(value, name):
    """``(lo, hi)`` floats of ``"lo:hi"``, one number or a pair, before any bound is checked."""
    if isinstance(value, str):
        parts = value.split(":")
        try:
            if len(parts) not in (1, 2):
                raise ValueError
            return float(parts[0]), float(parts[-1])
        except ValueError:
            raise InvalidInput(f"{name} {value!r}: give a range lo:hi, e.g. 0.7:1.3") from None
    try:
        if isinstance(value, numbers.Real):
            return _num(value), _num(value)
        lo, hi = value
        return _num(lo), _num(hi)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name} {value!r}: give a range (lo, hi) or 'lo:hi'") from None


def parse_range(value, name, minimum=0.0, strict=False):
    """A range ``"lo:hi"`` (or one number, or a pair) as ``(lo, hi)`` floats.

    Parameters
    ----------
    value : str, number or (number, number)
    name : str
        The option's name, for messages.
    minimum : float
        Smallest allowed value.
    strict : bool
        Values must exceed ``minimum`` (not only reach it).

    Raises
    ------
    InvalidInput
        One line naming the option, if the range does not parse, is not finite,
        has ``lo > hi`` or leaves the allowed values.
    """
    lo, hi = _pair(value, name)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise InvalidInput(f"{name} {lo:g}:{hi:g}: the bounds must be finite")
    if lo > hi:
        raise InvalidInput(f"{name} {lo:g}:{hi:g}: lo must not exceed hi")
    if lo < minimum or (strict and lo <= minimum):
        rel = ">" if strict else ">="
        raise InvalidInput(f"{name} {lo:g}:{hi:g}: values must be {rel} {minimum:g}")
    return lo, hi


def parse_controllers(value):
    """Controller names (a comma-separated string or a sequence) as a tuple, each known and listed once."""
    names = value.split(",") if isinstance(value, str) else list(value)
    names = [str(n).strip() for n in names]
    if not names or any(not n for n in names):
        raise InvalidInput(f"controllers {value!r}: give names separated by commas, e.g. ctc,smc,nnsmc")
    for n in names:
        if n not in CONTROLLERS:
            raise InvalidInput(f"unknown controller {n!r}: choose from {', '.join(CONTROLLERS)}")
    if len(set(names)) != len(names):
        raise InvalidInput(f"controllers {','.join(names)}: a controller is listed twice")
    return tuple(names)


def parse_scheduler(value):
    """None (a new LocalCluster), ``"serial"``, a checked address, or a ``distributed.Client`` as given.

    Accepts None, ``"local"``, ``"serial"``, an address such as
    ``tcp://host:8786`` or a Client.
    """
    dist = sys.modules.get("distributed")
    if value is None or (dist is not None and isinstance(value, dist.Client)):
        return value
    if not isinstance(value, str) or not value.strip():
        raise InvalidInput(f"scheduler {value!r}: give 'serial', 'local' or an address like tcp://host:8786")
    value = value.strip()
    if value in ("serial", "local"):
        return None if value == "local" else value
    from deltactl.sweep.probe import check_address

    return check_address(value)
