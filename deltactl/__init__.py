"""deltactl: compiled dynamics and controllers of the Delta parallel robot.

>>> from deltactl import Delta, Params
>>> robot = Delta(Params.paper())
>>> robot.ik([0.0, 0.0, 0.7])  # doctest: +SKIP
array([0.29207..., 0.29207..., 0.29207...])
"""

from .params import Params
from .robot import Delta

__version__ = "0.1.0"
__all__ = ["Delta", "Params", "__version__"]
