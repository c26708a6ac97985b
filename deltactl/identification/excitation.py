"""Excitation trajectories: periodic joint motions that make the base parameters identifiable.

Each joint follows a finite Fourier series of period ``T`` (``w = 2 pi / T``), K harmonics::

    theta_i(t) = theta0_i + sum_k a_ik / (k w) sin(k w t) - b_ik / (k w) cos(k w t)
    dtheta_i   =            sum_k a_ik cos(k w t) + b_ik sin(k w t)

so the mean velocity is zero and the motion repeats every ``T``.  A periodic series does
not start at rest by itself; :func:`design_excitation` adds the linear conditions
``sum_k a_ik = 0`` (no velocity at t = 0) and ``sum_k k b_ik = 0`` (no acceleration), so
the trajectory starts and ends every period at rest.  The coefficients minimise the
condition number of the base regressor stacked over one period (SI units, as the log
will be), subject to: the platform inside the workspace and both singularity measures
at least :data:`SINGULARITY_MARGIN` (the runtime refuses less than 0.05), ``|dtheta_i|``
at most the speed limit and the torques of the robot's nominal model (compiled
``inverse_dynamics``) at most the torque limit, on a grid of the period; the result is
checked again at 1 kHz.  SLSQP (``scipy.optimize``) runs from a random feasible point
(a random direction of coefficients scaled to the largest feasible amplitude, seeded)
for a bounded number of iterations.
"""

import dataclasses
import math

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.identification.base import evaluate, regressor_rows
from deltactl.identification.estimate import MAX_INFLATION
from deltactl.simulation.trajectories import Trajectory

__all__ = ["FourierTrajectory", "Excitation", "design_excitation", "home_angles", "default_limits",
           "SINGULARITY_MARGIN", "CSV_COLUMNS", "write_csv"]

#: Smallest singularity measure the design allows on its grid (the runtime's threshold is 0.05).
SINGULARITY_MARGIN = 0.08
#: Joint angles the design keeps to (rad): from 45 degrees above the base plane to straight down.
JOINT_RANGE = (-math.pi / 4, math.pi / 2)
#: The design meets this fraction of the speed and torque limits on its grid (the limits hold between points).
GRID_MARGIN = 0.99
#: ... and keeps this far inside the joint range on its grid (rad).
RANGE_MARGIN = 0.01
#: Longest period (s): the design evaluates its 1 kHz samples (period x 1000 rows) 21 times.
MAX_PERIOD = 120.0
#: Lowest rate (Hz) the highest harmonic ``K / T`` may have: identify's default filter cut-off
#: (:data:`deltactl.identification.logs.DEFAULT_CUTOFF`) would remove a faster one from the log.
MAX_HARMONIC_HZ = 30.0
#: Most SLSQP iterations (the default 60 reaches the optima of docs/identification.md's table).
MAX_ITER = 10000
#: Largest condition number of a designed excitation, sqrt of identify's largest variance inflation
#: (:data:`deltactl.identification.estimate.MAX_INFLATION`): designs reach 3.3
#: (docs/identification.md), random ones of the class 10 to 16; one of 1e2 or more excites some
#: parameter too little to trust.
MAX_CONDITION = math.sqrt(MAX_INFLATION)
#: Columns of the trajectory file ``deltactl excite`` writes (1 kHz); ``t,x,y,z`` is the platform path.
CSV_COLUMNS = ("t", "x", "y", "z", "theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3",
               "ddtheta1", "ddtheta2", "ddtheta3", "u1", "u2", "u3")


def _basis(t, period, harmonics):
    """Multipliers of ``a`` and ``b`` (each (N, K)) in theta, dtheta and ddtheta at times ``t``."""
    kw = 2 * math.pi / period * np.arange(1, harmonics + 1)
    s, c = np.sin(np.outer(t, kw)), np.cos(np.outer(t, kw))
    return ((s / kw, -c / kw), (c, s), (-s * kw, c * kw))


class FourierTrajectory(Trajectory):
    """A joint trajectory of finite Fourier series, and the platform path it drives (a :class:`Trajectory`).

    Parameters
    ----------
    robot : deltactl.Delta
        Its geometry maps the joints to the platform (``fk``, ``jacobian``, ``jacobian_dot``).
    period : float
        ``T`` (s).
    theta0 : (3,)
        Offsets (rad).
    a, b : (3, K)
        Coefficients (rad/s), one row per joint.
    """

    name = "fourier"

    def __init__(self, robot, period, theta0, a, b):
        self.robot, self.period = robot, float(period)
        self.theta0 = np.asarray(theta0, float).reshape(3)
        self.a, self.b = np.asarray(a, float).reshape(3, -1), np.asarray(b, float).reshape(3, -1)

    @property
    def harmonics(self):
        """K."""
        return self.a.shape[1]

    @classmethod
    def from_vector(cls, robot, period, harmonics, z):
        """From ``z = [theta0 (3), a (3K), b (3K)]``."""
        z = np.asarray(z, float)
        k = harmonics
        return cls(robot, period, z[:3], z[3:3 + 3 * k].reshape(3, k), z[3 + 3 * k:].reshape(3, k))

    def vector(self):
        """``[theta0, a.ravel(), b.ravel()]``."""
        return np.concatenate([self.theta0, self.a.ravel(), self.b.ravel()])

    def joint(self, t):
        """``(theta, dtheta, ddtheta)`` at times ``t`` (s), each (N, 3): rad, rad/s, rad/s^2."""
        t = np.atleast_1d(np.asarray(t, float))
        out = [ma @ self.a.T + mb @ self.b.T for ma, mb in _basis(t, self.period, self.harmonics)]
        out[0] = out[0] + self.theta0
        return tuple(out)

    def __call__(self, t):
        th, dth, ddth = self.joint(t)
        x = evaluate(self.robot, "fk", th)[0][:, :, 0]
        J = evaluate(self.robot, "jacobian", th)[0]
        Jd = evaluate(self.robot, "jacobian_dot", th, dth)[0]
        dx = np.einsum("nij,nj->ni", J, dth)
        return x, dx, np.einsum("nij,nj->ni", J, ddth) + np.einsum("nij,nj->ni", Jd, dth)

    def describe(self):
        return {"type": self.name, "period": self.period, "theta0": self.theta0.tolist(), "a": self.a.tolist(),
                "b": self.b.tolist()}


def home_angles(robot):
    """Joint angles (rad) of the point on the central axis farthest from both singularities."""
    z = np.linspace(0.05, 3.0, 296) * (robot.params.L1 + robot.params.L2)
    th = evaluate(robot, "ik", np.column_stack([0 * z, 0 * z, z]))[0][:, :, 0]
    s = np.nan_to_num(evaluate(robot, "singularity_measures", np.nan_to_num(th))[0][:, :, 0], nan=-1.0)
    score = np.where(np.all(np.isfinite(th), axis=1), s.min(axis=1), -1.0)
    return th[int(np.argmax(score))]


def default_limits(robot):
    """``(speed limit rad/s, torque limit N m)`` when not given: 3 rad/s, and 3/4 of a finite torque limit
    (room for the feedback of the experiment's controller), else four times the gravity torque at
    :func:`home_angles` (8.6 N m for the paper's robot)."""
    limit = robot.params.torque_limit
    if math.isfinite(limit):
        return 3.0, 0.75 * float(limit)
    return 3.0, 4.0 * float(np.max(np.abs(robot.gravity(home_angles(robot)))))


class _Problem:
    """The design problem on a grid of one period: objective, constraints and their linear parts."""

    def __init__(self, robot, period, harmonics, speed, torque, points, joint_range=None):
        self.robot, self.period, self.k = robot, period, harmonics
        self.speed, self.torque = speed, torque
        lo, hi = JOINT_RANGE if joint_range is None else joint_range
        lo, hi = lo + RANGE_MARGIN, hi - RANGE_MARGIN
        self.basis = _basis(np.arange(points) * (period / points), period, harmonics)
        eye, zeros = np.eye(3), np.zeros((points, 3))

        def linear(i, level):  # theta_i (level 0) or dtheta_i (level 1) at the grid = rows @ z
            ma, mb = self.basis[level]
            return np.hstack([np.outer(np.ones(points), eye[i]) if level == 0 else zeros,
                              np.kron(eye[i], ma), np.kron(eye[i], mb)])

        T = np.vstack([linear(i, 0) for i in range(3)])
        D = np.vstack([linear(i, 1) for i in range(3)])
        # linear inequalities G z + h >= 0: |dtheta| <= speed, lo <= theta <= hi
        self.G = np.vstack([-D / speed, D / speed, -T / (hi - lo), T / (hi - lo)])
        one = np.ones(3 * points)
        self.h = np.concatenate([one, one, one * hi / (hi - lo), -one * lo / (hi - lo)])
        self.D = D
        k = np.arange(1, harmonics + 1)
        self.E = np.vstack([np.concatenate([np.zeros(3), np.kron(eye[i], np.ones(harmonics)), np.zeros(3 * harmonics)])
                            for i in range(3)] +
                           [np.concatenate([np.zeros(3 + 3 * harmonics), np.kron(eye[i], k)]) for i in range(3)])

    def states(self, z):
        traj = FourierTrajectory.from_vector(self.robot, self.period, self.k, z)
        out = [ma @ traj.a.T + mb @ traj.b.T for ma, mb in self.basis]
        out[0] = out[0] + traj.theta0
        return out

    def condition(self, z):
        Y = regressor_rows(self.robot, *self.states(z)).reshape(-1, 6)
        with np.errstate(all="ignore"):
            c = np.linalg.cond(Y)
        return float(c) if np.isfinite(c) else 1e12

    def objective(self, z):
        return math.log(self.condition(z))

    def linear_margin(self, z):
        """``1 -+ dtheta / limit`` and the joint range's margins at the grid (scaled), >= 0 where feasible."""
        return self.G @ z + self.h

    def nonlinear(self, z):
        """``1 - (u / limit)^2`` and ``(s - margin) / margin`` at the grid, >= 0 where feasible."""
        th, dth, ddth = self.states(z)
        u = evaluate(self.robot, "inverse_dynamics", th, dth, ddth)[0][:, :, 0]
        s = evaluate(self.robot, "singularity_measures", th)[0][:, :, 0]
        x = evaluate(self.robot, "fk", th)[0][:, :, 0]
        ok = np.all(np.isfinite(x), axis=1)[:, None]
        s = np.where(ok & np.isfinite(s), s, -1.0)
        u = np.where(ok & np.isfinite(u), u, 10 * self.torque)
        margin = (s - SINGULARITY_MARGIN) / SINGULARITY_MARGIN
        return np.concatenate([(1 - (u / self.torque) ** 2).ravel(), margin.ravel()])

    def feasible(self, z, tol=0.0):
        return bool(np.min(self.linear_margin(z)) >= -tol and np.min(self.nonlinear(z)) >= -tol
                    and np.max(np.abs(self.E @ z)) < 1e-9 + tol)

    def random_feasible(self, rng, theta0):
        """A random direction of coefficients meeting the rest conditions, scaled to the largest feasible size."""
        d = np.concatenate([np.zeros(3), rng.normal(0, 1, 6 * self.k)])
        d -= np.linalg.pinv(self.E) @ (self.E @ d)  # onto sum_k a_k = 0, sum_k k b_k = 0
        base = np.concatenate([theta0, np.zeros(6 * self.k)])
        lo, hi = 0.0, 2.0 * self.speed / np.max(np.abs(self.D @ d))
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.feasible(base + mid * d) else (lo, mid)
        return base + lo * d


@dataclasses.dataclass
class Excitation:
    """A designed excitation trajectory and its figures of merit.

    Attributes
    ----------
    trajectory : FourierTrajectory
    condition : float
        Condition number of the stacked base regressor over one period at 1 kHz (SI units).
    random_conditions : (R,)
        The same for R random feasible trajectories of the same class (the first is the start).
    iterations : int
        SLSQP iterations run; ``message`` its exit message.
    peak_speed, peak_torque : (3,)
        Largest ``|dtheta_i|`` (rad/s) and nominal ``|u_i|`` (N m) per joint at 1 kHz.
    min_singularity : float
        Smallest singularity measure at 1 kHz.
    speed_limit, torque_limit : float
        The limits designed for (rad/s, N m).
    """

    trajectory: FourierTrajectory
    condition: float
    random_conditions: np.ndarray
    iterations: int
    message: str
    peak_speed: np.ndarray
    peak_torque: np.ndarray
    min_singularity: float
    speed_limit: float
    torque_limit: float

    @property
    def random_median(self):
        """Median condition number of the random feasible trajectories."""
        return float(np.median(self.random_conditions))


def _dense(traj, rate=1000.0):
    """One period at ``rate`` (Hz): ``(t, theta, dtheta, ddtheta, nominal u, smallest singularity measure,
    condition number of the stacked base regressor)``."""
    t = np.arange(round(traj.period * rate) + 1) / rate
    th, dth, ddth = traj.joint(t)
    u = evaluate(traj.robot, "inverse_dynamics", th, dth, ddth)[0][:, :, 0]
    s = evaluate(traj.robot, "singularity_measures", th)[0][:, :, 0]
    smin = float(np.min(np.nan_to_num(s, nan=-1.0)))
    cond = float(np.linalg.cond(regressor_rows(traj.robot, th, dth, ddth).reshape(-1, 6)))
    return t, th, dth, ddth, u, smin, cond


def _optimise(problem, start, max_iter, bar=None):
    """SLSQP from the feasible ``start``: ``(best feasible iterate, iterations, exit message)``."""
    from scipy.optimize import minimize

    best = {"z": start, "f": problem.objective(start)}

    def keep_best(z):
        f = problem.objective(z)
        if f < best["f"] and problem.feasible(z, tol=1e-9):
            best.update(z=z.copy(), f=f)

    cons = [{"type": "ineq", "fun": problem.linear_margin, "jac": lambda z: problem.G},
            {"type": "ineq", "fun": problem.nonlinear},
            {"type": "eq", "fun": lambda z: problem.E @ z, "jac": lambda z: problem.E}]
    def step(z):  # once per SLSQP iteration
        if bar is not None:
            bar.update(1)
        keep_best(z)

    res = minimize(problem.objective, start, method="SLSQP", constraints=cons, callback=step,
                   options={"maxiter": int(max_iter), "ftol": 1e-6})
    keep_best(res.x)
    return best["z"], int(res.nit), str(res.message)


def design_excitation(robot, period=5.0, harmonics=5, speed_limit=None, torque_limit=None, seed=0,
                      max_iter=60, random_trials=20, points=None, progress=None):
    """Design an excitation trajectory for ``robot`` (its nominal model gives the torques).

    Parameters
    ----------
    robot : deltactl.Delta
    period : float
        ``T`` (s), the period of the series (the lowest harmonic).
    harmonics : int
        K, harmonics per joint (the highest at ``K / T`` Hz).
    speed_limit, torque_limit : float, optional
        Joint speed (rad/s) and torque (N m) limits; default :func:`default_limits`.
    seed : int
        Seed of the random start and the random comparison trajectories.
    max_iter : int
        SLSQP iterations at most.
    random_trials : int
        Random feasible trajectories whose condition numbers are reported (the median).
    points : int, optional
        Grid points per period for the optimisation (default ``max(150, 30 K)``).
    progress : deltactl.progress.Progress, optional
        Where to show the stages and the iterations (default nowhere).

    Returns
    -------
    Excitation

    Raises
    ------
    InvalidInput
        For invalid options, or limits no trajectory of this class meets.
    """
    from deltactl.progress import QUIET
    from deltactl.validation import integer, positive

    progress = progress or QUIET
    # one harmonic cannot start and end at rest and move: at least 2
    period, harmonics = positive(period, "period"), integer(harmonics, "harmonics", 2, 20)
    _check_period(period, harmonics)
    max_iter = integer(max_iter, "max-iter", minimum=1, maximum=MAX_ITER)
    seed = integer(seed, "seed", minimum=0)
    speed, torque = default_limits(robot)
    speed = speed if speed_limit is None else positive(speed_limit, "speed limit")
    torque = torque if torque_limit is None else positive(torque_limit, "torque limit")
    points = points or max(150, 30 * harmonics)
    problem = _Problem(robot, period, harmonics, GRID_MARGIN * speed, GRID_MARGIN * torque, points)
    theta0 = home_angles(robot)
    if not problem.feasible(np.concatenate([theta0, np.zeros(6 * harmonics)])):
        raise InvalidInput(f"the robot cannot hold its home pose within the torque limit {torque:g} N m; "
                           "raise --torque-limit")
    rng = np.random.default_rng(seed)
    progress.stage(f"{max(1, random_trials)} random feasible trajectories")
    starts = [problem.random_feasible(rng, theta0) for _ in range(max(1, random_trials))]
    with progress.bar(max_iter, "SLSQP, condition number", unit="iter") as bar:
        z, nit, message = _optimise(problem, starts[0], max_iter, bar)
    progress.stage("checking the design at 1 kHz")
    traj = FourierTrajectory.from_vector(robot, period, harmonics, z)
    _, th, dth, _, u, smin, cond = _dense(traj)
    outside = th.min() < JOINT_RANGE[0] or th.max() > JOINT_RANGE[1]
    if smin < 0.05 or outside or np.max(np.abs(dth)) > speed or np.max(np.abs(u)) > torque:
        raise InvalidInput("the excitation design violated its limits between grid points; "
                           "use fewer --harmonics or a longer --period")
    if not cond <= MAX_CONDITION:
        raise InvalidInput(f"this design does not excite the base parameters within the limits "
                           f"(condition number {cond:.3g} > {MAX_CONDITION:g}); too short a period "
                           "moves too little, too long a one too slowly: try one nearer the "
                           "default 5 s, or more --max-iter")
    randoms = np.array([_dense(FourierTrajectory.from_vector(robot, period, harmonics, z))[-1] for z in starts])
    return Excitation(traj, cond, randoms, nit, message, np.max(np.abs(dth), axis=0),
                      np.max(np.abs(u), axis=0), smin, speed, torque)


def _check_period(period, harmonics):
    """Refuse a period whose samples would not fit (:data:`MAX_PERIOD`) or whose highest harmonic
    is faster than :data:`MAX_HARMONIC_HZ`, before any work."""
    if period > MAX_PERIOD:
        raise InvalidInput(f"period={period:g} s is longer than {MAX_PERIOD:g} s "
                           f"({period * 1000:.3g} samples at 1 kHz); log several periods of a "
                           "shorter one instead")
    if harmonics / period > MAX_HARMONIC_HZ:
        raise InvalidInput(f"period={period:g} s puts harmonic {harmonics} at "
                           f"{harmonics / period:.3g} Hz, above identify's {MAX_HARMONIC_HZ:g} "
                           f"Hz filter: give a period of at least "
                           f"{harmonics / MAX_HARMONIC_HZ:.3g} s")


def write_csv(path, excitation, rate=1000.0):
    """Write one period of ``excitation`` at ``rate`` (Hz) with :data:`CSV_COLUMNS` (whole or not at all)."""
    import io

    from deltactl.fileio import atomic_write

    traj = excitation.trajectory
    t = np.arange(round(traj.period * rate) + 1) / rate
    th, dth, ddth = traj.joint(t)
    x = traj(t)[0]
    u = evaluate(traj.robot, "inverse_dynamics", th, dth, ddth)[0][:, :, 0]
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([t, x, th, dth, ddth, u]), delimiter=",", fmt="%.17g",
               header=",".join(CSV_COLUMNS), comments="")
    atomic_write(path, buf.getvalue())
