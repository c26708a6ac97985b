"""The Delta's geometry as CasADi expressions of ``p``: leg frames, loops, closed-form fk, ik and joint reference.

Frames and signs are those of ``docs/conventions.md``: z points down, leg i's radial
direction ``e_r`` at ``alpha_i = 0, 2 pi/3, 4 pi/3`` and its shoulder axis ``e_t``;
``theta_i = 0`` is the arm horizontal, pointing out; positive ``theta_i`` moves the elbow
down.  The redundant coordinates are ``q = [theta (3), psi (6), x (3)]`` (rad, rad, m).
"""

import casadi as ca

from deltactl.contract import PARAM_NAMES

from .lagrangian import CHART, leg_angles, leg_model, param_symbols
from .to_casadi import to_casadi

__all__ = ["Geometry", "NQ", "TH", "X", "leg_index", "reciprocal"]

#: Number of redundant coordinates.
NQ = 12
#: Slices of ``q``: the joint angles and the platform point.
TH = slice(0, 3)
X = slice(9, 12)


def reciprocal(x):
    """``1 / x`` as a factor to multiply by, so that quotients by ``x`` cost one division.

    CasADi rewrites ``a * (1 / x)`` to ``a / x``; ``copysign(1 / x, x)`` is the same value for
    every ``x`` (NaN stays NaN) and stays a factor.
    """
    return ca.copysign(1 / x, x)


def leg_index(i):
    """Indices of leg ``i``'s ``(theta_i, psi_i1, psi_i2)`` in ``q``."""
    return [i, 3 + 2 * i, 4 + 2 * i]


class Geometry:
    """The robot's frames and kinematic relations for a parameter vector ``p``.

    Parameters
    ----------
    p : casadi.SX
        Parameter vector in ``PARAM_NAMES`` order (a column of symbols).

    Attributes
    ----------
    p : casadi.SX
        The parameter vector.
    P : dict of str to casadi.SX
        Its entries by name (m, kg, kg m^2, m/s^2, N m s/rad).
    frames : list of (casadi.DM, casadi.DM)
        Each leg's ``(e_r, e_t)`` in the base frame.
    z : casadi.DM
        The vertical unit vector (down).
    leg : derive.lagrangian.LegModel
        The symbolic leg model whose expressions this geometry translates.
    inv_L2 : casadi.SX
        ``1 / L2`` (1/m).
    """

    def __init__(self, p):
        self.p = p
        self.P = dict(zip(PARAM_NAMES, ca.vertsplit(self.p)))
        self.frames = []
        for c, s in leg_angles():
            c, s = float(c), float(s)
            self.frames.append((ca.DM([c, s, 0]), ca.DM([-s, c, 0])))
        self.z = ca.DM([0, 0, 1])
        self.leg = leg_model()
        self.psyms = dict(zip(param_symbols(), ca.vertsplit(self.p)))
        self.inv_L2 = reciprocal(self.P["L2"])  # one division: every quotient by L2 multiplies it

    def leg_substitutions(self, q, dq=None):
        """Symbol maps from the leg model's symbols to leg i's entries of ``q`` (and ``dq``) and ``p``.

        Returns
        -------
        list of dict
            One map per leg, for :func:`derive.to_casadi.to_casadi`.
        """
        maps = []
        for i in range(3):
            idx = leg_index(i)
            m = dict(self.psyms)
            m.update({s: q[k] for s, k in zip(self.leg.q, idx)})
            if dq is not None:
                m.update({s: dq[k] for s, k in zip(self.leg.dq, idx)})
            maps.append(m)
        return maps

    def chart_substitutions(self, charts, dq=None):
        """Symbol maps from the leg model's chart values (:data:`derive.lagrangian.CHART`) to each leg's.

        Parameters
        ----------
        charts : list of tuple
            Per leg ``(cos theta_i, sin theta_i, cos psi_i1, sin psi_i1, cos psi_i2, sin psi_i2)``
            (:meth:`angle_charts`, :meth:`rod_charts`).
        dq : casadi.SX, optional
            Redundant rates (12), for the Coriolis terms.

        Returns
        -------
        list of dict
            One map per leg, for :func:`derive.to_casadi.to_casadi`; ``cos`` and ``sin`` of
            ``psi_i1 - theta_i`` come from the chart values by the difference formulas.
        """
        maps = []
        for i, (ct, st, c1, s1, c2, s2) in enumerate(charts):
            m = dict(self.psyms)
            m.update(zip(CHART, (ct, st, c1, s1, c2, s2, c1 * ct + s1 * st, s1 * ct - c1 * st)))
            if dq is not None:
                m.update({s: dq[k] for s, k in zip(self.leg.dq, leg_index(i))})
            maps.append(m)
        return maps

    def angle_charts(self, q):
        """Each leg's chart values, the cosines and sines of its angles in ``q`` (rad)."""
        return [tuple(f(q[k]) for k in leg_index(i) for f in (ca.cos, ca.sin)) for i in range(3)]

    def rods(self, theta, x):
        """Each rod's unit direction ``u_i = (x + r e_r - E_i) / L2`` with the platform at ``x`` (m)."""
        P = self.P
        return [(x + P["r"] * er - self.elbow(theta[i], i)) * self.inv_L2 for i, (er, _) in enumerate(self.frames)]

    def rod_charts(self, theta, x):
        """Each leg's chart values on the loop-closure manifold, read off its rod, and the rods.

        The chart ``u = cos psi2 (cos psi1 e_r + sin psi1 z) + sin psi2 e_t`` with ``|psi2| <=
        pi/2`` gives ``sin psi2 = u . e_t``, ``cos psi2 = sqrt((u . e_r)^2 + u_z^2)`` and
        ``(cos psi1, sin psi1) = (u . e_r, u_z) / cos psi2``: the values of
        :meth:`full_coordinates`' angles without an ``asin``, ``atan2``, ``sin`` or ``cos``.

        Returns
        -------
        charts : list of tuple
            As :meth:`chart_substitutions` takes them.
        u : list of casadi.SX
            :meth:`rods` (3 each).
        """
        u = self.rods(theta, x)
        charts = []
        for i, (er, et) in enumerate(self.frames):
            ur, ut = ca.dot(u[i], er), ca.dot(u[i], et)
            c2 = ca.sqrt(ur * ur + u[i][2] * u[i][2])
            inv_c2 = reciprocal(c2)
            charts.append((ca.cos(theta[i]), ca.sin(theta[i]), ur * inv_c2, u[i][2] * inv_c2, c2, ut))
        return charts, u

    def rod_direction(self, q, i):
        """Rod ``i``'s unit direction ``u_i`` in the base frame, from its chart angles in ``q``."""
        er, et = self.frames[i]
        ul = to_casadi(self.leg.u, self.leg_substitutions(q)[i])
        return ul[0] * er + ul[1] * et + ul[2] * self.z

    def elbow(self, theta_i, i):
        """Elbow ``E_i = R e_r + L1 (cos theta_i e_r + sin theta_i z)`` (m)."""
        er, _ = self.frames[i]
        P = self.P
        return P["R"] * er + P["L1"] * (ca.cos(theta_i) * er + ca.sin(theta_i) * self.z)

    def constraint(self, q):
        """Loop-closure residual ``phi(q)`` (9, m): ``x + r e_r - E_i - L2 u_i`` per leg."""
        P = self.P
        x = q[X]
        res = []
        for i in range(3):
            er, _ = self.frames[i]
            res.append(x + P["r"] * er - self.elbow(q[i], i) - P["L2"] * self.rod_direction(q, i))
        return ca.vertcat(*res)

    def fk(self, theta):
        """Forward kinematics (m): the three spheres' intersection below the base; NaN where none."""
        P = self.P
        c = []
        for i in range(3):
            er, _ = self.frames[i]
            c.append((P["R"] - P["r"]) * er
                     + P["L1"] * (ca.cos(theta[i]) * er + ca.sin(theta[i]) * self.z))
        a, b = c[1] - c[0], c[2] - c[0]
        n = ca.cross(a, b)
        nn = ca.dot(n, n)
        o = ca.cross(ca.dot(a, a) * b - ca.dot(b, b) * a, n) / (2 * nn)
        h = ca.sqrt((P["L2"] ** 2 - ca.dot(o, o)) / nn)  # NaN: the loops cannot close
        return c[0] + o + ca.sign(n[2]) * h * n

    def ik(self, x):
        """Inverse kinematics (rad), per leg in closed form: the elbow-out root (the larger cos theta)."""
        P = self.P
        th = []
        for i in range(3):
            er, _ = self.frames[i]
            d = x + (P["r"] - P["R"]) * er
            dr, dz = ca.dot(d, er), d[2]
            K = (ca.dot(d, d) + P["L1"] ** 2 - P["L2"] ** 2) / (2 * P["L1"])
            rho = ca.sqrt(dr ** 2 + dz ** 2)
            # acos is NaN for |K| > rho: the point is out of reach of this leg.
            th.append(ca.atan2(dz, dr) - ca.sign(dz) * ca.acos(K / rho))
        return ca.vertcat(*th)

    def joint_reference(self, x, dx, ddx):
        """``theta, dtheta, ddtheta`` (rad, rad/s, rad/s^2) of a platform motion, and its singularity measures.

        Per leg, with ``d_i = x + (r - R) e_r``, the loop closure ``|d_i - L1 rho_i| = L2``
        (``rho_i = cos theta_i e_r + sin theta_i z``) is ``d_i . rho_i = K_i``,
        ``K_i = (|d_i|^2 + L1^2 - L2^2) / (2 L1)``; the elbow-out root gives ``cos theta_i``
        and ``sin theta_i`` algebraically (one square root, then one ``atan2`` for the
        angle, the same root as :meth:`ik`).  With ``l_i = d_i - L1 rho_i`` and ``a_i = d rho_i
        / d theta_i``, the closure differentiated once and twice gives
        ``dtheta_i = l_i . dx / (L1 l_i . a_i)`` and
        ``ddtheta_i = (|dl_i|^2 + l_i . ddx + L1 dtheta_i^2 l_i . rho_i) / (L1 l_i . a_i)``,
        with ``dl_i = dx - L1 a_i dtheta_i``: no Jacobian inverse and no ``Jdot``.

        Parameters
        ----------
        x, dx, ddx : casadi.SX
            Platform point (m), velocity (m/s) and acceleration (m/s^2), 3 x 1 each.
        """
        P = self.P
        th, dth, ddth, u, ua = [], [], [], [], []
        for i in range(3):
            er, _ = self.frames[i]
            d = x + (P["r"] - P["R"]) * er
            dr, dz = ca.dot(d, er), d[2]
            K = (ca.dot(d, d) + P["L1"] ** 2 - P["L2"] ** 2) / (2 * P["L1"])
            rho2 = dr ** 2 + dz ** 2
            S = ca.sign(dz) * ca.sqrt(rho2 - K ** 2)  # NaN: out of reach of this leg
            c, s = (dr * K + dz * S) / rho2, (dz * K - dr * S) / rho2
            th.append(ca.atan2(s, c))
            rho, a = c * er + s * self.z, -s * er + c * self.z
            lv = d - P["L1"] * rho
            la = P["L1"] * ca.dot(lv, a)
            w = ca.dot(lv, dx) / la
            dl = dx - P["L1"] * a * w
            dth.append(w)
            ddth.append((ca.dot(dl, dl) + ca.dot(lv, ddx) + P["L1"] * w * w * ca.dot(lv, rho)) / la)
            u.append(lv / P["L2"])
            ua.append(ca.fabs(ca.dot(u[i], a)))
        sing = ca.vertcat(ca.fmin(ua[0], ca.fmin(ua[1], ua[2])), ca.fabs(ca.dot(u[0], ca.cross(u[1], u[2]))))
        return ca.vertcat(*th), ca.vertcat(*dth), ca.vertcat(*ddth), sing

    def full_coordinates(self, theta, x):
        """``q(theta)`` on the loop-closure manifold: ``x`` from fk (m), ``psi`` from the rod directions (rad)."""
        psi = []
        for u, (er, et) in zip(self.rods(theta, x), self.frames):
            psi += [ca.atan2(u[2], ca.dot(u, er)), ca.asin(ca.dot(u, et))]
        return ca.vertcat(theta, *psi, x)

    def singularity_measures(self, q):
        """Distances to the two Delta singularities, both dimensionless in [0, 1].

        ``min_i |u_i . a_i|``: 0 when a rod is perpendicular to its elbow's path
        (serial singularity, J loses rank).  ``|det A|``, A's rows the unit rod
        directions: 0 when the rods become coplanar (parallel singularity, J blows up).
        """
        u = [self.rod_direction(q, i) for i in range(3)]
        t1 = [ca.fabs(ca.dot(u[i], -ca.sin(q[i]) * self.frames[i][0] + ca.cos(q[i]) * self.z))
              for i in range(3)]
        return ca.vertcat(ca.fmin(t1[0], ca.fmin(t1[1], t1[2])),
                          ca.fabs(ca.dot(u[0], ca.cross(u[1], u[2]))))
