"""The derive-stage proofs can fail: each catches a deliberately broken model."""

import casadi as ca
import pytest

from derive.checks import run_checks
from derive.model import build_functions


@pytest.fixture(scope="module")
def funcs():
    return build_functions()


def _wrap(f, transform):
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f.call(ins)
    return ca.Function(f.name(), ins, [transform(outs[0]), *outs[1:]], f.name_in(), f.name_out())


def test_the_true_model_passes(funcs):
    report, failures = run_checks(funcs, n=100, seed=1)
    assert failures == []
    assert report["multiplier_form_rel_error"] < 1e-12


@pytest.mark.parametrize("name, transform, word", [
    ("forward_dynamics", lambda y: y * (1 + 1e-7), "multiplier form"),
    ("coriolis", lambda C: C * (1 + 1e-6), "skew-symmetric"),  # (C^T alone stays skew: Mdot = C + C^T)
    ("mass_matrix", lambda M: M - 1.0 * ca.DM.eye(3), "SPD"),
    ("full_coordinates", lambda q: q + 1e-9, "loop closure"),
])
def test_a_broken_model_fails_loudly(funcs, name, transform, word):
    broken = dict(funcs)
    broken[name] = _wrap(funcs[name], transform)
    _, failures = run_checks(broken, n=100, seed=1)
    assert any(word in f for f in failures), failures


def test_derive_exits_nonzero_and_writes_nothing_on_failure(tmp_path, monkeypatch):
    import derive.__main__ as main

    def failing(funcs, n, seed=0):
        return {"n_states": n}, ["M_theta not SPD: forced for the test"]

    monkeypatch.setattr(main, "run_checks", failing)
    assert main.main([str(tmp_path / "out"), "--states", "10"]) == 1
    assert not (tmp_path / "out").exists()
