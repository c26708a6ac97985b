"""``make identification``: base parameters, excitation, identification accuracy and the identified model in control.

Prints the tables of docs/identification.md (about 2 minutes on a shared 2-core machine):

1. the rank of the stacked regressor over the workspace (QR with pivoting) and its singular
   values, for the paper's robot and the industrial one;
2. the excitation design: the condition number reached against the median of 20 random
   feasible trajectories of the same class;
3. identification accuracy over random robots (masses, inertias, drive, friction, payload) and
   torque-noise seeds: worst and median relative error and the 95 % interval coverage of each
   base parameter;
4. the paper's CTC with the identified model against the paper's 30 % mismatch and the exact
   model, on the paper's robot and study, and on the industrial robot in its conditions.

``--quick`` runs smaller versions (fewer iterations, robots and seeds).
"""

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, Params, simulate  # noqa: E402
from deltactl.contract import BASE_NAMES, base_matrix, regressor_values  # noqa: E402
from deltactl.control.sensing import Sensing  # noqa: E402
from deltactl.identification import base_analysis, design_excitation, identify  # noqa: E402
from deltactl.identification.estimate import weighted_least_squares  # noqa: E402
from deltactl.identification.logs import Log  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.simulation.presets import preset  # noqa: E402
from deltactl.simulation.runner import run_horizon  # noqa: E402

#: The identification experiments: torque noise (N m, white at the log's rate), encoder counts per motor
#: revolution, PD gains, and the log's rate (Hz; the control rate, so each torque is held one sample).
#: "paper" is the random geared robots' (N >= 5: 1.9e-5 rad or finer at the joint); the paper's direct-drive
#: robot gets a 20-bit encoder, since 16 bits (9.6e-5 rad at the joint) bias rod_inertia by -1.2 % at 30 Hz.
EXPERIMENTS = {
    "paper": dict(noise=0.02, counts=2 ** 16, gains={"Kp": 100.0, "Kd": 5.0}, rate=1000.0, duration=10.0),
    "paper, direct drive": dict(noise=0.02, counts=2 ** 20, gains={"Kp": 100.0, "Kd": 5.0}, rate=1000.0,
                                duration=10.0),
    "industrial": dict(noise=0.5, counts=2 ** 20, gains={"Kp": 2000.0, "Kd": 100.0}, rate=2000.0, duration=10.0),
}


def truth(params):
    return base_matrix(params.L1, params.L2) @ regressor_values(params)


def random_robot(rng):
    """The paper's geometry; inertia, drive, friction and payload at random (as in the identification tests)."""
    p = Params.paper()
    f = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    m2 = p.m2 * f(0.5, 2)
    return dataclasses.replace(
        p, m1=p.m1 * f(0.5, 2), m2=m2, mP=p.mP * f(0.5, 2), I1=p.I1 * f(0.5, 2), I2=m2 * p.L2 ** 2 / 12 * f(0.5, 1.5),
        damping=f(0.05, 0.2), gear_ratio=f(5, 60), rotor_inertia=f(0, 1e-5), coulomb_friction=f(0.1, 1),
        coulomb_velocity=f(0.005, 0.05), payload=f(0, 0.5))


def experiment_log(params, trajectory, kind="paper", seed=0):
    """A log of ``params`` running ``trajectory`` under PD: encoder-quantised angles, noisy held torques."""
    e = EXPERIMENTS[kind]
    robot = Delta(params)
    res = simulate("pd", duration=e["duration"], robot=robot, trajectory=trajectory, mode="sampled",
                   control_rate=e["rate"], output_rate=e["rate"], disturbance=False,
                   sensing=Sensing(encoder_counts=e["counts"]), gains=e["gains"])
    q = 2 * np.pi / (e["counts"] * params.gear_ratio)
    u = res.u + np.random.default_rng(seed).normal(0, e["noise"], res.u.shape)
    return robot, Log(Path(f"{kind}-experiment"), res.t, q * np.round(res.theta / q), u, e["rate"]), res


def base_table():
    print("## Base parameters: rank of the stacked regressor (500 random states)\n")
    print("| robot | rank (QR, pivoting) | singular values, unit columns (σ1 = 1) | σ6 / σ7 | null space vs B |")
    print("|---|---:|---|---:|---:|")
    for name in ("paper", "industrial"):
        a = base_analysis(Delta(preset(name).params), samples=500)
        sv = ", ".join(f"{v:.3g}" for v in a.singular_values)
        print(f"| {name} | {a.rank} | {sv} | {a.gap:.2g} | {a.null_space_error:.1e} |")
    print()
    for line in base_analysis(Delta(Params.paper()), samples=50).combinations:
        print(f"- {line}")
    print()


def excitation_table(quick):
    print("## Excitation: condition number of the stacked base regressor (one period, 1 kHz, SI units)\n")
    print("| robot | period, harmonics | limits (rad/s, N m) | optimised | random feasible (median of 20) | "
          "best random | iterations | peak speed | peak torque | time |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    designs = {}
    for name in ("paper", "industrial"):
        t0 = time.perf_counter()
        e = design_excitation(Delta(preset(name).params), max_iter=15 if quick else 60,
                              random_trials=5 if quick else 20, seed=0)
        designs[name] = e
        print(f"| {name} | {e.trajectory.period:g} s, {e.trajectory.harmonics} | {e.speed_limit:g}, "
              f"{e.torque_limit:.3g} | **{e.condition:.3g}** | {e.random_median:.3g} | "
              f"{e.random_conditions.min():.3g} | {e.iterations} | {max(e.peak_speed):.3g} rad/s | "
              f"{max(e.peak_torque):.3g} N m | {time.perf_counter() - t0:.1f} s |")
    print()
    for name, e in designs.items():  # how the optimum moves each joint (the prose below the table)
        t = np.linspace(0.0, e.trajectory.period, 5001)
        th = np.degrees(e.trajectory.joint(t)[0])
        print(f"- {name}: " + "; ".join(f"joint {j + 1} {th[:, j].min():.0f}° to {th[:, j].max():.0f}°, "
                                        f"peak {e.peak_speed[j]:.2g} rad/s" for j in range(3)))
    print()
    return designs


def accuracy_table(trajectory, robots, seeds):
    """Worst and median relative errors and the 95 % coverage of each base parameter."""
    rng = np.random.default_rng(2025)
    err, z, z_naive = [], [], []
    for k in range(robots):
        p = random_robot(rng)
        robot, log, res = experiment_log(p, trajectory)
        for s in range(seeds):
            u = res.u + np.random.default_rng([k, s]).normal(0, EXPERIMENTS["paper"]["noise"], res.u.shape)
            ident = identify(Log(log.path, log.t, log.theta, u, log.rate), robot)
            naive = np.sqrt(np.diag(weighted_least_squares(ident.rows.Y, ident.rows.u)[1]))
            err.append((ident.beta - truth(p)) / np.abs(truth(p)))
            z.append((ident.beta - truth(p)) / ident.std)
            z_naive.append((ident.beta - truth(p)) / naive)
    z, z_naive = np.array(z), np.array(z_naive)
    err, cover, naive = np.abs(np.array(err)), np.abs(z) < 1.96, np.abs(z_naive) < 1.96
    e = EXPERIMENTS["paper"]
    print(f"## Identification accuracy: {robots} random robots x {seeds} torque-noise seeds\n")
    print(f"10 s logs (two periods of the excitation) under PD at 1 kHz; torque noise {e['noise']} N m; "
          f"{e['counts']}-count encoders on the motors; cut-off 30 Hz.\n")
    print("| base parameter | worst error | median error | median relative std | 95 % coverage | "
          "coverage, first 50 | std of z | mean z | coverage, rows taken as independent | std of z, so |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for j, name in enumerate(BASE_NAMES):
        std = np.median(err[:, j] / np.maximum(np.abs(z[:, j]), 1e-12))
        print(f"| {name} | {100 * err[:, j].max():.2f} % | {100 * np.median(err[:, j]):.3f} % | "
              f"{100 * std:.3f} % | {100 * cover[:, j].mean():.1f} % | {100 * cover[:50, j].mean():.0f} % | "
              f"{z[:, j].std():.2f} | {z[:, j].mean():+.2f} | {100 * naive[:, j].mean():.1f} % | "
              f"{z_naive[:, j].std():.2f} |")
    print()


def bias_table(trajectory):
    """Noise-free logs: the error each choice of timing, filter, encoder and sampling leaves."""
    geared, direct = random_robot(np.random.default_rng(1)), Params.paper()
    n = f"geared (N = {geared.gear_ratio:.0f})"
    cases = ((n, 16, "sampled", 30.0, True, "1 kHz control, torques held, 30 Hz (the defaults)"),
             (n, 16, "sampled", 10.0, True, "the same, cut-off 10 Hz"),
             (n, 16, "sampled", 20.0, True, "the same, cut-off 20 Hz"),
             (n, 16, "sampled", 40.0, True, "the same, cut-off 40 Hz"),
             (n, 16, "sampled", 30.0, False, "torques taken at the sample times (--torques sampled)"),
             (n, None, "sampled", 30.0, True, "exact angles"),
             (n, None, "continuous", 30.0, False, "law inside the ODE (no hold), exact angles, --torques sampled"),
             ("paper's, direct drive", 16, "sampled", 30.0, True, "16-bit encoder at the joint (9.6e-5 rad)"),
             ("paper's, direct drive", 16, "sampled", 20.0, True, "the same, cut-off 20 Hz"),
             ("paper's, direct drive", 18, "sampled", 30.0, True, "18-bit encoder (2.4e-5 rad)"),
             ("paper's, direct drive", 20, "sampled", 30.0, True, "20-bit encoder (6.0e-6 rad)"))
    print("## Bias without noise: errors of the base parameters from noise-free logs\n")
    print("| robot | log | " + " | ".join(BASE_NAMES) + " | residual (N m) |")
    print("|---|---|" + "---:|" * (len(BASE_NAMES) + 1))
    for which, bits, mode, cutoff, held, text in cases:
        p = direct if which.startswith("paper") else geared
        robot = Delta(p)
        res = simulate("pd", duration=10.0, robot=robot, trajectory=trajectory, mode=mode, disturbance=False,
                       sensing=Sensing(encoder_counts=2 ** bits) if bits else None, gains={"Kp": 100.0, "Kd": 5.0})
        q = 2 * np.pi / (2 ** bits * p.gear_ratio) if bits else 0.0
        th = q * np.round(res.theta / q) if bits else res.theta
        ident = identify(Log(Path("clean"), res.t, th, res.u, 1000.0), robot, cutoff=cutoff, held=held)
        want = truth(p)
        rel = (ident.beta - want) / np.where(want == 0, 1.0, np.abs(want))
        cells = [f"{100 * r:+.3f} %" if w != 0 else f"{b:+.1e}" for r, w, b in zip(rel, want, ident.beta)]
        print(f"| {which} | {text} | " + " | ".join(cells) + f" | {ident.residual_rms:.2g} |")
    print()


def _ctc(robot_params, model, kind):
    """The paper's CTC (or the industrial preset's run conditions) with ``model``: its metrics."""
    pre = preset(kind)
    robot = Delta(robot_params)
    plan = Horizon(robot, duration=2.0, trajectory=pre.trajectory, mode=pre.mode, control_rate=pre.control_rate)
    sensing = pre.sensing if pre.mode == "sampled" else None
    return run_horizon(plan, "ctc", model, disturbance=pre.disturbance_scale, sensing=sensing).metrics


def closed_loop_table(designs):
    print("## The identified model in the paper's CTC (Kp = 100, Kd = 50), 2 s of each robot's task\n")
    print("| robot | model | rms_joint_error_rad | max_joint_error_rad | rms_platform_error_m | max_abs_torque_Nm |")
    print("|---|---|---:|---:|---:|---:|")
    for kind in ("paper", "industrial"):
        pre = preset(kind)
        p = pre.params
        robot, log, _ = experiment_log(p, designs[kind].trajectory, kind if kind != "paper" else "paper, direct drive")
        ident = identify(log, robot)
        models = (("exact", p), ("30 % mismatch (the paper's)", pre.model_params(p, 1.3)),
                  ("identified", ident.params()))
        for label, model in models:
            m = _ctc(p, model, kind)
            print(f"| {kind} | {label} | {m['rms_joint_error_rad']:.3g} | {m['max_joint_error_rad']:.3g} | "
                  f"{m['rms_platform_error_m']:.3g} | {m['max_abs_torque_Nm']:.4g} |")
        want = truth(p)
        nonzero = want != 0
        rel = np.abs(ident.beta - want)[nonzero] / np.abs(want[nonzero])
        print(f"| {kind} | (identified: base parameters within {100 * rel.max():.2g} % of the robot's"
              + ("" if nonzero.all() else ", friction " + ", ".join(
                  f"{n} {v:.2g}" for n, v, k in zip(BASE_NAMES, ident.beta, nonzero) if not k) + " for 0")
              + f"; physical {', '.join(f'{k} = {v:.4g}' for k, v in ident.parameters.items())}) | | | | |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--quick", action="store_true", help="fewer iterations, robots and seeds")
    args = ap.parse_args()
    t0 = time.perf_counter()
    base_table()
    designs = excitation_table(args.quick)
    bias_table(designs["paper"].trajectory)
    accuracy_table(designs["paper"].trajectory, robots=3 if args.quick else 10, seeds=5 if args.quick else 20)
    closed_loop_table(designs)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
