"""``make tables``: the README's three study tables, computed afresh.

1. The paper's study with its defaults (30 % mismatch, disturbance, continuous
   control, sgn switching): every metric for the three controllers.
2. Switching function x controller mode for SMC and NN-SMC: RMS joint error,
   peak torque and torque total variation (continuous, and sampled at 1 kHz).
3. What produces NN-SMC's result, an ablation at the paper's settings: the network
   off (eta = 0; W starts at zero and stays there), the unit-vector term off
   (gamma = 0), and both (which leaves SMC's model-based part and Kpd s).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, simulate  # noqa: E402
from deltactl.control.controllers import LABELS  # noqa: E402
from deltactl.simulation.metrics import METRIC_KEYS  # noqa: E402


def main():
    robot = Delta()
    print("Paper defaults (mismatch 1.3, disturbance on, continuous, sgn):\n")
    keys = [k for k in METRIC_KEYS if k != "wall_time_s"]
    print("| controller | " + " | ".join(keys) + " |")
    print("|---|" + "---:|" * len(keys))
    for c in ("ctc", "smc", "nnsmc"):
        m = simulate(c, robot=robot).metrics
        print(f"| {LABELS[c]} | " + " | ".join(f"{m[k]:.3g}" for k in keys) + " |")

    print("\nSwitching function x controller mode (mismatch 1.3, disturbance on):\n")
    print("| controller | switching | mode | rms_joint_error_rad | max_abs_torque_Nm | torque_total_variation_Nm |")
    print("|---|---|---|---:|---:|---:|")
    rows = [("smc", "sgn", {}), ("smc", "arctan", {"switching": "arctan"}),
            ("nnsmc", "γ s/‖s‖ (paper)", {}), ("nnsmc", "γ s/‖s‖, textbook W σ", {"form": "textbook"})]
    for c, sw, kw in rows:
        for mode in ("continuous", "sampled"):
            m = simulate(c, robot=robot, mode=mode, control_rate=1000.0, gains=kw).metrics
            label = "continuous" if mode == "continuous" else "sampled 1 kHz"
            print(f"| {LABELS[c]} | {sw} | {label} | {m['rms_joint_error_rad']:.3g} | "
                  f"{m['max_abs_torque_Nm']:.3g} | {m['torque_total_variation_Nm']:.4g} |")

    print("\nNN-SMC ablation (mismatch 1.3, disturbance on):\n")
    print("| NN-SMC | η | γ | mode | rms_joint_error_rad | vs as printed | max_abs_torque_Nm | "
          "torque_total_variation_Nm |")
    print("|---|---:|---:|---|---:|---:|---:|---:|")
    rows = [("as printed (network and unit vector)", {}), ("network off", {"eta": 0.0}),
            ("unit-vector term off", {"gamma": 0.0}), ("both off", {"eta": 0.0, "gamma": 0.0})]
    for mode in ("continuous", "sampled"):
        base = None
        for label, g in rows:
            m = simulate("nnsmc", robot=robot, gains=g, mode=mode, control_rate=1000.0).metrics
            base = base or m["rms_joint_error_rad"]
            eta, gamma = g.get("eta", 1.0), g.get("gamma", 20.0)
            where = "continuous" if mode == "continuous" else "sampled 1 kHz"
            print(f"| {label} | {eta:g} | {gamma:g} | {where} | {m['rms_joint_error_rad']:.3g} | "
                  f"{m['rms_joint_error_rad'] / base:.3g}× | {m['max_abs_torque_Nm']:.3g} | "
                  f"{m['torque_total_variation_Nm']:.4g} |")

if __name__ == "__main__":
    main()
