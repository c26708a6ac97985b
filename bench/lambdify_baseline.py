"""Baseline for the benchmark: the CTC closed loop from sympy ``lambdify`` (numpy) functions.

The textbook route without code generation: lambdify the redundant model of
eq. (1) (mass matrix, Coriolis vector, gravity, constraint Jacobian and its
bias), reduce it numerically at every evaluation (``R = [I; -Phi_z^-1
Phi_theta]``), and step RK4 in Python.  Same physics as the compiled model (the
benchmark checks the two trajectories agree), none of its structure.
"""

import numpy as np
import sympy as sp

from derive.lagrangian import leg_angles, leg_model, param_symbols

__all__ = ["LambdifyModel", "lambdify_ctc_loop"]


class LambdifyModel:
    """Numpy functions of the redundant model, for one parameter vector."""

    def __init__(self, p):
        leg = leg_model()
        ps = param_symbols()
        q = sp.Matrix(sp.symbols("q0:12", real=True))
        dq = sp.Matrix(sp.symbols("dq0:12", real=True))
        L1, L2, R, r = ps[0], ps[1], ps[2], ps[3]
        M = sp.zeros(12, 12)
        c = sp.zeros(12, 1)
        g = sp.zeros(12, 1)
        phi = []
        for i, (ca_, sa) in enumerate(leg_angles()):
            idx = [i, 3 + 2 * i, 4 + 2 * i]
            sub = {s: q[k] for s, k in zip(leg.q, idx)}
            sub.update({s: dq[k] for s, k in zip(leg.dq, idx)})
            for a in range(3):
                c[idx[a]] = leg.Cdq[a].subs(sub)
                g[idx[a]] = leg.grad_V[a].subs(sub)
                for b in range(3):
                    M[idx[a], idx[b]] = leg.M[a, b].subs(sub)
            er = sp.Matrix([ca_, sa, 0])
            et = sp.Matrix([-sa, ca_, 0])
            z = sp.Matrix([0, 0, 1])
            u = leg.u.subs(sub)
            ug = u[0] * er + u[1] * et + u[2] * z
            E = R * er + L1 * (sp.cos(q[i]) * er + sp.sin(q[i]) * z)
            phi.append(q[9:12, 0] + r * er - E - L2 * ug)
        for k in range(9, 12):
            M[k, k] = ps[6]
        g[11] = -ps[9] * ps[6]
        phi = sp.Matrix.vstack(*phi)
        Phi = phi.jacobian(q)
        bias = (Phi * dq).jacobian(q) * dq
        vals = dict(zip(ps, p))
        qs, dqs = list(q), list(dq)
        mk = lambda e, *a: sp.lambdify(a, e.subs(vals), "numpy", cse=True)  # noqa: E731
        self.M = mk(M, qs)
        self.c = mk(c, qs, dqs)
        self.g = mk(g, qs)
        self.Phi = mk(Phi, qs)
        self.bias = mk(bias, qs, dqs)
        self.p = dict(zip([str(s) for s in ps], p))

    def coordinates(self, th):
        """q(theta) by the closed-form FK (numpy)."""
        P = self.p
        cs = []
        for i, (c_, s_) in enumerate(leg_angles()):
            er = np.array([float(c_), float(s_), 0.0])
            cs.append((P["R"] - P["r"]) * er + P["L1"] * (np.cos(th[i]) * er + np.sin(th[i]) * np.array([0, 0, 1.0])))
        a, b = cs[1] - cs[0], cs[2] - cs[0]
        n = np.cross(a, b)
        o = np.cross(a @ a * b - b @ b * a, n) / (2 * n @ n)
        x = cs[0] + o + np.sign(n[2]) * np.sqrt((P["L2"] ** 2 - o @ o) / (n @ n)) * n
        psi = []
        for i, (c_, s_) in enumerate(leg_angles()):
            er = np.array([float(c_), float(s_), 0.0])
            et = np.array([-float(s_), float(c_), 0.0])
            E = P["R"] * er + P["L1"] * (np.cos(th[i]) * er + np.sin(th[i]) * np.array([0, 0, 1.0]))
            u = (x + P["r"] * er - E) / P["L2"]
            psi += [np.arctan2(u[2], u @ er), np.arcsin(u @ et)]
        return np.concatenate([th, psi, x])

    def reduced(self, th, dth):
        """M_theta, C_theta dtheta + g_theta at one state."""
        q = self.coordinates(th)
        Phi = np.asarray(self.Phi(q), float)
        R = np.vstack([np.eye(3), -np.linalg.solve(Phi[:, 3:], Phi[:, :3])])
        dq = R @ dth
        M = np.asarray(self.M(q), float)
        qdd_bias = np.concatenate([np.zeros(3), -np.linalg.solve(Phi[:, 3:], np.ravel(self.bias(q, dq)))])
        c = np.ravel(self.c(q, dq))
        g = np.ravel(self.g(q))
        return R.T @ M @ R, R.T @ (M @ qdd_bias + c + g)


def lambdify_ctc_loop(robot, duration, h=1e-4):
    """The paper's CTC closed loop over lambdified numpy functions with a Python RK4 loop.

    Returns (wall time of the loop in s, largest difference of theta from the compiled loop in rad).
    """
    import time

    from deltactl import simulate
    from deltactl.simulation.joint_reference import joint_reference
    from deltactl.simulation.runner import disturbance_torque
    from deltactl.simulation.trajectories import PaperCircle

    p, ph = robot.params, robot.params.scaled(1.3)
    plant, model = LambdifyModel(p.as_vector()), LambdifyModel(ph.as_vector())
    n = round(duration / h)
    t_half = np.arange(2 * n + 1) * h / 2
    ref = joint_reference(robot, PaperCircle(), t_half)
    d = disturbance_torque(t_half)
    Kp, Kd = 100.0, 50.0

    def rhs(x, j):
        th, dth = x[:3], x[3:]
        Mh, bh = model.reduced(th, dth)
        a = ref.ddtheta[j] - Kd * (dth - ref.dtheta[j]) - Kp * (th - ref.theta[j])
        M, b = plant.reduced(th, dth)
        return np.concatenate([dth, np.linalg.solve(M, Mh @ a + bh + d[j] - b)])

    x = np.concatenate([ref.theta[0], ref.dtheta[0]])
    traj = [x]
    t0 = time.perf_counter()
    for k in range(n):
        k1 = rhs(x, 2 * k)
        k2 = rhs(x + h / 2 * k1, 2 * k + 1)
        k3 = rhs(x + h / 2 * k2, 2 * k + 1)
        k4 = rhs(x + h * k3, 2 * k + 2)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        traj.append(x)
    wall = time.perf_counter() - t0
    compiled = simulate("ctc", robot=robot, duration=duration, output_rate=1 / h)
    return wall, float(np.max(np.abs(np.array(traj)[:, :3] - compiled.theta)))
