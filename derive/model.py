"""Eq. (2): the reduced model in the joint angles theta, by coordinate separation of the redundant model.

``dq = R dtheta`` with the structured separation matrix ``R`` (:mod:`derive.separation`)
gives ``M_theta = R^T M R``, ``C_theta = R^T (M dR/dt + C R)``, ``g_theta = R^T g``, and the
joint friction ``D_theta dtheta + f_c tanh(dtheta / v_s)`` with ``D_theta = d I``.  The
dependent coordinates, ``R`` and its rate stay intermediate quantities; CasADi's SX graph
shares them between outputs.
"""

import casadi as ca

from .kinematics import X, reciprocal
from .redundant import RedundantModel
from .separation import leg_kinematics, second_order, separation_matrix

__all__ = ["ReducedModel", "solve_sym3"]


class ReducedModel:
    """Eq. (2) terms at one state, as CasADi expressions of ``theta``, ``dtheta`` and ``p``.

    Parameters
    ----------
    theta, dtheta : casadi.SX
        Joint angles (rad) and rates (rad/s), 3 x 1.
    p : casadi.SX
        Parameter vector in ``PARAM_NAMES`` order.

    Attributes
    ----------
    redundant : derive.redundant.RedundantModel
        Eq. (1) for ``p``: ``M(q)``, ``C(q, dq)``, ``g(q)``, ``V(q)`` of any ``(q, dq)``.
    geometry : derive.kinematics.Geometry
        Frames and loops for ``p``.
    x : casadi.SX
        Platform point (m).
    q, dq : casadi.SX
        Redundant coordinates and rates on the loop-closure manifold (12 each).
    chart : casadi.SX
        The legs' chart values (18), read off the rods
        (:meth:`derive.kinematics.Geometry.rod_charts`); every term below is written in them.
    kin : dict
        :func:`derive.separation.leg_kinematics` at ``q``.
    R : casadi.SX
        Separation matrix (12 x 3).
    Mq : casadi.SX
        ``M(q)`` (12 x 12).
    M : casadi.SX
        ``M_theta`` (3 x 3, kg m^2), exactly symmetric.
    c : casadi.SX
        ``C_theta dtheta`` (3, N m).
    g : casadi.SX
        ``g_theta`` (3, N m).
    D : casadi.SX
        ``D_theta`` (3 x 3, N m s/rad).
    friction : casadi.SX
        Joint friction torque at ``dtheta`` (3, N m).
    J : casadi.SX
        The Jacobian, ``dx = J dtheta`` (3 x 3, m/rad).
    V : casadi.SX
        Potential energy (J).
    """

    def __init__(self, theta, dtheta, p):
        rm = self.redundant = RedundantModel(p)
        G = self.geometry = rm.geometry
        self.theta, self.dtheta, self.p = theta, dtheta, p
        self.x = G.fk(theta)
        self.q = G.full_coordinates(theta, self.x)
        charts, u = G.rod_charts(theta, self.x)
        self.chart = rm.chart_of(charts)  # the terms read the rods, not q's angles: no inverse trig
        self.kin = leg_kinematics(G, charts, u)
        self.R = separation_matrix(G, self.q, self.kin)
        self.dq = ca.mtimes(self.R, dtheta)
        self.Mq = rm.mass_matrix(self.q, self.chart)
        MR = ca.mtimes(self.Mq, self.R)  # M_theta = R^T M R from its upper triangle: exactly symmetric
        up = {(i, j): ca.dot(self.R[:, i], MR[:, j]) for i in range(3) for j in range(i, 3)}
        self.M = ca.blockcat([[up[min(i, j), max(i, j)] for j in range(3)] for i in range(3)])
        # The redundant terms (12 each); a sum of them takes R^T once.
        self._cq = ca.mtimes(self.Mq, self.dR_times(dtheta)) + rm.coriolis_vector(self.q, self.dq, self.chart)
        self._gq = rm.gravity(self.q, self.chart)
        self.c = ca.mtimes(self.R.T, self._cq)
        self.g = ca.mtimes(self.R.T, self._gq)
        self.D = G.P["damping"] * ca.SX.eye(3)
        self.friction = self.friction_at(dtheta)
        self.J = self.R[X, :]
        self.V = rm.potential(self.q, self.chart)

    def dR_times(self, w):
        """``dR/dt w`` along the motion (12), structured (:func:`derive.separation.second_order`)."""
        return second_order(self.geometry, self.kin, self.R, self.dtheta, w)

    @property
    def dR(self):
        """``dR/dt`` along the motion (12 x 3)."""
        return ca.horzcat(*[self.dR_times(ca.DM.eye(3)[:, j]) for j in range(3)])

    @property
    def Jdot(self):
        """``dJ/dt`` along the motion (3 x 3, m/rad/s)."""
        return self.dR[X, :]

    def _christoffel_times(self, v):
        """``C(q, dq) R v`` (12): the redundant Christoffel matrix on the joint rates ``v``."""
        return ca.mtimes(self.redundant.coriolis(self.q, self.dq, self.chart), ca.mtimes(self.R, v))

    def inertial_times(self, a, v=None):
        """``M_theta a + C_theta v + g_theta`` (N m; ``a`` rad/s^2, ``v`` rad/s), ``M_theta`` unformed.

        ``R^T (M (R a + dR/dt v) + C(q, dq) R v + g(q))``, one ``R^T`` for the sum; ``v`` None
        is ``dtheta``, with ``C(q, dq) dq`` as :attr:`c` takes it.  A law that needs ``M_theta``
        only times a vector (CTC's ``M a``, the sliding modes' ``M ddtheta_r``) skips the
        matrix's six dot products.
        """
        Ra = ca.mtimes(self.R, a)
        if v is None:
            inner = ca.mtimes(self.Mq, Ra) + self._cq
        else:
            inner = ca.mtimes(self.Mq, Ra + self.dR_times(v)) + self._christoffel_times(v)
        return ca.mtimes(self.R.T, inner + self._gq)

    def coriolis_matrix(self):
        """``C_theta = R^T (M dR/dt + C(q, dq) R)`` (3 x 3, kg m^2/s), Christoffel-consistent."""
        return ca.mtimes(self.R.T, ca.mtimes(self.Mq, self.dR)
                         + ca.mtimes(self.redundant.coriolis(self.q, self.dq, self.chart), self.R))

    def coulomb_at(self, v):
        """The Coulomb part of the joint friction at joint rates ``v``: ``f_c tanh(v / v_s)`` (N m)."""
        P = self.geometry.P
        return P["coulomb_friction"] * ca.tanh(v * reciprocal(P["coulomb_velocity"]))

    def friction_at(self, v):
        """Joint friction torque ``D v + f_c tanh(v / v_s)`` (N m) at joint rates ``v`` (rad/s)."""
        return ca.mtimes(self.D, v) + self.coulomb_at(v)

    def bias(self):
        """``C_theta dtheta + friction(dtheta) + g_theta`` (N m), ``R^T`` taken once of the sum."""
        return ca.mtimes(self.R.T, self._cq + self._gq) + self.friction

    def forward_dynamics(self, u):
        """``ddtheta`` of eq. (2) (rad/s^2) for joint torques ``u`` (N m)."""
        return solve_sym3(self.M, u - self.bias())


def solve_sym3(M, b):
    """Solve ``M y = b`` for a symmetric 3 x 3 ``M`` by its adjugate (cheap, exact).

    Parameters
    ----------
    M : casadi.SX
        Symmetric 3 x 3 matrix (only its upper triangle is read).
    b : casadi.SX
        Right-hand side (3 x k).
    """
    a11, a12, a13, a22, a23, a33 = M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2]
    c11 = a22 * a33 - a23 * a23
    c12 = a13 * a23 - a12 * a33
    c13 = a12 * a23 - a13 * a22
    c22 = a11 * a33 - a13 * a13
    c23 = a12 * a13 - a11 * a23
    c33 = a11 * a22 - a12 * a12
    det = a11 * c11 + a12 * c12 + a13 * c13
    adj = ca.vertcat(ca.horzcat(c11, c12, c13), ca.horzcat(c12, c22, c23), ca.horzcat(c13, c23, c33))
    return ca.mtimes(adj, b) * reciprocal(det)
