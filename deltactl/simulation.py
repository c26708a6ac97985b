"""Closed-loop simulation: the compiled RK4 loop over the horizon, and its Python reference.

The whole loop runs in compiled code: the derive stage generated one RK4 step of
each closed loop (``step_<controller>``, continuous mode) and of the plant alone
(``plant_step``, sampled mode); here CasADi ``mapaccum`` chains those steps over
the horizon in one call, with no Python per step.  ``engine="python"`` runs a
plain Python loop over the same compiled steps (the reference implementation;
the two agree to rounding).
"""

import dataclasses
import functools
import math
import time

import casadi as ca
import numpy as np

from .controllers import make_controller
from .metrics import compute_metrics
from .params import INERTIAL_NAMES, PARAM_NAMES, Params
from .robot import Delta
from .trajectory import CallableTrajectory, PaperCircle, Trajectory, joint_reference

__all__ = ["simulate", "Plan", "SimulationResult", "SimulationDiverged", "disturbance_torque"]

MODES = ("continuous", "sampled")


def disturbance_torque(t, scale=1.0):
    """The paper's joint disturbance ``scale * [sin 20t, cos 20t, sin 20t]`` (N m), shape (N, 3)."""
    t = np.asarray(t, float)
    return scale * np.column_stack([np.sin(20 * t), np.cos(20 * t), np.sin(20 * t)])


@dataclasses.dataclass
class SimulationResult:
    """One closed-loop run, one row per output sample.

    Attributes
    ----------
    t : (N,) s
    theta, theta_d, dtheta : (N, 3) rad, rad/s
    x, x_d : (N, 3) m
    u : (N, 3) N m, the control torque (without the disturbance)
    metrics : dict
        See :data:`deltactl.metrics.METRIC_KEYS`.
    complete : bool
        False if the run diverged; the arrays then stop before the failure.
    diverged_at : float or None
        Time (s) of the first failed output sample, if the run diverged.
    message : str
        Why the run stopped early, or "".
    options : dict
        Every option used, for the record.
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


class SimulationDiverged(RuntimeError):
    """The closed loop diverged; ``.result`` holds the samples up to the failure."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


#: RK4 steps per compiled call: a horizon runs as a few calls of a cached
#: ``mapaccum`` (building one costs time growing with its length, so chunks of
#: about this size are built once and reused for any duration).
CHUNK = 1000


@functools.lru_cache(maxsize=64)
def _block_loop(library, controller, k, n_blocks):
    """``n_blocks`` blocks of ``k`` continuous-mode RK4 steps, chained.

    Each block returns only the state after it and the torque at its start: the
    output samples.  Data crossing between Python and CasADi costs more than the
    arithmetic of a step, so nothing per step leaves the compiled loop.
    """
    step = library[f"step_{controller}"]
    if k == 1:
        return step.mapaccum(f"loop_{controller}_{n_blocks}", n_blocks)
    inner = step.mapaccum(f"steps_{controller}_{k}", k)
    X, R, D = ca.MX.sym("X", 15), ca.MX.sym("ref", 9, 3 * k), ca.MX.sym("d", 3, 3 * k)
    p, ph = ca.MX.sym("p", len(PARAM_NAMES)), ca.MX.sym("p_hat", len(PARAM_NAMES))
    g, h = ca.MX.sym("gains", step.size1_in(5)), ca.MX.sym("h")
    Xo, uo = inner(X, R, D, p, ph, g, h)
    block = ca.Function(f"block_{controller}_{k}", [X, R, D, p, ph, g, h], [Xo[:, -1], uo[:, 0]])
    return block.mapaccum(f"blocks_{controller}_{k}_{n_blocks}", n_blocks)


def _run_chunked(loop_of, n, X0, per_step, fixed, width, chunk):
    """Chain ``n`` loop iterations in chunks of ``chunk``; ``per_step`` inputs hold ``width`` columns each.

    Returns the concatenated outputs (numpy, one column per iteration).
    """
    outs, X, k = [], X0, 0
    while k < n:
        m = min(chunk, n - k)
        res = loop_of(m)(X, *[a[:, k * w:(k + m) * w] for a, w in zip(per_step, width)], *fixed)
        res = [np.asarray(r) for r in res]
        X = res[0][:, -1]
        outs.append(res)
        k += m
    return [np.hstack([o[i] for o in outs]) for i in range(len(outs[0]))]


@functools.lru_cache(maxsize=32)
def _sampled_loop(library, controller, n_sub, n_periods):
    """One control period (law once, n_sub plant steps under the held torque), chained."""
    ctrl, plant = library[f"control_{controller}"], library["plant_step"]
    X, ref = ca.MX.sym("X", 15), ca.MX.sym("ref", 9)
    d = ca.MX.sym("d", 3, 3 * n_sub)
    p, ph = ca.MX.sym("p", len(PARAM_NAMES)), ca.MX.sym("p_hat", len(PARAM_NAMES))
    gains, h = ca.MX.sym("gains", ctrl.size1_in(3)), ca.MX.sym("h")
    u, dW = ctrl(X, ref, ph, gains)
    states = plant.mapaccum(n_sub)(X[0:6], u, d, p, h)
    Xn = ca.vertcat(states[:, -1], X[6:15] + n_sub * h * dW)
    period = ca.Function("period", [X, ref, d, p, ph, gains, h], [Xn, u, states])
    return period.mapaccum(f"sampled_{controller}_{n_sub}_{n_periods}", n_periods)


def _steps(name, value, step):
    n = round(value / step)
    if n < 1 or abs(n * step - value) > 1e-9 * max(value, step):
        raise ValueError(f"{name}={value:g} s must be a positive multiple of the step {step:g} s")
    return n


def simulate(controller="nnsmc", duration=2.0, mismatch=1.3, disturbance=True, *,
             params=None, model_params=None, trajectory=None, h=1e-4, mode="continuous",
             control_rate=1000.0, output_rate=1000.0, engine="compiled", robot=None, **gains):
    """Simulate one controller tracking a platform trajectory.

    Parameters
    ----------
    controller : {"ctc", "smc", "nnsmc"} or controller instance
        The control law (section 3); gain overrides go in ``**gains`` (e.g.
        ``Kp=200``, ``switching="arctan"``).
    duration : float
        Simulated time (s).
    mismatch : float
        The controllers' model is ``params.scaled(mismatch)`` (ignored when
        ``model_params`` is given).
    disturbance : bool, float or callable
        The paper's joint disturbance on (True), off (False), scaled (float), or
        ``f(t) -> (N, 3)`` torques (N m).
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
        ``1/control_rate`` with the weights updated at that rate.
    control_rate, output_rate : float
        Control rate in sampled mode, and rate of the returned samples (Hz).
    engine : {"compiled", "python"}
        ``mapaccum`` over the compiled steps, or the Python reference loop.
    robot : Delta, optional
        An already loaded robot for ``params``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        For invalid options or a trajectory outside the workspace.
    SimulationDiverged
        If the state becomes non-finite or leaves the workspace; ``.result`` keeps
        the samples computed before.
    """
    if robot is None:
        params = params if params is not None else Params.paper()
        if not isinstance(params, Params):
            raise ValueError("params must be a deltactl.Params")
        robot = Delta(params)
    elif params is not None and params != robot.params:
        raise ValueError("params and robot.params differ; pass one of them")
    ctrl = make_controller(controller, **gains)
    if model_params is None:
        model_params = robot.params.scaled(mismatch)
    plan = _plan(robot, duration, trajectory, h, mode, control_rate, output_rate)
    res = plan.run(ctrl, model_params, disturbance=disturbance, engine=engine)
    res.options["mismatch"] = mismatch
    if not res.complete:
        raise SimulationDiverged(res.message, res)
    return res


def _plan(robot, duration, trajectory, h, mode, control_rate, output_rate):
    """A :class:`Plan`, reused across calls for the default trajectory (the paper's circle)."""
    if trajectory is not None:
        return Plan(robot, duration=duration, trajectory=trajectory, h=h, mode=mode,
                    control_rate=control_rate, output_rate=output_rate)
    key = (id(robot), robot.params, duration, h, mode, control_rate, output_rate)
    plan = _PLANS.get(key)
    if plan is None or plan.robot is not robot:
        plan = Plan(robot, duration=duration, h=h, mode=mode, control_rate=control_rate,
                    output_rate=output_rate)
        if len(_PLANS) >= 8:
            _PLANS.pop(next(iter(_PLANS)))
        _PLANS[key] = plan
    return plan


_PLANS = {}


class Plan:
    """What every run over one trajectory and horizon shares: the reference at all RK4 stages.

    Build it once and :meth:`run` it for many controllers, models, disturbances
    or payloads (the robot's geometry is fixed by ``robot``; its inertial
    parameters may change per run).

    Parameters
    ----------
    robot : Delta
        Geometry for the reference (inverse kinematics) and default plant.
    duration, trajectory, h, mode, control_rate, output_rate
        As in :func:`simulate`.
    """

    def __init__(self, robot, duration=2.0, trajectory=None, h=1e-4, mode="continuous",
                 control_rate=1000.0, output_rate=1000.0):
        if mode not in MODES:
            raise ValueError(f"mode={mode!r}: choose 'continuous' or 'sampled'")
        for name, v in (("duration", duration), ("h", h), ("output_rate", output_rate),
                        ("control_rate", control_rate)):
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be a positive number")
        self.robot, self.duration, self.h, self.mode = robot, float(duration), float(h), mode
        self.control_rate, self.output_rate = float(control_rate), float(output_rate)
        self.n = n = _steps("duration", duration, h)
        self.k_out = _steps("output period 1/output_rate", 1.0 / output_rate, h)
        self.n_sub = 1
        if mode == "sampled":
            self.n_sub = _steps("control period 1/control_rate", 1.0 / control_rate, h)
        if n % self.n_sub:
            raise ValueError(f"duration={duration:g} s must be a whole number of control periods "
                             f"(1/control_rate = {1 / control_rate:g} s)")
        if n % self.k_out:
            raise ValueError(f"duration={duration:g} s must be a whole number of output periods "
                             f"(1/output_rate = {1 / output_rate:g} s)")
        traj = trajectory if trajectory is not None else PaperCircle()
        self.trajectory = traj if isinstance(traj, Trajectory) else CallableTrajectory(traj)
        # Reference at every RK4 stage time t_j = j h/2.
        self.t_half = np.arange(2 * n + 1) * (h / 2)
        self.ref = joint_reference(robot, self.trajectory, self.t_half)
        self.R9 = self.ref.stacked()
        self.stage = (2 * np.arange(n)[:, None] + np.arange(3)[None, :]).ravel()  # t, t+h/2, t+h
        self.ref_steps = self.R9[:, self.stage]
        self.ref_periods = self.R9[:, 0:2 * n:2 * self.n_sub]
        self._dm = {}  # inputs converted to CasADi once per plan, reused by every run

    def _as_dm(self, key, array):
        if key not in self._dm:
            self._dm[key] = ca.DM(array)
        return self._dm[key]

    def _min_mass_eig(self, params):
        """Smallest eigenvalue of the plant's M_theta along the reference (kg m^2)."""
        th = self.ref.theta[:: max(1, len(self.ref.theta) // 200)]
        M = np.asarray(self.robot.library.mapped("mass_matrix", len(th))(th.T, params.as_vector()))
        M = M.reshape(3, len(th), 3).transpose(1, 0, 2)
        return float(np.min(np.linalg.eigvalsh(M)))

    @functools.cached_property
    def d_unit(self):
        """The paper's joint disturbance at every stage time, (2n+1, 3) N m, scale 1."""
        return disturbance_torque(self.t_half)

    def disturbance(self, disturbance):
        """A callable's joint disturbance at every stage time (2n+1, 3), or None for a scale
        of :attr:`d_unit`; and the description (``"callable"`` or the scale)."""
        if callable(disturbance):
            d = np.asarray(disturbance(self.t_half), float)
            if d.shape != (len(self.t_half), 3) or not np.all(np.isfinite(d)):
                raise ValueError("disturbance(t) must return finite torques of shape (N, 3)")
            return d, "callable"
        try:
            scale = float(disturbance)
        except (TypeError, ValueError):
            raise ValueError(f"disturbance={disturbance!r}: give True/False, a scale or f(t)") from None
        if not math.isfinite(scale):
            raise ValueError(f"disturbance scale {disturbance!r} is not finite")
        return None, scale  # the paper's disturbance: scale times self.d_unit

    def run(self, ctrl, model_params, disturbance=True, params=None, engine="compiled"):
        """Run one closed loop; return a :class:`SimulationResult` (``complete`` False on divergence).

        Parameters
        ----------
        ctrl : CTC, SMC or NNSMC
        model_params : Params
            The controllers' model (robot geometry, own inertia).
        disturbance : bool, float or callable
            As in :func:`simulate`.
        params : Params, optional
            The plant, if not ``robot.params``; it must keep the robot's geometry.
        engine : {"compiled", "python"}
        """
        params = self.robot.params if params is None else params
        for other, what in ((model_params, "model_params"), (params, "params")):
            if not isinstance(other, Params):
                raise ValueError(f"{what} must be a deltactl.Params")
            differ = [k for k in GEOMETRY if getattr(other, k) != getattr(self.robot.params, k)]
            if differ:
                raise ValueError(f"{what} must share the robot's geometry; {', '.join(differ)} differ")
        if engine not in ("compiled", "python"):
            raise ValueError(f"engine={engine!r}: choose 'compiled' or 'python'")
        d_half, dist_desc = self.disturbance(disturbance)
        ctrl.check_stiffness(self.h, lambda: self._min_mass_eig(params))
        n, n_sub, k_out, h, lib = self.n, self.n_sub, self.k_out, self.h, self.robot.library
        p, ph, g = params.as_vector(), model_params.as_vector(), ctrl.gains_vector()
        ref = self.ref
        X0 = np.concatenate([ref.theta[0], ref.dtheta[0], np.zeros(9)])
        if d_half is None:  # a scale of the paper's disturbance: one cached array for every run
            d_steps = None if engine == "compiled" else dist_desc * self.d_unit[self.stage].T
            d_dm = self._as_dm("d_unit", self.d_unit[self.stage].T) * dist_desc
        else:
            d_steps = d_half[self.stage].T
            d_dm = ca.DM(d_steps) if engine == "compiled" else None
        n_out = n // k_out
        if engine == "compiled":  # convert inputs and build the chained loops before the clock starts
            ref_dm = self._as_dm("ref_steps" if self.mode == "continuous" else "ref_periods",
                                 self.ref_steps if self.mode == "continuous" else self.ref_periods)
            if self.mode == "continuous":
                per = max(1, CHUNK // k_out)
                for m in {min(per, n_out), n_out % per} - {0}:
                    _block_loop(lib, ctrl.name, k_out, m)
            else:
                per = max(1, CHUNK // n_sub)
                for m in {min(per, n // n_sub), (n // n_sub) % per} - {0}:
                    _sampled_loop(lib, ctrl.name, n_sub, m)

        t0 = time.perf_counter()
        if self.mode == "continuous":
            if engine == "compiled":
                Xs, us = _run_chunked(lambda m: _block_loop(lib, ctrl.name, k_out, m), n_out, X0,
                                      [ref_dm, d_dm], [p, ph, g, h],
                                      [3 * k_out, 3 * k_out], max(1, CHUNK // k_out))
                Xs, us = Xs.T, us.T
            else:
                step = lib[f"step_{ctrl.name}"]
                Xs, us = np.empty((n, 15)), np.empty((n, 3))
                X = X0
                for k in range(n):
                    X, u = step(X, self.ref_steps[:, 3 * k:3 * k + 3], d_steps[:, 3 * k:3 * k + 3],
                                p, ph, g, h)
                    Xs[k], us[k] = np.asarray(X).ravel(), np.asarray(u).ravel()
                Xs, us = Xs[k_out - 1::k_out], us[::k_out]
            states = np.vstack([X0[:6], Xs[:, :6]])
            # Torque at the last sample: the law at the final state.
            Xend = np.concatenate([states[-1], Xs[-1, 6:]])
            u_end = np.asarray(lib[f"control_{ctrl.name}"](Xend, self.R9[:, -1], _model(p, ph), g)[0]).ravel()
        else:
            n_per = n // n_sub
            if engine == "compiled":
                _, up, st = _run_chunked(lambda m: _sampled_loop(lib, ctrl.name, n_sub, m), n_per, X0,
                                         [ref_dm, d_dm], [p, ph, g, h],
                                         [1, 3 * n_sub], max(1, CHUNK // n_sub))
                up, st = up.T, st.T
            else:
                period = _sampled_loop(lib, ctrl.name, n_sub, 1)
                up, st = np.empty((n_per, 3)), np.empty((n, 6))
                X = X0
                w = 3 * n_sub
                for k in range(n_per):
                    X, u, s = period(X, self.ref_periods[:, k], d_steps[:, w * k:w * (k + 1)], p, ph, g, h)
                    up[k], st[n_sub * k:n_sub * (k + 1)] = np.asarray(u).ravel(), np.asarray(s).T
            us = np.repeat(up, n_sub, axis=0)[::k_out]
            states = np.vstack([X0[:6], st[k_out - 1::k_out]])
            u_end = up[-1]  # the torque held over the last period
        wall = time.perf_counter() - t0
        u_out = np.vstack([us, u_end])

        # Divergence: the first non-finite output sample (state or torque), or one where
        # the loops cannot close; the samples before it are kept.
        finite = np.all(np.isfinite(states), axis=1) & np.all(np.isfinite(u_out), axis=1)
        th_safe = np.where(finite[:, None], states[:, :3], 0.0)
        x_out = np.asarray(lib.mapped("fk", n_out + 1)(th_safe.T, p)).T
        bad = ~(finite & np.all(np.isfinite(x_out), axis=1))
        complete, message, last, diverged_at = True, "", n_out, None
        if bad.any():
            kb = int(np.argmax(bad))
            complete, last, diverged_at = False, kb - 1, kb * k_out * h
            why = "non-finite state or torque" if not finite[kb] else "left the workspace"
            message = (f"simulation diverged at t = {diverged_at:.4f} s ({why}); "
                       f"the {kb} samples before it are kept")

        idx = np.arange(0, last + 1)
        full = idx * k_out  # the samples' step indices
        res = SimulationResult(
            t=full * h, theta=states[idx, :3], dtheta=states[idx, 3:6], theta_d=ref.theta[2 * full],
            x=x_out[idx], x_d=ref.x[2 * full], u=u_out[idx], metrics={}, complete=complete,
            diverged_at=diverged_at, message=message,
            options={
                "controller": ctrl.name, "gains": ctrl.describe(), "duration": self.duration,
                "mismatch": None, "disturbance": dist_desc, "h": h, "mode": self.mode,
                "control_rate": self.control_rate if self.mode == "sampled" else None,
                "output_rate": self.output_rate, "engine": engine,
                "trajectory": self.trajectory.describe(),
                "params": params.as_dict(), "model_params": model_params.as_dict(),
            },
        )
        if len(idx):
            res.metrics = compute_metrics(res.theta, res.theta_d, res.x, res.x_d, res.u, wall)
        return res


GEOMETRY = tuple(n for n in PARAM_NAMES if n not in INERTIAL_NAMES + ("damping",))


def _model(p, ph):
    """The controllers' parameter vector as the continuous step uses it (robot geometry)."""
    out = np.array(p, float)
    for i, name in enumerate(PARAM_NAMES):
        if name in INERTIAL_NAMES + ("damping",):
            out[i] = ph[i]
    return out
