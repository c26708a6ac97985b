"""Eq. (1): the redundant model ``M(q)``, ``C(q, dq)``, ``g(q)``, ``V(q)`` as CasADi functions of any ``(q, dq)``.

``q = [theta (3), psi (6), x (3)]``.  Each leg's kinetic energy involves only its own
``(theta_i, psi_i1, psi_i2)`` and is the same function in the leg frame, so the 12 x 12
mass matrix is three copies of the sympy leg block (:mod:`derive.lagrangian`), with the
motor's reflected inertia ``N^2 J_m`` on each shoulder angle, plus ``(mP + payload) I`` for
the platform; the Christoffel matrix and the gravity vector likewise.  Every term is
written in the legs' chart values (cosines and sines of the angles,
:data:`derive.lagrangian.CHART`): of ``q``'s angles for a generic ``q``, or read off the
rods on the loop-closure manifold.
"""

import casadi as ca
import sympy as sp

from .kinematics import NQ, Geometry, leg_index
from .to_casadi import to_casadi

__all__ = ["RedundantModel", "NCHART"]

#: Length of the chart vector: cos and sin of each leg's three angles.
NCHART = 18


class RedundantModel:
    """The redundant model of eq. (1) for one parameter vector.

    Each term is a CasADi ``Function`` of a generic ``(q, dq)``; calling one of the
    methods below on SX arguments inlines it there.

    Parameters
    ----------
    p : casadi.SX
        Parameter vector in ``PARAM_NAMES`` order.

    Attributes
    ----------
    p : casadi.SX
    geometry : derive.kinematics.Geometry
        Frames and loops for ``p`` (shared with the reduced model built on this one).
    """

    def __init__(self, p):
        self.p = p
        self.geometry = Geometry(p)
        T, dq, z = ca.SX.sym("chart", NCHART), ca.SX.sym("dq", NQ), ca.SX.sym("z")
        charts = self._split(T)
        self._M = ca.Function("M", [T, p], [self._mass_matrix_sx(charts)])
        self._C = ca.Function("C", [T, dq, p], [self._coriolis_sx(charts, dq)])
        self._c = ca.Function("c", [T, dq, p], [self._coriolis_vector_sx(charts, dq)])
        self._g = ca.Function("g", [T, p], [self._gravity_sx(charts)])
        self._V = ca.Function("V", [T, z, p], [self._potential_sx(charts, z)])

    # -- the public face: functions of any (q, dq), or of the chart values --------
    def chart(self, q):
        """The chart vector of ``q``: per leg ``cos, sin`` of ``theta_i, psi_i1, psi_i2`` (18)."""
        return ca.vertcat(*[v for c in self.geometry.angle_charts(q) for v in c])

    def _chart_at(self, q, chart):
        """``chart`` if given (the chart vector of ``q`` computed another way), else :meth:`chart` of ``q``."""
        return self.chart(q) if chart is None else chart

    @staticmethod
    def chart_of(charts):
        """The chart vector (18) of per-leg chart values (:meth:`derive.kinematics.Geometry.rod_charts`)."""
        return ca.vertcat(*[v for c in charts for v in c])

    @staticmethod
    def _split(T):
        return [tuple(T[6 * i + j] for j in range(6)) for i in range(3)]

    def mass_matrix(self, q, chart=None):
        """``M(q)`` (12 x 12; kg for the platform rows, kg m^2 for the angles).

        ``chart``, if given, is :meth:`chart` of ``q`` computed another way (the reduced model
        reads it off the rods); the angles in ``q`` are then not used.
        """
        return self._M(self._chart_at(q, chart), self.p)

    def coriolis(self, q, dq, chart=None):
        """Christoffel matrix ``C(q, dq)`` (12 x 12), ``dM/dt - 2C`` skew-symmetric."""
        return self._C(self._chart_at(q, chart), dq, self.p)

    def coriolis_vector(self, q, dq, chart=None):
        """``C(q, dq) dq`` (12; N m for the angles, N for the platform), simplified on its own."""
        return self._c(self._chart_at(q, chart), dq, self.p)

    def gravity(self, q, chart=None):
        """``g(q) = dV/dq`` (12; N m for the angles, N for the platform)."""
        return self._g(self._chart_at(q, chart), self.p)

    def potential(self, q, chart=None):
        """``V(q) = -g sum(m z)`` over the bodies (J)."""
        return self._V(self._chart_at(q, chart), q[11], self.p)

    # -- the expressions, from the sympy leg model in its chart values ------------
    def _leg_blocks(self, block, charts, dq=None):
        """The 12 x 12 matrix with the leg matrix ``block`` (sympy, 3 x 3) at each leg's chart values."""
        out = ca.SX(NQ, NQ)
        for i, m in enumerate(self.geometry.chart_substitutions(charts, dq)):
            idx = leg_index(i)
            values = to_casadi(block, m)
            for a in range(3):
                for b in range(3):
                    if not sp.S(block[a, b]).is_zero:
                        out[idx[a], idx[b]] = values[a, b]
        return out

    def _mass_matrix_sx(self, charts):
        """Three copies of the leg block (plus ``N^2 J_m`` on each shoulder angle) and ``(mP + payload) I``."""
        M = self._leg_blocks(self.geometry.leg.chart["M"], charts)
        P = self.geometry.P
        for i in range(3):  # the motor behind the gearbox: N^2 J_m on each shoulder angle
            k = leg_index(i)[0]
            M[k, k] = M[k, k] + P["gear_ratio"] ** 2 * P["rotor_inertia"]
        for k in range(9, 12):
            M[k, k] = self.platform_mass
        return M

    @property
    def platform_mass(self):
        """The platform's point mass with its payload, ``mP + payload`` (kg)."""
        P = self.geometry.P
        return P["mP"] + P["payload"]

    def _coriolis_sx(self, charts, dq):
        return self._leg_blocks(self.geometry.leg.chart["C"], charts, dq)

    def _coriolis_vector_sx(self, charts, dq):
        c = ca.SX(NQ, 1)
        for i, m in enumerate(self.geometry.chart_substitutions(charts, dq)):
            c[leg_index(i)] = to_casadi(self.geometry.leg.chart["Cdq"], m)
        return c

    def _gravity_sx(self, charts):
        P = self.geometry.P
        gq = ca.SX(NQ, 1)
        for i, m in enumerate(self.geometry.chart_substitutions(charts)):
            gq[leg_index(i)] = to_casadi(self.geometry.leg.chart["grad_V"], m)
        gq[11] = -P["g"] * self.platform_mass
        return gq

    def _potential_sx(self, charts, z):
        P = self.geometry.P
        V = -P["g"] * self.platform_mass * z
        for m in self.geometry.chart_substitutions(charts):
            V += to_casadi(self.geometry.leg.chart["V"], m)
        return V
