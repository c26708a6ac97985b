"""The optimal method: minimum time by direct collocation on the compiled model, solved by IPOPT.

Each leg (pick -> place, then place -> pick) is one problem in ``casadi.Opti``:

- *unknowns*: the durations of its three phases (rise, transfer, descent; :data:`INTERVALS`
  intervals each), the joint angles, rates and accelerations at the knots and the joint jerk
  over each interval.  The jerk is constant over an interval, so the knots follow one another
  exactly (a triple integrator: constraints linear in the knots) and the joint motion is known
  at every instant, not only at the knots;
- *torques* by the compiled, differentiable ``inverse_dynamics`` (:func:`deltactl.model_function`,
  payload included) within the torque limit at the constraint points: the knots and the middle
  of every interval; joint rates within the speed limit at the same points; the jerk within the
  jerk limit (exactly).  After each solve the torques and rates are checked at
  :data:`CHECK_PER_INTERVAL` instants per interval; in an interval where a limit is exceeded, the
  worst instant and the interval's quarters are added, there with the Coulomb friction bounded
  by its largest value (a joint rate crossing zero switches it within a fraction of a
  millisecond, and the solver would otherwise move the switch between any points), and the
  problem is solved again from the last solution and its multipliers, up to
  :data:`MAX_REFINEMENTS` times;
- *the path*, by the compiled ``fk`` at the knots: during the rise within half of
  :data:`~deltactl.planning.path.XY_TOLERANCE` of the start horizontally; during the transfer at
  least :data:`HEIGHT_MARGIN` above the lift plane; during the descent over the end; everywhere
  inside the checked :class:`~deltactl.planning.region.Region`, never below the ends' planes;
- *rest to rest* (zero rates and accelerations at both ends), and the total duration as the cost,
  plus :data:`JERK_WEIGHT` times the integral of the squared jerk, which picks the smoothest of
  the nearly fastest motions (a minimum-time motion's torques otherwise chatter on its singular arcs).

IPOPT uses the exact Hessian through the compiled derivative code.  The first leg starts from
the best baseline, the return leg from the time reversal of the first (which is already its
optimum for a robot without friction).  Bounds sit at :data:`BOUND_FACTOR` of the limits, so
IPOPT's tolerances never cross them.
"""

import dataclasses
import time

import casadi as ca
import numpy as np

from deltactl.errors import PlanningError
from deltactl.model.library import model_function
from deltactl.planning.motion import SplineLeg, torques
from deltactl.planning.path import XY_TOLERANCE
from deltactl.planning.task import PLANNING_FRACTION

__all__ = ["optimal_leg", "guess_from", "reversed_guess", "SolveInfo", "INTERVALS", "MAX_REFINEMENTS",
           "CHECK_PER_INTERVAL", "HEIGHT_MARGIN", "BOUND_FACTOR", "JERK_WEIGHT"]

#: Intervals of the rise, the transfer and the descent of a leg (symmetric, so a leg reverses knot for knot).
INTERVALS = (12, 36, 12)
#: Solves with added constraint points before a leg that still exceeds a limit is refused.
MAX_REFINEMENTS = 4
#: Instants per interval at which torque and rate are checked after a solve.
CHECK_PER_INTERVAL = 40
#: The transfer's knots stay this far (m) above the lift plane, so the motion between them stays above it.
HEIGHT_MARGIN = 2e-4
#: Fraction of each limit at which the problem's bounds sit.
BOUND_FACTOR = PLANNING_FRACTION
#: Weight of the squared jerk (in units of the first guess's largest jerk, integrated over time) added to the
#: duration in the cost: it picks the smoothest of the nearly fastest motions, for 0.04 % more time.
JERK_WEIGHT = 1e-3
_IPOPT = {"print_level": 0, "sb": "yes", "tol": 1e-9, "max_iter": 1000, "max_wall_time": 300.0}
#: IPOPT from the previous solution and its multipliers (a refinement adds a few constraints to it); a warm
#: start that does not converge within its iterations is solved again from the previous solution alone.
_WARM = {"warm_start_init_point": "yes", "mu_init": 1e-4, "warm_start_bound_push": 1e-9,
         "warm_start_mult_bound_push": 1e-9, "warm_start_slack_bound_push": 1e-9, "max_iter": 300}


@dataclasses.dataclass
class SolveInfo:
    """What solving a leg took: IPOPT iterations and wall time (s) over its solves, solves, constraint points."""

    iterations: int = 0
    seconds: float = 0.0
    solves: int = 0
    points: int = 0

    def add(self, iterations, seconds):
        """Count one solve."""
        self.iterations += iterations
        self.seconds += seconds
        self.solves += 1

    def describe(self):
        return dataclasses.asdict(self)


def _rows(v, m):
    return ca.repmat(v, m, 1)


class _Problem:
    """The minimum-time problem of one leg from ``start`` to ``end`` (m)."""

    def __init__(self, robot, task, region, start, end, intervals):
        self.task, self.region, self.n = task, region, tuple(intervals)
        self.start, self.end = np.asarray(start, float), np.asarray(end, float)
        self.th0, self.th1 = robot.ik(start), robot.ik(end)
        self.p = task.params.as_vector()
        self.fc = task.params.coulomb_friction
        self.p_smooth = dataclasses.replace(task.params, coulomb_friction=0.0).as_vector()
        self.ID, self.FK = model_function("inverse_dynamics"), model_function("fk")
        self.z_lift = float(min(task.pick[2], task.place[2]) - task.lift)

    def _path_constraints(self, opti, x):
        """Rise, transfer, descent and region constraints on the platform points ``x`` (3, K + 1) at the knots."""
        n1, n2, _ = self.n
        i1, i2, r = n1, n1 + n2, self.region
        half = (XY_TOLERANCE / 2) ** 2
        for sl, end in ((slice(0, i1 + 1), self.start), (slice(i2, None), self.end)):
            opti.subject_to(((x[0, sl] - end[0]) ** 2 + (x[1, sl] - end[1]) ** 2) / half <= 1)
            opti.subject_to(x[2, sl] <= end[2])
        opti.subject_to(x[2, i1:i2 + 1] <= self.z_lift - HEIGHT_MARGIN)
        rel = [x[0, :] - r.origin[0], x[1, :] - r.origin[1]]
        along = r.direction[0] * rel[0] + r.direction[1] * rel[1]
        across = r.direction[0] * rel[1] - r.direction[1] * rel[0]
        opti.subject_to(opti.bounded(r.along[0], along, r.along[1]))
        opti.subject_to(opti.bounded(-r.side - 1e-9, across, r.side + 1e-9))
        opti.subject_to(opti.bounded(r.top, x[2, :], r.bottom))

    def scale(self, guess):
        """Fix the variables' scales from the first guess (kept through the refinements, for warm starts)."""
        durations, q, jerk = guess
        self.ts = np.maximum(np.asarray(durations, float), 1e-3)
        self.vs, self.acc, self.js = (max(float(np.max(np.abs(a))), 1e-3) for a in (q[:, 3:6], q[:, 6:9], jerk))

    def _limits_at(self, opti, h, th, vd, va, vj, points):
        """Torque and rate bounds at constraint ``points`` = (interval indices, fractions of the interval,
        whether to bound the Coulomb friction by its largest value rather than by its value)."""
        kk, phi, bound_friction = list(points[0]), points[1], points[2]
        tau = _rows(h[:, kk] * ca.DM(phi).T, 3)
        d1, d2, j = self.vs * vd[:, kk], self.acc * va[:, kk], self.js * vj[:, kk]
        th_p = th[:, kk] + tau * d1 + tau ** 2 / 2 * d2 + tau ** 3 / 6 * j
        dth_p, ddth_p = d1 + tau * d2 + tau ** 2 / 2 * j, d2 + tau * j
        lim = self.task.limits
        U = BOUND_FACTOR * lim.torque  # in N m: IPOPT fails on the friction robot with bounds scaled to 1
        if bound_friction:  # u = u_0 + f_c tanh(dtheta / v_s) with |tanh| <= 1, wherever the rate crosses zero
            u0 = self.ID.map(len(kk))(th_p, dth_p, ddth_p, self.p_smooth)
            opti.subject_to(opti.bounded(-U + self.fc, u0, U - self.fc))
        else:
            opti.subject_to(opti.bounded(-U, self.ID.map(len(kk))(th_p, dth_p, ddth_p, self.p), U))
        if np.isfinite(lim.speed):
            opti.subject_to(opti.bounded(-BOUND_FACTOR, dth_p / lim.speed, BOUND_FACTOR))

    def _build(self, batches):
        """The problem with the torque and rate bounds at each batch of points, batch after batch (so a
        refinement only appends constraints, and the previous multipliers warm-start it)."""
        K = sum(self.n)
        opti = ca.Opti()
        v = [opti.variable(3), opti.variable(3, K + 1), opti.variable(3, K + 1), opti.variable(3, K + 1),
             opti.variable(3, K)]
        tv, th, vd, va, vj = v
        T = ca.DM(self.ts) * tv
        h = ca.horzcat(*[ca.repmat(T[i] / n, 1, n) for i, n in enumerate(self.n)])
        H, vs, acc, js = _rows(h, 3), self.vs, self.acc, self.js
        # the triple integrator, exact for a constant jerk; each row in its own unit
        opti.subject_to(th[:, 1:] == th[:, :-1] + H * vs * vd[:, :-1] + H ** 2 / 2 * acc * va[:, :-1]
                        + H ** 3 / 6 * js * vj)
        opti.subject_to(vd[:, 1:] == vd[:, :-1] + H * (acc / vs) * va[:, :-1] + H ** 2 / 2 * (js / vs) * vj)
        opti.subject_to(va[:, 1:] == va[:, :-1] + H * (js / acc) * vj)
        for col, theta in ((0, self.th0), (K, self.th1)):
            opti.subject_to(th[:, col] == theta)
            opti.subject_to(vd[:, col] == 0)
            opti.subject_to(va[:, col] == 0)
        if np.isfinite(self.task.limits.jerk):
            opti.subject_to(opti.bounded(-BOUND_FACTOR, vj * (js / self.task.limits.jerk), BOUND_FACTOR))
        self._path_constraints(opti, self.FK.map(K + 1)(th, self.p))
        opti.subject_to(T >= 1e-3)
        for points in batches:
            self._limits_at(opti, h, th, vd, va, vj, points)
        opti.minimize((ca.sum1(T) + JERK_WEIGHT * ca.sum2(h * ca.sum1(vj ** 2))) / float(np.sum(self.ts)))
        return opti, v, T

    def solve(self, guess, batches, warm=None):
        """Solve from ``guess`` = (phase durations (3,), knots (K+1, 9), jerk (K, 3)), or from the previous
        solution ``warm`` = (x, multipliers); return ``(SplineLeg, (x, multipliers), iterations, seconds)``."""
        opti, (tv, th, vd, va, vj), T = self._build(batches)
        options = dict(_IPOPT)
        if warm is None:
            durations, q, jerk = guess
            for var, value in ((tv, np.asarray(durations) / self.ts), (th, q[:, 0:3].T), (vd, q[:, 3:6].T / self.vs),
                               (va, q[:, 6:9].T / self.acc), (vj, jerk.T / self.js)):
                opti.set_initial(var, value)
        else:
            x, lam = warm
            opti.set_initial(opti.x, x)
            opti.set_initial(opti.lam_g, np.concatenate([lam, np.zeros(opti.ng - len(lam))]))
            options.update(_WARM)
        opti.solver("ipopt", {"print_time": False}, options)
        t0 = time.perf_counter()
        try:
            opti.solve()
        except RuntimeError:
            pass  # judged by the status below
        seconds = time.perf_counter() - t0
        stats = opti.stats()
        status = stats.get("return_status", "unknown")
        if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
            raise _Unsolved(f"IPOPT found no minimum-time motion from {_fmt(self.start)} to {_fmt(self.end)} "
                            f"({status}); try --method polynomial, a lower payload or a larger torque limit",
                            int(stats.get("iter_count", 0)), seconds)
        val = opti.debug.value
        Tk = np.asarray(val(T), float).ravel()
        hk = np.concatenate([np.full(n, Tk[i] / n) for i, n in enumerate(self.n)])
        qk = np.vstack([val(th), self.vs * val(vd), self.acc * val(va)]).T
        leg = SplineLeg(np.concatenate([[0.0], np.cumsum(hk)]), qk, self.js * np.asarray(val(vj)).T)
        warm = (np.asarray(val(opti.x), float).ravel(), np.asarray(val(opti.lam_g), float).ravel())
        return leg, warm, int(stats["iter_count"]), seconds


class _Unsolved(Exception):
    """IPOPT did not converge: the message for the user, and what the attempt cost."""

    def __init__(self, message, iterations, seconds):
        super().__init__(message)
        self.message, self.iterations, self.seconds = message, iterations, seconds


def _solve(problem, guess, batches, warm, info):
    """One solve (warm-started from ``warm`` if given, else from ``guess``), counted in ``info``; a warm start
    that does not converge is solved again from ``guess``.  Returns ``(leg, warm start for the next)``."""
    try:
        leg, warm, iters, seconds = problem.solve(guess, batches, warm)
    except _Unsolved as exc:
        info.add(exc.iterations, exc.seconds)
        if warm is None:
            raise PlanningError(exc.message) from None
        return _solve(problem, guess, batches, None, info)
    info.add(iters, seconds)
    return leg, warm


def _fmt(x):
    return "(" + ", ".join(f"{v:.4g}" for v in x) + ") m"


def base_points(K):
    """The knots (and the end) and the middle of every interval: (interval indices, fractions, False)."""
    kk = np.concatenate([np.arange(K), [K - 1], np.arange(K)])
    return kk, np.concatenate([np.zeros(K), [1.0], np.full(K, 0.5)]), False


def _exceeded(robot, leg, limits):
    """Constraint points to add where ``leg`` exceeds a limit between the current ones (None if nowhere)."""
    K, m = len(leg.jerk), CHECK_PER_INTERVAL
    frac = np.arange(m) / m
    t = (leg.t[:-1, None] + frac[None, :] * np.diff(leg.t)[:, None]).ravel()
    theta, dtheta, ddtheta = leg.joints(t)
    u = torques(robot, theta, dtheta, ddtheta)
    ratio = np.maximum(np.max(np.abs(u), axis=1) / limits.torque, np.max(np.abs(dtheta), axis=1) / limits.speed)
    ratio = ratio.reshape(K, m)
    bad = np.flatnonzero(np.max(ratio, axis=1) > 1 - (1 - BOUND_FACTOR) / 10)
    if not len(bad):
        return None
    # the worst instant, and quarters of the interval with the friction at its largest (a joint rate that
    # crosses zero switches the Coulomb friction within a fraction of a millisecond: the solver would move
    # the switch between any points that bound the friction's value)
    worst = frac[np.argmax(ratio[bad], axis=1)]
    quarters = np.linspace(0.0, 1.0, 5)
    return (np.concatenate([bad, np.repeat(bad, len(quarters))]),
            np.concatenate([worst, np.tile(quarters, len(bad))]), True)


def optimal_leg(robot, task, region, start, end, guess, points=None, intervals=INTERVALS):
    """The minimum-time leg from ``start`` to ``end`` (m), verified between its constraint points.

    Parameters
    ----------
    robot : Delta
        The planned robot (payload included).
    task : Task
    region : Region
    start, end : array_like, (3,)
        m.
    guess : tuple
        ``(phase durations (3,) s, knots (K + 1, 9), jerk (K, 3))``: :func:`guess_from`, :func:`reversed_guess`.
    points : list of tuple, optional
        Batches of constraint points to start with (default one, :func:`base_points`).

    Returns
    -------
    leg : SplineLeg
    batches : list of tuple
        The constraint points of the last solve, batch by batch.
    info : SolveInfo

    Raises
    ------
    PlanningError
        If IPOPT fails, or the leg still exceeds a limit after :data:`MAX_REFINEMENTS` refinements.
    """
    problem = _Problem(robot, task, region, start, end, intervals)
    problem.scale(guess)
    batches = [base_points(sum(intervals))] if points is None else list(points)
    info, warm = SolveInfo(), None
    n1, n2, _ = intervals
    for _ in range(MAX_REFINEMENTS + 1):
        leg, warm = _solve(problem, guess, batches, warm, info)
        info.points = sum(len(b[0]) for b in batches)
        more = _exceeded(robot, leg, task.limits)
        if more is None:
            return leg, batches, info
        batches.append(more)
        guess = (np.diff(leg.t[[0, n1, n1 + n2, -1]]), leg.q, leg.jerk)
    raise PlanningError(f"the minimum-time motion from {_fmt(start)} to {_fmt(end)} still exceeds a limit between "
                        f"its collocation points after {MAX_REFINEMENTS} refinements; try --method polynomial")


def guess_from(robot, leg, start, end, intervals=INTERVALS):
    """An initial guess from any leg: its phases where it leaves the start's and reaches the end's chimney."""
    t = np.linspace(0.0, leg.duration, 4001)
    theta = leg.joints(t)[0]
    x = robot.fk(theta)
    d0 = np.hypot(x[:, 0] - start[0], x[:, 1] - start[1])
    d1 = np.hypot(x[:, 0] - end[0], x[:, 1] - end[1])
    t1 = t[max(int(np.argmax(d0 > XY_TOLERANCE / 2)), 1)]
    t2 = t[min(len(t) - 1 - int(np.argmax(d1[::-1] > XY_TOLERANCE / 2)), len(t) - 2)]
    n1, n2, n3 = intervals
    tk = np.concatenate([np.linspace(0, t1, n1 + 1), np.linspace(t1, t2, n2 + 1)[1:],
                         np.linspace(t2, leg.duration, n3 + 1)[1:]])
    th, dth, ddth = leg.joints(tk)
    jerk = np.diff(ddth, axis=0) / np.diff(tk)[:, None]
    return np.array([t1, t2 - t1, leg.duration - t2]), np.hstack([th, dth, ddth]), jerk


def reversed_guess(leg, batches, intervals=INTERVALS):
    """The time reversal of a solved leg (rates and jerk change sign) as a guess, with its points mirrored."""
    q = leg.q[::-1].copy()
    q[:, 3:6] *= -1
    n1, n2, _ = intervals
    bounds = leg.t[[0, n1, n1 + n2, -1]]
    K = len(leg.jerk)
    return (np.diff(bounds)[::-1].copy(), q, -leg.jerk[::-1]), [(K - 1 - kk, 1.0 - phi, f) for kk, phi, f in batches]
