"""Option parsing shared by the commands: numbers, gains, robots, and the run options of simulate/compare."""

import argparse
import dataclasses
import math
import re

from deltactl.contract import GAINS, PARAM_NAMES, PLANT_FIELDS
from deltactl.control.controllers import DEFAULT_ARCTAN_C
from deltactl.errors import InvalidInput

__all__ = ["Parser", "UsageError", "number", "integer", "gain", "robot_params", "add_run_options", "SENSING_OPTIONS",
           "GAIN_OPTIONS", "ROBOT_HELP", "robot_preset", "add_tracking_options", "tracking_options"]

#: The help of every ``--robot``: a preset's name or a robot file.
ROBOT_HELP = ("the robot: a preset (paper, default; industrial: an Autonox24 RL5 Delta with "
              "gears, friction, a torque limit, encoders and 2 kHz control with delay) or a "
              "robot file (TOML; deltactl robot show)")


def robot_preset(value):
    """The :class:`~deltactl.simulation.presets.Preset` of ``--robot`` (a name or a robot file)."""
    from deltactl.simulation.robot_spec import robot_preset as resolve

    return resolve(value)

#: Gain options of simulate/compare: the controllers that take them and the field they set.
GAIN_OPTIONS = {
    "Kp": (("ctc", "pd"), "Kp"), "Kd": (("ctc", "pd"), "Kd"),
    "Lambda": (("smc", "nnsmc", "actc"), "Lambda"), "Kpd": (("smc", "nnsmc"), "Kpd"),
    "Ks": (("smc",), "Ks"), "eta": (("nnsmc",), "eta"), "gamma": (("nnsmc",), "gamma"),
    "rbf_width": (("nnsmc",), "rbf_width"), "rbf_centre": (("nnsmc",), "rbf_centre"),
    "KD": (("actc",), "KD"), "Gamma": (("actc",), "Gamma"), "adapt_limit": (("actc",), "adapt_limit"),
}
GAIN_HELP = {"adapt_limit": "actc: commanded torque (N m) above which the estimates hold (anti-windup); "
                           "default the model's torque limit, inf: never"}


def _gain_shape(owners, field):
    """How many values a gain takes, for --help: one, or one per joint, or one per parameter."""
    n = dict(GAINS[owners[0]])[field]
    return "one value" if n == 1 else "one value or a,b,c" if n == 3 else f"one value or {n}, comma-separated"


#: Sensing options of simulate/compare and the field of :class:`deltactl.control.sensing.Sensing` they set.
SENSING_OPTIONS = {"encoder_counts": "encoder_counts", "noise": "noise", "velocity_cutoff": "velocity_cutoff",
                   "delay": "delay", "seed": "seed"}


_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


class UsageError(Exception):
    """A command line argparse cannot parse (one line, exit code 2)."""


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2, and an option is its full name.

    Prefix matching is off (``allow_abbrev=False``) for the command and every sub-command: with it,
    ``--robot`` of a command that only has ``--robot-param`` would silently mean the latter.
    """

    def __init__(self, *args, **kwargs):
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)
        # A value starting with a minus sign is a value, not an option: argparse only knows plain
        # negative numbers, so ``--payload -1:0`` or ``--home -0.1,0,0.7`` would be refused with
        # "expected one argument" (no option of deltactl looks like a number).
        self._negative_number_matcher = _NEGATIVE_VALUE

    def error(self, message):
        raise UsageError(f"{message} (see `{self.prog} --help`)")


def number(text):
    """A float option (range checks belong to the validators the values reach)."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def integer(text):
    """An int option as typed: ``1000``, or a whole number such as ``1e8``."""
    try:
        return int(text)
    except ValueError:
        pass
    v = number(text)
    if not (math.isfinite(v) and v.is_integer()):
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
    return int(v)


def gain(text):
    """One value, or one per joint (``a,b,c``) or per parameter: the controller checks how many."""
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number or a list a,b,c") from None
    return vals[0] if len(vals) == 1 else vals


#: The robot's parameters ``--robot-param`` can set: the entries of ``p`` and the plant's fields.
ROBOT_PARAM_NAMES = PARAM_NAMES + tuple(f.name for f in PLANT_FIELDS)


def robot_params(items, base=None):
    """Params from ``NAME=VALUE`` overrides of ``base`` (default: the paper's robot)."""
    from deltactl.model.params import Params

    changes = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in ROBOT_PARAM_NAMES:
            raise InvalidInput(f"--robot-param {item!r}: give NAME=VALUE with NAME one of "
                               f"{', '.join(ROBOT_PARAM_NAMES)}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise InvalidInput(f"--robot-param {item!r}: {value!r} is not a number") from None
    return dataclasses.replace(base or Params.paper(), **changes)


def add_tracking_options(p):
    """The sampled loop's tracking options (:class:`deltactl.control.tracking.Tracking`)."""
    from deltactl.control.tracking import DEFAULT_OBSERVER_ACCEL, FEEDFORWARD, PREDICTION, VELOCITY

    a = p.add_argument
    a("--feedforward", choices=FEEDFORWARD, default=None,
      help="sampled mode: model: the law on the reference averaged over the period its torque "
           "acts in, plus the feedback about it (default off)")
    a("--prediction", choices=PREDICTION, default=None,
      help="sampled mode: model: feedback on the state predicted over the delay on the "
           "controllers' model, with the reference at that time (default off)")
    a("--velocity-estimate", choices=VELOCITY, default=None,
      help="sampled mode: the rates the law sees: the filtered difference, or a model-based "
           "observer (steady-state Kalman gain) on the measured angles (default filter)")
    a("--observer-accel", type=number, default=None, metavar="RAD_S2",
      help="the observer's unpredicted acceleration, standard deviation, rad/s^2 "
           f"(default {DEFAULT_OBSERVER_ACCEL:g})")


def tracking_options(args):
    """The :class:`~deltactl.control.tracking.Tracking` of the command line, and whether any
    option was given."""
    from deltactl.control.tracking import DEFAULT_OBSERVER_ACCEL, Tracking

    given = [o for o in ("feedforward", "prediction", "velocity_estimate", "observer_accel")
             if getattr(args, o) is not None]
    return Tracking(feedforward=args.feedforward or "off", prediction=args.prediction or "off",
                    velocity=args.velocity_estimate or "filter",
                    observer_accel=DEFAULT_OBSERVER_ACCEL if args.observer_accel is None
                    else args.observer_accel), given


def add_run_options(p):
    """The options of ``simulate`` and ``compare`` (those left unset take the ``--robot`` preset's values)."""
    a = p.add_argument
    a("--robot", default="paper", metavar="NAME|FILE",
      help=ROBOT_HELP + "; with its task, gains and conditions")
    a("--duration", type=number, default=2.0, help="simulated time, s (default 2)")
    a("--mismatch", type=number, default=None,
      help="controllers' masses and inertias = robot's x this (default 1.3; not with --model)")
    a("--model", metavar="FILE", help="the controllers' model as a robot file (e.g. identify's "
      "robot.toml), in place of the robot x --mismatch")
    a("--no-disturbance", action="store_true", help="switch the joint disturbance off")
    a("--disturbance-scale", type=number, default=None,
      help="amplitude of [sin 20t, cos 20t, sin 20t] N m (default: the robot's, 1 for the paper's)")
    a("--h", type=number, default=1e-4, help="RK4 step, s (default 1e-4)")
    a("--mode", choices=("continuous", "sampled"), default=None,
      help="control law inside the ODE or zero-order hold (default: the robot's, continuous for the paper's)")
    a("--control-rate", type=number, default=None,
      help="sampled-mode control rate, Hz (default: the robot's, 1000 for the paper's)")
    a("--encoder-counts", type=integer, default=None, metavar="N",
      help="sampled mode: encoder counts per motor revolution (joint resolution 2 pi/(N gear_ratio))")
    a("--noise", type=number, default=None, metavar="RAD", help="sampled mode: angle noise, standard deviation")
    a("--velocity-cutoff", type=number, default=None, metavar="HZ",
      help="sampled mode: cut-off of the velocity estimate from the measured angles")
    a("--delay", type=integer, default=None, metavar="PERIODS",
      help="sampled mode: control periods between measurement and torque")
    a("--seed", type=integer, default=None, help="seed of the angle noise")
    add_tracking_options(p)
    a("--output-rate", type=number, default=1000.0, help="rate of the written samples, Hz (default 1000)")
    a("--switching", choices=("sgn", "arctan"), default="sgn",
      help="SMC switching function (default sgn, as eq. 17 prints it)")
    a("--arctan-c", type=number, default=DEFAULT_ARCTAN_C, help=f"c of (2/pi) atan(c s) (default {DEFAULT_ARCTAN_C:g})")
    a("--nn-form", choices=("paper", "textbook"), default="paper",
      help="NN-SMC weight term (1+eta) W sigma as printed, or W sigma")
    a("--robot-param", metavar="NAME=VALUE", action="append", default=[],
      help=f"change one of the robot's parameters ({', '.join(ROBOT_PARAM_NAMES)}; SI units); repeatable. "
           "The controllers' model is this robot x --mismatch")
    a("--trajectory", metavar="CSV", help="platform path t,x,y,z at a fixed rate (default: the paper's circle)")
    for name, (owners, field) in GAIN_OPTIONS.items():
        a(f"--{name.replace('_', '-')}", dest=name, type=gain, metavar="G",
          help=GAIN_HELP.get(name, f"gain of {'/'.join(owners)} ({_gain_shape(owners, field)})"))
    a("--force", action="store_true", help="replace results already in --out (only files deltactl wrote)")
    a("--report", action="store_true", help="also write --out/report.html (one self-contained page, with the "
      "animation)")
