"""Plans checked by independent evidence: forward dynamics, an adaptive integrator, differences of the samples.

The planner builds its torques by inverse dynamics and its checks replay them through
``plant_step``; here they are checked another way: the compiled forward dynamics under the
planned torques (DOP853, adaptive) reproduces the planned motion; forward dynamics of the
sampled torques gives the sampled accelerations; the samples' rates and accelerations are the
derivatives of their angles and rates; the bisection's duration is the shortest (1 % less
violates a limit); and the optimal cycle is the fastest.
"""

import numpy as np
import pytest

from deltactl.planning.path import clearance_violation
from deltactl.planning.task import PLANNING_FRACTION, SINGULARITY_THRESHOLD
from deltactl.planning.timescale import BaselineLeg, limit_ratio
from deltactl.planning.verify import REPLAY_TOLERANCE, samples
from tests.planning_support import planned, planned_with_damping
from tests.reference.ivp import solve_ivp_bounded

METHODS = ("optimal", "polynomial", "cycloidal")


def _samples(plan):
    t, th, dth, ddth, u = samples(plan.cycle)
    return t, plan.cycle.robot.fk(th), th, dth, ddth, u


def test_the_optimal_leg_replays_on_the_forward_dynamics_by_an_adaptive_integrator(within):
    plan = planned("optimal")
    cycle, robot = plan.cycle, plan.cycle.robot
    T1 = cycle.starts[1]
    t, x, th, dth, _, _ = _samples(plan)

    def rhs(tt, y):
        u = cycle.state(np.array([tt]))[3][0]  # the planned torque at any instant
        return np.concatenate([y[3:], robot.forward_dynamics(y[:3], y[3:], u)])

    keep = t <= T1 + 1e-12
    # the torque is smooth between the spline's knots and kinks at them, so the leg is integrated
    # knot to knot: no step straddles a kink (across them, DOP853 rejected half its steps, took
    # 8,400 evaluations and its own error, 1e-7 m, hid the plan's; knot to knot 2,700, 3.6e-14 m)
    edges = np.unique(np.concatenate([cycle.legs[0].t, [T1]]))
    edges = edges[edges <= T1]
    seg = np.clip(np.searchsorted(edges, t[keep], side="right") - 1, 0, len(edges) - 2)
    y, ys, budget = np.concatenate([th[0], dth[0]]), [], 40_000
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        t_seg = t[keep][seg == i]
        t_in = np.unique(np.concatenate([t_seg, [b]]))
        sol = solve_ivp_bounded(rhs, (a, b), y, rtol=1e-8, atol=1e-12, max_step=1e-3, t_eval=t_in,
                                max_evaluations=budget)
        budget -= sol.nfev
        ys.append(sol.y[:, np.searchsorted(t_in, t_seg)])
        y = sol.y[:, -1]
    y_all = np.hstack(ys)
    assert y_all.shape[1] == int(np.sum(keep))
    err = np.max(np.linalg.norm(robot.fk(y_all[:3].T) - x[keep], axis=1))
    # measured 3.5e-14 m: rounding (the planned angles are cubic between knots)
    within("plan: optimal leg under its torques, DOP853 on forward dynamics, platform deviation",
           err, 5e-13, "m")


@pytest.mark.parametrize("method", METHODS)
def test_the_plans_own_replay_on_the_compiled_plant_is_within_tolerance(method, within, measured):
    rep = planned(method).verification["replay"]
    within(f"plan {method}: open-loop replay (plant_step, 0.1 ms), worst leg", max(rep["leg_max_error_m"]), 1e-5,
           "m")  # measured 1.2e-6 (optimal), 2.6e-6 (polynomial) m
    assert rep["cycle_max_error_m"] <= REPLAY_TOLERANCE and rep["verified_over"] == "cycle"
    measured(f"plan {method}: open-loop replay over the cycle", rep["cycle_max_error_m"], "m")


@pytest.mark.parametrize("method", METHODS)
def test_sampled_torques_give_the_sampled_accelerations_by_forward_dynamics(method, within):
    plan = planned(method)
    _, _, th, dth, ddth, u = _samples(plan)
    fd = plan.cycle.robot.forward_dynamics(th, dth, u)
    within(f"plan {method}: forward dynamics of the torques - planned acceleration (relative)",
           np.max(np.abs(fd - ddth)) / np.max(np.abs(ddth)), 1e-12)  # measured 4.6e-16 (1e-13 before)


@pytest.mark.parametrize("method", METHODS)
def test_every_sample_keeps_the_limits_the_lift_clearance_and_the_workspace(method):
    plan = planned(method)
    t, x, th, dth, ddth, u = _samples(plan)
    task = plan.task
    assert np.allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12) and t[-1] == pytest.approx(plan.cycle_time_s)
    assert np.max(np.abs(u)) <= task.limits.torque
    assert np.max(clearance_violation(x, task.pick, task.place, task.path().z_lift)) <= 1e-9
    assert np.min(np.min(plan.cycle.robot.singularity_measures(th), axis=1)) >= SINGULARITY_THRESHOLD
    # rest at pick, at place (at the start of the second leg) and at pick again
    for k in (0, int(round(plan.cycle.starts[1] * 1e3)), len(t) - 1):
        assert np.max(np.abs(dth[k])) < 1e-12 and np.max(np.abs(ddth[k])) < 1e-9
    assert np.allclose(x[[0, -1]], task.pick, atol=1e-12)
    assert np.allclose(x[int(round(plan.cycle.starts[1] * 1e3))], task.place, atol=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_sampled_rates_and_accelerations_are_the_derivatives_of_the_samples(method, within):
    """Simpson's rule over two samples: exact for a cubic, as the motion is between the optimal plan's knots;
    the jerk jumps at those knots (and where a baseline's corners meet the lines), which central differences
    of 1 ms samples cannot follow (their error reaches 11 % of the peak acceleration)."""
    h = 1e-3
    _, _, th, dth, ddth, _ = _samples(planned(method))
    within(f"plan {method}: angle - Simpson integral of the rates over 2 ms",
           np.max(np.abs(th[:-2] + h / 3 * (dth[:-2] + 4 * dth[1:-1] + dth[2:]) - th[2:])), 5e-5, "rad")
    within(f"plan {method}: rate - Simpson integral of the accelerations over 2 ms",
           np.max(np.abs(dth[:-2] + h / 3 * (ddth[:-2] + 4 * ddth[1:-1] + ddth[2:]) - dth[2:])), 0.5, "rad/s")
    # measured: 5.4e-6 rad and 0.053 rad/s (optimal), 4.4e-6 rad and 0.027 rad/s (baselines), against
    # changes of up to 0.033 rad and 1.5 rad/s over the 2 ms


@pytest.mark.parametrize("law", ("polynomial", "cycloidal"))
def test_the_bisection_finds_the_shortest_baseline(law):
    plan = planned(law)
    robot, task = plan.cycle.robot, plan.task
    for leg in plan.cycle.legs:
        ratio, parts = limit_ratio(robot, leg, task.limits)
        assert PLANNING_FRACTION * 0.999 < ratio <= PLANNING_FRACTION
        shorter = BaselineLeg(robot, leg.path, law, 0.99 * leg.duration, leg.reverse)
        assert limit_ratio(robot, shorter, task.limits)[0] > 1.0  # 1 % faster breaks the torque limit


def test_the_optimal_cycle_is_faster_than_both_baselines(measured):
    plan = planned("optimal")
    for cycle in plan.baselines.values():
        assert plan.cycle_time_s < cycle.duration
    speedup = plan.record()["speedup_over_best_baseline"]
    measured("plan: optimal speed-up over the best baseline (paper robot, 0.5 kg)", speedup)
    assert 2.0 < speedup < 3.0  # measured 2.4
    assert plan.solver["return_leg"].startswith("time reversal")


def test_speed_and_jerk_limits_hold_at_every_sample():
    free = planned("optimal", torque_margin=0.0)  # at the torque limit, where the rate limit binds
    plan = planned("optimal", speed_limit=12.0, jerk_limit=2e5, torque_margin=0.0)
    _, _, _, dth, ddth, _ = _samples(plan)
    assert np.max(np.abs(dth)) <= 12.0 and np.max(np.abs(_samples(free)[3])) > 15  # the limit binds
    assert np.max(np.abs(np.diff(ddth, axis=0))) * 1e3 <= 2e5
    assert free.cycle_time_s < plan.cycle_time_s < min(c.duration for c in plan.baselines.values())


def test_with_friction_the_return_leg_is_solved_and_verified():
    plan = planned_with_damping()
    assert plan.solver["return_leg"].startswith("solved") and plan.solver["legs"][1]["iterations"] > 0
    _, _, th, dth, ddth, u = _samples(plan)
    assert np.max(np.abs(u)) <= plan.task.limits.torque
    assert max(plan.verification["replay"]["leg_max_error_m"]) < 1e-5
    assert plan.cycle_time_s < min(c.duration for c in plan.baselines.values())
