"""The adaptive CTC in the command line's comparisons and sweeps, and across a payload that appears mid-run."""

import dataclasses
import json

import numpy as np

from deltactl import Delta, Params
from deltactl.cli import main
from deltactl.contract import base_matrix
from deltactl.control.controllers import ACTC
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.runner import run_horizon

#: bench/adaptive.py's tuned gains.
TUNED = ACTC(Lambda=20.0, KD=10.0, Gamma=10 * np.asarray(ACTC().Gamma))


def test_compare_runs_the_adaptive_controller_with_the_paper_three(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--controllers", "ctc,smc,nnsmc,actc", "--duration", "0.3", "--out", str(out)]) == 0
    table = json.loads((out / "comparison.json").read_text())
    assert list(table) == ["ctc", "smc", "nnsmc", "actc"]
    assert table["actc"]["rms_joint_error_rad"] < table["ctc"]["rms_joint_error_rad"] / 5
    assert (out / "actc" / "figure.png").is_file() and "actc" in capsys.readouterr().out


def test_sweep_runs_the_adaptive_controller(tmp_path, capsys):
    out = tmp_path / "sw"
    code = main(["sweep", "--controllers", "ctc,smc,nnsmc,actc", "--samples", "2", "--duration", "0.05",
                 "--scheduler", "serial", "--no-progress", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    summary = json.loads((out / "sweep.json").read_text())
    assert "actc" in json.dumps(summary) and "Adaptive" in capsys.readouterr().out


def _step(ctrl, disturbance=True, step=0.2, end=0.4):
    p = Params.paper()
    a = run_horizon(Horizon(Delta(p), duration=step), ctrl, p.scaled(1.3), disturbance=disturbance)
    b = run_horizon(Horizon(Delta(dataclasses.replace(p, payload=0.5)), duration=end - step, t0=step), ctrl,
                 p.scaled(1.3), disturbance=disturbance, initial=a.final_state)
    return a, b


def test_chained_runs_are_one_run_and_the_estimate_follows_the_payload():
    a, b = _step(TUNED, disturbance=False)
    assert b.t[0] == 0.2 and a.complete and b.complete
    # the same 0.4 s as four chained 0.1 s runs: the same loop, to rounding
    p, X = Params.paper(), None
    for k in range(4):
        robot = Delta(p if k < 2 else dataclasses.replace(p, payload=0.5))
        X = run_horizon(Horizon(robot, duration=0.1, t0=0.1 * k), TUNED, p.scaled(1.3), disturbance=False,
                     initial=X).final_state
    np.testing.assert_allclose(X, b.final_state, rtol=0, atol=1e-12)
    B = base_matrix(p.L1, p.L2)
    before, after = ((B @ s[6:])[1] for s in (a.final_state, b.final_state))
    assert after > before + 0.05  # platform_mass = mP + 3 m2 / 2 grows towards the new 1.385 kg


def test_tuned_adaptive_controller_beats_ctc_before_and_after_the_payload():
    ctc, actc = _step("ctc", step=1.0, end=2.0), _step(TUNED, step=1.0, end=2.0)
    for c, d in zip(ctc, actc):
        assert d.metrics["rms_joint_error_rad"] < c.metrics["rms_joint_error_rad"] / 10
        assert d.metrics["max_abs_torque_Nm"] < 1.5 * c.metrics["max_abs_torque_Nm"]


def test_estimates_do_not_wind_up_while_the_drive_saturates():
    """The paper's circle with a 4 N m limit (the task needs 4.9 N m): saturated 55-70 % of the time.
    Adapting through saturation drives the estimates to 3-12x their start; holding them while a
    commanded torque exceeds the limit (the default adapt_limit) lets them move only towards the
    robot (start: the model, 1.3x the robot's masses and inertias)."""
    import math

    from deltactl.contract import regressor_values, state_slices

    p = dataclasses.replace(Params.paper(), torque_limit=4.0)
    pi0, truth = regressor_values(p.scaled(1.3))[:5], regressor_values(p)[:5]
    masses_and_inertias = slice(state_slices("actc")["pi_hat"].start, state_slices("actc")["pi_hat"].start + 5)
    final = {}
    for name, ctrl in (("wound", ACTC(adapt_limit=math.inf)), ("held", ACTC())):
        r = run_horizon(Horizon(Delta(p), duration=2.0), ctrl, p.scaled(1.3))
        assert r.complete and r.metrics["saturated_fraction"] > 0.5
        final[name] = r.final_state[masses_and_inertias] / pi0
    assert final["wound"].max() > 10  # measured 12.1 (m2)
    assert np.all(final["held"] > 0.45) and np.all(final["held"] < 1.0)  # measured 0.50-0.96; the robot is 0.77
    assert abs(np.median(final["held"]) - truth[0] / pi0[0]) < 0.15
