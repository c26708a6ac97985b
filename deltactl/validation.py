"""Validators of user-given values: Python and numpy numbers alike, one-line errors naming the value.

Each returns the value converted (``float``, ``int`` or a numpy array) or raises
:class:`~deltactl.errors.InvalidInput` (a wrong value) or
:class:`~deltactl.errors.InvalidType` (a wrong kind of value).
"""

import math
import numbers

import numpy as np

from deltactl.errors import InvalidInput, InvalidType

__all__ = ["real", "positive", "nonnegative", "integer", "finite_vector3", "choice"]


def real(value, name):
    """A finite real number (``int``, ``float``, numpy scalar or 0-d array; not ``bool``) as ``float``."""
    if isinstance(value, (bool, np.bool_)):
        raise InvalidType(f"{name}={value!r} must be a number, not a bool")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if not isinstance(value, numbers.Real):
        raise InvalidType(f"{name}={value!r} must be a number")
    if isinstance(value, np.floating) and value.dtype.itemsize < 8:
        value = float(str(value))  # a float32 0.1 means 0.1 (its printed value), not 0.10000000149
    try:
        v = float(value)
    except OverflowError:
        raise InvalidInput(f"{name}={value!r} is too large to be a number of seconds or units") from None
    if not math.isfinite(v):
        raise InvalidInput(f"{name}={value!r} is not finite")
    return v


def positive(value, name):
    """A finite number > 0, as ``float``."""
    v = real(value, name)
    if v <= 0:
        raise InvalidInput(f"{name}={value!r} must be a positive number")
    return v


def nonnegative(value, name):
    """A finite number >= 0, as ``float``."""
    v = real(value, name)
    if v < 0:
        raise InvalidInput(f"{name}={value!r} must be >= 0")
    return v


def integer(value, name, minimum=None, maximum=None):
    """An integer (Python or numpy; a float only if it is whole) within the bounds, as ``int``."""
    if isinstance(value, (bool, np.bool_)):
        raise InvalidType(f"{name}={value!r} must be an integer, not a bool")
    if isinstance(value, numbers.Integral):
        v = int(value)
    elif isinstance(value, numbers.Real) and math.isfinite(float(value)) and float(value).is_integer():
        v = int(value)
    elif isinstance(value, numbers.Real):
        raise InvalidInput(f"{name}={value!r} must be a whole number")
    else:
        raise InvalidType(f"{name}={value!r} must be an integer")
    if minimum is not None and v < minimum:
        raise InvalidInput(f"{name}={v} must be >= {minimum}")
    if maximum is not None and v > maximum:
        raise InvalidInput(f"{name}={v} must be <= {maximum}")
    return v


def finite_vector3(value, name, positive_entries=False):
    """A scalar or three finite numbers as a (3,) float array (a scalar is repeated)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}={value!r} must be a number or three numbers") from None
    if a.ndim > 1 or a.size not in (1, 3):
        raise InvalidInput(f"{name}={value!r} must be a number or three numbers")
    a = np.broadcast_to(a.ravel(), (3,)).copy()
    if not np.all(np.isfinite(a)):
        raise InvalidInput(f"{name}={value!r} is not finite")
    if positive_entries and np.any(a <= 0):
        raise InvalidInput(f"{name}={value!r} must be positive")
    return a


def choice(value, name, options):
    """``value`` if it is one of ``options`` (strings), else a one-line error listing them."""
    if value not in options:
        raise InvalidInput(f"{name}={value!r}: choose one of {', '.join(map(repr, options))}")
    return value
