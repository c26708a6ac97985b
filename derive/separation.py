"""The separation matrix ``R`` (``dq = R dtheta``) and its rate, built from the structure of the velocity loops.

``R = [I; -Phi_z^-1 Phi_theta]`` is formed without a generic 9 x 9 solve: projecting leg
i's velocity loop ``dx = dE_i + L2 du_i`` onto its rod direction ``u_i`` (``u_i . du_i =
0``) gives the 3 x 3 Delta Jacobian ``J = A^-1 B``, and each rod's ``dpsi_i`` then follows
from ``du_i = (dx - dE_i) / L2`` in its orthogonal chart basis.  ``dR/dt`` comes the same
way from the loops' second derivative.  The derive checks compare both with the generic
formulas (:mod:`derive.checks`).
"""

import casadi as ca

from .kinematics import X, reciprocal

__all__ = ["leg_kinematics", "separation_matrix", "second_order"]


def leg_kinematics(geo, charts, u):
    """Per-leg intermediates of the velocity loops, shared by ``R`` and its rate.

    Parameters
    ----------
    geo : derive.kinematics.Geometry
    charts : list of tuple
        Each leg's chart values (:meth:`derive.kinematics.Geometry.angle_charts` of a ``q``,
        or :meth:`~derive.kinematics.Geometry.rod_charts` on the manifold).
    u : list of casadi.SX
        The rod directions there (unit, 3 each).

    Returns
    -------
    dict
        Rod directions ``u``, elbow-path tangents ``a`` and their theta-derivatives
        ``da``, the columns of ``A^-1`` times ``det A`` (``cols``), ``det``, the Jacobian
        ``J`` (m/rad), and each rod's chart basis: ``n1`` (``du/dpsi1 = cos psi2 n1``),
        ``t2`` (``= du/dpsi2``, unit), ``m`` and the chart angle's ``cos psi2`` (``c2``),
        ``sin psi2`` (``s2``), and the reciprocals ``inv_det`` and ``inv_c2``.
    """
    P = geo.P
    k = {"u": list(u), "a": [], "da": [], "n1": [], "t2": [], "m": [], "c2": [], "s2": []}
    for i, (ct, st, c1, s1, c2, s2) in enumerate(charts):
        er, et = geo.frames[i]
        k["a"].append(-st * er + ct * geo.z)
        k["da"].append(-ct * er - st * geo.z)
        m = c1 * er + s1 * geo.z
        k["m"].append(m)
        k["n1"].append(-s1 * er + c1 * geo.z)
        k["c2"].append(c2)
        k["s2"].append(s2)
        k["t2"].append(-s2 * m + c2 * et)
    u = k["u"]
    # J = A^-1 B, A rows u_i^T, B = diag(L1 u_i . a_i); A^-1 columns are cross products / det A.
    k["cols"] = [ca.cross(u[1], u[2]), ca.cross(u[2], u[0]), ca.cross(u[0], u[1])]
    k["det"] = ca.dot(u[0], k["cols"][0])
    # One division per denominator: the quotients by L2, det A and cos psi2 multiply its reciprocal.
    k["inv_det"], k["inv_c2"] = reciprocal(k["det"]), [reciprocal(c) for c in k["c2"]]
    k["J"] = ca.horzcat(*[k["cols"][i] * (P["L1"] * ca.dot(u[i], k["a"][i]) * k["inv_det"])
                          for i in range(3)])
    return k


def separation_matrix(geo, q, k=None):
    """``R(q)`` (12 x 3) with ``dq = R dtheta``, from the structure of ``Phi_z``.

    Parameters
    ----------
    geo : derive.kinematics.Geometry
    q : casadi.SX
        Redundant coordinates (12).
    k : dict, optional
        :func:`leg_kinematics` at ``q``, if already formed.
    """
    P = geo.P
    if k is None:
        k = leg_kinematics(geo, geo.angle_charts(q), [geo.rod_direction(q, i) for i in range(3)])
    J = k["J"]
    rows = [ca.SX.eye(3)]
    for i in range(3):
        du = J - P["L1"] * ca.mtimes(k["a"][i], ca.DM.eye(3)[i, :])  # L2 * d(u_i)/d(theta)
        rows += [ca.mtimes(k["n1"][i].T, du) * (k["inv_c2"][i] * geo.inv_L2),
                 ca.mtimes(k["t2"][i].T, du) * geo.inv_L2]
    rows.append(J)
    return ca.vertcat(*rows)


def second_order(geo, k, R, v, w):
    """``dR/dt(v) w``: the symmetric second derivative ``d^2 q/d theta^2 [v, w]`` (12).

    From differentiating each leg's loop ``|x + r e_r - E_i| = L2`` twice and
    projecting onto the rod (``u_i . X = L1 (u_i . a_i') v_i w_i - L2 du_i(v) . du_i(w)``),
    then each rod's chart: ``d^2 psi = T^+ (d^2 u - H[dpsi(v), dpsi(w)])``.
    The ``dR/dt`` along the motion is ``second_order(geo, k, R, dtheta, .)``.

    Parameters
    ----------
    geo : derive.kinematics.Geometry
    k : dict
        :func:`leg_kinematics` at the configuration.
    R : casadi.SX
        :func:`separation_matrix` there (12 x 3).
    v, w : casadi.SX
        Joint-space directions (3 each; rad/s for a rate).
    """
    P = geo.P
    Rv, Rw = ca.mtimes(R, v), ca.mtimes(R, w)
    xv, xw = Rv[X], Rw[X]
    beta = []
    for i in range(3):
        duv = (xv - P["L1"] * k["a"][i] * v[i]) * geo.inv_L2
        duw = (xw - P["L1"] * k["a"][i] * w[i]) * geo.inv_L2
        beta.append(P["L1"] * ca.dot(k["u"][i], k["da"][i]) * v[i] * w[i] - P["L2"] * ca.dot(duv, duw))
    Xvw = (k["cols"][0] * beta[0] + k["cols"][1] * beta[1] + k["cols"][2] * beta[2]) * k["inv_det"]
    out = [ca.SX.zeros(3)]
    for i in range(3):
        a1, a2 = Rv[3 + 2 * i], Rv[4 + 2 * i]
        b1, b2 = Rw[3 + 2 * i], Rw[4 + 2 * i]
        c2, s2, m, n1 = k["c2"][i], k["s2"][i], k["m"][i], k["n1"][i]
        # Hessian of the chart u(psi1, psi2): u_11 = -c2 m, u_12 = -s2 n1, u_22 = -u.
        H = -c2 * m * (a1 * b1) - s2 * n1 * (a1 * b2 + a2 * b1) - k["u"][i] * (a2 * b2)
        ddu = (Xvw - P["L1"] * k["da"][i] * v[i] * w[i]) * geo.inv_L2 - H
        out += [ca.dot(n1, ddu) * k["inv_c2"][i], ca.dot(k["t2"][i], ddu)]
    out.append(Xvw)
    return ca.vertcat(*out)
