"""Every exported function, once: its name, builder and one-line doc, in export order; and the check-only helpers.

:func:`derive.export.export` writes the C, the header comment and the manifest in
:data:`EXPORTS` order with these docs; ``python -m derive`` prints their operation
counts; ``tests/model/test_generated.py`` rebuilds every one of them from here.
:data:`CHECK_HELPERS` are internal functions of the derive checks, never exported.

A builder is ``build(name, s) -> casadi.Function`` for a :class:`derive.functions.Symbols`
``s``; it may reuse a function registered before it (``s.built[name]``).
:data:`DIFFERENTIABLE` names the exports that carry derivative code
(:func:`build_derivatives`, :mod:`derive.derivatives`), exported after them.
"""

import dataclasses
from collections.abc import Callable

import casadi as ca

from deltactl.contract import BATCH, BLOCK_STEPS

from .closed_loop import (
    block_function,
    control_function,
    plant_block_function,
    plant_step_function,
    step_function,
)
from .derivatives import derivative_functions
from .functions import Symbols, lean
from .regressor import base_regressor, regressor, slotine_li_regressor
from .separation import separation_matrix

__all__ = [
    "Entry", "MODEL_FUNCTIONS", "CLOSED_LOOP_FUNCTIONS", "EXPORTS", "DOCS", "CHECK_HELPERS", "DIFFERENTIABLE",
    "build", "build_model_functions", "build_check_helpers", "build_exports", "build_derivatives",
]


@dataclasses.dataclass(frozen=True)
class Entry:
    """One registered function.

    Attributes
    ----------
    name : str
        The function's name (in C, the header and the manifest).
    doc : str
        One-line description (header comment and manifest).
    build : callable
        ``build(name, s) -> casadi.Function``.
    """

    name: str
    doc: str
    build: Callable


_T, _TD, _TDD = ("theta", "p"), ("theta", "dtheta", "p"), ("theta", "dtheta", "ddtheta", "p")


def _batch(source):
    """Builder of ``source`` mapped over ``BATCH`` columns (one ``p``): a C loop over one function."""
    def build(name, s):
        f = s.built[source]
        return f.map(name, "serial", BATCH, [f.n_in() - 1], [])

    return build


#: The model: kinematics, eq. (2) and eq. (1), all functions of ``p``.
MODEL_FUNCTIONS = (
    Entry("fk", "forward kinematics, platform point x (m); NaN where the loops cannot close",
          lean(_T, ("x",), lambda s: [s.model.x])),
    Entry("ik", "inverse kinematics, elbow-out joint angles theta (rad); NaN if unreachable",
          lean(("x", "p"), ("theta",), lambda s: [s.geometry.ik(s.x)])),
    Entry("jacobian", "J with dx = J dtheta (m/rad)", lean(_T, ("J",), lambda s: [s.model.J])),
    Entry("jacobian_dot", "dJ/dt along dtheta, so that ddx = J ddtheta + Jdot dtheta",
          lean(_TD, ("Jdot",), lambda s: [s.model.Jdot])),
    Entry("mass_matrix", "reduced mass matrix M_theta (kg m^2)", lean(_T, ("M",), lambda s: [s.model.M])),
    Entry("coriolis", "Christoffel-consistent C_theta (Mdot - 2C skew-symmetric)",
          lean(_TD, ("C",), lambda s: [s.model.coriolis_matrix()])),
    Entry("coriolis_vector", "C_theta(theta, dtheta) dtheta (N m), cheaper than the matrix",
          lean(_TD, ("c",), lambda s: [s.model.c])),
    Entry("gravity", "g_theta = dV/dtheta (N m)", lean(_T, ("g",), lambda s: [s.model.g])),
    Entry("damping", "D_theta (N m s/rad)", lean(_TD, ("D",), lambda s: [s.model.D])),
    Entry("friction", "joint friction torque damping dtheta + f_c tanh(dtheta / v_s) (N m)",
          lean(_TD, ("tau_f",), lambda s: [s.model.friction])),
    Entry("forward_dynamics", "ddtheta of eq. (2) for joint torques u (N m)",
          lean(("theta", "dtheta", "u", "p"), ("ddtheta",), lambda s: [s.model.forward_dynamics(s.u)])),
    Entry("inverse_dynamics", "joint torques u (N m) of eq. (2)",
          lean(_TDD, ("u",), lambda s: [s.model.inertial_times(s.ddtheta) + s.model.friction])),
    Entry("energy", "kinetic and potential energy T, V (J)",
          lean(_TD, ("T", "V"), lambda s: [ca.dot(s.dtheta, ca.mtimes(s.model.M, s.dtheta)) / 2, s.model.V])),
    Entry("singularity_measures",
          "[min_i |u_i . a_i|, |det A|] in [0, 1]; 0 at a serial / parallel singularity",
          lean(_T, ("sing",), lambda s: [s.geometry.singularity_measures(s.model.q)])),
    Entry("joint_reference",
          "theta_d = ik(x), J^-1 dx, J^-1 (ddx - Jdot dtheta_d) and singularity_measures",
          lean(("x", "dx", "ddx", "p"), ("theta", "dtheta", "ddtheta", "sing"), lambda s: list(s.joint_reference))),
    Entry("full_coordinates", "redundant coordinates q = [theta, psi, x] on the loop-closure manifold",
          lean(_T, ("q",), lambda s: [s.model.q])),
    Entry("full_velocity", "dq = R dtheta", lean(_TD, ("dq",), lambda s: [s.model.dq])),
    Entry("full_mass_matrix", "12 x 12 mass matrix M(q) of eq. (1)",
          lean(("q", "p"), ("M",), lambda s: [s.redundant.mass_matrix(s.q)])),
    Entry("full_coriolis", "12 x 12 Christoffel matrix C(q, dq) of eq. (1)",
          lean(("q", "dq", "p"), ("C",), lambda s: [s.redundant.coriolis(s.q, s.dq)])),
    Entry("full_gravity", "12-vector g(q) = dV/dq of eq. (1)",
          lean(("q", "p"), ("g",), lambda s: [s.redundant.gravity(s.q)])),
    Entry("constraint", "loop-closure residual phi(q) (9, m)", lean(("q", "p"), ("phi",), lambda s: [s.phi])),
    Entry("constraint_jacobian", "Phi = dphi/dq (9 x 12)", lean(("q", "p"), ("Phi",), lambda s: [s.Phi])),
    Entry("constraint_bias", "dPhi/dt dq, for Phi ddq = -dPhi/dt dq (9)",
          lean(("q", "dq", "p"), ("Phidot_dq",), lambda s: [ca.jtimes(ca.mtimes(s.Phi, s.dq), s.q, s.dq)])),
    Entry("joint_reference_batch", "joint_reference of BATCH samples (columns), one p", _batch("joint_reference")),
    Entry("regressor", "Y (3 x 8) with u = Y(theta, dtheta, ddtheta) pi, pi the regressor parameters",
          lean(_TDD, ("Y",), lambda s: [regressor(s.theta, s.dtheta, s.ddtheta, s.p)])),
    Entry("slotine_li_regressor", "Y (3 x 8) with Y pi = M a + C(theta, dtheta) v + g + friction(v)",
          lean(("theta", "dtheta", "v", "a", "p"), ("Y",),
               lambda s: [slotine_li_regressor(s.theta, s.dtheta, s.v, s.a, s.p)])),
    Entry("base_regressor", "Y_base (3 x 6) with u = Y_base beta, beta the base parameters",
          lean(_TDD, ("Y_base",), lambda s: [base_regressor(s.theta, s.dtheta, s.ddtheta, s.p)])),
)


def _law(controller):
    return lambda name, s: control_function(controller)


def _step(controller):
    return lambda name, s: step_function(controller)


def _block(controller):
    return lambda name, s: block_function(s.built[f"step_{controller}"], controller)


#: The controllers and the compiled closed loops (:mod:`derive.closed_loop`).
CLOSED_LOOP_FUNCTIONS = (
    Entry("control_ctc", "computed torque + PD, eqs. (3)-(4): u, dW = 0", _law("ctc")),
    Entry("control_smc", "sliding mode, eq. (17): u, dW = 0", _law("smc")),
    Entry("control_nnsmc", "sliding mode with RBF network, eqs. (22)-(27): u, dW", _law("nnsmc")),
    Entry("step_ctc", "one RK4 step of the continuous-mode CTC closed loop", _step("ctc")),
    Entry("block_ctc", f"{BLOCK_STEPS} chained step_ctc: state after, torque at the start", _block("ctc")),
    Entry("step_smc", "one RK4 step of the continuous-mode SMC closed loop", _step("smc")),
    Entry("block_smc", f"{BLOCK_STEPS} chained step_smc: state after, torque at the start", _block("smc")),
    Entry("step_nnsmc", "one RK4 step of the continuous-mode NN-SMC closed loop", _step("nnsmc")),
    Entry("block_nnsmc", f"{BLOCK_STEPS} chained step_nnsmc: state after, torque at the start", _block("nnsmc")),
    Entry("plant_step", "one RK4 step of eq. (2) under a held torque (sampled mode)",
          lambda name, s: plant_step_function()),
    Entry("plant_block", f"{BLOCK_STEPS} chained plant_step under one held torque",
          lambda name, s: plant_block_function(s.built["plant_step"])),
    Entry("control_pd", "PD with the model's gravity compensation (identification runs): u, dz empty",
          _law("pd")),
    Entry("step_pd", "one RK4 step of the continuous-mode PD closed loop", _step("pd")),
    Entry("block_pd", f"{BLOCK_STEPS} chained step_pd: state after, torque at the start", _block("pd")),
    Entry("control_actc", "Slotine-Li adaptive computed torque: u, and the rate of the estimate pi_hat",
          _law("actc")),
    Entry("step_actc", "one RK4 step of the continuous-mode adaptive closed loop", _step("actc")),
    Entry("block_actc", f"{BLOCK_STEPS} chained step_actc: state after, torque at the start", _block("actc")),
)

#: Every exported function, in export order.
EXPORTS = MODEL_FUNCTIONS + CLOSED_LOOP_FUNCTIONS
#: ``{name: one-line doc}`` of :data:`EXPORTS`.
DOCS = {e.name: e.doc for e in EXPORTS}

#: The exports that carry derivative code (:mod:`derive.derivatives`: first and second order,
#: exact), in export order.  Not the closed-loop steps and blocks: their second-order code
#: would be about 85,000 operations per step (2 MB of C each); the plant and the laws
#: compose into any closed loop in CasADi instead.
DIFFERENTIABLE = (
    "fk", "ik", "jacobian", "mass_matrix", "coriolis_vector", "gravity", "forward_dynamics",
    "inverse_dynamics", "energy", "control_ctc", "control_smc", "control_nnsmc", "plant_step",
)


def _separation_matrix_of_q(name, s):
    q = ca.SX.sym("q", s.q.numel())
    return ca.Function(name, [q, s.p], [separation_matrix(s.geometry, q)], ["q", "p"], ["R"])


def _separation_rate_ad(name, s):
    q, dq = ca.SX.sym("q", s.q.numel()), ca.SX.sym("dq", s.dq.numel())
    R = separation_matrix(s.geometry, q)
    dR = ca.reshape(ca.jtimes(ca.vec(R), q, dq), R.shape[0], R.shape[1])
    return ca.Function(name, [q, dq, s.p], [dR], ["q", "dq", "p"], ["dR"])


#: Internal functions of the derive checks (never exported).
CHECK_HELPERS = (
    Entry("separation_matrix", "R(q) of any q, structured (12 x 3)", _separation_matrix_of_q),
    Entry("separation_rate", "dR/dt along dtheta on the manifold, structured (12 x 3)",
          lambda name, s: ca.Function(name, [s.theta, s.dtheta, s.p], [s.model.dR],
                                      ["theta", "dtheta", "p"], ["dR"])),
    Entry("separation_rate_ad", "dR/dt of R(q) along dq, by automatic differentiation (12 x 3)",
          _separation_rate_ad),
)


def build(entries, symbols=None):
    """Build ``entries`` in order.

    Parameters
    ----------
    entries : sequence of Entry
    symbols : derive.functions.Symbols, optional
        Shared symbols (and the functions built so far); a fresh set by default.

    Returns
    -------
    dict of str to casadi.Function
        ``entries``' functions, by name, in order.
    """
    s = Symbols() if symbols is None else symbols
    for e in entries:
        f = e.build(e.name, s)
        if f.name() != e.name:
            raise RuntimeError(f"registry entry {e.name!r} built a function named {f.name()!r}")
        s.built[e.name] = f
    return {e.name: s.built[e.name] for e in entries}


def build_model_functions(symbols=None):
    """The model functions (:data:`MODEL_FUNCTIONS`), those the derive checks test."""
    return build(MODEL_FUNCTIONS, symbols)


def build_check_helpers(symbols=None):
    """The derive checks' internal helpers (:data:`CHECK_HELPERS`)."""
    return build(CHECK_HELPERS, symbols)


def build_exports(symbols=None):
    """Every exported function (:data:`EXPORTS`), in export order."""
    return build(EXPORTS, symbols)


def build_derivatives(funcs, names=DIFFERENTIABLE):
    """The derivative functions of ``names`` (default :data:`DIFFERENTIABLE`) among the built ``funcs``.

    Returns
    -------
    dict of str to (str, str, casadi.Function)
        ``{derivative name: (function name, kind, derivative)}``, in export order
        (:func:`derive.derivatives.derivative_functions`).
    """
    return derivative_functions(funcs, names)
