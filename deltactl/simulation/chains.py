"""The pieces the engines are built from: the MX chains of RK4 steps and plant steps, their
``mapaccum`` over the samples of a chunk, the calls in pieces, and what every run feeds them.

Both the continuous engines (:mod:`deltactl.simulation.engines`) and the sampled ones
(:mod:`deltactl.simulation.sampled`) compose these from the generated functions.
"""

import dataclasses

import casadi as ca
import numpy as np

from deltactl.contract import BLOCK_STEPS, PARAM_NAMES, REFERENCE_SIZE, state_size

__all__ = [
    "Inputs",
    "applied",
    "sym",
    "chain_steps",
    "chain_plant",
    "over_samples",
    "in_pieces",
    "Engine",
    "PIECE",
    "NP",
]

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
    tracking : deltactl.control.tracking.Tracking or None
        Sampled mode only; None: every option off.
    observer_gain : ndarray or None
        The observer's ``(k_theta, k_dtheta)`` when it is on.
    """

    p: np.ndarray
    p_hat: np.ndarray
    gains: np.ndarray
    limit: float
    sensing: object = None
    resolution: float = 0.0
    pole: float = 0.0
    tracking: object = None
    observer_gain: object = None


def applied(u, limit):
    """The torque the plant applies for a requested ``u``: saturated at ``limit``, NaN kept."""
    return np.where(u > limit, limit, np.where(u < -limit, -limit, u))


def sym(name, rows=1, cols=1):
    return ca.MX.sym(name, rows, cols)


def chain_steps(lib, controller, k):
    """MX: ``k`` continuous-mode RK4 steps as blocks of BLOCK_STEPS plus single steps."""
    block, step = lib[f"block_{controller}"], lib[f"step_{controller}"]
    X = sym("X", state_size(controller))
    ref, ref_end = sym("ref", REFERENCE_SIZE, 2 * k), sym("ref_end", REFERENCE_SIZE)
    d, d_end = sym("d", 3, 2 * k), sym("d_end", 3)
    p, ph, g, h = sym("p", NP), sym("p_hat", NP), sym("gains", step.size1_in(5)), sym("h")
    lim = sym("u_limit")
    R, D = ca.horzcat(ref, ref_end), ca.horzcat(d, d_end)
    Xk, u0, j, K = X, None, 0, BLOCK_STEPS
    while j < k:
        if k - j >= K:
            Xk, u = block(
                Xk,
                R[:, 2 * j : 2 * (j + K)],
                R[:, 2 * (j + K)],
                D[:, 2 * j : 2 * (j + K)],
                D[:, 2 * (j + K)],
                p,
                ph,
                g,
                h,
                lim,
            )
            j += K
        else:
            Xk, u = step(Xk, R[:, 2 * j : 2 * j + 3], D[:, 2 * j : 2 * j + 3], p, ph, g, h, lim)
            j += 1
        u0 = u if u0 is None else u0
    return ca.Function(
        f"sample_{controller}_{k}", [X, ref, ref_end, d, d_end, p, ph, g, h, lim], [Xk, u0]
    )


def chain_plant(lib, n):
    """MX: ``n`` plant RK4 steps under a held torque, as blocks plus single steps."""
    block, step = lib["plant_block"], lib["plant_step"]
    x, u = sym("state", 6), sym("u", 3)
    d, d_end, p, h, lim = (
        sym("d", 3, 2 * n),
        sym("d_end", 3),
        sym("p", NP),
        sym("h"),
        sym("u_limit"),
    )
    D = ca.horzcat(d, d_end)
    xk, j, K = x, 0, BLOCK_STEPS
    while j < n:
        if n - j >= K:
            xk = block(xk, u, D[:, 2 * j : 2 * (j + K)], D[:, 2 * (j + K)], p, h, lim)
            j += K
        else:
            xk = step(xk, u, D[:, 2 * j : 2 * j + 3], p, h, lim)
            j += 1
    return ca.Function(f"plant_{n}", [x, u, d, d_end, p, h, lim], [xk])


def over_samples(f, m, shared):
    """``f`` chained ``m`` times by mapaccum, its ``shared`` inputs (indices) given once.

    Each sample's share of a mapped input enters the chain as one column (its block of
    columns is contiguous in column-major order, so this is a free reshape): CasADi's
    mapaccum takes time that grows with the number of columns it splits, 0.15 s for
    the study's 2,000 samples of 20 reference columns against 8 ms for one column each.
    """
    mapped = [i for i in range(1, f.n_in()) if i not in shared]
    per = [
        sym(f.name_in(i), f.numel_in(i))
        if i in mapped
        else sym(f.name_in(i), f.size1_in(i), f.size2_in(i))
        for i in range(f.n_in())
    ]
    g = ca.Function(
        f"{f.name()}_col",
        per,
        f(
            *[
                ca.reshape(a, f.size1_in(i), f.size2_in(i)) if i in mapped else a
                for i, a in enumerate(per)
            ]
        ),
    )
    ins = [
        sym(f.name_in(i), f.size1_in(i), f.size2_in(i) * (m if i in mapped else 1))
        for i in range(f.n_in())
    ]
    args = [
        ca.reshape(a, f.numel_in(i), m) if i in mapped else ca.repmat(a, 1, m) if i in shared else a
        for i, a in enumerate(ins)
    ]
    outs = g.mapaccum(f"{f.name()}_x{m}", m)(*args)
    return ca.Function(f"{f.name()}_loop{m}", ins, outs)


#: Most samples (continuous) or control periods (sampled) in one compiled call: CasADi's
#: mapaccum builds a chain of up to about 800 in 28 us per sample, but one of 1,000 or more in
#: 150-180 us per sample, so a chunk runs as consecutive calls of one cached chain of this
#: length (and its remainder).
PIECE = 500


def in_pieces(loop_for, m, x0, mapped, shared, rows=None):
    """Run ``m`` chained samples as calls of at most :data:`PIECE`, each from where the last ended.

    ``loop_for(n)`` is the compiled chain of ``n`` samples (first input and output: the state);
    ``mapped`` are ``(array, columns per sample)`` pairs sliced per piece, ``shared`` the inputs
    every sample takes whole.  Returns the state after the last sample and the chain's outputs
    over all ``m`` samples, of the state only its first ``rows`` (all by default): a long delay
    queue in the state would otherwise be kept for every sample.
    """
    x, pieces = x0, []
    for start in range(0, m, PIECE):
        n = min(PIECE, m - start)
        outs = loop_for(n)(x, *[a[:, start * w : (start + n) * w] for a, w in mapped], *shared)
        x = outs[0][:, -1].copy()
        pieces.append([outs[0][:rows].copy() if rows else outs[0], *outs[1:]])
    return x, pieces[0] if len(pieces) == 1 else [np.hstack(o) for o in zip(*pieces)]


class Engine:
    """Common set-up: the library, the controller's name and the horizon's sample structure."""

    def __init__(self, lib, controller, horizon):
        self.lib, self.controller, self.horizon = lib, controller, horizon
        self.nx = state_size(controller)

    def initial(self, X0, ref0, inputs):
        """The loop state at t = 0 (here the closed-loop state itself)."""
        return np.asarray(X0, float)
