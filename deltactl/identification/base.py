"""The base parameters: which combinations of the regressor parameters the joint torques identify.

``u = Y(theta, dtheta, ddtheta) pi`` with the eight regressor parameters ``pi`` of
:data:`deltactl.contract.REGRESSOR_NAMES`; stacked over many states, ``Y`` has rank 6,
not 8: ``I1`` and ``N^2 J_m`` act on the same axis, and the rod pair is equivalent to
two end masses ``m2/2`` plus the rotational inertia ``I2 - m2 L2^2/4``.  The contract
names the six combinations (:data:`deltactl.contract.BASE_PARAMETERS`,
``beta = base_matrix(L1, L2) @ pi``); :func:`base_analysis` confirms them for a given
robot numerically: the rank of the stacked regressor by QR with column pivoting, its
singular values (columns normalised, so that units do not matter) and the gap between
the sixth and the seventh, and that the null space of ``Y`` is that of ``B`` (so every
``pi`` with the same ``B pi`` gives the same torques, and ``Y = Y_base B``).
"""

import dataclasses

import numpy as np

from deltactl.contract import BASE_NAMES, BASE_PARAMETERS, REGRESSOR_NAMES, base_matrix

__all__ = ["BaseAnalysis", "base_analysis", "combinations", "regressor_rows", "evaluate", "workspace_states",
           "RANK_TOLERANCE", "CHUNK"]

#: Columns per compiled call (batches are padded to a multiple, so one mapped function serves every length).
CHUNK = 1024
#: Relative size ``|R_kk| / |R_00|`` below which QR with pivoting counts a column as dependent.
RANK_TOLERANCE = 1e-8


def evaluate(robot, name, *cols):
    """The compiled function ``name`` of ``robot`` at ``N`` samples: each output as (N, rows, k).

    Parameters
    ----------
    robot : deltactl.Delta
    name : str
        A compiled function whose inputs are 3-vectors followed by ``p``.
    *cols : (N, 3) arrays
        The state inputs, one row per sample.

    Returns
    -------
    list of ndarray
        One (N, rows, cols) array per output (a vector output has ``cols = 1``).
    """
    cols = [np.asarray(c, float) for c in cols]
    n = len(cols[0])
    m = min(CHUNK, max(1, n))
    f = robot.library.mapped(name, m)
    pad = (-n) % m
    result = None
    for k in range(0, n + pad, m):  # each block straight into the result: no second copy of the whole
        blk = [c[k:k + m] for c in cols]  # the last block padded with its last row
        blk = [np.vstack([c, np.repeat(c[-1:], m - len(c), axis=0)]) if len(c) < m else c for c in blk]
        res = f(*[np.ascontiguousarray(c.T) for c in blk], robot.params.as_vector())
        blocks = [np.asarray(o) for o in (res if isinstance(res, (tuple, list)) else [res])]
        if result is None:
            result = [np.empty((n, b.shape[0], b.size // (b.shape[0] * m))) for b in blocks]
        for r, b in zip(result, blocks):
            r[k:k + m] = b.reshape(r.shape[1], m, -1).transpose(1, 0, 2)[:n - k]
    return result


def regressor_rows(robot, theta, dtheta, ddtheta, base=True):
    """The (base) regressor at ``N`` states: (N, 3, 6) with ``u = Y_base beta`` (or (N, 3, 8), ``u = Y pi``).

    Parameters
    ----------
    robot : deltactl.Delta
        Its geometry, gravity and Coulomb smoothing rate ``v_s`` enter ``Y``; its masses do not.
    theta, dtheta, ddtheta : (N, 3)
        Joint angles (rad), rates (rad/s) and accelerations (rad/s^2).
    base : bool
        The base regressor (default) or the full one.
    """
    return evaluate(robot, "base_regressor" if base else "regressor", theta, dtheta, ddtheta)[0]


def workspace_states(robot, n, rng, speed=2.0, acceleration=10.0, margin=0.05):
    """``n`` random states over the workspace: angles whose platform is reachable and at least ``margin``
    from a singularity (both measures), rates and accelerations Gaussian (rad/s, rad/s^2 standard deviations).
    """
    out = []
    while sum(len(o) for o in out) < n:
        th = rng.uniform(-0.8, 1.8, (4 * n, 3))
        sing = evaluate(robot, "singularity_measures", th)[0][:, :, 0]
        x = evaluate(robot, "fk", th)[0][:, :, 0]
        ok = np.all(np.isfinite(x), axis=1) & np.all(np.nan_to_num(sing, nan=-1.0) >= margin, axis=1)
        out.append(th[ok])
    th = np.concatenate(out)[:n]
    return th, rng.normal(0, speed, th.shape), rng.normal(0, acceleration, th.shape)


@dataclasses.dataclass
class BaseAnalysis:
    """The numerical rank of a robot's stacked regressor and what it confirms.

    Attributes
    ----------
    rank : int
        Columns of the stacked regressor (3N x 8) that QR with pivoting finds independent
        (``|R_kk| / |R_00| > RANK_TOLERANCE``).
    qr_diagonal : (8,)
        ``|R_kk| / |R_00|`` in pivot order.
    pivots : tuple of str
        Regressor parameters in pivot order (the dependent ones last).
    singular_values : (8,)
        Of the stacked regressor with unit-norm columns, largest first, divided by the largest.
    gap : float
        ``singular_values[5] / singular_values[6]``: the sixth against the seventh.
    null_space_error : float
        ``|B N|`` for an orthonormal basis ``N`` of the two-dimensional numerical null space of ``Y``,
        divided by ``|B|`` (0: ``Y``'s null space is that of ``B``).
    factorisation_error : float
        ``max |Y - Y_base B| / max |Y|`` (``Y_base`` the compiled base regressor).
    base_condition : float
        Condition number of the stacked base regressor with unit-norm columns.
    samples : int
        States stacked.
    combinations : list of str
        The six base parameters as combinations, with this robot's lengths.
    """

    rank: int
    qr_diagonal: np.ndarray
    pivots: tuple
    singular_values: np.ndarray
    gap: float
    null_space_error: float
    factorisation_error: float
    base_condition: float
    samples: int
    combinations: list

    def confirmed(self):
        """Whether the six base parameters of the contract are confirmed: rank 6, ``B``'s null space, ``Y_base B``."""
        return self.rank == len(BASE_NAMES) and self.null_space_error < 1e-8 and self.factorisation_error < 1e-10


def base_analysis(robot, samples=500, seed=0):
    """Confirm the contract's six base parameters for ``robot`` over random states of its workspace.

    Parameters
    ----------
    robot : deltactl.Delta
    samples : int
        States stacked (each gives three rows).
    seed : int
        Seed of the states.

    Returns
    -------
    BaseAnalysis
    """
    import scipy.linalg

    th, dth, ddth = workspace_states(robot, samples, np.random.default_rng(seed))
    Y = regressor_rows(robot, th, dth, ddth, base=False).reshape(-1, len(REGRESSOR_NAMES))
    Yb = regressor_rows(robot, th, dth, ddth).reshape(-1, len(BASE_NAMES))
    _, R, piv = scipy.linalg.qr(Y, pivoting=True, mode="economic")
    d = np.abs(np.diag(R)) / abs(R[0, 0])
    rank = int(np.sum(d > RANK_TOLERANCE))
    sv = np.linalg.svd(Y / np.linalg.norm(Y, axis=0), compute_uv=False)
    _, _, vt = np.linalg.svd(Y)
    null = vt[rank:].T  # orthonormal basis of the numerical null space
    B = base_matrix(robot.params.L1, robot.params.L2)
    null_err = float(np.linalg.norm(B @ null) / np.linalg.norm(B)) if null.size else np.inf
    fact_err = float(np.max(np.abs(Y - Yb @ B)) / np.max(np.abs(Y)))
    base_cond = float(np.linalg.cond(Yb / np.linalg.norm(Yb, axis=0)))
    return BaseAnalysis(rank=rank, qr_diagonal=d, pivots=tuple(REGRESSOR_NAMES[k] for k in piv),
                        singular_values=sv / sv[0], gap=float(sv[5] / sv[6]), null_space_error=null_err,
                        factorisation_error=fact_err, base_condition=base_cond, samples=len(th),
                        combinations=combinations(robot.params))


def _numeric(row):
    """``row`` of ``B`` as text, the regressor parameters in the contract's order with ``m2`` last."""
    names = {"reflected_inertia": "N^2 J_m", "coulomb_friction": "f_c"}
    order = [n for n in REGRESSOR_NAMES if n != "m2"] + ["m2"]
    text = ""
    for n in order:
        c = row[REGRESSOR_NAMES.index(n)]
        if c == 0:
            continue
        term = names.get(n, n) if abs(c) == 1 else f"{abs(c):.6g} {names.get(n, n)}"
        text += (" - " if c < 0 else " + ") + term if text else ("-" if c < 0 else "") + term
    return text


def combinations(params=None):
    """The base parameters as readable lines: ``arm_mass = m1 + m2 (kg)``, ... .

    With ``params`` (a :class:`deltactl.Params`), the coefficients of ``base_matrix(L1, L2)``
    follow in numbers where they depend on the lengths (``joint_inertia = I1 + N^2 J_m + m2 L1^2 / 2
    = I1 + N^2 J_m + 0.045 m2`` for the paper's robot).
    """
    out = []
    B = None if params is None else base_matrix(params.L1, params.L2)
    for i, (name, unit, text) in enumerate(BASE_PARAMETERS):
        line = f"{name} = {text} ({unit})"
        if B is not None and "L" in text:
            line = f"{name} = {text} = {_numeric(B[i])} ({unit})"
        out.append(line)
    return out
