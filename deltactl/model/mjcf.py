# An independent MuJoCo (MJCF) model of the Delta robot, for validating the compiled dynamics.
"""MJCF description of the Delta robot of a :class:`deltactl.Params`.

This module only produces strings and arrays; it does not import ``mujoco``.
The model is a second, independent implementation of the physics described in
``CONVENTIONS.md``: MuJoCo builds its own mass matrix, bias forces and
loop-closure constraint from rigid bodies, and the tests compare them with the
compiled reduced model.

Frames
------
MuJoCo's world frame *is* the base frame O of the conventions: z points down
and the gravity vector is ``(0, 0, +g)``.  Each leg ``i`` (``alpha_i = 2 pi i / 3``)
is a kinematic tree::

    world -> arm_i (hinge "shoulder_i", axis -e_t) -> rod_i (ball "elbow_i")

``arm_i`` sits at ``B_i = R e_r`` with its frame rotated by ``alpha_i`` about z,
so its local axes are ``(e_r, e_t, z)`` at ``theta_i = 0``.  The hinge axis is
local ``-y`` (``-e_t``), so positive ``theta_i`` moves the elbow down (+z),
``E_i = B_i + L1 (cos theta_i e_r + sin theta_i z)``.  ``rod_i`` sits at the
elbow (local ``(L1, 0, 0)`` of the arm) and its local x axis is the rod
direction.  The platform is a body with three slide joints along the world
axes (its qpos *is* the platform point ``x``, m); leg i's site on it is at
``r e_r``.  The loop closures ``|P_i - E_i| = L2`` are three ``connect``
equality constraints between the site ``rod_end_i`` (local ``(L2, 0, 0)`` of the
rod) and the site ``platform_i``, given by sites so that they need not hold at
the reference configuration ``qpos0``.

qpos (18) and qvel (15) are, in order: ``shoulder_0`` (1 / 1), ``elbow_0``
(quaternion 4 / angular velocity in the rod frame 3), leg 1, leg 2, then
``platform_x, platform_y, platform_z`` (3 / 3).  :func:`qpos_from_coordinates`
maps the project's redundant coordinates ``q = [theta, psi, x]`` to qpos.

Inertia
-------
- Upper arm: mass ``m1`` at ``(L1/2, 0, 0)``; about its centre of mass
  ``I1 - m1 (L1/2)^2`` about the two perpendicular axes (``I1`` is about the
  shoulder axis) and ``axial_inertia`` about the arm's own axis.  The arm only
  rotates about the hinge, so only the hinge-axis value enters the dynamics;
  the tiny axial value has no effect at all.
- Distal rod: mass ``m2`` at ``(L2/2, 0, 0)``; ``I2`` about both perpendicular
  axes and ``axial_inertia`` about the rod axis (MuJoCo needs a positive
  value; the reduced model has exactly zero).  The ball joint adds a spin
  degree of freedom about the rod axis that the reduced model does not have.
  No force or torque acts about that axis (the joint, the centre of mass and
  the connect point all lie on it, and the body is axisymmetric), so a rod
  started without spin never spins: its angular velocity stays perpendicular
  to the rod and ``axial_inertia`` multiplies exactly zero.  The static tests
  use this by building the velocity basis with zero axial spin, which makes
  the projected mass matrix independent of ``axial_inertia`` (1e-12 and 1e-4
  agree to round-off).  Dynamically the spin stays below ~1e-5 rad/s and
  theta(t) is the same to 1e-10 rad for axial inertias 1e-12 and 1e-6; the
  default 1e-9 keeps the mass matrix well conditioned.
- Motors: the reflected rotor inertia ``N^2 J_m`` (``gear_ratio``, ``rotor_inertia``) is the
  shoulder joints' ``armature``.  Coulomb friction has no counterpart here: MuJoCo's
  ``frictionloss`` is a constraint-based dry friction, not ``f_c tanh(dtheta / v_s)``, so a
  robot with ``coulomb_friction > 0`` is exported without it (and said so in a comment).
- Platform: point mass ``mP + payload``; it only translates, so its (tiny) rotational
  inertia never enters.

Geometry (capsules) is visual only: ``contype = conaffinity = 0`` and
``inertiafromgeom="false"``, so it neither collides nor adds mass; contacts are
disabled as well.

Solver choices (defaults)
-------------------------
- ``integrator="RK4"``, ``timestep = 1e-4`` s.
- Constraint solver Newton, ``tolerance = 1e-15``, 50 iterations, dense
  Jacobian.  With only equality constraints the solver's problem is
  quadratic, so Newton converges in one iteration to round-off.
- Equality constraints: MuJoCo's constraints are soft.  The impedance ``d``
  is clamped to at most 0.9999 (``mjMAXIMP``), so ``solimp = "0.9999 0.9999 ..."``
  is the stiffest possible: it leaves a regularisation of
  ``(1 - d)/d = 1e-4`` of the constraint-space inverse inertia.  The remaining
  freedom is the reference acceleration ``a_ref = -b v - k d r`` of the
  violation ``r``: ``solref = (-k, -b)`` in MuJoCo's *direct* format, default
  ``k = 1e8 /s^2, b = 2e4 /s`` (critically damped, rate 1e4 /s; a
  positive "timeconst" would be clamped to ``>= 2 timestep`` by MuJoCo's
  ``refsafe`` and is equivalent to ``k = 2.5e7``).  The regularisation
  alone leaves a violation of order ``1e-4 |a| / k``, ~1e-11 m; the measured
  2e-10 ... 1.3e-7 m is mostly RK4 truncation (it falls ~20x when dt is
  halved).  Constraint forces act orthogonally to the loop-closure manifold,
  so they do not change the motion of theta while the state is on it.
  ``k dt^2 = 1`` and ``b dt = 2`` keep the RK4 step of the violation
  dynamics stable; in well-conditioned motion k from 2.5e7 to 4e8 changes
  theta(t) by < 2e-8 rad, while k = 1e6 is visibly too soft (5e-5 rad).
- Torques: MuJoCo's RK4 holds ``ctrl`` over a step, so a time-varying torque
  is best sampled at the step's midpoint; that costs an O(dt^2) error.

Measured agreement of theta(t) with the reduced model over 0.5 s from rest
(``tests/validation/test_mujoco.py``): 5e-11 rad with a constant torque; 5e-9 ... 2.5e-8
rad with smooth torques (the midpoint sampling; it scales with dt^2); 5e-8 ...
2.6e-7 rad in free fall, which swings the arms by ~2 rad through
near-singular configurations where the soft constraints cost accuracy.
"""

import math
import os
from pathlib import Path

import numpy as np

from deltactl.errors import InvalidInput
from deltactl.model.mjcf_checks import check_bodies, check_loads
from deltactl.model.params import Params

__all__ = ["mjcf_xml", "qpos_from_coordinates", "export_mjcf", "home_keyframe", "LEG_ANGLES", "NQ", "NV",
           "HOME"]

#: Leg angles alpha_i (rad).
LEG_ANGLES = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
#: Sizes of MuJoCo's qpos and qvel for this model.
NQ, NV = 18, 15
#: Platform point (m) of the exported model's keyframe "home": the start of the paper's circle.
HOME = (0.0, 0.0, 0.7)


def _f(v):
    """Format numbers for XML at full double precision."""
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _check_model(p, timestep, axial_inertia, solref, solimp, tolerance, iterations):
    """Validate :func:`mjcf_xml`'s arguments; the upper arm's inertia about its centre of mass."""
    if not isinstance(p, Params):
        raise InvalidInput("params must be a deltactl.Params")
    for name, v in (("timestep", timestep), ("axial_inertia", axial_inertia),
                    ("tolerance", tolerance), ("iterations", iterations)):
        if not (math.isfinite(v) and v > 0):
            raise InvalidInput(f"{name}={v!r} must be a positive number")
    if len(solref) != 2 or len(solimp) != 5:
        raise InvalidInput("solref needs 2 numbers and solimp 5")
    i1c = p.I1 - p.m1 * (p.L1 / 2) ** 2
    if i1c <= 0:
        raise InvalidInput(
            f"parameter I1={p.I1} is below m1 (L1/2)^2 = {p.m1 * (p.L1 / 2) ** 2:g} kg m^2: "
            "the upper arm's inertia about its centre of mass would not be positive")
    check_bodies(p, i1c, float(axial_inertia))
    return i1c


def _leg(i, a, p, i1c, eps, vis):
    """The MJCF bodies of leg ``i`` at angle ``a``: arm on its shoulder hinge, rod on its ball joint."""
    er = np.array([math.cos(a), math.sin(a), 0.0])
    quat = [math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)]
    return f"""
    <body name="arm_{i}" pos="{_f(p.R * er)}" quat="{_f(quat)}">
      <joint name="shoulder_{i}" type="hinge" axis="0 -1 0" damping="{_f(p.damping)}"
             armature="{_f(p.gear_ratio ** 2 * p.rotor_inertia)}"/>
      <inertial pos="{_f([p.L1 / 2, 0, 0])}" mass="{_f(p.m1)}" diaginertia="{_f([eps, i1c, i1c])}"/>
      <geom type="capsule" fromto="0 0 0 {_f([p.L1, 0, 0])}" size="0.012" {vis}/>
      <body name="rod_{i}" pos="{_f([p.L1, 0, 0])}">
        <joint name="elbow_{i}" type="ball"/>
        <inertial pos="{_f([p.L2 / 2, 0, 0])}" mass="{_f(p.m2)}" diaginertia="{_f([eps, p.I2, p.I2])}"/>
        <geom type="capsule" fromto="0 0 0 {_f([p.L2, 0, 0])}" size="0.006" {vis}/>
        <site name="rod_end_{i}" pos="{_f([p.L2, 0, 0])}"/>
      </body>
    </body>"""


def mjcf_xml(params=None, *, timestep=1e-4, axial_inertia=1e-9,
             solref=(-1e8, -2e4), solimp=(0.9999, 0.9999, 0.001, 0.5, 2.0),
             tolerance=1e-15, iterations=50, keyframe=None):
    """The MJCF XML of the Delta robot of ``params``.

    Parameters
    ----------
    params : Params, optional
        The robot (default :meth:`Params.paper`).  Its ``damping`` (N m s/rad)
        becomes the shoulder joints' damping and ``g`` (m/s^2) the gravity
        ``(0, 0, +g)``.
    timestep : float
        Integration step (s).
    axial_inertia : float
        Moment of inertia (kg m^2) of the upper arm and the distal rod about
        their own axes, which is zero in the reduced model; MuJoCo needs a
        positive value.  See the module docstring for why it does not matter.
    solref, solimp : sequence of float
        MuJoCo ``solref`` (2) and ``solimp`` (5) of the three ``connect``
        equality constraints.  ``solref = (-k, -b)`` is the direct format,
        stiffness ``k`` (1/s^2) and damping ``b`` (1/s) of the violation.
    tolerance : float
        Constraint solver tolerance (dimensionless).
    iterations : int
        Maximum constraint solver iterations.
    keyframe : tuple of (array_like, array_like), optional
        ``(qpos (18), ctrl (3))`` of a keyframe named ``home`` (see :func:`home_keyframe`);
        none by default.

    Returns
    -------
    str
        The XML, for ``mujoco.MjModel.from_xml_string``.

    Raises
    ------
    InvalidInput (a ValueError)
        If ``params`` is not a ``Params``, if the upper arm's inertia about
        its centre of mass ``I1 - m1 L1^2 / 4`` would not be positive, or if
        a numerical option is not positive.
    """
    p = Params.paper() if params is None else params
    i1c = _check_model(p, timestep, axial_inertia, solref, solimp, tolerance, iterations)
    eps = float(axial_inertia)
    vis = 'contype="0" conaffinity="0" group="1"'
    legs = [_leg(i, a, p, i1c, eps, vis) for i, a in enumerate(LEG_ANGLES)]
    sites = "".join(
        f'\n      <site name="platform_{i}" pos="{_f(p.r * np.array([math.cos(a), math.sin(a), 0.0]))}"/>'
        for i, a in enumerate(LEG_ANGLES))
    eq = "".join(
        f'\n    <connect name="loop_{i}" site1="rod_end_{i}" site2="platform_{i}" '
        f'solref="{_f(solref)}" solimp="{_f(solimp)}"/>' for i in range(3))
    key = "" if keyframe is None else (
        f'\n  <keyframe>\n    <key name="home" qpos="{_f(keyframe[0])}" ctrl="{_f(keyframe[1])}"/>\n'
        '  </keyframe>')
    motors = "".join(
        f'\n    <motor name="motor_{i}" joint="shoulder_{i}" gear="1" ctrllimited="false"/>'
        for i in range(3))
    return f"""<mujoco model="deltactl_delta">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_f(timestep)}" gravity="{_f([0, 0, p.g])}" integrator="RK4"
          solver="Newton" iterations="{int(iterations)}" tolerance="{_f(tolerance)}"
          jacobian="dense">
    <flag contact="disable"/>
  </option>
  <worldbody>{"".join(legs)}
    <body name="platform">
      <joint name="platform_x" type="slide" axis="1 0 0"/>
      <joint name="platform_y" type="slide" axis="0 1 0"/>
      <joint name="platform_z" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{_f(p.mP + p.payload)}" diaginertia="{_f([eps, eps, eps])}"/>
      <geom type="cylinder" size="{_f([p.r, 0.005])}" {vis}/>{sites}
    </body>
  </worldbody>
  <equality>{eq}
  </equality>
  <actuator>{motors}
  </actuator>{key}
</mujoco>
"""


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def qpos_from_coordinates(q):
    """MuJoCo qpos (18) of the redundant coordinates ``q = [theta, psi, x]`` (12).

    Parameters
    ----------
    q : array_like, shape (12,)
        Joint angles theta (rad), rod chart angles psi (rad, two per leg:
        ``psi_i1`` in the arm's plane, ``psi_i2`` out of it; see
        ``derive.lagrangian``) and platform point x (m).

    Returns
    -------
    numpy.ndarray, shape (18,)
        ``[theta_0, quat_0 (4), theta_1, quat_1, theta_2, quat_2, x (3)]``.
        ``quat_i`` rotates the arm frame's x axis onto the rod direction:
        first ``psi_i2`` about z, then ``psi_i1 - theta_i`` about ``-y``.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (12,):
        raise ValueError(f"q must have shape (12,), got {q.shape}")
    out = []
    for i in range(3):
        th, p1, p2 = q[i], q[3 + 2 * i], q[4 + 2 * i]
        b = p1 - th
        q_tilt = np.array([math.cos(p2 / 2), 0.0, 0.0, math.sin(p2 / 2)])
        q_plane = np.array([math.cos(b / 2), 0.0, -math.sin(b / 2), 0.0])
        out += [th, *_quat_mul(q_plane, q_tilt)]
    out += list(q[9:12])
    return np.array(out)


def home_keyframe(robot, x=HOME):
    """``(qpos, ctrl, theta)`` of the robot at rest with its platform at ``x``: on the loop-closure
    manifold, ``ctrl`` the torques that hold it there (``gravity(theta)``).

    Parameters
    ----------
    robot : Delta
        The compiled model of the robot.
    x : sequence of 3 float
        Platform point (m).

    Raises
    ------
    InvalidInput
        If the robot cannot close its loops there (out of reach), or the pose is within
        :data:`deltactl.model.delta.SINGULARITY_THRESHOLD` of a singularity.
    """
    from deltactl.model.delta import SINGULARITY_THRESHOLD

    x = np.asarray(x, float)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise InvalidInput(f"home={tuple(np.ravel(x))!r} must be three finite numbers X,Y,Z (m)")
    where = f"with the platform at x = ({', '.join(f'{v:g}' for v in x)}) m"
    p = robot.params.as_vector()
    theta = np.asarray(robot.library["ik"](x, p), float).ravel()
    if not np.all(np.isfinite(theta)):
        raise InvalidInput(f"this robot cannot close its loops {where} (out of its reach); "
                           "check --robot-param, or give --home X,Y,Z inside its workspace")
    sing = np.asarray(robot.library["singularity_measures"](theta, p), float).ravel()
    if not np.min(sing) >= SINGULARITY_THRESHOLD:
        raise InvalidInput(f"this robot is within {SINGULARITY_THRESHOLD} of a singularity {where} "
                           f"(measures {sing[0]:.3g}, {sing[1]:.3g}); give --home X,Y,Z elsewhere")
    return qpos_from_coordinates(robot.full_coordinates(theta)), robot.gravity(theta), theta


def _check_destination(path, force):
    path = Path(os.path.abspath(path))
    if path.is_dir():
        raise InvalidInput(f"--out {path}: it is a folder; give a file name")
    if not path.parent.is_dir():
        what = "is a file, not a folder" if path.parent.exists() else "does not exist"
        raise InvalidInput(f"--out {path}: {path.parent} {what}")
    if not os.access(path.parent, os.W_OK | os.X_OK):
        raise InvalidInput(f"--out {path}: the folder {path.parent} is not writable")
    if (path.exists() or path.is_symlink()) and not force:
        raise InvalidInput(f"--out {path} already exists; pass --force to replace it")
    from deltactl.fileio import replaceable_file

    return replaceable_file(path, force, lambda line: line.startswith("<!-- deltactl ") and
                            " export-mjcf: " in line, "deltactl export-mjcf")


def export_mjcf(path, params=None, *, home=HOME, force=False):
    """Write the MJCF of the robot ``params`` to ``path`` (atomically), with a keyframe ``home``.

    The model is :func:`mjcf_xml`'s (the one ``tests/validation/test_mujoco.py`` validates against
    the compiled model), with a keyframe ``home`` that puts the robot at rest on its
    loop-closure manifold with the platform at ``home``, the motors holding it there
    (``mujoco.mj_resetDataKeyframe(model, data, 0)``).

    Parameters
    ----------
    path : path-like
        The file to write; its folder must exist.
    params : Params, optional
        The robot (default :meth:`Params.paper`).
    home : sequence of 3 float
        Platform point (m) of the keyframe, default :data:`HOME`.
    force : bool
        Replace an existing file.

    Returns
    -------
    pathlib.Path, numpy.ndarray
        The file written and the keyframe's joint angles theta (rad).

    Raises
    ------
    InvalidInput
        For a folder, a missing or unwritable folder, an existing file without ``force``,
        or a robot that cannot be exported (see :func:`mjcf_xml`, :func:`home_keyframe`).
        Nothing is written then.
    """
    from deltactl._version import __version__
    from deltactl.fileio import atomic_write
    from deltactl.model.delta import Delta

    p = Params.paper() if params is None else params
    dest = _check_destination(path, force)
    mjcf_xml(p)  # refuse a robot MuJoCo cannot represent before loading its compiled model
    qpos, ctrl, theta = home_keyframe(Delta(p), home)
    robot = ", ".join(f"{k}={v!r}" for k, v in p.as_dict().items())
    header = (f"<!-- deltactl {__version__} export-mjcf: the Delta robot {robot}. Keyframe home: at rest, "
              f"platform at {tuple(float(v) for v in home)} m, ctrl = gravity torques. -->\n")
    if p.coulomb_friction > 0:
        header += (f"<!-- coulomb_friction={p.coulomb_friction!r} N m is not in this model: MuJoCo's frictionloss "
                   "is not f_c tanh(dtheta / v_s). -->\n")
    if p.torque_limit < float("inf"):
        header += (f"<!-- torque_limit={p.torque_limit!r} N m: the motors are not ctrllimited; clip ctrl "
                   "yourself. -->\n")
    xml = header + mjcf_xml(p, keyframe=(qpos, ctrl))
    check_loads(xml)
    try:
        atomic_write(dest, xml)
    except OSError as exc:
        raise InvalidInput(f"--out {dest}: cannot write it ({exc.strerror or exc})") from None
    return dest, theta
