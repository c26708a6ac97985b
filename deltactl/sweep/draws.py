"""What one sample is: its draws, the model and robot they give, and the rows of a batch of samples.

Sample ``i`` draws, from ``numpy.random.default_rng([seed, i])`` and in this order,
five mismatch factors (m1, m2, mP, I1, I2), a disturbance scale, a payload (kg), the
robot's Coulomb friction (N m), its rotor inertia (kg m^2) and the angle noise (rad,
sampled mode).  Its draws therefore depend only on ``seed`` and ``i``, never on how the
work is split.  :func:`run_batch` is what a worker runs; :func:`batches` hands
out the samples still to run, a batch at a time, without ever listing them all.
"""

import dataclasses
import math

import numpy as np

from deltactl.contract import METRIC_KEYS, MISMATCH_SCALED
from deltactl.control.controllers import make_controller
from deltactl.errors import GeneratedCodeError
from deltactl.model.params import Params
from deltactl.simulation.batch import lockstep_covers
from deltactl.simulation.runner import run_horizon

__all__ = ["DRAW_COLUMNS", "REAL_RANGES", "draw_sample", "sample_params", "sample_sensing", "run_batch", "batches",
           "horizon_for", "warm"]

#: The draws of a sample, as they appear in ``samples.csv``: the five model factors
#: (dimensionless), the disturbance scale (dimensionless), the payload (kg), and the robot's
#: Coulomb friction (N m), rotor inertia (kg m^2) and angle noise (rad) the controllers do not know.
DRAW_COLUMNS = tuple(f"factor_{n}" for n in MISMATCH_SCALED) + (
    "disturbance_scale", "payload_kg", "coulomb_friction_Nm", "rotor_inertia_kgm2", "noise_rad")
#: The real-robot ranges of a sweep (config keys), their draw columns, and their defaults (none of it).
REAL_RANGES = {"coulomb_friction": "coulomb_friction_Nm", "rotor_inertia": "rotor_inertia_kgm2",
               "noise": "noise_rad"}

#: Per-process cache of (duration, h) -> (Delta, Horizon): a worker loads the model and builds the
#: reference once, then reuses them for every batch.
_PLANS = {}


def draw_sample(seed, index, mass_mismatch=(0.7, 1.3), disturbance_scale=(0.0, 2.0), payload=(0.0, 0.5),
                coulomb_friction=(0.0, 0.0), rotor_inertia=(0.0, 0.0), noise=(0.0, 0.0)):
    """The draws of sample ``index``: a dict keyed by :data:`DRAW_COLUMNS`.

    Parameters
    ----------
    seed : int
        The sweep's seed (>= 0).
    index : int
        The sample's index (>= 0).
    mass_mismatch : (lo, hi)
        Range of the five model factors (dimensionless, > 0).
    disturbance_scale : (lo, hi)
        Range of the disturbance amplitude scale (dimensionless, >= 0).
    payload : (lo, hi)
        Range of the extra platform mass (kg, >= 0).
    coulomb_friction, rotor_inertia, noise : (lo, hi)
        Ranges of the robot's Coulomb friction (N m), rotor inertia (kg m^2, at the paper's
        gear ratio 1) and the angle noise (rad); drawn after the others, so sweeps without
        them draw as before.

    Returns
    -------
    dict
        Keyed by :data:`DRAW_COLUMNS`, floats.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    factors = rng.uniform(mass_mismatch[0], mass_mismatch[1], size=len(MISMATCH_SCALED))
    scale = rng.uniform(disturbance_scale[0], disturbance_scale[1])
    extra = rng.uniform(payload[0], payload[1])
    draws = dict(zip(DRAW_COLUMNS, (float(f) for f in factors)))
    draws["disturbance_scale"], draws["payload_kg"] = float(scale), float(extra)
    for rng_range, column in zip((coulomb_friction, rotor_inertia, noise), REAL_RANGES.values()):
        draws[column] = float(rng.uniform(rng_range[0], rng_range[1]))
    return draws


def sample_params(base, draws, model=None):
    """The controllers' model and the robot of one sample.

    Parameters
    ----------
    base : Params
        The paper's robot.
    draws : dict
        As returned by :func:`draw_sample`.
    model : Params, optional
        A fixed controllers' model (``--model``): then the five factors multiply the robot's
        masses and inertias instead, a population of robots around ``base`` under one model.

    Returns
    -------
    (Params, Params)
        The model (``base`` with m1, m2, mP, I1, I2 times their factors) and the
        robot (``base`` with the payload, Coulomb friction and rotor inertia drawn, all
        unknown to the controllers).
    """
    factors = {n: getattr(base, n) * draws[f"factor_{n}"] for n in MISMATCH_SCALED}
    scaled = dataclasses.replace(base, **factors)
    if model is None:
        model = scaled
    else:
        base = scaled
    robot = dataclasses.replace(base, payload=draws["payload_kg"], coulomb_friction=draws["coulomb_friction_Nm"],
                                rotor_inertia=draws["rotor_inertia_kgm2"])
    return model, robot


def sample_sensing(seed, index, draws):
    """The sensing of a sample: its angle noise (seeded per sample), or None without noise."""
    if draws["noise_rad"] == 0:
        return None
    from deltactl.control.sensing import Sensing

    noise_seed = int(np.random.default_rng([int(seed), int(index), 1]).integers(2 ** 62))
    return Sensing(noise=draws["noise_rad"], seed=noise_seed)


def horizon_for(duration, h, mode="continuous", control_rate=1000.0):
    """This process's paper robot and its Horizon over the paper's circle.

    Parameters
    ----------
    duration : float
        Simulated time of each run (s).
    h : float
        RK4 step (s).
    mode : {"continuous", "sampled"}
    control_rate : float
        Hz, in sampled mode.

    Returns
    -------
    (Delta, Horizon)
        Built once per process and options.
    """
    key = (float(duration), float(h), mode, float(control_rate))
    entry = _PLANS.get(key)
    if entry is None:
        from deltactl.model.delta import Delta
        from deltactl.model.params import Params
        from deltactl.simulation.runner import Horizon

        robot = Delta(Params.paper())
        entry = _PLANS[key] = (robot, Horizon(robot, duration=key[0], h=key[1], mode=mode, control_rate=key[3]))
    return entry


def _horizon_of(config):
    return horizon_for(config["duration"], config["h"], config.get("mode", "continuous"),
                    config.get("control_rate", 1000.0))


def warm(duration, h, mode="continuous", control_rate=1000.0):
    """Build this process's Horizon for these options; returns None, so nothing travels back."""
    horizon_for(duration, h, mode, control_rate)


def run_batch(config, indices):
    """Run every controller of ``config`` on the samples ``indices``; return the rows.

    Parameters
    ----------
    config : dict
        ``controllers`` (names), ``mass_mismatch``, ``disturbance_scale``,
        ``payload`` (ranges), ``seed``, ``duration`` (s) and ``h`` (s); optionally
        ``source_hash``, the compiled model the rows must come from.
    indices : sequence of int
        Sample indices.

    Returns
    -------
    list of tuple
        One tuple per sample and controller, in ``samples.csv`` column order
        (metrics NaN if a run diverged before its first output sample,
        ``diverged_at_s`` None for a complete run).

    Raises
    ------
    GeneratedCodeError
        This process's compiled model is not the one ``source_hash`` names.
    """
    robot, plan = _horizon_of(config)
    want = config.get("source_hash")
    have = robot.library.manifest.get("source_hash")
    if want is not None and have != want:
        raise GeneratedCodeError(
            f"this worker's compiled model (source hash {str(have)[:12]}) is not the one the sweep was "
            f"started with ({want[:12]}); install the same deltactl on every worker")
    ctrls = [make_controller(name) for name in config["controllers"]]
    fixed = None if config.get("model") is None else Params(**{k: math.inf if v is None else v
                                                             for k, v in config["model"].items()})
    samples = []
    for i in indices:
        d = draw_sample(config["seed"], i, config["mass_mismatch"], config["disturbance_scale"], config["payload"],
                        *(config.get(k, (0.0, 0.0)) for k in REAL_RANGES))
        samples.append((i, d, *sample_params(robot.params, d, fixed), sample_sensing(config["seed"], i, d)))
    lockstep = [config.get("engine", "lockstep") == "lockstep" and lockstep_covers(plan, s[4])
                for s in samples]
    fast = [s for s, ok in zip(samples, lockstep) if ok]
    results = {ctrl.name: iter(_lockstep(plan, ctrl, fast)) if fast else None for ctrl in ctrls}
    rows = []
    for j, (i, d, model, plant, sensing) in enumerate(samples):
        for ctrl in ctrls:
            res = next(results[ctrl.name]) if lockstep[j] else run_horizon(
                plan, ctrl, model, disturbance=d["disturbance_scale"], params=plant, sensing=sensing)
            metrics = [float(res.metrics.get(k, math.nan)) for k in METRIC_KEYS]
            rows.append((int(i), ctrl.name, *(d[c] for c in DRAW_COLUMNS), *metrics,
                         0 if res.complete else 1, res.diverged_at))
    return rows


def _lockstep(plan, ctrl, samples):
    """The samples' runs of ``ctrl`` in lockstep batches, each lane with its sample's sensing."""
    from deltactl.simulation.batch import Run, run_many

    return run_many(plan, ctrl, [Run(plant, model, d["disturbance_scale"], sensing=sensing)
                                 for _, d, model, plant, sensing in samples])


def batches(samples, done, size):
    """The samples of ``range(samples)`` not in ``done``, as lists of up to ``size`` indices, lazily.

    Parameters
    ----------
    samples : int
        Number of samples of the sweep.
    done : container of int
        Samples already in ``samples.csv`` (tested with ``in``).
    size : int or callable
        Largest batch (>= 1), or ``size(left)``: the next batch's, for ``left`` samples still to
        hand out (batches that shrink toward the end).

    Yields
    ------
    list of int
        Ascending indices; only one batch exists at a time, so a sweep of 10^8
        samples costs no more memory than one of 10.
    """
    left = samples - len(done)
    cap = size(left) if callable(size) else size
    batch = []
    for i in range(samples):
        if i in done:
            continue
        batch.append(i)
        if len(batch) == cap:
            yield batch
            left -= cap
            cap = size(left) if callable(size) else size
            batch = []
    if batch:
        yield batch
