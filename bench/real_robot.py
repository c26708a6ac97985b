"""``make real-robot``: the controllers on the industrial Delta, condition by condition (docs/real-robot.md).

The robot is ``--robot industrial`` (:mod:`deltactl.simulation.presets`): its task (a 0.2 m circle
at 1 rev/s), gains (the paper's, torque gains x 50: ``deltactl.simulation.presets.INDUSTRIAL_GAIN_SCALE``)
and disturbance (x 10).  The conditions add, one at a time, what a real robot has and the paper's does not:

1. ideal: the industrial geometry and inertia; no drivetrain, no friction, unlimited
   torque, the law inside the ODE with the exact state;
2. + drivetrain and friction: the 55:1 gearbox's reflected rotor inertia, viscous and
   Coulomb friction (the controllers know the rotor inertia, not the friction);
3. + the 400 N m torque limit;
4. + sampling at 2 kHz, a 20-bit encoder, one count of angle noise and one period of delay.

Rows marked *tuned* were retuned for condition 4 (see ``TUNED``).
"""

import dataclasses
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta  # noqa: E402
from deltactl.control.controllers import make_controller  # noqa: E402
from deltactl.simulation.horizon import Horizon  # noqa: E402
from deltactl.simulation.presets import preset  # noqa: E402
from deltactl.simulation.runner import run_horizon  # noqa: E402
from deltactl.visual.figures import label  # noqa: E402

PRE = preset("industrial")

#: The controllers of the table: (row label, controller, gain overrides of the preset's).
ROWS = (
    ("CTC + PD", "ctc", {}),
    ("SMC, sgn", "smc", {}),
    ("SMC, arctan (c = 10)", "smc", {"switching": "arctan"}),
    ("NN-SMC", "nnsmc", {}),
    ("PD + gravity", "pd", {}),
    ("Adaptive CTC", "actc", {}),
)
#: Retuned for sampling and delay: the arctan boundary widened (c from 10 down by octaves until the
#: torque no longer chatters at the limit: c = 2 still gives 2e5 N m of variation, c = 1 does not), and
#: NN-SMC without its discontinuous unit-vector term (gamma = 0; gamma = 50 already chatters).
TUNED = (
    ("SMC, arctan (c = 1), *tuned*", "smc", {"switching": "arctan", "arctan_c": 1.0}),
    ("NN-SMC, gamma = 0, *tuned*", "nnsmc", {"gamma": 0.0}),
)


def conditions():
    """``(name, robot params, mode, sensing)`` of the four conditions."""
    p = PRE.params
    ideal = dataclasses.replace(p, rotor_inertia=0.0, damping=0.0, coulomb_friction=0.0, torque_limit=math.inf)
    return (("ideal", ideal, "continuous", None),
            ("+ drivetrain, friction", dataclasses.replace(p, torque_limit=math.inf), "continuous", None),
            ("+ torque limit", p, "continuous", None),
            ("+ 2 kHz, encoder, noise, delay", p, "sampled", PRE.sensing))


def run(params, mode, sensing, controller, gains):
    """One 2 s run of the preset's task; the result."""
    plan = Horizon(Delta(params), duration=2.0, trajectory=PRE.trajectory, mode=mode, control_rate=PRE.control_rate)
    ctrl = make_controller(controller, {**PRE.gains.get(controller, {}), **gains})
    return run_horizon(plan, ctrl, PRE.model_params(params, 1.3), disturbance=PRE.disturbance_scale, sensing=sensing)


def main():
    print("| condition | controller | rms_joint_error_rad | rms_platform_error_m | max_abs_torque_Nm | "
          "torque_total_variation_Nm | saturated_fraction | stable |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for cond, params, mode, sensing in conditions():
        rows = ROWS + (TUNED if sensing is not None else ())
        for name, controller, gains in rows:
            r = run(params, mode, sensing, controller, gains)
            m = r.metrics
            stable = "yes" if r.complete else f"diverged at {r.diverged_at:.3f} s"
            print(f"| {cond} | {name} | {m['rms_joint_error_rad']:.3g} | {m['rms_platform_error_m']:.3g} | "
                  f"{m['max_abs_torque_Nm']:.4g} | {m['torque_total_variation_Nm']:.3g} | "
                  f"{m['saturated_fraction']:.3f} | {stable} |")
    print(f"\n{label('ctc')}: the preset's gains; task: {PRE.description}")


if __name__ == "__main__":
    main()
