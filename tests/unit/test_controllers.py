"""Controllers as values: the paper's default gains, validation naming the gain, overrides, the stiffness refusal.

(Whether the compiled laws use the gains right is ``tests/validation/test_laws.py``.)
"""

import json
import math

import numpy as np
import pytest

from deltactl.contract import GAINS, gain_names
from deltactl.control.controllers import CTC, MAX_H_LAMBDA, NNSMC, SMC, make_controller


def test_defaults_are_the_papers_gains():
    """docs/conventions.md: CTC Kp = 100, Kd = 50; SMC Lambda = 20, Kpd = 10, Ks = 30, sgn;
    NN-SMC Kpd = 10, Lambda = 20, eta = 1, gamma = 20, widths (1, 2, 3), centres (0.01, 0.02, 0.03)."""
    np.testing.assert_array_equal(CTC().gains_vector(), [100, 100, 100, 50, 50, 50])
    np.testing.assert_array_equal(SMC().gains_vector(), [20, 20, 20, 10, 10, 10, 30, 30, 30, 0])
    np.testing.assert_array_equal(NNSMC().gains_vector(),
                                  [20, 20, 20, 10, 10, 10, 1, 20, 1, 2, 3, 0.01, 0.02, 0.03, 2])
    for c in (CTC(), SMC(), NNSMC()):
        assert len(c.gains_vector()) == len(gain_names(c.name)) == sum(n for _, n in GAINS[c.name])


def test_arctan_switching_puts_c_in_the_vector():
    assert SMC(switching="arctan").gains_vector()[-1] == 20.0
    assert SMC(switching="arctan", arctan_c=7.5).gains_vector()[-1] == 7.5
    assert SMC(arctan_c=7.5).gains_vector()[-1] == 0.0  # sgn: c is not used


def test_three_valued_gains_keep_their_order():
    c = SMC(Lambda=[1, 2, 3], Kpd=(4, 5, 6), Ks=np.array([7.0, 8.0, 9.0]))
    np.testing.assert_array_equal(c.gains_vector(), [1, 2, 3, 4, 5, 6, 7, 8, 9, 0])


@pytest.mark.parametrize("make, word", [
    (lambda: CTC(Kp=-1), "Kp"), (lambda: CTC(Kd=0), "Kd"), (lambda: CTC(Kp=[1, 2]), "Kp"),
    (lambda: CTC(Kp=math.nan), "Kp"), (lambda: SMC(Ks=[1, -2, 3]), "Ks"), (lambda: SMC(switching="tanh"), "switching"),
    (lambda: SMC(arctan_c=0), "arctan_c"), (lambda: NNSMC(eta=-0.1), "eta"), (lambda: NNSMC(gamma=math.inf), "gamma"),
    (lambda: NNSMC(rbf_width=0), "rbf_width"), (lambda: NNSMC(form="book"), "form"),
])
def test_invalid_gains_name_the_gain(make, word):
    with pytest.raises(ValueError, match=word):
        make()


def test_eta_and_gamma_accept_zero():
    c = NNSMC(eta=0.0, gamma=0.0)
    assert c.eta == 0.0 and c.gamma == 0.0 and c.kappa == 1.0


def test_make_controller_overrides_and_refusals():
    c = make_controller("nnsmc", {"eta": 0.5, "gamma": None})
    assert c.eta == 0.5 and c.gamma == 20.0
    base = SMC(Ks=25.0)
    d = make_controller(base, {"switching": "arctan"})
    assert d.switching == "arctan" and d.Ks.tolist() == [25.0] * 3 and base.switching == "sgn"
    with pytest.raises(ValueError, match="no option Kp"):
        make_controller("smc", {"Kp": 1.0})
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        make_controller("pid")
    with pytest.raises(TypeError):
        make_controller(3)


def test_describe_is_json_ready():
    for c in (CTC(), SMC(switching="arctan"), NNSMC(form="textbook")):
        back = json.loads(json.dumps(c.describe()))
        assert make_controller(c.name, back).gains_vector().tolist() == c.gains_vector().tolist()


def test_stiffness_refusal_names_a_usable_c():
    m, h = 0.0311, 1e-4  # the smallest eigenvalue of M_theta along the paper's circle
    with pytest.raises(ValueError, match=r"too stiff.*use c <= ([0-9.]+)") as exc:
        SMC(switching="arctan", arctan_c=100.0).check_stiffness(h, lambda: m)
    c_max = float(str(exc.value).split("use c <= ")[1].split()[0])
    assert c_max * h * 30 * (2 / math.pi) / m == pytest.approx(MAX_H_LAMBDA, rel=1e-2)
    SMC(switching="arctan", arctan_c=0.99 * c_max).check_stiffness(h, lambda: m)  # accepted
    SMC(arctan_c=1e6).check_stiffness(h, lambda: pytest.fail("sgn needs no eigenvalue"))
