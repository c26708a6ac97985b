"""The linearised model ``d/dt [theta, dtheta] = f(theta, dtheta, u)`` from the compiled derivatives.

``f = [dtheta, forward_dynamics(theta, dtheta, u, p)]``; its Jacobians come from the
compiled model's derivative code (:func:`deltactl.model_function`), not from finite
differences:

``A = [[0, I], [d ddtheta/d theta, d ddtheta/d dtheta]]`` (6 x 6, 1/s^2 and 1/s blocks),
``B = [[0], [d ddtheta/d u]]`` (6 x 3, rad/(s^2 N m)).

:class:`deltactl.Delta` exposes these as ``linearize``, ``equilibrium_torque`` and
``statespace`` (the last one needs python-control, ``pip install 'deltactl[control]'``).
"""

import casadi as ca
import numpy as np

from deltactl.model.blocks import Blocked
from deltactl.model.library import BufferedFunction

__all__ = ["linearization", "evaluate", "state_space", "STATE_NAMES", "INPUT_NAMES"]

#: Names of the six states and three inputs (as python-control labels them).
STATE_NAMES = ("theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3")
INPUT_NAMES = ("u1", "u2", "u3")


def linearization(lib, n=1):
    """``linearize(theta, dtheta, u, p) -> (A, B)`` over ``n`` columns (one ``p``), cached in ``lib``.

    Parameters
    ----------
    lib : deltactl.model.library.Library
    n : int
        Number of states evaluated per call (``A`` and ``B`` blocks side by side).

    Returns
    -------
    casadi.Function
    """
    def build():
        fd = lib.model_function("forward_dynamics")
        th, dth, u = ca.MX.sym("theta", 3), ca.MX.sym("dtheta", 3), ca.MX.sym("u", 3)
        p = ca.MX.sym("p", fd.size1_in(fd.n_in() - 1))
        J = ca.jacobian(fd(th, dth, u, p), ca.vertcat(th, dth, u))
        zero, eye = ca.MX(3, 3), ca.MX.eye(3)
        A = ca.densify(ca.vertcat(ca.horzcat(zero, eye), J[:, 0:6]))
        B = ca.densify(ca.vertcat(zero, J[:, 6:9]))
        f = ca.Function("linearize", [th, dth, u, p], [A, B], ["theta", "dtheta", "u", "p"], ["A", "B"])
        return f if n == 1 else f.map(f"linearize_map{n}", "serial", n, [3], [])

    return lib.cached(("linearize", n), build)


def evaluate(lib, theta, dtheta, u, p):
    """``(A, B)`` at the states of the (N, 3) arrays ``theta``, ``dtheta``, ``u``: arrays (N, 6, 6), (N, 6, 3)."""
    n = theta.shape[0]
    maps = Blocked(lambda m: lib.cached(("linearize_buffered", m), lambda: BufferedFunction(linearization(lib, m))),
                   n, [3])  # maps of bounded sizes, whatever the number of states
    A, B = maps(theta.T, dtheta.T, u.T, p)
    A, B = np.asarray(A, float), np.asarray(B, float)
    return A.reshape(6, n, 6).transpose(1, 0, 2), B.reshape(6, n, 3).transpose(1, 0, 2)


def state_space(A, B):
    """A ``control.StateSpace`` of ``(A, B)``, all six states measured (``C = I``, ``D = 0``).

    Raises
    ------
    ImportError
        One line, when python-control is not installed.
    """
    try:
        import control
    except ImportError:
        raise ImportError("Delta.statespace needs python-control: pip install 'deltactl[control]' "
                          "(or 'control>=0.10')") from None
    return control.ss(A, B, np.eye(6), np.zeros((6, 3)), states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                      outputs=list(STATE_NAMES), name="delta")
