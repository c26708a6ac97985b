"""What the controller sees and when its torque acts: encoders, noise, velocity estimate, delay (sampled mode).

In the sampled mode the law runs once per control period ``T = 1/control_rate`` on
a measurement of the joint angles, and its torque reaches the plant ``delay``
periods later, held (zero-order) over each period and saturated at the robot's
``torque_limit``:

- **encoder**: ``theta_m = Q(theta + n)``, ``Q(a) = res * round(a / res)`` with
  ``res = 2 pi / (encoder_counts * gear_ratio)`` (rad at the joint; the encoder sits on
  the motor), ``n`` Gaussian with standard deviation ``noise`` (rad), drawn from
  ``numpy.random.default_rng(seed)`` period by period (reproducible, the same for
  every controller of a run);
- **velocity**: the backward difference of ``theta_m``, low-pass filtered at
  ``velocity_cutoff`` (Hz): ``v_j = a v_(j-1) + (1 - a) (theta_m,j - theta_m,j-1) / T``,
  ``a = exp(-2 pi velocity_cutoff T)``; it starts at the reference's rate;
- **delay**: the torque computed in period ``j`` is applied in period ``j + delay``;
  before the first command arrives the drives hold the first one.

With the defaults (no encoder, no noise, no delay) the law sees the true ``theta``
and ``dtheta`` and acts at once: the paper's ideal sampled loop.
"""

import dataclasses
import math

import numpy as np

from deltactl.validation import integer, nonnegative, positive

__all__ = ["Sensing"]


@dataclasses.dataclass(frozen=True)
class Sensing:
    """Sensing and timing of the sampled loop.

    Parameters
    ----------
    encoder_counts : int, optional
        Counts per motor revolution (None: exact angles).
    noise : float
        Standard deviation of the angle noise before quantisation (rad).
    velocity_cutoff : float, optional
        Cut-off of the velocity filter (Hz); None: the exact joint rates (only
        without an encoder and noise).
    delay : int
        Control periods between the measurement and the torque acting.
    seed : int
        Seed of the noise.
    """

    encoder_counts: int | None = None
    noise: float = 0.0
    velocity_cutoff: float | None = None
    delay: int = 0
    seed: int = 0

    def __post_init__(self):
        if self.encoder_counts is not None:
            object.__setattr__(self, "encoder_counts", integer(self.encoder_counts, "encoder_counts", minimum=1))
        object.__setattr__(self, "noise", nonnegative(self.noise, "noise"))
        if self.velocity_cutoff is not None:
            object.__setattr__(self, "velocity_cutoff", positive(self.velocity_cutoff, "velocity_cutoff"))
        elif self.encoder_counts is not None or self.noise > 0:
            object.__setattr__(self, "velocity_cutoff", self.DEFAULT_CUTOFF)
        object.__setattr__(self, "delay", integer(self.delay, "delay", minimum=0, maximum=1000))
        object.__setattr__(self, "seed", integer(self.seed, "seed", minimum=0))

    #: Velocity filter cut-off used when an encoder or noise is given without one (Hz).
    DEFAULT_CUTOFF = 200.0

    @property
    def ideal(self):
        """True angles and rates, no delay."""
        return self.encoder_counts is None and self.noise == 0 and self.velocity_cutoff is None and self.delay == 0

    @property
    def measured(self):
        """The law sees measured angles and estimated rates (not the true state)."""
        return self.velocity_cutoff is not None

    def resolution(self, params):
        """Joint-angle resolution ``2 pi / (encoder_counts * gear_ratio)`` (rad); 0 without an encoder."""
        if self.encoder_counts is None:
            return 0.0
        return 2 * math.pi / (self.encoder_counts * float(getattr(params, "gear_ratio", 1.0)))

    def filter_pole(self, period):
        """``a = exp(-2 pi velocity_cutoff T)`` of the velocity filter for control period ``T`` (s)."""
        return math.exp(-2 * math.pi * self.velocity_cutoff * period) if self.measured else 0.0

    def noise_for(self, first_period, periods):
        """The angle noise (3, periods) of periods ``first_period ...`` (rad), the same whatever the chunking."""
        if self.noise == 0:
            return np.zeros((3, periods), order="F")
        out = np.empty((3, periods), order="F")
        block = 4096  # periods per generator: a period's noise depends only on (seed, its block)
        j = first_period
        while j < first_period + periods:
            b, off = divmod(j, block)
            n = min(block - off, first_period + periods - j)
            draws = np.random.default_rng([self.seed, b]).standard_normal((block, 3))[off:off + n]
            out[:, j - first_period:j - first_period + n] = self.noise * draws.T
            j += n
        return out

    def describe(self):
        """JSON-ready record of the options."""
        return dataclasses.asdict(self)
