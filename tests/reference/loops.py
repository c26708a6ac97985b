"""Closed loops of the paper's controllers in plain numpy, on the laws of :mod:`reference.laws`.

- :func:`rk4_loop`: the continuous mode as the study runs it: the law inside the ODE,
  evaluated at every stage of a classical RK4 step ``h``.
- :func:`zoh_loop`: the sampled mode: the law once per control period (``n_sub`` RK4
  steps), its torque held over the period, the controller's own state (NN-SMC's W)
  advanced by one Euler step per period.
- :func:`adaptive_loop`: the continuous closed loop by ``scipy.integrate.solve_ivp``
  (DOP853), with a bounded step and a cap on right-hand-side evaluations that raises.

The plant is the compiled function of :meth:`deltactl.Delta.forward_dynamics` (evaluated by
:mod:`reference.compiled`, the method's values bit for bit) under ``sat(u) + d`` (``sat`` the
drive's limit, none by default); the joint reference is computed here from the platform
trajectory by the robot's ``ik``, ``jacobian`` and ``jacobian_dot`` (``theta_d = ik(x_d)``,
``dtheta_d = J^-1 dx_d``, ``ddtheta_d = J^-1 (ddx_d - Jdot dtheta_d)``), not by the runtime's
reference code.
Several loops (``specs``: a list of ``(controller, gains)``) run in lockstep so that every
model evaluation is one batched call.
"""

import numpy as np

from deltactl.contract import paper_circle, paper_disturbance

from .compiled import evaluate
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


def _padded(n):
    """The batch length the model is called with for ``n`` loops: the next power of two.

    Padding the batch (repeating its last row) gives the model terms the batch lengths
    ``Delta`` runs as one map each, so their arrays, and numpy's rounding in the laws on them,
    are those of the robot's methods.  Each row is evaluated by the same compiled code
    whatever the batch, so the padding changes no value.
    """
    return 1 << max(n - 1, 0).bit_length()


def _rows_of(ks):
    """Row indices ``ks`` as a slice when they are consecutive (a view, not a copy)."""
    if ks == list(range(ks[0], ks[-1] + 1)):
        return slice(ks[0], ks[-1] + 1)
    return np.array(ks)


def _pad(a, n):
    return a if len(a) == n else np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)])


class _Laws:
    """The laws of several loops evaluated together: one batched call per model term, one law per
    gain set.  The loops' states are the rows of one array (L, 15), zero beyond a loop's size."""

    def __init__(self, model, specs):
        self.model, self.specs = model, specs
        self.sizes = [6 + NZ[c] for c, _ in specs]
        self.offsets = np.cumsum([0] + self.sizes)
        self.n, self.n_pad = len(specs), _padded(len(specs))
        groups = {}
        for k, (c, g) in enumerate(specs):  # loops with the same controller and gains share one law call
            values = tuple((name, np.asarray(v, float).tobytes()) for name, v in sorted(g.items()))
            key = (c, values)
            groups.setdefault(key, []).append(k)
        self.groups = [(specs[ks[0]][0], specs[ks[0]][1], _rows_of(ks)) for ks in groups.values()]

    def split(self, Y):
        return [Y[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def stack(self, Xs):
        """The rows (L, 15) of the loops' states ``Xs`` (one array per loop)."""
        Y = np.zeros((self.n, 15))
        for k, X in enumerate(Xs):
            Y[k, :len(X)] = X
        return Y

    def unstack(self, Y):
        return [Y[k, :m] for k, m in enumerate(self.sizes)]

    def __call__(self, Y, ref):
        """``(u (L, 3), dz (L, 9))`` for the loops' states ``Y`` (L, 15) and one reference."""
        n = self.n_pad
        terms = ModelTerms(self.model, _pad(Y[:, 0:3], n), _pad(Y[:, 3:6], n))
        u = np.empty((self.n, 3))
        dz = np.zeros((self.n, 9))
        for c, g, ks in self.groups:
            t = _Rows(terms, ks)
            if c == "ctc":
                u[ks] = ctc(t, ref, g["Kp"], g["Kd"])
            elif c == "smc":
                u[ks] = smc(t, ref, g["Lambda"], g["Kpd"], g["Ks"], g["arctan_c"])
            else:
                u[ks], dz[ks] = nnsmc(t, ref, Y[ks, 6:15], g["Lambda"], g["Kpd"], g["eta"],
                                      g["gamma"], g["rbf_width"], g["rbf_centre"], g["kappa"])
        return u, dz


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


def _plant(robot, x6, u, d, limit=np.inf):
    """``[dtheta, ddtheta]`` (L, 6) of every loop's plant (rows of ``x6``) under
    ``clip(u, -lim, lim) + d``, batched: ``robot.forward_dynamics``'s compiled function, one
    call (:func:`reference.compiled.evaluate`, the method's values bit for bit)."""
    n = len(x6)
    applied = u if limit == np.inf else np.clip(u, -limit, limit)
    m = _padded(n)
    dd = evaluate(robot, "forward_dynamics", _pad(x6[:, 0:3], m), _pad(x6[:, 3:6], m),
                  _pad(applied + d, m))[0]
    return np.hstack([x6[:, 3:6], dd.reshape(-1, 3)[:n]])


def _stage_inputs(robot, steps, h, dist_scale):
    t = np.arange(2 * steps + 1) * (h / 2)
    ref, x_d = joint_reference(robot, t)
    return t, ref, disturbance(t, dist_scale), x_d


def _start(specs, ref0, X0):
    if X0 is None:
        return [initial_state(c, ref0) for c, _ in specs]
    return [np.array(X, float) for X in X0]


def _runs(laws, t, Xs, u):
    """One :class:`Run` per loop from the recorded rows: ``Xs`` (n, L, 15), ``u`` (n, L, 3)."""
    Xs, u = np.array(Xs), np.array(u)
    return [Run(t, Xs[:, k, :m], u[:, k]) for k, m in enumerate(laws.sizes)]


def rk4_loop(robot, model, specs, duration, h=1e-4, every=1, disturbance_scale=1.0, X0=None,
             limit=np.inf):
    """The continuous mode: classical RK4, the law at every stage. One :class:`Run` per spec.

    ``X0`` (one state per spec) replaces the default start on the trajectory; ``limit`` (N m)
    saturates the law's torque before the disturbance is added.
    """
    steps = int(round(duration / h))
    t, ref, d, _ = _stage_inputs(robot, steps, h, disturbance_scale)
    laws = _Laws(model, specs)
    Y = laws.stack(_start(specs, ref[0], X0))
    ts, rec_X, rec_u = [], [], []

    def f(Y, j):
        u, dz = laws(Y, ref[j])
        return np.hstack([_plant(robot, Y[:, 0:6], u, d[j], limit), dz]), u

    h2, h6 = h / 2, h / 6
    for n in range(steps):
        j = 2 * n
        k1, u0 = f(Y, j)
        if n % every == 0:
            ts.append(n * h)
            rec_X.append(Y)
            rec_u.append(u0)
        k2, _ = f(Y + h2 * k1, j + 1)
        k3, _ = f(Y + h2 * k2, j + 1)
        k4, _ = f(Y + h * k3, j + 2)
        Y = Y + h6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if steps % every == 0:
        ts.append(steps * h)
        rec_X.append(Y)
        rec_u.append(laws(Y, ref[2 * steps])[0])
    return _runs(laws, np.array(ts), rec_X, rec_u)


def zoh_loop(robot, model, specs, duration, h=1e-4, control_rate=1000.0, every=1, disturbance_scale=1.0,
             X0=None, limit=np.inf):
    """The sampled mode: the law held over each control period, W by Euler per period; ``limit``
    as in :func:`rk4_loop`."""
    steps = int(round(duration / h))
    n_sub = int(round(1.0 / (control_rate * h)))
    assert steps % n_sub == 0
    t, ref, d, _ = _stage_inputs(robot, steps, h, disturbance_scale)
    laws = _Laws(model, specs)
    Y = laws.stack(_start(specs, ref[0], X0))
    ts, rec_X, rec_u = [], [], []
    u = z_next = None
    h2, h6 = h / 2, h / 6
    for n in range(steps + 1):
        if n % n_sub == 0 and n < steps:
            u, dz = laws(Y, ref[2 * n])
            z_next = Y[:, 6:] + n_sub * h * dz
        if n % every == 0:
            ts.append(n * h)
            rec_X.append(Y)
            rec_u.append(u)
        if n == steps:
            break
        j = 2 * n
        x6 = Y[:, 0:6]
        k1 = _plant(robot, x6, u, d[j], limit)
        k2 = _plant(robot, x6 + h2 * k1, u, d[j + 1], limit)
        k3 = _plant(robot, x6 + h2 * k2, u, d[j + 1], limit)
        k4 = _plant(robot, x6 + h * k3, u, d[j + 2], limit)
        x6 = x6 + h6 * (k1 + 2 * k2 + 2 * k3 + k4)
        last = (n + 1) % n_sub == 0
        Y = np.hstack([x6, z_next if last else Y[:, 6:]])
    return _runs(laws, np.array(ts), rec_X, rec_u)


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
        S = laws.stack(laws.split(Y))
        ref = joint_reference(robot, [t])[0][0]
        u, dz = laws(S, ref)
        dX = np.hstack([_plant(robot, S[:, 0:6], u, disturbance([t], disturbance_scale)[0]), dz])
        return np.concatenate(laws.unstack(dX))

    sol = solve_ivp_bounded(rhs, (t_eval[0], t_eval[-1]), Y0, method="DOP853", rtol=rtol, atol=atol,
                            max_step=max_step, t_eval=t_eval, max_evaluations=max_evaluations)
    ref, _ = joint_reference(robot, t_eval)
    per = [laws.stack(laws.split(Y)) for Y in sol.y.T]
    u = np.array([laws(S, r)[0] for S, r in zip(per, ref)])
    runs = _runs(laws, t_eval, per, u)
    adaptive_loop.evaluations = sol.nfev
    return runs
