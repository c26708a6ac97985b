"""The sampled-mode engines: a zero-order hold at the control rate, with the sensing of
:class:`deltactl.control.sensing.Sensing` and the tracking options of
:class:`deltactl.control.tracking.Tracking`.

With ideal sensing and every tracking option off the loop state is the closed-loop state
itself; ``compiled`` chains :func:`_period` by ``mapaccum``, ``python`` loops over the same
compiled law and plant steps (the reference of the chaining).
"""

import casadi as ca
import numpy as np

from deltactl.contract import REFERENCE_SIZE, state_size
from deltactl.simulation.chains import NP, Engine, chain_plant, in_pieces, over_samples, sym

__all__ = ["SampledCompiled", "SampledPython"]


class _Sampled(Engine):
    """The loop state of the sampled mode: ``S = [X, meas (6), queue (3 delay)]`` with sensing.

    ``meas`` is ``[theta_m(prev), v]`` for the velocity filter, or the observer's prediction
    ``[theta, dtheta]`` for this period (:mod:`deltactl.control.tracking`); it is there only
    when the law sees measured angles.
    """

    def __init__(self, lib, controller, horizon, sensing=None, tracking=None):
        super().__init__(lib, controller, horizon)
        self.sensing = sensing
        self.measured = bool(sensing is not None and sensing.measured)
        self.delay = sensing.delay if sensing is not None else 0
        t = tracking
        self.flags = (
            (False, False, False)
            if t is None
            else (t.feedforward == "model", t.prediction == "model", self.measured and t.observer)
        )
        self.look = self.flags[0] or self.flags[1]

    @property
    def period_s(self):
        """The control period (s)."""
        return self.horizon.n_sub * self.horizon.h

    def initial(self, X0, ref0, inputs):
        parts = [np.asarray(X0, float)]
        if self.measured and self.flags[2]:  # the observer starts from the initial state
            parts += [X0[0:3], X0[3:6]]
        elif self.measured:  # as if measured a period before, at the initial rate
            th0, dth0 = X0[0:3], X0[3:6]
            parts += [_quantise(th0, inputs.resolution) - self.period_s * dth0, dth0]
        if self.delay:  # the drives hold the first command (the one of a loop without delay)
            ctrl = self.lib[f"control_{self.controller}"]
            u0 = np.asarray(ctrl(X0, ref0, inputs.p_hat, inputs.gains)[0]).ravel()
            if self.flags[0]:
                z = np.asarray(X0[6 : self.nx], float)
                on = [
                    np.asarray(
                        ctrl(np.concatenate([r[0:6], z]), r, inputs.p_hat, inputs.gains)[0]
                    ).ravel()
                    for r in self._ahead_at(0, 1, 0).T
                ]
                u0 = (on[0] + 4 * on[1] + on[2]) / 6 + u0 - on[0]
            parts.append(np.tile(u0, self.delay))
        return np.concatenate(parts)

    def _ahead_at(self, first_period, periods, delay):
        """The reference (9, 3 periods) at the start, middle and end of each period ``j + delay``
        for the periods ``j`` from ``first_period``; beyond the horizon's end, at its end."""
        from deltactl.simulation.joint_reference import joint_reference

        hz, T = self.horizon, self.period_s
        tau = hz.t0 + (first_period + delay + 0.5 * np.arange(2 * periods + 1)) * T
        tau = np.minimum(tau, hz.t0 + hz.n * hz.h)
        R = joint_reference(hz.robot, hz.trajectory, tau).stacked
        idx = (2 * np.arange(periods)[:, None] + np.arange(3)[None, :]).ravel()
        return np.asfortranarray(R[:, idx])

    def ahead(self, chunk):
        """The reference over the periods the chunk's torques act in (9, 3 periods), or None."""
        if not self.look:
            return None
        n_sub = self.horizon.n_sub
        return self._ahead_at(chunk.step0 // n_sub, chunk.samples * chunk.k // n_sub, self.delay)

    def noise(self, chunk):
        """The angle noise of a chunk's periods (3, periods), or None without measurement."""
        if not self.measured:
            return None
        n_sub = self.horizon.n_sub  # chunks hold whole periods (Horizon.unit, Horizon.piece)
        return self.sensing.noise_for(chunk.step0 // n_sub, chunk.samples * chunk.k // n_sub)


def _quantise(a, res):
    """``res round(a / res)`` (half up), or ``a`` for ``res = 0``."""
    return np.floor(a / res + 0.5) * res if res > 0 else a


def _model_steps(lib, n_sub):
    """MX: the controllers' model over one period under a held torque (no disturbance)."""
    f = chain_plant(lib, n_sub)
    x, u, ph, h, lim = sym("state", 6), sym("u", 3), sym("p_hat", NP), sym("h"), sym("u_limit")
    zeros = ca.DM.zeros(3, 2 * n_sub)
    return ca.Function(
        f"model_{n_sub}", [x, u, ph, h, lim], [f(x, u, zeros, ca.DM.zeros(3), ph, h, lim)]
    )


def _estimate(S, nx, n_sub, h, obs):
    """MX: the estimate ``[theta, dtheta]`` the law starts from, with the measurement part of
    ``S`` after the period (the filter's; the observer's is its prediction, made later) and the
    inputs it takes: ``noise`` (3), ``sense`` (2) and with the observer its gain ``obs`` (2)."""
    X = S[0:nx]
    noise, sense = sym("noise", 3), sym("sense", 2)  # sense = [resolution (rad), filter pole]
    res, a = sense[0], sense[1]
    th_n = X[0:3] + noise
    th_m = ca.if_else(res > 0, ca.floor(th_n / res + 0.5) * res, th_n)
    if obs:
        gain = sym("obs", 2)  # the observer's gain (k_theta, k_dtheta)
        prior = S[nx : nx + 6]
        innov = th_m - prior[0:3]
        est = ca.vertcat(prior[0:3] + gain[0] * innov, prior[3:6] + gain[1] * innov)
        return est, [], [noise], [sense, gain]
    v = a * S[nx + 3 : nx + 6] + (1 - a) * (th_m - S[nx : nx + 3]) / (n_sub * h)
    return ca.vertcat(th_m, v), [th_m, v], [noise], [sense]


def _command(ctrl, model, est, z, ref, ahead, queue, model_args, flags):
    """MX: ``(u_cmd, dz, the first predicted state or None)`` from the estimate ``est`` at
    ``t_j`` (see :mod:`deltactl.control.tracking`); ``model_args`` are ``(p_hat, gains, h,
    u_limit)``."""
    ff, pred, _ = flags
    ph, g, h, lim = model_args
    delay = queue.numel() // 3 if queue is not None else 0
    x_at, ref_at, first = est, ref, None
    if pred and delay:
        for i in range(delay):
            x_at = model(x_at, queue[3 * i : 3 * i + 3], ph, h, lim)
            first = x_at if first is None else first
        ref_at = ahead[:, 0]
    u_law, dz = ctrl(ca.vertcat(x_at, z), ref_at, ph, g)
    if not ff:
        return u_law, dz, first
    on_ref = [ctrl(ca.vertcat(ahead[0:6, i], z), ahead[:, i], ph, g)[0] for i in range(3)]
    u_ff = (on_ref[0] + 4 * on_ref[1] + on_ref[2]) / 6
    base = on_ref[0] if pred and delay else ctrl(ca.vertcat(ref[0:6], z), ref, ph, g)[0]
    return u_ff + u_law - base, dz, first


def _period(lib, controller, n_sub, every_step, measured, delay, flags=(False, False, False)):
    """MX: one control period on the loop state ``S`` (see :class:`_Sampled`).

    The law runs once on the measured (or true) state; its torque joins the delay queue;
    the drives apply the queue's head (saturated by the plant) over ``n_sub`` plant steps;
    the controller's own state follows by Euler.  With ``every_step`` the plant's state
    after each of its steps is returned too (6 x n_sub).  ``flags`` are the
    :class:`~deltactl.control.tracking.Tracking` options ``(feedforward, prediction,
    observer)``: with the first two the period takes ``ahead`` (9 x 3), the reference at the
    start, middle and end of the period its torque acts in; with the observer ``obs`` (2), its
    gain, and the measurement part of ``S`` is the observer's prediction for this period.
    """
    obs = flags[2]
    ctrl, nx = lib[f"control_{controller}"], state_size(controller)
    ns = nx + (6 if measured else 0) + 3 * delay
    S, ref = sym("S", ns), sym("ref", REFERENCE_SIZE)
    d, d_end = sym("d", 3, 2 * n_sub), sym("d_end", 3)
    p, ph, g = sym("p", NP), sym("p_hat", NP), sym("gains", ctrl.size1_in(3))
    h, lim = sym("h"), sym("u_limit")
    ins, X, extra, last = [S, ref, d, d_end], S[0:nx], [], []
    if measured:
        est, extra, more, last = _estimate(S, nx, n_sub, h, obs)
        ins += more
    else:
        est = X[0:6]
    ahead = sym("ahead", REFERENCE_SIZE, 3) if flags[0] or flags[1] else None
    ins += [ahead] if ahead is not None else []
    queue = S[ns - 3 * delay :] if delay else None
    model = _model_steps(lib, n_sub) if (flags[1] and delay) or obs else None
    u_cmd, dz, first = _command(ctrl, model, est, X[6:], ref, ahead, queue, (ph, g, h, lim), flags)
    u_req = queue[0:3] if delay else u_cmd
    if obs:
        extra = [first if first is not None else model(est, u_req, ph, h, lim)]
    if delay:
        extra = extra + [queue[3:], u_cmd]
    outs = []
    if every_step:
        D = ca.horzcat(d, d_end)
        windows = ca.horzcat(*[D[:, 2 * j : 2 * j + 3] for j in range(n_sub)])
        states = lib["plant_step"].mapaccum(n_sub)(X[0:6], u_req, windows, p, h, lim)
        x6, outs = states[:, -1], [states]
    else:
        x6 = chain_plant(lib, n_sub)(X[0:6], u_req, d, d_end, p, h, lim)
    Xn = ca.vertcat(x6, X[6:] + n_sub * h * dz) if nx > 6 else x6
    ins += [p, ph, g, h, lim] + last
    tag = "".join("1" if f else "0" for f in flags)
    return ca.Function(
        f"period_{controller}_{n_sub}_{int(every_step)}_{int(measured)}_{delay}_{tag}",
        ins,
        [ca.vertcat(Xn, *extra), u_req, *outs],
    )


class SampledCompiled(_Sampled):
    """A zero-order hold at the control rate; chunks run as buffered calls of chained periods.

    When ``k_out`` is a multiple of the control period the output samples fall on period
    ends and the plant runs in blocks; otherwise every plant step's state is returned
    and sampled.
    """

    def _loop(self, periods, every_step):
        n_sub, measured, delay, flags = self.horizon.n_sub, self.measured, self.delay, self.flags

        def build():
            from deltactl.model.library import BufferedFunction

            f = _period(self.lib, self.controller, n_sub, every_step, measured, delay, flags)
            first_shared = 4 + int(measured) + int(self.look)
            shared = set(range(first_shared, f.n_in()))
            return BufferedFunction(over_samples(f, periods, shared))

        key = ("sampled", self.controller, n_sub, periods, every_step, measured, delay)
        return self.lib.cached(key if flags == (False, False, False) else key + flags, build)

    def run(self, S, chunk, d, inputs):
        horizon = self.horizon
        n_sub, k = horizon.n_sub, chunk.k
        periods = chunk.samples * k // n_sub
        step2 = 2 * n_sub
        every_step = k % n_sub != 0
        mapped = [
            (chunk.ref[:, 0 : -1 : step2 // chunk.stride], 1),
            (d[:, :-1], step2),
            (d[:, step2::step2], 1),
        ]
        if self.measured:
            mapped.append((self.noise(chunk), 1))
        if self.look:
            mapped.append((self.ahead(chunk), 3))
        shared = [
            inputs.p,
            inputs.p_hat,
            inputs.gains,
            np.array([horizon.h]),
            np.array([inputs.limit]),
        ]
        if self.measured:
            shared.append(np.array([inputs.resolution, inputs.pole]))
            if self.flags[2]:
                shared.append(np.asarray(inputs.observer_gain, float))
        S_end, out = in_pieces(
            lambda n: self._loop(n, every_step), periods, S, mapped, shared, self.nx
        )
        Xp, up, nx = out[0].T, out[1].T, self.nx
        if not every_step:
            every = k // n_sub
            return S_end, Xp[every - 1 :: every], up[::every]
        j = np.arange(chunk.samples) * k + k - 1  # the step each output sample ends
        q = j // n_sub
        z_start = np.vstack(
            [np.asarray(S)[None, 6:nx], Xp[:-1, 6:]]
        )  # controller state during each period
        z = np.where((j % n_sub == n_sub - 1)[:, None], Xp[q, 6:], z_start[q])
        Xs = np.hstack([out[2].T[j], z])
        return S_end, Xs, up[(np.arange(chunk.samples) * k) // n_sub]


class SampledPython(_Sampled):
    """A zero-order hold at the control rate; a Python loop over the compiled law and plant
    steps."""

    def _measure(self, S, noise_j, inputs):
        """The state the law sees, and the loop state's measurement part after this period."""
        nx, T = self.nx, self.period_s
        th_m = _quantise(S[0:3] + noise_j, inputs.resolution)
        if self.flags[2]:
            prior, (k1, k2) = S[nx : nx + 6], inputs.observer_gain
            innov = th_m - prior[0:3]
            return np.concatenate([prior[0:3] + k1 * innov, prior[3:6] + k2 * innov, S[6:nx]]), []
        v = inputs.pole * S[nx + 3 : nx + 6] + (1 - inputs.pole) * (th_m - S[nx : nx + 3]) / T
        return np.concatenate([th_m, v, S[6:nx]]), [th_m, v]

    def _command(self, seen, S, ref, ahead, inputs):
        """``(u_cmd, dz, the torque applied this period, the measurement part after it)``."""
        ctrl, nx, (ff, pred, obs) = self.lib[f"control_{self.controller}"], self.nx, self.flags
        h, lim, ph, g = self.horizon.h, inputs.limit, inputs.p_hat, inputs.gains
        model = self.lib.cached(
            ("model_steps", self.horizon.n_sub), lambda: _model_steps(self.lib, self.horizon.n_sub)
        )

        def law(X, r):
            return [np.asarray(a).ravel() for a in ctrl(X, r, ph, g)]

        z, est = seen[6:nx], seen[0:6]
        queue = S[len(S) - 3 * self.delay :] if self.delay else None
        x_at, ref_at, first = est, ref, None
        if pred and self.delay:
            for i in range(self.delay):
                x_at = np.asarray(model(x_at, queue[3 * i : 3 * i + 3], ph, h, lim)).ravel()
                first = x_at if first is None else first
            ref_at = ahead[:, 0]
        u_cmd, dz = law(np.concatenate([x_at, z]), ref_at)
        if ff:
            on = [law(np.concatenate([ahead[0:6, i], z]), ahead[:, i])[0] for i in range(3)]
            base = on[0] if pred and self.delay else law(np.concatenate([ref[0:6], z]), ref)[0]
            u_cmd = (on[0] + 4 * on[1] + on[2]) / 6 + u_cmd - base
        u_req = queue[0:3].copy() if self.delay else u_cmd
        extra = []
        if obs:
            extra = [
                first if first is not None else np.asarray(model(est, u_req, ph, h, lim)).ravel()
            ]
        return u_cmd, dz, u_req, extra

    def run(self, S, chunk, d, inputs):
        horizon, nx = self.horizon, self.nx
        plant = self.lib["plant_step"]
        n_sub, k, h = horizon.n_sub, chunk.k, horizon.h
        noise, ahead = self.noise(chunk), self.ahead(chunk)
        Xs, us = np.empty((chunk.samples, nx)), np.empty((chunk.samples, 3))
        S = np.asarray(S, float).copy()
        for j in range(chunk.samples * k):
            if j % n_sub == 0:
                q = j // n_sub
                seen, extra = (
                    self._measure(S, noise[:, q], inputs) if self.measured else (S[:nx], [])
                )
                u_cmd, dz, u_req, more = self._command(
                    seen,
                    S,
                    chunk.ref_at(2 * j),
                    None if ahead is None else ahead[:, 3 * q : 3 * q + 3],
                    inputs,
                )
                extra = extra + more
                if self.delay:
                    queue = S[len(S) - 3 * self.delay :]
                    extra = extra + [queue[3:], u_cmd]
                z_next = S[6:nx] + n_sub * h * dz
            x6 = np.asarray(
                plant(S[0:6], u_req, d[:, 2 * j : 2 * j + 3], inputs.p, h, inputs.limit)
            ).ravel()
            S = np.concatenate([x6, S[6:]])
            if j % n_sub == n_sub - 1:
                S = np.concatenate([x6, z_next, *extra])
            if j % k == 0:
                us[j // k] = u_req
            if j % k == k - 1:
                Xs[j // k] = S[:nx]
        return S, Xs, us
