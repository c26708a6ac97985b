"""Closed-loop simulation: :func:`simulate` one controller, or :func:`run_horizon` on a reused :class:`Horizon`.

The loop runs in compiled code chunk by chunk (:mod:`deltactl.simulation.engines`); here the
outputs are checked for divergence and handed to a sink: :class:`Collector` keeps
them (the :class:`SimulationResult` of the API), and the results writer streams them
to ``trajectory.csv`` (:mod:`deltactl.visual.results`), so a long run needs memory for one
chunk, not for its duration.
"""

import dataclasses
import time

import numpy as np

from deltactl.contract import SHARED
from deltactl.control.controllers import make_controller
from deltactl.errors import InvalidInput, InvalidType, SimulationDiverged
from deltactl.model.params import Params
from deltactl.simulation.engines import make_engine
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.metrics import MetricsAccumulator
from deltactl.validation import choice

__all__ = ["simulate", "run_horizon", "Horizon", "SimulationResult", "SimulationDiverged", "Collector", "SAMPLE_FIELDS",
           "disturbance_torque"]


def disturbance_torque(t, scale=1.0):
    """The paper's joint disturbance ``scale * [sin 20t, cos 20t, sin 20t]`` (N m), shape (N, 3)."""
    from deltactl.contract import paper_disturbance

    return np.column_stack(paper_disturbance(np.asarray(t, float), scale))


@dataclasses.dataclass
class SimulationResult:
    """One closed-loop run, one row per output sample.

    Attributes
    ----------
    t : (N,) s
    theta, theta_d, dtheta : (N, 3) rad, rad/s
    x, x_d : (N, 3) m
    u : (N, 3) N m
        The torque the plant applies (without the disturbance): the drives' request,
        saturated at the robot's ``torque_limit``.
    metrics : dict
        See :data:`deltactl.contract.METRIC_KEYS`; NaN where no sample exists.
    complete : bool
        False if the run diverged; the arrays then stop before the failure.
    diverged_at : float or None
        Time (s) of the first failed output sample, if the run diverged.
    message : str
        Why the run stopped early, or "".
    options : dict
        Every option used, for the record.
    u_cmd : (N, 3) N m
        The torque the drives were asked for (the law's, after any delay), before saturation.
    final_state : ndarray or None
        The closed-loop state ``X`` after the last step (None if the run diverged).
    """

    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    theta_d: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    u: np.ndarray
    metrics: dict
    complete: bool = True
    diverged_at: float | None = None
    message: str = ""
    options: dict = dataclasses.field(default_factory=dict)
    u_cmd: np.ndarray | None = None
    final_state: np.ndarray | None = None


#: The columns a sink receives per sample, in order.
SAMPLE_FIELDS = ("t", "theta", "dtheta", "theta_d", "x", "x_d", "u", "u_cmd")


class Collector:
    """A sink that keeps every sample and builds the :class:`SimulationResult`."""

    def __init__(self, limit=np.inf, checkpoints=()):
        self._parts, self.limit, self.checkpoints = [], limit, checkpoints

    def add(self, *cols):
        """Take a batch of consecutive samples (the columns of :data:`SAMPLE_FIELDS`)."""
        self._parts.append(cols)

    def finish(self, wall, complete, diverged_at, message, options):
        """The result; the metrics over all samples at once."""
        cols = [np.concatenate([p[i] for p in self._parts]) if self._parts else np.empty((0, 3))
                for i in range(len(SAMPLE_FIELDS))]
        if not self._parts:
            cols[0] = np.empty(0)
        acc = MetricsAccumulator(self.limit, self.checkpoints)
        acc.add(cols[1], cols[3], cols[4], cols[5], cols[6], cols[7], t=cols[0])
        *fields, u_cmd = cols
        return SimulationResult(*fields, metrics=acc.result(wall), complete=complete, diverged_at=diverged_at,
                                message=message, options=options, u_cmd=u_cmd)


def checkpoints(horizon):
    """``{metric: time}`` of the horizon's trajectory (a plan's arrivals), or empty."""
    return dict(getattr(horizon.trajectory, "checkpoints", None) or {})


def _check_params(horizon, model_params, params):
    robot = horizon.robot.params
    for other, what in ((model_params, "model_params"), (params, "params")):
        if not isinstance(other, Params):
            raise InvalidType(f"{what} must be a deltactl.Params")
        differ = [k for k in SHARED if getattr(other, k) != getattr(robot, k)]
        if differ:
            raise InvalidInput(f"{what} must share the robot's geometry and gravity; {', '.join(differ)} differ")


def _model_vector(p, p_hat):
    """The controllers' parameter vector as the continuous loop forms it: shared entries from ``p``."""
    from deltactl.contract import MODEL_OWN, PARAM_NAMES

    own = np.array([n in MODEL_OWN for n in PARAM_NAMES])
    return np.where(own, p_hat, p)


def _min_mass_eig(horizon, params):
    """Smallest eigenvalue of the plant's M_theta along the reference (kg m^2)."""
    th = horizon.reference_angles(400)
    M = horizon.robot.library.buffered("mass_matrix", th.shape[1])(th, params.as_vector())[0]
    M = M.reshape(3, th.shape[1], 3).transpose(1, 0, 2)
    return float(np.min(np.linalg.eigvalsh(M)))


class _Divergence:
    """Finds the first output sample whose state, torque or platform point is not usable."""

    def __init__(self, lib, p):
        self.lib, self.p = lib, p

    def first_bad(self, states, u):
        """``(index or None, x, why)`` for samples ``states`` (N, nx) and torques ``u`` (N, 3)."""
        finite = np.all(np.isfinite(states), axis=1) & np.all(np.isfinite(u), axis=1)
        th = np.where(finite[:, None], states[:, :3], 0.0)
        x = self.lib.buffered("fk", len(th))(th.T, self.p)[0].T
        bad = ~(finite & np.all(np.isfinite(x), axis=1))
        if not bad.any():
            return None, x, ""
        k = int(np.argmax(bad))
        return k, x, "non-finite state or torque" if not finite[k] else "left the workspace"


def _tracking(horizon, sensing, tracking):
    """The tracking options (checked), or None when every option is off."""
    from deltactl.control.tracking import Tracking

    if tracking is None:
        return None
    if not isinstance(tracking, Tracking):
        raise InvalidType("tracking must be a deltactl.control.tracking.Tracking")
    if tracking.default:
        return None
    if horizon.mode != "sampled":
        raise InvalidInput("tracking (feed-forward, prediction, observer) applies to the sampled mode; "
                           "use mode='sampled'")
    if tracking.observer and (sensing is None or not sensing.measured):
        raise InvalidInput("velocity='observer' estimates the rates from measured angles: give the "
                           "sensing an encoder or angle noise")
    return tracking


def _inputs(horizon, ctrl, params, model_params, sensing, tracking=None):
    """The run's vectors, torque limit, sensing and tracking options (checked), for the engines."""
    from deltactl.simulation.engines import Inputs

    if sensing is not None:
        from deltactl.control.sensing import Sensing

        if not isinstance(sensing, Sensing):
            raise InvalidType("sensing must be a deltactl.control.sensing.Sensing")
        if sensing.ideal:
            sensing = None
        elif horizon.mode != "sampled":
            raise InvalidInput("sensing (encoder, noise, velocity filter, delay) applies to the sampled mode; "
                               "use mode='sampled'")
        elif sensing.delay * horizon.n_sub > horizon.n:
            raise InvalidInput(f"a delay of {sensing.delay} control periods is longer than the run "
                               f"({horizon.n // horizon.n_sub} periods)")
    period = horizon.n_sub * horizon.h
    tracking = _tracking(horizon, sensing, tracking)
    resolution = sensing.resolution(params) if sensing else 0.0
    gain = None
    if tracking is not None and tracking.observer:
        from deltactl.control.tracking import observer_gain

        gain = observer_gain(period, resolution, sensing.noise, tracking.observer_accel)
    return Inputs(params.as_vector(), model_params.as_vector(), ctrl.gains_for(model_params), params.torque_limit,
                  sensing, resolution, sensing.filter_pole(period) if sensing else 0.0, tracking, gain)


def _final_sample(horizon, eng, lib, ctrl, S, last, inputs):
    """The last output sample's state and requested torque: the law at the final state (continuous), or the
    torque held over the last period (sampled)."""
    chunk, u_last = last
    X = np.asarray(S)[:eng.nx]
    if horizon.mode == "sampled":
        return X, u_last, chunk
    u = lib[f"control_{ctrl.name}"](X, chunk.ref[:, -1], _model_vector(inputs.p, inputs.p_hat), inputs.gains)[0]
    return X, np.asarray(u).ravel(), chunk


def run_horizon(horizon, controller, model_params, disturbance=True, params=None, engine="compiled", sink=None,
             sensing=None, initial=None, tracking=None):
    """Run one closed loop over ``horizon``; return the sink's result (``complete`` False on divergence).

    Parameters
    ----------
    horizon : Horizon
    controller : str or controller instance
    model_params : Params
        The controllers' model (the robot's geometry, its own inertia and friction).
    disturbance : bool, float or callable
        As in :func:`simulate`.
    params : Params, optional
        The plant, if not ``horizon.robot.params``; it must keep the robot's geometry.
    engine : {"compiled", "python"}
    sink : object, optional
        Receives the samples (:class:`Collector` by default; see :mod:`deltactl.visual.results`).
    sensing : deltactl.control.sensing.Sensing, optional
        Encoder, noise, velocity filter and delay of the sampled mode (default ideal).
    tracking : deltactl.control.tracking.Tracking, optional
        Feed-forward, prediction over the delay and velocity observer of the sampled mode
        (default every option off).
    initial : array_like, optional
        The closed-loop state ``X`` to start from (e.g. a previous run's ``final_state``, to
        continue it on a horizon with ``t0`` at its end: a robot that changes mid-run); default
        the reference at ``t0`` and the controller's own initial state.

    Returns
    -------
    SimulationResult
        With ``final_state``, the closed-loop state after the last step.
    """
    from deltactl.simulation.engines import applied

    ctrl = make_controller(controller)
    params = horizon.robot.params if params is None else params
    _check_params(horizon, model_params, params)
    choice(engine, "engine", ("compiled", "python"))
    func, scale = horizon.disturbance_spec(disturbance)
    inputs = _inputs(horizon, ctrl, params, model_params, sensing, tracking)
    ctrl.check_stiffness(horizon.h, lambda: _min_mass_eig(horizon, params))
    lib = horizon.robot.library
    sink = Collector(params.torque_limit, checkpoints(horizon)) if sink is None else sink
    eng = make_engine(lib, ctrl.name, horizon, engine, inputs.sensing, inputs.tracking)
    ref0 = horizon.reference_at_start()
    X0 = np.concatenate([ref0[0:6], ctrl.initial_state(model_params)]) if initial is None else \
        _initial(initial, eng.nx)
    S = eng.initial(X0, ref0, inputs)
    check, h, lim = _Divergence(lib, inputs.p), horizon.h, inputs.limit
    wall, complete, diverged_at, message, last, kept = 0.0, True, None, "", None, 0
    for chunk in horizon.chunks():
        d = horizon.disturbance_at(chunk, func, scale)
        X_first = np.asarray(S)[:eng.nx]
        t0 = time.perf_counter()
        S, Xs, us = eng.run(S, chunk, d, inputs)
        wall += time.perf_counter() - t0
        starts = np.vstack([X_first[None, :], Xs[:-1]])
        bad, x, why = check.first_bad(starts, us)
        if chunk.outputs:  # the rows of the output samples (the pieces of a split sample carry the state)
            keep = chunk.outputs if bad is None else min(bad, chunk.outputs)
            kept += keep
            idx = np.arange(keep)
            sink.add(horizon.t0 + (chunk.first + idx) * horizon.k_out * h, starts[idx, :3], starts[idx, 3:6],
                     chunk.ref_at(2 * chunk.k * idx)[0:3].T, x[idx], chunk.x_samples[idx], applied(us[idx], lim),
                     us[idx])
            u_last = us[chunk.outputs - 1]
        if bad is not None:
            complete, diverged_at = False, horizon.t0 + (chunk.step0 + bad * chunk.k) * h
            message = f"simulation diverged at t = {diverged_at:.4f} s ({why})"
            break
        last = (chunk, u_last)
    if complete:
        X, u_end, chunk = _final_sample(horizon, eng, lib, ctrl, S, last, inputs)
        bad, x, why = check.first_bad(X[None, :], u_end[None, :])
        if bad is None:
            kept += 1
            sink.add(np.array([horizon.t0 + horizon.n * h]), X[None, :3], X[None, 3:6], chunk.ref[0:3, -1][None, :], x,
                     chunk.x_samples[-1:], applied(u_end[None, :], lim), u_end[None, :])
        else:
            complete, diverged_at = False, horizon.t0 + horizon.n * h
            message = f"simulation diverged at t = {diverged_at:.4f} s ({why})"
    if not complete:
        message += f"; the {kept} samples before it are kept"
    res = sink.finish(wall, complete, diverged_at, message,
                      _options(horizon, ctrl, scale, engine, params, model_params, inputs.sensing,
                               inputs.tracking))
    res.final_state = np.asarray(S, float)[:eng.nx].copy() if complete else None
    return res


def _initial(X, nx):
    """A given initial closed-loop state, checked."""
    X = np.asarray(X, dtype=float).ravel()
    if X.shape != (nx,) or not np.all(np.isfinite(X)):
        raise InvalidInput(f"initial must be {nx} finite numbers (theta, dtheta, the controller's state)")
    return X


def _options(horizon, ctrl, scale, engine, params, model_params, sensing, tracking=None):
    """The record of a run's options (``metrics.json["options"]``)."""
    timing = horizon.describe()
    options = {"controller": ctrl.name, "gains": ctrl.describe(), "duration": horizon.duration, "mismatch": None,
               "disturbance": scale, "h": horizon.h, "mode": horizon.mode, "control_rate": timing["control_rate"],
               "output_rate": horizon.output_rate, "engine": engine, "trajectory": timing["trajectory"],
               "params": params.as_dict(), "model_params": model_params.as_dict()}
    if sensing is not None:
        options["sensing"] = sensing.describe()
    if tracking is not None:
        options["tracking"] = tracking.describe()
    return options


def simulate(controller="nnsmc", duration=2.0, mismatch=1.3, disturbance=True, *, gains=None, params=None,
             model_params=None, trajectory=None, h=1e-4, mode="continuous", control_rate=1000.0,
             output_rate=1000.0, engine="compiled", robot=None, sensing=None, tracking=None):
    """Simulate one controller tracking a platform trajectory.

    Parameters
    ----------
    controller : {"ctc", "smc", "nnsmc"} or controller instance
        The control law (section 3).
    duration : float
        Simulated time (s).
    mismatch : float
        The controllers' model is ``params.scaled(mismatch)`` (ignored when
        ``model_params`` is given).
    disturbance : bool, float or callable
        The paper's joint disturbance on (True), off (False), scaled (float), or
        ``f(t) -> (N, 3)`` torques (N m) for an array of stage times.
    gains : mapping, optional
        Gain and option overrides of the controller, e.g. ``{"Kp": 200}``,
        ``{"switching": "arctan"}``, ``{"eta": 0.0}`` (see :mod:`deltactl.control.controllers`).
    params : Params, optional
        The robot (default: the paper's).
    model_params : Params, optional
        The controllers' model; it must share the robot's geometry and g.
    trajectory : Trajectory or callable, optional
        Desired platform motion (default: the paper's circle).
    h : float
        RK4 step (s), default 1e-4.
    mode : {"continuous", "sampled"}
        Law evaluated inside the ODE (every RK4 stage), or held over
        ``1/control_rate`` with the controller state updated at that rate.
    control_rate, output_rate : float
        Control rate in sampled mode, and rate of the returned samples (Hz).
    engine : {"compiled", "python"}
        ``mapaccum`` over the compiled blocks, or the Python reference loop.
    robot : Delta, optional
        An already loaded robot for ``params``.
    sensing : deltactl.control.sensing.Sensing, optional
        Encoder, angle noise, velocity filter and delay (sampled mode; default ideal).
    tracking : deltactl.control.tracking.Tracking, optional
        The sampled loop's feed-forward over the period a torque acts in, prediction over the
        delay and model-based velocity observer (default: all off, ``Tracking()``).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidInput, InvalidType
        For invalid options or a trajectory outside the workspace.
    SimulationDiverged
        If the state becomes non-finite or leaves the workspace; ``.result`` keeps the
        samples computed before.
    """
    from deltactl.model.delta import Delta

    if robot is None:
        params = params if params is not None else Params.paper()
        if not isinstance(params, Params):
            raise InvalidType("params must be a deltactl.Params")
        robot = Delta(params)
    elif params is not None and params != robot.params:
        raise InvalidInput("params and robot.params differ; pass one of them")
    ctrl = make_controller(controller, gains)
    if model_params is None:
        model_params = robot.params.scaled(mismatch)
    horizon = Horizon(robot, duration=duration, trajectory=trajectory, h=h, mode=mode, control_rate=control_rate,
                output_rate=output_rate)
    res = run_horizon(horizon, ctrl, model_params, disturbance=disturbance, engine=engine, sensing=sensing,
                      tracking=tracking)
    res.options["mismatch"] = mismatch
    if not res.complete:
        raise SimulationDiverged(res.message, res)
    return res
