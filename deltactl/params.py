"""Physical parameters of the Delta robot (SI units), validated on construction."""

import dataclasses
import math

import numpy as np

__all__ = ["Params", "PARAM_NAMES", "INERTIAL_NAMES"]

#: Order of the parameter vector ``p`` of every compiled function (also in the manifest).
PARAM_NAMES = ("L1", "L2", "R", "r", "m1", "m2", "mP", "I1", "I2", "g", "damping")
#: The parameters a model mismatch scales.
INERTIAL_NAMES = ("m1", "m2", "mP", "I1", "I2")


@dataclasses.dataclass(frozen=True)
class Params:
    """Geometry and inertia of a Delta robot.

    Parameters
    ----------
    L1, L2 : float
        Upper-arm and distal-rod lengths (m).
    R, r : float
        Base and platform radii (m).
    m1, m2, mP : float
        Upper-arm, distal-rod pair and platform masses (kg).
    I1 : float
        Upper arm's moment of inertia about the shoulder axis (kg m^2).
    I2 : float
        Distal rod's moment of inertia about its centre of mass, perpendicular
        to the rod (kg m^2).
    g : float
        Gravity (m/s^2), acting along +z (z points down).
    damping : float
        Viscous friction at each actuated joint (N m s/rad).

    Raises
    ------
    ValueError
        Naming the field, for a non-finite, non-positive length, mass or
        inertia, a negative g or damping, or lengths that cannot close the loops.
    """

    L1: float = 0.3
    L2: float = 0.8
    R: float = 0.266
    r: float = 0.04
    m1: float = 0.416
    m2: float = 0.39
    mP: float = 0.3
    I1: float = 0.0125
    I2: float = 0.0208
    g: float = 9.81
    damping: float = 0.0

    def __post_init__(self):
        for name in PARAM_NAMES:
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"parameter {name}={v!r} is not a number") from None
            if not math.isfinite(v):
                raise ValueError(f"parameter {name}={v} is not finite")
            if name in ("g", "damping"):
                if v < 0:
                    raise ValueError(f"parameter {name}={v} is negative; it must be >= 0")
            elif v <= 0:
                raise ValueError(f"parameter {name}={v} must be positive")
            object.__setattr__(self, name, v)
        if self.L1 + self.L2 <= abs(self.R - self.r):
            raise ValueError(
                f"parameter L2={self.L2} is too short to close the loops: "
                f"L1 + L2 must exceed |R - r| = {abs(self.R - self.r):g} m")

    @classmethod
    def paper(cls):
        """The paper's robot (section 4)."""
        return cls()

    def scaled(self, factor):
        """A copy with m1, m2, mP, I1, I2 multiplied by ``factor``; lengths unchanged."""
        factor = float(factor)
        if not (math.isfinite(factor) and factor > 0):
            raise ValueError(f"mismatch factor {factor} must be a positive number")
        return dataclasses.replace(self, **{n: getattr(self, n) * factor for n in INERTIAL_NAMES})

    def as_vector(self):
        """The parameter vector ``p`` in ``PARAM_NAMES`` order, shape (11,)."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @classmethod
    def from_vector(cls, p):
        """Inverse of :meth:`as_vector`."""
        return cls(**dict(zip(PARAM_NAMES, (float(v) for v in p))))

    def as_dict(self):
        return dataclasses.asdict(self)
