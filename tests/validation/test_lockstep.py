"""The lockstep loops against the scalar engine, lane by lane (``deltactl.simulation.batch``).

Every lane of a lockstep group must be the scalar engine's run of the same sample: bitwise for
SMC and NN-SMC (their lanes take the exact vector math, the scalar libm's bits, because the
switching on ``s`` amplifies a last-bit difference to 1e-4 within 0.2 s, see
``tests/validation/test_loops.py``), and to
<= 1e-12 relative in theta for CTC, PD and the adaptive CTC, whose lanes use glibc's libmvec
sin, cos, tanh, asin, atan2 and exp (measured <= 1.2e-15 after 0.2 s).  Groups are not a
multiple of the lanes and hold a lane that diverges mid-run (a disturbance that flings the
robot out of its workspace), which must stop at the scalar run's time while the others go on.
"""

import dataclasses

import numpy as np
import pytest

from deltactl import Delta, Params, simulate
from deltactl.contract import CONTROLLER_NAMES
from deltactl.control.controllers import make_controller
from deltactl.control.sensing import Sensing
from deltactl.errors import InvalidInput
from deltactl.simulation import batch
from deltactl.simulation.batch import Run, lockstep_covers, run_many, simulate_many
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.lockstep import EXACT_LAWS, lockstep_loop
from deltactl.simulation.runner import run_horizon

pytestmark = pytest.mark.timeout(900)  # a first use compiles each controller's loop (15 s, more under load)
P = Params.paper()
RTOL = 1e-12  # relative in theta, the lockstep's promise where a lane's math is libmvec's


def _fling(t):
    """The paper's disturbance, then 1e6 N m from t = 0.02 s: the robot leaves its workspace."""
    t = np.asarray(t, float)
    base = np.column_stack([np.sin(20 * t), np.cos(20 * t), np.sin(20 * t)])
    return np.where(t[:, None] > 0.02, 1e6, base)


def _late_fling(t):
    """The paper's disturbance, then 1e6 N m from t = 1 s."""
    t = np.asarray(t, float)
    paper = np.column_stack([np.sin(20 * t), np.cos(20 * t), np.sin(20 * t)])
    return np.where(t[:, None] > 1.0, 1e6, paper)


def _runs(n, fling_at=None):
    runs = [Run(P, P.scaled(1.3 - 0.04 * i), 0.5 + 0.15 * i) for i in range(n)]
    if fling_at is not None:
        runs[fling_at] = Run(P, P.scaled(1.1), _fling)
    return runs


def _assert_same(lane, scalar, exact):
    """A lane's result against the scalar run's: the same samples, theta and metrics.

    A flung lane's theta is compared up to the fling only: 1e6 N m then amplifies the
    vector math's last bits (2e-13 rad by the time it leaves the workspace).
    """
    assert lane.complete == scalar.complete and lane.diverged_at == scalar.diverged_at
    assert lane.theta.shape == scalar.theta.shape
    if not scalar.complete:
        before = scalar.t <= 0.02
        np.testing.assert_allclose(lane.theta[before], scalar.theta[before], rtol=0 if exact else RTOL, atol=0)
        return
    if exact:
        assert np.array_equal(lane.theta, scalar.theta) and np.array_equal(lane.u, scalar.u)
    else:
        np.testing.assert_allclose(lane.theta, scalar.theta, rtol=RTOL, atol=0)
    for k, v in scalar.metrics.items():
        if k != "wall_time_s":
            assert lane.metrics[k] == pytest.approx(v, rel=1e-9 if not exact else 1e-14, nan_ok=True), k


@pytest.fixture(scope="module")
def horizon():
    return Horizon(Delta(P), duration=0.05)


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_every_lane_is_the_scalar_run(horizon, controller):
    runs = _runs(11, fling_at=3)  # not a multiple of 4 or 8; one lane leaves the workspace
    lanes = run_many(horizon, controller, runs, trajectories=True)
    for r, lane in zip(runs, lanes):
        scalar = run_horizon(horizon, controller, r.model_params, r.disturbance, params=r.params)
        _assert_same(lane, scalar, controller in EXACT_LAWS)
    assert not lanes[3].complete and 0.02 < lanes[3].diverged_at < 0.05
    assert all(res.complete for i, res in enumerate(lanes) if i != 3)


@pytest.mark.parametrize("controller", ["ctc", "nnsmc"])
def test_paper_length_runs_agree(controller):
    """2 s, the paper's horizon: theta within 1e-12 relative (bitwise for NN-SMC)."""
    hz = Horizon(Delta(P), duration=2.0)
    runs = _runs(5)
    lanes = run_many(hz, controller, runs, trajectories=True)
    for r, lane in zip(runs, lanes):
        scalar = run_horizon(hz, controller, r.model_params, r.disturbance, params=r.params)
        _assert_same(lane, scalar, controller in EXACT_LAWS)
        np.testing.assert_allclose(lane.final_state[:3], scalar.final_state[:3], rtol=RTOL, atol=0)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_the_loop_freezes_a_lane_whose_state_turns_non_finite(mode):
    """The C loop itself: a NaN disturbance on lane 1 from stage time 74 turns its state NaN at
    step 36; the loop records that step, keeps the lane's last finite state (the sampled loop:
    its state at the call's start), writes NaN for its later samples, and leaves the other
    lanes' bits as they are without it."""
    hz = Horizon(Delta(P), duration=0.01, mode=mode)  # 100 steps: 10 samples of 10
    ctrl = make_controller("ctc")
    group = [batch._lane(hz, ctrl, Run(P, P.scaled(1.3 - 0.1 * i), 1.0), False) for i in range(4)]
    loop = lockstep_loop(hz.robot.library, "ctc", lanes=4, vector_math=0, mode=mode)
    chunk = next(iter(hz.chunks()))

    def advance(poison):
        per_lane = [loop.lanes_of([getattr(g.inputs, a) for g in group]) for a in ("p", "p_hat", "gains")]
        limit = loop.lanes_of([[g.inputs.limit] for g in group])[0].copy()
        X, diverged = loop.lanes_of([g.X0 for g in group]), np.full(4, -1, dtype=np.int64)
        start = X.copy()
        d = batch._disturbances(hz, chunk, group, 4, {}).copy()
        if poison:
            d[74:, :, 1] = np.nan
        if mode == "continuous":
            Xs, us = loop.run(chunk.samples, hz.k_out, chunk.ref, d, *per_lane, hz.h, limit, X, diverged)
        else:
            Xs, us = batch._SampledGroup(hz, loop, group).run(chunk, d, per_lane, limit, X, diverged)
        return start, X, Xs, us, diverged

    start, X, Xs, us, div = advance(True)
    _, X0, Xs0, us0, div0 = advance(False)
    assert list(div0) == [-1] * 4 and list(div) == [-1, 36, -1, -1]
    others = [0, 2, 3]
    assert np.array_equal(X[:, others], X0[:, others]) and np.array_equal(Xs[:, :, others], Xs0[:, :, others])
    assert np.all(np.isfinite(X[:, 1]))  # continuous: the state before step 36, kept
    if mode == "sampled":
        assert np.array_equal(X[:, 1], start[:, 1])
    assert np.array_equal(Xs[:3, :, 1], Xs0[:3, :, 1]) and np.all(np.isnan(Xs[3:, :, 1]))
    assert np.array_equal(us[:4, :, 1], us0[:4, :, 1]) and np.all(np.isnan(us[4:, :, 1]))


def test_runs_of_several_chunks_agree():
    """2.5 s: a whole chunk and a shorter one, whose disturbance array replaces the first's."""
    hz = Horizon(Delta(P), duration=2.5)
    assert [c.samples for c in hz.chunks()] == [2000, 500]
    runs = _runs(5)
    runs[1] = Run(P, P.scaled(1.2), _late_fling)  # a callable among scaled lanes, diverging at 1 s
    lean = run_many(hz, "nnsmc", runs)
    for r, lane in zip(runs, lean):
        scalar = run_horizon(hz, "nnsmc", r.model_params, r.disturbance, params=r.params)
        assert lane.complete == scalar.complete and lane.diverged_at == scalar.diverged_at
        for k, v in scalar.metrics.items():
            if k != "wall_time_s":
                assert lane.metrics[k] == pytest.approx(v, rel=1e-14, nan_ok=True), k
    assert not lean[1].complete and all(res.complete for i, res in enumerate(lean) if i != 1)


def test_metrics_only_results_keep_the_metrics(horizon):
    runs = _runs(3)
    full = run_many(horizon, "ctc", runs, trajectories=True)
    lean = run_many(horizon, "ctc", runs)
    for a, b in zip(full, lean):
        assert b.theta.shape == (0, 3)
        for k in a.metrics:
            if k != "wall_time_s":
                assert b.metrics[k] == pytest.approx(a.metrics[k], rel=1e-13)


def test_simulate_many_groups_and_orders_runs():
    res = simulate_many(["ctc", "nnsmc", "ctc"], duration=[0.02, 0.02, 0.04], mismatch=[1.3, 1.2, 1.1],
                        disturbance=[1.0, 0.5, 0.0], trajectories=True)
    assert [r.options["controller"] for r in res] == ["ctc", "nnsmc", "ctc"]
    assert [len(r.t) for r in res] == [21, 21, 41]
    assert [r.options["mismatch"] for r in res] == [1.3, 1.2, 1.1]


def test_a_width_other_than_a_power_of_two_is_refused_before_any_compile():
    with pytest.raises(InvalidInput, match=r"lanes=12: a lockstep build's width is one of 1, 2, 4, 8, 16"):
        simulate_many("ctc", duration=0.01, mismatch=[1.0, 1.1], lanes=12)


def test_two_lanes_are_the_scalar_runs(horizon):
    runs = _runs(3)
    for r, lane in zip(runs, run_many(horizon, "nnsmc", runs, lanes=2, trajectories=True)):
        _assert_same(lane, run_horizon(horizon, "nnsmc", r.model_params, r.disturbance, params=r.params), True)


def test_simulate_many_groups_runs_of_different_modes():
    """Per-run modes and control rates: each run is simulate's, bit for bit for NN-SMC."""
    modes, rates = ["sampled", "continuous", "sampled", "sampled"], [1000.0, 1000.0, 2000.0, 1000.0]
    res = simulate_many("nnsmc", duration=0.02, mismatch=[1.3, 1.2, 1.1, 1.0], mode=modes,
                        control_rate=rates, trajectories=True)
    assert [(r.options["mode"], r.options["control_rate"]) for r in res] == [
        ("sampled", 1000.0), ("continuous", None), ("sampled", 2000.0), ("sampled", 1000.0)]
    for r, m, rate, mis in zip(res, modes, rates, [1.3, 1.2, 1.1, 1.0]):
        one = simulate("nnsmc", duration=0.02, mismatch=mis, mode=m, control_rate=rate)
        assert r.options["engine"] == "lockstep"
        assert np.array_equal(r.theta, one.theta) and np.array_equal(r.u, one.u)


def test_simulate_many_refuses_lists_of_different_lengths():
    with pytest.raises(InvalidInput, match="the per-run lists differ in length"):
        simulate_many("ctc", duration=0.01, mismatch=[1.0, 1.1], disturbance=[1.0])


# -- the sampled mode ------------------------------------------------------------------------------

def _sensed(n, fling_at=None, delay=2):
    """``n`` sampled-mode runs of ``_runs``'s robots, each with its own encoder, noise and seed."""
    runs = _runs(n, fling_at)
    for i, r in enumerate(runs):
        r.sensing = Sensing(encoder_counts=2048 * (1 + i % 2), noise=2e-5 * (i % 3), seed=i,
                            delay=delay)
    return runs


def _sampled_lanes_bitwise(hz, controller, runs):
    """``runs`` in lockstep, each lane checked against its scalar sampled run; the lanes."""
    lanes = run_many(hz, controller, runs, trajectories=True)
    for r, lane in zip(runs, lanes):
        scalar = run_horizon(hz, controller, r.model_params, r.disturbance, params=r.params,
                             sensing=r.sensing)
        _assert_bitwise(lane, scalar)
    return lanes


def _assert_bitwise(lane, scalar):
    """A sampled lane against the scalar sampled engine's run: every sample and metric identical."""
    assert lane.complete == scalar.complete and lane.diverged_at == scalar.diverged_at
    for name in ("t", "theta", "dtheta", "x", "u", "u_cmd"):
        assert np.array_equal(getattr(lane, name), getattr(scalar, name)), name
    assert {k: v for k, v in lane.metrics.items() if k != "wall_time_s"} == pytest.approx(
        {k: v for k, v in scalar.metrics.items() if k != "wall_time_s"}, rel=0, abs=0, nan_ok=True)
    if scalar.complete:
        assert np.array_equal(lane.final_state, scalar.final_state)


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_sampled_lanes_are_the_scalar_runs_bitwise(controller):
    """Sampled at 1 kHz with encoders, noise and a delay of 2 periods: 11 lanes, one flung out.

    Every law's sampled lanes take the exact vector math (the encoder's rounding would turn a
    last-bit difference into a count), so each lane is the scalar sampled engine's run bit for bit.
    """
    hz = Horizon(Delta(P), duration=0.05, mode="sampled", control_rate=1000.0)
    runs = _sensed(11, fling_at=3)
    lanes = _sampled_lanes_bitwise(hz, controller, runs)
    assert not lanes[3].complete and 0.02 < lanes[3].diverged_at < 0.05
    assert all(res.complete for i, res in enumerate(lanes) if i != 3)
    assert lanes[0].options["engine"] == "lockstep" and lanes[0].options["sensing"]["delay"] == 2


@pytest.mark.parametrize("controller", CONTROLLER_NAMES)
def test_sampled_paper_length_runs_are_bitwise(controller):
    """2 s sampled, 5 lanes (not a multiple of B) with encoders and noise, one diverging at 1 s."""
    hz = Horizon(Delta(P), duration=2.0, mode="sampled", control_rate=1000.0, output_rate=500.0)
    runs = _sensed(5, delay=1)
    runs[2] = Run(P, P.scaled(1.1), _late_fling, sensing=runs[2].sensing)
    lanes = _sampled_lanes_bitwise(hz, controller, runs)
    assert not lanes[2].complete and 1.0 < lanes[2].diverged_at < 1.1
    assert sum(res.complete for res in lanes) == 4


def test_sampled_output_between_control_instants():
    """Output samples between period ends (each plant step's state sampled), ideal and measured."""
    hz = Horizon(Delta(P), duration=0.03, mode="sampled", control_rate=400.0, output_rate=2000.0)
    runs = _runs(3)
    runs[1].sensing = Sensing(noise=1e-5, seed=4)
    _sampled_lanes_bitwise(hz, "nnsmc", runs)


@dataclasses.dataclass(frozen=True)
class _FutureSensing(Sensing):
    """A sensing with an option the lockstep loop does not implement (a stand-in for a new one)."""

    feedforward: float = 0.0


def test_runs_beyond_the_lockstep_go_to_the_scalar_engine():
    """simulate_many never refuses or changes a run beyond the lockstep: the scalar runs it."""
    sensing = Sensing(encoder_counts=4096, delay=1)
    fast, = simulate_many("smc", duration=0.02, mode="sampled", sensing=sensing, trajectories=True)
    assert fast.options["engine"] == "lockstep"
    new = _FutureSensing(encoder_counts=4096, delay=1, feedforward=1.0)
    hz = Horizon(Delta(P), duration=0.02, mode="sampled")
    assert lockstep_covers(hz, sensing) and not lockstep_covers(hz, new)
    routed = simulate_many("smc", duration=[0.02, 0.02], mode="sampled", sensing=[sensing, new])
    assert [r.options["engine"] for r in routed] == ["lockstep", "compiled"]
    assert routed[1].options["sensing"]["feedforward"] == 1.0
    X0 = hz.reference_at_start()[0:6]
    cont, = simulate_many("ctc", duration=0.02, initial=X0)  # an option of run_horizon alone
    assert cont.options["engine"] == "compiled"
    with pytest.raises(InvalidInput, match="beyond the lockstep"):
        run_many(hz, "smc", [Run(P, P.scaled(1.3), sensing=new)])


def test_sweep_rows_are_the_scalar_engines():
    """A sweep batch in lockstep gives the scalar engine's rows (paired design, same order)."""
    from deltactl.contract import METRIC_KEYS
    from deltactl.sweep import draws

    cfg = dict(controllers=["ctc", "nnsmc"], mass_mismatch=(0.7, 1.3), disturbance_scale=(0.0, 2.0),
               payload=(0.0, 0.5), seed=3, duration=0.05, h=1e-4)
    idx = list(range(10))
    fast, slow = draws.run_batch(cfg, idx), draws.run_batch({**cfg, "engine": "compiled"}, idx)
    first = 2 + len(draws.DRAW_COLUMNS)
    wall = first + METRIC_KEYS.index("wall_time_s")
    assert [r[:first] for r in fast] == [r[:first] for r in slow]
    for a, b in zip(fast, slow):
        assert a[-2:] == b[-2:]
        for j in range(first, len(a) - 2):
            if j != wall:
                assert a[j] == pytest.approx(b[j], rel=1e-9 if a[1] == "ctc" else 1e-14), (a[:2], j)


def test_sampled_sweep_rows_are_the_scalar_engines():
    """A sampled sweep batch with angle noise (a seed per sample) in lockstep: the scalar's rows."""
    from deltactl.contract import METRIC_KEYS
    from deltactl.sweep import draws

    cfg = dict(controllers=["ctc", "nnsmc"], mass_mismatch=(0.7, 1.3), disturbance_scale=(0.0, 2.0),
               payload=(0.0, 0.5), seed=3, duration=0.05, h=1e-4, mode="sampled",
               control_rate=1000.0, noise=(0.0, 1e-4))
    idx = list(range(10))
    fast, slow = draws.run_batch(cfg, idx), draws.run_batch({**cfg, "engine": "compiled"}, idx)
    first = 2 + len(draws.DRAW_COLUMNS)
    wall = first + METRIC_KEYS.index("wall_time_s")
    assert [r[:first] + r[-2:] for r in fast] == [r[:first] + r[-2:] for r in slow]
    for a, b in zip(fast, slow):  # the same samples; the metrics summed chunk by chunk, not at once
        assert [a[j] for j in range(first, len(a) - 2) if j != wall] == pytest.approx(
            [b[j] for j in range(first, len(b) - 2) if j != wall], rel=1e-14, abs=0)


def test_exact_vector_math_is_the_scalar_libms_bit_for_bit():
    """The exact lanes' vector sin, cos (alone and as one sincos), tanh, exp, asin and atan2
    (glibc's __sin_fma / __cos_fma, tanh on __expm1_fma, __exp_fma, __ieee754_asin_fma and
    __ieee754_atan2_fma arithmetic, four lanes a call) against the scalar libm: 2^21 arguments
    over [-3.2, 3.2], 2^20 over [-1, 1], 2^20 over [-40, 40] and up to 2^27, 2^20 log-uniform
    over [2^-60, 2^10], every branch point, the signed zeros, infinities and NaN; 2^21 atan2
    pairs over every quadrant and branch, the table's row edges and the special pairs, which
    also check fmax and fmin (glibc's: the first operand on a tie of zeros of either sign).  Not
    one bit differs (else the build is not used at all)."""
    import ctypes
    import platform

    from deltactl.model.library import load_library
    from deltactl.simulation.exact_math import (
        asin_table,
        atan_table,
        check_arguments,
        check_pairs,
        exp_data,
        libm_table,
    )
    from deltactl.simulation.lockstep import _cpu_flags, lockstep_loop

    tables = (libm_table(), atan_table(), exp_data(), asin_table())
    if not {"avx2", "fma"} <= _cpu_flags() or any(t is None for t in tables):
        pytest.skip("no AVX2 and FMA, or no glibc tables here: the exact lanes call the scalar libm")
    loop = lockstep_loop(load_library(), "nnsmc")
    if platform.libc_ver() != ("glibc", "2.36") and not loop.exact_math:
        pytest.skip(f"{' '.join(platform.libc_ver())}: its FMA variants are not the arithmetic written "
                    "out (read off glibc 2.36's); the exact lanes call the scalar libm here")
    assert loop.exact_math  # the build passed its own check before use (else it fell back)
    tab = libm_table().reshape(-1, 4)
    k = np.arange(17, len(tab))
    assert np.array_equal(tab[17:, 0], np.sin(k / 128))
    assert np.array_equal(tab[17:, 2], np.cos(k / 128))
    atan = atan_table().reshape(241, 7)
    assert np.array_equal(atan[:, 1], np.arctan(atan[:, 0]))
    ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))  # noqa: E731
    x = np.ascontiguousarray(check_arguments(1 << 21, seed=7))
    fn = loop._lib.lockstep_xmath_check
    fn.restype = ctypes.c_long
    assert fn(ctypes.c_long(len(x)), ptr(x)) == 0
    wide = np.ascontiguousarray(np.random.default_rng(8).uniform(-1e4, 1e4, 1 << 16))
    assert fn(ctypes.c_long(len(wide)), ptr(wide)) == 0
    y, x = (np.ascontiguousarray(v) for v in check_pairs(1 << 21, seed=9))
    fn2 = loop._lib.lockstep_xmath_check2
    fn2.restype = ctypes.c_long
    assert fn2(ctypes.c_long(len(y)), ptr(y), ptr(x)) == 0
