"""Independent validation of the compiled dynamics against a MuJoCo model of the robot.

MuJoCo builds the robot from rigid bodies (``deltactl.model.mjcf``): 15 velocity
coordinates (3 hinges, 3 ball joints, 3 platform slides) and 9 loop-closure
equations.  The statics compare MuJoCo's mass matrix and bias forces, projected
onto the loop-closure manifold by a velocity basis ``R_mj`` (nv x 3) built
from MuJoCo's own Jacobians, with the reduced model.  The dynamics compare
MuJoCo's RK4 simulation with an accurate solution of the reduced ODE.
"""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from deltactl import Delta, Params
from deltactl.model.mjcf import NQ, NV, mjcf_xml
from tests import ROOT
from tests.conftest import record
from tests.mj_delta import MjDelta
from tests.reference.ivp import solve_ivp_bounded

#: DOP853 evaluations allowed per solve (measured 179-1,493): a broken model fails in seconds.
MAX_EVALUATIONS = 10_000

#: Relative agreement of the projected MuJoCo statics with the reduced model (measured: M and g 2e-15,
#: the Coriolis vector 2.1e-14, the platform rows of R_mj 1e-14).
STATIC_RTOL = 2e-13
#: Other physically valid robots (I1 >= m1 L1^2 / 4 so the arm has a centre-of-mass inertia).
OTHER_PARAMS = [
    Params(L1=0.36, L2=0.7, R=0.2, r=0.06, m1=0.6, m2=0.25, mP=0.5,
           I1=0.6 * 0.36**2 / 3 * 1.2, I2=0.25 * 0.7**2 / 12 * 0.8, g=9.81, damping=0.02),
    Params(L1=0.25, L2=1.0, R=0.3, r=0.03, m1=0.3, m2=0.6, mP=0.2,
           I1=0.3 * 0.25**2 / 3, I2=0.6 / 12, g=3.7, damping=0.0),
]


@pytest.fixture(scope="module")
def mj(params):
    return MjDelta(params)


def _rel(a, b):
    return np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b))


def _configs(robot, reachable, rng, n=6):
    return [robot.ik([0.0, 0.0, 0.7])] + list(reachable(robot, rng, n - 1))


# -- the model itself -----------------------------------------------------------------------


def test_mjcf_module_does_not_import_mujoco():
    code = ("import sys, deltactl.model.mjcf as m; m.mjcf_xml(); "
            "assert 'mujoco' not in sys.modules, 'deltactl.model.mjcf imported mujoco'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60,
                   cwd=ROOT)


def test_mjcf_rejects_an_arm_without_centre_of_mass_inertia():
    with pytest.raises(ValueError, match="I1"):
        mjcf_xml(Params(I1=0.416 * 0.3**2 / 4 * 0.99))
    with pytest.raises(ValueError, match="params"):
        mjcf_xml({"L1": 0.3})


@pytest.mark.parametrize("params", [Params.paper(), *OTHER_PARAMS])
def test_model_layout_and_masses(params):
    sim = MjDelta(params)
    m = sim.model
    assert (m.nq, m.nv, m.nu, m.neq) == (NQ, NV, 3, 3)
    assert sim.hinge_q == [0, 5, 10] and sim.hinge_v == [0, 4, 8]
    assert m.jnt_qposadr[m.joint("platform_x").id] == 15
    total = 3 * (params.m1 + params.m2) + params.mP
    assert np.isclose(np.sum(m.body_mass), total, rtol=1e-14, atol=0)
    assert np.allclose(m.opt.gravity, [0, 0, params.g], rtol=0, atol=0)
    assert np.allclose(m.dof_damping[sim.hinge_v], params.damping, rtol=0, atol=0)
    assert np.allclose(m.actuator_gear[:, 0], 1.0, rtol=0, atol=0)


def test_configuration_sits_on_the_loop_closure_manifold(robot, mj, reachable, rng):
    p = robot.params
    for theta in _configs(robot, reachable, rng):
        mj.set_state(robot, theta)
        d = mj.data
        assert d.nefc == 9 and d.ne == 9
        record("MuJoCo: loop-closure residual of the configuration", np.max(np.abs(d.efc_pos)), "m")
        assert np.max(np.abs(d.efc_pos)) < 5e-15  # |P_i - E_i| = L2 in MuJoCo's own kinematics; measured 3.3e-16
        x = robot.fk(theta)
        assert np.allclose(d.xpos[mj.platform], x, rtol=0, atol=1e-15)
        for i, a in enumerate((0.0, 2 * np.pi / 3, 4 * np.pi / 3)):
            er = np.array([np.cos(a), np.sin(a), 0.0])
            elbow = p.R * er + p.L1 * (np.cos(theta[i]) * er + np.sin(theta[i]) * np.array([0, 0, 1.0]))
            assert np.allclose(d.xpos[mj.rods[i]], elbow, rtol=0, atol=1e-15)
            assert np.allclose(d.site_xpos[mj.attach[i]], x + p.r * er, rtol=0, atol=1e-15)


# -- statics: M, g, C, inputs and energy on the manifold ---------------------------------------


@pytest.mark.parametrize("params", [Params.paper(), *OTHER_PARAMS])
def test_projected_mass_matrix_and_gravity(params, reachable, rng, measured):
    robot, sim = Delta(params), MjDelta(params)
    for theta in _configs(robot, reachable, rng):
        R = sim.set_state(robot, theta)
        record("MuJoCo: constraint rows x R_mj", np.max(np.abs(sim.constraint_rows() @ R)))
        assert np.max(np.abs(sim.constraint_rows() @ R)) < 3e-15  # measured 1.7e-16
        # the platform rows of R_mj are the Delta Jacobian
        record("MuJoCo: platform rows of R_mj vs jacobian (relative)", _rel(R[-3:], robot.jacobian(theta)))
        assert _rel(R[-3:], robot.jacobian(theta)) < STATIC_RTOL
        M_red = R.T @ sim.full_mass_matrix() @ R
        g_red = R.T @ sim.data.qfrc_bias  # qvel = 0: gravity only
        measured("MuJoCo projected mass matrix vs mass_matrix (relative)", _rel(M_red, robot.mass_matrix(theta)))
        measured("MuJoCo projected gravity vs gravity (relative)", _rel(g_red, robot.gravity(theta)))
        assert _rel(M_red, robot.mass_matrix(theta)) < STATIC_RTOL
        assert _rel(g_red, robot.gravity(theta)) < STATIC_RTOL


def test_projected_coriolis_and_inputs(reachable, rng):
    """C dtheta from MuJoCo: ``R^T (M ddq0 + qfrc_bias) - g`` with ddq0 the theta-free acceleration."""
    params = Params(damping=0.07)
    robot, sim = Delta(params), MjDelta(params)
    for theta in _configs(robot, reachable, rng):
        dtheta, u = rng.normal(0.0, 2.0, 3), rng.normal(0.0, 1.0, 3)
        R = sim.set_state(robot, theta, dtheta)
        sim.data.ctrl[:] = u
        mujoco.mj_forward(sim.model, sim.data)
        A = np.vstack([sim.constraint_rows(), sim.select])
        Adot = sim.constraint_rows(dot=True)
        ddq0 = np.linalg.solve(A, np.r_[-Adot @ sim.data.qvel, np.zeros(3)])
        bias = R.T @ (sim.full_mass_matrix() @ ddq0 + sim.data.qfrc_bias)
        c = robot.coriolis_vector(theta, dtheta)
        assert np.max(np.abs(c)) > 1e-2  # the check has something to see
        record("MuJoCo projected Coriolis vector vs coriolis_vector (relative)",
               _rel(bias - robot.gravity(theta), c))
        assert _rel(bias - robot.gravity(theta), c) < STATIC_RTOL
        assert _rel(robot.coriolis(theta, dtheta) @ dtheta, c) < STATIC_RTOL
        # motors and shoulder damping: R^T (qfrc_actuator + qfrc_passive) = u - D dtheta
        gen = R.T @ (sim.data.qfrc_actuator + sim.data.qfrc_passive)
        record("MuJoCo projected motor and damping torques vs u - D dtheta (relative)",
               _rel(gen, u - robot.damping(theta, dtheta) @ dtheta))
        assert _rel(gen, u - robot.damping(theta, dtheta) @ dtheta) < STATIC_RTOL


def test_energy_matches_mujoco(robot, mj, reachable, rng):
    for theta in _configs(robot, reachable, rng):
        dtheta = rng.normal(0.0, 2.0, 3)
        mj.set_state(robot, theta, dtheta)
        T, V = robot.energy(theta, dtheta)
        V_mj, T_mj = mj.data.energy
        err = max(abs(T_mj - T) / max(1.0, abs(T)), abs(V_mj - V) / max(1.0, abs(V)))
        record("MuJoCo energies vs energy (relative to max(1, |E|))", err)
        assert err < 3e-15  # measured 2.8e-16


def test_axial_inertia_does_not_enter_the_reduced_statics(robot, reachable, rng):
    """The zero-spin basis makes M_red independent of the rods' tiny axial inertia."""
    small, large = MjDelta(robot.params, axial_inertia=1e-12), MjDelta(robot.params, axial_inertia=1e-4)
    for theta in _configs(robot, reachable, rng, 3):
        Ms = [s.set_state(robot, theta).T @ s.full_mass_matrix() @ s.set_state(robot, theta)
              for s in (small, large)]
        record("MuJoCo: projected M with axial inertia 1e-4 vs 1e-12 (relative)", _rel(Ms[1], Ms[0]))
        assert _rel(Ms[1], Ms[0]) < 3e-15  # measured 2e-16


# -- dynamics ------------------------------------------------------------------------------


def _reduced_solution(robot, theta0, torque, T):
    def rhs(t, y):
        return np.r_[y[3:], robot.forward_dynamics(y[:3], y[3:], torque(t))]

    sol = solve_ivp_bounded(rhs, (0.0, T), np.r_[theta0, np.zeros(3)], method="DOP853",
                            rtol=1e-11, atol=1e-12, dense_output=True, max_evaluations=MAX_EVALUATIONS)
    return sol


def _zero(theta0, robot):
    return lambda t: np.zeros(3)


def _smooth(theta0, robot):
    """Gravity compensation at the start plus a smooth excitation: stays well conditioned."""
    g0 = robot.gravity(theta0)
    return lambda t: g0 + np.array([0.5 * np.sin(3 * t), 0.3 * (np.cos(2 * t) - 1), 0.4 * np.sin(5 * t)])


def _constant(theta0, robot):
    g0 = robot.gravity(theta0)
    return lambda t: g0 + np.array([0.3, -0.2, 0.25])


# (x0, torque, damping, tolerance rad).  Free fall from rest swings the arms through
# ~2 rad in 0.5 s and reaches near-singular configurations (cond J > 100, arms and
# rods nearly aligned), where MuJoCo's soft constraints (impedance <= 0.9999) cost
# accuracy: measured 2.6e-7 and 4.6e-8 rad.  The smooth torques stay well conditioned:
# measured 5.1e-9 and 2.3e-8 rad, the O(dt^2) error of holding the torque at its midpoint
# value over each step (with a constant torque: 5.2e-11 rad).
DYNAMIC_CASES = [
    pytest.param([0.15, -0.1, 0.6], _zero, 0.0, 1e-6, id="free-fall-a"),  # measured 2.6e-7
    pytest.param([0.3, 0.0, 0.65], _zero, 0.0, 3e-7, id="free-fall-b"),  # 4.6e-8
    pytest.param([0.0, 0.0, 0.7], _smooth, 0.0, 3e-8, id="smooth-torque"),  # 5.1e-9
    pytest.param([-0.25, -0.15, 0.55], _smooth, 0.05, 1.5e-7, id="smooth-torque-damped"),  # 2.3e-8
    pytest.param([0.2, 0.1, 0.75], _constant, 0.0, 5e-10, id="constant-torque"),  # 5.2e-11
]


def _simulate(sim, robot, theta0, torque, T, dt, every=50):
    """MuJoCo RK4 from rest at theta0; hinge angles every ``every`` steps, max violation, max spin."""
    m, d = sim.model, sim.data
    assert abs(m.opt.timestep - dt) < 1e-18
    sim.set_state(robot, theta0)
    n = int(round(T / dt))
    t, theta, viol, spin = [], [], 0.0, 0.0
    w = np.zeros(6)
    for k in range(n):
        d.ctrl[:] = torque((k + 0.5) * dt)  # sampled at the step's midpoint, held by RK4
        mujoco.mj_step(m, d)
        if (k + 1) % every == 0:
            t.append((k + 1) * dt)
            theta.append(d.qpos[sim.hinge_q].copy())
            viol = max(viol, np.max(np.abs(d.efc_pos)))
            for i in range(3):  # the rod's absolute spin about its own axis
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, sim.rods[i], w, 0)
                spin = max(spin, abs(w[:3] @ sim.rod_axis(i)))
    assert abs(d.time - T) < 1e-9
    return np.array(t), np.array(theta), viol, spin


@pytest.mark.parametrize("x0, make_torque, damping, tol", DYNAMIC_CASES)
def test_mujoco_trajectory_matches_reduced_model(x0, make_torque, damping, tol, measured, request):
    T, dt = 0.5, 1e-4
    params = Params(damping=damping)
    robot, sim = Delta(params), MjDelta(params, timestep=dt)
    theta0 = robot.ik(x0)
    torque = make_torque(theta0, robot)
    ref = _reduced_solution(robot, theta0, torque, T)
    t, theta, viol, spin = _simulate(sim, robot, theta0, torque, T, dt)
    err = np.max(np.abs(theta - ref.sol(t)[:3].T))
    measured(f"MuJoCo theta(t) over 0.5 s, {request.node.callspec.id}", err, "rad")
    assert np.ptp(ref.y[:3], axis=1).max() > 0.2  # the robot actually moved
    assert err <= tol, f"max |theta_mj - theta_ref| = {err:.3g} rad"
    record(f"MuJoCo: loop-closure violation over 0.5 s, {request.node.callspec.id}", viol, "m")
    record(f"MuJoCo: rod axial spin over 0.5 s, {request.node.callspec.id}", spin, "rad/s")
    assert viol < 1e-6, f"loop-closure violation {viol:.3g} m"  # measured <= 1.3e-7 (free fall)
    # The spin is a null mode (no torque about the rod axis); it reaches ~6e-6 rad/s in
    # free fall from integration error, and only enters through axial_inertia * spin.
    assert spin < 5e-5, f"rod axial spin {spin:.3g} rad/s"


def test_axial_inertia_does_not_change_the_motion(robot):
    """theta(t) in free fall is the same for axial inertias 1e-12 and 1e-6 kg m^2."""
    theta0, T, dt = robot.ik([0.15, -0.1, 0.6]), 0.3, 1e-4
    runs = [_simulate(MjDelta(robot.params, timestep=dt, axial_inertia=a), robot, theta0,
                      lambda t: np.zeros(3), T, dt)[1] for a in (1e-12, 1e-6)]
    assert np.ptp(runs[0], axis=0).max() > 0.5
    record("MuJoCo: free fall with axial inertia 1e-6 vs 1e-12", np.max(np.abs(runs[1] - runs[0])), "rad")
    assert np.max(np.abs(runs[1] - runs[0])) < 1e-12  # measured 8e-14


def test_static_comparison_detects_a_small_inertia_error(robot, reachable, rng):
    """Sensitivity: a MuJoCo robot whose rods have 0.1 % more inertia is clearly told apart."""
    wrong = MjDelta(Params(I2=robot.params.I2 * 1.001))
    for theta in _configs(robot, reachable, rng, 3):
        R = wrong.set_state(robot, theta)
        # measured >= 7.5e-5 (the rods' share of M_theta, x 0.1 %): 4e8 x STATIC_RTOL
        assert _rel(R.T @ wrong.full_mass_matrix() @ R, robot.mass_matrix(theta)) > 1e-5
