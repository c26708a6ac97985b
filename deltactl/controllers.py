"""The paper's three controllers (section 3): gains, validation, and their compiled laws.

Each controller is a small dataclass of gains whose :meth:`gains_vector` matches
the order the derive stage wrote to the manifest; the laws themselves are the
compiled functions ``control_<name>`` (one law) and ``step_<name>`` (one RK4
step of the closed loop).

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
``S_EPS = 1e-9`` rad/s (from the manifest), a boundary layer far below any
tracking error of interest.
"""

import dataclasses
import math

import numpy as np

__all__ = ["CTC", "SMC", "NNSMC", "CONTROLLERS", "make_controller", "DEFAULT_ARCTAN_C", "MAX_H_LAMBDA"]

#: Default c (s/rad) of the smooth switching (2/pi) atan(c s).  Near s = 0 the
#: term is a damping gain Ks c (2/pi), so the loop's fastest rate is about
#: lambda = Ks c (2/pi) / min eig(M_theta) (~1.6e4 1/s for the paper's gains and
#: c = 20); RK4 is stable for h lambda < 2.78.  c = 20 keeps h lambda ~ 1.6 at
#: h = 0.1 ms and agrees with CVODES to ~3e-10 rad; c = 50 already chatters
#: numerically (2e-5 rad off), c = 100 by 3e-4 rad.  See ``check_stiffness``.
DEFAULT_ARCTAN_C = 20.0

#: Largest h * lambda accepted for the arctan SMC (RK4's real-axis limit is 2.78).
MAX_H_LAMBDA = 2.5


def _diag3(name, v, positive=True):
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"gain {name}={v!r} is not finite")
    if positive and np.any(a <= 0):
        raise ValueError(f"gain {name}={v!r} must be positive")
    return a


def _scalar(name, v, positive=True):
    try:
        a = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"gain {name}={v!r} is not a number") from None
    if not math.isfinite(a) or (positive and a <= 0):
        raise ValueError(f"gain {name}={v!r} must be a positive number")
    return a


@dataclasses.dataclass
class CTC:
    """Computed torque + PD, eqs. (3)-(4).  ``Kp`` (1/s^2), ``Kd`` (1/s): scalars or 3 diagonals."""

    Kp: object = 100.0
    Kd: object = 50.0
    name = "ctc"

    def __post_init__(self):
        self.Kp, self.Kd = _diag3("Kp", self.Kp), _diag3("Kd", self.Kd)

    def gains_vector(self):
        return np.concatenate([self.Kp, self.Kd])

    def check_stiffness(self, h, min_mass_eig):
        """Nothing to check: CTC has no switching gain."""

    def describe(self):
        return {"Kp": self.Kp.tolist(), "Kd": self.Kd.tolist()}


@dataclasses.dataclass
class SMC:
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
        ``sgn(s)`` as eq. (17) prints it, or ``(2/pi) atan(c s)``.
    c : float
        Sharpness of the arctan switching (s/rad), default :data:`DEFAULT_ARCTAN_C`.
    """

    Lambda: object = 20.0
    Kpd: object = 10.0
    Ks: object = 30.0
    switching: str = "sgn"
    c: float = DEFAULT_ARCTAN_C
    name = "smc"

    def __post_init__(self):
        self.Lambda, self.Kpd = _diag3("Lambda", self.Lambda), _diag3("Kpd", self.Kpd)
        self.Ks = _diag3("Ks", self.Ks)
        if self.switching not in ("sgn", "arctan"):
            raise ValueError(f"switching={self.switching!r}: choose 'sgn' or 'arctan'")
        self.c = _scalar("c", self.c)

    def gains_vector(self):
        c = self.c if self.switching == "arctan" else 0.0  # c <= 0 selects sgn in the compiled law
        return np.concatenate([self.Lambda, self.Kpd, self.Ks, [c]])

    def describe(self):
        return {"Lambda": self.Lambda.tolist(), "Kpd": self.Kpd.tolist(), "Ks": self.Ks.tolist(),
                "switching": self.switching, "c": self.c}

    def check_stiffness(self, h, min_mass_eig):
        """Refuse an arctan switching too stiff for an explicit RK4 step ``h`` (s).

        ``min_mass_eig()`` returns the smallest eigenvalue of the plant's
        M_theta along the reference (kg m^2); it is called only when needed.

        Raises
        ------
        ValueError
            If ``h * Ks c (2/pi) / min_mass_eig`` exceeds :data:`MAX_H_LAMBDA`.
        """
        if self.switching != "arctan":
            return
        min_mass_eig = min_mass_eig()
        hl = h * float(np.max(self.Ks)) * self.c * (2 / math.pi) / min_mass_eig
        if hl > MAX_H_LAMBDA:
            c_max = MAX_H_LAMBDA * min_mass_eig / (h * float(np.max(self.Ks)) * 2 / math.pi)
            raise ValueError(f"arctan switching c={self.c:g} is too stiff for RK4 with h={h:g} s "
                             f"(h*lambda = {hl:.2g} > {MAX_H_LAMBDA}); use c <= {c_max:.3g} or a smaller h")


@dataclasses.dataclass
class NNSMC:
    """Sliding mode with an RBF network, eqs. (22)-(27).

    Parameters
    ----------
    Kpd, Lambda : float or (3,)
        As in :class:`SMC`.
    eta : float
        Learning rate of ``dw_i/dt = -eta sigma_i s``.
    gamma : float
        Gain of the unit-vector term ``gamma s/|s|`` (N m).
    lam, centres : (3,)
        Widths and centres of the Gaussians ``sigma_i = exp(-(s_i - c_i)^2 / lam_i^2)`` (rad/s).
    form : {"paper", "textbook"}
        ``(1 + eta) W sigma`` as printed, or ``W sigma`` (see the module notes).
    """

    Kpd: object = 10.0
    Lambda: object = 20.0
    eta: float = 1.0
    gamma: float = 20.0
    lam: object = (1.0, 2.0, 3.0)
    centres: object = (0.01, 0.02, 0.03)
    form: str = "paper"
    name = "nnsmc"

    def __post_init__(self):
        self.Kpd, self.Lambda = _diag3("Kpd", self.Kpd), _diag3("Lambda", self.Lambda)
        self.eta, self.gamma = _scalar("eta", self.eta), _scalar("gamma", self.gamma)
        self.lam = _diag3("lam", self.lam)
        self.centres = _diag3("centres", self.centres, positive=False)
        if self.form not in ("paper", "textbook"):
            raise ValueError(f"form={self.form!r}: choose 'paper' or 'textbook'")

    def check_stiffness(self, h, min_mass_eig):
        """Nothing to check: the unit-vector term is bounded, not a gain on s."""

    @property
    def kappa(self):
        return 1.0 + self.eta if self.form == "paper" else 1.0

    def gains_vector(self):
        return np.concatenate([self.Lambda, self.Kpd, [self.eta, self.gamma], self.lam,
                               self.centres, [self.kappa]])

    def describe(self):
        return {"Kpd": self.Kpd.tolist(), "Lambda": self.Lambda.tolist(), "eta": self.eta,
                "gamma": self.gamma, "lam": self.lam.tolist(), "centres": self.centres.tolist(),
                "form": self.form}


CONTROLLERS = {"ctc": CTC, "smc": SMC, "nnsmc": NNSMC}


def make_controller(controller, **gains):
    """A controller from its name (``"ctc"``, ``"smc"``, ``"nnsmc"``) or instance, with gain overrides."""
    if isinstance(controller, (CTC, SMC, NNSMC)):
        if gains:
            return dataclasses.replace(controller, **gains)
        return controller
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}: choose one of {', '.join(CONTROLLERS)}")
    cls = CONTROLLERS[controller]
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = set(gains) - fields
    if unknown:
        raise ValueError(f"controller {controller} has no option {', '.join(sorted(unknown))}; "
                         f"it takes {', '.join(sorted(fields))}")
    return cls(**{k: v for k, v in gains.items() if v is not None})
