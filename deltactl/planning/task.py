"""A pick-and-place task: the robot, its payload and limits, the pick and place points and the lift; checked.

The standard cycle (:func:`make_task` with no points): up :data:`STANDARD_LIFT`, across
:data:`STANDARD_ACROSS` along x, down, and back; pick and place symmetric about the
workspace's axis (x = y = 0) on the robot's working plane :data:`WORKING_HEIGHT` (the plane
of its preset task, where its workspace is wide and far from singularities).

:func:`check_task` refuses, each in one line: a pick or place point out of reach or within
:data:`SINGULARITY_THRESHOLD` of a singularity; a path whose top leaves the workspace (a lift
it cannot hold); a torque limit below the torque that holds the platform and payload at rest
somewhere on the path (:meth:`deltactl.Delta.equilibrium_torque`).
"""

import dataclasses
import math

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.model.delta import SINGULARITY_THRESHOLD
from deltactl.planning.motion import joint_motion, torques
from deltactl.planning.path import Path
from deltactl.simulation.presets import Preset, preset
from deltactl.validation import finite_vector3, nonnegative, positive

__all__ = ["Limits", "Task", "make_task", "check_task", "WORKING_HEIGHT", "STANDARD_ACROSS", "STANDARD_LIFT",
           "PAPER_TORQUE_LIMIT", "SINGULARITY_THRESHOLD", "PATH_SAMPLES", "PLANNING_FRACTION",
           "DEFAULT_TORQUE_MARGIN"]

#: The working plane of each robot (m below the base): the plane of its preset's task (a circle).
WORKING_HEIGHT = {"paper": 0.7, "industrial": 1.1}
#: The standard cycle: across (m) between pick and place, and the lift (m) at both ends.
STANDARD_ACROSS, STANDARD_LIFT = 0.305, 0.025
#: An *estimate* of the paper's robot's torque limit (N m); the paper gives none (its robot's is infinite).
#: The industrial preset's 400 N m is 8.23 times the peak torque of its own task by inverse dynamics (48.6 N m,
#: the 0.2 m circle at 1 rev/s); the same headroom over the paper's task (its circle: 4.93 N m) gives 40.6 N m,
#: rounded to 40.  It also covers every torque the paper's study applies (SMC's peak, 36.5 N m).
PAPER_TORQUE_LIMIT = 40.0
#: Largest torque limit accepted, as a multiple of the largest torque holding the platform at rest
#: on the path: the cycle time falls as 1/sqrt(limit), and at 200 x (533 N m on the paper's robot)
#: the optimal cycle takes 64 ms, 65 samples at 1 kHz, whose open-loop replay stays within 4.7e-5 m
#: of the 1e-4 m allowed; at 1500 x (4000 N m) the polynomial cycle's replay misses by 6.4e-4 m.
MAX_TORQUE_RATIO = 200.0
#: Points per metre at which the path is checked against the workspace, singularities and static torque.
PATH_SAMPLES = 5000
#: Every method plans to this fraction of each limit, so that the motion between the instants the planner
#: checks (and its solver's tolerances) stays within the limit; every plan is then verified at the limit itself.
PLANNING_FRACTION = 1 - 1e-3
#: The fraction of the torque limit a plan leaves free for feedback (``--torque-margin``).  A plan
#: at the limit leaves the controller nothing to correct with: every controller tracking one
#: saturates (docs/planning.md).  0.2 keeps 80 N m of the industrial robot's 400 N m free, which
#: covers the torque of a 20 % error in masses and inertias on the inertial part, and costs about
#: 1 - sqrt(0.8) = 11 % of the rate where the torque is inertial (the cycle time scales as
#: 1/sqrt(torque)): the default plan keeps 89 % of the minimum-time rate (docs/planning.md).
DEFAULT_TORQUE_MARGIN = 0.2


@dataclasses.dataclass(frozen=True)
class Limits:
    """Joint limits of a plan: torque (N m), rate (rad/s), jerk (rad/s^3); ``inf`` for none."""

    torque: float
    speed: float = math.inf
    jerk: float = math.inf

    def describe(self):
        """JSON-ready: ``None`` for no limit."""
        return {k: (v if math.isfinite(v) else None) for k, v in dataclasses.asdict(self).items()}


@dataclasses.dataclass(frozen=True)
class Task:
    """A pick-and-place task.

    Attributes
    ----------
    robot : str
        The preset's name.
    params : Params
        The robot with the payload and the planner's torque limit.
    pick, place : ndarray, (3,)
        m, z down.
    lift : float
        m above the higher end.
    limits : Limits
    torque_limit_source : str
        Where the torque limit comes from: the preset, the paper-robot estimate, or the user.
    robot_file : str or None
        The robot file the robot was read from, if any.
    torque_margin : float
        The fraction of the robot's torque limit (``params.torque_limit``) kept free: the plan's
        torques stay within ``limits.torque = (1 - torque_margin) * params.torque_limit``.
    """

    robot: str
    params: object
    pick: np.ndarray
    place: np.ndarray
    lift: float
    limits: Limits
    torque_limit_source: str
    robot_file: str | None = None
    torque_margin: float = 0.0

    @property
    def payload(self):
        """kg."""
        return self.params.payload

    def path(self):
        """The baselines' path: vertical, corners of the lift's size (at most a quarter of the way across),
        horizontal, corners, vertical."""
        across = float(np.hypot(*(self.place[:2] - self.pick[:2])))
        return Path(self.pick, self.place, self.lift, blend=min(self.lift, across / 4))

    def describe(self):
        """JSON-ready."""
        return {"robot": self.robot, "pick_m": self.pick.tolist(), "place_m": self.place.tolist(),
                "lift_m": self.lift, "payload_kg": self.payload, "limits": self.limits.describe(),
                "torque_limit_source": self.torque_limit_source,
                "torque_margin": self.torque_margin}


def _limit(value, name, default=math.inf):
    return default if value is None else positive(value, name)


def make_task(robot="paper", pick=None, place=None, lift=STANDARD_LIFT, payload=None,
              torque_limit=None,
              speed_limit=None, jerk_limit=None, torque_margin=DEFAULT_TORQUE_MARGIN):
    """The task, validated (values only: :func:`check_task` checks it against the robot).

    Parameters
    ----------
    robot : {"paper", "industrial"} or Preset
        A preset's name, or a preset (a robot file's:
        :func:`deltactl.simulation.robot_spec.robot_preset`).
    pick, place : array_like (3,), optional
        m; default the standard cycle on the robot's working plane.
    lift : float
        m, > 0.
    payload : float, optional
        kg, >= 0; default the robot's own (0 for the presets).
    torque_limit : float, optional
        N m; default the robot's own (the paper's robot: the estimate :data:`PAPER_TORQUE_LIMIT`).
    speed_limit, jerk_limit : float, optional
        rad/s and rad/s^3; default none.
    torque_margin : float
        Fraction of the torque limit kept free for feedback, 0 <= F < 1 (default
        :data:`DEFAULT_TORQUE_MARGIN`; 0: the minimum-time plan at the limit).

    Raises
    ------
    InvalidInput
        One line naming the value.
    """
    pre = robot if isinstance(robot, Preset) else preset(robot)
    robot = pre.name
    payload = pre.params.payload if payload is None else payload
    lift, payload = positive(lift, "lift"), nonnegative(payload, "payload")
    z = WORKING_HEIGHT[robot]
    pick = np.array([-STANDARD_ACROSS / 2, 0.0, z]) if pick is None else finite_vector3(pick, "pick")
    place = np.array([STANDARD_ACROSS / 2, 0.0, z]) if place is None else finite_vector3(place, "place")
    if torque_limit is not None:
        source, limit = "given", positive(torque_limit, "torque limit")
    elif math.isfinite(pre.params.torque_limit):
        source = f"the robot file {pre.file}" if pre.file else f"the {robot} preset"
        limit = pre.params.torque_limit
    else:
        source, limit = "estimate: 8.23 x the peak torque of the paper's task (deltactl.planning.task)", \
            PAPER_TORQUE_LIMIT
    margin = nonnegative(torque_margin, "torque margin")
    if margin >= 1:
        raise InvalidInput(f"torque margin={torque_margin!r} must be below 1 (a fraction of the "
                           "torque limit)")
    limits = Limits((1 - margin) * limit, _limit(speed_limit, "speed limit"),
                    _limit(jerk_limit, "jerk limit"))
    params = dataclasses.replace(pre.params, payload=payload, torque_limit=limit)
    return Task(robot, params, pick, place, lift, limits, source, pre.file, margin)


def _where(x):
    return "(" + ", ".join(f"{v:.4g}" for v in x) + ") m"


def _check_point(robot, name, x, task):
    try:
        theta = robot.ik(x)
    except InvalidInput:
        raise InvalidInput(f"{name} {_where(x)} is outside the workspace of the {task.robot} robot") from None
    m = float(np.min(robot.singularity_measures(theta)))
    if m < SINGULARITY_THRESHOLD:
        raise InvalidInput(f"{name} {_where(x)} is within {SINGULARITY_THRESHOLD} of a singularity "
                           f"(measure {m:.3f}): choose a point nearer the workspace's centre")


def check_task(robot, task):
    """Refuse a task the robot cannot do (see the module's docstring); return its baseline :class:`Path`.

    Raises
    ------
    InvalidInput
        One line naming the point or the limit at fault and what to change.
    """
    for name, x in (("pick point", task.pick), ("place point", task.place)):
        _check_point(robot, name, x, task)
    path = task.path()
    n = max(200, int(PATH_SAMPLES * path.length))
    x = path.sample(n)
    zero = np.zeros_like(x)
    theta, _, _, sing = joint_motion(robot, x, zero, zero)
    out = ~np.all(np.isfinite(theta), axis=1)
    low = ~out & (sing < SINGULARITY_THRESHOLD)
    if out.any() or low.any():
        k = int(np.argmax(out | low))
        why = "leaves the workspace" if out[k] else f"passes within {SINGULARITY_THRESHOLD} of a singularity"
        raise InvalidInput(f"the path over a lift of {task.lift * 1e3:g} mm {why} at {_where(x[k])}: "
                           "lower --lift or move the pick and place points")
    hold = np.max(np.abs(torques(robot, theta, zero, zero)), axis=1)
    k = int(np.argmax(hold))
    if hold[k] >= task.limits.torque:
        what = f"a torque limit of {task.limits.torque:g} N m"
        if task.torque_margin:
            what = (f"the torque limit less its margin ({task.params.torque_limit:g} N m less "
                    f"{100 * task.torque_margin:g} %: {task.limits.torque:.4g} N m)")
        more = ", lower --torque-margin" if task.torque_margin else ""
        raise InvalidInput(f"{what} cannot hold the platform with {task.payload:g} kg of payload "
                           f"at rest at {_where(x[k])} (it needs {hold[k]:.3g} N m): raise "
                           f"--torque-limit{more} or lower --payload")
    if task.limits.torque > MAX_TORQUE_RATIO * hold[k]:
        raise InvalidInput(f"a torque limit of {task.limits.torque:g} N m is over "
                           f"{MAX_TORQUE_RATIO:g} times the {hold[k]:.3g} N m that holds the "
                           "platform on the path: no motor reaches it, and a cycle that fast is "
                           "too short to sample at 1 kHz and verify; give --torque-limit at most "
                           f"{MAX_TORQUE_RATIO * hold[k]:.4g}")
    return path
