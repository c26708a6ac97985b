"""Derivatives through the compiled model: found by ``casadi.external``, exact to second order.

The compiled functions (``deltactl.model_function``) are differentiated by CasADi through
the generated derivative code (``adj1_NAME``, ``fwd1_adj1_NAME``); the reference is the
same derivative of the symbolic SX functions rebuilt from ``derive.registry``.
"""

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import deltactl
from deltactl import Params
from deltactl.contract import PARAM_NAMES, gain_slices
from derive.derivatives import KINDS, ORDER
from derive.registry import (
    CLOSED_LOOP_FUNCTIONS,
    DIFFERENTIABLE,
    MODEL_FUNCTIONS,
    build,
    build_derivatives,
)

ROOT = Path(__file__).resolve().parents[2]
N_STATES = 40


@pytest.fixture(scope="module")
def symbolic():
    """The differentiable functions rebuilt symbolically from the registry."""
    entries = MODEL_FUNCTIONS + tuple(e for e in CLOSED_LOOP_FUNCTIONS if e.name in DIFFERENTIABLE)
    funcs = build(entries)
    return {name: funcs[name] for name in DIFFERENTIABLE}


def _inputs(robot, reachable, rng, f, n):
    """Random inputs of ``f`` (by name) at ``n`` reachable states, one column block per state."""
    theta = reachable(robot, rng, n)
    p = np.tile(Params.paper().as_vector()[:, None], (1, n))
    inertial = [i for i, name in enumerate(PARAM_NAMES) if name in ("m1", "m2", "mP", "I1", "I2")]
    p[inertial] *= rng.uniform(0.8, 1.2, (len(inertial), n))
    p[PARAM_NAMES.index("damping")] = rng.uniform(0.0, 0.5, n)
    out = []
    for i in range(f.n_in()):
        name, (rows, cols) = f.name_in(i), f.size_in(i)
        if name == "theta":
            a = theta.T
        elif name in ("state", "X"):
            a = np.vstack([theta.T, rng.normal(0, 1, (3, n)), rng.normal(0, 0.5, (rows - 6, n))])
        elif name == "x":
            a = robot.fk(theta).T
        elif name in ("p", "p_hat"):
            a = p
        elif name == "h":
            a = np.full((1, n), 1e-3)
        elif name == "ref":
            a = np.vstack([reachable(robot, rng, n).T, rng.normal(0, 1, (3, n)), rng.normal(0, 5, (3, n))])
        elif name == "gains":
            a = rng.uniform(0.5, 30.0, (rows, n))
            sl = gain_slices(f.name().removeprefix("control_"))
            if "arctan_c" in sl:
                a[sl["arctan_c"]] = rng.uniform(1.0, 20.0, n)  # smooth switching
            if "kappa" in sl:
                a[sl["kappa"]] = rng.uniform(0.5, 2.0, n)
        else:  # dtheta, ddtheta, u, d
            a = rng.normal(0.0, {"dtheta": 1.0}.get(name, 3.0), (rows, cols * n))
        out.append(a)
    return out


def _derivatives(f):
    """``F(inputs..., w) -> (J, H)``: Jacobian of all outputs and Hessian of ``w . outputs``, w.r.t. all inputs."""
    syms = [ca.MX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f.call(syms)
    y = ca.vertcat(*[ca.vec(o) for o in outs])
    v = ca.vertcat(*[ca.vec(s) for s in syms])
    w = ca.MX.sym("w", y.numel())
    H, _ = ca.hessian(ca.dot(w, y), v)
    return ca.Function(f"d_{f.name()}", [*syms, w], [ca.densify(ca.jacobian(y, v)), ca.densify(H)])


def _relative(got, want, n):
    """Largest error per state relative to that state's largest entry (blocks side by side)."""
    got, want = (np.asarray(a).reshape(a.shape[0], n, -1) for a in (got, want))
    scale = np.max(np.abs(want), axis=(0, 2))
    return float(np.max(np.max(np.abs(got - want), axis=(0, 2)) / np.where(scale > 0, scale, 1.0)))


@pytest.mark.parametrize("name", DIFFERENTIABLE)
def test_first_and_second_derivatives_equal_the_symbolic_graph(name, robot, reachable, symbolic, measured):
    rng = np.random.default_rng(DIFFERENTIABLE.index(name))
    compiled, sx = deltactl.model_function(name), symbolic[name]
    args = _inputs(robot, reachable, rng, sx, N_STATES)
    n_out = sum(sx.numel_out(i) for i in range(sx.n_out()))
    args.append(rng.normal(0.0, 1.0, (n_out, N_STATES)))
    Jc, Hc = _derivatives(compiled).map(N_STATES)(*args)
    Js, Hs = _derivatives(sx).map(N_STATES)(*args)
    assert np.all(np.isfinite(np.asarray(Js))) and np.all(np.isfinite(np.asarray(Hs)))
    assert np.max(np.abs(np.asarray(Hs))) > 0, f"{name}: the test Hessian is zero"
    ej, eh = _relative(Jc, Js, N_STATES), _relative(Hc, Hs, N_STATES)
    measured("derivatives: Jacobian, compiled vs symbolic (relative)", ej)
    measured("derivatives: Hessian of w.y, compiled vs symbolic (relative)", eh)
    assert ej <= 1e-12 and eh <= 1e-12, (name, ej, eh)


def test_derivative_code_is_what_casadi_uses(robot):
    """Jacobians go through adj1_NAME, Hessians through fwd1_adj1_NAME: no finite differences, no fallbacks."""
    fd = deltactl.model_function("forward_dynamics")
    th, dth, u = ca.MX.sym("th", 3), ca.MX.sym("dth", 3), ca.MX.sym("u", 3)
    v, p = ca.vertcat(th, dth, u), robot.params.as_vector()
    y = fd(th, dth, u, p)
    used = {}
    for label, expr in {
        "jacobian": ca.jacobian(y, v),
        "jtimes": ca.jtimes(y, v, ca.DM(np.arange(9.0))),
        "hessian": ca.hessian(ca.dot(ca.DM([1.0, 2.0, 3.0]), y), v)[0],
        "jacobian of jacobian": ca.jacobian(ca.vec(ca.jacobian(y, v)), v),
    }.items():
        used[label] = {f.name() for f in ca.Function("g", [th, dth, u], [expr]).find_functions()}
    assert used["jacobian"] == {"adj1_forward_dynamics"}
    assert "adj1_forward_dynamics" in used["jtimes"]
    assert used["hessian"] == used["jacobian of jacobian"] == {"fwd1_adj1_forward_dynamics"}
    with pytest.raises(RuntimeError, match="Derivatives cannot be calculated for fwd1_adj1_forward_dynamics"):
        ca.jacobian(ca.vec(ca.hessian(ca.dot(ca.DM([1.0, 2.0, 3.0]), y), v)[0]), v)  # third order


def test_forward_dynamics_jacobian_against_central_differences(robot, reachable, measured):
    rng = np.random.default_rng(11)
    n = N_STATES
    theta = reachable(robot, rng, n)
    dtheta, u = rng.normal(0, 1, (n, 3)), rng.normal(0, 3, (n, 3))
    p = robot.params.as_vector()
    fd = deltactl.model_function("forward_dynamics")
    syms = [ca.MX.sym(s, 3) for s in ("th", "dth", "u")]
    jac = ca.Function("J", syms, [ca.jacobian(fd(*syms, p), ca.vertcat(*syms))]).map(n)
    J = np.asarray(jac(theta.T, dtheta.T, u.T)).reshape(3, n, 9).transpose(1, 0, 2)
    x0, step = np.hstack([theta, dtheta, u]), 1e-5
    fd_num = np.empty_like(J)
    for k in range(9):
        e = np.zeros(9)
        e[k] = step
        hi, lo = x0 + e, x0 - e
        fd_num[:, :, k] = (robot.forward_dynamics(hi[:, :3], hi[:, 3:6], hi[:, 6:])
                           - robot.forward_dynamics(lo[:, :3], lo[:, 3:6], lo[:, 6:])) / (2 * step)
    err = float(np.max(np.max(np.abs(fd_num - J), axis=(1, 2)) / np.max(np.abs(J), axis=(1, 2))))
    measured("forward_dynamics Jacobian vs central differences (step 1e-5, relative)", err)
    assert err < 3e-9  # 2.9e-10 measured; truncation ~ step^2 (1.1e-7 at 1e-4), rounding ~ 1/step below 3e-6


def test_manifest_records_the_registry_derivatives(robot, symbolic):
    manifest = robot.library.manifest
    rebuilt = build_derivatives(symbolic)
    assert list(manifest["derivatives"]) == list(rebuilt) == [f"{k}_{n}" for n in DIFFERENTIABLE for k in KINDS]
    assert robot.library.differentiable == DIFFERENTIABLE
    header = (ROOT / "generated" / "deltactl_model.h").read_text()
    for dname, (name, kind, d) in rebuilt.items():
        entry = manifest["derivatives"][dname]
        assert (entry["of"], entry["kind"], entry["order"]) == (name, kind, ORDER[kind])
        assert entry["n_instructions"] == d.n_instructions() == robot.library.n_instructions(dname)
        assert [s["name"] for s in entry["inputs"]] == d.name_in()
        ins = [np.reshape(v, d.size_in(i), order="F") for i, v in enumerate(entry["check"]["inputs"])]
        res = d(*ins)
        for r, want in zip(res if isinstance(res, (tuple, list)) else [res], entry["check"]["outputs"]):
            got, want = np.asarray(r, float).ravel(order="F"), np.asarray(want)
            assert np.max(np.abs(got - want), initial=0) <= 1e-12 * max(np.max(np.abs(want), initial=0), 1.0)
        assert re.search(rf"^int {dname}\(const casadi_real\*\* arg", header, re.M), dname


def test_model_function_refuses_functions_without_derivative_code():
    assert deltactl.model_function("forward_dynamics").name() == "forward_dynamics"
    f = deltactl.model_function("plant_step")
    assert [f.name_in(i) for i in range(f.n_in())][-3:] == ["p", "h", "u_limit"]  # the manifest signature
    with pytest.raises(deltactl.InvalidInput, match=r"step_ctc has no derivative code .*library\['step_ctc'\]"):
        deltactl.model_function("step_ctc")
    with pytest.raises(deltactl.InvalidInput, match=r"no compiled function 'nope'; differentiable: fk, ik"):
        deltactl.model_function("nope")
