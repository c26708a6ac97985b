"""Identification of a Delta robot's base parameters from its logs, and the experiments that feed it.

- :mod:`~deltactl.identification.base`: the base parameters of the contract, confirmed by the
  numerical rank of the stacked regressor over the workspace (QR with pivoting, SVD).
- :mod:`~deltactl.identification.excitation`: a periodic joint trajectory (finite Fourier series)
  that keeps the platform in the workspace, respects speed and torque limits and minimises the
  condition number of the stacked base regressor (``deltactl excite``).
- :mod:`~deltactl.identification.logs`: reading and checking a log, zero-phase filtering,
  velocities and accelerations.
- :mod:`~deltactl.identification.estimate`: weighted least squares with honest standard deviations,
  and the physical parameters under a stated assumption (``deltactl identify``).
- :mod:`~deltactl.identification.output`: ``identified.json``, ``identified.md`` and the figure.
"""

from deltactl.identification.base import BaseAnalysis, base_analysis, combinations, regressor_rows
from deltactl.identification.estimate import (
           Identification,
           identified_params,
           identify,
           physical_parameters,
)
from deltactl.identification.excitation import Excitation, FourierTrajectory, design_excitation

__all__ = ["BaseAnalysis", "base_analysis", "combinations", "regressor_rows", "Identification", "identify",
           "identified_params", "physical_parameters", "Excitation", "FourierTrajectory", "design_excitation"]
