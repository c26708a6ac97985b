"""MuJoCo helpers shared by the tests: the MJCF robot put on the loop-closure manifold, and its projection.

The velocity basis ``R_mj`` (nv x 3) comes from MuJoCo's own Jacobians: the 9 connect rows
(rod end minus platform site), no axial spin of the rods, and the hinges selecting theta.
``R_mj^T M_mj R_mj`` and ``R_mj^T qfrc_bias`` are then MuJoCo's reduced mass matrix and
gravity, to compare with the compiled model's.
"""

import mujoco
import numpy as np

from deltactl.model.mjcf import mjcf_xml, qpos_from_coordinates


class MjDelta:
    """A MuJoCo model of ``params`` (or the given ``model``) and helpers to put it on the manifold."""

    def __init__(self, params=None, model=None, **kw):
        self.model = mujoco.MjModel.from_xml_string(mjcf_xml(params, **kw)) if model is None else model
        self.model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.hinge_q = [m.jnt_qposadr[m.joint(f"shoulder_{i}").id] for i in range(3)]
        self.hinge_v = [m.jnt_dofadr[m.joint(f"shoulder_{i}").id] for i in range(3)]
        self.rods = [m.body(f"rod_{i}").id for i in range(3)]
        self.ends = [m.site(f"rod_end_{i}").id for i in range(3)]
        self.attach = [m.site(f"platform_{i}").id for i in range(3)]
        self.platform = m.body("platform").id
        self.select = np.zeros((3, m.nv))
        self.select[range(3), self.hinge_v] = 1.0

    def set_state(self, robot, theta, dtheta=None):
        """qpos from the robot's redundant coordinates, qvel = R_mj dtheta; runs mj_forward."""
        m, d = self.model, self.data
        d.qpos[:] = qpos_from_coordinates(robot.full_coordinates(theta))
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        R = self.basis()
        if dtheta is not None:
            d.qvel[:] = R @ np.asarray(dtheta, float)
            mujoco.mj_forward(m, d)
        return R

    def constraint_rows(self, dot=False):
        """12 x nv: the 9 connect rows (rod end minus platform site) and the 3 rod axial spins.

        With ``dot=True``, their time derivatives along the current qvel (mj_jacDot);
        the spin rows' derivative is ``u^T dJr/dt`` because ``du/dt . omega = 0``.
        """
        m, d = self.model, self.data
        jac = mujoco.mj_jacDot if dot else mujoco.mj_jac
        rows = []
        for i in range(3):
            a, b = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            jac(m, d, a, None, d.site_xpos[self.ends[i]], self.rods[i])
            jac(m, d, b, None, d.site_xpos[self.attach[i]], self.platform)
            rows.append(a - b)
        for i in range(3):
            jr = np.zeros((3, m.nv))
            jac(m, d, None, jr, d.xpos[self.rods[i]], self.rods[i])
            rows.append(self.rod_axis(i) @ jr)
        return np.vstack(rows)

    def rod_axis(self, i):
        return self.data.xmat[self.rods[i]].reshape(3, 3)[:, 0]

    def basis(self):
        """R_mj (nv x 3): dq_mj = R_mj dtheta keeps the loops closed, with no rod axial spin."""
        A = np.vstack([self.constraint_rows(), self.select])
        rhs = np.zeros((self.model.nv, 3))
        rhs[-3:] = np.eye(3)
        return np.linalg.solve(A, rhs)

    def full_mass_matrix(self):
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M


def projected_statics(sim, robot, theta):
    """``(R_mj, M_red, g_red)`` of MuJoCo's robot at rest at ``theta`` (on the manifold)."""
    R = sim.set_state(robot, theta)
    return R, R.T @ sim.full_mass_matrix() @ R, R.T @ sim.data.qfrc_bias  # qvel = 0: gravity only
