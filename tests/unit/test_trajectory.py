"""Trajectories and the joint reference: the paper's circle, user callables, and the reference the
runtime computes (``deltactl.simulation.joint_reference.joint_reference``, from each leg's loop closure) against
``ik`` and the Jacobian: ``theta_d = ik(x_d)``, ``dtheta_d = J^-1 dx_d``,
``ddtheta_d = J^-1 (ddx_d - Jdot dtheta_d)``."""

import numpy as np
import pytest

from deltactl.simulation.joint_reference import joint_reference
from deltactl.simulation.trajectories import CallableTrajectory, PaperCircle, as_trajectory
from tests.reference import loops


def test_paper_circle_values_and_derivatives(within):
    c = PaperCircle()
    t = np.linspace(0.0, 2.0, 401)
    x, dx, ddx = c(t)
    np.testing.assert_allclose(x[0], [0.0, 0.0, 0.7], atol=0)
    np.testing.assert_allclose(x, np.column_stack([0.3 * (1 - np.cos(2 * np.pi * t)), 0.3 * np.sin(2 * np.pi * t),
                                                   np.full_like(t, 0.7)]), rtol=0, atol=1e-16)
    h = 1e-5
    xp, dxp, _ = c(t + h)
    xm, dxm, _ = c(t - h)
    within("trajectory: the circle's velocity vs central differences", np.max(np.abs((xp - xm) / (2 * h) - dx)),
           1e-8, "m/s")  # measured 1.3e-9
    within("trajectory: the circle's acceleration vs central differences",
           np.max(np.abs((dxp - dxm) / (2 * h) - ddx)), 5e-8, "m/s^2")  # measured 7.9e-9
    assert c.describe() == {"type": "paper_circle", "radius": 0.3, "frequency": 1.0, "z0": 0.7}


def test_callable_of_scalar_time_is_vectorised():
    c = PaperCircle(radius=0.1)
    scalar = CallableTrajectory(lambda t: tuple(a[0] for a in c(np.array([t]))))
    t = np.linspace(0, 1, 7)
    for a, b in zip(scalar(t), c(t)):
        np.testing.assert_array_equal(a, b)


def test_bad_trajectories_are_refused():
    with pytest.raises(TypeError, match="callable"):
        CallableTrajectory(3)
    with pytest.raises(ValueError, match=r"\(x, dx, ddx\)"):
        CallableTrajectory(lambda t: (np.zeros(3),))(np.linspace(0, 1, 3))
    with pytest.raises(ValueError, match="radius"):
        PaperCircle(radius=-1)
    assert isinstance(as_trajectory(None), PaperCircle)


def test_joint_reference_against_ik_and_the_jacobian(robot, within):
    t = np.linspace(0.0, 1.0, 201)
    ref = joint_reference(robot, PaperCircle(), t)
    want, x_d = loops.joint_reference(robot, t)
    np.testing.assert_array_equal(ref.x, x_d)
    within("joint reference vs ik", np.max(np.abs(ref.theta - want[:, 0:3])), 5e-15, "rad")  # measured 4.4e-16
    within("joint reference vs J^-1 dx_d (relative)",
           np.max(np.abs(ref.dtheta - want[:, 3:6])) / np.max(np.abs(want[:, 3:6])), 2e-14)  # 1.9e-15
    within("joint reference vs J^-1 (ddx_d - Jdot dtheta_d) (relative)",
           np.max(np.abs(ref.ddtheta - want[:, 6:9])) / np.max(np.abs(want[:, 6:9])), 3e-14)  # 2.8e-15
    assert 0.25 < ref.min_singularity < 0.4
