"""Identification with known answers: logs of random robots simulated by the compiled plant.

Each robot (random masses, inertias, drive, friction and payload; the paper's geometry) runs
the designed excitation for 10 s under the PD law with gravity compensation, sampled at
1 kHz and seeing 16-bit encoders on its motors; its log is the plant's joint angles
quantised as those encoders would and its applied torques plus white Gaussian noise of
``NOISE`` N m.  The base parameters must come out within 2 % and their 95 % intervals
must cover the truth 85-100 % of the time over 50 noise seeds.
"""

import dataclasses

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.contract import BASE_NAMES, base_matrix, regressor_values
from deltactl.control.sensing import Sensing
from deltactl.errors import InvalidInput
from deltactl.identification import base_analysis, design_excitation, identified_params, identify
from deltactl.identification.estimate import physical_parameters
from deltactl.identification.logs import Log

NOISE = 0.02  #: torque noise, N m (standard deviation, white at 1 kHz)
COUNTS = 2 ** 16  #: encoder counts per motor revolution
ROBOTS, SEEDS = 5, 10


def random_robot(rng, uniform_rods=False):
    """A robot with the paper's geometry and random inertia, drive, friction and payload.

    ``I2`` is drawn between 0.5 and 1.5 times a uniform rod's ``m2 L2^2 / 12`` (exactly that if
    ``uniform_rods``): a physical rod pair, whose ``rod_inertia`` is well away from zero.
    """
    p = Params.paper()
    f = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    m2 = p.m2 * f(0.5, 2)
    return dataclasses.replace(
        p, m1=p.m1 * f(0.5, 2), m2=m2, mP=p.mP * f(0.5, 2), I1=p.I1 * f(0.5, 2),
        I2=m2 * p.L2 ** 2 / 12 * (1.0 if uniform_rods else f(0.5, 1.5)), damping=f(0.05, 0.2),
        gear_ratio=f(5, 60), rotor_inertia=f(0, 1e-5), coulomb_friction=f(0.1, 1), coulomb_velocity=f(0.005, 0.05),
        payload=f(0, 0.5))


def truth(params):
    return base_matrix(params.L1, params.L2) @ regressor_values(params)


def simulated_log(params, trajectory, duration=10.0):
    """``(robot, t, theta quantised, u)`` of a PD run along ``trajectory`` (no torque noise yet)."""
    robot = Delta(params)
    res = simulate("pd", duration=duration, robot=robot, trajectory=trajectory, mode="sampled", disturbance=False,
                   sensing=Sensing(encoder_counts=COUNTS), gains={"Kp": 100.0, "Kd": 5.0})
    q = 2 * np.pi / (COUNTS * params.gear_ratio)
    return robot, res.t, q * np.round(res.theta / q), res.u


def noisy(t, theta, u, seed, lo=0, hi=None):
    u = u + np.random.default_rng(seed).normal(0.0, NOISE, u.shape)
    return Log("simulated", t[lo:hi], theta[lo:hi], u[lo:hi], 1000.0)


@pytest.fixture(scope="module")
def excitation():
    # the design is its first start's whatever the number of random trials (only reported): one
    return design_excitation(Delta(Params.paper()), max_iter=25, random_trials=1, seed=0)


@pytest.fixture(scope="module")
def runs(excitation):
    rng = np.random.default_rng(2025)
    return [(p, *simulated_log(p, excitation.trajectory)) for p in (random_robot(rng) for _ in range(ROBOTS))]


def test_base_parameters_confirmed_by_the_rank_over_the_workspace(measured):
    """Rank 6 of 8 (QR with pivoting) for three robots, a gap of 1e12 after the sixth singular value,
    and the null space of the regressor is that of ``base_matrix``."""
    rng = np.random.default_rng(4)
    for p in (Params.paper(), Params.industrial(), random_robot(rng)):
        a = base_analysis(Delta(p), samples=300)
        assert a.rank == 6 and a.confirmed(), a
        assert a.gap > 1e12 and a.singular_values[5] > 0.05
        assert set(a.pivots[6:]) <= {"m2", "reflected_inertia", "I1", "mP", "m1", "I2"}
        measured("base parameters: sigma7 / sigma6 of the stacked regressor (unit columns)", 1 / a.gap)
    assert a.combinations[2].startswith("joint_inertia = I1 + N^2 J_m + m2 L1^2 / 2 = I1 + N^2 J_m + 0.045 m2")


def test_each_base_parameter_within_two_percent(runs, measured):
    worst = np.zeros(len(BASE_NAMES))
    for k, (p, robot, t, theta, u) in enumerate(runs):
        ident = identify(noisy(t, theta, u, seed=k), robot)
        err = np.abs(ident.beta - truth(p)) / np.abs(truth(p))
        worst = np.maximum(worst, err)
    for name, e in zip(BASE_NAMES, worst):
        measured(f"identification: worst relative error of {name} ({ROBOTS} robots)", e)
    assert np.all(worst < 0.02), dict(zip(BASE_NAMES, worst))


def test_standard_deviations_are_honest(runs, measured):
    """Over 50 seeds (5 robots x 10 torque-noise draws) each 95 % interval covers the truth 85-100 % of the time."""
    z = []
    for k, (p, robot, t, theta, u) in enumerate(runs):
        for seed in range(SEEDS):
            ident = identify(noisy(t, theta, u, seed=[k, seed]), robot)
            z.append((ident.beta - truth(p)) / ident.std)
    cover = np.mean(np.abs(np.array(z)) < 1.96, axis=0)
    for name, c in zip(BASE_NAMES, cover):
        measured(f"identification: 95 % intervals missing the truth, {name} (50 seeds)", 1 - c)
    assert np.all((cover >= 0.85) & (cover <= 1.0)), dict(zip(BASE_NAMES, cover))


def test_validation_on_a_second_log_matches_the_residual(runs):
    p, robot, t, theta, u = runs[0]
    half = len(t) // 2
    ident = identify(noisy(t, theta, u, 7, hi=half), robot, validate=noisy(t, theta, u, 8, lo=half))
    assert ident.validation_rms is not None
    assert 0.5 < ident.validation_rms / ident.residual_rms < 2.0
    assert ident.residual_rms < 2 * NOISE


def test_physical_parameters_of_a_robot_with_uniform_rods(excitation):
    p = random_robot(np.random.default_rng(11), uniform_rods=True)
    robot, t, theta, u = simulated_log(p, excitation.trajectory)
    ident = identify(noisy(t, theta, u, 0), robot)
    want = {"m1": p.m1, "m2": p.m2, "mP": p.mP + p.payload, "I1": p.I1, "I2": p.I2, "damping": p.damping,
            "coulomb_friction": p.coulomb_friction}
    assert not ident.problems
    for name, v in want.items():
        assert ident.parameters[name] == pytest.approx(v, rel=0.05), name
    model = ident.params()
    np.testing.assert_allclose(truth(model), ident.beta, rtol=1e-12, atol=1e-15)
    assert model.gear_ratio == p.gear_ratio and model.rotor_inertia == p.rotor_inertia and model.payload == 0


def test_parameters_that_cannot_be_recovered_are_named():
    p = Params.paper()
    beta = truth(p)
    beta[3] = 0.01  # a positive rod_inertia: no uniform rod has it
    values, problems = physical_parameters(beta, p)
    assert values["m2"] is None and values["m1"] is None and "m2" in problems[0]
    with pytest.raises(InvalidInput, match="m2"):
        identified_params(beta, p)
    beta = truth(p)
    beta[0] = 0.2  # arm_mass below m2
    values, problems = physical_parameters(beta, p)
    assert values["m1"] is None and values["m2"] == pytest.approx(p.m2) and problems == [
        f"m1 comes out {0.2 - p.m2:.4g} kg, not positive"]
