"""Dynamics of the compiled model against hand-built energies, finite differences and eq. (1)."""

import numpy as np
import pytest

from deltactl import Delta, Params

ALPHA = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0])
E_R = np.column_stack([np.cos(ALPHA), np.sin(ALPHA), np.zeros(3)])
Z = np.array([0.0, 0.0, 1.0])


def rel_err(a, b):
    """Max-norm error of ``a`` relative to the max-norm of ``b``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


@pytest.fixture(scope="module")
def damped():
    return Delta(Params(damping=0.7))


@pytest.fixture
def states(robot, rng, reachable):
    """(theta, dtheta, u), 50 random states, each (50, 3)."""
    theta = reachable(robot, rng, 50)
    return theta, rng.normal(0.0, 2.0, theta.shape), rng.normal(0.0, 5.0, theta.shape)


def bodies(robot, theta):
    """Elbows E (N, 3, 3), platform attachment points P (N, 3, 3) and x (N, 3), by the conventions."""
    p = robot.params
    x = robot.fk(theta)
    E = p.R * E_R[None] + p.L1 * (np.cos(theta)[..., None] * E_R[None] + np.sin(theta)[..., None] * Z)
    P = x[:, None, :] + p.r * E_R[None]
    return E, P, x


def kinetic_by_hand(robot, theta, dtheta, h=1e-6):
    """T from the bodies of the conventions, using only fk, jacobian and numpy.

    Upper arm 1/2 I1 dtheta_i^2 (about the shoulder); rod: 1/2 m2 |v_mid|^2 with the
    midpoint (E_i + P_i) / 2 differentiated numerically along theta + t dtheta, plus
    1/2 I2 |du/dt|^2 for its unit direction u = (P_i - E_i) / L2; platform 1/2 mP |J dtheta|^2.
    """
    p = robot.params
    Ep, Pp, _ = bodies(robot, theta + h * dtheta)
    Em, Pm, _ = bodies(robot, theta - h * dtheta)
    v_mid = ((Ep + Pp) - (Em + Pm)) / 2 / (2 * h)
    du = ((Pp - Ep) - (Pm - Em)) / p.L2 / (2 * h)
    dx = np.einsum("nij,nj->ni", robot.jacobian(theta), dtheta)
    return (0.5 * p.I1 * np.sum(dtheta ** 2, axis=1)
            + 0.5 * p.m2 * np.sum(v_mid ** 2, axis=(1, 2))
            + 0.5 * p.I2 * np.sum(du ** 2, axis=(1, 2))
            + 0.5 * p.mP * np.sum(dx ** 2, axis=1))


def potential_by_hand(robot, theta):
    """V = -g sum(m z): arm CoM at L1/2, rod CoM at its midpoint, platform at x."""
    p = robot.params
    E, P, x = bodies(robot, theta)
    z_arm = p.L1 / 2 * np.sin(theta)
    z_rod = (E[..., 2] + P[..., 2]) / 2
    return -p.g * (p.m1 * z_arm.sum(1) + p.m2 * z_rod.sum(1) + p.mP * x[:, 2])


def mass_from_energy(robot, theta):
    """M_theta (N, 3, 3) by polarisation of T(theta, .) from ``energy`` (T is quadratic in dtheta)."""
    n = len(theta)
    eye = np.eye(3)
    Ti = [robot.energy(theta, np.tile(eye[i], (n, 1)))[0] for i in range(3)]
    M = np.empty((n, 3, 3))
    for i in range(3):
        M[:, i, i] = 2 * Ti[i]
        for j in range(i + 1, 3):
            Tij = robot.energy(theta, np.tile(eye[i] + eye[j], (n, 1)))[0]
            M[:, i, j] = M[:, j, i] = Tij - Ti[i] - Ti[j]
    return M


def grad_theta(f, theta, h=1e-6):
    """Central-difference gradient (N, 3) of a batched scalar function f(theta) -> (N,)."""
    return np.column_stack([(f(theta + h * e) - f(theta - h * e)) / (2 * h) for e in np.eye(3)])


# -- energies ------------------------------------------------------------------------------


def test_energy_T_is_quadratic_form_of_mass_matrix(robot, states, within):
    theta, dtheta, _ = states
    T, _ = robot.energy(theta, dtheta)
    want = 0.5 * np.einsum("ni,nij,nj->n", dtheta, robot.mass_matrix(theta), dtheta)
    within("dynamics: energy T is quadratic form of mass matrix [1]", rel_err(T, want), 2e-15)  # measured 1.5e-16


def test_kinetic_energy_by_hand(robot, states, measured, within):
    theta, dtheta, _ = states
    T, _ = robot.energy(theta, dtheta)
    err = rel_err(T, kinetic_by_hand(robot, theta, dtheta))
    measured("kinetic energy vs bodies' energies by hand (relative)", err)
    within("dynamics: kinetic energy by hand [1]", err, 2e-10)  # measured 1.5e-11


def test_mass_matrix_by_hand(robot, params, rng, reachable, within):
    """Column j of M from the hand-built T by polarisation: an independent M_theta."""
    theta = reachable(robot, rng, 20)
    n = len(theta)
    eye = np.eye(3)
    Th = [kinetic_by_hand(robot, theta, np.tile(eye[i], (n, 1))) for i in range(3)]
    M = robot.mass_matrix(theta)
    for i in range(3):
        within("dynamics: mass matrix by hand [1]", rel_err(M[:, i, i], 2 * Th[i]), 3e-9)  # measured 2.5e-10
        for j in range(i + 1, 3):
            Tij = kinetic_by_hand(robot, theta, np.tile(eye[i] + eye[j], (n, 1)))
            err = rel_err(M[:, i, j], Tij - Th[i] - Th[j])
            within("dynamics: mass matrix by hand [2]", err, 5e-9)  # measured 5.2e-10
    # The masses really enter: the platform alone contributes mP J^T J.
    J = robot.jacobian(theta)
    assert np.all(np.linalg.eigvalsh(M - params.mP * np.einsum("nki,nkj->nij", J, J)) > 0)


def test_potential_energy_by_hand(robot, states, within):
    theta, dtheta, _ = states
    _, V = robot.energy(theta, dtheta)
    err = rel_err(V, potential_by_hand(robot, theta))
    within("dynamics: potential energy by hand [1]", err, 2e-15)  # measured 1.7e-16
    assert np.all(V < 0)  # every body is below the base plane


def test_gravity_is_gradient_of_potential(robot, states, within):
    theta, dtheta, _ = states
    g = robot.gravity(theta)
    fd = grad_theta(lambda t: robot.energy(t, dtheta)[1], theta)
    err = rel_err(g, fd)
    within("dynamics: gravity is gradient of potential [1]", err, 5e-9)  # measured 6.7e-10
    err = rel_err(g, grad_theta(lambda t: potential_by_hand(robot, t), theta))
    within("dynamics: gravity is gradient of potential [2]", err, 5e-9)  # measured 5.3e-10


def test_gravity_scales_with_g(rng, robot, reachable, within):
    theta = reachable(robot, rng, 10)
    low = Delta(Params(g=9.81 / 2))
    err = rel_err(low.gravity(theta), robot.gravity(theta) / 2)
    within("dynamics: gravity scales with g [1]", err, 1e-15)  # measured 0


# -- structure of eq. (2) ---------------------------------------------------------------------


def test_mass_matrix_symmetric_positive_definite(robot, rng, reachable):
    theta = reachable(robot, rng, 500)
    M = robot.mass_matrix(theta)
    assert np.max(np.abs(M - M.transpose(0, 2, 1))) <= 1e-15 * np.max(np.abs(M))
    lam = np.linalg.eigvalsh(M)
    assert np.min(lam) > 1e-3, f"smallest eigenvalue of M_theta {np.min(lam):.3g}"
    # At least the arms' inertia about their shoulders.
    assert np.min(lam) > robot.params.I1


def test_mdot_minus_2c_is_skew(robot, states, within):
    theta, dtheta, _ = states
    h = 1e-6
    Md = (robot.mass_matrix(theta + h * dtheta) - robot.mass_matrix(theta - h * dtheta)) / (2 * h)
    C = robot.coriolis(theta, dtheta)
    N = Md - 2 * C
    scale = np.linalg.norm(Md, axis=(1, 2)) + 2 * np.linalg.norm(C, axis=(1, 2))
    skew = np.max(np.linalg.norm(N + N.transpose(0, 2, 1), axis=(1, 2)) / scale)
    within("dynamics: mdot minus 2c is skew [1]", skew, 1.5e-8)  # measured 5.9e-10
    # Not trivially skew: the symmetric part of C alone is far from zero.
    assert np.min(np.linalg.norm(C + C.transpose(0, 2, 1), axis=(1, 2)) / scale) > 1e-3


def test_coriolis_vector_is_matrix_times_rate(robot, states, within):
    theta, dtheta, _ = states
    c = robot.coriolis_vector(theta, dtheta)
    err = rel_err(c, np.einsum("nij,nj->ni", robot.coriolis(theta, dtheta), dtheta))
    within("dynamics: coriolis vector is matrix times rate [1]", err, 3e-15)  # measured 2.0e-16


def test_coriolis_is_quadratic_in_rate(robot, states, within):
    theta, dtheta, _ = states
    err = rel_err(robot.coriolis_vector(theta, 3 * dtheta), 9 * robot.coriolis_vector(theta, dtheta))
    within("dynamics: coriolis is quadratic in rate [1]", err, 1e-14)  # measured 3.6e-16
    err = rel_err(robot.coriolis(theta, -2 * dtheta), -2 * robot.coriolis(theta, dtheta))
    within("dynamics: coriolis is quadratic in rate [2]", err, 1e-15)  # measured 0


def test_inverse_of_forward_dynamics(robot, damped, states, within):
    theta, dtheta, u = states
    for r in (robot, damped):
        dd = r.forward_dynamics(theta, dtheta, u)
        err = rel_err(r.inverse_dynamics(theta, dtheta, dd), u)
        within("dynamics: inverse of forward dynamics [1]", err, 5e-15)  # measured 4.0e-16
        # and inverse dynamics is M ddtheta + C dtheta + D dtheta + g.
        want = (np.einsum("nij,nj->ni", r.mass_matrix(theta), dd) + r.coriolis_vector(theta, dtheta)
                + np.einsum("nij,nj->ni", r.damping(theta, dtheta), dtheta) + r.gravity(theta))
        within("dynamics: inverse of forward dynamics [2]", rel_err(want, u), 5e-15)  # measured 4.6e-16


def test_forward_dynamics_by_lagrange_from_energy(robot, damped, states, measured, within):
    """d/dt(dT/ddtheta) - dT/dtheta + dV/dtheta + D dtheta = u, every term from ``energy`` alone.

    ``M`` by polarisation of T, ``Mdot`` by central differences of it along dtheta,
    ``dT/dtheta`` and ``dV/dtheta`` by central differences in theta.
    """
    theta, dtheta, u = states
    h = 1e-6
    for r, d in ((robot, 0.0), (damped, 0.7)):
        M = mass_from_energy(r, theta)
        Md = (mass_from_energy(r, theta + h * dtheta) - mass_from_energy(r, theta - h * dtheta)) / (2 * h)
        dT = grad_theta(lambda t, r=r: r.energy(t, dtheta)[0], theta, h)
        dV = grad_theta(lambda t, r=r: r.energy(t, dtheta)[1], theta, h)
        rhs = u - d * dtheta - np.einsum("nij,nj->ni", Md, dtheta) + dT - dV
        dd = np.linalg.solve(M, rhs[..., None])[..., 0]
        err = rel_err(r.forward_dynamics(theta, dtheta, u), dd)
        measured("forward_dynamics vs Lagrange's equations from energy by FD (relative)", err)
        within("dynamics: forward dynamics by lagrange from energy [1]", err, 1e-9)  # measured 1.1e-10
        # The Coriolis vector is Mdot dtheta - dT/dtheta (Christoffel form).
        err = rel_err(r.coriolis_vector(theta, dtheta), np.einsum("nij,nj->ni", Md, dtheta) - dT)
        within("dynamics: forward dynamics by lagrange from energy [2]", err, 4e-9)  # measured 4.25e-10


def test_damping(robot, damped, states, within):
    theta, dtheta, u = states
    D = damped.damping(theta, dtheta)
    assert np.array_equal(D, np.broadcast_to(0.7 * np.eye(3), D.shape))
    assert np.array_equal(robot.damping(theta, dtheta), np.zeros_like(D))
    got = damped.forward_dynamics(theta, dtheta, u)
    err = rel_err(got, robot.forward_dynamics(theta, dtheta, u - 0.7 * dtheta))
    within("dynamics: damping [1]", err, 3e-15)  # measured 2.2e-16
    assert rel_err(got, robot.forward_dynamics(theta, dtheta, u)) > 1e-3  # and it does change
    dd = robot.forward_dynamics(theta, dtheta, u)
    within("dynamics: damping [2]", rel_err(damped.inverse_dynamics(theta, dtheta, dd),
                                            robot.inverse_dynamics(theta, dtheta, dd) + 0.7 * dtheta), 2e-15)  # 0


def test_free_motion_conserves_energy(robot, rng, reachable, within):
    """RK4 with u = 0 and no damping: T + V constant to the integrator's accuracy."""
    theta = reachable(robot, rng, 10)
    dtheta = rng.normal(0.0, 1.0, theta.shape)
    h, steps = 2e-4, 250

    def f(th, dth):
        return dth, robot.forward_dynamics(th, dth, np.zeros_like(th))

    E0 = np.sum(robot.energy(theta, dtheta), axis=0)
    th, dth = theta.copy(), dtheta.copy()
    for _ in range(steps):
        k1 = f(th, dth)
        k2 = f(th + h / 2 * k1[0], dth + h / 2 * k1[1])
        k3 = f(th + h / 2 * k2[0], dth + h / 2 * k2[1])
        k4 = f(th + h * k3[0], dth + h * k3[1])
        th = th + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        dth = dth + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    E1 = np.sum(robot.energy(th, dth), axis=0)
    T0 = robot.energy(theta, dtheta)[0]
    within("dynamics: free motion conserves energy [1]", np.max(np.abs(E1 - E0) / T0), 7e-12)  # measured 8.4e-13
    assert np.max(np.abs(th - theta)) > 1e-2  # it did move


# -- the derive checks, re-run on the compiled functions (eq. 1) -----------------------------------


def _full(robot, name, *cols):
    """Evaluate compiled ``name`` on column-stacked inputs; blocks reshaped to (N, rows, k)."""
    n = cols[0].shape[1]
    out = np.asarray(robot.library[name].map(n)(*cols, np.tile(robot.params.as_vector()[:, None], (1, n))))
    rows = out.shape[0]
    return out.T if out.shape[1] == n else out.reshape(rows, n, -1).transpose(1, 0, 2)


@pytest.fixture(scope="module")
def full_states(robot, reachable):
    rng = np.random.default_rng(2024)
    theta = reachable(robot, rng, 250)
    dtheta = rng.normal(0.0, 2.0, theta.shape)
    u = rng.normal(0.0, 5.0, theta.shape)
    q = robot.full_coordinates(theta)
    dq = robot.full_velocity(theta, dtheta)
    return theta, dtheta, u, q, dq


def test_full_coordinates_consistent(robot, full_states, within):
    theta, dtheta, _, q, dq = full_states
    assert q.shape == dq.shape == (250, 12)
    assert np.array_equal(q[:, :3], theta)
    within("dynamics: full coordinates consistent [1]", rel_err(q[:, 9:], robot.fk(theta)), 1e-15)  # measured 0
    within("dynamics: full coordinates consistent [2]", rel_err(dq[:, :3], dtheta), 1e-15)  # measured 0
    err = rel_err(dq[:, 9:], np.einsum("nij,nj->ni", robot.jacobian(theta), dtheta))
    within("dynamics: full coordinates consistent [3]", err, 2e-15)  # measured 1.7e-16


def test_loop_closure(robot, full_states, within):
    _, _, _, q, dq = full_states
    phi = _full(robot, "constraint", q.T)
    assert phi.shape == (250, 9)
    within("dynamics: loop closure [1]", np.max(np.abs(phi)), 5e-15)  # measured 3.3e-16
    # and the constraint is not trivially zero: a perturbed q violates it.
    assert np.min(np.max(np.abs(_full(robot, "constraint", (q + 1e-3).T)), axis=1)) > 1e-5
    # dq is tangent to the manifold.
    Phi = _full(robot, "constraint_jacobian", q.T)
    within("dynamics: loop closure [2] (tangent velocity, relative)",
           np.max(np.abs(np.einsum("nij,nj->ni", Phi, dq))) / np.max(np.abs(dq)), 2e-15)  # 1.4e-16


def test_constraint_jacobian_and_bias_by_finite_differences(robot, full_states, within):
    _, _, _, q, dq = full_states
    q, dq = q[:40], dq[:40]
    h = 1e-6
    Phi = _full(robot, "constraint_jacobian", q.T)
    fd = np.stack([(_full(robot, "constraint", (q + h * e).T) - _full(robot, "constraint", (q - h * e).T))
                   / (2 * h) for e in np.eye(12)], axis=2)
    err = rel_err(Phi, fd)
    within("dynamics: constraint jacobian and bias by finite differences [1]", err, 1e-9)  # measured 1.5e-10
    bias = _full(robot, "constraint_bias", q.T, dq.T)
    Phid = (_full(robot, "constraint_jacobian", (q + h * dq).T)
            - _full(robot, "constraint_jacobian", (q - h * dq).T)) / (2 * h)
    err = rel_err(bias, np.einsum("nij,nj->ni", Phid, dq))
    within("dynamics: constraint jacobian and bias by finite differences [2]", err, 3e-10)  # measured 2.6e-11


def test_reduced_model_is_projection_of_full_model(robot, full_states, within):
    """M_theta = R^T M(q) R, g_theta = R^T g(q), T = 1/2 dq^T M(q) dq, with R from full_velocity."""
    theta, dtheta, _, q, dq = full_states
    n = len(theta)
    R = np.stack([robot.full_velocity(theta, np.tile(e, (n, 1))) for e in np.eye(3)], axis=2)
    Mq = _full(robot, "full_mass_matrix", q.T)
    gq = _full(robot, "full_gravity", q.T)
    err = rel_err(robot.mass_matrix(theta), np.einsum("nki,nkl,nlj->nij", R, Mq, R))
    within("dynamics: reduced model is projection of full model [1]", err, 5e-15)  # measured 3.1e-16
    err = rel_err(robot.gravity(theta), np.einsum("nki,nk->ni", R, gq))
    within("dynamics: reduced model is projection of full model [2]", err, 1e-15)  # measured 2.3e-16
    T, _ = robot.energy(theta, dtheta)
    err = rel_err(T, 0.5 * np.einsum("ni,nij,nj->n", dq, Mq, dq))
    within("dynamics: reduced model is projection of full model [3]", err, 3e-15)  # measured 4.0e-16


@pytest.mark.parametrize("damping", [0.0, 0.7])
def test_multiplier_form_equals_reduced_model(full_states, damping, within):
    """Solve [[M, -Phi^T], [Phi, 0]] [ddq; lam] = [B u - C dq - g; -dPhi/dt dq]: ddq[:3] = ddtheta."""
    r = Delta(Params(damping=damping))
    theta, dtheta, u, q, dq = full_states
    n = len(theta)
    Mq = _full(r, "full_mass_matrix", q.T)
    Cq = _full(r, "full_coriolis", q.T, dq.T)
    gq = _full(r, "full_gravity", q.T)
    Phi = _full(r, "constraint_jacobian", q.T)
    bias = _full(r, "constraint_bias", q.T, dq.T)
    K = np.zeros((n, 21, 21))
    K[:, :12, :12] = Mq
    K[:, :12, 12:] = -Phi.transpose(0, 2, 1)
    K[:, 12:, :12] = Phi
    Bu = np.zeros((n, 12))
    Bu[:, :3] = u - damping * dtheta
    rhs = np.concatenate([Bu - np.einsum("nij,nj->ni", Cq, dq) - gq, -bias], axis=1)
    sol = np.linalg.solve(K, rhs[..., None])[..., 0]
    got = r.forward_dynamics(theta, dtheta, u)
    err = np.max(np.linalg.norm(sol[:, :3] - got, axis=1) / np.linalg.norm(got, axis=1))
    within("dynamics: multiplier form equals reduced model [1]", err, 3e-14)  # measured 1.9e-15
    # The accelerations of the multiplier form satisfy the acceleration constraint.
    err = np.max(np.abs(np.einsum("nij,nj->ni", Phi, sol[:, :12]) + bias))
    within("dynamics: multiplier form equals reduced model [2]", err, 2e-13)  # measured 2.1e-14


def test_full_mdot_minus_2c_is_skew(robot, full_states, within):
    _, _, _, q, dq = full_states
    q, dq = q[:60], dq[:60]
    h = 1e-6
    Md = (_full(robot, "full_mass_matrix", (q + h * dq).T)
          - _full(robot, "full_mass_matrix", (q - h * dq).T)) / (2 * h)
    C = _full(robot, "full_coriolis", q.T, dq.T)
    N = Md - 2 * C
    scale = np.linalg.norm(Md, axis=(1, 2)) + 2 * np.linalg.norm(C, axis=(1, 2))
    skew = np.max(np.linalg.norm(N + N.transpose(0, 2, 1), axis=(1, 2)) / scale)
    within("dynamics: full mdot minus 2c is skew [1]", skew, 5e-9)  # measured 3.2e-10
