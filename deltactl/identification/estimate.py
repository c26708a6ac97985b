"""The base parameters of a robot from its logs by weighted least squares, and the physical ones they allow.

The filtered rows of a log (:func:`deltactl.identification.logs.filtered_rows`) give
``u = Y_base beta + e``.  A first ordinary least-squares pass estimates each joint's noise
variance ``sigma_i^2`` from its residuals; the rows of joint ``i`` are then divided by
``sigma_i`` (``W``, ``z``) and ``beta = argmin |z - W beta|``, with covariance
``s^2 (W^T W)^-1``, ``s^2 = |z - W beta|^2 / (rows - 6)`` (about 1), for independent rows.
The filtered rows are not quite independent: white noise through the torques' filter keeps
a correlation ``R`` between rows (known from the filter, 0.08 between neighbours at the
defaults), and the covariance is ``s^2 (W^T W)^-1 W^T R W (W^T W)^-1``; with independent
rows assumed instead, the standard deviations come out about 5 % too small.  The standard
deviations are its diagonal's square roots.

A log that does not excite some base parameter is refused, naming it: the variance
inflation ``[(V^T V)^-1]_jj`` of each column of ``V``, the weighted regressor with unit-norm
columns, must stay below :data:`MAX_INFLATION` (it is 1 for a column orthogonal to the
others and grows without bound as the column becomes a combination of them or vanishes), and
the masses and inertias (never near zero on a physical robot) must come out with relative
standard deviations below :data:`MAX_RELATIVE_STD` (a log too slow to show the inertia).

The physical parameters follow from ``beta`` under one extra assumption, uniform rods
(``I2 = m2 L2^2 / 12``): then ``rod_inertia = -m2 L2^2 / 6`` gives ``m2``, and ``m1``, ``mP``
(the platform's whole point mass, payload included), ``I1 + N^2 J_m`` and ``I2`` follow;
``I1`` takes the robot's drive (``gear_ratio``, ``rotor_inertia``) as known.  The joint
torques depend on ``beta`` alone, so any physical parameters with the same ``beta`` (true
or not) give the same model: the assumption splits ``beta`` into a :class:`~deltactl.Params`,
it does not change the dynamics.
"""

import dataclasses

import numpy as np

from deltactl.contract import BASE_NAMES, BASE_PARAMETERS
from deltactl.errors import InvalidInput
from deltactl.identification.logs import (
    DEFAULT_CUTOFF,
    check_explainable,
    filtered_rows,
    read_log,
)

__all__ = ["Identification", "identify", "weighted_least_squares", "physical_parameters", "identified_params",
           "MAX_INFLATION", "MAX_RELATIVE_STD", "PHYSICAL_NAMES", "ASSUMPTION"]

#: Largest variance inflation of a base parameter's column accepted (see the module notes).
MAX_INFLATION = 1e4
#: Smallest eigenvalue of the information matrix (unit-norm columns) relative to its largest,
#: checked before the solve: below it the matrix is singular to round-off (the variance
#: inflations refuse far earlier).
MIN_INFORMATION = 1e-13
#: Largest relative standard deviation accepted for a mass or inertia combination (the friction parameters
#: may be zero: they are judged by their variance inflation alone).
MAX_RELATIVE_STD = 0.1
#: The base parameters that are never near zero on a physical robot.
INERTIAL = ("arm_mass", "platform_mass", "joint_inertia", "rod_inertia")
#: The physical parameters reported (``mP`` is the platform's whole point mass, payload included).
PHYSICAL_NAMES = ("m1", "m2", "mP", "I1", "I2", "damping", "coulomb_friction")
#: The assumption that splits the base parameters into physical ones.
ASSUMPTION = "uniform rods: I2 = m2 L2^2 / 12 (so m2 = -6 rod_inertia / L2^2); the drive's N^2 J_m as given"


@dataclasses.dataclass
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    beta, std : (6,)
        The base parameters (:data:`deltactl.contract.BASE_NAMES` order) and their standard deviations.
    covariance : (6, 6)
    sigma : (3,)
        Each joint's noise standard deviation in the filtered torques, from the first pass (N m).
    inflation : (6,)
        Variance inflation of each base parameter (see :data:`MAX_INFLATION`).
    condition : float
        Condition number of the weighted regressor with unit-norm columns.
    residual_rms, validation_rms : float or None
        RMS of the filtered torques minus the model's, over the log and the validation log (N m).
    rows, validation_rows : Rows or None
    parameters : dict
        The physical parameters (:data:`PHYSICAL_NAMES`), None where they cannot be recovered.
    problems : list of str
        Why a physical parameter cannot be recovered.
    cutoff : float
        The filter's cut-off (Hz).
    robot : deltactl.Delta
        The robot whose geometry and drive were used.
    """

    beta: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    sigma: np.ndarray
    inflation: np.ndarray
    condition: float
    residual_rms: float
    validation_rms: float | None
    rows: object
    validation_rows: object
    parameters: dict
    problems: list
    cutoff: float
    robot: object

    def base_parameters(self):
        """``{name: {"value": v, "std": s}}`` in the contract's order."""
        return {n: {"value": float(v), "std": float(s)} for n, v, s in zip(BASE_NAMES, self.beta, self.std)}

    def params(self):
        """The identified model as a :class:`deltactl.Params` (see :func:`identified_params`)."""
        return identified_params(self.beta, self.robot.params)


def weighted_least_squares(Y, u, correlation=(1.0,)):
    """``(beta, covariance, sigma)`` of ``u = Y beta`` (see the module notes).

    Parameters
    ----------
    Y : (n, 3, p)
    u : (n, 3)
    correlation : sequence of float
        Correlation of each joint's noise between rows 0, 1, ... apart (1 alone: independent rows).
    """
    n, joints, p = Y.shape
    A, b = Y.reshape(-1, p), u.reshape(-1)
    beta0 = np.linalg.lstsq(A, b, rcond=None)[0]
    r = u - Y @ beta0
    sigma = np.sqrt(np.sum(r ** 2, axis=0) / max(1, n - p / joints))
    sigma = np.maximum(sigma, 1e-12 * max(1e-300, float(np.max(np.abs(u)))))
    Wj, zj = Y / sigma[None, :, None], u / sigma
    W, z = Wj.reshape(-1, p), zj.reshape(-1)
    beta = np.linalg.lstsq(W, z, rcond=None)[0]
    s2 = float(np.sum((z - W @ beta) ** 2) / max(1, len(z) - p))
    try:
        info_inv = np.linalg.inv(W.T @ W)
    except np.linalg.LinAlgError:  # exactly singular (a log that never moves): the caller's excitation check refuses it
        info_inv = np.linalg.pinv(W.T @ W)
    middle = W.T @ W
    for lag, rho in enumerate(correlation[1:n], start=1):  # W^T R W with R the rows' correlation
        cross = np.einsum("ijk,ijl->kl", Wj[:-lag], Wj[lag:])
        middle = middle + rho * (cross + cross.T)
    return beta, s2 * info_inv @ middle @ info_inv, sigma


def _excitation(Y, sigma, path):
    """Variance inflations and the normalised condition number; refuses a base parameter not excited."""
    W = (Y / sigma[None, :, None]).reshape(-1, Y.shape[2])
    norms = np.linalg.norm(W, axis=0)
    V = W / np.where(norms > 0, norms, 1.0)
    with np.errstate(all="ignore"):
        try:
            inflation = np.diag(np.linalg.inv(V.T @ V))
        except np.linalg.LinAlgError:
            inflation = np.full(len(norms), np.inf)
        cond = float(np.linalg.cond(V))
    inflation = np.where((norms > 0) & np.isfinite(inflation) & (inflation > 0), inflation, np.inf)
    bad = [BASE_NAMES[j] for j in np.argsort(-inflation) if inflation[j] > MAX_INFLATION]
    if bad:
        j = BASE_NAMES.index(bad[0])
        raise InvalidInput(f"log {path} does not excite the base parameter{'s' if len(bad) > 1 else ''} "
                           f"{', '.join(bad)} (variance inflation {inflation[j]:.3g} > {MAX_INFLATION:g}); "
                           "record it along an excitation trajectory (deltactl excite)")
    return inflation, cond


def _conditioned(rows, path):
    """Before any solve: the filtered equations are finite, and the information matrix of the
    regressor with unit-norm columns is not numerically singular (a log that excites nothing)."""
    if not (np.all(np.isfinite(rows.Y)) and np.all(np.isfinite(rows.u))):
        raise InvalidInput(f"log {path}: its filtered angles or torques are not finite (angles or "
                           "rates too large for the model); check the log's units (s, rad, N m)")
    A = rows.Y.reshape(-1, rows.Y.shape[2])
    norms = np.linalg.norm(A, axis=0)
    if not np.all(norms > 0):
        name = BASE_NAMES[int(np.argmin(norms))]
        raise InvalidInput(f"log {path} does not excite the base parameter {name} (its regressor "
                           "column is zero); record it along an excitation trajectory "
                           "(deltactl excite)")
    eig = np.linalg.eigvalsh((A / norms).T @ (A / norms))
    if not eig[0] > MIN_INFORMATION * eig[-1]:
        cond = eig[-1] / max(eig[0], 1e-300)
        raise InvalidInput(f"log {path} does not excite the base parameters (its information "
                           f"matrix is singular, condition {cond:.3g}); record it along an "
                           "excitation trajectory (deltactl excite)")


def _precise(beta, std, path):
    """Refuse a mass or inertia combination known to worse than :data:`MAX_RELATIVE_STD`."""
    for name in INERTIAL:
        j = BASE_NAMES.index(name)
        rel = std[j] / abs(beta[j]) if beta[j] != 0 else np.inf
        if rel > MAX_RELATIVE_STD:
            raise InvalidInput(f"log {path} does not excite the base parameter {name} enough (relative standard "
                               f"deviation {100 * rel:.3g} % > {100 * MAX_RELATIVE_STD:g} %); record it along an "
                               "excitation trajectory (deltactl excite)")


def _rms(rows, beta):
    return float(np.sqrt(np.mean((rows.u_all - rows.Y_all @ beta) ** 2)))


def identify(log, robot, validate=None, cutoff=DEFAULT_CUTOFF, held=True):
    """Identify the base parameters of ``robot`` from ``log`` (a path or a :class:`~.logs.Log`).

    Parameters
    ----------
    log : path-like or Log
    robot : deltactl.Delta
        Its geometry, gravity, Coulomb smoothing rate and drive; its masses and friction are not used.
    validate : path-like or Log, optional
        A second log on which the model's torques are compared.
    cutoff : float
        The zero-phase filter's cut-off (Hz).
    held : bool
        The logged torques are held from their sample to the next (default; see
        :func:`~.logs.filtered_rows`), or are the values at the sample times.

    Returns
    -------
    Identification

    Raises
    ------
    InvalidInput
        For a log that cannot be used (see :func:`~.logs.read_log`) or does not excite every base parameter.
    """
    log = log if hasattr(log, "theta") else read_log(log, cutoff)
    check_explainable(log, robot)
    rows = filtered_rows(log, robot, cutoff, held)
    _conditioned(rows, log.path)
    beta, cov, sigma = weighted_least_squares(rows.Y, rows.u, rows.correlation)
    inflation, cond = _excitation(rows.Y, sigma, log.path)
    _precise(beta, np.sqrt(np.diag(cov)), log.path)
    vrows = None
    if validate is not None:
        validate = validate if hasattr(validate, "theta") else read_log(validate, cutoff)
        check_explainable(validate, robot)
        vrows = filtered_rows(validate, robot, cutoff, held)
    params, problems = physical_parameters(beta, robot.params)
    return Identification(beta, np.sqrt(np.diag(cov)), cov, sigma, inflation, cond, _rms(rows, beta),
                          None if vrows is None else _rms(vrows, beta), rows, vrows, params, problems, cutoff, robot)


def physical_parameters(beta, params):
    """The physical parameters of ``beta`` under :data:`ASSUMPTION`, and why any cannot be recovered.

    Parameters
    ----------
    beta : (6,)
        Base parameters (contract order).
    params : deltactl.Params
        The robot's lengths ``L1``, ``L2`` and drive (``gear_ratio``, ``rotor_inertia``).

    Returns
    -------
    values : dict
        :data:`PHYSICAL_NAMES` to a value (SI units), or None where it cannot be recovered.
    problems : list of str
        One phrase per parameter that cannot be recovered.
    """
    b = dict(zip(BASE_NAMES, (float(v) for v in beta)))
    out = dict.fromkeys(PHYSICAL_NAMES)
    out["damping"], out["coulomb_friction"] = b["damping"], b["coulomb_friction"]
    problems = []
    m2 = -6.0 * b["rod_inertia"] / params.L2 ** 2
    if m2 <= 0:
        problems.append(f"m2 (and m1, mP, I1, I2 with it): rod_inertia = {b['rod_inertia']:.4g} kg m^2 is not "
                        "negative, as uniform rods would make it")
        return out, problems
    reflected = params.gear_ratio ** 2 * params.rotor_inertia
    out.update(m2=m2, I2=m2 * params.L2 ** 2 / 12)
    for name, value, unit in (("m1", b["arm_mass"] - m2, "kg"), ("mP", b["platform_mass"] - 1.5 * m2, "kg"),
                              ("I1", b["joint_inertia"] - m2 * params.L1 ** 2 / 2 - reflected, "kg m^2")):
        if value > 0:
            out[name] = value
        else:
            problems.append(f"{name} comes out {value:.4g} {unit}, not positive")
    return out, problems


def identified_params(beta, params):
    """A full :class:`deltactl.Params` with base parameters ``beta``: ``params``' geometry, gravity, drive and
    ``v_s``, the physical parameters of :func:`physical_parameters`, ``payload`` 0 (it is in ``mP``) and a
    negative friction estimate (noise about zero) taken as 0.

    Raises
    ------
    InvalidInput
        Naming the parameters that cannot be recovered.
    """
    values, problems = physical_parameters(beta, params)
    if problems:
        raise InvalidInput(f"the identified base parameters make no physical robot under {ASSUMPTION}: "
                           + "; ".join(problems))
    values["damping"], values["coulomb_friction"] = max(0.0, values["damping"]), max(0.0, values["coulomb_friction"])
    return dataclasses.replace(params, payload=0.0, **values)


def base_units():
    """``{name: unit}`` of the base parameters."""
    return {n: u for n, u, _ in BASE_PARAMETERS}
