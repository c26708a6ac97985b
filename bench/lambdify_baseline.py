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

__all__ = ["LambdifyModel"]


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
