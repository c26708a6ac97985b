"""``make planning``: pick-and-place cycle times, and how each controller tracks a planned cycle (docs/planning.md).

1. The standard cycle (up 25 mm, across 305 mm, down 25 mm, and back) for the paper's robot
   (its torque limit the estimated 40 N m) and the industrial preset (400 N m), payloads 0,
   0.5, 1 and 2 kg, by each method: cycle time, picks per minute, the optimal method's speed-up
   over the better baseline, its IPOPT iterations and solve time, the open-loop replay's
   deviation and the torque margin at the 1 kHz samples; and the industrial robot's optimal cycle
   with a joint rate limit (a 3000 rpm motor through its 55:1 gearbox).
2. The controllers following the cycles with 1 kg of payload (the optimal one and the better
   baseline) through ``trajectory.csv`` as ``deltactl simulate --trajectory`` reads it, with the
   study's 30 % model mismatch and the robot's joint disturbance, torques saturated at the limit,
   the law continuous, sampled at 1 kHz with the exact state, and sampled at 1 kHz with the
   industrial preset's sensing (20-bit encoder, one count of noise, one period of delay): RMS and
   peak platform error over the cycle, the platform's distance from the place point when the plan
   arrives there, the largest torque the controller asked for and the fraction of samples at which
   it exceeded the limit.
3. Adaptive CTC on the same runs without its anti-windup (``adapt_limit = inf``, the plain
   Slotine-Li law) beside the default (estimates held while a commanded torque exceeds the limit):
   error, commanded torque and the rod-pair mass estimate m2 at the end of the cycle.

The tables replace the blocks between ``<!-- BEGIN planning:NAME -->`` and ``<!-- END planning:NAME -->``
in docs/planning.md (``--print`` only prints them).
"""

import dataclasses
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta  # noqa: E402
from deltactl.contract import REGRESSOR_NAMES, regressor_values, state_slices  # noqa: E402
from deltactl.control.controllers import make_controller  # noqa: E402
from deltactl.fileio import atomic_write  # noqa: E402
from deltactl.planning import make_task, plan_cycle  # noqa: E402
from deltactl.planning.output import write_plan_files  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.simulation.presets import preset  # noqa: E402
from deltactl.simulation.runner import run_horizon  # noqa: E402
from deltactl.simulation.trajectory_csv import CsvTrajectory  # noqa: E402
from deltactl.visual.figures import label  # noqa: E402

DOC = Path(__file__).resolve().parents[1] / "docs" / "planning.md"
ROBOTS = ("paper", "industrial")
PAYLOADS = (0.0, 0.5, 1.0, 2.0)
METHODS = ("polynomial", "cycloidal", "optimal")
CONTROLLERS = ("ctc", "smc", "nnsmc", "pd", "actc")
TRACKING_PAYLOAD = 1.0
#: How the law runs along the cycle: (mode, real sensing?, table label).
MODES = (("continuous", False, "continuous"), ("sampled", False, "sampled 1 kHz"),
         ("sampled", True, "1 kHz, encoder, noise, delay"))
#: A joint rate limit for the industrial robot: a 3000 rpm motor through its 55:1 gearbox (rad/s).
MOTOR_SPEED_LIMIT = 3000 * 2 * np.pi / 60 / 55


def cycle_rows():
    """One row per robot and payload: each method's cycle, and the optimal solve's figures; and the plans."""
    rows, plans = [], {}
    for robot in ROBOTS:
        for payload in PAYLOADS:
            # minimum time: the limit itself
            task = make_task(robot, payload=payload, torque_margin=0.0)
            got = {m: plan_cycle(task, m) for m in METHODS}
            plans[robot, payload] = got
            opt = got["optimal"]
            best = opt.best_baseline
            v, s = opt.verification, opt.solver
            cells = [f"{robot}", f"{payload:g}"]
            cells += [f"{got[m].cycle_time_s:.3f} s / {got[m].picks_per_minute:.0f}" for m in METHODS]
            cells += [f"{got[best].cycle_time_s / opt.cycle_time_s:.2f}× ({best})", f"{s['iterations']}",
                      f"{s['solve_time_s']:.1f} s", f"{max(v['replay']['leg_max_error_m']):.1e} m",
                      f"{100 * v['margins']['torque_Nm']:.2f} %"]
            rows.append(cells)
            print(" | ".join(cells), flush=True)
    head = ["robot", "payload (kg)", "polynomial: cycle / picks per min", "cycloidal", "optimal",
            "speed-up", "IPOPT iterations", "solve time", "replay (worst leg)", "torque margin"]
    return _table(head, rows, right=range(1, len(head))), plans


def speed_limit_rows(plans):
    """The industrial robot's optimal cycle with and without the motor's rate limit."""
    rows = []
    for payload in PAYLOADS:
        free = plans["industrial", payload]["optimal"]
        task = make_task("industrial", payload=payload, speed_limit=MOTOR_SPEED_LIMIT,
                         torque_margin=0.0)
        plan = plan_cycle(task, "optimal")
        peak = [max(p.verification["peaks"]["speed_rad_s"]) for p in (free, plan)]
        rows.append([f"{payload:g}", f"{free.cycle_time_s:.3f} s ({peak[0]:.2f})", f"{plan.cycle_time_s:.3f} s "
                     f"({peak[1]:.2f})", f"{plan.picks_per_minute:.0f}", f"{plan.solver['iterations']}",
                     f"{plan.solver['solve_time_s']:.1f} s"])
        print(" | ".join(rows[-1]), flush=True)
    head = ["payload (kg)", "optimal, no rate limit (peak rad/s)", f"rate limit {MOTOR_SPEED_LIMIT:.2f} rad/s",
            "picks per min", "IPOPT iterations", "solve time"]
    return _table(head, rows, right=range(0, len(head)))


def _table(head, rows, right=()):
    align = ["---:" if i in right else "---" for i in range(len(head))]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(align) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def real_sensing(params):
    """The industrial preset's sensing on either robot (a 20-bit encoder on the motor, the 200 Hz
    velocity filter, one control period of delay), with one count of noise at this robot's gear ratio."""
    sensing = preset("industrial").sensing
    return dataclasses.replace(sensing, noise=2 * np.pi / (sensing.encoder_counts * params.gear_ratio))


def track(plan, csv, controller, mode, sensed=False, **gains):
    """One closed loop along the plan's trajectory.csv, ``gains`` over the preset's; the result and the
    platform's miss at the place point."""
    pre = preset(plan.task.robot)
    params = plan.task.params
    robot = Delta(params)
    sim = Horizon(robot, duration=round(plan.cycle_time_s, 3), trajectory=CsvTrajectory(csv), h=1e-4, mode=mode,
               control_rate=1000.0)
    ctrl = make_controller(controller, {**pre.gains.get(controller, {}), **gains})
    res = run_horizon(sim, ctrl, pre.model_params(params, 1.3), disturbance=pre.disturbance_scale,
                   sensing=real_sensing(params) if sensed else None)
    return res, res.metrics["place_error_m"]


def tracking_rows(plans):
    """Each controller on the 1 kg cycles (optimal and the better baseline), continuous and sampled; and
    the adaptive CTC's runs again without anti-windup (the two tables)."""
    rows, windup = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for robot in ROBOTS:
            # minimum time, no margin
            fastest = plans[robot, TRACKING_PAYLOAD]["optimal"].cycle_time_s
            task = make_task(robot, payload=TRACKING_PAYLOAD)  # the default torque margin
            got = {"optimal": plan_cycle(task, "optimal")}
            got[got["optimal"].best_baseline] = plan_cycle(task, got["optimal"].best_baseline)
            for method in got:
                folder = Path(tmp) / f"{robot}-{method}"
                folder.mkdir()
                write_plan_files(folder, got[method])
                T = got[method].cycle_time_s
                cycle = f"{method} ({T:.3f} s, {100 * fastest / T:.0f} %)"
                for c in CONTROLLERS:
                    for mode, sensed, name in MODES:
                        res, miss = track(got[method], folder / "trajectory.csv", c, mode, sensed)
                        m = res.metrics
                        rows.append([robot, cycle, label(c), name,
                                     f"{1e3 * m['rms_platform_error_m']:.3g}", f"{1e3 * m['max_platform_error_m']:.3g}",
                                     f"{1e3 * miss:.3g}", f"{1e3 * m['pick_error_m']:.3g}",
                                     f"{m['max_abs_commanded_torque_Nm']:.4g}",
                                     f"{m['saturated_fraction']:.2f}", "yes" if res.complete else "no"])
                        print(" | ".join(rows[-1]), flush=True)
                        if c == "actc":
                            plain, _ = track(got[method], folder / "trajectory.csv", c, mode, sensed,
                                             adapt_limit=math.inf)
                            windup.append([*rows[-1][:2], name, *_windup_cells(res, plain, got[method].task.params)])
    head = ["robot", "cycle (rate: % of minimum time)", "controller", "mode",
            "rms platform error (mm)", "peak (mm)", "place_error_m (mm)", "pick_error_m (mm)",
            "max commanded torque (N m)", "saturated fraction", "complete"]
    windup_head = ["robot", "cycle", "mode", "rms platform error (mm): held / plain",
                   "max commanded torque (N m): held / plain", "m2 estimate at the end (kg): held / plain (robot)"]
    return _table(head, rows, right=range(4, 10)), _table(windup_head, windup, right=range(3, 6))


def _windup_cells(held, plain, params):
    """Error, commanded torque and the final m2 estimate of adaptive CTC with and without anti-windup."""
    i = REGRESSOR_NAMES.index("m2")
    at = state_slices("actc")["pi_hat"].start + i
    a, b = held.metrics, plain.metrics
    return [f"{1e3 * a['rms_platform_error_m']:.3g} / {1e3 * b['rms_platform_error_m']:.3g}",
            f"{a['max_abs_commanded_torque_Nm']:.4g} / {b['max_abs_commanded_torque_Nm']:.4g}",
            f"{held.final_state[at]:.3g} / {plain.final_state[at]:.3g} ({regressor_values(params)[i]:.3g})"]


def write_blocks(text, blocks):
    """``text`` with each ``<!-- BEGIN planning:NAME -->`` ... ``END`` block replaced by ``blocks[NAME]``."""
    for name, body in blocks.items():
        pattern = re.compile(rf"(<!-- BEGIN planning:{name} -->\n)(?:.*?\n)?(<!-- END planning:{name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"{DOC} has no block planning:{name}")
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    cycles, plans = cycle_rows()
    tracking, windup = tracking_rows(plans)
    blocks = {"cycle-times": cycles, "speed-limit": speed_limit_rows(plans), "tracking": tracking,
              "anti-windup": windup}
    if "--print" in argv:
        print("\n\n".join(blocks.values()))
        return 0
    atomic_write(DOC, write_blocks(DOC.read_text(), blocks))
    print(f"tables written to {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
