"""The paper's study and what the README concludes from it: orderings, the switching x mode table, and
what NN-SMC's network contributes (the ablation).  Figures measured here are printed in the
"measured figures" section; ``make tables`` prints the README's tables."""

import dataclasses

import numpy as np
import pytest

from deltactl import simulate
from deltactl.control.controllers import NNSMC
from deltactl.simulation.trajectories import PaperCircle


@pytest.fixture(scope="module")
def study(robot):
    """The paper's study with its defaults (30 % mismatch, disturbance, continuous, sgn)."""
    return {c: simulate(c, robot=robot) for c in ("ctc", "smc", "nnsmc")}


def test_paper_ordering_of_rms_joint_error(study, measured):
    rms = {c: r.metrics["rms_joint_error_rad"] for c, r in study.items()}
    measured("study: CTC / SMC RMS joint error", rms["ctc"] / rms["smc"])
    measured("study: SMC / NN-SMC RMS joint error", rms["smc"] / rms["nnsmc"])
    # CTC > SMC > NN-SMC (measured 6.6e-2, 3.0e-4, 1.07e-4: ratios 220 and 2.8)
    assert rms["ctc"] > 100 * rms["smc"]
    assert rms["smc"] > 2 * rms["nnsmc"]


def test_ctc_torque_is_smoothest(study):
    tv = {c: r.metrics["torque_total_variation_Nm"] for c, r in study.items()}
    assert tv["ctc"] < tv["nnsmc"] / 100 and tv["ctc"] < tv["smc"] / 100  # measured 84 vs 2.6e4, 5.5e4


def test_nnsmc_peak_torque_below_smc(study):
    assert study["nnsmc"].metrics["max_abs_torque_Nm"] < 0.8 * study["smc"].metrics["max_abs_torque_Nm"]


def test_runs_start_on_the_trajectory_and_report_every_sample(study):
    for r in study.values():
        assert r.complete and len(r.t) == 2001
        np.testing.assert_allclose(r.theta[0], r.theta_d[0], atol=1e-15)
        np.testing.assert_allclose(r.x_d[0], [0.0, 0.0, 0.7], atol=1e-15)
        np.testing.assert_allclose(r.t[-1], 2.0)


def test_ctc_with_the_exact_model_tracks_to_rounding(robot, measured):
    r = simulate("ctc", mismatch=1.0, disturbance=False, robot=robot)
    err = r.metrics["max_joint_error_rad"]
    measured("CTC, exact model, no disturbance, max joint error over 2 s", err, "rad")
    assert err < 3e-13  # measured 3e-14


def test_user_trajectory_callable(robot, measured):
    circle = PaperCircle(radius=0.1, frequency=0.5)
    r = simulate("ctc", robot=robot, duration=0.2, trajectory=lambda t: circle(t), mismatch=1.0,
                 disturbance=False)
    np.testing.assert_allclose(r.x_d, circle(r.t)[0], atol=1e-15)
    err = r.metrics["max_platform_error_m"]
    measured("CTC, exact model, a user's trajectory callable, max platform error over 0.2 s", err, "m")
    assert err < 1e-13


def test_the_paper_circle_stays_clear_of_singularities(robot, measured):
    """The README: the paper's circle keeps both singularity measures above 0.25 (refusal below 0.05)."""
    t = np.linspace(0.0, 1.0, 2001)
    theta = robot.ik(PaperCircle()(t)[0])
    s = robot.singularity_measures(theta)
    low = float(s.min())
    measured("paper's circle: smallest singularity measure (either) along it", low)
    assert 0.25 < low < 0.4


# -- the two forms of NN-SMC -----------------------------------------------------------------------


class _Kappa(NNSMC):
    """NN-SMC with the weight term's factor forced (``kappa_value``), everything else as given."""

    kappa_value = 1.0

    @property
    def kappa(self):
        return self.kappa_value


def _with_kappa(value, **kw):
    cls = type("K", (_Kappa,), {"kappa_value": value})
    return dataclasses.replace(cls(), **kw)


def test_nnsmc_forms_differ_only_in_the_weight_gain(robot):
    """textbook = paper with kappa = 1, bit for bit; kappa multiplies the network's output W sigma only."""
    assert NNSMC().kappa == 2.0 and NNSMC(form="textbook").kappa == 1.0 and NNSMC(eta=0.5).kappa == 1.5
    kw = dict(robot=robot, duration=0.3)
    paper, textbook = simulate(NNSMC(), **kw), simulate(NNSMC(form="textbook"), **kw)
    np.testing.assert_array_equal(textbook.theta, simulate(_with_kappa(1.0), **kw).theta)
    np.testing.assert_array_equal(paper.theta, simulate(_with_kappa(2.0), **kw).theta)
    assert not np.array_equal(paper.theta, textbook.theta)  # the weight term acts (same code, other kappa)
    # kappa = 0 removes the network's output entirely: the same run as no learning (W stays 0)
    np.testing.assert_array_equal(simulate(_with_kappa(0.0), **kw).theta,
                                  simulate(_with_kappa(0.0, eta=0.0), **kw).theta)
    np.testing.assert_array_equal(simulate(_with_kappa(0.0), **kw).u, simulate(NNSMC(eta=0.0), **kw).u)


# -- what produces NN-SMC's result: the ablation ---------------------------------------------------------

ABLATION = {"paper": {}, "network off": {"eta": 0.0}, "gamma off": {"gamma": 0.0},
            "both off": {"eta": 0.0, "gamma": 0.0}}


@pytest.fixture(scope="module")
def ablation(robot):
    return {k: simulate("nnsmc", robot=robot, gains=g).metrics["rms_joint_error_rad"] for k, g in ABLATION.items()}


def test_the_network_contributes_little_at_the_papers_settings(ablation, measured):
    """With eta = 0 (W stays 0: no network) NN-SMC tracks as well as with learning.

    Measured: RMS 1.078e-4 rad with eta = 1, 1.061e-4 with eta = 0 (-1.6 %); the chattering
    loop's own spread is ~2-4 % (eta = 1e-9 gives 1.071e-4; other builds of the model, equal
    to 1e-16, gave 1.05e-4 to 1.09e-4), hence the 5 % margin.
    """
    r = ablation["network off"] / ablation["paper"] - 1
    measured("ablation: NN-SMC RMS error with the network off / with it, minus 1", abs(r))
    assert abs(r) < 0.05


def test_the_unit_vector_term_produces_the_result(ablation, measured):
    """gamma s/|s| off: 32x worse (3.40e-3 rad); both off: 38x (4.12e-3, SMC's model part alone)."""
    measured("ablation: NN-SMC RMS error, gamma off / paper", ablation["gamma off"] / ablation["paper"])
    assert ablation["gamma off"] > 10 * ablation["paper"]
    assert ablation["both off"] > 10 * ablation["paper"]
    # without gamma, the network does help: 17 % less error than with nothing (measured ratio 1.21)
    ratio = ablation["both off"] / ablation["gamma off"]
    measured("ablation: NN-SMC RMS error, both off / gamma off", ratio)
    assert 1.1 < ratio < 1.4


# -- the README's switching x mode table ----------------------------------------------------------------


@pytest.fixture(scope="module")
def switching_table(robot):
    """The README's second table: switching function x controller mode, SMC and NN-SMC."""
    out = {}
    for mode in ("continuous", "sampled"):
        out["smc-sgn", mode] = simulate("smc", robot=robot, mode=mode).metrics
        out["smc-arctan", mode] = simulate("smc", robot=robot, mode=mode, gains={"switching": "arctan"}).metrics
        out["nnsmc", mode] = simulate("nnsmc", robot=robot, mode=mode).metrics
    return out


def test_nnsmc_torques_beat_sgn_smc_in_both_modes(switching_table):
    for mode in ("continuous", "sampled"):
        nn, smc = switching_table["nnsmc", mode], switching_table["smc-sgn", mode]
        assert nn["max_abs_torque_Nm"] < smc["max_abs_torque_Nm"]
        assert nn["torque_total_variation_Nm"] < smc["torque_total_variation_Nm"] / 1.5


def test_continuous_arctan_smc_beats_nnsmc_torques_at_similar_error(switching_table):
    arc, nn = switching_table["smc-arctan", "continuous"], switching_table["nnsmc", "continuous"]
    assert arc["torque_total_variation_Nm"] < nn["torque_total_variation_Nm"] / 100
    assert arc["max_abs_torque_Nm"] < nn["max_abs_torque_Nm"] / 2
    assert arc["rms_joint_error_rad"] < 1.5 * nn["rms_joint_error_rad"]


def test_sampling_at_1khz_costs_every_controller_accuracy(switching_table):
    for c in ("smc-sgn", "smc-arctan", "nnsmc"):
        assert switching_table[c, "sampled"]["rms_joint_error_rad"] > 5 * switching_table[c, "continuous"][
            "rms_joint_error_rad"]
    # the arctan gain that is smooth in continuous time chatters under a 1 ms hold
    assert switching_table["smc-arctan", "sampled"]["torque_total_variation_Nm"] > 1000 * switching_table[
        "smc-arctan", "continuous"]["torque_total_variation_Nm"]
