"""Eq. (1): the Lagrangian of the Delta robot in redundant coordinates (sympy).

Coordinates ``q = [theta (3), psi (6), x (3)]``.  Each distal rod's direction is
written in its leg's frame ``(e_r, e_t, z)``::

    u_i = cos(psi_i2) * (cos(psi_i1) e_r + sin(psi_i1) z) + sin(psi_i2) e_t

``psi_i1`` is the rod's angle in the arm's plane, ``psi_i2`` its tilt out of that
plane.  The chart is singular only for a rod along the shoulder axis e_t, far
outside the workspace, so the constraint Jacobian with respect to the dependent
coordinates stays well conditioned (see ``derive.checks``).

Every leg's kinetic energy involves only its own ``(theta_i, psi_i1, psi_i2)``
and is the same function in the leg frame, so the 12 x 12 mass matrix is three
copies of one 3 x 3 leg block plus ``mP * I`` for the platform.  The Christoffel
symbols are taken of that small block.

Every term is also given in the leg's *chart values* (:data:`CHART`): the cosines and sines of
``theta``, ``psi1``, ``psi2`` and ``psi1 - theta``.  On the loop-closure manifold the reduced
model takes the rod angles' cosines and sines from the rod direction itself, with no inverse
or forward trigonometric call (:meth:`derive.kinematics.Geometry.rod_charts`).
"""

import sympy as sp

from deltactl.contract import PARAM_NAMES

__all__ = ["LegModel", "leg_model", "leg_angles", "param_symbols", "CHART"]

#: A leg's chart values, what its terms are written in: cos and sin of theta, psi1, psi2,
#: then of psi1 - theta.
CHART = sp.symbols("c_theta s_theta c_psi1 s_psi1 c_psi2 s_psi2 c_delta s_delta", real=True)

LEG_ANGLES = (0, 2 * sp.pi / 3, 4 * sp.pi / 3)


def param_symbols():
    """Sympy symbols of the parameter vector, in ``PARAM_NAMES`` order."""
    return sp.symbols(PARAM_NAMES, real=True)


def leg_angles():
    """Exact sympy values of ``(cos alpha_i, sin alpha_i)`` for the three legs."""
    return [(sp.cos(a), sp.sin(a)) for a in LEG_ANGLES]


class LegModel:
    """One leg's energy, mass-matrix block and Christoffel terms, in its own frame.

    Attributes
    ----------
    q, dq : list of sympy.Symbol
        Leg coordinates ``(theta, psi1, psi2)`` and their rates (rad, rad/s).
    M : sympy.Matrix
        3 x 3 leg block of the mass matrix (kg m^2).
    C : sympy.Matrix
        3 x 3 Christoffel Coriolis matrix of the block (kg m^2/s).
    Cdq : sympy.Matrix
        The Coriolis vector ``C dq`` (N m), simplified on its own.
    V : sympy.Expr
        Potential energy of the arm and rod, ``-g * sum(m z)`` (J).
    grad_V : sympy.Matrix
        ``dV/dq`` of the leg (N m).
    u : sympy.Matrix
        Rod direction in the leg frame ``(e_r, e_t, z)`` components.
    chart : dict of str to sympy.Expr or sympy.Matrix
        ``M``, ``C``, ``Cdq``, ``V`` and ``grad_V`` in the chart values :data:`CHART` and ``dq``.
    """

    def __init__(self):
        P = dict(zip(PARAM_NAMES, param_symbols()))
        L1, L2, m1, m2, I1, I2, g = (P[k] for k in ("L1", "L2", "m1", "m2", "I1", "I2", "g"))
        th, p1, p2 = sp.symbols("theta psi1 psi2", real=True)
        dth, dp1, dp2 = sp.symbols("dtheta dpsi1 dpsi2", real=True)
        self.q = [th, p1, p2]
        self.dq = [dth, dp1, dp2]
        q, dq = sp.Matrix(self.q), sp.Matrix(self.dq)

        # Leg-frame components (e_r, e_t, z); the shoulder is at R e_r.
        elbow = sp.Matrix([L1 * sp.cos(th), 0, L1 * sp.sin(th)])
        u = sp.Matrix([sp.cos(p2) * sp.cos(p1), sp.sin(p2), sp.cos(p2) * sp.sin(p1)])
        rod_com = elbow + L2 / 2 * u
        self.u = u

        # Kinetic energy: arm about its shoulder, rod translation + rotation
        # (|omega_perp| = |du/dt| for a unit direction; no spin about its axis).
        J_com = rod_com.jacobian(q)
        J_u = u.jacobian(q)
        M = sp.zeros(3, 3)
        M[0, 0] += I1
        M += m2 * J_com.T * J_com + I2 * J_u.T * J_u
        self.M = M.applyfunc(lambda e: sp.trigsimp(sp.expand(e)))

        # Christoffel symbols of the first kind: C_ij = sum_k G_ijk dq_k.
        C = sp.zeros(3, 3)
        for i in range(3):
            for j in range(3):
                C[i, j] = sum(
                    sp.Rational(1, 2)
                    * (self.M[i, j].diff(q[k]) + self.M[i, k].diff(q[j]) - self.M[j, k].diff(q[i]))
                    * dq[k]
                    for k in range(3)
                )
        self.C = C.applyfunc(sp.simplify)
        self.Cdq = (self.C * dq).applyfunc(lambda e: sp.factor_terms(sp.trigsimp(sp.expand(e))))

        self.V = -g * (m1 * L1 / 2 * sp.sin(th) + m2 * rod_com[2])
        self.grad_V = sp.Matrix([self.V]).jacobian(q).T
        self.T = (dq.T * self.M * dq)[0, 0] / 2

        angles = (th, p1, p2, p1 - th)
        trig = dict(zip([f(a) for a in angles for f in (sp.cos, sp.sin)], CHART))
        self.chart = {k: _in_chart(getattr(self, k), trig, self.q)
                      for k in ("M", "C", "Cdq", "V", "grad_V")}


def _in_chart(expr, trig, angles):
    """``expr`` with every cosine and sine of the leg angles replaced by its chart value.

    Other trigonometric terms (``sin(2 psi2)``) are expanded first; no angle may be left.
    """
    other = {a: sp.expand_trig(a) for a in expr.atoms(sp.sin, sp.cos) if a not in trig}
    out = expr.xreplace(other).xreplace(trig)
    left = out.free_symbols & set(angles)
    if left:
        names = sorted(map(str, left))
        raise ValueError(f"a leg term keeps the angles {names} outside cos and sin: {out}")
    return out


_LEG = None


def leg_model():
    """The (cached) symbolic leg model."""
    global _LEG
    if _LEG is None:
        _LEG = LegModel()
    return _LEG
