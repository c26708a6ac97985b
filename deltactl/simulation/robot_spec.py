"""A robot as a command names it: a preset's name or a robot file, with its sensing and conditions.

A robot file (:mod:`deltactl.model.robot_file` for its parameters) may add a ``[sensing]``
table: the :class:`~deltactl.control.sensing.Sensing` fields ``encoder_counts``, ``noise``
(rad), ``velocity_cutoff`` (Hz), ``delay`` (control periods) and ``seed``, plus ``mode``
(``"continuous"`` or ``"sampled"``) and ``control_rate`` (Hz).  Keys left out keep the
preset's values; ``encoder_counts = 0`` means exact angles and ``velocity_cutoff = 0`` the
default cut-off rule of :class:`~deltactl.control.sensing.Sensing` (none without an encoder
or noise), the two values TOML cannot write as "none".

:func:`robot_preset` gives the :class:`~deltactl.simulation.presets.Preset` of a name or a
file: the file's robot, sensing and conditions, with the task, gains and disturbance of the
preset it starts from.  :func:`robot_toml` writes one back (``deltactl robot show``); reading
what it writes gives the same preset's robot, sensing and conditions exactly.
"""

import dataclasses
import math
from pathlib import Path

from deltactl.control.sensing import Sensing
from deltactl.errors import InvalidInput
from deltactl.model import robot_file
from deltactl.model.params import Params
from deltactl.simulation.presets import PRESETS

__all__ = ["SENSING_KEYS", "robot_preset", "load_robot_file", "robot_toml"]

#: The keys of a robot file's ``[sensing]`` table and what each is (for the errors).
SENSING_KEYS = {
    "encoder_counts": "counts per motor revolution, an integer (0: exact angles)",
    "noise": "rad, >= 0",
    "velocity_cutoff": "Hz, >= 0 (0: none)",
    "delay": "control periods, an integer from 0 to 1000",
    "seed": "an integer >= 0",
    "mode": '"continuous" or "sampled"',
    "control_rate": "Hz, > 0",
}
_INTEGERS = ("encoder_counts", "delay", "seed")


def _sensing_value(key, value, path):
    """One ``[sensing]`` value, checked (one line naming the file and the key)."""
    where = f"robot file {path}: [sensing] {key} = {value!r}"
    if key not in SENSING_KEYS:
        raise InvalidInput(
            f"robot file {path}: [sensing] has an unknown key {key!r}; the keys are "
            f"{', '.join(SENSING_KEYS)}"
        )
    if key == "mode":
        if value not in ("continuous", "sampled"):
            raise InvalidInput(f"{where}: give {SENSING_KEYS[key]}")
        return value
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if key in _INTEGERS:
        ok = ok and float(value).is_integer()
    if ok and (
        value < 0 or (key == "control_rate" and value == 0) or (key == "delay" and value > 1000)
    ):
        ok = False
    if not ok:
        raise InvalidInput(f"{where}: give {SENSING_KEYS[key]}")
    return int(value) if key in _INTEGERS else float(value)


def _conditions(base, table, path):
    """``(sensing, mode, control_rate)``: the preset ``base``'s with the table's changes."""
    given = {k: _sensing_value(k, v, path) for k, v in (table or {}).items()}
    fields = dataclasses.asdict(base.sensing)
    fields.update({k: v for k, v in given.items() if k in fields})
    for key in ("encoder_counts", "velocity_cutoff"):
        if fields[key] == 0:
            fields[key] = None
    try:
        sensing = Sensing(**fields)
    except InvalidInput as e:
        raise InvalidInput(f"robot file {path}: [sensing] {e}") from None
    return sensing, given.get("mode", base.mode), given.get("control_rate", base.control_rate)


def load_robot_file(path):
    """The :class:`~deltactl.simulation.presets.Preset` of a robot file (see the module notes).

    Raises
    ------
    InvalidInput
        One line naming the file and the key at fault.
    """
    data = robot_file.read_toml(path)
    name, values, table = robot_file.read_params(path, data)
    params = robot_file.build(Params, values, path)
    base = PRESETS[name]
    sensing, mode, rate = _conditions(base, table, path)
    return dataclasses.replace(
        base, params=params, sensing=sensing, mode=mode, control_rate=rate, file=str(path)
    )


def robot_preset(value):
    """The preset called ``value``, or the robot of the robot file at ``value``.

    Raises
    ------
    InvalidInput
        For a value that is neither, or a file that is refused (one line).
    """
    if value in PRESETS:
        return PRESETS[value]
    path = Path(value)
    if not path.exists():
        raise InvalidInput(
            f"--robot {value!r} is neither a preset ({', '.join(PRESETS)}) nor an existing robot "
            "file; `deltactl robot show --robot industrial > mine.toml` starts one"
        )
    return load_robot_file(path)


def robot_toml(pre):
    """The robot file of a preset (or a file's robot): preset, parameters, [sensing]."""
    s, num = pre.sensing, robot_file.toml_number
    lines = [
        "# a deltactl robot file (SI units; keys left out keep the preset's values)",
        f'preset = "{pre.name}"  # the values, task and gains the file starts from',
        "",
        pre.params.to_toml(),
        "[sensing]",
        f'mode = "{pre.mode}"  # "continuous": the law inside the ODE; "sampled": zero-order hold',
        f"control_rate = {num(float(pre.control_rate))}  # Hz, in the sampled mode",
        f"encoder_counts = {s.encoder_counts or 0}  # per motor revolution; 0: exact angles",
        f"noise = {robot_file.toml_number(s.noise)}  # rad, standard deviation of the angle noise",
        f"velocity_cutoff = {num(s.velocity_cutoff or 0.0)}  # Hz, velocity filter; 0: none",
        f"delay = {s.delay}  # control periods between measurement and torque",
        f"seed = {s.seed}  # of the angle noise",
        "",
    ]
    return "\n".join(lines)
