"""Pick-and-place planning: minimum-time cycles under the robot's own limits, verified on its compiled model.

>>> from deltactl.planning import make_task, plan_cycle
>>> plan = plan_cycle(make_task("paper", payload=1.0), method="optimal")
>>> plan.cycle_time_s, plan.picks_per_minute

- :mod:`~deltactl.planning.task`: the task (pick, place, lift, payload, limits) and its checks;
- :mod:`~deltactl.planning.path`: the baselines' path and the lift-clearance rule;
- :mod:`~deltactl.planning.timescale`: the baselines (polynomial and cycloidal time laws, bisection);
- :mod:`~deltactl.planning.optimal`: minimum time by IPOPT on the compiled model;
- :mod:`~deltactl.planning.verify`: the open-loop replay and the checks every plan must pass;
- :mod:`~deltactl.planning.output`: the plan folder (``deltactl plan``).
"""

from deltactl.planning.planner import METHODS, CyclePlan, plan_cycle
from deltactl.planning.task import Limits, Task, make_task

__all__ = ["METHODS", "CyclePlan", "plan_cycle", "Limits", "Task", "make_task"]
