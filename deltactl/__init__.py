"""deltactl: compiled dynamics and controllers of the Delta parallel robot.

>>> from deltactl import Delta, Params
>>> robot = Delta(Params.paper())
>>> robot.ik([0.0, 0.0, 0.7])  # doctest: +SKIP
array([0.29207..., 0.29207..., 0.29207...])

The package is layered (docs/architecture.md): :mod:`deltactl.model` (parameters, the compiled
library, :class:`Delta`), :mod:`deltactl.control` (the laws' gains, sensing),
:mod:`deltactl.simulation` (closed-loop runs), :mod:`deltactl.visual` (results folders, figures,
report), the studies (:mod:`deltactl.identification`, :mod:`deltactl.planning`,
:mod:`deltactl.sweep`) and :mod:`deltactl.cli`; this module gathers the public API.
"""

import warnings

from deltactl._version import __version__
from deltactl.errors import (
    DeltactlError,
    GeneratedCodeError,
    InvalidInput,
    InvalidType,
    SimulationDiverged,
)
from deltactl.model.delta import Delta
from deltactl.model.library import model_function
from deltactl.model.params import Params
from deltactl.simulation.batch import simulate_many
from deltactl.simulation.horizon import Horizon
from deltactl.simulation.runner import SimulationResult, simulate

__all__ = ["Delta", "Params", "Horizon", "simulate", "simulate_many", "model_function", "SimulationResult",
           "DeltactlError", "InvalidInput", "InvalidType", "GeneratedCodeError", "SimulationDiverged", "__version__"]


def __getattr__(name):
    """``deltactl.Plan``, the horizon's former name, still resolves (with a DeprecationWarning)."""
    if name == "Plan":
        warnings.warn("deltactl.Plan is now deltactl.Horizon (plan means a pick-and-place plan)",
                      DeprecationWarning, stacklevel=2)
        return Horizon
    raise AttributeError(f"module 'deltactl' has no attribute {name!r}")
