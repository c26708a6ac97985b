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

import numpy as np

from deltactl.simulation.chains import Engine, Inputs, applied, chain_steps, in_pieces, over_samples
from deltactl.simulation.sampled import SampledCompiled, SampledPython

__all__ = ["ENGINES", "make_engine", "Inputs", "applied"]


class ContinuousCompiled(Engine):
    """The law inside the ODE; chunks run as buffered calls of the chained blocks (:func:`in_pieces`)."""

    def _loop(self, k, m):
        def build():
            from deltactl.model.library import BufferedFunction

            f = chain_steps(self.lib, self.controller, k)
            return BufferedFunction(over_samples(f, m, {5, 6, 7, 8, 9}))

        return self.lib.cached(("continuous", self.controller, k, m), build)

    def run(self, S, chunk, d, inputs):
        k, ref = chunk.k, chunk.ref
        mapped = [(ref[:, :-1], 2 * k), (ref[:, 2 * k::2 * k], 1), (d[:, :-1], 2 * k), (d[:, 2 * k::2 * k], 1)]
        shared = [inputs.p, inputs.p_hat, inputs.gains, np.array([self.horizon.h]), np.array([inputs.limit])]
        S, (Xs, us) = in_pieces(lambda n: self._loop(k, n), chunk.samples, S, mapped, shared)
        return S, Xs.T, us.T


class ContinuousPython(Engine):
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


ENGINES = {("continuous", "compiled"): ContinuousCompiled, ("continuous", "python"): ContinuousPython,
           ("sampled", "compiled"): SampledCompiled, ("sampled", "python"): SampledPython}


def make_engine(lib, controller, horizon, engine, sensing=None, tracking=None):
    """The engine for ``plan.mode`` and ``engine`` ("compiled" or "python"); ``sensing`` and
    ``tracking`` (:class:`~deltactl.control.tracking.Tracking`) in sampled mode."""
    cls = ENGINES[(horizon.mode, engine)]
    if horizon.mode == "sampled":
        return cls(lib, controller, horizon, sensing, tracking)
    return cls(lib, controller, horizon)
