"""``make adaptive``: the adaptive CTC (Slotine-Li) against the paper's three controllers.

Two studies on the paper's robot, the controllers' model 30 % heavy, the paper's circle and
joint disturbance, the law inside the ODE (the paper's conditions):

1. the paper's 2 s study;
2. an unknown 0.5 kg payload appearing at t = 1 s: two chained runs, the second starting from
   the first's final state (``run_horizon(..., initial=first.final_state)``, ``Horizon(t0=1.0)``), for
   every controller.  The adaptive controller's estimates are followed over time by chaining
   20 ms runs (the same loop: its final state equals the two-run result to 1e-12).

Prints the tables of docs/identification.md and writes docs/images/adaptive.png (tracking
error of each controller, and the adaptive controller's base-parameter estimates against the
robot's).  The tuned gains are in :data:`TUNED`; ``--grid`` prints the search behind them.
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, Params  # noqa: E402
from deltactl.contract import BASE_NAMES, base_matrix, regressor_values  # noqa: E402
from deltactl.control.controllers import ACTC  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.simulation.runner import run_horizon  # noqa: E402
from deltactl.visual.figures import label  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAYLOAD, STEP = 0.5, 1.0  #: kg, s
#: The adaptive controller as tuned here: the paper's sliding slope and Kpd, adaptation gains 10 x the default.
#: KD: the s-loop's fastest rate KD / min eig(M) = 10 / 0.031 = 320 1/s stays a third of a 1 kHz control
#: rate.  Gamma: scaled by decades from ACTC's default until the same gains in the 1 kHz sampled loop made
#: the torque's total variation grow more than 15 % over CTC's (x 10: 1.12 times; x 100: 3.8; x 1000 diverges).
TUNED = ACTC(Lambda=20.0, KD=10.0, Gamma=10 * np.asarray(ACTC().Gamma))
CONTROLLERS = (("ctc", "ctc"), ("smc", "smc"), ("nnsmc", "nnsmc"), ("actc", TUNED))
SEGMENT = 0.02  #: s, length of the chained runs that sample the adaptive estimates


def _rms(e):
    return float(np.sqrt(np.mean(e ** 2)))


def paper_table():
    p = Params.paper()
    plan = Horizon(Delta(p), duration=2.0)
    print("## The paper's study (2 s, model x 1.3, disturbance [sin 20t, cos 20t, sin 20t] N m)\n")
    print("| controller | rms_joint_error_rad | max_joint_error_rad | rms_platform_error_m | max_abs_torque_Nm | "
          "torque_total_variation_Nm |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, ctrl in CONTROLLERS + (("actc, default gains", "actc"),):
        m = run_horizon(plan, ctrl, p.scaled(1.3)).metrics
        print(f"| {label(name) if name in dict(CONTROLLERS) else name} | {m['rms_joint_error_rad']:.3g} | "
              f"{m['max_joint_error_rad']:.3g} | {m['rms_platform_error_m']:.3g} | {m['max_abs_torque_Nm']:.3g} | "
              f"{m['torque_total_variation_Nm']:.4g} |")
    print()


def chained(ctrl, mode="continuous"):
    """The payload step: two runs, the second from the first's final state; ``(first, second)``."""
    p = Params.paper()
    a = run_horizon(Horizon(Delta(p), duration=STEP, mode=mode), ctrl, p.scaled(1.3))
    if not a.complete:
        return a, None
    robot_b = Delta(dataclasses.replace(p, payload=PAYLOAD))
    return a, run_horizon(Horizon(robot_b, duration=2.0 - STEP, t0=STEP, mode=mode), ctrl, p.scaled(1.3),
                       initial=a.final_state)


def step_table():
    print(f"## An unknown {PAYLOAD} kg payload from t = {STEP:g} s (two chained runs)\n")
    print("| controller | rms error before (rad) | rms error after | rms error, 1-1.2 s | max error after | "
          "max_abs_torque_Nm | torque variation (N m) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    runs = {}
    for name, ctrl in CONTROLLERS:
        a, b = runs[name] = chained(ctrl)
        ea, eb = a.theta - a.theta_d, b.theta - b.theta_d
        early = b.t <= STEP + 0.2
        peak = max(a.metrics["max_abs_torque_Nm"], b.metrics["max_abs_torque_Nm"])
        tv = a.metrics["torque_total_variation_Nm"] + b.metrics["torque_total_variation_Nm"]
        print(f"| {label(name)} | {_rms(ea):.3g} | {_rms(eb):.3g} | {_rms(eb[early]):.3g} | "
              f"{np.max(np.abs(eb)):.3g} | {peak:.3g} | {tv:.4g} |")
    print()
    return runs


def estimates(duration=2.0, step=STEP, disturbance=True):
    """The adaptive controller's estimates every :data:`SEGMENT`: ``(t, pi_hat (n, 8), final state)``."""
    p = Params.paper()
    robots = (Delta(p), Delta(dataclasses.replace(p, payload=PAYLOAD)))
    X = None
    t, out = [0.0], [regressor_values(p.scaled(1.3))]
    for k in range(round(duration / SEGMENT)):
        t0 = k * SEGMENT
        plan = Horizon(robots[t0 >= step - 1e-12], duration=SEGMENT, t0=t0)
        X = run_horizon(plan, TUNED, p.scaled(1.3), disturbance=disturbance, initial=X).final_state
        t.append(t0 + SEGMENT)
        out.append(X[6:].copy())
    return np.array(t), np.array(out), X


def figure(runs, t, pi_hat, path):
    """Tracking error of each controller (log scale) and the adaptive base-parameter estimates over time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    p = Params.paper()
    B = base_matrix(p.L1, p.L2)
    fig = FigureCanvasAgg(Figure(figsize=(11, 8.5), dpi=110)).figure
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [1.3, 1, 0.7]})
    for name, (a, b) in runs.items():
        tt = np.concatenate([a.t, b.t])
        e = np.linalg.norm(np.vstack([a.theta - a.theta_d, b.theta - b.theta_d]), axis=1)
        ax1.semilogy(tt, np.maximum(e, 1e-7), lw=0.9, label=label(name))
    ax1.set_ylabel("|θ − θ_d| (rad)")
    ax1.legend(ncol=4, frameon=False, fontsize=9, loc="upper left")
    beta_hat = pi_hat @ B.T
    before, after = B @ regressor_values(p), B @ regressor_values(dataclasses.replace(p, payload=PAYLOAD))
    truth = np.where(t[:, None] < STEP, before, after)
    for j in range(4):
        ax2.plot(t, beta_hat[:, j] / truth[:, j], lw=1.2, label=BASE_NAMES[j])
    ax2.axhline(1.0, color="0.5", lw=0.8, ls=":")
    ax2.set_ylabel("estimate / robot's")
    ax2.legend(ncol=4, frameon=False, fontsize=9, loc="upper left")
    for j in (4, 5):
        ax3.plot(t, beta_hat[:, j], lw=1.2, label=f"{BASE_NAMES[j]} (robot's: 0)")
    ax3.set_ylabel("friction estimates")
    ax3.legend(ncol=2, frameon=False, fontsize=9, loc="upper left")
    ax3.set_xlabel("t (s)")
    for ax in (ax1, ax2, ax3):
        ax.axvline(STEP, color="tab:red", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
    fig.suptitle(f"Paper's study with an unknown {PAYLOAD} kg payload from t = {STEP:g} s: tracking error, "
                 "and the adaptive CTC's base-parameter estimates")
    fig.savefig(path)


def estimate_table(t, pi_hat, step=STEP, times=(0.0, 0.5, 1.0, 1.2, 1.5, 2.0), title="with the disturbance"):
    p = Params.paper()
    B = base_matrix(p.L1, p.L2)
    print(f"## The adaptive controller's base-parameter estimates, {title} (estimate / robot's)\n")
    print("| t (s) | " + " | ".join(BASE_NAMES[:4]) + " | damping | coulomb_friction |")
    print("|---:|" + "---:|" * 6)
    for when in times:
        k = int(np.argmin(np.abs(t - when)))
        q = dataclasses.replace(p, payload=PAYLOAD) if t[k] > step + 1e-9 else p
        b, truth = B @ pi_hat[k], B @ regressor_values(q)
        print(f"| {t[k]:.2f} | " + " | ".join(f"{b[j] / truth[j]:.3f}" for j in range(4))
              + f" | {b[4]:.3g} | {b[5]:.3g} |")
    print()


def grid():
    """The search behind :data:`TUNED`: KD and Gamma scale, continuous and sampled at 1 kHz."""
    print("## Tuning grid: payload step, rms error after the step / torque variation (N m)\n")
    print("| mode | KD | Gamma x1 | x10 | x100 | x1000 |")
    print("|---|---:|---:|---:|---:|---:|")
    for mode in ("continuous", "sampled"):
        for kd in (2.0, 10.0, 50.0):
            cells = []
            for g in (1, 10, 100, 1000):
                a, b = chained(ACTC(KD=kd, Gamma=g * np.asarray(ACTC().Gamma)), mode)
                ok = b is not None and b.complete
                cells.append(f"{_rms(b.theta - b.theta_d):.2g} / {a.metrics['torque_total_variation_Nm'] + b.metrics['torque_total_variation_Nm']:.3g}"  # noqa: E501
                             if ok else "diverged")
            print(f"| {mode} | {kd:g} | " + " | ".join(cells) + " |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--grid", action="store_true", help="also print the tuning grid")
    ap.add_argument("--figure", default=str(ROOT / "docs" / "images" / "adaptive.png"), help="figure to write")
    args = ap.parse_args()
    t0 = time.perf_counter()
    paper_table()
    runs = step_table()
    t, pi_hat, X = estimates()
    gap = float(np.max(np.abs(X - runs["actc"][1].final_state)))
    print(f"(chained {SEGMENT * 1e3:g} ms runs against the two-run result: largest state difference {gap:.1e})\n")
    estimate_table(t, pi_hat)
    t10, pi10, _ = estimates(duration=10.0, step=5.0, disturbance=False)
    estimate_table(t10, pi10, step=5.0, times=(0.0, 1.0, 4.98, 5.2, 6.0, 10.0),
                   title="without the disturbance, 10 s, the payload from t = 5 s")
    figure(runs, t, pi_hat, args.figure)
    print(f"figure: {args.figure}")
    if args.grid:
        grid()
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
