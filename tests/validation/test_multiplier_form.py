"""Eq. (1) in multiplier form, simulated directly, against the reduced ODE of eq. (2).

The redundant model (12 coordinates ``q = [theta, psi, x]``, 9 loop closures) is
integrated as an index-1 DAE with Lagrange multipliers and Baumgarte
stabilisation::

    [[M, -Phi^T], [Phi, 0]] [ddq; lam] = [B u - C dq - D dq - g;
                                          -dPhi/dt dq - 2 alpha Phi dq - beta^2 phi]

using only the compiled redundant-model functions; theta(t) must agree with the
reduced model's.
"""

import numpy as np
import pytest

from deltactl import Delta, Params
from tests.conftest import record
from tests.reference.ivp import solve_ivp_bounded

#: DOP853 evaluations allowed per solve (measured 674-791): a broken model fails in seconds.
MAX_EVALUATIONS = 5_000

ALPHA, BETA = 10.0, 10.0  # Baumgarte rates (1/s)
RTOL, ATOL = 1e-11, 1e-12
T_END = 1.0


class MultiplierForm:
    """Right-hand side of eq. (1) from the compiled ``full_*`` and ``constraint*`` functions."""

    def __init__(self, robot, torque):
        lib, self.p = robot.library, robot.params.as_vector()
        self.f = {name: lib[name] for name in ("full_mass_matrix", "full_coriolis", "full_gravity",
                                               "constraint", "constraint_jacobian", "constraint_bias")}
        self.d = robot.params.damping
        self.torque = torque
        self.K = np.zeros((21, 21))

    def _ev(self, name, *args):
        return np.asarray(self.f[name](*args, self.p))

    def accelerations(self, t, q, dq):
        """(ddq (12), lambda (9)) of eq. (1) with Baumgarte stabilisation."""
        M = self._ev("full_mass_matrix", q)
        C = self._ev("full_coriolis", q, dq)
        g = self._ev("full_gravity", q).ravel()
        phi = self._ev("constraint", q).ravel()
        Phi = self._ev("constraint_jacobian", q)
        bias = self._ev("constraint_bias", q, dq).ravel()
        rhs_q = -C @ dq - g
        rhs_q[:3] += self.torque(t) - self.d * dq[:3]  # B u and D dq act on theta only
        K = self.K
        K[:12, :12], K[:12, 12:], K[12:, :12] = M, -Phi.T, Phi
        rhs = np.r_[rhs_q, -bias - 2 * ALPHA * (Phi @ dq) - BETA**2 * phi]
        sol = np.linalg.solve(K, rhs)
        return sol[:12], sol[12:]

    def __call__(self, t, y):
        return np.r_[y[12:], self.accelerations(t, y[:12], y[12:])[0]]


def _torque(robot, theta0):
    g0 = robot.gravity(theta0)
    return lambda t: g0 + np.array([0.5 * np.sin(3 * t), 0.3 * (np.cos(2 * t) - 1), 0.4 * np.sin(5 * t + 1)])


def _reduced(robot, theta0, dtheta0, torque, t_eval):
    sol = solve_ivp_bounded(lambda t, y: np.r_[y[3:], robot.forward_dynamics(y[:3], y[3:], torque(t))],
                            (0.0, T_END), np.r_[theta0, dtheta0], method="DOP853", rtol=RTOL, atol=ATOL,
                            t_eval=t_eval, max_evaluations=MAX_EVALUATIONS)
    return sol.y


CASES = [
    pytest.param([0.0, 0.0, 0.7], [0.5, -0.3, 0.2], 0.0, id="paper-point-moving"),
    pytest.param([0.2, -0.1, 0.6], [0.0, 0.0, 0.0], 0.05, id="off-centre-rest-damped"),
]


@pytest.mark.parametrize("x0, dtheta0, damping", CASES)
def test_multiplier_form_matches_reduced_model(x0, dtheta0, damping, measured):
    robot = Delta(Params(damping=damping))
    theta0, dtheta0 = robot.ik(x0), np.asarray(dtheta0, float)
    torque = _torque(robot, theta0)
    dae = MultiplierForm(robot, torque)
    q0, dq0 = robot.full_coordinates(theta0), robot.full_velocity(theta0, dtheta0)
    t_eval = np.linspace(0.0, T_END, 101)
    sol = solve_ivp_bounded(dae, (0.0, T_END), np.r_[q0, dq0], method="DOP853", rtol=RTOL, atol=ATOL,
                            t_eval=t_eval, max_evaluations=MAX_EVALUATIONS)
    ref = _reduced(robot, theta0, dtheta0, torque, t_eval)

    assert np.ptp(ref[:3], axis=1).max() > 0.1  # the robot moved
    err = np.max(np.abs(sol.y[:3] - ref[:3]))
    measured("multiplier form (eq. 1, Baumgarte) vs reduced ODE, theta over 1 s", err, "rad")
    # measured 9.9e-12 rad (both integrations at rtol 1e-11)
    assert err <= 1e-10, f"max |theta_dae - theta_reduced| = {err:.3g} rad"
    derr = np.max(np.abs(sol.y[12:15] - ref[3:]))
    record("multiplier form vs reduced ODE, dtheta over 1 s", derr, "rad/s")
    assert derr <= 1.5e-9, f"max |dtheta_dae - dtheta_reduced| = {derr:.3g} rad/s"  # measured 1.2e-10

    # the state stayed on the manifold, and the platform follows the reduced FK
    lib, p = robot.library, robot.params.as_vector()
    phi = max(np.max(np.abs(np.asarray(lib["constraint"](y[:12], p)))) for y in sol.y.T)
    record("multiplier form: loop-closure residual over 1 s", phi, "m")
    assert phi < 4e-11, f"loop-closure residual {phi:.3g} m"  # measured 3.8e-12
    x_ref = robot.fk(ref[:3].T)
    record("multiplier form: platform x vs fk of the reduced theta over 1 s", np.max(np.abs(sol.y[9:12].T - x_ref)),
           "m")
    assert np.max(np.abs(sol.y[9:12].T - x_ref)) < 3e-11  # measured 3e-12


def test_multipliers_are_the_rod_forces(robot):
    """At rest in static equilibrium (u = g_theta) the multipliers balance gravity exactly.

    Then ddq = 0, and the loop forces Phi^T lam must carry the rods' and the platform's
    weight: the platform rows of Phi are the identity per leg, so the three legs'
    forces on the platform sum to ``-mP g z`` (they hold it up; z points down).
    """
    theta0 = robot.ik([0.1, 0.05, 0.7])
    g0 = robot.gravity(theta0)
    dae = MultiplierForm(robot, lambda t: g0)
    q0 = robot.full_coordinates(theta0)
    ddq, lam = dae.accelerations(0.0, q0, np.zeros(12))
    record("multiplier form at static equilibrium: |ddq|", np.max(np.abs(ddq)))
    assert np.max(np.abs(ddq)) < 4e-13  # measured 3.5e-14
    Phi = np.asarray(robot.library["constraint_jacobian"](q0, robot.params.as_vector()))
    assert np.allclose(Phi[:, 9:], np.tile(np.eye(3), (3, 1)), rtol=0, atol=0)
    p = robot.params
    platform_force = lam.reshape(3, 3).sum(axis=0)
    record("multiplier form at static equilibrium: platform force - weight",
           np.max(np.abs(platform_force - [0.0, 0.0, -p.mP * p.g])), "N")
    assert np.allclose(platform_force, [0.0, 0.0, -p.mP * p.g], rtol=0, atol=3e-14)  # measured 2.7e-15
