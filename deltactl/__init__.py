"""deltactl: compiled dynamics and controllers of the Delta parallel robot.

>>> from deltactl import Delta, Params
>>> robot = Delta(Params.paper())
>>> robot.ik([0.0, 0.0, 0.7])  # doctest: +SKIP
array([0.29207..., 0.29207..., 0.29207...])
"""

__version__ = "0.1.0"

from .params import Params  # noqa: E402
from .robot import Delta  # noqa: E402
from .simulation import SimulationDiverged, SimulationResult, simulate  # noqa: E402

__all__ = ["Delta", "Params", "simulate", "SimulationResult", "SimulationDiverged", "__version__"]
