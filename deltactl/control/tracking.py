"""How the sampled loop uses the controllers' model between measurement and torque.

The sampled mode (:mod:`deltactl.control.sensing`) measures the angles at ``t_j = j T``,
and the torque computed in period ``j`` acts, held, over period ``j + delay``:
``[t_(j+delay), t_(j+delay+1)]``.  Three options, each off by default (the loop of
:class:`~deltactl.control.sensing.Sensing` alone, unchanged), use the controllers' model
``p_hat`` to close that gap:

- ``feedforward="model"``: the command is ``u = u_ff + law(X_at, ref_at) - law(X_d(t_at),
  ref_at)``, the law's feedback about the reference plus the feed-forward ``u_ff``: the law
  evaluated on the reference itself (zero error: for CTC the model's inverse dynamics, for
  adaptive CTC ``Y pi_hat`` with the current estimate) averaged by Simpson's rule over the
  period the torque acts in (its start, middle and end);
- ``prediction="model"``: ``X_at`` is the state at ``t_(j+delay)``, when the torque starts to
  act, predicted from the estimate at ``t_j`` by integrating the generated ``plant_step`` on
  ``p_hat`` (no disturbance, the drives' limit) under the ``delay`` torques already queued,
  and ``ref_at`` the reference at that time; otherwise ``X_at`` is the estimate at ``t_j``
  and ``ref_at`` the reference at ``t_j``;
- ``velocity="observer"``: the rates come from a model-based observer in place of the
  filtered backward difference: the state is predicted one period ahead on ``p_hat`` under
  the torque applied over the period, then corrected by the measured angle,
  ``[theta, dtheta] += K (theta_m - theta_predicted)``, with ``K`` the steady-state Kalman
  gain (:func:`observer_gain`) of a double integrator per joint whose acceleration error
  (what the model does not predict) is white with standard deviation ``observer_accel``
  (rad/s^2) and whose measurement noise is the encoder's quantisation (``res^2 / 12``)
  plus the angle noise.  It needs measured angles (an encoder or noise).

Beyond the end of a run the reference is taken at its end.  The options are the
controller's, not the robot's: a robot file's ``[sensing]`` table does not hold them.
"""

import dataclasses
import math

import numpy as np

from deltactl.validation import choice, positive

__all__ = [
    "Tracking",
    "observer_gain",
    "FEEDFORWARD",
    "PREDICTION",
    "VELOCITY",
    "DEFAULT_OBSERVER_ACCEL",
]

FEEDFORWARD = ("off", "model")
PREDICTION = ("off", "model")
VELOCITY = ("filter", "observer")

#: Default standard deviation of the observer's unpredicted acceleration (rad/s^2).
DEFAULT_OBSERVER_ACCEL = 10.0


@dataclasses.dataclass(frozen=True)
class Tracking:
    """The sampled loop's use of the controllers' model (see the module's docstring).

    Parameters
    ----------
    feedforward : {"off", "model"}
        "model": the law on the reference, averaged over the period the torque acts in.
    prediction : {"off", "model"}
        "model": the feedback on the state predicted over the delay, at the time it acts.
    velocity : {"filter", "observer"}
        The rates the law sees: the filtered backward difference of
        :class:`~deltactl.control.sensing.Sensing`, or the model-based observer.
    observer_accel : float
        Standard deviation of the acceleration the observer's model does not predict
        (rad/s^2), which sets its gain; default :data:`DEFAULT_OBSERVER_ACCEL`.
    """

    feedforward: str = "off"
    prediction: str = "off"
    velocity: str = "filter"
    observer_accel: float = DEFAULT_OBSERVER_ACCEL

    def __post_init__(self):
        object.__setattr__(
            self, "feedforward", choice(self.feedforward, "feedforward", FEEDFORWARD)
        )
        object.__setattr__(self, "prediction", choice(self.prediction, "prediction", PREDICTION))
        object.__setattr__(self, "velocity", choice(self.velocity, "velocity", VELOCITY))
        object.__setattr__(self, "observer_accel", positive(self.observer_accel, "observer_accel"))

    @classmethod
    def all(cls, **changes):
        """Every option on: feed-forward, prediction and the observer."""
        return dataclasses.replace(
            cls(feedforward="model", prediction="model", velocity="observer"), **changes
        )

    @property
    def default(self):
        """True when every option is off (the loop of the sensing alone)."""
        return (self.feedforward, self.prediction, self.velocity) == ("off", "off", "filter")

    @property
    def observer(self):
        """The rates come from the observer."""
        return self.velocity == "observer"

    def describe(self):
        """JSON-ready record of the options."""
        return dataclasses.asdict(self)


def observer_gain(period, resolution, noise, accel):
    """The steady-state Kalman gain ``(k_theta, k_dtheta)`` of the observer, per joint.

    Parameters
    ----------
    period : float
        Control period ``T`` (s).
    resolution : float
        The encoder's joint resolution (rad; 0: exact angles).
    noise : float
        Standard deviation of the angle noise (rad).
    accel : float
        Standard deviation of the unpredicted acceleration over a period (rad/s^2).

    Returns
    -------
    ndarray, shape (2,)
        ``k_theta`` (dimensionless) and ``k_dtheta`` (1/s): the correction of the predicted
        angle and rate per radian of innovation ``theta_m - theta_predicted``.
    """
    from scipy.linalg import solve_discrete_are

    T = float(period)
    r = resolution**2 / 12.0 + noise**2
    F = np.array([[1.0, T], [0.0, 1.0]])
    G = np.array([[T * T / 2.0], [T]])
    H = np.array([[1.0, 0.0]])
    Q = (G @ G.T) * accel**2
    P = solve_discrete_are(F.T, H.T, Q, np.array([[max(r, 1e-300)]]))  # prior covariance
    K = P @ H.T / (H @ P @ H.T + r)
    out = K.ravel()
    if not np.all(np.isfinite(out)) or not math.isfinite(T):
        raise ValueError("observer gain is not finite")
    return out
