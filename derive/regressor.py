"""The torques as linear functions of the inertial and friction parameters: the regressors of eq. (2).

``u = Y(theta, dtheta, ddtheta) pi`` with ``pi`` the regressor parameters of
:data:`deltactl.contract.REGRESSOR_NAMES` (masses, inertias, the reflected rotor
inertia ``N^2 J_m``, viscous and Coulomb friction); the geometry, gravity and the
Coulomb smoothing rate ``v_s`` stay in ``p``.  The Slotine-Li regressor
``Y(theta, dtheta, v, a) pi = M(theta) a + C(theta, dtheta) v + g(theta) + friction(v)``
is the same linearity at a reference rate ``v`` and acceleration ``a``.

Both are the exact Jacobians of the torques with respect to ``pi`` (the torques are
linear in it, so ``Y`` does not depend on ``pi``), taken of the reduced model itself:
nothing is written twice.  The base regressor keeps the columns of
:data:`deltactl.contract.BASE_COLUMNS`, with ``Y pi = Y_base beta``.
"""

import functools

import casadi as ca

from deltactl.contract import BASE_COLUMNS, PARAM_NAMES, REGRESSOR_NAMES

from .lagrangian import leg_model
from .model import ReducedModel

__all__ = ["params_of_pi", "slotine_li_torque", "regressor", "slotine_li_regressor", "base_regressor"]

NP, NPI = len(PARAM_NAMES), len(REGRESSOR_NAMES)


def params_of_pi(p, pi):
    """``p`` with its regressor entries taken from ``pi``: ``payload = 0``, ``N = 1``, ``J_m = N^2 J_m``.

    Parameters
    ----------
    p : casadi.SX
        Parameter vector (the geometry, gravity and ``v_s`` are kept).
    pi : casadi.SX
        Regressor parameters (``REGRESSOR_NAMES`` order).
    """
    P = dict(zip(PARAM_NAMES, ca.vertsplit(p)))
    R = dict(zip(REGRESSOR_NAMES, ca.vertsplit(pi)))
    for name in ("m1", "m2", "mP", "I1", "I2", "damping", "coulomb_friction"):
        P[name] = R[name]
    P["payload"], P["gear_ratio"], P["rotor_inertia"] = 0, 1, R["reflected_inertia"]
    return ca.vertcat(*[P[n] for n in PARAM_NAMES])


@functools.lru_cache(maxsize=2)
def _torque_function(leg):
    """``(theta, dtheta, v, a, p) -> M a + C(theta, dtheta) v + g + friction(v)`` (an SX Function, inlined).

    Built once per leg model (:func:`derive.lagrangian.leg_model`, the key), so a rebuilt leg
    model (as the derive tests do) never meets a function of the previous one.
    """
    th, dth, v, a = (ca.SX.sym(n, 3) for n in ("theta", "dtheta", "v", "a"))
    p = ca.SX.sym("p", NP)
    m = ReducedModel(th, dth, p)
    tau = m.inertial_times(a, v) + m.friction_at(v)  # M_theta a + C_theta v + g_theta, M_theta unformed
    return ca.Function("slotine_li_torque", [th, dth, v, a, p], [tau])


def slotine_li_torque(theta, dtheta, v, a, p):
    """``M(theta) a + C(theta, dtheta) v + g(theta) + friction(v)`` (N m) for any (symbolic) ``p``."""
    return _torque_function(leg_model())(theta, dtheta, v, a, p)


def slotine_li_regressor(theta, dtheta, v, a, p):
    """``Y`` (3 x 8) with ``Y pi = M a + C(theta, dtheta) v + g + friction(v)`` for ``p``'s geometry."""
    pi = ca.SX.sym("pi", NPI)
    Y = ca.jacobian(slotine_li_torque(theta, dtheta, v, a, params_of_pi(p, pi)), pi)
    if ca.depends_on(Y, pi):  # the torques are linear in pi: a dependence would be a modelling error
        raise AssertionError("the torque is not linear in the regressor parameters")
    return Y


def regressor(theta, dtheta, ddtheta, p):
    """``Y`` (3 x 8) of the inverse dynamics: ``u = Y(theta, dtheta, ddtheta) pi``."""
    return slotine_li_regressor(theta, dtheta, dtheta, ddtheta, p)


def base_regressor(theta, dtheta, ddtheta, p):
    """``Y_base`` (3 x 6): ``u = Y_base beta`` with the base parameters ``beta`` of the contract."""
    return regressor(theta, dtheta, ddtheta, p)[:, list(BASE_COLUMNS)]
