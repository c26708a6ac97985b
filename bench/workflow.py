"""``make workflow``: from a robot's logs to a pick and place, each step a ``deltactl`` command
(docs/workflow.md).

1. A "true" robot file (``true.toml``): the industrial preset with masses and inertias 15-25 %
   heavier, friction 25 % higher and a 0.5 kg gripper, with the preset's real sensing.
2. ``excite`` on the nominal robot (``--robot industrial``).
3. A log from the true robot: ``simulate`` along the excitation, CTC on the nominal model, real
   sensing; its ``trajectory.csv`` (t, theta, u, ...) is the log.
4. ``identify`` the log with the nominal geometry and drive -> ``ident/robot.toml``.
5. ``plan`` the standard cycle on the identified model (``--model ident/robot.toml``, the default
   torque margin); and, for the rate, the true robot's minimum-time cycle (``--torque-margin 0``).
6. ``simulate`` CTC on the true robot with real sensing along the plan, its controllers' model the
   identified one, with the sampled loop's tracking options (feed-forward, prediction over the
   delay, velocity observer) each alone and all together; beside it the nominal model, adaptive
   CTC, and the paper's controllers (SMC, NN-SMC) without them.
7. ``report`` of the CTC run with every option.

Everything goes to ``workflow/`` under the repository (``--out DIR`` elsewhere); the summary is
printed and written to ``workflow/summary.md``.
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl.cli import main as deltactl  # noqa: E402
from deltactl.fileio import atomic_write  # noqa: E402
from deltactl.model.params import Params  # noqa: E402

#: The true robot: the nominal's masses, inertias and friction times these, and a 0.5 kg gripper.
TRUE_FACTORS = {
    "m1": 1.2,
    "m2": 1.15,
    "mP": 1.25,
    "I1": 1.2,
    "I2": 1.2,
    "damping": 1.25,
    "coulomb_friction": 1.25,
}
TRUE_PAYLOAD = 0.5

#: The tracking options of each row of the ablation (docs/workflow.md).
ABLATION = {
    "none": (),
    "+feed-forward": ("--feedforward", "model"),
    "+prediction": ("--prediction", "model"),
    "+observer": ("--velocity-estimate", "observer"),
    "all": ("--feedforward", "model", "--prediction", "model", "--velocity-estimate", "observer"),
}

#: The tracking runs: controller, the controllers' model, the tracking options.
TRACKING_RUNS = (
    *[("ctc", "identified", None, parts) for parts in ABLATION],
    ("ctc", "nominal", "industrial", "all"),
    ("actc", "identified", None, "all"),
    ("actc", "identified", None, "none"),
    ("smc", "identified", None, "none"),
    ("nnsmc", "identified", None, "none"),
)


def run(*args):
    """One ``deltactl`` command in-process; stop on failure."""
    args = [str(a) for a in args]
    print("$ deltactl " + " ".join(args), flush=True)
    t0 = time.perf_counter()
    code = deltactl(args)
    if code != 0:
        raise SystemExit(f"deltactl {args[0]} failed (exit code {code})")
    return time.perf_counter() - t0


def true_robot(path):
    """Write the true robot's file: the nominal robot file with the changed values."""
    nominal = Params.industrial()
    lines = ['preset = "industrial"  # the nominal robot, its real sensing, task and gains']
    lines += [
        f"{n} = {getattr(nominal, n) * f!r}  # nominal x {f:g}" for n, f in TRUE_FACTORS.items()
    ]
    lines += [f"payload = {TRUE_PAYLOAD!r}  # a gripper the nominal model does not know"]
    atomic_write(path, "\n".join(lines) + "\n")


def metrics(folder):
    return json.loads((Path(folder) / "metrics.json").read_text())


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    out = (
        Path(argv[argv.index("--out") + 1])
        if "--out" in argv
        else Path(__file__).resolve().parents[1] / "workflow"
    )
    out.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    true = out / "true.toml"
    true_robot(true)
    run("robot", "show", "--robot", true)
    run(
        "excite", "--robot", "industrial", "--out", out / "excite.csv", "--max-iter", 20, "--force"
    )
    period = 5.0
    run(
        "simulate",
        "--controller",
        "ctc",
        "--robot",
        true,
        "--model",
        "industrial",
        "--trajectory",
        out / "excite.csv",
        "--duration",
        period,
        "--no-disturbance",
        "--out",
        out / "log",
        "--force",
    )
    run(
        "identify",
        out / "log" / "trajectory.csv",
        "--robot",
        "industrial",
        "--out",
        out / "ident",
        "--force",
    )
    run(
        "plan",
        "--robot",
        true,
        "--model",
        out / "ident" / "robot.toml",
        "--out",
        out / "plan",
        "--force",
    )
    run("plan", "--robot", true, "--torque-margin", 0, "--out", out / "plan-true-min", "--force")
    cycle = json.loads((out / "plan" / "plan.json").read_text())["cycle_time_s"]
    fastest = json.loads((out / "plan-true-min" / "plan.json").read_text())["cycle_time_s"]
    ident = out / "ident" / "robot.toml"
    rows, ablation = [], []
    for controller, name, model, parts in TRACKING_RUNS:
        folder = out / f"track-{controller}-{name}-{parts}"
        run(
            "simulate",
            "--controller",
            controller,
            "--robot",
            true,
            "--model",
            ident if name == "identified" else model,
            "--trajectory",
            out / "plan" / "trajectory.csv",
            "--duration",
            f"{cycle:.3f}",
            "--no-disturbance",
            *ABLATION[parts],
            "--out",
            folder,
            "--force",
        )
        m = metrics(folder)
        cells = (
            f"{1e3 * m['place_error_m']:.3g} | {1e3 * m['pick_error_m']:.3g} | "
            f"{1e3 * m['rms_platform_error_m']:.3g} | {m['max_abs_commanded_torque_Nm']:.4g} | "
            f"{m['saturated_fraction']:.2f} |"
        )
        if (controller, name) == ("ctc", "identified"):
            ablation.append(f"| {parts} | {cells}")
        if parts in ("none", "all") and not (controller == "ctc" and parts == "none"):
            rows.append(f"| {controller} | {name} | {parts} | {cells}")
    run("report", out / "track-ctc-identified-all")
    lines = [
        f"true robot {true.name}; identified model {out / 'ident' / 'robot.toml'}",
        f"plan on the identified model at the default margin: {cycle:.3f} s, "
        f"{100 * fastest / cycle:.1f} % of the true robot's minimum-time rate ({fastest:.3f} s)",
        "",
        "| controller | model | tracking | place_error_m (mm) | pick_error_m (mm) | "
        "rms platform error (mm) | max commanded torque (N m) | saturated fraction |",
        "|---|---|---|---:|---:|---:|---:|---:|",
        *rows,
        "",
        "CTC on the identified model, what each part of the tracking buys:",
        "",
        "| tracking | place_error_m (mm) | pick_error_m (mm) | rms platform error (mm) | "
        "max commanded torque (N m) | saturated fraction |",
        "|---|---:|---:|---:|---:|---:|",
        *ablation,
        "",
        f"whole workflow: {time.perf_counter() - t0:.0f} s",
    ]
    atomic_write(out / "summary.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
