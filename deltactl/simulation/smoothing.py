"""The smoothing spline of a sampled platform path: natural cubic splines with their end accelerations,
the smoothing chosen by generalised cross-validation (used by :mod:`deltactl.simulation.trajectory_csv`)."""

import numpy as np

__all__ = ["MU_GRID", "GCV_WINDOW", "GCV_WINDOWS", "choose_mu", "fit_path", "natural_spline"]

#: Candidate smoothing ``mu = lam / dt**3`` (``mu**0.25`` is about the smoothing half-width in rows):
#: 1e-6 (interpolation) to 1e10, four per decade.
MU_GRID = 10.0 ** np.arange(-6.0, 10.01, 0.25)
GCV_WINDOW = 4000  #: rows per cross-validation window
GCV_WINDOWS = 8  #: windows spread over a file longer than one window


def natural_spline(t, y, mu):
    """Values and second derivatives (per squared mean step dt; both (3, N)) at the samples of the natural
    splines minimising ``sum (y[j] - f)**2 + mu[j] dt**3 integral f''**2 dt`` (Reinsch's banded form)."""
    from scipy.linalg import solveh_banded  # imported when a file is fitted: it costs import time

    h = np.diff(t) / ((t[-1] - t[0]) / (len(t) - 1))
    a, c = 1 / h[:-1], 1 / h[1:]
    b = -(a + c)
    q_q = (a * a + b * b + c * c, b[:-1] * a[1:] + c[:-1] * b[1:], c[:-2] * a[2:])
    g, gam = np.empty_like(y), np.zeros_like(y)
    for j, m in enumerate(mu):
        ab = np.zeros((3, len(a)))  # lower banded storage of R + mu Q^T Q
        ab[0] = (h[:-1] + h[1:]) / 3 + m * q_q[0]
        ab[1, :-1] = h[1:-1] / 6 + m * q_q[1]
        ab[2, :-2] = m * q_q[2]
        gam[j, 1:-1] = solveh_banded(ab, a * y[j, :-2] + b * y[j, 1:-1] + c * y[j, 2:], lower=True,
                                     overwrite_ab=True, overwrite_b=True, check_finite=False)
        g[j] = y[j] - m * _apply_q(gam[j, 1:-1], a, b, c)
    return g, gam


def _apply_q(gam, a, b, c):
    """``Q @ gam`` for Reinsch's second-difference matrix Q (N, N-2) of columns ``(a, b, c)``."""
    out = np.zeros((len(gam) + 2, *gam.shape[1:]))
    out[:-2] += a * gam
    out[1:-1] += b * gam
    out[2:] += c * gam
    return out


def _end_terms(t, y, mu):
    """Cubic bumps carrying each axis's acceleration at both ends, where a natural spline has none.

    The acceleration is that of a quartic least-squares fit to the ``w = 12 max(mu, 1)**0.25``
    rows at the end (at least 12); the bump ``(W - d)**3 / (6 W)``, ``d`` the distance from the end
    and ``W`` that of the w-th row, is C2, zero beyond ``W``.  Returns the bumps at the rows (N, 3)
    and their pieces ``(axis, intervals, coefficients (4, w - 1))``.
    """
    n = len(t)
    q, pieces = np.zeros_like(y), []
    for j, m in enumerate(mu):
        w = int(min(n, round(12 * max(m, 1.0) ** 0.25)))
        for start, idx in ((True, np.arange(w)), (False, np.arange(n - 1, n - w - 1, -1))):
            d = np.abs(t[idx] - t[idx[0]])
            span = d[-1]
            acc = 2 * np.polynomial.polynomial.polyfit(d / span, y[idx, j], 4)[2] / span**2
            q[idx, j] += acc * (span - d) ** 3 / (6 * span)
            e, sign = (span - d[:-1], -1.0) if start else ((span - d[1:])[::-1], 1.0)
            piece = np.stack([np.full_like(e, sign), 3 * e, 3 * sign * e**2, e**3]) * acc / (6 * span)
            pieces.append((j, slice(0, w - 1) if start else slice(n - w, n - 1), piece))
    return q, pieces


def fit_path(t, y, mu):
    """The fitted path of ``y`` (N, 3), one PPoly: natural splines of ``y`` minus its end terms, plus them."""
    q, pieces = _end_terms(t, y, mu)
    g, gam = natural_spline(t, np.ascontiguousarray((y - q).T), mu)
    gam /= ((t[-1] - t[0]) / (len(t) - 1)) ** 2
    h = np.diff(t)
    coef = np.empty((4, len(t) - 1, 3))
    coef[0] = ((gam[:, 1:] - gam[:, :-1]) / (6 * h)).T
    coef[1] = (gam[:, :-1] / 2).T
    coef[2] = ((g[:, 1:] - g[:, :-1]) / h - h * (2 * gam[:, :-1] + gam[:, 1:]) / 6).T
    coef[3] = g[:, :-1].T
    for j, intervals, piece in pieces:
        coef[:, intervals, j] += piece
    from scipy.interpolate import PPoly

    return PPoly(coef, t)


def choose_mu(y):
    """Per column of ``y`` (N, 3), the ``mu`` minimising generalised cross-validation (GCV) over the inner
    halves (the natural ends would bias it) of the file or of :data:`GCV_WINDOWS` windows of :data:`GCV_WINDOW`
    rows spread over it.  Rows are taken as evenly spaced (to 1e-6 they are): the score is free of dt."""
    from scipy.linalg import cho_solve_banded, cholesky_banded

    n = len(y)
    size = min(n, GCV_WINDOW)
    starts = np.unique(np.linspace(0, n - size, 1 if n == size else GCV_WINDOWS).round().astype(int))
    win = np.concatenate([y[s:s + size] for s in starts], axis=1)  # (size, 3 * windows)
    d2 = win[:-2] - 2 * win[1:-1] + win[2:]
    one = np.ones(size - 2)
    inner = slice(size // 4, size - size // 4)
    rss = np.empty((len(MU_GRID), win.shape[1]))
    factors = np.empty((len(MU_GRID), 3, size - 2))
    for k, m in enumerate(MU_GRID):
        factors[k] = cholesky_banded(np.stack([m * one, (1 / 6 - 4 * m) * one, (2 / 3 + 6 * m) * one]))
        resid = m * _apply_q(cho_solve_banded((factors[k], False), d2), 1.0, -2.0, 1.0)
        rss[k] = np.sum(resid[inner] ** 2, axis=0)
    deficit = len(starts) * np.sum(MU_GRID[:, None] * _hat_q_diagonal(factors)[:, inner], axis=1)
    count = len(starts) * len(range(size)[inner])
    score = count * rss.reshape(len(MU_GRID), -1, 3).sum(axis=1) / deficit[:, None] ** 2
    return np.array([_grid_minimum(score[:, j]) for j in range(3)])


def _hat_q_diagonal(factors):
    """Diagonal of ``Q A^-1 Q^T`` (G, N), which is ``(1 - S_ii) / mu`` for the smoother S, from banded
    Cholesky factors (G, 3, N-2) of ``A``: the recursion of Hutchinson and de Hoog (1985) for all G at once."""
    g, _, m = factors.shape
    d = factors[:, 2]
    l1, l2 = np.zeros((m, g)), np.zeros((m, g))
    l1[:-1] = (factors[:, 1, 1:] / d[:, :-1]).T  # L[i+1, i] of A = L D L^T
    l2[:-2] = (factors[:, 0, 2:] / d[:, :-2]).T  # L[i+2, i]
    inv_d = (1 / d**2).T.copy()
    b0, b1, b2 = (np.zeros((m + 2, g)) for _ in range(3))  # B[i, i], B[i+1, i], B[i+2, i] of B = A^-1
    for i in range(m - 1, -1, -1):
        b2[i] = -l1[i] * b1[i + 1] - l2[i] * b0[i + 2]
        b1[i] = -l1[i] * b0[i + 1] - l2[i] * b1[i + 1]
        b0[i] = inv_d[i] - l1[i] * b1[i] - l2[i] * b2[i]
    b0, b1, b2 = b0[:m].T, b1[:m].T, b2[:m].T
    out = np.zeros((g, m + 2))  # row r of Q is (1, -2, 1) at columns r, r-1, r-2
    for shift, weight in ((0, 1), (1, 4), (2, 1)):
        out[:, shift:shift + m] += weight * b0
    out[:, 1:m] -= 4 * b1[:, :-1]
    out[:, 2:m + 1] -= 4 * b1[:, :-1]
    out[:, 2:m] += 2 * b2[:, :-2]
    return out


def _grid_minimum(score):
    """The minimiser of ``score`` on :data:`MU_GRID`, refined by a parabola through log score."""
    k = int(np.argmin(score))
    if 0 < k < len(score) - 1 and np.all(score[k - 1:k + 2] > 0):
        f0, f1, f2 = np.log(score[k - 1:k + 2])
        if f0 - 2 * f1 + f2 > 0:
            return MU_GRID[k] * 10 ** (0.125 * (f0 - f2) / (f0 - 2 * f1 + f2))
    return MU_GRID[k]


