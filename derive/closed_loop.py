"""The three controllers of section 3 and their closed loops, as CasADi functions.

Every layout here comes from :mod:`deltactl.contract`: the closed-loop state ``X =
[theta, dtheta, z]`` with the controller's own state ``z`` (NN-SMC's weights ``W``;
empty for CTC and SMC), the reference sample ``ref = [theta_d, dtheta_d,
ddtheta_d]``, each controller's gain vector, and the RK4 stage times.

The controllers' model shares the robot's geometry and gravity (``SHARED``); it
takes its inertial and friction parameters from ``p_hat`` (``MODEL_OWN``).  That is
the paper's mismatch (masses and inertias x 1.3), and it lets one RK4 stage compute
the kinematics (forward kinematics, the separation matrix and its rate) once for
the plant and the controller together.

NN-SMC: ``u = ... - gamma s/max(|s|, S_EPS) + kappa W sigma`` with ``dw_i/dt = -eta
sigma_i s``.  The paper prints ``kappa = 1 + eta``; the textbook form (weight-error
Lyapunov function) has ``kappa = 1``.
"""

import casadi as ca

from deltactl.contract import (
    BLOCK_STEPS,
    MODEL_OWN,
    PARAM_NAMES,
    REFERENCE_SIZE,
    S_EPS,
    STAGES,
    gain_slices,
    state_size,
    state_slices,
)

from .functions import lean_function
from .integrators import rk4
from .kinematics import reciprocal
from .model import ReducedModel
from .regressor import slotine_li_regressor

__all__ = [
    "model_params", "control_law", "saturate", "control_function", "step_function", "block_function",
    "plant_step_function", "plant_block_function",
]

NP = len(PARAM_NAMES)


def model_params(p, p_hat):
    """The controllers' parameter vector: the robot's shared entries from ``p``, the model's own from ``p_hat``.

    Parameters
    ----------
    p, p_hat : casadi.SX
        The robot's and the controllers' parameter vectors (``PARAM_NAMES`` order).
    """
    return ca.vertcat(*[p_hat[i] if n in MODEL_OWN else p[i] for i, n in enumerate(PARAM_NAMES)])


def _reference(ref):
    """``theta_d, dtheta_d, ddtheta_d`` of one reference sample."""
    return ref[0:3], ref[3:6], ref[6:9]


def control_law(name, m, z, ref, gains):
    """Control torque ``u`` and controller-state rate ``dz`` of controller ``name`` on model terms ``m``.

    Parameters
    ----------
    name : str
        A key of :data:`deltactl.contract.GAINS`.
    m : ReducedModel
        The controllers' model at the measured state (``m.theta``, ``m.dtheta``).
    z : casadi.SX
        The controller's own state (empty for CTC and SMC).
    ref : casadi.SX
        One reference sample (9).
    gains : casadi.SX
        The gain vector in the contract's order.

    Returns
    -------
    u : casadi.SX
        Joint torques (3, N m).
    dz : casadi.SX
        Rate of ``z`` (NN-SMC: ``vec(dW/dt)``, 9; empty otherwise).
    """
    G = {k: gains[s] for k, s in gain_slices(name).items()}
    th_d, dth_d, ddth_d = _reference(ref)
    e, de = m.theta - th_d, m.dtheta - dth_d
    if name == "ctc":
        a = ddth_d - G["Kd"] * de - G["Kp"] * e
        return m.inertial_times(a) + m.friction, ca.SX(0, 1)
    if name == "pd":
        return m.g - G["Kp"] * e - G["Kd"] * de, ca.SX(0, 1)
    if name == "actc":
        return _adaptive_law(m, z, e, de, (th_d, dth_d, ddth_d), G)
    lam = G["Lambda"]
    s = de + lam * e
    dth_r = dth_d - lam * e
    ddth_r = ddth_d - lam * de
    u_eq = m.inertial_times(ddth_r, dth_r) + m.friction_at(dth_r) - G["Kpd"] * s  # with g_theta
    if name == "smc":
        c = G["arctan_c"]
        sw = ca.if_else(c > 0, (2 / ca.pi) * ca.atan(c * s), ca.sign(s))
        return u_eq - G["Ks"] * sw, ca.SX(0, 1)
    sigma = ca.exp(-((s - G["rbf_centre"]) ** 2) * reciprocal(G["rbf_width"] ** 2))
    W = ca.reshape(z, 3, 3)
    u = u_eq - G["gamma"] * s * reciprocal(ca.fmax(ca.norm_2(s), S_EPS)) + G["kappa"] * ca.mtimes(W, sigma)
    dW = -G["eta"] * ca.mtimes(s, sigma.T)  # column i: -eta sigma_i s
    return u, ca.vec(dW)


def _adaptive_law(m, pi_hat, e, de, ref, G):
    """Slotine-Li adaptive computed torque: ``u = Y(theta, dtheta, v, a) pi_hat - KD s``, ``dpi_hat = -Gamma Y' s``.

    ``s = de + Lambda e``, ``v = dtheta_d - Lambda e``, ``a = ddtheta_d - Lambda de``; an
    estimate at its lower bound ``pi_min`` does not move further down (projection), and no
    estimate moves while a commanded torque exceeds ``adapt_limit`` (anti-windup: the drive
    does not apply ``u`` then, so ``s`` no longer measures the parameter error).
    """
    _, dth_d, ddth_d = ref
    lam = G["Lambda"]
    s = de + lam * e
    Y = slotine_li_regressor(m.theta, m.dtheta, dth_d - lam * e, ddth_d - lam * de, m.p)
    u = ca.mtimes(Y, pi_hat) - G["KD"] * s
    rate = -G["Gamma"] * ca.mtimes(Y.T, s)
    held = ca.logic_or(ca.logic_and(pi_hat <= G["pi_min"], rate < 0), ca.mmax(ca.fabs(u)) > G["adapt_limit"])
    return u, ca.if_else(held, 0, rate)


def saturate(u, limit):
    """``u`` clipped to ``[-limit, limit]`` elementwise; a NaN stays NaN (so divergence is never hidden)."""
    return ca.if_else(u > limit, limit, ca.if_else(u < -limit, -limit, u))


def _symbols(name):
    X = ca.SX.sym("X", state_size(name))
    return X, ca.SX.sym("gains", sum(s.stop - s.start for s in gain_slices(name).values()))


def control_function(name):
    """``control_<name>(X, ref, p_hat, gains) -> (u, dz)``: the law alone, on the controllers' model ``p_hat``.

    Parameters
    ----------
    name : str
        A key of :data:`deltactl.contract.GAINS`.

    Returns
    -------
    casadi.Function
        ``u`` (N m) and the controller-state rate ``dz`` (empty for CTC and SMC).
    """
    X, gains = _symbols(name)
    ref, p_hat = ca.SX.sym("ref", REFERENCE_SIZE), ca.SX.sym("p_hat", NP)
    sl = state_slices(name)
    m = ReducedModel(X[sl["theta"]], X[sl["dtheta"]], p_hat)
    u, dz = control_law(name, m, X[sl["dtheta"].stop:], ref, gains)
    return lean_function(f"control_{name}", [X, ref, p_hat, gains], [u, dz],
                         ["X", "ref", "p_hat", "gains"], ["u", "dz"])


def step_function(name):
    """``step_<name>(X, ref, d, p, p_hat, gains, h, u_limit) -> (X_next, u)``: one RK4 step of the continuous loop.

    The law is evaluated at every stage.  ``ref`` (9 x 3) and ``d`` (3 x 3, N m) hold the
    reference and the joint disturbance at the stage times ``t``, ``t + h/2``, ``t + h``
    (:data:`deltactl.contract.STAGES`); ``h`` is the step (s); ``u`` is the law at ``t`` (N m),
    which the plant saturates at ``u_limit`` (N m, may be ``inf``).  The robot runs on ``p``,
    the law on :func:`model_params` of ``(p, p_hat)``.

    Parameters
    ----------
    name : str
        A key of :data:`deltactl.contract.GAINS`.
    """
    X, gains = _symbols(name)
    ref, d = ca.SX.sym("ref", REFERENCE_SIZE, len(STAGES)), ca.SX.sym("d", 3, len(STAGES))
    p, p_hat, h, limit = ca.SX.sym("p", NP), ca.SX.sym("p_hat", NP), ca.SX.sym("h"), ca.SX.sym("u_limit")
    ph = model_params(p, p_hat)

    sl = state_slices(name)

    def rhs(Xs, k):
        th, dth, z = Xs[sl["theta"]], Xs[sl["dtheta"]], Xs[sl["dtheta"].stop:]
        robot, model = ReducedModel(th, dth, p), ReducedModel(th, dth, ph)
        u, dz = control_law(name, model, z, ref[:, k], gains)
        return ca.vertcat(dth, robot.forward_dynamics(saturate(u, limit) + d[:, k]), dz), u

    Xn, u0 = rk4(rhs, X, h)
    return lean_function(f"step_{name}", [X, ref, d, p, p_hat, gains, h, limit], [Xn, u0],
                         ["X", "ref", "d", "p", "p_hat", "gains", "h", "u_limit"], ["X_next", "u"])


def plant_step_function():
    """``plant_step(state, u, d, p, h, u_limit) -> state_next``: one RK4 step of eq. (2) under a held torque.

    The sampled mode's plant: ``state = [theta, dtheta]`` (rad, rad/s), ``u`` the held
    torque, saturated at ``u_limit`` (N m, may be ``inf``), and ``d`` (3 x 3) the disturbance
    at the stage times (N m), ``h`` the step (s).
    """
    x6, u, d = ca.SX.sym("state", 6), ca.SX.sym("u", 3), ca.SX.sym("d", 3, len(STAGES))
    p, h, limit = ca.SX.sym("p", NP), ca.SX.sym("h"), ca.SX.sym("u_limit")
    applied = saturate(u, limit)

    def rhs(xs, k):
        m = ReducedModel(xs[0:3], xs[3:6], p)
        return ca.vertcat(xs[3:6], m.forward_dynamics(applied + d[:, k])), None

    xn, _ = rk4(rhs, x6, h)
    return lean_function("plant_step", [x6, u, d, p, h, limit], [xn], ["state", "u", "d", "p", "h", "u_limit"],
                         ["state_next"])


def _stage_windows(main, end):
    """``K`` overlapping (rows x 3) stage windows of a block's inputs (stage times t .. t + K h)."""
    full = ca.horzcat(main, end)
    return [full[:, 2 * k:2 * k + 3] for k in range(BLOCK_STEPS)]


def block_function(step, name):
    """``block_<name>``: ``BLOCK_STEPS`` chained ``step`` calls; the state after and the torque at the start.

    Parameters
    ----------
    step : casadi.Function
        :func:`step_function` of ``name``.
    name : str
        A key of :data:`deltactl.contract.GAINS`.
    """
    K = BLOCK_STEPS
    X = ca.MX.sym("X", state_size(name))
    ref, ref_end = ca.MX.sym("ref", REFERENCE_SIZE, 2 * K), ca.MX.sym("ref_end", REFERENCE_SIZE)
    d, d_end = ca.MX.sym("d", 3, 2 * K), ca.MX.sym("d_end", 3)
    p, p_hat, h, limit = ca.MX.sym("p", NP), ca.MX.sym("p_hat", NP), ca.MX.sym("h"), ca.MX.sym("u_limit")
    gains = ca.MX.sym("gains", step.size1_in(5))
    Xk, u0 = X, None
    for rk, dk in zip(_stage_windows(ref, ref_end), _stage_windows(d, d_end)):
        Xk, u = step(Xk, rk, dk, p, p_hat, gains, h, limit)
        u0 = u if u0 is None else u0
    return ca.Function(f"block_{name}", [X, ref, ref_end, d, d_end, p, p_hat, gains, h, limit], [Xk, u0],
                       ["X", "ref", "ref_end", "d", "d_end", "p", "p_hat", "gains", "h", "u_limit"],
                       ["X_next", "u"])


def plant_block_function(plant):
    """``plant_block``: ``BLOCK_STEPS`` chained ``plant`` (:func:`plant_step_function`) calls under one held torque."""
    K = BLOCK_STEPS
    x6, u = ca.MX.sym("state", 6), ca.MX.sym("u", 3)
    d, d_end = ca.MX.sym("d", 3, 2 * K), ca.MX.sym("d_end", 3)
    p, h, limit = ca.MX.sym("p", NP), ca.MX.sym("h"), ca.MX.sym("u_limit")
    xk = x6
    for dk in _stage_windows(d, d_end):
        xk = plant(xk, u, dk, p, h, limit)
    return ca.Function("plant_block", [x6, u, d, d_end, p, h, limit], [xk],
                       ["state", "u", "d", "d_end", "p", "h", "u_limit"], ["state_next"])
