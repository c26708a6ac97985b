"""The pick-and-place path: vertical up, across, vertical down, with corners rounded above the lift height.

Coordinates are the base frame's (m, **z down**): a point is *higher* when its z is
smaller.  From the pick point the path rises vertically to the lift plane
``z_lift = min(z_pick, z_place) - lift``, turns through a corner that stays above that
plane, runs horizontally ``blend`` above it, and comes down the same way onto the place
point.  Each corner is a quintic Bezier curve tangent to both segments with zero
curvature at its ends (so the path's curvature, and a time law's acceleration, are
continuous: a finite jerk).  Its control points (:data:`CORNER_SHAPE`) trade the peak
curvature, 1.17/blend (a circular arc has 1/blend; it sets the centripetal acceleration),
against the peak rate of change of the curvature along the path, 7.1/blend^2 (it sets the
jerk; the shape of least peak curvature, 1.03/blend, changes it at 64/blend^2).

The clearance rule (:func:`clearance_violation`): wherever the platform is more than
:data:`XY_TOLERANCE` horizontally from both the pick and the place point, it must be at
or above ``z_lift``.  The corners leave the vertical segments exactly at ``z_lift`` and
only rise while turning, so the path keeps the rule with no tolerance at all.
"""

import math

import numpy as np

from deltactl.errors import InvalidInput

__all__ = ["Path", "XY_TOLERANCE", "clearance_violation", "CORNER_SHAPE"]

#: Horizontal distance (m) from the pick or place point within which the platform counts as over it.
XY_TOLERANCE = 1e-3
#: The corner's inner control points as fractions of its size (see the module's docstring).
CORNER_SHAPE = (0.3, 0.6)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


def clearance_violation(x, pick, place, z_lift):
    """How far (m) each point of ``x`` (N, 3) is below the lift plane while away from both ends (0 if not).

    A point more than :data:`XY_TOLERANCE` horizontally from ``pick`` and from ``place``
    must satisfy ``z <= z_lift`` (z down); the result is ``max(z - z_lift, 0)`` there.
    """
    x = np.atleast_2d(np.asarray(x, float))
    away = np.ones(len(x), bool)
    for end in (pick, place):
        away &= np.hypot(x[:, 0] - end[0], x[:, 1] - end[1]) > XY_TOLERANCE
    return np.where(away, np.maximum(x[:, 2] - z_lift, 0.0), 0.0)


class _Line:
    def __init__(self, a, b):
        self.a, self.d = np.asarray(a, float), np.asarray(b, float) - np.asarray(a, float)
        self.length = float(np.linalg.norm(self.d))
        self.u = self.d / self.length

    def at(self, s):
        """Point, unit tangent and curvature vector at arc lengths ``s`` (n,) from its start."""
        n = len(s)
        return self.a + s[:, None] * self.u, np.tile(self.u, (n, 1)), np.zeros((n, 3))


class _Corner:
    """A quintic Bezier from ``a`` (leaving along ``t0``) to ``b`` (arriving along ``t1``), arc-length evaluated."""

    def __init__(self, a, t0, b, t1, size):
        c1, c2 = CORNER_SHAPE
        self.P = np.array([a, a + c1 * size * t0, a + c2 * size * t0, b - c2 * size * t1, b - c1 * size * t1, b])
        self.D1 = 5 * np.diff(self.P, axis=0)
        self.D2 = 4 * np.diff(self.D1, axis=0)
        edges = np.linspace(0.0, 1.0, 65)
        self._edges = edges
        self._cum = np.concatenate([[0.0], np.cumsum(self._arc(edges[:-1], edges[1:]))])
        self.length = float(self._cum[-1])

    @staticmethod
    def _bernstein(coef, sig):
        n = len(coef) - 1
        b = np.array([math.comb(n, k) * sig ** k * (1 - sig) ** (n - k) for k in range(n + 1)])  # (n+1, m)
        return b.T @ coef

    def _speed(self, sig):
        return np.linalg.norm(self._bernstein(self.D1, np.atleast_1d(sig)), axis=1)

    def _arc(self, lo, hi):
        """Arc lengths between parameters ``lo`` and ``hi`` (arrays; 8-point Gauss-Legendre)."""
        mid, half = (hi + lo) / 2, (hi - lo) / 2
        nodes = (mid[:, None] + half[:, None] * _GL_X).ravel()
        return half * (self._speed(nodes).reshape(-1, len(_GL_X)) @ _GL_W)

    def _sigma(self, s):
        """The Bezier parameter at arc lengths ``s`` (Newton on the arc-length integral, to ~1e-15)."""
        k = np.clip(np.searchsorted(self._cum, s) - 1, 0, len(self._edges) - 2)
        lo = self._edges[k]
        sig = lo + (s - self._cum[k]) / (self._cum[k + 1] - self._cum[k]) * (self._edges[k + 1] - lo)
        for _ in range(6):
            arc = self._cum[k] + self._arc(lo, sig)
            sig = np.clip(sig - (arc - s) / self._speed(sig), 0.0, 1.0)
        return sig

    def at(self, s):
        sig = self._sigma(np.clip(s, 0.0, self.length))
        p, d1, d2 = (self._bernstein(c, sig) for c in (self.P, self.D1, self.D2))
        v2 = np.einsum("ij,ij->i", d1, d1)[:, None]
        tangent = d1 / np.sqrt(v2)
        curvature = (d2 - d1 * np.einsum("ij,ij->i", d1, d2)[:, None] / v2) / v2
        return p, tangent, curvature


class Path:
    """The path from ``pick`` to ``place`` (m) over the lift plane, parameterised by arc length.

    Parameters
    ----------
    pick, place : array_like, (3,)
        End points (m, z down).
    lift : float
        Height (m) of the lift plane above the higher of the two ends.
    blend : float
        Size of each corner (m): it turns within ``blend`` horizontally and rises ``blend`` above
        the lift plane, where the horizontal segment runs.

    Attributes
    ----------
    length : float
        Arc length (m).
    z_lift : float
        The lift plane (m, z down).
    corners : tuple of float
        Arc lengths (m) where the first corner starts and the second one ends (the tops of the
        vertical segments).

    Raises
    ------
    InvalidInput
        If the ends are closer horizontally than the two corners need (``2 blend``).
    """

    def __init__(self, pick, place, lift, blend):
        self.pick, self.place = np.asarray(pick, float), np.asarray(place, float)
        self.lift, self.blend = float(lift), float(blend)
        across = self.place[:2] - self.pick[:2]
        dist = float(np.hypot(*across))
        if dist <= 2 * blend + 1e-6:
            raise InvalidInput(f"pick and place are {dist * 1e3:.1f} mm apart horizontally; the path's corners "
                               f"need more than {2e3 * blend:.1f} mm: move them apart")
        self.z_lift = float(min(self.pick[2], self.place[2]) - lift)
        a = np.array([*across / dist, 0.0])
        up = np.array([0.0, 0.0, -1.0])
        top0, top1 = np.array([*self.pick[:2], self.z_lift]), np.array([*self.place[:2], self.z_lift])
        b0, b1 = top0 + blend * (a + up), top1 + blend * (up - a)
        self.segments = [_Line(self.pick, top0), _Corner(top0, up, b0, a, blend), _Line(b0, b1),
                         _Corner(b1, a, top1, -up, blend), _Line(top1, self.place)]
        self._starts = np.concatenate([[0.0], np.cumsum([g.length for g in self.segments])])
        self.length = float(self._starts[-1])
        self.corners = (float(self._starts[1]), float(self._starts[4]))
        self.direction = a

    def __call__(self, s):
        """Point (m), tangent ``dx/ds`` and ``d2x/ds2`` (1/m) at arc lengths ``s`` (N,), each (N, 3)."""
        s = np.clip(np.atleast_1d(np.asarray(s, float)), 0.0, self.length)
        out = [np.empty((len(s), 3)) for _ in range(3)]
        k = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.segments) - 1)
        for i, seg in enumerate(self.segments):
            sel = k == i
            if sel.any():
                for o, v in zip(out, seg.at(s[sel] - self._starts[i])):
                    o[sel] = v
        return tuple(out)

    def sample(self, n=2001):
        """``n`` points (m) evenly spaced in arc length, (n, 3)."""
        return self(np.linspace(0.0, self.length, n))[0]
