"""Desired platform trajectories: ``traj(t) -> (x, dx, ddx)``, each (N, 3), in m, m/s, m/s^2.

The joint reference they imply is computed (and checked against the workspace
and the singularities) by :func:`deltactl.simulation.joint_reference.joint_reference`.
"""

import numpy as np

from deltactl.contract import paper_circle
from deltactl.errors import InvalidInput, InvalidType
from deltactl.validation import positive, real

__all__ = ["Trajectory", "PaperCircle", "CallableTrajectory", "as_trajectory"]


class Trajectory:
    """Base class: ``traj(t) -> (x, dx, ddx)`` for an array of times."""

    name = "trajectory"

    def __call__(self, t):
        raise NotImplementedError

    def describe(self):
        """A JSON-ready description, for the record of a run."""
        return {"type": self.name}


class PaperCircle(Trajectory):
    """The paper's circle: ``x = a(1 - cos wt)``, ``y = a sin wt``, ``z = z0``.

    Parameters
    ----------
    radius : float
        ``a`` (m), default 0.3.
    frequency : float
        Revolutions per second, default 1 (``w = 2 pi``).
    z0 : float
        Working height below the base (m), default 0.7.
    """

    name = "paper_circle"

    def __init__(self, radius=0.3, frequency=1.0, z0=0.7):
        self.radius, self.frequency = positive(radius, "radius"), positive(frequency, "frequency")
        self.z0 = real(z0, "z0")

    def __call__(self, t):
        t = np.asarray(t, float)
        return tuple(np.column_stack(c) for c in paper_circle(t, self.radius, self.frequency, self.z0))

    def describe(self):
        return {"type": self.name, "radius": self.radius, "frequency": self.frequency, "z0": self.z0}


class CallableTrajectory(Trajectory):
    """Wrap a user function ``f(t) -> (x, dx, ddx)``.

    ``f`` receives an array of times (N,) and returns three (N, 3) arrays; a function
    written for one scalar time (returning three (3,) arrays) also works.
    """

    name = "callable"

    def __init__(self, f):
        if not callable(f):
            raise InvalidType("trajectory must be callable: f(t) -> (x, dx, ddx)")
        self.f = f

    def __call__(self, t):
        t = np.asarray(t, float)
        try:
            out = _triple(self.f(t), (len(t), 3))
        except (TypeError, ValueError):
            out = None
        if out is None:  # a scalar-time function: evaluate sample by sample
            rows = [_triple(self.f(float(tk)), (3,)) for tk in t]
            if not rows or any(r is None for r in rows):
                raise InvalidInput("trajectory function must return (x, dx, ddx), three real "
                                   "arrays of shape (N, 3) for N times or (3,) for one time")
            out = [np.array([r[i] for r in rows]) for i in range(3)]
        return tuple(out)


def _triple(value, shape):
    """``value`` as three real float arrays of ``shape``, or None if it is not that."""
    try:
        parts = [np.asarray(a) for a in value]
    except (TypeError, ValueError):
        return None
    if len(parts) != 3 or any(a.dtype.kind not in "biuf" or a.shape != shape for a in parts):
        return None
    return [a.astype(float) for a in parts]


def as_trajectory(traj):
    """``traj`` as a :class:`Trajectory`: None is the paper's circle, a callable is wrapped."""
    if traj is None:
        return PaperCircle()
    if isinstance(traj, Trajectory):
        return traj
    return CallableTrajectory(traj)

