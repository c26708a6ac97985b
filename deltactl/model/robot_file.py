"""Robot files: a robot's parameters written down as TOML, read back exactly, checked key by key.

A robot file's top-level keys are the :class:`~deltactl.Params` field names in SI units
(:data:`deltactl.contract.PARAMETERS` and ``torque_limit``; ``inf`` for no limit), and
optionally ``preset = "paper"`` or ``"industrial"``: the values the file starts from (the
paper's robot without it).  Keys left out keep the preset's values.  An optional
``[sensing]`` table describes what the controller senses; its content belongs to the layers
that know sensing (:mod:`deltactl.simulation.robot_spec`): here it is only required to be a
table.

Every refusal is one line naming the file and the key: an unknown key, a value that is not a
number (a string with a unit, ``"420 mm"``, is told to be written as a number in the SI
unit), a boolean, NaN, an infinite value where only ``torque_limit`` may be infinite, or a
value below the field's bound; and, for the whole set, lengths that cannot close the loops.
"""

import math
import re
import tomllib
from pathlib import Path

from deltactl.contract import PARAMETERS, PLANT_FIELDS
from deltactl.errors import InvalidInput
from deltactl.model.robots import INDUSTRIAL

__all__ = [
    "PRESET_VALUES",
    "FIELDS",
    "SENSING_TABLE",
    "read_toml",
    "read_params",
    "build",
    "params_toml",
    "toml_number",
]

#: The values each preset name starts a file from (the paper's are the fields' defaults).
PRESET_VALUES = {"paper": {}, "industrial": INDUSTRIAL}
#: The fields a robot file may set, by name.
FIELDS = {s.name: s for s in PARAMETERS + PLANT_FIELDS}
#: The name of the optional sensing table.
SENSING_TABLE = "sensing"

_WITH_UNIT = re.compile(r"^\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*[A-Za-z^/ .*0-9]+$")


def read_toml(path):
    """The parsed TOML of ``path`` (a dict), or a one-line :class:`InvalidInput` saying why not."""
    path = Path(path)
    if not path.is_file():
        raise InvalidInput(
            f"robot file {path} " + ("is not a file" if path.exists() else "does not exist")
        )
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise InvalidInput(f"robot file {path} is not valid TOML: {e}") from None
    except UnicodeDecodeError:
        raise InvalidInput(f"robot file {path} is not UTF-8 text") from None
    except OSError as e:
        raise InvalidInput(f"cannot read robot file {path}: {e.strerror or e}") from None


def _number(name, value, path):
    """The value of field ``name`` as a float, checked against the field's bound and finiteness."""
    spec = FIELDS[name]
    unit = spec.unit or "dimensionless"
    where = f"robot file {path}: {name} = {value!r}"
    if isinstance(value, bool):
        raise InvalidInput(f"{where} is a boolean; give a number ({unit})")
    if isinstance(value, str):
        if _WITH_UNIT.match(value):
            raise InvalidInput(
                f"{where}: write a bare number in SI units ({unit}), without a unit or quotes"
            )
        raise InvalidInput(f"{where} is not a number; give one in {unit}")
    if not isinstance(value, (int, float)):
        raise InvalidInput(f"{where} is not a number; give one in {unit}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and (spec.finite or v < 0)):
        raise InvalidInput(f"{where} is not finite; give a number in {unit}")
    if (spec.strict and v <= spec.minimum) or v < spec.minimum:
        bound = f"> {spec.minimum:g}" if spec.strict else f">= {spec.minimum:g}"
        raise InvalidInput(f"{where} is out of range: it must be {bound} ({unit})")
    return v


def read_params(path, data=None):
    """``(preset, values, sensing)`` of a robot file.

    Parameters
    ----------
    path : path-like
    data : dict, optional
        The file's parsed TOML, if already read.

    Returns
    -------
    preset : str
        The preset the file starts from ("paper" without a ``preset`` key).
    values : dict
        Every :class:`~deltactl.Params` field: the preset's values with the file's changes.
    sensing : dict or None
        The ``[sensing]`` table as written (unchecked), or None.

    Raises
    ------
    InvalidInput
        One line naming the file and the key at fault.
    """
    data = read_toml(path) if data is None else data
    preset = data.get("preset", "paper")
    if not isinstance(preset, str) or preset not in PRESET_VALUES:
        raise InvalidInput(
            f"robot file {path}: preset = {preset!r}: choose one of "
            f"{', '.join(map(repr, PRESET_VALUES))}"
        )
    sensing = data.get(SENSING_TABLE)
    if SENSING_TABLE in data and not isinstance(sensing, dict):
        raise InvalidInput(
            f"robot file {path}: {SENSING_TABLE} must be a table ([{SENSING_TABLE}])"
        )
    values = {name: spec.default for name, spec in FIELDS.items()}
    values.update(PRESET_VALUES[preset])
    for key, value in data.items():
        if key in ("preset", SENSING_TABLE):
            continue
        if key not in FIELDS:
            raise InvalidInput(
                f"robot file {path}: unknown key {key!r}; the keys are preset, "
                f"{', '.join(FIELDS)} and a [{SENSING_TABLE}] table"
            )
        values[key] = _number(key, value, path)
    return preset, values, sensing


def build(cls, values, path):
    """A :class:`~deltactl.Params` ``cls(**values)``; an error of the whole set names the file."""
    try:
        return cls(**values)
    except InvalidInput as e:
        raise InvalidInput(f"robot file {path}: {e}") from None


def toml_number(v):
    """A number as TOML that reads back to the same float (``inf`` for infinity) or int."""
    if isinstance(v, int) and not isinstance(v, bool):
        return str(v)
    v = float(v)
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    text = repr(v)
    return text if any(c in text for c in ".en") else text + ".0"


def params_toml(params):
    """The fields of ``params`` as TOML lines, each with its unit and meaning as a comment."""
    lines = []
    for name, spec in FIELDS.items():
        unit = f"{spec.unit}, " if spec.unit else ""
        lines.append(f"{name} = {toml_number(getattr(params, name))}  # {unit}{spec.doc}")
    return "\n".join(lines) + "\n"
