"""Robots and their study tasks: the paper's ideal robot and a realistic industrial Delta.

A :class:`Preset` holds what a study needs besides the controllers: the robot
(:class:`~deltactl.Params`), the controllers' model of it, a task it can do (a
trajectory and a disturbance scale), gains suited to it, and the conditions under
which its controller runs (mode, control rate, sensing).  ``--robot NAME`` on the
command line selects one; explicit options still override each part.

The industrial preset is built from the published data of an Autonox24
RL5-1450-6kg Delta (the CIIRC test bed's parameter files, see the README);
values the source does not publish are estimates, marked in :data:`ESTIMATES`.
"""

import dataclasses
import math

from deltactl.control.sensing import Sensing
from deltactl.model.params import Params
from deltactl.model.robots import ESTIMATES
from deltactl.simulation.trajectories import PaperCircle
from deltactl.validation import choice

__all__ = ["Preset", "PRESETS", "preset", "industrial_params", "ESTIMATES"]

#: The industrial robot: :meth:`Params.industrial` (kept here for the study tasks that name it).
industrial_params = Params.industrial


@dataclasses.dataclass(frozen=True)
class Preset:
    """A robot, the controllers' model of it, its task, gains and running conditions.

    Attributes
    ----------
    name : str
    params : Params
        The robot.
    model_params : callable
        ``model_params(params, mismatch) -> Params``: the controllers' model of a robot.
    trajectory : deltactl.simulation.trajectories.Trajectory
        The task.
    disturbance_scale : float
        Scale of the paper's joint disturbance ``[sin 20t, cos 20t, sin 20t]`` N m.
    gains : dict
        Per controller name, the gain overrides suited to the robot.
    mode : {"continuous", "sampled"}
    control_rate : float
        Hz, in sampled mode.
    sensing : Sensing
    description : str
    file : str or None
        The robot file it was read from (:mod:`deltactl.simulation.robot_spec`), None for a preset.
    """

    name: str
    params: Params
    model_params: object
    trajectory: object
    disturbance_scale: float
    gains: dict
    mode: str
    control_rate: float
    sensing: Sensing
    description: str
    file: str | None = None


def _scaled_model(params, mismatch):
    """The paper's mismatch: masses and inertias x ``mismatch``; drive and friction as the robot's."""
    return params.scaled(mismatch)


def _industrial_model(params, mismatch):
    """Masses and inertias x ``mismatch``; the drive from its datasheet; no friction model (unknown)."""
    return dataclasses.replace(params.scaled(mismatch), coulomb_friction=0.0, damping=0.0)


#: Gains of the industrial preset: the paper's, with the torque gains (SMC's and NN-SMC's Kpd, Ks, gamma;
#: PD's Kp, Kd; adaptive CTC's KD) scaled by the ratio of the robots' smallest mass-matrix eigenvalues
#: along their tasks (1.669 / 0.031 = 54, rounded).  CTC's gains act on accelerations and are kept, as is
#: adaptive CTC's Gamma (x 50 adapts faster but tracks a planned cycle worse: docs/planning.md).
INDUSTRIAL_GAIN_SCALE = 50.0

#: Scale of the paper's disturbance for the industrial task: the ratio of the peak task torques by inverse
#: dynamics (48.6 N m / 4.9 N m, rounded to 10), so the disturbance keeps its relative size.
INDUSTRIAL_DISTURBANCE_SCALE = 10.0

#: One encoder count of the industrial preset's 20-bit encoder at the joint (rad).
_COUNT = 2 * math.pi / (2 ** 20 * 55.0)

PRESETS = {
    "paper": Preset(
        name="paper", params=Params.paper(), model_params=_scaled_model, trajectory=PaperCircle(),
        disturbance_scale=1.0, gains={}, mode="continuous", control_rate=1000.0, sensing=Sensing(),
        description="the paper's robot and study: direct drive, no friction, unlimited torque, exact state"),
    "industrial": Preset(
        name="industrial", params=industrial_params(), model_params=_industrial_model,
        trajectory=PaperCircle(radius=0.2, frequency=1.0, z0=1.1), disturbance_scale=INDUSTRIAL_DISTURBANCE_SCALE,
        gains={"smc": {"Kpd": 10.0 * INDUSTRIAL_GAIN_SCALE, "Ks": 30.0 * INDUSTRIAL_GAIN_SCALE, "arctan_c": 10.0},
               "nnsmc": {"Kpd": 10.0 * INDUSTRIAL_GAIN_SCALE, "gamma": 20.0 * INDUSTRIAL_GAIN_SCALE},
               "pd": {"Kp": 20.0 * INDUSTRIAL_GAIN_SCALE, "Kd": 2.0 * INDUSTRIAL_GAIN_SCALE},
               "actc": {"KD": 10.0 * INDUSTRIAL_GAIN_SCALE}},
        mode="sampled", control_rate=2000.0,
        sensing=Sensing(encoder_counts=2 ** 20, noise=_COUNT, velocity_cutoff=200.0, delay=1, seed=0),
        description="an Autonox24 RL5-1450 Delta: 55:1 gears, Coulomb friction, 400 N m limit, 20-bit "
                    "encoders, 2 kHz control with one period of delay; a 0.2 m circle at 1 rev/s"),
}


def preset(name):
    """The :class:`Preset` called ``name`` (one-line error listing the choices otherwise)."""
    return PRESETS[choice(name, "robot", tuple(PRESETS))]
