"""The compiled closed loops against the numpy loops of ``tests/reference/loops.py`` (the paper's study).

Independent of the compiled laws and of the runtime's engines and reference: the numpy
laws (``tests/reference/laws.py``) on ``Delta``'s model terms, the plant
``Delta.forward_dynamics``, the joint reference from ``ik``, ``jacobian`` and
``jacobian_dot``.  The study's defaults throughout (30 % mismatch, disturbance on,
h = 0.1 ms, 1 kHz control in sampled mode).

What is asserted, and why:

- **CTC and arctan SMC**, sampled (zero-order hold, ``zoh_loop``) and continuous (RK4
  with the law at every stage, ``rk4_loop``) over 0.3 s: equal to rounding.  Against the
  adaptive DOP853 solution of the same ODE (``adaptive_loop``), the RK4 step's own error.
- **sgn SMC**: equal to rounding too.  ``sgn`` is piecewise constant, so a rounding
  difference in the state changes the torque only if some |s_i| at a law evaluation is
  within that difference of zero; the smallest |s_i| met is printed and asserted far
  above it.  (The adaptive solver is not used: the discontinuous right-hand side has no
  classical solution for it to converge to.)
- **NN-SMC**: ``gamma s / max(|s|, 1e-9)`` has the gain ``gamma / max(|s|, 1e-9)``, up to
  2e10 N m s/rad; the loop starts exactly on the sliding surface (s = 0), so a one-ulp
  difference in the state is amplified ~1e4 times per step.  Bitwise agreement therefore
  holds only until the first rounding difference between the two implementations
  (measured: 0.041 s continuous, 0.17 s sampled); the tests assert it over the first
  0.02 s / 0.1 s, and afterwards that the two implementations separate no more than the
  numpy loop separates from itself when its start is moved by one ulp, and that the RMS
  tracking errors agree.
"""

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.control.controllers import CTC, NNSMC, SMC
from tests.reference import loops

T = 0.3  # s, the horizon of the rounding-level comparisons
MODEL = Params.paper().scaled(1.3)

LOOPS = {"ctc": CTC(), "smc-arctan": SMC(switching="arctan"), "smc-sgn": SMC(), "nnsmc": NNSMC()}
#: Rounding-level agreement of the states (rad, rad/s) over T (measured <= 2e-16 rad, 1.9e-13 rad/s).
STATE_TOL = 1e-13
#: ... and of the torques, relative to their largest value (measured <= 8e-13: arctan SMC's gain
#: Ks c 2/pi ~ 380 N m s/rad multiplies the rate's rounding).
TORQUE_RTOL = 1e-11
#: NN-SMC: bitwise agreement is asserted up to these times (measured first difference 0.041 s / 0.17 s).
NN_EXACT = {"continuous": 0.02, "sampled": 0.1}


def spec(name):
    c = LOOPS[name]
    return c.name, c.gain_blocks()


@pytest.fixture(scope="module")
def model():
    return Delta(MODEL)


def _perturbed_starts(robot):
    """The start on the trajectory, and three starts each one ulp away in one joint angle."""
    ref0 = loops.joint_reference(robot, [0.0])[0][0]
    X0 = loops.initial_state("nnsmc", ref0)
    out = []
    for i in range(3):
        X = X0.copy()
        X[i] = np.nextafter(X[i], np.inf)
        out.append(X)
    return out


def _run_both(robot, model, mode):
    """Compiled runs (simulate) and numpy runs of every loop, plus NN-SMC from three one-ulp-moved starts."""
    names = list(LOOPS)
    compiled = {n: simulate(LOOPS[n], robot=robot, duration=T, mode=mode, output_rate=10000.0) for n in names}
    specs = [spec(n) for n in names] + [spec("nnsmc")] * 3
    ref0 = loops.joint_reference(robot, [0.0])[0][0]
    X0 = [loops.initial_state(c, ref0) for c, _ in specs[:len(names)]] + _perturbed_starts(robot)
    loop = loops.zoh_loop if mode == "sampled" else loops.rk4_loop
    runs = loop(robot, model, specs, T, X0=X0)
    return compiled, dict(zip(names, runs)), runs[len(names):]


@pytest.fixture(scope="module", params=["sampled", "continuous"])
def both(request, robot, model):
    return request.param, _run_both(robot, model, request.param)


@pytest.mark.parametrize("name", ["ctc", "smc-arctan", "smc-sgn"])
def test_smooth_and_sgn_loops_equal_to_rounding(both, name, measured):
    mode, (compiled, ref, _) = both
    c, r = compiled[name], ref[name]
    assert c.t.shape == r.t.shape == (int(round(T * 1e4)) + 1,)
    np.testing.assert_allclose(c.t, r.t, rtol=0, atol=1e-12)
    e_theta = np.max(np.abs(c.theta - r.theta))
    e_rate = np.max(np.abs(c.dtheta - r.X[:, 3:6]))
    e_u = np.max(np.abs(c.u - r.u)) / np.max(np.abs(r.u))
    measured(f"compiled vs numpy {mode} loop over {T} s, theta, {name}", e_theta, "rad")
    measured(f"compiled vs numpy {mode} loop over {T} s, torque, {name} (relative)", e_u)
    assert e_theta < STATE_TOL and e_rate < 10 * STATE_TOL and e_u < TORQUE_RTOL
    assert np.ptp(c.theta, axis=0).min() > 0.1  # the loops really ran along the circle


def test_sgn_smc_never_meets_a_rounding_tie(both, robot, measured):
    """Why sgn SMC stays bitwise: at every law evaluation each |s_i| is far from the rounding level."""
    mode, (_, ref, _) = both
    r = ref["smc-sgn"]
    every = 10 if mode == "sampled" else 1  # the law's evaluations (the first RK4 stage in continuous mode)
    X, t = r.X[:-1:every], r.t[:-1:every]
    R, _ = loops.joint_reference(robot, t)
    lam = LOOPS["smc-sgn"].Lambda
    s = (X[:, 3:6] - R[:, 3:6]) + lam * (X[:, 0:3] - R[:, 0:3])
    flips = int(np.sum(np.diff(np.sign(s), axis=0) != 0))
    s_min = float(np.min(np.abs(s[1:])))  # s = 0 exactly at the start, on the trajectory
    measured(f"sgn SMC, {mode}: smallest |s_i| at a law evaluation over {T} s (rad/s)", s_min)
    assert flips > 50  # it does chatter
    assert s_min > 1e6 * STATE_TOL


def test_nnsmc_equal_until_rounding_is_amplified(both, measured):
    mode, (compiled, ref, perturbed) = both
    c, r = compiled["nnsmc"], ref["nnsmc"]
    exact = r.t <= NN_EXACT[mode] + 1e-12
    e_exact = np.max(np.abs(c.theta[exact] - r.theta[exact]))
    measured(f"compiled vs numpy {mode} loop, NN-SMC, theta over the first {NN_EXACT[mode]} s", e_exact, "rad")
    assert e_exact < STATE_TOL
    # afterwards: no farther apart than the numpy loop from itself started one ulp away
    e_all = np.max(np.abs(c.theta - r.theta))
    e_self = max(np.max(np.abs(p.theta - r.theta)) for p in perturbed)
    measured(f"compiled vs numpy {mode} loop, NN-SMC, theta over {T} s", e_all, "rad")
    measured(f"numpy {mode} loop vs itself from a start one ulp away, NN-SMC, theta over {T} s", e_self, "rad")
    assert e_self > 1e3 * STATE_TOL  # the loop itself amplifies one ulp ...
    assert e_all < 3 * e_self  # ... and the two implementations differ by no more than that
    bound = {"continuous": 3e-4, "sampled": 7e-8}[mode]  # 21x / 9x the measured 1.4e-5 / 7.8e-9 rad
    assert e_all < bound


def test_nnsmc_tracking_statistics_agree(both, robot, measured):
    mode, (compiled, ref, perturbed) = both
    c, r = compiled["nnsmc"], ref["nnsmc"]

    def rms(theta):
        return float(np.sqrt(np.mean((theta - c.theta_d) ** 2)))

    d = abs(rms(r.theta) / rms(c.theta) - 1)
    spread = max(abs(rms(p.theta) / rms(r.theta) - 1) for p in perturbed)
    measured(f"compiled vs numpy {mode} loop, NN-SMC, RMS joint error over {T} s (relative)", d)
    measured(f"numpy {mode} loop vs itself one ulp away, NN-SMC, RMS joint error over {T} s (relative)", spread)
    # continuous: the chattering makes a 0.3 s RMS a noisy statistic (measured 5.2 %, the one-ulp spread 2.0 %)
    assert d < {"continuous": 0.15, "sampled": 1e-6}[mode]


ADAPTIVE = {  # horizon (s), DOP853 rtol = atol, assert (rad), measured (rad)
    "ctc": (0.3, 1e-13, 2e-13, 2.2e-14),
    "smc-arctan": (0.05, 1e-10, 2e-10, 1.9e-11),
}


@pytest.mark.parametrize("name", list(ADAPTIVE))
def test_rk4_loop_against_an_adaptive_solver(robot, model, name, measured):
    """The compiled continuous loop (RK4, h = 0.1 ms) against DOP853 on the numpy law: RK4's own error.

    arctan SMC's fast mode (~1.6e4 1/s) makes the explicit adaptive solver take steps at its
    stability limit, so its horizon is short; DOP853's evaluations are capped (it raises).
    """
    T_a, tol_ivp, bound, _ = ADAPTIVE[name]
    c = simulate(LOOPS[name], robot=robot, duration=T_a, output_rate=1000.0)
    r, = loops.adaptive_loop(robot, model, [spec(name)], c.t, rtol=tol_ivp, atol=tol_ivp, max_step=1e-2,
                             max_evaluations=20_000)
    err = np.max(np.abs(c.theta - r.theta))
    measured(f"compiled RK4 loop (h = 0.1 ms) vs DOP853 (rtol {tol_ivp:g}) over {T_a} s, theta, {name}", err, "rad")
    assert err < bound


def test_adaptive_solver_is_capped(robot, model):
    with pytest.raises(loops.EvaluationCap):
        loops.adaptive_loop(robot, model, [spec("smc-arctan")], [0.0, 0.05], rtol=1e-10, atol=1e-10,
                            max_evaluations=200)


#: A drive limit below the disturbance's amplitude: the disturbance alone exceeds it (N m).
SAT_LIMIT, SAT_DISTURBANCE = 15.0, 40.0


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_the_disturbance_acts_beyond_the_drive_limit(robot, model, mode, measured):
    """``sat(u) + d``: the drive clips its own torque, not the load's disturbance.

    With a 15 N m limit and a 40 N m disturbance, a plant under ``sat(u + d)`` could never feel
    more than 15 N m; the compiled loop must equal the numpy loop that clips ``u`` alone.
    """
    import dataclasses

    params = dataclasses.replace(robot.params, torque_limit=SAT_LIMIT)
    duration = 0.05 if mode == "sampled" else 0.02  # the numpy RK4 loop takes 1 s per 10 ms here
    c = simulate("ctc", params=params, duration=duration, mode=mode, output_rate=10000.0,
                 disturbance=SAT_DISTURBANCE)
    loop = loops.zoh_loop if mode == "sampled" else loops.rk4_loop
    r, = loop(robot, model, [spec("ctc")], duration, disturbance_scale=SAT_DISTURBANCE,
              limit=SAT_LIMIT)
    sat = np.mean(np.any(np.abs(r.u) > SAT_LIMIT, axis=1))
    assert sat > 0.3, sat  # the drive saturates (measured: 66 % of the samples
    # continuous, 86 % sampled)
    err = np.max(np.abs(c.theta - r.theta))
    measured(f"compiled vs numpy {mode} loop, CTC saturated at {SAT_LIMIT:g} N m under a "
             f"{SAT_DISTURBANCE:g} N m disturbance, theta", err, "rad")
    assert err < STATE_TOL
