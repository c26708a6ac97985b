"""The baselines: the path time-scaled along its arc length, and the shortest duration meeting the limits.

A time law ``lambda(tau)``, ``tau = t / T``, takes the arc length from 0 to the path's
length ``L``, ``s(t) = L lambda(t / T)``, at rest at both ends:

- ``polynomial``: ``35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`` (the 4-5-6-7 polynomial: zero
  velocity, acceleration and jerk at both ends);
- ``cycloidal``: ``tau - sin(2 pi tau) / (2 pi)`` (zero velocity and acceleration at the ends).

:func:`shortest_duration` finds, by bisection on the dynamics, the shortest ``T`` whose
motion keeps every joint torque (compiled inverse dynamics, payload included), joint rate
and joint jerk within :data:`~deltactl.planning.task.PLANNING_FRACTION` of the limits at
:data:`CHECK_SAMPLES` instants of the leg.
"""

import math

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.planning.motion import Leg, joint_motion, torques
from deltactl.planning.task import PLANNING_FRACTION

__all__ = ["LAWS", "BaselineLeg", "limit_ratio", "shortest_duration", "CHECK_SAMPLES", "BISECTION_RTOL"]

#: Instants (evenly spaced over the leg) at which a baseline's limits are checked during the bisection.
CHECK_SAMPLES = 1201
#: Relative width of the final bracket of the bisection.
BISECTION_RTOL = 1e-5


def _polynomial(tau):
    t2 = tau * tau
    s = t2 * t2 * (35 - 84 * tau + 70 * t2 - 20 * t2 * tau)
    ds = t2 * tau * (140 - 420 * tau + 420 * t2 - 140 * t2 * tau)
    dds = t2 * (420 - 1680 * tau + 2100 * t2 - 840 * t2 * tau)
    return s, ds, dds


def _cycloidal(tau):
    w = 2 * math.pi
    return tau - np.sin(w * tau) / w, 1 - np.cos(w * tau), w * np.sin(w * tau)


#: Time laws by name: ``tau -> (lambda, dlambda/dtau, d2lambda/dtau2)``.
LAWS = {"polynomial": _polynomial, "cycloidal": _cycloidal}


class BaselineLeg(Leg):
    """The path traversed by a time law in ``duration`` seconds (``reverse``: from its end to its start).

    Parameters
    ----------
    robot : Delta
        Geometry for the joint motion (inverse kinematics and its rates).
    path : deltactl.planning.path.Path
    law : {"polynomial", "cycloidal"}
    duration : float
        s.
    reverse : bool
        Traverse the path from place to pick.
    """

    def __init__(self, robot, path, law, duration, reverse=False):
        self.robot, self.path, self.law = robot, path, law
        self.duration, self.reverse = float(duration), bool(reverse)

    def platform(self, t):
        """Platform point, velocity and acceleration (N, 3) at times ``t`` (s), in m, m/s, m/s^2."""
        tau = np.clip(np.atleast_1d(np.asarray(t, float)) / self.duration, 0.0, 1.0)
        lam, dlam, ddlam = LAWS[self.law](tau)
        L, T = self.path.length, self.duration
        s, ds, dds = L * lam, L * dlam / T, L * ddlam / T ** 2
        sign = 1.0
        if self.reverse:
            s, sign = L - s, -1.0
        x, d1, d2 = self.path(s)
        return x, sign * ds[:, None] * d1, d2 * ds[:, None] ** 2 + sign * dds[:, None] * d1

    def joints(self, t):
        th, dth, ddth, _ = joint_motion(self.robot, *self.platform(t))
        return th, dth, ddth


def limit_ratio(robot, leg, limits, samples=CHECK_SAMPLES):
    """The largest of ``|u|/torque``, ``|dtheta|/speed``, ``|jerk|/jerk`` limit over ``samples`` instants of ``leg``.

    The jerk is the difference of the joint accelerations between neighbouring instants over
    their spacing.  Returns ``(ratio, {"torque": r, "speed": r, "jerk": r})``; ``ratio <= 1``
    means the leg meets every limit.
    """
    t = np.linspace(0.0, leg.duration, samples)
    th, dth, ddth = leg.joints(t)
    u = torques(robot, th, dth, ddth)
    jerk = np.diff(ddth, axis=0) / (t[1] - t[0])
    parts = {"torque": np.max(np.abs(u)) / limits.torque, "speed": np.max(np.abs(dth)) / limits.speed,
             "jerk": np.max(np.abs(jerk)) / limits.jerk}
    return max(parts.values()), parts


def shortest_duration(robot, path, law, limits, reverse=False, guess=0.3):
    """The shortest duration (s) of the baseline leg that meets ``limits`` (to the planning fraction), by bisection.

    The bracket starts at ``guess`` and is widened by factors of 2 until its upper end
    meets the limits and its lower end does not; it is then halved until its width is
    :data:`BISECTION_RTOL` of the duration.  The upper end is returned: it meets the limits.

    Raises
    ------
    InvalidInput
        If no duration up to a minute meets the limits (e.g. the static torque exceeds them).
    """
    def ok(T):
        return limit_ratio(robot, BaselineLeg(robot, path, law, T, reverse), limits)[0] <= PLANNING_FRACTION

    hi = guess
    while not ok(hi):
        hi *= 2
        if hi > 60:
            raise InvalidInput(f"no {law} motion of up to 60 s along the path meets the limits "
                               f"(torque {limits.torque:g} N m, speed {limits.speed:g} rad/s, "
                               f"jerk {limits.jerk:g} rad/s^3)")
    lo = hi / 2
    while ok(lo):
        hi, lo = lo, lo / 2
    while hi - lo > BISECTION_RTOL * hi:
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi
