"""The compiled control laws against the numpy laws of ``tests/reference/laws.py``, written from the paper.

``control_<c>(X, ref, p_hat, gains) -> (u, dz)`` and one RK4 step of each closed loop
``step_<c>(X, ref, d, p, p_hat, gains, h) -> (X_next, u)`` are compared at random
states, references, weights and gains, every gain entry drawn distinct (so any two
gains swapped, in the compiled law or in a controller's gain vector, fail), to 1e-13
relative (rounding: measured at most 4.3e-15).  The numpy laws use only the model terms of ``Delta(model_params)``.
"""

import dataclasses

import numpy as np
import pytest

from deltactl import Delta, Params
from deltactl.contract import GAINS, MODEL_OWN, PARAM_NAMES, STAGES, gain_names, state_size
from deltactl.control.controllers import CTC, NNSMC, SMC
from tests.reference import laws

#: Relative agreement required of the compiled laws and steps: rounding (measured 0 to 4.3e-15; any
#: change of a law moves it by 1e-6 or more, see ``test_every_gain_position_is_seen``).
LAW_RTOL = 1e-13
N = 40  # random states per check

#: The controllers' model: the paper's mismatch, and shoulder damping so that every D term is seen.
MODEL = dataclasses.replace(Params.paper().scaled(1.3), damping=0.04)


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def model():
    return Delta(MODEL)


def distinct_gains(controller, rng):
    """Named gain blocks with every entry distinct (a swap of any two entries changes the vector)."""
    ranges = {"Kp": (60, 140), "Kd": (20, 60), "Lambda": (12, 28), "Kpd": (5, 15), "Ks": (20, 40),
              "arctan_c": (5, 25), "eta": (0.3, 2.0), "gamma": (10, 30), "rbf_width": (0.5, 3.5),
              "rbf_centre": (-0.05, 0.05), "kappa": (1.2, 3.0)}
    out = {}
    for name, n in GAINS[controller]:
        v = rng.uniform(*ranges[name], n)
        out[name] = v if n > 1 else float(v[0])
    vec = laws.gain_vector(controller, out)
    assert len(np.unique(vec)) == len(vec)
    return out


@pytest.fixture(scope="module")
def states(robot):
    """N random states: theta reachable, rates, reference samples near theta, weights (column-major)."""
    from tests.conftest import random_reachable

    rng = np.random.default_rng(2027)
    theta = random_reachable(robot, rng, N)
    dtheta = rng.normal(0.0, 1.5, theta.shape)
    ref = np.hstack([theta + rng.normal(0.0, 0.05, theta.shape), dtheta + rng.normal(0.0, 0.5, theta.shape),
                     rng.normal(0.0, 10.0, theta.shape)])
    W = rng.normal(0.0, 2.0, (N, 3, 3))  # not symmetric: a transposed W shows
    return theta, dtheta, ref, W


def compiled(robot, controller, X, ref, p_hat, gains):
    """``control_<controller>`` over the rows of X and ref: (u (N, 3), dz (N, k))."""
    f = robot.library[f"control_{controller}"].map(len(X))
    u, dz = f(X.T, ref.T, np.tile(p_hat[:, None], (1, len(X))), np.tile(gains[:, None], (1, len(X))))
    return np.asarray(u).T, np.asarray(dz).T


def full_state(controller, theta, dtheta, W):
    X = np.hstack([theta, dtheta])
    return np.hstack([X, laws.weights_to_state(W)]) if controller == "nnsmc" else X


def reference_law(model, controller, X, ref, g):
    return laws.law(controller, model, X, ref, g)


CASES = [("ctc", {}), ("smc", {"arctan_c": 0.0}), ("smc", {}), ("nnsmc", {})]
IDS = ["ctc", "smc-sgn", "smc-arctan", "nnsmc"]


@pytest.mark.parametrize("controller, fixed", CASES, ids=IDS)
def test_compiled_law_matches_the_paper(robot, model, states, controller, fixed, measured, request):
    theta, dtheta, ref, W = states
    g = dict(distinct_gains(controller, np.random.default_rng(7)), **fixed)
    X = full_state(controller, theta, dtheta, W)
    u, dz = compiled(robot, controller, X, ref, MODEL.as_vector(), laws.gain_vector(controller, g))
    u_ref, dz_ref = reference_law(model, controller, X, ref, g)
    err = rel(u, u_ref)
    measured(f"compiled law vs numpy law (eqs. 3-4, 17, 22-27), u, {request.node.callspec.id} (relative)", err)
    assert err < LAW_RTOL
    assert dz.shape == dz_ref.shape == (N, state_size(controller) - 6)
    if controller == "nnsmc":
        err = rel(dz, dz_ref)
        measured("compiled law vs numpy law, NN-SMC dW/dt (relative)", err)
        assert err < LAW_RTOL


def test_learning_rule_sign_shape_and_layout(robot, states):
    """dW/dt column i is -eta sigma_i s, stored column-major; u carries kappa W sigma, W read column-major."""
    theta, dtheta, ref, W = states
    g = distinct_gains("nnsmc", np.random.default_rng(8))
    X = full_state("nnsmc", theta, dtheta, W)
    u, dz = compiled(robot, "nnsmc", X, ref, MODEL.as_vector(), laws.gain_vector("nnsmc", g))
    s = (dtheta - ref[:, 3:6]) + g["Lambda"] * (theta - ref[:, 0:3])
    sigma = np.exp(-((s - g["rbf_centre"]) ** 2) / g["rbf_width"] ** 2)
    dW = dz.reshape(N, 3, 3, order="C").transpose(0, 2, 1)  # column-major per sample
    for i in range(3):
        np.testing.assert_allclose(dW[:, :, i], -g["eta"] * sigma[:, i:i + 1] * s, rtol=1e-13, atol=0)
    # d/dW of u is kappa sigma^T per row: move one weight, the torque moves by kappa sigma_j on that row only
    for i, j in ((0, 1), (2, 0), (1, 2)):
        W2 = W.copy()
        W2[:, i, j] += 1.0
        u2, _ = compiled(robot, "nnsmc", full_state("nnsmc", theta, dtheta, W2), ref, MODEL.as_vector(),
                         laws.gain_vector("nnsmc", g))
        want = np.zeros_like(u)
        want[:, i] = g["kappa"] * sigma[:, j]
        np.testing.assert_allclose(u2 - u, want, rtol=0, atol=1e-11)


def test_unit_vector_guard(robot, model):
    """``gamma s / max(|s|, 1e-9)``: |s| below the guard is a finite linear gain; s = 0 gives 0."""
    theta = robot.ik([0.1, -0.05, 0.7])
    g = distinct_gains("nnsmc", np.random.default_rng(9))
    ref = np.concatenate([theta, [0.5, -0.25, 0.125], [1.0, 2.0, 3.0]])
    gv = laws.gain_vector("nnsmc", g)
    for delta in (0.0, 2.0 ** -40, 2.0 ** -34, 2.0 ** -20):  # |s| = 0, ~1e-12, ~6e-11 (guarded), ~1e-6
        X = np.concatenate([theta, ref[3:6] + [delta, -delta, 0.5 * delta], np.zeros(9)])
        u, _ = compiled(robot, "nnsmc", X[None], ref[None], MODEL.as_vector(), gv)
        u_ref, _ = reference_law(model, "nnsmc", X[None], ref[None], g)
        assert np.all(np.isfinite(u))
        assert rel(u, u_ref) < LAW_RTOL
    # and the guarded term is visible: at |s| ~ 6e-11 it is gamma s / 1e-9, a few percent of gamma
    X = np.concatenate([theta, ref[3:6] + 2.0 ** -34 * np.array([1.0, -1.0, 0.5]), np.zeros(9)])
    u_g, _ = compiled(robot, "nnsmc", X[None], ref[None], MODEL.as_vector(), gv)
    u_0, _ = compiled(robot, "nnsmc", X[None], ref[None], MODEL.as_vector(),
                      laws.gain_vector("nnsmc", dict(g, gamma=0.0)))
    s = 2.0 ** -34 * np.array([1.0, -1.0, 0.5])
    np.testing.assert_allclose(u_0 - u_g, g["gamma"] * s[None] / 1e-9, rtol=1e-6)


@pytest.mark.parametrize("controller, fixed", CASES, ids=IDS)
def test_every_gain_position_is_seen(robot, model, states, controller, fixed):
    """Sensitivity of the comparison: the compiled law with any two gain entries swapped is told apart."""
    theta, dtheta, ref, W = states
    g = dict(distinct_gains(controller, np.random.default_rng(7)), **fixed)
    X = full_state(controller, theta, dtheta, W)[:5]
    u_ref, dz_ref = reference_law(model, controller, X, ref[:5], g)
    vec = laws.gain_vector(controller, g)
    names = gain_names(controller)
    for i in range(len(vec)):
        for j in range(i + 1, len(vec)):
            if vec[i] == vec[j]:  # the sgn case's arctan_c = 0 is not swapped with anything equal
                continue
            v = vec.copy()
            v[i], v[j] = v[j], v[i]
            u, dz = compiled(robot, controller, X, ref[:5], MODEL.as_vector(), v)
            worst = max(rel(u, u_ref), rel(dz, dz_ref) if dz.size else 0.0)
            assert worst > 1e3 * LAW_RTOL, f"{names[i]} <-> {names[j]} would pass unnoticed"


# -- the controllers' gain vectors --------------------------------------------------------------------


def _ctc(rng):
    return CTC(Kp=rng.uniform(60, 140, 3), Kd=rng.uniform(20, 60, 3))


def _smc(rng, switching):
    return SMC(Lambda=rng.uniform(12, 28, 3), Kpd=rng.uniform(5, 15, 3), Ks=rng.uniform(20, 40, 3),
               switching=switching, arctan_c=rng.uniform(5, 25))


def _nnsmc(rng, form):
    return NNSMC(Lambda=rng.uniform(12, 28, 3), Kpd=rng.uniform(5, 15, 3), eta=rng.uniform(0.3, 2.0),
                 gamma=rng.uniform(10, 30), rbf_width=rng.uniform(0.5, 3.5, 3),
                 rbf_centre=rng.uniform(-0.05, 0.05, 3), form=form)


def named_blocks(ctrl):
    """The blocks a controller's law reads, from its fields and the documented semantics (not gain_blocks)."""
    if type(ctrl) is CTC:  # PD subclasses CTC for its gains; its law is another
        return "ctc", {"Kp": ctrl.Kp, "Kd": ctrl.Kd}
    if isinstance(ctrl, SMC):
        return "smc", {"Lambda": ctrl.Lambda, "Kpd": ctrl.Kpd, "Ks": ctrl.Ks,
                       "arctan_c": ctrl.arctan_c if ctrl.switching == "arctan" else 0.0}
    kappa = 1.0 + ctrl.eta if ctrl.form == "paper" else 1.0
    return "nnsmc", {"Lambda": ctrl.Lambda, "Kpd": ctrl.Kpd, "eta": ctrl.eta, "gamma": ctrl.gamma,
                     "rbf_width": ctrl.rbf_width, "rbf_centre": ctrl.rbf_centre, "kappa": kappa}


CONTROLLERS = [
    pytest.param(_ctc, id="ctc"),
    pytest.param(lambda r: _smc(r, "sgn"), id="smc-sgn"),
    pytest.param(lambda r: _smc(r, "arctan"), id="smc-arctan"),
    pytest.param(lambda r: _nnsmc(r, "paper"), id="nnsmc-paper"),
    pytest.param(lambda r: _nnsmc(r, "textbook"), id="nnsmc-textbook"),
]


@pytest.mark.parametrize("make", CONTROLLERS)
def test_controller_gain_vector_drives_the_paper_law(robot, model, states, make):
    """``ctrl.gains_vector()`` is the contract's layout of the controller's own fields, end to end."""
    ctrl = make(np.random.default_rng(11))
    name, blocks = named_blocks(ctrl)
    np.testing.assert_array_equal(ctrl.gains_vector(), laws.gain_vector(name, blocks))
    theta, dtheta, ref, W = states
    X = full_state(name, theta, dtheta, W)
    u, dz = compiled(robot, name, X, ref, MODEL.as_vector(), ctrl.gains_vector())
    u_ref, dz_ref = reference_law(model, name, X, ref, blocks)
    assert rel(u, u_ref) < LAW_RTOL
    if dz.size:
        assert rel(dz, dz_ref) < LAW_RTOL


def test_kappa_of_the_two_forms():
    assert NNSMC(eta=0.7).kappa == 1.7 and NNSMC(eta=0.7, form="textbook").kappa == 1.0
    assert NNSMC(eta=0.7).gains_vector()[-1] == 1.7 and NNSMC(eta=0.7, form="textbook").gains_vector()[-1] == 1.0


# -- one RK4 step of each closed loop ------------------------------------------------------------------


def _model_of(p, p_hat):
    """The controllers' model inside a step: the robot's shared entries, p_hat's own (contract.MODEL_OWN)."""
    own = {n: p_hat[i] for i, n in enumerate(PARAM_NAMES) if n in MODEL_OWN}
    return dataclasses.replace(Params.from_vector(p), **own)


def reference_step(plant, model, controller, X, ref, d, g, h):
    """One classical RK4 step of the closed loop, the law at each stage, the plant under u + d."""
    cols = [0, 1, 1, 2]  # the stages t, t + h/2 (twice), t + h: columns of contract.STAGES
    assert list(STAGES) == [0.0, 0.5, 1.0]

    def f(Y, k):
        u, dz = laws.law(controller, model, Y[None], ref[:, cols[k]][None], g)
        dd = plant.forward_dynamics(Y[0:3], Y[3:6], u[0] + d[:, cols[k]])
        return np.concatenate([Y[3:6], dd, dz[0]]), u[0]

    k1, u0 = f(X, 0)
    k2, _ = f(X + h / 2 * k1, 1)
    k3, _ = f(X + h / 2 * k2, 2)
    k4, _ = f(X + h * k3, 3)
    return X + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), u0


@pytest.mark.parametrize("controller, fixed", CASES, ids=IDS)
def test_one_step_of_the_closed_loop(robot, states, controller, fixed, measured, request):
    """``step_<c>`` = RK4 of [dtheta, forward_dynamics(u + d), dz] with u the numpy law: X_next and u.

    A large step (h = 5 ms) makes every term of the increment visible; the reference and the
    disturbance differ at each stage time; the controllers' model is given other lengths in
    ``p_hat``, which the step must ignore (shared from ``p``).
    """
    theta, dtheta, ref, W = states
    rng = np.random.default_rng(12)
    g = dict(distinct_gains(controller, rng), **fixed)
    p = Params(damping=0.03).as_vector()
    p_hat = dataclasses.replace(MODEL, damping=0.05, L1=0.31, L2=0.79, R=0.27, r=0.041, g=9.7).as_vector()
    plant, model = Delta(Params.from_vector(p)), Delta(_model_of(p, p_hat))
    h = 5e-3
    worst_x = worst_u = 0.0
    for k in range(8):
        X = full_state(controller, theta[k:k + 1], dtheta[k:k + 1], W[k:k + 1])[0]
        R = np.column_stack([ref[k] + rng.normal(0.0, 0.02, 9) * [1, 1, 1, 10, 10, 10, 100, 100, 100]
                             for _ in STAGES])
        d = rng.normal(0.0, 2.0, (3, 3))
        Xn, u = (np.asarray(a).ravel() for a in robot.library[f"step_{controller}"](
            X, R, d, p, p_hat, laws.gain_vector(controller, g), h, np.inf))
        Xn_ref, u_ref = reference_step(plant, model, controller, X, R, d, g, h)
        worst_x = max(worst_x, rel(Xn - X, Xn_ref - X))
        worst_u = max(worst_u, rel(u, u_ref))
    label = request.node.callspec.id
    measured(f"step_* vs numpy RK4 of the numpy law, increment of X, {label} (relative)", worst_x)
    measured(f"step_* vs numpy law, torque at the step's start, {label} (relative)", worst_u)
    assert worst_x < LAW_RTOL and worst_u < LAW_RTOL


def test_plant_step_is_rk4_under_the_held_torque(robot, states, measured):
    theta, dtheta, _, _ = states
    rng = np.random.default_rng(13)
    p, h = Params(damping=0.02), 5e-3
    plant = Delta(p)
    worst = 0.0
    for k in range(8):
        x = np.concatenate([theta[k], dtheta[k]])
        u, d = rng.normal(0.0, 3.0, 3), rng.normal(0.0, 2.0, (3, 3))

        def f(y, c, u=u, d=d):
            return np.concatenate([y[3:6], plant.forward_dynamics(y[0:3], y[3:6], u + d[:, c])])

        k1 = f(x, 0)
        k2 = f(x + h / 2 * k1, 1)
        k3 = f(x + h / 2 * k2, 1)
        k4 = f(x + h * k3, 2)
        want = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        got = np.asarray(robot.library["plant_step"](x, u, d, p.as_vector(), h, np.inf)).ravel()
        worst = max(worst, rel(got - x, want - x))
    measured("plant_step vs numpy RK4 under a held torque, increment (relative)", worst)
    assert worst < LAW_RTOL
