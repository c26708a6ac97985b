"""The paper's three controllers (section 3): their gains, validated, in the contract's order.

Each controller is a small dataclass of gains; :meth:`gains_vector` lays them out
as :data:`deltactl.contract.GAINS` says, which is the order the compiled laws
``control_<name>`` and closed-loop steps ``step_<name>`` / ``block_<name>`` read.

Notes on the paper
------------------
NN-SMC (eqs. 26-27) is implemented as printed by default: ``u = ... - gamma
s/|s| + (1 + eta) W sigma`` with ``dw_i/dt = -eta sigma_i s``.  The printed
Lyapunov argument has sign slips: (26) into (31) gives ``s^T(+eta W sigma)``
where (32) writes ``-eta s^T W sigma``, and (34) carries ``+s^T eps`` where the
algebra gives ``-s^T eps``; it also uses the weights W themselves, not their
error from ideal weights, in V (eq. 28).  The textbook form (``form="textbook"``)
uses ``V = s^T M s / 2 + sum |w*_i - w_i|^2 / (2 eta)`` with constant ideal
weights, which is negative semi-definite for ``u = ... + W sigma`` (kappa = 1)
and the same learning rule; it is offered as an option, not the default.

``s/|s|`` is guarded at ``s = 0`` as ``s / max(|s|, S_EPS)`` with
``S_EPS = 1e-9`` rad/s (:data:`deltactl.contract.S_EPS`), a boundary layer far below
any tracking error of interest.
"""

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from deltactl.contract import GAINS
from deltactl.errors import InvalidInput, InvalidType
from deltactl.validation import choice, finite_vector3, nonnegative, positive

__all__ = ["CTC", "SMC", "NNSMC", "PD", "ACTC", "CONTROLLERS", "PAPER_CONTROLLERS", "LABELS", "make_controller",
           "DEFAULT_ARCTAN_C", "MAX_H_LAMBDA"]

#: Default c (s/rad) of the smooth switching (2/pi) atan(c s).  Near s = 0 the
#: term is a damping gain Ks c (2/pi), so the loop's fastest rate is about
#: lambda = Ks c (2/pi) / min eig(M_theta) (~1.6e4 1/s for the paper's gains and
#: c = 20); RK4 is stable for h lambda < 2.78.  c = 20 keeps h lambda ~ 1.6 at
#: h = 0.1 ms.  See ``check_stiffness`` and ``bench/stiffness.py``.
DEFAULT_ARCTAN_C = 20.0

#: Largest h * lambda accepted for the arctan SMC (RK4's real-axis limit is 2.78).
MAX_H_LAMBDA = 2.5


class _Controller:
    """Shared behaviour: the gain vector in the contract's order, and the record of the gains."""

    name = ""

    def gain_blocks(self):
        """``{block name: values}`` for every block of ``GAINS[self.name]``."""
        raise NotImplementedError

    def gains_vector(self):
        """The gain vector the compiled law of this controller reads."""
        blocks = self.gain_blocks()
        return np.concatenate([np.atleast_1d(np.asarray(blocks[b], float)) for b, _ in GAINS[self.name]])

    def describe(self):
        """The gains and options, JSON-ready."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out

    def check_stiffness(self, h, min_mass_eig):
        """Refuse gains too stiff for an explicit RK4 step ``h`` (s); nothing to check by default."""

    def initial_state(self, model_params):
        """The controller's own state at t = 0 (after theta and dtheta in ``X``): zeros by default."""
        from deltactl.contract import state_size

        return np.zeros(state_size(self.name) - 6)

    def gains_for(self, model_params):
        """The gain vector for a run on the controllers' model ``model_params`` (most laws ignore it)."""
        return self.gains_vector()


@dataclasses.dataclass
class CTC(_Controller):
    """Computed torque + PD, eqs. (3)-(4).

    Parameters
    ----------
    Kp : float or (3,)
        Position gain (1/s^2), a scalar or the three diagonal entries.
    Kd : float or (3,)
        Velocity gain (1/s).
    """

    Kp: object = 100.0
    Kd: object = 50.0
    name = "ctc"

    def __post_init__(self):
        self.Kp = finite_vector3(self.Kp, "gain Kp", positive_entries=True)
        self.Kd = finite_vector3(self.Kd, "gain Kd", positive_entries=True)

    def gain_blocks(self):
        return {"Kp": self.Kp, "Kd": self.Kd}


@dataclasses.dataclass
class SMC(_Controller):
    """Sliding mode, eq. (17).

    Parameters
    ----------
    Lambda : float or (3,)
        Sliding surface slope (1/s).
    Kpd : float or (3,)
        Gain on s (N m s/rad).
    Ks : float or (3,)
        Switching gain (N m).
    switching : {"sgn", "arctan"}
        ``sgn(s)`` as eq. (17) prints it, or ``(2/pi) atan(arctan_c s)``.
    arctan_c : float
        Sharpness of the arctan switching (s/rad), default :data:`DEFAULT_ARCTAN_C`.
    """

    Lambda: object = 20.0
    Kpd: object = 10.0
    Ks: object = 30.0
    switching: str = "sgn"
    arctan_c: float = DEFAULT_ARCTAN_C
    name = "smc"

    def __post_init__(self):
        self.Lambda = finite_vector3(self.Lambda, "gain Lambda", positive_entries=True)
        self.Kpd = finite_vector3(self.Kpd, "gain Kpd", positive_entries=True)
        self.Ks = finite_vector3(self.Ks, "gain Ks", positive_entries=True)
        self.switching = choice(self.switching, "switching", ("sgn", "arctan"))
        self.arctan_c = positive(self.arctan_c, "arctan_c")

    def gain_blocks(self):
        c = self.arctan_c if self.switching == "arctan" else 0.0  # 0 selects sgn in the compiled law
        return {"Lambda": self.Lambda, "Kpd": self.Kpd, "Ks": self.Ks, "arctan_c": c}

    def check_stiffness(self, h, min_mass_eig):
        """Refuse an arctan switching too stiff for an explicit RK4 step ``h`` (s).

        ``min_mass_eig()`` returns the smallest eigenvalue of the plant's M_theta along
        the reference (kg m^2); it is called only when needed.

        Raises
        ------
        InvalidInput
            If ``h * Ks arctan_c (2/pi) / min_mass_eig`` exceeds :data:`MAX_H_LAMBDA`.
        """
        if self.switching != "arctan":
            return
        m = min_mass_eig()
        ks = float(np.max(self.Ks))
        hl = h * ks * self.arctan_c * (2 / math.pi) / m
        if hl > MAX_H_LAMBDA:
            c_max = MAX_H_LAMBDA * m / (h * ks * 2 / math.pi)
            raise InvalidInput(f"arctan switching c={self.arctan_c:g} is too stiff for RK4 with h={h:g} s "
                               f"(h*lambda = {hl:.2g} > {MAX_H_LAMBDA}); use c <= {c_max:.3g} or a smaller h")


@dataclasses.dataclass
class NNSMC(_Controller):
    """Sliding mode with an RBF network, eqs. (22)-(27).

    Parameters
    ----------
    Lambda, Kpd : float or (3,)
        As in :class:`SMC`.
    eta : float
        Learning rate of ``dw_i/dt = -eta sigma_i s`` (>= 0; 0 switches learning off).
    gamma : float
        Gain of the unit-vector term ``gamma s/|s|`` (N m, >= 0).
    rbf_width, rbf_centre : float or (3,)
        Widths and centres of the Gaussians ``sigma_i = exp(-(s_i - c_i)^2 / width_i^2)`` (rad/s).
    form : {"paper", "textbook"}
        ``(1 + eta) W sigma`` as printed, or ``W sigma`` (see the module notes).
    """

    Lambda: object = 20.0
    Kpd: object = 10.0
    eta: float = 1.0
    gamma: float = 20.0
    rbf_width: object = (1.0, 2.0, 3.0)
    rbf_centre: object = (0.01, 0.02, 0.03)
    form: str = "paper"
    name = "nnsmc"

    def __post_init__(self):
        self.Lambda = finite_vector3(self.Lambda, "gain Lambda", positive_entries=True)
        self.Kpd = finite_vector3(self.Kpd, "gain Kpd", positive_entries=True)
        self.eta, self.gamma = nonnegative(self.eta, "gain eta"), nonnegative(self.gamma, "gain gamma")
        self.rbf_width = finite_vector3(self.rbf_width, "gain rbf_width", positive_entries=True)
        self.rbf_centre = finite_vector3(self.rbf_centre, "gain rbf_centre")
        self.form = choice(self.form, "form", ("paper", "textbook"))

    @property
    def kappa(self):
        """The weight term's factor: ``1 + eta`` as printed, 1 in the textbook form."""
        return 1.0 + self.eta if self.form == "paper" else 1.0

    def gain_blocks(self):
        return {"Lambda": self.Lambda, "Kpd": self.Kpd, "eta": self.eta, "gamma": self.gamma,
                "rbf_width": self.rbf_width, "rbf_centre": self.rbf_centre, "kappa": self.kappa}


@dataclasses.dataclass
class PD(CTC):
    """PD with the model's gravity compensation: ``u = g_hat(theta) - Kp e - Kd de``.

    Not one of the paper's controllers: the law of identification experiments, which
    must not depend on the model being identified beyond its gravity.  Its gains are
    CTC's by name and check, in torque units.

    Parameters
    ----------
    Kp : float or (3,)
        Position gain (N m/rad).
    Kd : float or (3,)
        Velocity gain (N m s/rad).
    """

    Kp: object = 20.0
    Kd: object = 2.0
    name = "pd"


@dataclasses.dataclass
class ACTC(_Controller):
    """Adaptive computed torque (Slotine-Li): ``u = Y(theta, dtheta, v, a) pi_hat - KD s``.

    ``s = de + Lambda e``, ``v = dtheta_d - Lambda e``, ``a = ddtheta_d - Lambda de``; the
    estimate of the regressor parameters follows ``dpi_hat = -Gamma Y^T s`` and stops at its
    lower bound ``pi_min`` (a projection keeping the masses and inertias positive).  It starts
    at the controllers' model (:func:`deltactl.contract.regressor_values`).

    Parameters
    ----------
    Lambda : float or (3,)
        Sliding slope (1/s).
    KD : float or (3,)
        Gain on ``s`` (N m s/rad).
    Gamma : float or (8,)
        Adaptation gains, one per regressor parameter (units of the parameter squared per N m s).
    pi_min : (8,), optional
        Lower bounds of the estimates; default ``min_fraction`` of the initial estimate for the
        masses and inertias, 0 for the reflected inertia and the friction.
    min_fraction : float
        See ``pi_min``.
    adapt_limit : float, optional
        Commanded torque (N m) above which, on any joint, the estimates hold (anti-windup: a
        saturated drive does not apply the law's torque, and adapting on ``s`` then makes the
        estimates drift); default the controllers' model's ``torque_limit`` (``inf``: never).
    """

    Lambda: object = 20.0
    KD: object = 10.0
    Gamma: object = (0.5, 0.5, 0.5, 0.02, 0.02, 0.02, 0.02, 0.5)
    pi_min: object = None
    min_fraction: float = 0.05
    adapt_limit: object = None
    name = "actc"

    def __post_init__(self):
        from deltactl.contract import REGRESSOR_NAMES

        n = len(REGRESSOR_NAMES)
        self.Lambda = finite_vector3(self.Lambda, "gain Lambda", positive_entries=True)
        self.KD = finite_vector3(self.KD, "gain KD", positive_entries=True)
        self.Gamma = _vector(self.Gamma, "gain Gamma", n, minimum=0.0)
        self.pi_min = None if self.pi_min is None else _vector(self.pi_min, "pi_min", n)
        self.min_fraction = nonnegative(self.min_fraction, "min_fraction")
        if self.adapt_limit is not None:
            inf = isinstance(self.adapt_limit, (int, float, np.floating)) and self.adapt_limit == math.inf
            self.adapt_limit = math.inf if inf else positive(self.adapt_limit, "gain adapt_limit")

    def initial_state(self, model_params):
        from deltactl.contract import regressor_values

        return regressor_values(model_params)

    def _bounds(self, model_params):
        if self.pi_min is not None:
            return self.pi_min
        pi0 = self.initial_state(model_params)
        return np.where(np.arange(len(pi0)) < 5, self.min_fraction * pi0, 0.0)

    def gain_blocks(self, model_params=None):
        from deltactl.model.params import Params

        model = model_params if model_params is not None else Params.paper()
        limit = model.torque_limit if self.adapt_limit is None else self.adapt_limit
        return {"Lambda": self.Lambda, "KD": self.KD, "Gamma": self.Gamma, "pi_min": self._bounds(model),
                "adapt_limit": limit}

    def gains_for(self, model_params):
        from deltactl.contract import GAINS

        blocks = self.gain_blocks(model_params)
        return np.concatenate([np.atleast_1d(np.asarray(blocks[b], float)) for b, _ in GAINS[self.name]])


def _vector(value, name, n, minimum=None):
    """``n`` finite numbers (a scalar is repeated), each >= ``minimum`` if given."""
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float).ravel(), (n,)).copy()
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}={value!r} must be a number or {n} numbers") from None
    if not np.all(np.isfinite(a)):
        raise InvalidInput(f"{name}={value!r} is not finite")
    if minimum is not None and np.any(a < minimum):
        raise InvalidInput(f"{name}={value!r} must be >= {minimum:g}")
    return a


CONTROLLERS = {"ctc": CTC, "smc": SMC, "nnsmc": NNSMC, "pd": PD, "actc": ACTC}
#: The paper's three controllers: what ``compare`` runs unless told otherwise.
PAPER_CONTROLLERS = ("ctc", "smc", "nnsmc")
#: Display names of the controllers (figures, tables, reports).
LABELS = {"ctc": "CTC + PD", "smc": "SMC", "nnsmc": "NN-SMC", "pd": "PD + gravity", "actc": "Adaptive CTC"}


def make_controller(controller, gains=None):
    """A controller from its name (``"ctc"``, ``"smc"``, ``"nnsmc"``) or instance, with gain overrides.

    Parameters
    ----------
    controller : str or controller instance
    gains : mapping, optional
        Field overrides, e.g. ``{"Kp": 200}`` or ``{"switching": "arctan"}``; ``None`` values are ignored.

    Raises
    ------
    InvalidInput
        For an unknown controller or option, or an invalid value (naming it).
    """
    if gains is not None and not isinstance(gains, Mapping):
        raise InvalidType(f"gains={gains!r}: give a mapping of gain names to values, "
                          "e.g. {'Kp': 200}")
    gains = {k: v for k, v in dict(gains or {}).items() if v is not None}
    if isinstance(controller, _Controller):
        cls, base = type(controller), controller
    elif isinstance(controller, str):
        if controller not in CONTROLLERS:
            raise InvalidInput(f"unknown controller {controller!r}: choose one of {', '.join(CONTROLLERS)}")
        cls, base = CONTROLLERS[controller], None
    else:
        raise InvalidType(f"controller={controller!r}: give a name ({', '.join(CONTROLLERS)}) or a controller")
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(gains) - fields
    if unknown:
        raise InvalidInput(f"controller {cls.name} has no option {', '.join(sorted(unknown))}; "
                           f"it takes {', '.join(sorted(fields))}")
    return dataclasses.replace(base, **gains) if base is not None else cls(**gains)
