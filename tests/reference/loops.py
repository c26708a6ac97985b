"""Closed loops of the paper's controllers in plain numpy, on the laws of :mod:`reference.laws`.

- :func:`rk4_loop`: the continuous mode as the study runs it: the law inside the ODE,
  evaluated at every stage of a classical RK4 step ``h``.
- :func:`zoh_loop`: the sampled mode: the law once per control period (``n_sub`` RK4
  steps), its torque held over the period, the controller's own state (NN-SMC's W)
  advanced by one Euler step per period.
- :func:`adaptive_loop`: the continuous closed loop by ``scipy.integrate.solve_ivp``
  (DOP853), with a bounded step and a cap on right-hand-side evaluations that raises.

The plant is :meth:`deltactl.Delta.forward_dynamics` of the robot under ``sat(u) + d``
(``sat`` the drive's limit, none by default); the
joint reference is computed here from the platform trajectory by the robot's ``ik``,
``jacobian`` and ``jacobian_dot`` (``theta_d = ik(x_d)``, ``dtheta_d = J^-1 dx_d``,
``ddtheta_d = J^-1 (ddx_d - Jdot dtheta_d)``), not by the runtime's reference code.
Several loops (``specs``: a list of ``(controller, gains)``) run in lockstep so that every
model evaluation is one batched call.
"""

import numpy as np

from deltactl.contract import paper_circle, paper_disturbance

from .ivp import EvaluationCap, solve_ivp_bounded
from .laws import ModelTerms, ctc, nnsmc, smc

__all__ = ["joint_reference", "rk4_loop", "zoh_loop", "adaptive_loop", "EvaluationCap", "initial_state",
           "Run"]

NZ = {"ctc": 0, "smc": 0, "nnsmc": 9}


def joint_reference(robot, t, trajectory=paper_circle):
    """``(ref (N, 9), x_d (N, 3))`` at times ``t``: ``[theta_d, dtheta_d, ddtheta_d]`` per row."""
    t = np.atleast_1d(np.asarray(t, float))
    x, dx, ddx = (np.column_stack(c) for c in trajectory(t))
    th = robot.ik(x).reshape(-1, 3)
    J = robot.jacobian(th).reshape(-1, 3, 3)
    dth = np.linalg.solve(J, dx[..., None])[..., 0]
    Jd = robot.jacobian_dot(th, dth).reshape(-1, 3, 3)
    ddth = np.linalg.solve(J, (ddx - np.einsum("nij,nj->ni", Jd, dth))[..., None])[..., 0]
    return np.hstack([th, dth, ddth]), x


def disturbance(t, scale=1.0):
    """The paper's joint disturbance at times ``t``, (N, 3)."""
    return np.column_stack(paper_disturbance(np.atleast_1d(np.asarray(t, float)), scale))


def initial_state(controller, ref0):
    """Start on the trajectory, network weights zero (``docs/conventions.md``)."""
    return np.concatenate([ref0[0:6], np.zeros(NZ[controller])])


class _Laws:
    """The laws of several loops evaluated together: one batched call per model term, one law per gain set."""

    def __init__(self, model, specs):
        self.model, self.specs = model, specs
        self.sizes = [6 + NZ[c] for c, _ in specs]
        self.offsets = np.cumsum([0] + self.sizes)
        groups = {}
        for k, (c, g) in enumerate(specs):  # loops with the same controller and gains share one law call
            groups.setdefault((c, id(g)), []).append(k)
        self.groups = [(specs[ks[0]][0], specs[ks[0]][1], np.array(ks)) for ks in groups.values()]

    def split(self, Y):
        return [Y[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def __call__(self, Xs, ref):
        """``(u (L, 3), [dz per loop])`` for the loops' states ``Xs`` and one reference sample."""
        theta = np.array([X[0:3] for X in Xs])
        dtheta = np.array([X[3:6] for X in Xs])
        terms = ModelTerms(self.model, theta, dtheta)
        u = np.empty((len(Xs), 3))
        dzs = [np.zeros(0)] * len(Xs)
        for c, g, ks in self.groups:
            t = _Rows(terms, ks)
            if c == "ctc":
                u[ks] = ctc(t, ref, g["Kp"], g["Kd"])
            elif c == "smc":
                u[ks] = smc(t, ref, g["Lambda"], g["Kpd"], g["Ks"], g["arctan_c"])
            else:
                z = np.array([Xs[k][6:15] for k in ks])
                u[ks], dz = nnsmc(t, ref, z, g["Lambda"], g["Kpd"], g["eta"], g["gamma"], g["rbf_width"],
                                  g["rbf_centre"], g["kappa"])
                for k, row in zip(ks, dz):
                    dzs[k] = row
        return u, dzs


class _Rows:
    """Rows ``ks`` of a batch of :class:`ModelTerms`."""

    def __init__(self, terms, ks):
        for name in ("theta", "dtheta", "M", "C", "D", "g"):
            setattr(self, name, getattr(terms, name)[ks])


class Run:
    """One loop's output samples: ``t`` (n,), ``X`` (n, nx) states, ``u`` (n, 3) torques at each sample."""

    def __init__(self, t, X, u):
        self.t, self.X, self.u = t, X, u

    @property
    def theta(self):
        return self.X[:, 0:3]


def _plant(robot, Xs, u, d, limit=np.inf):
    """``[dtheta, ddtheta]`` of every loop's plant under ``clip(u, -lim, lim) + d``, batched."""
    th = np.array([X[0:3] for X in Xs])
    dth = np.array([X[3:6] for X in Xs])
    applied = u if limit == np.inf else np.clip(u, -limit, limit)
    dd = np.asarray(robot.forward_dynamics(th, dth, applied + d)).reshape(-1, 3)
    return [np.concatenate([a, b]) for a, b in zip(dth, dd)]


def _stage_inputs(robot, steps, h, dist_scale):
    t = np.arange(2 * steps + 1) * (h / 2)
    ref, x_d = joint_reference(robot, t)
    return t, ref, disturbance(t, dist_scale), x_d


def _start(specs, ref0, X0):
    if X0 is None:
        return [initial_state(c, ref0) for c, _ in specs]
    return [np.array(X, float) for X in X0]


def rk4_loop(robot, model, specs, duration, h=1e-4, every=1, disturbance_scale=1.0, X0=None,
             limit=np.inf):
    """The continuous mode: classical RK4, the law at every stage. One :class:`Run` per spec.

    ``X0`` (one state per spec) replaces the default start on the trajectory; ``limit`` (N m)
    saturates the law's torque before the disturbance is added.
    """
    steps = int(round(duration / h))
    t, ref, d, _ = _stage_inputs(robot, steps, h, disturbance_scale)
    laws = _Laws(model, specs)
    Xs = _start(specs, ref[0], X0)
    out = [([], [], []) for _ in specs]

    def f(Ys, j):
        u, dz = laws(Ys, ref[j])
        return [np.concatenate([a, b]) for a, b in zip(_plant(robot, Ys, u, d[j], limit), dz)], u

    def record(n, u):
        for o, X, uk in zip(out, Xs, u):
            o[0].append(n * h)
            o[1].append(X.copy())
            o[2].append(np.array(uk))

    for n in range(steps):
        j = 2 * n
        k1, u0 = f(Xs, j)
        if n % every == 0:
            record(n, u0)
        k2, _ = f([X + h / 2 * k for X, k in zip(Xs, k1)], j + 1)
        k3, _ = f([X + h / 2 * k for X, k in zip(Xs, k2)], j + 1)
        k4, _ = f([X + h * k for X, k in zip(Xs, k3)], j + 2)
        Xs = [X + h / 6 * (a + 2 * b + 2 * c + e) for X, a, b, c, e in zip(Xs, k1, k2, k3, k4)]
    if steps % every == 0:
        record(steps, laws(Xs, ref[2 * steps])[0])
    return [Run(np.array(a), np.array(b), np.array(c)) for a, b, c in out]


def zoh_loop(robot, model, specs, duration, h=1e-4, control_rate=1000.0, every=1, disturbance_scale=1.0,
             X0=None, limit=np.inf):
    """The sampled mode: the law held over each control period, W by Euler per period; ``limit``
    as in :func:`rk4_loop`."""
    steps = int(round(duration / h))
    n_sub = int(round(1.0 / (control_rate * h)))
    assert steps % n_sub == 0
    t, ref, d, _ = _stage_inputs(robot, steps, h, disturbance_scale)
    laws = _Laws(model, specs)
    Xs = _start(specs, ref[0], X0)
    out = [([], [], []) for _ in specs]
    u = dz = None
    for n in range(steps + 1):
        if n % n_sub == 0 and n < steps:
            u, dz = laws(Xs, ref[2 * n])
            z_next = [X[6:] + n_sub * h * z for X, z in zip(Xs, dz)]
        if n % every == 0:
            for o, X, uk in zip(out, Xs, u):
                o[0].append(n * h)
                o[1].append(X.copy())
                o[2].append(uk.copy())
        if n == steps:
            break
        j = 2 * n
        x6 = [X[0:6] for X in Xs]
        k1 = _plant(robot, x6, u, d[j], limit)
        k2 = _plant(robot, [x + h / 2 * k for x, k in zip(x6, k1)], u, d[j + 1], limit)
        k3 = _plant(robot, [x + h / 2 * k for x, k in zip(x6, k2)], u, d[j + 1], limit)
        k4 = _plant(robot, [x + h * k for x, k in zip(x6, k3)], u, d[j + 2], limit)
        x6 = [x + h / 6 * (a + 2 * b + 2 * c + e) for x, a, b, c, e in zip(x6, k1, k2, k3, k4)]
        last = (n + 1) % n_sub == 0
        Xs = [np.concatenate([x, zn if last else X[6:]]) for x, X, zn in zip(x6, Xs, z_next)]
    return [Run(np.array(a), np.array(b), np.array(c)) for a, b, c in out]


def adaptive_loop(robot, model, specs, t_eval, rtol=1e-12, atol=1e-12, max_step=1e-3, max_evaluations=200_000,
                  disturbance_scale=1.0):
    """The continuous closed loop by DOP853; raises :class:`EvaluationCap` beyond ``max_evaluations``.

    Returns one :class:`Run` per spec at ``t_eval`` (``u`` is the law at those states).
    """
    t_eval = np.asarray(t_eval, float)
    laws = _Laws(model, specs)
    ref0 = joint_reference(robot, [t_eval[0]])[0][0]
    Y0 = np.concatenate([initial_state(c, ref0) for c, _ in specs])
    def rhs(t, Y):
        Xs = laws.split(Y)
        ref = joint_reference(robot, [t])[0][0]
        u, dz = laws(Xs, ref)
        dX = _plant(robot, Xs, u, disturbance([t], disturbance_scale)[0])
        return np.concatenate([np.concatenate([a, b]) for a, b in zip(dX, dz)])

    sol = solve_ivp_bounded(rhs, (t_eval[0], t_eval[-1]), Y0, method="DOP853", rtol=rtol, atol=atol,
                            max_step=max_step, t_eval=t_eval, max_evaluations=max_evaluations)
    runs = []
    ref, _ = joint_reference(robot, t_eval)
    Ys = sol.y.T
    per = [laws.split(Y) for Y in Ys]
    for k in range(len(specs)):
        X = np.array([p[k] for p in per])
        u = np.array([laws([p[j] for j in range(len(specs))], r)[0][k] for p, r in zip(per, ref)])
        runs.append(Run(t_eval, X, u))
    adaptive_loop.evaluations = sol.nfev
    return runs
