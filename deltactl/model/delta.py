"""``Delta``: the compiled Delta robot model, for one state or a batch of states."""

import numpy as np

from deltactl.errors import InvalidInput, InvalidType
from deltactl.model import linear
from deltactl.model.library import load_library
from deltactl.model.params import Params

__all__ = ["Delta", "SINGULARITY_THRESHOLD"]

#: Refuse a pose, trajectory or plan where either singularity measure of
#: :meth:`Delta.singularity_measures` drops below this (both lie in [0, 1]).
SINGULARITY_THRESHOLD = 0.05


def _as_states(name, a):
    """Validate a (3,) or (N, 3) array; return (array of shape (N, 3), is_batch)."""
    try:
        raw = np.asarray(a)
        if raw.dtype.kind == "c":  # casting would drop the imaginary part (a ComplexWarning only)
            raise TypeError
        arr = raw.astype(float)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}={_short(a)} must be real numbers of shape (3,) or (N, 3)") \
            from None
    if arr.ndim == 1 and arr.shape == (3,):
        batch = False
        arr = arr[None, :]
    elif arr.ndim == 2 and arr.shape[1] == 3 and arr.shape[0] >= 1:
        batch = True
    else:
        raise InvalidInput(f"{name} must have shape (3,) or (N, 3), got {arr.shape}")
    bad = ~np.all(np.isfinite(arr), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        where = f"{name}[{i}]" if batch else name
        raise InvalidInput(f"{where}={_fmt(arr[i])} is not finite")
    return arr, batch


def _short(a):
    """``repr(a)``, cut to one short line (a refused batch may be large)."""
    text = " ".join(repr(a).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _fmt(v):
    return "(" + ", ".join(f"{x:.6g}" for x in np.ravel(v)) + ")"


class Delta:
    """The Delta robot of ``params``, evaluated by the compiled model.

    Every method takes one state, arrays of shape (3,), or a batch, arrays of
    shape (N, 3), and returns (3,) / (3, 3) or (N, 3) / (N, 3, 3).  Batches run
    through CasADi ``map`` in compiled code.

    Parameters
    ----------
    params : Params, optional
        The robot (default: :meth:`Params.paper`).
    """

    def __init__(self, params=None):
        self.params = Params.paper() if params is None else params
        if not isinstance(self.params, Params):
            raise InvalidType("params must be a deltactl.Params")
        self.library = load_library()
        self._p = self.params.as_vector()

    def __repr__(self):
        return f"Delta({self.params!r})"

    def _eval(self, name, *args, names):
        states = [_as_states(nm, a) for nm, a in zip(names, args)]
        n = states[0][0].shape[0]
        batch = states[0][1]
        for (arr, b), nm in zip(states, names):
            if arr.shape[0] != n or b != batch:
                raise InvalidInput(f"{nm} has shape {arr.shape if b else (3,)}, "
                                 f"which does not match {names[0]}'s")
        f = self.library.buffered(name, n)  # maps of bounded sizes (deltactl.model.blocks)
        outs = f(*[a.T for a, _ in states], self._p)
        outs = outs if isinstance(outs, (tuple, list)) else [outs]
        res = []
        for o in outs:
            o = np.asarray(o)
            rows = o.shape[0]
            if o.shape[1] == n:  # vectors (or scalars), one column per sample
                r = o.T if rows > 1 else o[0]
            else:  # (rows x k) blocks side by side
                r = o.reshape(rows, n, -1).transpose(1, 0, 2)
            res.append(r if batch else r[0])
        return res, batch

    # -- kinematics ----------------------------------------------------------------
    def fk(self, theta):
        """Platform point x (m) of joint angles ``theta`` (rad), platform below the base.

        Raises
        ------
        ValueError
            If the loops cannot close at ``theta`` (outside the workspace).
        """
        (x,), batch = self._eval("fk", theta, names=["theta"])
        self._check_reached("theta", theta, x, batch, "the loops cannot close")
        return x

    def ik(self, x):
        """Elbow-out joint angles theta (rad) placing the platform at ``x`` (m).

        Raises
        ------
        ValueError
            If ``x`` is out of reach of some leg.
        """
        (th,), batch = self._eval("ik", x, names=["x"])
        self._check_reached("x", x, th, batch, "it is outside the workspace")
        return th

    @staticmethod
    def _check_reached(name, given, out, batch, why):
        bad = ~np.all(np.isfinite(np.atleast_2d(out)), axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            g = np.atleast_2d(np.asarray(given, float))[i]
            where = f"{name}[{i}]" if batch else name
            raise InvalidInput(f"{where}={_fmt(g)} is unreachable: {why}")

    def jacobian(self, theta):
        """J (m/rad) with platform velocity ``dx = J @ dtheta``."""
        return self._eval("jacobian", theta, names=["theta"])[0][0]

    def jacobian_dot(self, theta, dtheta):
        """dJ/dt along ``dtheta``: ``ddx = J @ ddtheta + Jdot @ dtheta``."""
        return self._eval("jacobian_dot", theta, dtheta, names=["theta", "dtheta"])[0][0]

    def singularity_measures(self, theta):
        """``[min_i |u_i . a_i|, |det A|]``, both in [0, 1]; 0 at a serial / parallel singularity."""
        return self._eval("singularity_measures", theta, names=["theta"])[0][0]

    # -- dynamics, eq. (2) -------------------------------------------------------------
    def mass_matrix(self, theta):
        """M_theta (kg m^2), symmetric positive definite."""
        return self._eval("mass_matrix", theta, names=["theta"])[0][0]

    def coriolis(self, theta, dtheta):
        """C_theta (kg m^2/s), with Mdot_theta - 2 C_theta skew-symmetric."""
        return self._eval("coriolis", theta, dtheta, names=["theta", "dtheta"])[0][0]

    def coriolis_vector(self, theta, dtheta):
        """``C_theta @ dtheta`` (N m), cheaper than the matrix."""
        return self._eval("coriolis_vector", theta, dtheta, names=["theta", "dtheta"])[0][0]

    def gravity(self, theta):
        """g_theta = dV/dtheta (N m)."""
        return self._eval("gravity", theta, names=["theta"])[0][0]

    def damping(self, theta, dtheta):
        """D_theta (N m s/rad)."""
        return self._eval("damping", theta, dtheta, names=["theta", "dtheta"])[0][0]

    def forward_dynamics(self, theta, dtheta, u):
        """ddtheta (rad/s^2) under joint torques ``u`` (N m)."""
        return self._eval("forward_dynamics", theta, dtheta, u,
                          names=["theta", "dtheta", "u"])[0][0]

    def inverse_dynamics(self, theta, dtheta, ddtheta):
        """Joint torques u (N m) producing ``ddtheta``."""
        return self._eval("inverse_dynamics", theta, dtheta, ddtheta,
                          names=["theta", "dtheta", "ddtheta"])[0][0]

    def energy(self, theta, dtheta):
        """Kinetic and potential energy ``(T, V)`` (J); floats, or (N,) arrays for a batch."""
        (T, V), batch = self._eval("energy", theta, dtheta, names=["theta", "dtheta"])
        if batch:
            return np.ravel(T), np.ravel(V)
        return float(np.ravel(T)[0]), float(np.ravel(V)[0])

    # -- the redundant model, eq. (1) ------------------------------------------------
    def full_coordinates(self, theta):
        """Redundant coordinates q = [theta, psi, x] (12) on the loop-closure manifold."""
        return self._eval("full_coordinates", theta, names=["theta"])[0][0]

    def full_velocity(self, theta, dtheta):
        """dq = R dtheta (12)."""
        return self._eval("full_velocity", theta, dtheta, names=["theta", "dtheta"])[0][0]

    # -- the linearised model, d/dt [theta, dtheta] = f(theta, dtheta, u) (deltactl.model.linear) ----------
    def _matched_states(self, names, *args):
        """Validated (N, 3) arrays of ``args`` with one N, and whether they are a batch."""
        states = [_as_states(nm, a) for nm, a in zip(names, args)]
        n, batch = states[0][0].shape[0], states[0][1]
        for (arr, b), nm in zip(states, names):
            if arr.shape[0] != n or b != batch:
                raise InvalidInput(f"{nm} has shape {arr.shape if b else (3,)}, which does not match {names[0]}'s")
        return [arr for arr, _ in states], batch

    def linearize(self, theta, dtheta, u):
        """Jacobians ``(A, B)`` of ``d/dt [theta, dtheta] = [dtheta, forward_dynamics(theta, dtheta, u)]``.

        From the compiled model's derivative code (exact, no finite differences).

        Parameters
        ----------
        theta, dtheta, u : array_like, (3,) or (N, 3)
            Joint angles (rad), rates (rad/s) and torques (N m) to linearise about.

        Returns
        -------
        A : ndarray, (6, 6) or (N, 6, 6)
            ``[[0, I], [d ddtheta/d theta (1/s^2), d ddtheta/d dtheta (1/s)]]``.
        B : ndarray, (6, 3) or (N, 6, 3)
            ``[[0], [d ddtheta/d u]]`` (rad/(s^2 N m)).
        """
        (th, dth, uu), batch = self._matched_states(["theta", "dtheta", "u"], theta, dtheta, u)
        A, B = linear.evaluate(self.library, th, dth, uu, self._p)
        return (A, B) if batch else (A[0], B[0])

    def equilibrium_torque(self, x):
        """Joint torques (N m) holding the platform at rest at ``x`` (m): ``g_theta`` at ``ik(x)``.

        Evaluated as ``inverse_dynamics(ik(x), 0, 0)``, which is the gravity torque.  A
        batch (N, 3) of points gives (N, 3).

        Raises
        ------
        ValueError
            One line, if ``x`` is out of reach.
        """
        theta = self.ik(x)
        zero = np.zeros_like(theta)
        return self.inverse_dynamics(theta, zero, zero)

    def statespace(self, theta, dtheta, u):
        """The linearisation at one state as a ``control.StateSpace`` (python-control).

        States ``theta1..3, dtheta1..3`` (all measured: ``C = I``, ``D = 0``), inputs
        ``u1..3``; ``A`` and ``B`` as :meth:`linearize`.

        Raises
        ------
        ImportError
            One line, when python-control is not installed (``pip install 'deltactl[control]'``).
        """
        (th, dth, uu), batch = self._matched_states(["theta", "dtheta", "u"], theta, dtheta, u)
        if batch:
            raise InvalidInput("statespace takes one state (theta, dtheta, u of shape (3,)); use linearize for a batch")
        return linear.state_space(*self.linearize(th[0], dth[0], uu[0]))
