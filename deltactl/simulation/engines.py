"""The engines that run a closed loop over one chunk of a horizon: one per (mode, engine).

Every engine has the same small interface.  ``initial(X0, ...)`` makes its loop state
``S`` from the closed-loop state ``X0``; ``run(S, chunk, inputs)`` returns the loop state
after the chunk, the closed-loop state at the end of each output sample ``(samples, nx)``
and the torque requested of the drives at each sample's start ``(samples, 3)`` (the plant
applies it saturated at the torque limit, :func:`applied`).

- ``compiled``: CasADi ``mapaccum`` over the generated ``block_*`` / ``step_*``
  (continuous) or ``control_*`` + ``plant_block`` / ``plant_step`` (sampled), evaluated on
  the numpy buffers directly (:class:`~deltactl.model.library.BufferedFunction`): no Python
  per step and no conversion of the inputs.
- ``python``: a Python loop over the same compiled single steps, the reference
  implementation of the chaining (it checks that the composed loops wire the stage
  times, blocks, periods, sensing and delay right; it is not an independent check of
  the physics or of the laws).

The sampled loop's sensing and timing (encoder, noise, velocity filter, delay) are
those of :class:`deltactl.control.sensing.Sensing`; with ideal sensing the loop state is the
closed-loop state itself.
"""

import dataclasses

import casadi as ca
import numpy as np

from deltactl.contract import BLOCK_STEPS, PARAM_NAMES, REFERENCE_SIZE, state_size

__all__ = ["ENGINES", "make_engine", "Inputs", "applied"]

NP = len(PARAM_NAMES)


@dataclasses.dataclass
class Inputs:
    """What a run feeds every chunk: the vectors, the torque limit and the sensing.

    Attributes
    ----------
    p, p_hat, gains : ndarray
        The robot's and the controllers' parameter vectors, and the gain vector.
    limit : float
        The plant's torque limit (N m, may be ``inf``).
    sensing : deltactl.control.sensing.Sensing or None
        Sampled mode only; None is ideal.
    resolution, pole : float
        The encoder's joint resolution (rad, 0 for exact angles) and the velocity filter's pole.
    """

    p: np.ndarray
    p_hat: np.ndarray
    gains: np.ndarray
    limit: float
    sensing: object = None
    resolution: float = 0.0
    pole: float = 0.0


def applied(u, limit):
    """The torque the plant applies for a requested ``u``: saturated at ``limit``, NaN kept."""
    return np.where(u > limit, limit, np.where(u < -limit, -limit, u))


def _sym(name, rows=1, cols=1):
    return ca.MX.sym(name, rows, cols)


def _chain_steps(lib, controller, k):
    """MX: ``k`` continuous-mode RK4 steps as blocks of BLOCK_STEPS plus single steps."""
    block, step = lib[f"block_{controller}"], lib[f"step_{controller}"]
    X = _sym("X", state_size(controller))
    ref, ref_end = _sym("ref", REFERENCE_SIZE, 2 * k), _sym("ref_end", REFERENCE_SIZE)
    d, d_end = _sym("d", 3, 2 * k), _sym("d_end", 3)
    p, ph, g, h = _sym("p", NP), _sym("p_hat", NP), _sym("gains", step.size1_in(5)), _sym("h")
    lim = _sym("u_limit")
    R, D = ca.horzcat(ref, ref_end), ca.horzcat(d, d_end)
    Xk, u0, j, K = X, None, 0, BLOCK_STEPS
    while j < k:
        if k - j >= K:
            Xk, u = block(Xk, R[:, 2 * j:2 * (j + K)], R[:, 2 * (j + K)], D[:, 2 * j:2 * (j + K)],
                          D[:, 2 * (j + K)], p, ph, g, h, lim)
            j += K
        else:
            Xk, u = step(Xk, R[:, 2 * j:2 * j + 3], D[:, 2 * j:2 * j + 3], p, ph, g, h, lim)
            j += 1
        u0 = u if u0 is None else u0
    return ca.Function(f"sample_{controller}_{k}", [X, ref, ref_end, d, d_end, p, ph, g, h, lim], [Xk, u0])


def _chain_plant(lib, n):
    """MX: ``n`` plant RK4 steps under a held torque, as blocks plus single steps."""
    block, step = lib["plant_block"], lib["plant_step"]
    x, u = _sym("state", 6), _sym("u", 3)
    d, d_end, p, h, lim = _sym("d", 3, 2 * n), _sym("d_end", 3), _sym("p", NP), _sym("h"), _sym("u_limit")
    D = ca.horzcat(d, d_end)
    xk, j, K = x, 0, BLOCK_STEPS
    while j < n:
        if n - j >= K:
            xk = block(xk, u, D[:, 2 * j:2 * (j + K)], D[:, 2 * (j + K)], p, h, lim)
            j += K
        else:
            xk = step(xk, u, D[:, 2 * j:2 * j + 3], p, h, lim)
            j += 1
    return ca.Function(f"plant_{n}", [x, u, d, d_end, p, h, lim], [xk])


def _over_samples(f, m, shared):
    """``f`` chained ``m`` times by mapaccum, its ``shared`` inputs (indices) given once.

    Each sample's share of a mapped input enters the chain as one column (its block of
    columns is contiguous in column-major order, so this is a free reshape): CasADi's
    mapaccum takes time that grows with the number of columns it splits, 0.15 s for
    the study's 2,000 samples of 20 reference columns against 8 ms for one column each.
    """
    mapped = [i for i in range(1, f.n_in()) if i not in shared]
    per = [_sym(f.name_in(i), f.numel_in(i)) if i in mapped else _sym(f.name_in(i), f.size1_in(i), f.size2_in(i))
           for i in range(f.n_in())]
    g = ca.Function(f"{f.name()}_col", per,
                    f(*[ca.reshape(a, f.size1_in(i), f.size2_in(i)) if i in mapped else a for i, a in enumerate(per)]))
    ins = [_sym(f.name_in(i), f.size1_in(i), f.size2_in(i) * (m if i in mapped else 1)) for i in range(f.n_in())]
    args = [ca.reshape(a, f.numel_in(i), m) if i in mapped else ca.repmat(a, 1, m) if i in shared else a
            for i, a in enumerate(ins)]
    outs = g.mapaccum(f"{f.name()}_x{m}", m)(*args)
    return ca.Function(f"{f.name()}_loop{m}", ins, outs)


#: Most samples (continuous) or control periods (sampled) in one compiled call: CasADi's mapaccum
#: builds a chain of up to about 800 in 28 us per sample, but one of 1,000 or more in 150-180 us per
#: sample, so a chunk runs as consecutive calls of one cached chain of this length (and its remainder).
PIECE = 500


def _in_pieces(loop_for, m, x0, mapped, shared, rows=None):
    """Run ``m`` chained samples as calls of at most :data:`PIECE`, each starting where the last ended.

    ``loop_for(n)`` is the compiled chain of ``n`` samples (first input and output: the state);
    ``mapped`` are ``(array, columns per sample)`` pairs sliced per piece, ``shared`` the inputs
    every sample takes whole.  Returns the state after the last sample and the chain's outputs
    over all ``m`` samples, of the state only its first ``rows`` (all by default): a long delay
    queue in the state would otherwise be kept for every sample.
    """
    x, pieces = x0, []
    for start in range(0, m, PIECE):
        n = min(PIECE, m - start)
        outs = loop_for(n)(x, *[a[:, start * w:(start + n) * w] for a, w in mapped], *shared)
        x = outs[0][:, -1].copy()
        pieces.append([outs[0][:rows].copy() if rows else outs[0], *outs[1:]])
    return x, pieces[0] if len(pieces) == 1 else [np.hstack(o) for o in zip(*pieces)]


class _Engine:
    """Common set-up: the library, the controller's name and the horizon's sample structure."""

    def __init__(self, lib, controller, horizon):
        self.lib, self.controller, self.horizon = lib, controller, horizon
        self.nx = state_size(controller)

    def initial(self, X0, ref0, inputs):
        """The loop state at t = 0 (here the closed-loop state itself)."""
        return np.asarray(X0, float)


class ContinuousCompiled(_Engine):
    """The law inside the ODE; chunks run as buffered calls of the chained blocks (:func:`_in_pieces`)."""

    def _loop(self, k, m):
        def build():
            from deltactl.model.library import BufferedFunction

            f = _chain_steps(self.lib, self.controller, k)
            return BufferedFunction(_over_samples(f, m, {5, 6, 7, 8, 9}))

        return self.lib.cached(("continuous", self.controller, k, m), build)

    def run(self, S, chunk, d, inputs):
        k, ref = chunk.k, chunk.ref
        mapped = [(ref[:, :-1], 2 * k), (ref[:, 2 * k::2 * k], 1), (d[:, :-1], 2 * k), (d[:, 2 * k::2 * k], 1)]
        shared = [inputs.p, inputs.p_hat, inputs.gains, np.array([self.horizon.h]), np.array([inputs.limit])]
        S, (Xs, us) = _in_pieces(lambda n: self._loop(k, n), chunk.samples, S, mapped, shared)
        return S, Xs.T, us.T


class ContinuousPython(_Engine):
    """The law inside the ODE; a Python loop over the compiled single steps (reference)."""

    def run(self, S, chunk, d, inputs):
        step, k, h = self.lib[f"step_{self.controller}"], chunk.k, self.horizon.h
        Xs, us = np.empty((chunk.samples, self.nx)), np.empty((chunk.samples, 3))
        X = S
        for j in range(chunk.samples * k):
            X, u = step(X, chunk.ref[:, 2 * j:2 * j + 3], d[:, 2 * j:2 * j + 3], inputs.p, inputs.p_hat,
                        inputs.gains, h, inputs.limit)
            if j % k == 0:
                us[j // k] = np.asarray(u).ravel()
            if j % k == k - 1:
                Xs[j // k] = np.asarray(X).ravel()
        return Xs[-1], Xs, us


class _Sampled(_Engine):
    """The loop state of the sampled mode: ``S = [X, theta_m(prev), v, queue (3 delay)]`` with sensing."""

    def __init__(self, lib, controller, horizon, sensing=None):
        super().__init__(lib, controller, horizon)
        self.sensing = sensing
        self.measured = bool(sensing is not None and sensing.measured)
        self.delay = sensing.delay if sensing is not None else 0

    @property
    def period_s(self):
        """The control period (s)."""
        return self.horizon.n_sub * self.horizon.h

    def initial(self, X0, ref0, inputs):
        parts = [np.asarray(X0, float)]
        if self.measured:  # as if measured a period before, at the initial rate
            th0, dth0 = X0[0:3], X0[3:6]
            parts += [_quantise(th0, inputs.resolution) - self.period_s * dth0, dth0]
        if self.delay:
            u0, _ = self.lib[f"control_{self.controller}"](X0, ref0, inputs.p_hat, inputs.gains)
            parts.append(np.tile(np.asarray(u0).ravel(), self.delay))
        return np.concatenate(parts)

    def noise(self, chunk):
        """The angle noise of a chunk's periods (3, periods), or None without measurement."""
        if not self.measured:
            return None
        n_sub = self.horizon.n_sub  # chunks hold whole periods (Horizon.unit, Horizon.piece)
        return self.sensing.noise_for(chunk.step0 // n_sub, chunk.samples * chunk.k // n_sub)


def _quantise(a, res):
    """``res round(a / res)`` (half up), or ``a`` for ``res = 0``."""
    return np.floor(a / res + 0.5) * res if res > 0 else a


def _period(lib, controller, n_sub, every_step, measured, delay):
    """MX: one control period on the loop state ``S`` (see :class:`_Sampled`).

    The law runs once on the measured (or true) state; its torque joins the delay queue;
    the drives apply the queue's head (saturated by the plant) over ``n_sub`` plant steps;
    the controller's own state follows by Euler.  With ``every_step`` the plant's state
    after each of its steps is returned too (6 x n_sub).
    """
    ctrl, nx = lib[f"control_{controller}"], state_size(controller)
    ns = nx + (6 if measured else 0) + 3 * delay
    S, ref = _sym("S", ns), _sym("ref", REFERENCE_SIZE)
    d, d_end = _sym("d", 3, 2 * n_sub), _sym("d_end", 3)
    p, ph, g, h, lim = _sym("p", NP), _sym("p_hat", NP), _sym("gains", ctrl.size1_in(3)), _sym("h"), _sym("u_limit")
    ins, X, extra = [S, ref, d, d_end], S[0:nx], []
    if measured:
        noise, sense = _sym("noise", 3), _sym("sense", 2)  # sense = [resolution (rad), filter pole]
        res, a = sense[0], sense[1]
        th_n = X[0:3] + noise
        th_m = ca.if_else(res > 0, ca.floor(th_n / res + 0.5) * res, th_n)
        v = a * S[nx + 3:nx + 6] + (1 - a) * (th_m - S[nx:nx + 3]) / (n_sub * h)
        X_seen, extra, ins = ca.vertcat(th_m, v, X[6:]), [th_m, v], ins + [noise]
    else:
        X_seen = X
    u_cmd, dz = ctrl(X_seen, ref, ph, g)
    if delay:
        queue = S[ns - 3 * delay:]
        u_req, extra = queue[0:3], extra + [queue[3:], u_cmd]
    else:
        u_req = u_cmd
    outs = []
    if every_step:
        D = ca.horzcat(d, d_end)
        windows = ca.horzcat(*[D[:, 2 * j:2 * j + 3] for j in range(n_sub)])
        states = lib["plant_step"].mapaccum(n_sub)(X[0:6], u_req, windows, p, h, lim)
        x6, outs = states[:, -1], [states]
    else:
        x6 = _chain_plant(lib, n_sub)(X[0:6], u_req, d, d_end, p, h, lim)
    Xn = ca.vertcat(x6, X[6:] + n_sub * h * dz) if nx > 6 else x6
    ins += [p, ph, g, h, lim] + ([sense] if measured else [])
    return ca.Function(f"period_{controller}_{n_sub}_{int(every_step)}_{int(measured)}_{delay}", ins,
                       [ca.vertcat(Xn, *extra), u_req, *outs])


class SampledCompiled(_Sampled):
    """A zero-order hold at the control rate; chunks run as buffered calls of chained periods.

    When ``k_out`` is a multiple of the control period the output samples fall on period
    ends and the plant runs in blocks; otherwise every plant step's state is returned
    and sampled.
    """

    def _loop(self, periods, every_step):
        n_sub, measured, delay = self.horizon.n_sub, self.measured, self.delay

        def build():
            from deltactl.model.library import BufferedFunction

            f = _period(self.lib, self.controller, n_sub, every_step, measured, delay)
            first_shared = 5 if measured else 4
            shared = set(range(first_shared, f.n_in()))
            return BufferedFunction(_over_samples(f, periods, shared))

        return self.lib.cached(("sampled", self.controller, n_sub, periods, every_step, measured, delay), build)

    def run(self, S, chunk, d, inputs):
        horizon = self.horizon
        n_sub, k = horizon.n_sub, chunk.k
        periods = chunk.samples * k // n_sub
        step2 = 2 * n_sub
        every_step = k % n_sub != 0
        mapped = [(chunk.ref[:, 0:-1:step2 // chunk.stride], 1), (d[:, :-1], step2), (d[:, step2::step2], 1)]
        if self.measured:
            mapped.append((self.noise(chunk), 1))
        shared = [inputs.p, inputs.p_hat, inputs.gains, np.array([horizon.h]), np.array([inputs.limit])]
        if self.measured:
            shared.append(np.array([inputs.resolution, inputs.pole]))
        S_end, out = _in_pieces(lambda n: self._loop(n, every_step), periods, S, mapped, shared, self.nx)
        Xp, up, nx = out[0].T, out[1].T, self.nx
        if not every_step:
            every = k // n_sub
            return S_end, Xp[every - 1::every], up[::every]
        j = np.arange(chunk.samples) * k + k - 1  # the step each output sample ends
        q = j // n_sub
        z_start = np.vstack([np.asarray(S)[None, 6:nx], Xp[:-1, 6:]])  # controller state during each period
        z = np.where((j % n_sub == n_sub - 1)[:, None], Xp[q, 6:], z_start[q])
        Xs = np.hstack([out[2].T[j], z])
        return S_end, Xs, up[(np.arange(chunk.samples) * k) // n_sub]


class SampledPython(_Sampled):
    """A zero-order hold at the control rate; a Python loop over the compiled law and plant steps."""

    def _measure(self, S, noise_j, inputs):
        """The state the law sees, and the loop state's measurement part after this period."""
        nx, T = self.nx, self.period_s
        th_m = _quantise(S[0:3] + noise_j, inputs.resolution)
        v = inputs.pole * S[nx + 3:nx + 6] + (1 - inputs.pole) * (th_m - S[nx:nx + 3]) / T
        return np.concatenate([th_m, v, S[6:nx]]), [th_m, v]

    def run(self, S, chunk, d, inputs):
        horizon, nx = self.horizon, self.nx
        ctrl, plant = self.lib[f"control_{self.controller}"], self.lib["plant_step"]
        n_sub, k, h = horizon.n_sub, chunk.k, horizon.h
        noise = self.noise(chunk)
        Xs, us = np.empty((chunk.samples, nx)), np.empty((chunk.samples, 3))
        S = np.asarray(S, float).copy()
        for j in range(chunk.samples * k):
            if j % n_sub == 0:
                seen, extra = (self._measure(S, noise[:, j // n_sub], inputs) if self.measured else (S[:nx], []))
                u_cmd, dz = (np.asarray(a).ravel() for a in ctrl(seen, chunk.ref_at(2 * j), inputs.p_hat,
                                                                  inputs.gains))
                if self.delay:
                    queue = S[len(S) - 3 * self.delay:]
                    u_req, extra = queue[0:3].copy(), extra + [queue[3:], u_cmd]
                else:
                    u_req = u_cmd
                z_next = S[6:nx] + n_sub * h * dz
            x6 = np.asarray(plant(S[0:6], u_req, d[:, 2 * j:2 * j + 3], inputs.p, h, inputs.limit)).ravel()
            S = np.concatenate([x6, S[6:]])
            if j % n_sub == n_sub - 1:
                S = np.concatenate([x6, z_next, *extra])
            if j % k == 0:
                us[j // k] = u_req
            if j % k == k - 1:
                Xs[j // k] = S[:nx]
        return S, Xs, us


ENGINES = {("continuous", "compiled"): ContinuousCompiled, ("continuous", "python"): ContinuousPython,
           ("sampled", "compiled"): SampledCompiled, ("sampled", "python"): SampledPython}


def make_engine(lib, controller, horizon, engine, sensing=None):
    """The engine for ``plan.mode`` and ``engine`` ("compiled" or "python"); ``sensing`` in sampled mode."""
    cls = ENGINES[(horizon.mode, engine)]
    return cls(lib, controller, horizon, sensing) if horizon.mode == "sampled" else cls(lib, controller, horizon)
