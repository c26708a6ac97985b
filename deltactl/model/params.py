"""Physical parameters of the Delta robot (SI units), validated on construction.

The fields, their order in the parameter vector ``p``, defaults, units and bounds
come from :data:`deltactl.contract.PARAMETERS`; nothing here repeats them.
"""

import dataclasses
import math

import numpy as np

from deltactl.contract import MISMATCH_SCALED, PARAM_NAMES, PARAMETERS, PLANT_FIELDS
from deltactl.errors import InvalidInput, InvalidType
from deltactl.model import robot_file
from deltactl.model.robots import INDUSTRIAL
from deltactl.validation import positive, real

__all__ = ["Params", "PARAM_NAMES", "MISMATCH_SCALED"]

INERTIAL_NAMES = MISMATCH_SCALED  # transitional name, removed with the simulation rewrite


class _ParamsMethods:
    """Methods of :class:`Params` (its fields come from the contract)."""

    def __post_init__(self):
        for spec in PARAMETERS + PLANT_FIELDS:
            v = getattr(self, spec.name)
            try:
                v = real(v, f"parameter {spec.name}") if spec.finite or v != math.inf else math.inf
            except InvalidType:
                raise InvalidInput(f"parameter {spec.name}={v!r} is not a number") from None
            if spec.strict and v <= spec.minimum:
                raise InvalidInput(f"parameter {spec.name}={v} must be positive")
            if not spec.strict and v < spec.minimum and spec.minimum == 0:
                raise InvalidInput(f"parameter {spec.name}={v} is negative; it must be >= 0")
            if not spec.strict and v < spec.minimum:
                raise InvalidInput(f"parameter {spec.name}={v} is negative; it must be >= {spec.minimum:g}")
            object.__setattr__(self, spec.name, v)
        if self.L1 + self.L2 <= abs(self.R - self.r):
            raise InvalidInput(
                f"parameter L2={self.L2} is too short to close the loops: "
                f"L1 + L2 must exceed |R - r| = {abs(self.R - self.r):g} m")

    @classmethod
    def paper(cls):
        """The paper's robot (section 4)."""
        return cls()

    @classmethod
    def industrial(cls):
        """A realistic industrial Delta, an Autonox24 RL5-1450 (:data:`deltactl.model.robots.INDUSTRIAL`)."""
        return cls(**INDUSTRIAL)

    def scaled(self, factor):
        """A copy with the inertial parameters (m1, m2, mP, I1, I2) times ``factor``; lengths unchanged."""
        factor = positive(factor, "mismatch factor")
        return dataclasses.replace(self, **{n: getattr(self, n) * factor for n in MISMATCH_SCALED})

    def as_vector(self):
        """The parameter vector ``p`` in :data:`PARAM_NAMES` order, shape (len(PARAM_NAMES),)."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=float)

    @classmethod
    def from_vector(cls, p, **plant):
        """Inverse of :meth:`as_vector` (the plant-only fields, e.g. ``torque_limit``, as keywords)."""
        p = np.asarray(p, dtype=object).ravel()
        if p.shape != (len(PARAM_NAMES),):
            raise InvalidInput(f"a parameter vector has {len(PARAM_NAMES)} entries, got {p.size}")
        # each entry is checked by __post_init__, which names the field of one that is not a number
        values = (v.item() if isinstance(v, np.generic) else v for v in p)
        return cls(**dict(zip(PARAM_NAMES, values)), **plant)

    def as_dict(self):
        """``{name: value}`` of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_toml(cls, path):
        """The robot of a robot file (:mod:`deltactl.model.robot_file`): its ``preset``
        (default the paper's) with the file's values; a ``[sensing]`` table is not read here.

        Raises
        ------
        InvalidInput
            One line naming the file and the key at fault.
        """
        return robot_file.build(cls, robot_file.read_params(path)[1], path)

    def to_toml(self):
        """Every field as a robot file's lines (SI units); :meth:`from_toml` reads them back."""
        return robot_file.params_toml(self)


def _doc():
    lines = ["Geometry, inertia, drive and friction of a Delta robot (SI units).", "",
             "Every field but the last is an entry of the parameter vector ``p`` of the compiled model,",
             "in this order; ``torque_limit`` is applied by the plant.", "", "Parameters", "----------"]
    for spec in PARAMETERS + PLANT_FIELDS:
        unit = f" ({spec.unit})" if spec.unit else ""
        lines += [f"{spec.name} : float, default {spec.default:g}", f"    {spec.doc}{unit}."]
    lines += ["", "Raises", "------", "InvalidInput",
              "    Naming the field, for a non-finite value, one below its bound, or lengths",
              "    that cannot close the loops."]
    return "\n".join(lines)


Params = dataclasses.make_dataclass(
    "Params", [(s.name, float, dataclasses.field(default=s.default)) for s in PARAMETERS + PLANT_FIELDS],
    bases=(_ParamsMethods,), frozen=True, namespace={"__doc__": _doc(), "__module__": __name__})
