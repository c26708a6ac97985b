"""The regressors against the inverse dynamics, the base parameters, and the adaptive law's Lyapunov argument."""

import dataclasses

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.contract import (
    BASE_NAMES,
    REGRESSOR_NAMES,
    base_matrix,
    gain_slices,
    regressor_values,
)


def random_robot(rng):
    """A valid robot with a drivetrain, friction and payload, geometry near the paper's."""
    p = Params.paper()
    f = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    return dataclasses.replace(
        p, L1=p.L1 * f(0.9, 1.1), L2=p.L2 * f(0.9, 1.1), m1=p.m1 * f(0.5, 2), m2=p.m2 * f(0.5, 2),
        mP=p.mP * f(0.5, 2), I1=p.I1 * f(0.5, 2), I2=p.I2 * f(0.5, 2), damping=f(0, 0.2), gear_ratio=f(1, 60),
        rotor_inertia=f(0, 1e-5), coulomb_friction=f(0, 1), coulomb_velocity=f(0.005, 0.05), payload=f(0, 1))


def _batch(robot, name, *cols):
    f = robot.library.mapped(name, cols[0].shape[0])
    return np.asarray(f(*[c.T for c in cols], robot.params.as_vector()))


def test_regressor_times_pi_is_the_inverse_dynamics(reachable, measured):
    """1,000 states over 5 random valid robots: ``Y pi = inverse_dynamics`` to 1e-12 relative."""
    rng = np.random.default_rng(2024)
    worst = 0.0
    for _ in range(5):
        robot = Delta(random_robot(rng))
        th = reachable(robot, rng, 200)
        dth, dd = rng.normal(0, 2, th.shape), rng.normal(0, 5, th.shape)
        Y = _batch(robot, "regressor", th, dth, dd).reshape(3, len(th), -1).transpose(1, 0, 2)
        tau = robot.inverse_dynamics(th, dth, dd)
        pi = regressor_values(robot.params)
        err = np.linalg.norm(Y @ pi - tau, axis=1) / np.linalg.norm(tau, axis=1)
        worst = max(worst, float(err.max()))
        Yb = _batch(robot, "base_regressor", th, dth, dd).reshape(3, len(th), -1).transpose(1, 0, 2)
        beta = base_matrix(robot.params.L1, robot.params.L2) @ pi
        assert np.max(np.abs(Yb @ beta - tau)) < 1e-11 * np.max(np.abs(tau))
    measured("regressor Y pi vs inverse_dynamics, random robots (relative)", worst)
    assert worst < 1e-12


def test_slotine_li_regressor_at_the_actual_rates_is_the_regressor(robot, reachable):
    rng = np.random.default_rng(3)
    th = reachable(robot, rng, 20)
    dth, dd = rng.normal(0, 2, th.shape), rng.normal(0, 5, th.shape)
    a = _batch(robot, "regressor", th, dth, dd)
    b = _batch(robot, "slotine_li_regressor", th, dth, dth, dd)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * np.max(np.abs(a)))


def test_base_parameters_are_the_rank_of_the_stacked_regressor(robot, reachable):
    """Six combinations (QR with pivoting): I1 and N^2 J_m share an axis; the rod is end masses."""
    import scipy.linalg

    rng = np.random.default_rng(5)
    th = reachable(robot, rng, 300)
    Y = _batch(robot, "regressor", th, rng.normal(0, 2, th.shape), rng.normal(0, 5, th.shape))
    Y = Y.reshape(3, len(th), -1).transpose(1, 0, 2).reshape(-1, len(REGRESSOR_NAMES))
    _, R, _ = scipy.linalg.qr(Y, pivoting=True, mode="economic")
    d = np.abs(np.diag(R)) / abs(R[0, 0])
    assert np.sum(d > 1e-10) == len(BASE_NAMES) == 6
    assert d[5] > 1e-3 and d[6] < 1e-13


def _lyapunov_terms(robot, rng, reachable, n=40):
    """At random states with the projection inactive: V-dot of the adaptive loop and its prediction."""
    from deltactl.control.controllers import ACTC

    model = robot.params.scaled(1.3)
    ctrl = ACTC(KD=(5.0, 7.0, 9.0), Gamma=rng.uniform(0.01, 1.0, 8))
    gains = ctrl.gains_for(model)
    G = {k: gains[s] for k, s in gain_slices("actc").items()}
    pi = regressor_values(robot.params)
    th = reachable(robot, rng, n)
    out = []
    for k in range(n):
        dth = rng.normal(0, 1.5, 3)
        ref = np.concatenate([th[k] + rng.normal(0, 0.02, 3), rng.normal(0, 1, 3), rng.normal(0, 3, 3)])
        pi_hat = pi * rng.uniform(0.7, 1.3, 8)
        u, dpi = (np.asarray(o).ravel() for o in robot.library["control_actc"](
            np.concatenate([th[k], dth, pi_hat]), ref, model.as_vector(), gains))
        e, de = th[k] - ref[:3], dth - ref[3:6]
        s = de + G["Lambda"] * e
        v, a = ref[3:6] - G["Lambda"] * e, ref[6:9] - G["Lambda"] * de
        dd = robot.forward_dynamics(th[k], dth, u)
        eps = 1e-6  # Mdot along dtheta by central differences of the compiled mass matrix
        Mdot = (robot.mass_matrix(th[k] + eps * dth) - robot.mass_matrix(th[k] - eps * dth)) / (2 * eps)
        M = robot.mass_matrix(th[k])
        Vdot = s @ M @ (dd - a) + 0.5 * s @ Mdot @ s + (pi_hat - pi) @ (dpi / G["Gamma"])
        f = lambda w: robot.params.damping * w + robot.params.coulomb_friction * np.tanh(  # noqa: E731
            w / robot.params.coulomb_velocity)
        out.append((Vdot, -s @ (G["KD"] * s) + s @ (f(v) - f(dth)), s @ M @ s))
    return np.array(out)


@pytest.mark.parametrize("params", [Params.paper(), Params(damping=0.1, coulomb_friction=0.4, gear_ratio=20.0,
                                                            rotor_inertia=2e-5)], ids=["paper", "friction"])
def test_adaptive_law_lyapunov_derivative(params, reachable, measured):
    """``V = s'Ms/2 + pi~' Gamma^-1 pi~ / 2`` has ``dV/dt = -s'KD s + s'(f(v) - f(dtheta)) <= 0``."""
    robot = Delta(params)
    T = _lyapunov_terms(robot, np.random.default_rng(8), reachable)
    err = np.abs(T[:, 0] - T[:, 1]) / (np.abs(T[:, 1]) + 1e-3 * T[:, 2])
    measured("adaptive law: V-dot vs -s'KD s + friction term (relative)", float(err.max()))
    assert err.max() < 1e-10  # the central difference of M (1e-6 step) sets this; measured ~9e-12
    assert np.all(T[:, 1] <= 0) and np.all(T[:, 0] <= 1e-9 * T[:, 2])


def test_adaptation_holds_while_a_commanded_torque_exceeds_adapt_limit(robot, reachable):
    """Anti-windup: dpi_hat = 0 once any |u_i| > adapt_limit; below it the law is untouched."""
    from deltactl.control.controllers import ACTC

    model = robot.params.scaled(1.3)
    rng = np.random.default_rng(11)
    th = reachable(robot, rng, 20)
    law = robot.library["control_actc"]
    for k in range(len(th)):
        X = np.concatenate([th[k], rng.normal(0, 1.5, 3), regressor_values(model)])
        ref = np.concatenate([th[k] + rng.normal(0, 0.02, 3), rng.normal(0, 1, 3), rng.normal(0, 3, 3)])
        free = [np.asarray(o).ravel() for o in law(X, ref, model.as_vector(), ACTC().gains_for(model))]
        peak = np.max(np.abs(free[0]))
        assert np.count_nonzero(free[1]) >= 5  # (an estimate at its bound pi_min may be held already)
        for limit, dpi in ((1.001 * peak, free[1]), (0.999 * peak, 0 * free[1])):
            u, got = (np.asarray(o).ravel() for o in law(X, ref, model.as_vector(),
                                                           ACTC(adapt_limit=limit).gains_for(model)))
            np.testing.assert_array_equal(u, free[0])
            np.testing.assert_array_equal(got, dpi)
    limited = dataclasses.replace(model, torque_limit=40.0)
    assert ACTC().gain_blocks(limited)["adapt_limit"] == 40.0 and ACTC().gain_blocks(model)["adapt_limit"] == np.inf


def test_adaptive_controller_beats_the_mismatched_ctc_and_learns(robot):
    a = simulate("actc", robot=robot)
    c = simulate("ctc", robot=robot)
    assert a.metrics["rms_joint_error_rad"] < c.metrics["rms_joint_error_rad"] / 10
    assert a.complete and len(REGRESSOR_NAMES) == 8
