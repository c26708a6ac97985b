"""Where the optimal path may go: a box around the pick-place segment, checked against the workspace.

The box is aligned with the horizontal direction from pick to place: ``margin`` beyond
each end and to either side, from the higher end's plane up to ``allowance`` above the
lift plane (z down).  Before it is used, a grid of points over the box must be in reach
and at least :data:`~deltactl.planning.task.SINGULARITY_THRESHOLD` from a singularity; the
first of :data:`CANDIDATES` that passes is taken (the last, the baselines' own box, passes
whenever the baseline path does).
"""

import dataclasses

import numpy as np

from deltactl.planning.motion import joint_motion
from deltactl.planning.task import SINGULARITY_THRESHOLD

__all__ = ["Region", "find_region", "CANDIDATES", "GRID"]

#: ``(margin, allowance)`` (m) tried in order; ``None`` is the corners' size (the baseline path's top).
CANDIDATES = ((0.05, 0.10), (0.02, 0.05), (0.0, None))
#: Grid points along, across and up the box.
GRID = (25, 5, 8)


@dataclasses.dataclass(frozen=True)
class Region:
    """A checked box: along-track ``[lo, hi]`` from the pick (m), cross-track ``[-side, side]``, z ``[top, bottom]``.

    ``origin`` is the pick point, ``direction`` the horizontal unit vector to the place point.
    """

    origin: np.ndarray
    direction: np.ndarray
    along: tuple
    side: float
    top: float
    bottom: float

    def describe(self):
        """JSON-ready."""
        return {"along_m": list(self.along), "side_m": self.side, "z_top_m": self.top, "z_bottom_m": self.bottom}

    def grid(self, shape=GRID):
        """Points (N, 3) over the box."""
        a = np.linspace(*self.along, shape[0])
        c = np.linspace(-self.side, self.side, shape[1]) if self.side > 0 else np.zeros(1)
        z = np.linspace(self.top, self.bottom, shape[2])
        A, C, Z = (v.ravel() for v in np.meshgrid(a, c, z, indexing="ij"))
        normal = np.array([-self.direction[1], self.direction[0], 0.0])
        xy = self.origin[None, :] + A[:, None] * self.direction[None, :] + C[:, None] * normal[None, :]
        return np.column_stack([xy[:, 0], xy[:, 1], Z])


def _usable(robot, region):
    x = region.grid()
    zero = np.zeros_like(x)
    theta, _, _, sing = joint_motion(robot, x, zero, zero)
    return bool(np.all(np.isfinite(theta)) and np.all(sing >= SINGULARITY_THRESHOLD))


def find_region(robot, task, path):
    """The first usable box of :data:`CANDIDATES` for ``task`` (its baseline ``path`` gives the geometry)."""
    across = float(np.hypot(*(task.place[:2] - task.pick[:2])))
    origin = np.array([task.pick[0], task.pick[1], 0.0])
    bottom = float(max(task.pick[2], task.place[2]))
    region = None
    for margin, allowance in CANDIDATES:
        above = path.blend if allowance is None else allowance
        region = Region(origin, path.direction, (-margin, across + margin), margin, path.z_lift - above, bottom)
        if _usable(robot, region):
            return region
    return region  # the baseline's own box: its path is checked already, and so is every plan
