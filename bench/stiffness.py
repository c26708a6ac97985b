"""How stiff the arctan switching may be for RK4 at h = 0.1 ms: the README's figures for c = 20, 50, 100.

For each c: ``h * lambda`` (lambda = Ks c (2/pi) / min eig M_theta, the loop's fastest rate
near s = 0; RK4's real-axis limit is 2.78, the runtime refuses above 2.5), and the largest
|theta| difference over the 2 s study between the compiled RK4 loop and CVODES (rtol 1e-10)
on the same closed loop (the derive stage's law: this measures integration error, see
``tests/reference/derive_ode.py``).  Choices the runtime refuses are run here with the
check switched off.
"""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deltactl import Delta, Params, simulate  # noqa: E402
from deltactl.control.controllers import MAX_H_LAMBDA, SMC  # noqa: E402
from tests.reference.derive_ode import cvodes_run  # noqa: E402


class Unchecked(SMC):
    """SMC without the stiffness refusal (to measure what it protects against)."""

    def check_stiffness(self, h, min_mass_eig):
        pass


def main(cs=(20.0, 50.0, 100.0), h=1e-4):
    robot, params = Delta(), Params.paper()
    th = robot.ik(np.column_stack([0.3 * (1 - np.cos(2 * np.pi * np.linspace(0, 1, 400))),
                                   0.3 * np.sin(2 * np.pi * np.linspace(0, 1, 400)), np.full(400, 0.7)]))
    m = float(np.min(np.linalg.eigvalsh(robot.mass_matrix(th))))
    print(f"min eig M_theta along the circle: {m:.4f} kg m^2; refused above h*lambda = {MAX_H_LAMBDA}")
    print("\n| arctan c | h·λ | max abs(theta_RK4 - theta_CVODES), 2 s |")
    print("|---:|---:|---:|")
    for c in cs:
        ctrl = Unchecked(switching="arctan", arctan_c=c)
        hl = h * float(np.max(ctrl.Ks)) * c * (2 / math.pi) / m
        res = simulate(ctrl, robot=robot, h=h, output_rate=100.0)
        X0 = np.concatenate([res.theta[0], res.dtheta[0]])
        xf = cvodes_run(ctrl, params, params.scaled(1.3), X0, res.t, max_num_steps=50_000)
        err = float(np.max(np.abs(xf[:, :3] - res.theta[1:])))
        print(f"| {c:g} | {hl:.2f} | {err:.2g} rad |")


if __name__ == "__main__":
    main()
