"""The contract between ``derive/`` and the runtime: every layout both must agree on, written once.

``derive/`` builds the compiled functions from these definitions and records them in
``generated/manifest.json``; the runtime builds its vectors from the same
definitions and refuses a manifest that records anything else (see
:func:`manifest_contract` and :func:`contract_mismatch`).  Nothing here imports
CasADi, sympy or the compiled model, so both sides can import it freely.

The symbols and sign conventions are those of ``docs/conventions.md``.
"""

import dataclasses
import math

__all__ = [
    "Parameter", "PARAMETERS", "PLANT_FIELDS", "PARAM_NAMES", "MISMATCH_SCALED", "MODEL_OWN", "SHARED",
    "REGRESSOR_PARAMETERS", "REGRESSOR_NAMES", "BASE_PARAMETERS", "BASE_NAMES", "BASE_COLUMNS", "base_matrix",
    "regressor_values", "GAINS", "gain_names", "gain_slices", "CONTROLLER_NAMES", "STATE", "state_size", "state_slices",
    "REFERENCE", "REFERENCE_SIZE", "STAGES", "BLOCK_STEPS", "BATCH", "S_EPS",
    "RUN_CSV_COLUMNS", "COMMANDED_CSV_COLUMNS", "METRIC_KEYS", "paper_circle", "paper_disturbance",
    "manifest_contract", "contract_mismatch",
]


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One entry of the parameter vector ``p`` (or, for :data:`PLANT_FIELDS`, of the plant alone).

    Attributes
    ----------
    name : str
        Field of :class:`deltactl.Params` and position name in ``p``.
    default : float
        The paper's value (SI units).
    unit : str
    kind : {"geometry", "environment", "inertial", "drive", "friction", "limit"}
        What it describes (for the docs).
    minimum : float
        Smallest valid value.
    strict : bool
        The value must exceed ``minimum`` (else it may equal it).
    doc : str
        One-line meaning.
    shared : bool
        The robot and the controllers' model use the same value (taken from ``p``);
        otherwise the model has its own estimate (taken from ``p_hat``).
    scaled : bool
        A model mismatch factor multiplies it (``Params.scaled``).
    finite : bool
        The value must be finite (``torque_limit`` may be ``inf``).
    """

    name: str
    default: float
    unit: str
    kind: str
    minimum: float
    strict: bool
    doc: str
    shared: bool = False
    scaled: bool = False
    finite: bool = True


_P = Parameter
#: The parameter vector ``p`` of every compiled function, in order.
PARAMETERS = (
    _P("L1", 0.3, "m", "geometry", 0.0, True, "upper-arm length", shared=True),
    _P("L2", 0.8, "m", "geometry", 0.0, True, "distal-rod length", shared=True),
    _P("R", 0.266, "m", "geometry", 0.0, True, "base radius (centre to shoulder axis)", shared=True),
    _P("r", 0.04, "m", "geometry", 0.0, True, "platform radius (centre to rod joint)", shared=True),
    _P("m1", 0.416, "kg", "inertial", 0.0, True, "upper-arm mass, centre of mass at L1/2", scaled=True),
    _P("m2", 0.39, "kg", "inertial", 0.0, True, "distal-rod pair mass, centre of mass at L2/2", scaled=True),
    _P("mP", 0.3, "kg", "inertial", 0.0, True, "platform point mass", scaled=True),
    _P("I1", 0.0125, "kg m^2", "inertial", 0.0, True, "upper arm's inertia about the shoulder axis", scaled=True),
    _P("I2", 0.0208, "kg m^2", "inertial", 0.0, True,
       "distal rod's inertia about its centre of mass, perpendicular to the rod", scaled=True),
    _P("g", 9.81, "m/s^2", "environment", 0.0, False, "gravity, along +z (z points down)", shared=True),
    _P("damping", 0.0, "N m s/rad", "friction", 0.0, False, "viscous friction at each shoulder"),
    _P("gear_ratio", 1.0, "", "drive", 0.0, True, "N, motor turns per joint turn", shared=True),
    _P("rotor_inertia", 0.0, "kg m^2", "drive", 0.0, False,
       "J_m, motor rotor inertia at the motor; adds N^2 J_m to each diagonal entry of M_theta"),
    _P("coulomb_friction", 0.0, "N m", "friction", 0.0, False,
       "f_c at the joint: friction torque damping dtheta + f_c tanh(dtheta / v_s)"),
    _P("coulomb_velocity", 0.01, "rad/s", "friction", 0.0, True, "v_s, the smoothing rate of the Coulomb term"),
    _P("payload", 0.0, "kg", "inertial", 0.0, False, "mass added to the platform's point mass (not scaled)"),
)

#: Fields of :class:`deltactl.Params` that are not entries of ``p``: the plant applies them.
PLANT_FIELDS = (
    _P("torque_limit", math.inf, "N m", "limit", 0.0, True,
       "joint torque limit: the plant saturates the commanded torque there", shared=True, finite=False),
)

PARAM_NAMES = tuple(p.name for p in PARAMETERS)
#: Parameters a model mismatch factor multiplies (``Params.scaled``): m1, m2, mP, I1, I2.
MISMATCH_SCALED = tuple(p.name for p in PARAMETERS if p.scaled)
#: Entries of ``p`` the controllers' model takes from its own vector ``p_hat``.
MODEL_OWN = tuple(p.name for p in PARAMETERS if not p.shared)
#: Entries shared by the robot and the controllers' model (taken from ``p``).
SHARED = tuple(n for n in PARAM_NAMES if n not in MODEL_OWN)

#: The parameters the joint torque is linear in, ``u = Y(theta, dtheta, ddtheta) pi``: (name, unit, meaning).
#: ``mP`` is the platform's whole point mass (``mP + payload`` of ``p``) and ``reflected_inertia``
#: the motor's ``N^2 J_m``.
REGRESSOR_PARAMETERS = (
    ("m1", "kg", "upper-arm mass"), ("m2", "kg", "rod-pair mass"), ("mP", "kg", "platform mass with payload"),
    ("I1", "kg m^2", "upper arm about the shoulder"), ("I2", "kg m^2", "rod about its centre"),
    ("reflected_inertia", "kg m^2", "N^2 J_m"), ("damping", "N m s/rad", "viscous friction"),
    ("coulomb_friction", "N m", "Coulomb friction f_c"),
)
REGRESSOR_NAMES = tuple(n for n, _, _ in REGRESSOR_PARAMETERS)
#: The combinations of ``pi`` the joint torques identify (rank 6 of 8: ``I1`` and ``N^2 J_m`` act on
#: the same axis, and the rod pair is equivalent to point masses ``m2/2`` at its two ends plus the
#: rotational inertia ``I2 - m2 L2^2/4``), with their units.  ``base_matrix`` gives ``beta = B pi``.
BASE_PARAMETERS = (
    ("arm_mass", "kg", "m1 + m2"), ("platform_mass", "kg", "mP + 3 m2 / 2"),
    ("joint_inertia", "kg m^2", "I1 + N^2 J_m + m2 L1^2 / 2"), ("rod_inertia", "kg m^2", "I2 - m2 L2^2 / 4"),
    ("damping", "N m s/rad", "damping"), ("coulomb_friction", "N m", "f_c"),
)
BASE_NAMES = tuple(n for n, _, _ in BASE_PARAMETERS)
#: The columns of the regressor that make the base regressor (``Y_base = Y[:, BASE_COLUMNS]``).
BASE_COLUMNS = tuple(REGRESSOR_NAMES.index(n) for n in ("m1", "mP", "I1", "I2", "damping", "coulomb_friction"))


def base_matrix(L1, L2):
    """``B`` (6 x 8) with ``beta = B pi`` for a robot of arm and rod lengths ``L1``, ``L2`` (m)."""
    import numpy as np

    B = np.zeros((len(BASE_NAMES), len(REGRESSOR_NAMES)))
    col = {n: k for k, n in enumerate(REGRESSOR_NAMES)}
    rows = ({"m1": 1, "m2": 1}, {"mP": 1, "m2": 1.5}, {"I1": 1, "reflected_inertia": 1, "m2": L1 ** 2 / 2},
            {"I2": 1, "m2": -L2 ** 2 / 4}, {"damping": 1}, {"coulomb_friction": 1})
    for i, row in enumerate(rows):
        for name, c in row.items():
            B[i, col[name]] = c
    return B


def regressor_values(params):
    """``pi`` of a :class:`deltactl.Params` (``REGRESSOR_NAMES`` order)."""
    import numpy as np

    return np.array([params.m1, params.m2, params.mP + params.payload, params.I1, params.I2,
                     params.gear_ratio ** 2 * params.rotor_inertia, params.damping, params.coulomb_friction])


#: Each controller's gain vector: (name, length) blocks, in order.
#:
#: - CTC, eqs. (3)-(4): ``Kp`` (1/s^2), ``Kd`` (1/s), diagonals.
#: - SMC, eq. (17): sliding slope ``Lambda`` (1/s), ``Kpd`` (N m s/rad), switching gain
#:   ``Ks`` (N m), and ``arctan_c`` (s/rad): ``(2/pi) atan(arctan_c s)`` switching when
#:   positive, ``sgn(s)`` when zero.
#: - NN-SMC, eqs. (22)-(27): ``Lambda``, ``Kpd``, learning rate ``eta``, unit-vector gain
#:   ``gamma`` (N m), RBF widths ``rbf_width`` and centres ``rbf_centre`` (rad/s), and the
#:   weight-term factor ``kappa`` (``1 + eta`` as printed, 1 in the textbook form).
#: - PD with gravity compensation (identification experiments): ``Kp`` (N m/rad), ``Kd`` (N m s/rad).
#: - Adaptive computed torque (Slotine-Li): ``Lambda`` (1/s), ``KD`` (N m s/rad), the adaptation
#:   gains ``Gamma`` and the lower bounds ``pi_min`` of the estimates, one per regressor parameter.
GAINS = {
    "ctc": (("Kp", 3), ("Kd", 3)),
    "smc": (("Lambda", 3), ("Kpd", 3), ("Ks", 3), ("arctan_c", 1)),
    "nnsmc": (("Lambda", 3), ("Kpd", 3), ("eta", 1), ("gamma", 1), ("rbf_width", 3),
              ("rbf_centre", 3), ("kappa", 1)),
    "pd": (("Kp", 3), ("Kd", 3)),
    "actc": (("Lambda", 3), ("KD", 3), ("Gamma", len(REGRESSOR_NAMES)), ("pi_min", len(REGRESSOR_NAMES)),
             ("adapt_limit", 1)),
}
CONTROLLER_NAMES = tuple(GAINS)

#: Each controller's closed-loop state ``X``: (name, length) blocks, in order.  ``W`` is the
#: RBF network's 3 x 3 weight matrix, column-major (column ``w_i`` per neuron); ``pi_hat`` the
#: adaptive controller's estimate of the regressor parameters.
STATE = {
    "ctc": (("theta", 3), ("dtheta", 3)),
    "smc": (("theta", 3), ("dtheta", 3)),
    "nnsmc": (("theta", 3), ("dtheta", 3), ("W", 9)),
    "pd": (("theta", 3), ("dtheta", 3)),
    "actc": (("theta", 3), ("dtheta", 3), ("pi_hat", len(REGRESSOR_NAMES))),
}

#: A reference sample ``ref``: the joint reference and its first two derivatives.
REFERENCE = (("theta_d", 3), ("dtheta_d", 3), ("ddtheta_d", 3))
REFERENCE_SIZE = sum(n for _, n in REFERENCE)

#: One RK4 step ``t -> t + h`` takes the reference and disturbance at these stage times
#: (fractions of ``h``): one column each in ``step_*`` and ``plant_step``.
STAGES = (0.0, 0.5, 1.0)

#: RK4 steps in one ``block_*`` / ``plant_block`` call.  A block takes the reference (and
#: disturbance) at the ``2 * BLOCK_STEPS`` stage times ``t, t + h/2, ..., t + (K - 1/2) h`` and,
#: separately, at ``t + K h``, so that consecutive blocks read consecutive, non-overlapping
#: columns of one array of the stage times ``j h / 2``.
BLOCK_STEPS = 10

#: Samples per call of the ``*_batch`` exports (a C loop over one function, for hot batch evaluations).
BATCH = 16

#: NN-SMC's unit vector ``s/|s|`` is ``s / max(|s|, S_EPS)`` (rad/s): defined at ``s = 0``.
S_EPS = 1e-9

#: Columns of a run's ``trajectory.csv``.
RUN_CSV_COLUMNS = ("t", "theta1", "theta2", "theta3", "theta_d1", "theta_d2", "theta_d3",
                   "x", "y", "z", "x_d", "y_d", "z_d", "u1", "u2", "u3")

#: Keys of ``metrics.json`` (see ``docs/conventions.md``); the torque metrics are of the torque the
#: plant applies; ``max_abs_commanded_torque_Nm`` is of the torque the drives were asked for and
#: ``saturated_fraction`` the fraction of output samples at which a drive saturated.
METRIC_KEYS = (
    "rms_joint_error_rad", "max_joint_error_rad", "rms_platform_error_m", "max_platform_error_m",
    "max_abs_torque_Nm", "torque_total_variation_Nm", "wall_time_s",
    "max_abs_commanded_torque_Nm", "saturated_fraction",
)
#: Columns a run's ``trajectory.csv`` adds when the torque the drives are asked for can differ from
#: the torque applied (a finite torque limit, or a delay): the requested torque, before saturation.
COMMANDED_CSV_COLUMNS = ("u_cmd1", "u_cmd2", "u_cmd3")


def gain_names(controller):
    """Flat names of ``controller``'s gain vector: ``Kp1, Kp2, Kp3, Kd1, ...`` (scalars unnumbered)."""
    return tuple(name if n == 1 else f"{name}{i + 1}" for name, n in GAINS[controller] for i in range(n))


def _slices(blocks):
    out, k = {}, 0
    for name, n in blocks:
        out[name] = slice(k, k + n)
        k += n
    return out


def gain_slices(controller):
    """``{block name: slice}`` of ``controller``'s gain vector."""
    return _slices(GAINS[controller])


def state_size(controller):
    """Length of ``controller``'s closed-loop state."""
    return sum(n for _, n in STATE[controller])


def state_slices(controller):
    """``{block name: slice}`` of ``controller``'s closed-loop state."""
    return _slices(STATE[controller])


def paper_circle(t, radius=0.3, frequency=1.0, z0=0.7):
    """The paper's trajectory at times ``t`` (s): ``(x, dx, ddx)``, each a list of three components.

    ``x = a (1 - cos w t)``, ``y = a sin w t``, ``z = z0`` (m), ``a = radius``,
    ``w = 2 pi frequency``; the paper's is ``a = 0.3`` m, one revolution per second,
    ``z0 = 0.7`` m.  Works for floats and numpy arrays (elementwise); the runtime's
    ``PaperCircle`` and the derive checks both evaluate it.
    """
    a, w = radius, 2 * math.pi * frequency
    cos, sin = _trig(t)
    c, s = cos(w * t), sin(w * t)
    zero = 0.0 * t
    x = [a * (1 - c), a * s, zero + z0]
    dx = [a * w * s, a * w * c, zero]
    ddx = [a * w * w * c, -a * w * w * s, zero]
    return x, dx, ddx


def paper_disturbance(t, scale=1.0):
    """The paper's joint disturbance ``scale * [sin 20t, cos 20t, sin 20t]`` (N m), three components."""
    cos, sin = _trig(t)
    s, c = sin(20 * t), cos(20 * t)
    return [scale * s, scale * c, scale * s]


def _trig(t):
    if isinstance(t, (int, float)):
        return math.cos, math.sin
    import numpy as np

    return np.cos, np.sin


def manifest_contract():
    """The contract as the manifest records it (JSON-ready)."""
    return {
        "parameters": list(PARAM_NAMES),
        "model_own_parameters": list(MODEL_OWN),
        "gains": {c: list(gain_names(c)) for c in GAINS},
        "state": {c: [[name, n] for name, n in STATE[c]] for c in STATE},
        "reference": [[name, n] for name, n in REFERENCE],
        "stages": list(STAGES),
        "block_steps": BLOCK_STEPS,
        "batch": BATCH,
        "regressor": list(REGRESSOR_NAMES),
        "base_parameters": list(BASE_NAMES),
        "s_eps": S_EPS,
    }


def contract_mismatch(recorded):
    """The first difference between a manifest's recorded contract and this one, as a phrase; or None."""
    want = manifest_contract()
    for key, value in want.items():
        have = recorded.get(key)
        if have == value:
            continue
        if key == "gains" and isinstance(have, dict):
            for c, names in value.items():
                if have.get(c) != names:
                    return f"{c}'s gain order ({', '.join(map(str, have.get(c) or []))} there, " \
                           f"{', '.join(names)} here)"
        if key == "state" and isinstance(have, dict):
            for c, blocks in value.items():
                if have.get(c) != blocks:
                    return f"{c}'s closed-loop state layout"
        return f"the {key.replace('_', ' ')}"
    return None
