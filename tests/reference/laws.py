"""The paper's three control laws in plain numpy, batched over states.

Every function takes arrays of shape (3,) or (N, 3) (a batch) and returns the same
leading shape.  The equations (``docs/conventions.md``; equation numbers are the paper's):

CTC + PD, eqs. (3)-(4)::

    e = theta - theta_d
    u = M(theta) (ddtheta_d - Kd de - Kp e) + C(theta, dtheta) dtheta + D dtheta + g(theta)

SMC, eq. (17)::

    s = de + Lambda e,  dtheta_r = dtheta_d - Lambda e,  ddtheta_r = ddtheta_d - Lambda de
    u = M ddtheta_r + C(theta, dtheta) dtheta_r + D dtheta_r + g - Kpd s - Ks sw(s)
    sw(s) = sgn(s), or (2/pi) atan(c s) for the smooth switching (c > 0)

NN-SMC, eqs. (22)-(27)::

    sigma_i = exp(-(s_i - c_i)^2 / lambda_i^2)                   (one Gaussian per joint)
    u = M ddtheta_r + C dtheta_r + D dtheta_r + g - Kpd s - gamma s / max(|s|, 1e-9) + kappa W sigma
    dw_i/dt = -eta sigma_i s                                    (w_i: column i of W)
    kappa = 1 + eta as printed, 1 in the textbook form

``W`` is 3 x 3; in the closed-loop state it is stored column-major (``contract.STATE``).
Gains are dicts of named blocks (the names of ``contract.GAINS``), each a scalar or (3,).
"""

import numpy as np

from .compiled import evaluate

__all__ = ["ModelTerms", "ctc", "smc", "nnsmc", "switching", "rbf", "law", "gain_vector",
           "weights_from_state", "weights_to_state", "S_GUARD"]

#: The unit vector's guard: ``s / max(|s|, S_GUARD)`` (rad/s).
S_GUARD = 1e-9


def _rows(a):
    a = np.asarray(a, float)
    return a[None, :] if a.ndim == 1 else a


def _mv(M, v):
    """Batched matrix-vector product (N, 3, 3) x (N, 3)."""
    return np.einsum("nij,nj->ni", M, v)


class ModelTerms:
    """The controllers' model at a batch of measured states, from :class:`deltactl.Delta` alone.

    Attributes ``M`` (N, 3, 3), ``C`` (N, 3, 3), ``D`` (N, 3, 3), ``g`` (N, 3), each the
    robot's compiled function behind the public method of that name (``mass_matrix``,
    ``coriolis``, ``damping``, ``gravity``), evaluated by :func:`reference.compiled.evaluate`:
    the method's values bit for bit, without its per-call input checks.
    """

    def __init__(self, model, theta, dtheta):
        theta, dtheta = _rows(theta), _rows(dtheta)
        self.theta, self.dtheta = theta, dtheta
        self.M = evaluate(model, "mass_matrix", theta)[0].reshape(-1, 3, 3)
        self.C = evaluate(model, "coriolis", theta, dtheta)[0].reshape(-1, 3, 3)
        self.D = evaluate(model, "damping", theta, dtheta)[0].reshape(-1, 3, 3)
        self.g = evaluate(model, "gravity", theta)[0].reshape(-1, 3)


def _errors(terms, ref):
    ref = _rows(ref)
    th_d, dth_d, ddth_d = ref[:, 0:3], ref[:, 3:6], ref[:, 6:9]
    return terms.theta - th_d, terms.dtheta - dth_d, th_d, dth_d, ddth_d


def ctc(terms, ref, Kp, Kd):
    """Computed torque + PD, eqs. (3)-(4): u (N, 3)."""
    e, de, _, _, ddth_d = _errors(terms, ref)
    a = ddth_d - np.asarray(Kd) * de - np.asarray(Kp) * e
    return _mv(terms.M, a) + _mv(terms.C, terms.dtheta) + _mv(terms.D, terms.dtheta) + terms.g


def _sliding(terms, ref, Lambda, Kpd):
    """``(s, u_eq)``: the sliding variable and the model-based part common to SMC and NN-SMC."""
    e, de, _, dth_d, ddth_d = _errors(terms, ref)
    lam = np.asarray(Lambda)
    s = de + lam * e
    dth_r = dth_d - lam * e
    ddth_r = ddth_d - lam * de
    u_eq = _mv(terms.M, ddth_r) + _mv(terms.C, dth_r) + _mv(terms.D, dth_r) + terms.g - np.asarray(Kpd) * s
    return s, u_eq


def switching(s, c):
    """``sgn(s)`` for ``c == 0``, else ``(2/pi) atan(c s)``."""
    return np.sign(s) if c == 0 else (2 / np.pi) * np.arctan(c * s)


def smc(terms, ref, Lambda, Kpd, Ks, arctan_c=0.0):
    """Sliding mode, eq. (17): u (N, 3)."""
    s, u_eq = _sliding(terms, ref, Lambda, Kpd)
    return u_eq - np.asarray(Ks) * switching(s, float(arctan_c))


def rbf(s, width, centre):
    """The RBF activations ``sigma_i = exp(-(s_i - c_i)^2 / lambda_i^2)``, (N, 3)."""
    return np.exp(-((s - np.asarray(centre)) ** 2) / np.asarray(width) ** 2)


def weights_from_state(z):
    """W (N, 3, 3) from the controller state's 9 entries (column-major, column w_i per neuron)."""
    z = _rows(z)
    return z.reshape(-1, 3, 3).transpose(0, 2, 1)  # row k of the (3, 3) reshape is column k of W


def weights_to_state(W):
    """The inverse of :func:`weights_from_state`: (N, 9)."""
    W = np.asarray(W, float).reshape(-1, 3, 3)
    return W.transpose(0, 2, 1).reshape(-1, 9)


def nnsmc(terms, ref, z, Lambda, Kpd, eta, gamma, rbf_width, rbf_centre, kappa):
    """NN-SMC, eqs. (22)-(27): ``(u (N, 3), dz (N, 9))``, dz the column-major rate of W."""
    s, u_eq = _sliding(terms, ref, Lambda, Kpd)
    sigma = rbf(s, rbf_width, rbf_centre)
    W = weights_from_state(z)
    norm = np.linalg.norm(s, axis=1, keepdims=True)
    u = u_eq - float(gamma) * s / np.maximum(norm, S_GUARD) + float(kappa) * _mv(W, sigma)
    dW = np.empty_like(W)
    for i in range(3):  # column i of dW: -eta sigma_i s
        dW[:, :, i] = -float(eta) * sigma[:, i:i + 1] * s
    return u, weights_to_state(dW)


def law(controller, model, X, ref, gains):
    """``(u (N, 3), dz (N, k))`` of ``controller`` on ``model`` (a Delta) at states X (N, 6 [+ 9])."""
    X = _rows(X)
    terms = ModelTerms(model, X[:, 0:3], X[:, 3:6])
    if controller == "ctc":
        return ctc(terms, ref, gains["Kp"], gains["Kd"]), np.zeros((len(X), 0))
    if controller == "smc":
        return smc(terms, ref, gains["Lambda"], gains["Kpd"], gains["Ks"], gains["arctan_c"]), \
            np.zeros((len(X), 0))
    if controller == "nnsmc":
        return nnsmc(terms, ref, X[:, 6:15], **{k: gains[k] for k in (
            "Lambda", "Kpd", "eta", "gamma", "rbf_width", "rbf_centre", "kappa")})
    raise ValueError(controller)


def gain_vector(controller, gains):
    """The flat gain vector of the contract's order (``contract.GAINS``) from named blocks."""
    from deltactl.contract import GAINS

    out = []
    for name, n in GAINS[controller]:
        v = np.atleast_1d(np.asarray(gains[name], float))
        assert v.shape == (n,), (name, v.shape)
        out.append(v)
    return np.concatenate(out)
