"""``Horizon``: what every run over one trajectory and duration shares, built once and reused.

A horizon fixes the robot's geometry, the trajectory, the RK4 step, the duration, the
controller mode and the sample rates; it checks the whole reference against the
workspace and the singularities before any run, and hands the engines the
reference and the disturbance chunk by chunk at the RK4 stage times ``j h / 2``.
Short horizons keep their reference in memory (computed once for every controller,
model and sample of a sweep); long ones recompute it per chunk, so memory stays
bounded by the chunk, not the duration.  An output sample longer than a chunk is split:
its chunks (pieces) carry the state across, and only the first one's row is an output sample,
so memory stays bounded whatever the output rate and the step.
"""

import dataclasses
import functools
import math

import numpy as np

from deltactl.contract import BLOCK_STEPS, paper_disturbance
from deltactl.errors import InvalidInput, InvalidType
from deltactl.model.delta import Delta
from deltactl.simulation.joint_reference import joint_reference
from deltactl.simulation.trajectories import as_trajectory
from deltactl.validation import choice, positive, real

__all__ = ["Horizon", "Chunk", "MODES", "CHUNK_STEPS", "ROW_STEPS", "UNALIGNED_STEPS", "CACHE_STAGES", "MAX_STEPS"]

MODES = ("continuous", "sampled")
#: RK4 steps per chunk (about, rounded to whole output samples and control periods).
CHUNK_STEPS = 20000
#: Most RK4 steps in a chunk (sampled mode) when output samples do not fall on control periods
#: and so cannot be split: chunks then hold whole meetings of both grids.
UNALIGNED_STEPS = 200_000
#: RK4 steps per row of the pieces of a split output sample (see ``Horizon.piece``).
ROW_STEPS = 10
#: A horizon keeps its reference in memory when it has at most this many stage times.
CACHE_STAGES = 400_001
#: Largest number of RK4 steps a horizon counts exactly (float64 integers).
MAX_STEPS = 2 ** 53


def _steps(name, value, step):
    """``value / step`` as a whole number of steps, or a one-line error."""
    ratio = value / step
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise InvalidInput(f"{name}={value:g} s is more than 2^53 steps of {step:g} s, the most that can be "
                           "counted: shorten it or take a larger step")
    n = round(ratio)
    if n < 1 or abs(n * step - value) > 1e-9 * max(value, step):
        raise InvalidInput(f"{name}={value:g} s must be a positive multiple of the step {step:g} s")
    return n


@dataclasses.dataclass
class Chunk:
    """A stretch of consecutive output samples, or a piece of one, and the inputs the engines need.

    Attributes
    ----------
    first : int
        Index of its first output sample (the one it is a piece of, for a piece).
    samples : int
        Rows in it, each ``k`` RK4 steps: ``steps = samples * k``.
    ref : (9, 2 steps / stride + 1) column-major
        The joint reference (:data:`deltactl.contract.REFERENCE`) at every ``stride``-th stage
        time of its steps: all of them in continuous mode (the law runs at every RK4 stage),
        in sampled mode only the control instants and output samples (where it is used).
    t : (2 steps + 1,) s
        The stage times of its steps (the disturbance acts at all of them).
    x_samples : (samples + 1, 3) m
        The desired platform point at its output samples and at its end.
    stride : int
        Stage times (half steps) between two columns of ``ref``.
    k : int
        RK4 steps per row: ``k_out``, or the length of a piece of an output sample.
    step0 : int
        Index of its first RK4 step in the horizon.
    outputs : int
        How many of its first rows are output samples: all of them, or for the pieces of a split
        sample 1 in the first piece and 0 in the others (their rows only carry the state and the
        divergence check to the next piece).
    """

    first: int
    samples: int
    ref: np.ndarray
    t: np.ndarray
    x_samples: np.ndarray
    stride: int = 1
    k: int = 0
    step0: int = 0
    outputs: int = 0

    def ref_at(self, half_steps):
        """The reference columns at stage indices ``half_steps`` (multiples of ``stride``)."""
        return self.ref[:, np.asarray(half_steps) // self.stride]

    @functools.cached_property
    def disturbance_stack(self):
        """``[sin 20t, cos 20t, sin 20t]`` at its stage times, ``(2 steps + 1, 3)``: the paper's
        disturbance at scale 1 (``1.0 * x`` is ``x``), computed once for every run that scales it."""
        return np.stack(paper_disturbance(self.t), -1)


class Horizon:
    """The reference, timing and mode shared by runs over one trajectory and horizon.

    Build it once and :meth:`run` it for many controllers, models, disturbances or
    payloads; the robot's geometry is fixed by ``robot``, its inertial parameters may
    change per run.

    Parameters
    ----------
    robot : Delta
        Geometry for the reference (inverse kinematics) and the default plant.
    duration : float
        Simulated time (s).
    trajectory : Trajectory or callable, optional
        Desired platform motion (default: the paper's circle).
    h : float
        RK4 step (s).
    mode : {"continuous", "sampled"}
        Law evaluated inside the ODE (every RK4 stage), or held over ``1/control_rate``.
    control_rate, output_rate : float
        Control rate in sampled mode and rate of the output samples (Hz).
    t0 : float
        Time of the horizon's first sample (s): a horizon can continue another at its end (see
        :func:`deltactl.simulation.runner.run_horizon`'s ``initial``).

    Raises
    ------
    InvalidInput
        For invalid timing, or a trajectory that leaves the workspace or nears a
        singularity (checked over the whole horizon, before any run).
    """

    def __init__(self, robot, duration=2.0, trajectory=None, h=1e-4, mode="continuous",
                 control_rate=1000.0, output_rate=1000.0, t0=0.0):
        if not isinstance(robot, Delta):
            raise InvalidType("robot must be a deltactl.Delta")
        self.robot, self.mode = robot, choice(mode, "mode", MODES)
        self.duration, self.h = positive(duration, "duration"), positive(h, "h")
        self.t0 = real(t0, "t0")
        self.control_rate = positive(control_rate, "control_rate")
        self.output_rate = positive(output_rate, "output_rate")
        self.n = _steps("duration", self.duration, self.h)
        self.k_out = _steps("output period 1/output_rate", 1.0 / self.output_rate, self.h)
        self.n_sub = _steps("control period 1/control_rate", 1.0 / self.control_rate, self.h) \
            if mode == "sampled" else 1
        for what, k, rate in (("control", self.n_sub, self.control_rate), ("output", self.k_out, self.output_rate)):
            if self.n % k:
                raise InvalidInput(f"duration={self.duration:g} s must be a whole number of {what} periods "
                                   f"(1/{what}_rate = {1 / rate:g} s)")
        self.n_out = self.n // self.k_out
        self._check_unit()
        self.trajectory = as_trajectory(trajectory)
        self._chunks = None
        self._checked = False
        self.check_reference()

    # -- chunks ------------------------------------------------------------------------------------
    @property
    def unit(self):
        """Steps every chunk boundary must respect: whole output samples and control periods."""
        return math.lcm(self.k_out, self.n_sub)

    @property
    def chunk_samples(self):
        """Output samples per chunk (1 when samples are split into pieces, :attr:`piece`)."""
        per = max(1, CHUNK_STEPS // self.unit) * self.unit
        return per // self.k_out

    @property
    def piece(self):
        """``(rows, steps per row)`` of the pieces of a split output sample, or None (whole samples).

        An output sample longer than :data:`CHUNK_STEPS` runs as pieces of at most that many
        steps, in rows of about :data:`ROW_STEPS` (whole control periods, or whole blocks), as
        fast as a run with that many steps per output sample.
        """
        if self.unit <= CHUNK_STEPS or self.k_out % self.n_sub:
            return None
        grain = self.n_sub if self.mode == "sampled" else BLOCK_STEPS if CHUNK_STEPS >= BLOCK_STEPS else 1
        row = max(1, min(ROW_STEPS, CHUNK_STEPS) // grain) * grain
        return max(1, CHUNK_STEPS // row), row

    def _check_unit(self):
        """Refuse sampled timings whose smallest chunk would not fit in memory (see :attr:`piece`)."""
        if self.unit <= CHUNK_STEPS or self.mode == "continuous":
            return
        if self.n_sub > CHUNK_STEPS:
            raise InvalidInput(f"the control period 1/control_rate = {1 / self.control_rate:g} s is "
                               f"{self.n_sub} RK4 steps of h = {self.h:g} s, more than the {CHUNK_STEPS} "
                               "a run holds at once: raise control_rate or take a larger h")
        if self.k_out % self.n_sub and self.unit > UNALIGNED_STEPS:
            raise InvalidInput(f"the output period ({self.k_out} RK4 steps) and the control period "
                               f"({self.n_sub} steps) meet only every {self.unit} steps, more than the "
                               f"{UNALIGNED_STEPS} a run holds at once: make the output period a multiple "
                               "of the control period")

    @property
    def stride(self):
        """Stage times between the reference's samples: 1 continuous, the control and output grid sampled."""
        return 2 * math.gcd(self.k_out, self.n_sub) if self.mode == "sampled" else 1

    def _chunk(self, step0, steps, k, outputs=None):
        stride = self.stride
        j0, j1 = 2 * step0, 2 * (step0 + steps)
        t = self.t0 + np.arange(j0, j1 + 1) * (self.h / 2)
        ref = joint_reference(self.robot, self.trajectory, t[::stride])
        return Chunk(step0 // self.k_out, steps // k, ref.stacked, t, ref.x[::2 * k // stride].copy(), stride,
                     k, step0, steps // k if outputs is None else outputs)

    def chunks(self):
        """The chunks of the horizon, in order (from memory for a short horizon)."""
        if self._chunks is not None:
            yield from self._chunks
            return
        k, piece = self.k_out, self.piece
        if piece is None:
            per = self.chunk_samples
            for first in range(0, self.n_out, per):
                yield self._chunk(first * k, min(per, self.n_out - first) * k, k)
            return
        rows, row = piece
        for first in range(self.n_out):
            s = 0
            while s < k:  # pieces of ``rows`` rows, then of the rows left, then of the steps left
                n, r = (rows, row) if k - s >= rows * row else ((k - s) // row, row) if k - s >= row else (1, k - s)
                yield self._chunk(first * k + s, n * r, r, int(s == 0))
                s += n * r

    def check_reference(self):
        """Compute the reference over the whole horizon (once), refusing an unusable trajectory."""
        if self._checked:
            return
        keep = 2 * self.n + 1 <= CACHE_STAGES
        chunks = []
        for c in self.chunks():
            if keep:
                chunks.append(c)
        self._chunks = chunks if keep else None
        self._checked = True

    def reference_at_start(self):
        """The reference sample at t = 0 (9,)."""
        first = next(iter(self._chunks)) if self._chunks else self._chunk(0, self.n_sub, self.n_sub)
        return first.ref[:, 0].copy()

    def reference_angles(self, most):
        """The reference's joint angles (3, about ``most`` to ``2 most``) spread over the horizon (rad).

        A short horizon takes every few of its stage times; a long one evaluates the reference at
        ``most + 1`` evenly spaced times rather than keep all of its chunks.
        """
        if self._chunks is not None:
            th = np.hstack([c.ref[0:3] for c in self._chunks])
            return th[:, ::max(1, th.shape[1] // most)]
        t = self.t0 + np.linspace(0.0, self.duration, most + 1)
        return joint_reference(self.robot, self.trajectory, t).stacked[0:3]

    # -- disturbance ---------------------------------------------------------------------------------
    @staticmethod
    def disturbance_spec(disturbance):
        """``(callable or None, scale or "callable")`` of a ``disturbance`` argument (see :func:`simulate`)."""
        if callable(disturbance):
            return disturbance, "callable"
        if isinstance(disturbance, (bool, np.bool_)):
            return None, 1.0 if disturbance else 0.0
        try:
            scale = float(disturbance)
        except (TypeError, ValueError, OverflowError):
            raise InvalidInput(f"disturbance={disturbance!r}: give True/False, a scale or f(t)") from None
        if not math.isfinite(scale):
            raise InvalidInput(f"disturbance scale {disturbance!r} is not finite")
        if scale < 0:  # an amplitude, as the sweep's ranges require; f(t) gives any other
            raise InvalidInput(f"disturbance scale {disturbance!r} must be >= 0 (an amplitude); "
                               "give f(t) for another disturbance")
        return None, scale

    @staticmethod
    def disturbance_at(chunk, func, scale):
        """The joint disturbance at a chunk's stage times, (3, 2 steps + 1) column-major, N m."""
        if func is None:
            return np.asfortranarray(np.vstack(paper_disturbance(chunk.t, scale)))
        d = np.asarray(func(chunk.t), float)
        if d.shape != (len(chunk.t), 3) or not np.all(np.isfinite(d)):
            raise InvalidInput("disturbance(t) must return finite torques of shape (N, 3)")
        return np.asfortranarray(d.T)

    def describe(self):
        """The horizon's options, for the record of a run."""
        return {"duration": self.duration, "h": self.h, "mode": self.mode,
                "control_rate": self.control_rate if self.mode == "sampled" else None,
                "output_rate": self.output_rate, "trajectory": self.trajectory.describe()}
