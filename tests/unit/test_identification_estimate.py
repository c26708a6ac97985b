"""The identification's two linear steps by hand: the least squares' weights and the filter.

- :func:`weighted_least_squares` on rows whose joints have noise of very different size
  (0.1, 0.3 and 1 N m): its estimate and covariance are the textbook weighted ones,
  ``(A^T S^-1 A)^-1 A^T S^-1 b`` and ``s^2 (A^T S^-1 A)^-1``, worked here with numpy's
  ``solve``; over repeated noise draws the estimates scatter as its standard deviations say,
  and several times less than an unweighted fit's would.
- :func:`filtered_rows` on sinusoids: the torques come out attenuated by the zero-phase
  Butterworth filter's gain ``|H(f)|^2 = 1 / (1 + (tan(pi f dt) / tan(pi f_c dt))^(2 order))``,
  once, and the regressor's damping column (the filtered rate, itself from the filtered angle)
  by that gain twice, times the central difference's ``sin(2 pi f dt) / dt``.
"""

import math

import numpy as np
import pytest

from deltactl.contract import BASE_NAMES, paper_circle
from deltactl.identification.estimate import _excitation, weighted_least_squares
from deltactl.identification.logs import ORDER, Log, filtered_rows

SIGMA = np.array([0.1, 0.3, 1.0])  #: each joint's noise (N m): a factor 10 between joints 1 and 3


def _rows(rng, n=400, p=6):
    Y = rng.normal(size=(n, 3, p)) * np.array([1.0, 2.0, 0.5, 1.5, 1.0, 3.0])
    beta = np.linspace(1.0, 2.0, p)
    return Y, beta


def _noisy(Y, beta, rng):
    return Y @ beta + rng.normal(size=Y.shape[:2]) * SIGMA


def test_the_weights_are_each_joints_noise():
    rng = np.random.default_rng(5)
    Y, beta = _rows(rng)
    u = _noisy(Y, beta, rng)
    est, cov, sigma = weighted_least_squares(Y, u)
    # the first pass finds each joint's noise (measured 11 % high on the quietest joint: the
    # noisiest leaks into its unweighted residuals)
    np.testing.assert_allclose(sigma, SIGMA, rtol=0.15)
    A, b = Y.reshape(-1, 6), u.reshape(-1)
    w = np.tile(1 / sigma ** 2, len(Y))  # the weight of each row: 1 / its joint's variance
    info = A.T @ (w[:, None] * A)
    by_hand = np.linalg.solve(info, A.T @ (w * b))
    np.testing.assert_allclose(est, by_hand, rtol=1e-10, atol=0)
    s2 = np.sum(w * (b - A @ by_hand) ** 2) / (len(b) - 6)
    np.testing.assert_allclose(cov, s2 * np.linalg.inv(info), rtol=1e-10, atol=0)
    unweighted = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.max(np.abs(unweighted - by_hand)) > 1e3 * np.max(np.abs(est - by_hand))  # it shows


def test_the_estimates_scatter_as_their_standard_deviations_say():
    rng = np.random.default_rng(6)
    Y, beta = _rows(rng)
    draws = [weighted_least_squares(Y, _noisy(Y, beta, rng)) for _ in range(100)]
    spread = np.std([d[0] for d in draws], axis=0)
    stated = np.mean([np.sqrt(np.diag(d[1])) for d in draws], axis=0)
    ratio = stated / spread  # 100 draws: each spread is known to 7 %, their mean to 3 %
    assert np.all(np.abs(ratio - 1) < 0.2) and abs(np.mean(ratio) - 1) < 0.08, ratio
    A = Y.reshape(-1, 6)
    ols = [np.linalg.lstsq(A, _noisy(Y, beta, rng).reshape(-1), rcond=None)[0] for _ in range(50)]
    assert np.all(np.std(ols, axis=0) > 3 * spread)  # the weights matter here


def test_the_excitation_check_sees_the_weighted_regressor():
    """Variance inflation ``[(V^T V)^-1]_jj``, V the weighted regressor (unit columns), by hand."""
    rng = np.random.default_rng(7)
    Y, _ = _rows(rng)
    Y[:, 2, 1] *= 30  # joint 3 (the noisy one) carries most of column 1: its weight matters
    Y[:, 2, 0] += 20 * Y[:, 2, 1]
    inflation, _ = _excitation(Y, SIGMA, "log")
    W = (Y / SIGMA[None, :, None]).reshape(-1, 6)
    V = W / np.linalg.norm(W, axis=0)
    np.testing.assert_allclose(inflation, np.diag(np.linalg.inv(V.T @ V)), rtol=1e-10)
    U = Y.reshape(-1, 6) / np.linalg.norm(Y.reshape(-1, 6), axis=0)
    assert abs(np.diag(np.linalg.inv(U.T @ U))[0] / inflation[0] - 1) > 0.5  # unweighted: differs


def _amplitude(t, y, f):
    """Amplitude of the sinusoid of frequency ``f`` (Hz) in samples ``y(t)``, by least squares."""
    w = 2 * math.pi * f
    coef = np.linalg.lstsq(np.column_stack([np.sin(w * t), np.cos(w * t)]), y, rcond=None)[0]
    return float(np.hypot(*coef))


@pytest.mark.parametrize("held", [False, True])
def test_filtered_rows_have_the_filters_frequency_response(robot, held):
    rate, cutoff, freqs = 1000.0, 30.0, np.array([15.0, 30.0, 40.0])  # joint i at freqs[i] (Hz)
    dt = 1 / rate
    t = np.arange(3000) * dt
    waves = np.sin(2 * math.pi * freqs * t[:, None])
    theta0 = robot.ik(np.array(paper_circle(0.0)[0]))  # on the paper's circle
    log = Log("sines", t, theta0 + 1e-3 * waves, 2.0 * waves, rate)
    rows = filtered_rows(log, robot, cutoff, held)
    # |H|^2, the filter forwards and backwards; the bilinear transform warps f to tan(pi f dt)
    warped = np.tan(math.pi * freqs * dt) / math.tan(math.pi * cutoff * dt)
    gain = 1 / (1 + warped ** (2 * ORDER))
    hold = np.cos(math.pi * freqs * dt) if held else 1.0  # the two-sample mean of a held torque
    got = [_amplitude(rows.t_all, rows.u_all[:, i], f) for i, f in enumerate(freqs)]
    np.testing.assert_allclose(got, 2.0 * hold * gain, rtol=1e-4)
    damping = BASE_NAMES.index("damping")  # its column is the joint's own rate
    rate_gain = np.sin(2 * math.pi * freqs * dt) / dt
    got = [_amplitude(rows.t_all, rows.Y_all[:, i, damping], f) for i, f in enumerate(freqs)]
    np.testing.assert_allclose(got, 1e-3 * rate_gain * gain ** 2, rtol=1e-3)
