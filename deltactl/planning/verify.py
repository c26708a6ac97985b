"""Verified, not trusted: every plan is checked on the compiled plant before it is written.

- **Open-loop replay.**  The planned torques, evaluated at every RK4 stage time, drive the
  compiled ``plant_step`` (h = :data:`REPLAY_STEP`, the simulator's step; the held torque
  saturated at the limit as the plant does) from the planned start, nothing fed back; the
  platform (``fk`` of the replayed angles) must stay within :data:`REPLAY_TOLERANCE` of the
  plan at every output sample over the whole cycle.  The plant is not stable at rest, so an
  open loop drifts; if the whole cycle drifts further, each leg is replayed from its own start
  and each must stay within the tolerance (the record says which was done).
- **Limits** at every output sample (1 kHz) *and* every replay stage time: joint torques and
  rates within their limits, and the joint jerk (the difference of the sampled accelerations
  over the sample period) within its limit.
- **The path** at every output sample: the lift clearance
  (:func:`~deltactl.planning.path.clearance_violation`, to :data:`CLEARANCE_ROUNDING` for the
  rounding of ``fk``), every point in reach and at least
  :data:`~deltactl.planning.task.SINGULARITY_THRESHOLD` from a singularity.

:func:`verify` returns the figures (for ``plan.json``) and raises
:class:`~deltactl.errors.PlanningError` naming the first check that fails.
"""

import math

import numpy as np

from deltactl.errors import PlanningError
from deltactl.planning.path import clearance_violation
from deltactl.planning.task import SINGULARITY_THRESHOLD

__all__ = ["verify", "replay", "samples", "REPLAY_STEP", "REPLAY_TOLERANCE", "OUTPUT_RATE", "CLEARANCE_ROUNDING"]

#: RK4 step of the replay (s): the simulator's.
REPLAY_STEP = 1e-4
#: Largest platform deviation (m) of the open-loop replay from the plan.
REPLAY_TOLERANCE = 1e-4
#: Rate of the written samples (Hz).
OUTPUT_RATE = 1000.0
#: Clearance shortfall (m) accepted as the rounding of ``fk``.
CLEARANCE_ROUNDING = 1e-9


def samples(cycle, rate=OUTPUT_RATE):
    """The output samples of a cycle: ``t`` (N,) and ``theta, dtheta, ddtheta, u`` (N, 3) each."""
    n = int(round(cycle.duration * rate))
    t = np.arange(n + 1) / rate
    return (t, *cycle.state(t))


def replay(cycle, t0, t1, state0, h=REPLAY_STEP, torque=None):
    """Integrate the compiled plant from ``state0`` = [theta, dtheta] over ``[t0, t1]`` under the planned torques.

    Returns
    -------
    t : (n + 1,) s
    states : (n + 1, 6)
        ``[theta, dtheta]`` after each step (the first row is ``state0``).
    u_stage : (2 n + 1, 3) N m
        The planned torques at the stage times ``t0 + j h / 2`` (or ``torque(times)``'s, if given).
    """
    robot = cycle.robot
    n = int(round((t1 - t0) / h))
    ts = t0 + np.arange(2 * n + 1) * (h / 2)
    u = cycle.state(ts)[3] if torque is None else torque(ts)
    held = u[0:-1:2]
    # the stage torques as the held torque plus the disturbance input at the stage times (0, h/2, h)
    d = np.stack([np.zeros_like(held), u[1::2] - held, u[2::2] - held], axis=2)  # (n, 3, 3)
    step = robot.library["plant_step"].mapaccum("plan_replay", n)
    p = robot.params.as_vector()
    out = step(np.asarray(state0, float), held.T, d.transpose(1, 0, 2).reshape(3, 3 * n), np.tile(p[:, None], (1, n)),
               np.full((1, n), h), np.full((1, n), robot.params.torque_limit))
    states = np.vstack([np.asarray(state0, float)[None, :], np.asarray(out).T])
    return t0 + np.arange(n + 1) * h, states, u


def _replay_error(cycle, t0, t1, x_plan, t_plan, torque=None):
    """Largest platform distance (m) of the replay from the plan at the output samples in ``[t0, t1]``."""
    th0, dth0 = (a[0] for a in cycle.joints(np.array([t0]))[:2])
    t, states, u_stage = replay(cycle, t0, t1, np.concatenate([th0, dth0]), torque=torque)
    sel = (t_plan >= t0 - 1e-12) & (t_plan <= t1 + 1e-12)
    k = np.rint((t_plan[sel] - t0) / REPLAY_STEP).astype(int)
    x = _fk(cycle.robot, states[k, :3])
    err = np.linalg.norm(x - x_plan[sel], axis=1)
    return float(np.max(np.where(np.isfinite(err), err, np.inf))), u_stage, states


def _fk(robot, theta):
    """Platform points (N, 3) of joint angles (N, 3); NaN where the loops cannot close."""
    return robot.library.batched("fk", len(theta))(np.asarray(theta, float).T, robot.params.as_vector())[0].T


def _limit_figures(task, u, dtheta, ddtheta, u_stage, dtheta_stage, rate):
    """Peaks and margins of the torques, rates and jerk, sampled and at the stage times."""
    lim = task.limits
    jerk = np.diff(ddtheta, axis=0) * rate
    peak = {"torque_Nm": np.max(np.abs(u), axis=0), "speed_rad_s": np.max(np.abs(dtheta), axis=0),
            "jerk_rad_s3": np.max(np.abs(jerk), axis=0)}
    fine = {"torque_Nm": float(np.max(np.abs(u_stage))), "speed_rad_s": float(np.max(np.abs(dtheta_stage)))}
    limits = {"torque_Nm": lim.torque, "speed_rad_s": lim.speed, "jerk_rad_s3": lim.jerk}
    margin = {k: (1 - float(np.max(v)) / limits[k]) if math.isfinite(limits[k]) else None for k, v in peak.items()}
    fine_margin = {k: (1 - v / limits[k]) if math.isfinite(limits[k]) else None for k, v in fine.items()}
    return peak, margin, fine, fine_margin


def verify(task, cycle, path_z_lift):
    """Check ``cycle`` (see the module's docstring); return its figures, or raise :class:`PlanningError`."""
    robot = cycle.robot
    t, theta, dtheta, ddtheta, u = samples(cycle)
    x = _fk(robot, theta)
    replayed, u_stage = _replays(cycle, t, x, u)
    # rates at the stage times, from the plan (the replay's own rates differ by its error only)
    dtheta_stage = cycle.joints(np.arange(len(u_stage)) * (REPLAY_STEP / 2))[1]
    peak, margin, fine, fine_margin = _limit_figures(task, u, dtheta, ddtheta, u_stage, dtheta_stage, OUTPUT_RATE)
    clearance = float(np.max(clearance_violation(x, task.pick, task.place, path_z_lift)))
    zero = np.zeros_like(x)
    sing = robot.library.batched("joint_reference", len(x))(x.T, zero.T, zero.T, robot.params.as_vector())[3]
    sing = float(np.min(sing))
    record = {
        "replay": replayed,
        "peaks": {k: v.tolist() for k, v in peak.items()}, "margins": margin,
        "stage_time_peaks": fine, "stage_time_margins": fine_margin,
        "clearance_shortfall_m": clearance, "min_singularity_measure": sing, "samples": len(t),
    }
    _judge(record)
    return record


def _replays(cycle, t, x, u):
    """The open-loop replays' figures (over the cycle, each leg, each leg under the written torques), and the
    planned torques at the cycle replay's stage times."""
    spans = list(zip(cycle.starts[:-1], cycle.starts[1:]))
    full, u_stage, _ = _replay_error(cycle, 0.0, cycle.duration, x, t)
    legs = [_replay_error(cycle, a, b, x, t)[0] for a, b in spans]

    def written(ts):  # the file's torques, linear between its samples
        return np.column_stack([np.interp(ts, t, u[:, i]) for i in range(3)])

    return {"step_s": REPLAY_STEP, "tolerance_m": REPLAY_TOLERANCE, "cycle_max_error_m": full,
            "leg_max_error_m": legs, "verified_over": "cycle" if full <= REPLAY_TOLERANCE else "each leg",
            "written_torques_leg_max_error_m": [_replay_error(cycle, a, b, x, t, written)[0] for a, b in spans]}, \
        u_stage


def _judge(record):
    """Raise :class:`PlanningError` for the first failed check of a ``record``."""
    rep = record["replay"]
    legs = rep["leg_max_error_m"]
    if rep["cycle_max_error_m"] > REPLAY_TOLERANCE and max(legs) > REPLAY_TOLERANCE:
        raise PlanningError(f"the planned torques replayed open loop on the compiled plant leave the plan by "
                            f"{max(legs):.3g} m (more than {REPLAY_TOLERANCE:g} m): the plan is not consistent "
                            "with the robot's dynamics")
    for where, margins in (("an output sample", record["margins"]),
                           ("a replay stage time", record["stage_time_margins"])):
        for name, m in margins.items():
            if m is not None and m < 0:
                raise PlanningError(f"the plan exceeds its {name.split('_')[0]} limit by {-100 * m:.3g} % at "
                                    f"{where}")
    if record["clearance_shortfall_m"] > CLEARANCE_ROUNDING:
        raise PlanningError(f"the plan dips {record['clearance_shortfall_m']:.3g} m below the lift plane away from "
                            "the pick and place points")
    if not record["min_singularity_measure"] >= SINGULARITY_THRESHOLD:
        raise PlanningError(f"the plan leaves the workspace or passes within {SINGULARITY_THRESHOLD} of a "
                            "singularity")
