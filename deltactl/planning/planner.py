"""``plan_cycle``: the pick-and-place cycle of a task by one method, with both baselines, verified.

Both baselines are always planned (their cycle times are part of every record, and the
optimal method starts from the faster one).  The return leg of the optimal method is solved
from the time reversal of the first leg, except on a robot without friction: there the
reversal itself is the return's minimum-time motion (the torques of a motion run backwards
are the same torques backwards in time when no term is odd in the joint rates, so it meets
the same limits, and any faster return would reverse into a faster first leg).
"""

import dataclasses
import time

from deltactl._version import __version__
from deltactl.model.delta import Delta
from deltactl.planning.motion import Cycle
from deltactl.planning.optimal import INTERVALS, SolveInfo, guess_from, optimal_leg, reversed_guess
from deltactl.planning.region import find_region
from deltactl.planning.task import check_task
from deltactl.planning.timescale import LAWS, BaselineLeg, shortest_duration
from deltactl.planning.verify import OUTPUT_RATE, verify
from deltactl.validation import choice

__all__ = ["METHODS", "CyclePlan", "plan_cycle", "reversible"]

#: The planning methods: minimum time by IPOPT, and the two time-scaled baselines.
METHODS = ("optimal",) + tuple(LAWS)


def reversible(params):
    """Whether a motion of the robot run backwards needs the same torques backwards in time (no friction)."""
    return params.damping == 0 and params.coulomb_friction == 0


@dataclasses.dataclass
class CyclePlan:
    """A planned and verified cycle.

    Attributes
    ----------
    task : Task
    method : str
    cycle : Cycle
        The written motion (pick -> place -> pick, each leg started on a tick of the 1 kHz clock).
    baselines : dict
        Per law, its :class:`Cycle`.
    solver : dict or None
        The optimal method's solves (per leg: :class:`SolveInfo`), region and return-leg rule.
    verification : dict
        :func:`deltactl.planning.verify.verify`'s figures.
    planning_time_s : float
        Wall time of :func:`plan_cycle` (s).
    """

    task: object
    method: str
    cycle: Cycle
    baselines: dict
    solver: dict | None
    verification: dict
    planning_time_s: float

    @property
    def cycle_time_s(self):
        """The round trip's duration as written (s): whole milliseconds."""
        return self.cycle.duration

    @property
    def picks_per_minute(self):
        """One pick per round trip."""
        return 60.0 / self.cycle.duration

    @property
    def best_baseline(self):
        """The law whose cycle is the shorter."""
        return min(self.baselines, key=lambda law: self.baselines[law].duration)

    def record(self):
        """The content of ``plan.json``."""
        v, t = self.verification, self.task
        best = self.best_baseline
        rec = {"cycle_time_s": self.cycle_time_s, "picks_per_minute": self.picks_per_minute, "method": self.method,
               "torque_limit_Nm": t.params.torque_limit, "torque_margin": t.torque_margin,
               "planned_torque_limit_Nm": t.limits.torque, "payload_kg": t.payload,
               "peak_torque_Nm": v["peaks"]["torque_Nm"], "peak_speed_rad_s": v["peaks"]["speed_rad_s"],
               "peak_jerk_rad_s3": v["peaks"]["jerk_rad_s3"], "robot": t.robot,
               "torque_limit_source": t.torque_limit_source, "speed_limit_rad_s": t.limits.describe()["speed"],
               "jerk_limit_rad_s3": t.limits.describe()["jerk"], "pick_m": t.pick.tolist(),
               "place_m": t.place.tolist(), "lift_m": t.lift, "z_lift_m": t.path().z_lift,
               "legs": _legs(self.cycle), "output_rate_Hz": OUTPUT_RATE,
               "baselines": {law: {"cycle_time_s": c.duration, "picks_per_minute": 60.0 / c.duration,
                                   "leg_motion_times_s": [leg.duration for leg in c.legs]}
                             for law, c in self.baselines.items()},
               "best_baseline": best, "speedup_over_best_baseline": self.baselines[best].duration / self.cycle_time_s,
               "solver": self.solver, "verification": v, "planning_time_s": self.planning_time_s,
               "params": t.params.as_dict(), "deltactl_version": __version__}
        return rec


def _legs(cycle):
    ends = ("pick", "place", "pick")
    return [{"from": ends[i], "to": ends[i + 1], "start_s": float(cycle.starts[i]), "motion_time_s": leg.duration,
             "rest_s": float(cycle.starts[i + 1] - cycle.starts[i] - leg.duration)} for i, leg in enumerate(cycle.legs)]


def _optimal(robot, task, path, guide):
    """The optimal legs, starting from the baseline cycle ``guide``; and the solver's record."""
    region = find_region(robot, task, path)
    first, batches, info = optimal_leg(robot, task, region, task.pick, task.place,
                                       guess_from(robot, guide.legs[0], task.pick, task.place))
    if reversible(task.params):
        back, back_info, rule = first.reversed(), SolveInfo(), "time reversal of the first leg (no friction)"
    else:
        guess, points = reversed_guess(first, batches)
        back, _, back_info = optimal_leg(robot, task, region, task.place, task.pick, guess, points)
        rule = "solved, from the time reversal of the first leg"
    infos = [info, back_info]
    solver = {"name": "ipopt (casadi.Opti, exact Hessian through the compiled derivative code)",
              "intervals_per_leg": list(INTERVALS), "return_leg": rule, "region": region.describe(),
              "minimum_times_s": [first.duration, back.duration], "legs": [i.describe() for i in infos],
              "iterations": sum(i.iterations for i in infos), "solve_time_s": sum(i.seconds for i in infos)}
    return [first, back], solver


def plan_cycle(task, method="optimal", progress=None):
    """Plan ``task``'s cycle by ``method``, verify it, and return the :class:`CyclePlan`.

    ``progress`` (a :class:`deltactl.progress.Progress`, default none) is told each stage.

    Raises
    ------
    InvalidInput
        If the robot cannot do the task (:func:`~deltactl.planning.task.check_task`).
    PlanningError
        If no motion meets the limits, or the plan fails its verification.
    """
    from deltactl.progress import QUIET

    choice(method, "method", METHODS)
    progress = progress or QUIET
    t0 = time.perf_counter()
    robot = Delta(task.params)
    path = check_task(robot, task)
    progress.stage("baselines, shortest durations by bisection")
    baselines = {law: Cycle(robot, [BaselineLeg(robot, path, law, shortest_duration(robot, path, law, task.limits,
                                                                                   reverse=r), reverse=r)
                                    for r in (False, True)]) for law in LAWS}
    best = min(baselines, key=lambda law: baselines[law].duration)
    solver = None
    if method == "optimal":
        progress.stage("minimum time by IPOPT")
        legs, solver = _optimal(robot, task, path, baselines[best])
        cycle = Cycle(robot, legs)
    else:
        cycle = baselines[method]
    progress.stage("verifying the plan at 1 kHz")
    verification = verify(task, cycle, path.z_lift)
    return CyclePlan(task, method, cycle, baselines, solver, verification, time.perf_counter() - t0)
