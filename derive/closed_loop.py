"""The three controllers of section 3 and their closed-loop RK4 steps, as CasADi functions.

Closed-loop state ``X = [theta (3), dtheta (3), vec(W) (9)]``; ``W`` is the RBF
network's 3 x 3 weight matrix (column ``w_i`` per neuron), zero and constant for
CTC and SMC.  A reference sample is ``ref = [theta_d, dtheta_d, ddtheta_d]`` (9).

The controllers' model shares the robot's geometry (lengths and g); only the
inertial parameters and the damping of ``p_hat`` are used.  That is the paper's
mismatch (masses and inertias x 1.3), and it lets one RK4 stage compute the
kinematics (forward kinematics, the separation matrix and its rate) once for the
plant and the controller together.

Gain vectors (their order is also written to the manifest):

- CTC, eqs. (3)-(4): ``[Kp (3), Kd (3)]``.
- SMC, eq. (17): ``[Lambda (3), Kpd (3), Ks (3), c]``; switching ``sgn(s)`` when
  ``c <= 0``, else the smooth ``(2/pi) atan(c s)``.
- NN-SMC, eqs. (22)-(27): ``[Lambda (3), Kpd (3), eta, gamma, lambda (3),
  centre (3), kappa]``; ``u = ... - gamma s/max(|s|, S_EPS) + kappa W sigma`` and
  ``dw_i/dt = -eta sigma_i s``.  The paper prints ``kappa = 1 + eta``; the
  textbook form (weight-error Lyapunov function) has ``kappa = 1``.
"""

import casadi as ca

from .model import ReducedModel, lean_function
from .parameters import PARAM_NAMES

__all__ = ["GAIN_NAMES", "S_EPS", "build_closed_loop"]

#: Below this |s| (rad/s) the unit vector s/|s| of NN-SMC becomes s/S_EPS (a tiny
#: linear boundary layer), so the law is defined at s = 0.
S_EPS = 1e-9

GAIN_NAMES = {
    "ctc": ["Kp1", "Kp2", "Kp3", "Kd1", "Kd2", "Kd3"],
    "smc": ["Lambda1", "Lambda2", "Lambda3", "Kpd1", "Kpd2", "Kpd3", "Ks1", "Ks2", "Ks3", "c"],
    "nnsmc": ["Lambda1", "Lambda2", "Lambda3", "Kpd1", "Kpd2", "Kpd3", "eta", "gamma",
              "lambda1", "lambda2", "lambda3", "centre1", "centre2", "centre3", "kappa"],
}

INERTIAL = ("m1", "m2", "mP", "I1", "I2", "damping")


def _model_params(p, p_hat):
    """The controllers' parameter vector: robot geometry, model inertia."""
    return ca.vertcat(*[p_hat[i] if n in INERTIAL else p[i] for i, n in enumerate(PARAM_NAMES)])


def _law(name, m, th, dth, W, ref, gains):
    """Control torque u and weight rate dW of controller ``name`` on model terms ``m``."""
    e, de = th - ref[0:3], dth - ref[3:6]
    if name == "ctc":
        Kp, Kd = gains[0:3], gains[3:6]
        a = ref[6:9] - Kd * de - Kp * e
        return ca.mtimes(m.M, a) + m.bias(), ca.SX.zeros(9)
    Lam, Kpd = gains[0:3], gains[3:6]
    s = de + Lam * e
    dth_r = ref[3:6] - Lam * e
    ddth_r = ref[6:9] - Lam * de
    # C_theta(theta, dtheta) dtheta_r without forming the matrix.
    C_r = ca.mtimes(m.R.T, ca.mtimes(m.Mq, m.dR_times(dth_r))
                    + ca.mtimes(m._C(m.q, m.dq, m.p), ca.mtimes(m.R, dth_r)))
    u_eq = ca.mtimes(m.M, ddth_r) + C_r + ca.mtimes(m.D, dth_r) + m.g - Kpd * s
    if name == "smc":
        Ks, c = gains[6:9], gains[9]
        sw = ca.if_else(c > 0, (2 / ca.pi) * ca.atan(c * s), ca.sign(s))
        return u_eq - Ks * sw, ca.SX.zeros(9)
    eta, gamma, lam, cen, kappa = gains[6], gains[7], gains[8:11], gains[11:14], gains[14]
    sigma = ca.exp(-((s - cen) ** 2) / lam ** 2)
    Wm = ca.reshape(W, 3, 3)
    u = u_eq - gamma * s / ca.fmax(ca.norm_2(s), S_EPS) + kappa * ca.mtimes(Wm, sigma)
    dW = -eta * ca.mtimes(s, sigma.T)  # column i: -eta sigma_i s
    return u, ca.vec(dW)


def build_closed_loop():
    """Return ``{name: casadi.Function}``: ``control_<c>``, ``step_<c>`` and ``plant_step``.

    ``control_<c>(X, ref, p_hat, gains) -> (u, dW)`` is the law alone.
    ``step_<c>(X, ref, d, p, p_hat, gains, h) -> (X_next, u)`` is one RK4 step of the
    continuous-mode closed loop: ``ref`` (9 x 3) and ``d`` (3 x 3, N m) hold the
    reference and the joint disturbance at ``t``, ``t + h/2``, ``t + h``; ``u`` is the
    law at ``t``.  ``plant_step(state, u, d, p, h) -> state_next`` (state = [theta, dtheta]) is one RK4 step of the
    plant alone under a held torque (sampled mode).
    """
    np_ = len(PARAM_NAMES)
    X, p, p_hat, h = ca.SX.sym("X", 15), ca.SX.sym("p", np_), ca.SX.sym("p_hat", np_), ca.SX.sym("h")
    ref1, ref3, d3 = ca.SX.sym("ref", 9), ca.SX.sym("ref", 9, 3), ca.SX.sym("d", 3, 3)
    out = {}
    for name, gnames in GAIN_NAMES.items():
        gains = ca.SX.sym("gains", len(gnames))
        m = ReducedModel(X[0:3], X[3:6], p_hat)
        u, dW = _law(name, m, X[0:3], X[3:6], X[6:15], ref1, gains)
        out[f"control_{name}"] = lean_function(
            f"control_{name}", [X, ref1, p_hat, gains], [u, dW],
            ["X", "ref", "p_hat", "gains"], ["u", "dW"])

    for name, gnames in GAIN_NAMES.items():
        gains = ca.SX.sym("gains", len(gnames))
        ph = _model_params(p, p_hat)

        def rhs(Xs, k, _name=name, _gains=gains, _ph=ph):
            th, dth, W = Xs[0:3], Xs[3:6], Xs[6:15]
            robot, model = ReducedModel(th, dth, p), ReducedModel(th, dth, _ph)
            u, dW = _law(_name, model, th, dth, W, ref3[:, k], _gains)
            return ca.vertcat(dth, robot.forward_dynamics(u + d3[:, k]), dW), u

        k1, u0 = rhs(X, 0)
        k2, _ = rhs(X + h / 2 * k1, 1)
        k3, _ = rhs(X + h / 2 * k2, 1)
        k4, _ = rhs(X + h * k3, 2)
        Xn = X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[f"step_{name}"] = lean_function(
            f"step_{name}", [X, ref3, d3, p, p_hat, gains, h], [Xn, u0],
            ["X", "ref", "d", "p", "p_hat", "gains", "h"], ["X_next", "u"])

    x6, u = ca.SX.sym("x", 6), ca.SX.sym("u", 3)

    def prhs(xs, k):
        m = ReducedModel(xs[0:3], xs[3:6], p)
        return ca.vertcat(xs[3:6], m.forward_dynamics(u + d3[:, k]))

    k1 = prhs(x6, 0)
    k2 = prhs(x6 + h / 2 * k1, 1)
    k3 = prhs(x6 + h / 2 * k2, 1)
    k4 = prhs(x6 + h * k3, 2)
    out["plant_step"] = lean_function(
        "plant_step", [x6, u, d3, p, h], [x6 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
        ["state", "u", "d", "p", "h"], ["state_next"])
    return out
