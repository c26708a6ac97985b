"""The joint reference of a platform trajectory, computed in compiled code and checked.

``theta_d = ik(x_d)`` and its rates follow from each leg's loop closure (the
generated ``joint_reference``, no Jacobian inverse).  A trajectory that leaves the
workspace, or comes closer to a singularity than :data:`SINGULARITY_THRESHOLD`, is
refused, naming the first time where it happens.
"""

import dataclasses

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.model.delta import SINGULARITY_THRESHOLD

__all__ = ["JointReference", "joint_reference", "SINGULARITY_THRESHOLD"]



@dataclasses.dataclass
class JointReference:
    """The platform and joint reference at a set of times.

    Attributes
    ----------
    t : (N,) s
    x, dx, ddx : (N, 3) m, m/s, m/s^2
    stacked : (9, N) column-major
        ``[theta_d; dtheta_d; ddtheta_d]`` per sample: the layout of ``ref`` in the
        compiled loops (:data:`deltactl.contract.REFERENCE`).
    min_singularity : float
        Smallest singularity measure over the samples (dimensionless).
    """

    t: np.ndarray
    x: np.ndarray
    dx: np.ndarray
    ddx: np.ndarray
    stacked: np.ndarray
    min_singularity: float

    @property
    def theta(self):
        """(N, 3) rad."""
        return self.stacked[0:3].T

    @property
    def dtheta(self):
        """(N, 3) rad/s."""
        return self.stacked[3:6].T

    @property
    def ddtheta(self):
        """(N, 3) rad/s^2."""
        return self.stacked[6:9].T


def _check_finite(t, arrays):
    for name, a in zip(("position", "velocity", "acceleration"), arrays):
        if a.shape != (len(t), 3):
            raise InvalidInput(f"trajectory {name} has shape {a.shape}, expected ({len(t)}, 3)")
        if np.isfinite(np.add.reduce(a, axis=None)):  # fast path: a sum of finite values that did not overflow
            continue
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise InvalidInput(f"trajectory {name} is not finite at t = {t[k]:.4f} s")


def joint_reference(robot, trajectory, t):
    """The joint reference of ``trajectory`` at times ``t`` (s) for ``robot``'s geometry.

    Raises
    ------
    InvalidInput
        If the trajectory leaves the workspace or nears a singularity (naming the first
        such time), or returns values that are not finite or of the wrong shape.
    """
    t = np.asarray(t, float)
    x, dx, ddx = (np.asarray(a, float) for a in trajectory(t))
    _check_finite(t, (x, dx, ddx))
    n = len(t)
    f = robot.library.batched("joint_reference", n)
    th, dth, ddth, sing = f(x.T, dx.T, ddx.T, robot.params.as_vector())
    stacked = np.asfortranarray(np.vstack([th, dth, ddth]))
    if n and np.isfinite(np.add.reduce(th, axis=None) + np.add.reduce(sing, axis=None)) \
            and sing.min() >= SINGULARITY_THRESHOLD:  # fast path: all reached, none near a singularity
        return JointReference(t, x, dx, ddx, stacked, float(sing.min()))
    # Report whichever comes first: leaving the workspace or nearing a singularity.
    bad = ~np.all(np.isfinite(th), axis=0)
    s_min = np.min(np.where(np.isfinite(sing), sing, np.inf), axis=0)
    low = s_min < SINGULARITY_THRESHOLD
    k_out = int(np.argmax(bad)) if bad.any() else n
    k_low = int(np.argmax(low)) if low.any() else n

    def where(k):
        return f"t = {t[k]:.4f} s (x = {tuple(round(float(v), 4) for v in x[k])} m)"

    if k_low < k_out:
        raise InvalidInput(f"trajectory passes within {SINGULARITY_THRESHOLD} of a singularity at {where(k_low)}")
    if k_out < n:
        raise InvalidInput(f"trajectory leaves the workspace at {where(k_out)}")
    return JointReference(t, x, dx, ddx, stacked, float(np.min(s_min)) if n else np.inf)
