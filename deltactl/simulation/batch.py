"""Many closed-loop runs in lockstep: :func:`simulate_many` and :func:`run_many`.

Runs of one controller over one horizon advance ``B`` at a time in the compiled lockstep
loop (:mod:`deltactl.simulation.lockstep`), each in its own lane with its own robot, model,
gains, torque limit and disturbance; Python is called once per chunk of a group, not per
step.  Each lane's samples then take the path of :func:`~deltactl.simulation.runner.run_horizon`
(divergence check, platform point, sink, metrics), so a result is the scalar engine's to
within the vector math's rounding.  Both modes run in lockstep: the sampled mode with today's
sensing (encoder, noise, velocity filter, delay; :data:`LOCKSTEP_SENSING`).  A run whose options
the lockstep loop does not implement (:func:`lockstep_covers`) runs on the scalar engine, and its
``options["engine"]`` says so.
"""

import dataclasses
import time
import types

import numpy as np

from deltactl.control.controllers import make_controller
from deltactl.errors import InvalidInput, InvalidType
from deltactl.model.params import Params
from deltactl.simulation.engines import applied, make_engine
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.lockstep import LOCKSTEP_SENSING, lockstep_covers, lockstep_loop
from deltactl.simulation.metrics import MetricsAccumulator
from deltactl.simulation.runner import (
    Collector,
    SimulationResult,
    _check_params,
    _Divergence,
    _final_sample,
    _inputs,
    _min_mass_eig,
    _options,
    checkpoints,
)

__all__ = ["simulate_many", "run_many", "Run", "lockstep_covers", "LOCKSTEP_SENSING"]


@dataclasses.dataclass
class Run:
    """One run of a lockstep group: the robot, the controllers' model, the disturbance, the law.

    Attributes
    ----------
    params, model_params : Params
    disturbance : bool, float or callable
        As in :func:`~deltactl.simulation.runner.simulate`.
    controller : controller instance, optional
        The law with this run's gains (default the group's).
    sensing : Sensing, optional
        Sampled mode: this run's encoder, noise (its own seed), velocity filter and delay.
    """

    params: Params
    model_params: Params
    disturbance: object = True
    controller: object = None
    sensing: object = None


class _MetricsSink:
    """A sink keeping only the metrics (memory of one chunk): results without trajectories."""

    def __init__(self, limit=np.inf, checkpoints=()):
        self.acc = MetricsAccumulator(limit, checkpoints)

    def add(self, t, theta, dtheta, theta_d, x, x_d, u, u_cmd):
        self.acc.add(theta, theta_d, x, x_d, u, u_cmd, t=t)

    def finish(self, wall, complete, diverged_at, message, options):
        e1, e3 = np.empty(0), np.empty((0, 3))
        return SimulationResult(e1, e3, e3, e3, e3, e3, e3, metrics=self.acc.result(wall), complete=complete,
                                diverged_at=diverged_at, message=message, options=options, u_cmd=e3)


@dataclasses.dataclass
class _Lane:
    """One lane's run, its inputs and its progress."""

    ctrl: object
    run: Run
    func: object
    scale: object
    inputs: object
    X0: np.ndarray
    sink: object
    engine: object = None
    live: bool = True
    kept: int = 0
    diverged_at: float = None
    message: str = ""
    last: tuple = None


def _lane(horizon, ctrl, run, trajectories):
    """Check one run and make its lane."""
    if not isinstance(run, Run):
        raise InvalidType("runs must be deltactl.simulation.batch.Run")
    ctrl = make_controller(run.controller) if run.controller is not None else ctrl
    _check_params(horizon, run.model_params, run.params)
    func, scale = horizon.disturbance_spec(run.disturbance)
    inputs = _inputs(horizon, ctrl, run.params, run.model_params, run.sensing)
    ctrl.check_stiffness(horizon.h, lambda: _min_mass_eig(horizon, run.params))
    ref0 = horizon.reference_at_start()
    X0 = np.concatenate([ref0[0:6], ctrl.initial_state(run.model_params)])
    limit = run.params.torque_limit
    sink = (Collector if trajectories else _MetricsSink)(limit, checkpoints(horizon))
    if horizon.mode != "sampled":
        return _Lane(ctrl, run, func, scale, inputs, X0, sink)
    eng = make_engine(horizon.robot.library, ctrl.name, horizon, "compiled", inputs.sensing)
    return _Lane(ctrl, run, func, scale, inputs, eng.initial(X0, ref0, inputs), sink, eng)


def _structure(lane):
    """What every lane of a sampled lockstep group must share: measured or not, and the delay."""
    return (lane.engine.measured, lane.engine.delay) if lane.engine is not None else None


def run_many(horizon, controller, runs, lanes=None, trajectories=False, vector_math=None):
    """Run ``controller`` over ``horizon`` for each of ``runs``, ``lanes`` at a time in lockstep.

    Parameters
    ----------
    horizon : Horizon
        Either mode; the sampled mode with each run's own sensing (:class:`Run`), its lanes
        grouped by whether they measure and by their delay.
    controller : str or controller instance
        The law; a :class:`Run` may carry its own instance (other gains, same law).
    runs : sequence of Run
    lanes : int, optional
        Runs per lockstep group (a compile-time width, one of :data:`~.lockstep.WIDTHS`; default
        :data:`~.lockstep.LANES`, 4: :func:`~.lockstep.lockstep_loop`).
    trajectories : bool
        Keep every sample (the arrays of :class:`SimulationResult`); otherwise only the metrics.
    vector_math : int, optional
        The lockstep build's vector-math mask (0: scalar libm in every lane).

    Returns
    -------
    list of SimulationResult
        One per run, in order; a diverged run has ``complete`` False (nothing is raised).
    """
    ctrl = make_controller(controller)
    for r in runs:
        if isinstance(r, Run) and not lockstep_covers(horizon, r.sensing):
            raise InvalidInput("a run's options are beyond the lockstep loop (lockstep_covers "
                               "is False); run it with run_horizon or simulate_many")
    group = [_lane(horizon, ctrl, r, trajectories) for r in runs]
    if any(g.ctrl.name != ctrl.name for g in group):
        raise InvalidInput(f"every run of a lockstep group must use the {ctrl.name} law")
    loop = lockstep_loop(horizon.robot.library, ctrl.name, lanes, vector_math, horizon.mode)
    kinds = {}
    for i, g in enumerate(group):
        kinds.setdefault(_structure(g), []).append(i)
    out, scratch = [None] * len(group), {}  # scratch: the groups' disturbance array
    for idx in kinds.values():
        for start in range(0, len(idx), loop.lanes):
            part = idx[start:start + loop.lanes]
            for i, res in zip(part, _run_group(horizon, loop, [group[i] for i in part], scratch)):
                out[i] = res
    return out


def _run_group(horizon, loop, group, scratch):
    """Advance up to ``loop.lanes`` lanes together over the horizon; their results.

    ``scratch`` (a dict) holds arrays the batch's groups reuse (:func:`_disturbances`).
    """
    B, n, k, h = loop.lanes, len(group), horizon.k_out, horizon.h
    per_lane = [loop.lanes_of([getattr(g.inputs, a) for g in group]) for a in ("p", "p_hat", "gains")]
    limit = loop.lanes_of([[g.inputs.limit] for g in group])[0].copy()
    X = loop.lanes_of([g.X0 for g in group])  # the loop state: X, and in sampled mode the sensing's
    diverged = np.full(B, -1, dtype=np.int64)
    diverged[n:] = 0  # padding lanes: frozen from the start
    check = _Divergence(horizon.robot.library, horizon.robot.params.as_vector())  # fk: geometry only
    sampled = _SampledGroup(horizon, loop, group) if horizon.mode == "sampled" else None
    wall = 0.0
    for chunk in horizon.chunks():
        if not any(g.live for g in group):
            break
        d = _disturbances(horizon, chunk, group, B, scratch)
        X_first = X[:loop.nx].copy()
        t0 = time.perf_counter()
        if sampled is None:
            Xs, us = loop.run(chunk.samples, k, chunk.ref, d, *per_lane, h, limit, X, diverged)
        else:
            Xs, us = sampled.run(chunk, d, per_lane, limit, X, diverged)
        wall += time.perf_counter() - t0
        _record_chunk(horizon, check, chunk, group, X_first, Xs, us)
        for lane, g in enumerate(group):
            if not g.live:
                diverged[lane] = max(diverged[lane], 0)
    return [_finish(horizon, check, loop, g, X[:, lane], wall / n) for lane, g in enumerate(group)]


def _disturbances(horizon, chunk, group, B, scratch):
    """The lanes' disturbances at the chunk's stage times, ``(2 steps + 1, 3, B)`` C-contiguous.

    The paper's disturbance is ``scale [sin 20t, cos 20t, sin 20t]``: its terms are computed
    once per chunk (:attr:`Chunk.disturbance_stack`) for every group and lane that scales them
    (the same products as :meth:`Horizon.disturbance_at`, bit for bit), a callable's per lane;
    padding repeats lane 0.  The array is ``scratch``'s, reused by the batch's groups and chunks
    (the loop reads it only while it runs).
    """
    shape = (len(chunk.t), 3, B)
    if scratch.get("d") is None or scratch["d"].shape != shape:
        scratch["d"] = np.empty(shape)
    d = scratch["d"]
    for lane, g in enumerate(group):
        if g.func is None:
            np.multiply(chunk.disturbance_stack, g.scale, out=d[:, :, lane])
        else:
            d[:, :, lane] = horizon.disturbance_at(chunk, g.func, g.scale).T
    d[:, :, len(group):] = d[:, :, :1]
    return d


class _SampledGroup:
    """A sampled lockstep group's inputs per chunk: the periods' references, noise and sensing."""

    def __init__(self, horizon, loop, group):
        self.horizon, self.loop, self.group = horizon, loop, group
        eng = group[0].engine
        self.measured, self.delay, self.n_sub = eng.measured, eng.delay, horizon.n_sub
        self.sense = loop.lanes_of([[g.inputs.resolution, g.inputs.pole] for g in group])

    def run(self, chunk, d, per_lane, limit, S, diverged):
        """The chunk's periods on every lane (:meth:`LockstepLoop.run_sampled`)."""
        hz, loop, B = self.horizon, self.loop, self.loop.lanes
        ref = chunk.ref[:, 0:-1:2 * self.n_sub // chunk.stride]
        if self.measured:
            noise = [g.engine.noise(chunk).T for g in self.group]
            noise = np.ascontiguousarray(np.stack(noise + [noise[0]] * (B - len(noise)), -1))
        else:
            noise = np.zeros((1, 3, B))
        return loop.run_sampled(chunk.samples, chunk.k, self.n_sub, self.delay, self.measured, ref,
                                d, noise, self.sense, *per_lane, hz.h, limit, S, diverged)


def _record_chunk(horizon, check, chunk, group, X_first, Xs, us):
    """Each live lane's samples of a chunk, checked and handed to its sink as run_horizon does."""
    k, h, m = horizon.k_out, horizon.h, chunk.samples
    live = [lane for lane, g in enumerate(group) if g.live]
    st = np.empty((len(live), m, Xs.shape[1]))  # each live lane's states at its samples' starts
    st[:, 0] = X_first[:, live].T
    st[:, 1:] = Xs[:-1][:, :, live].transpose(2, 0, 1)
    st = st.reshape(len(live) * m, -1)
    uu = us[:, :, live].transpose(2, 0, 1).reshape(len(live) * m, 3)
    finite = np.all(np.isfinite(st), axis=1) & np.all(np.isfinite(uu), axis=1)
    th = np.where(finite[:, None], st[:, :3], 0.0)
    x_all = check.lib.buffered("fk", len(th))(th.T, check.p)[0].T
    bad_all = ~(finite & np.all(np.isfinite(x_all), axis=1))
    idx = np.arange(m)  # what every lane shares: the samples' times and their references
    t, th_d, x_d = horizon.t0 + (chunk.first + idx) * k * h, chunk.ref_at(2 * k * idx)[0:3].T, chunk.x_samples
    for j, lane in enumerate(live):
        g, sl = group[lane], slice(j * m, (j + 1) * m)
        bad = int(np.argmax(bad_all[sl])) if bad_all[sl].any() else None
        keep = m if bad is None else bad
        s, u = st[sl][:keep], uu[sl][:keep]
        cols = (t[:keep], s[:, :3], s[:, 3:6], th_d[:keep], x_all[sl][:keep], x_d[:keep],
                applied(u, g.inputs.limit), u)
        if not isinstance(g.sink, _MetricsSink):  # a kept trajectory holds copies, not the chunk's arrays
            cols = [np.array(c) for c in cols]
        g.sink.add(*cols)
        g.kept += keep
        if bad is not None:
            g.live, g.diverged_at = False, horizon.t0 + (chunk.first + bad) * k * h
            why = "non-finite state or torque" if not finite[sl][bad] else "left the workspace"
            g.message = f"simulation diverged at t = {g.diverged_at:.4f} s ({why})"
        else:
            g.last = (chunk, u[-1])


def _finish(horizon, check, loop, g, X, wall):
    """A lane's final sample (the law at the final state) and its result, as run_horizon makes them."""
    lib, lim = horizon.robot.library, g.inputs.limit
    if g.live:
        eng = types.SimpleNamespace(nx=loop.nx)
        X, u_end, chunk = _final_sample(horizon, eng, lib, g.ctrl, X, g.last, g.inputs)
        bad, x, why = check.first_bad(X[None, :], u_end[None, :])
        if bad is None:
            g.kept += 1
            g.sink.add(np.array([horizon.t0 + horizon.n * horizon.h]), X[None, :3], X[None, 3:6],
                       chunk.ref[0:3, -1][None, :], x, chunk.x_samples[-1:], applied(u_end[None, :], lim),
                       u_end[None, :])
        else:
            g.live, g.diverged_at = False, horizon.t0 + horizon.n * horizon.h
            g.message = f"simulation diverged at t = {g.diverged_at:.4f} s ({why})"
    if not g.live:
        g.message += f"; the {g.kept} samples before it are kept"
    res = g.sink.finish(wall, g.live, g.diverged_at, g.message,
                        _options(horizon, g.ctrl, g.scale, "lockstep", g.run.params,
                                 g.run.model_params, g.inputs.sensing))
    res.final_state = np.array(X[:loop.nx], float) if g.live else None
    return res


_PER_RUN = ("controller", "duration", "mismatch", "disturbance", "gains", "params", "model_params",
            "sensing", "mode", "control_rate")


def _per_run(values):
    """``values`` (name -> value or list) as one dict per run; lists must agree in length."""
    lengths = {k: len(v) for k, v in values.items() if isinstance(v, (list, tuple))}
    counts = set(lengths.values())
    if len(counts) > 1:
        raise InvalidInput("simulate_many: the per-run lists differ in length ("
                           + ", ".join(f"{k} {n}" for k, n in lengths.items()) + "); give one value or a list each")
    n = counts.pop() if counts else 1
    if n == 0:
        raise InvalidInput("simulate_many: no runs (every per-run list is empty)")
    return [{k: (v[i] if k in lengths else v) for k, v in values.items()} for i in range(n)]


def simulate_many(controller="nnsmc", duration=2.0, mismatch=1.3, disturbance=True, *, gains=None, params=None,
                  model_params=None, trajectory=None, h=1e-4, mode="continuous", control_rate=1000.0,
                  output_rate=1000.0, engine="lockstep", robot=None, sensing=None, lanes=None,
                  trajectories=False, tracking=None, **options):
    """Simulate many runs of :func:`~deltactl.simulation.runner.simulate`, in lockstep batches.

    ``controller``, ``duration``, ``mismatch``, ``disturbance``, ``gains``, ``params``,
    ``model_params``, ``sensing``, ``mode`` and ``control_rate`` each take one value for every
    run or a list with one per run (lists of equal length); the other keywords are
    :func:`simulate`'s, shared.  Runs of one controller, duration and mode (and control rate, in
    sampled mode) run ``lanes`` at a time on the compiled lockstep loop; other groups follow.
    A run the lockstep loop does not cover (:func:`lockstep_covers`: a sensing option beyond
    today's, an output sample longer than a chunk) or given ``options`` runs on the scalar
    engine instead, never refused and never changed: its ``options["engine"]`` is then
    ``"compiled"``.

    Parameters
    ----------
    engine : {"lockstep", "compiled", "python"}
        The lockstep loop, or :func:`simulate`'s engines run by run.
    lanes : int, optional
        Runs advanced together by the lockstep loop (a compile-time width, one of 1, 2, 4, 8,
        16; by default 4, the fastest on AVX2).
    trajectories : bool
        Keep every output sample in the results (otherwise their arrays are empty and only
        ``metrics``, ``complete``, ``diverged_at`` and ``final_state`` are filled).
    tracking : Tracking, optional
        The sampled loop's tracking options (:class:`~deltactl.control.tracking.Tracking`),
        shared; runs with them take the scalar engine (the lockstep loop has none of them).
    **options
        Further options of :func:`~deltactl.simulation.runner.run_horizon`, shared: such runs
        take the scalar engine (the lockstep loop implements none of them).

    Returns
    -------
    list of SimulationResult
        One per run, in order; ``metrics`` as :func:`simulate` gives them (``wall_time_s`` is
        the group's loop time shared among its lanes).  A run that diverged has ``complete``
        False and keeps its samples before it; nothing is raised for it.
    """
    from deltactl.model.delta import Delta
    from deltactl.simulation.runner import run_horizon

    if engine not in ("lockstep", "compiled", "python"):
        raise InvalidInput(f"engine={engine!r}: give 'lockstep', 'compiled' or 'python'")
    if tracking is not None:
        options["tracking"] = tracking
    runs = _per_run({k: v for k, v in zip(_PER_RUN, (controller, duration, mismatch, disturbance, gains, params,
                                                      model_params, sensing, mode, control_rate))})
    for r in runs:
        r["params"] = (robot.params if robot is not None else Params.paper()) if r["params"] is None else r["params"]
        if not isinstance(r["params"], Params):
            raise InvalidType("params must be a deltactl.Params (or a list of them)")
        r["model_params"] = r["params"].scaled(r["mismatch"]) if r["model_params"] is None else r["model_params"]
        r["controller"] = make_controller(r["controller"], r["gains"])
    robot = Delta(runs[0]["params"]) if robot is None else robot
    horizons, groups = {}, {}
    for i, r in enumerate(runs):
        key = (float(r["duration"]), r["mode"], r["control_rate"] if r["mode"] == "sampled" else None)
        if key not in horizons:
            horizons[key] = Horizon(robot, duration=key[0], trajectory=trajectory, h=h, mode=r["mode"],
                                    control_rate=r["control_rate"], output_rate=output_rate)
        lockstep = (engine == "lockstep" and not options
                    and lockstep_covers(horizons[key], r["sensing"]))
        groups.setdefault((r["controller"].name, key, lockstep), []).append(i)
    results = [None] * len(runs)
    for (_, key, lockstep), idx in groups.items():
        hz = horizons[key]
        if lockstep:
            batch = [Run(*(runs[i][k] for k in ("params", "model_params", "disturbance",
                                                 "controller", "sensing"))) for i in idx]
            outs = run_many(hz, runs[idx[0]]["controller"], batch, lanes, trajectories)
        else:
            scalar = "compiled" if engine == "lockstep" else engine
            outs = [run_horizon(hz, runs[i]["controller"], runs[i]["model_params"],
                                runs[i]["disturbance"], params=runs[i]["params"], engine=scalar,
                                sensing=runs[i]["sensing"], **options) for i in idx]
        for i, res in zip(idx, outs):
            res.options["mismatch"] = runs[i]["mismatch"]
            results[i] = res
    return results
