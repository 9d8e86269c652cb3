"""Compiled terms of the design plant's rigid tree: the loop cut at joint 6 (float only).

The design plant's rigid part is a continuous ``MultibodyPlant`` of six
bodies on six revolute joints about z (B1, B2, the payload B3, B4, B5 and a
stub B6 beyond joint 6), closed by the Lilly-Orin force of eqs. (10)-(12)
(:class:`~drake_flexloop.systems.rigid_loop_plant.LoopClosure`). That force
needs, at every derivative evaluation, the tree's mass matrix ``M``, its bias
``C v``, the constraint Jacobian ``J_c`` of B6's frame at joint 6, its bias
``Jdot_c v`` and the closure error ``g`` of eq. (1). Asking the
MultibodyPlant for them from Python costs about 50 us per evaluation (five
bound calls); for this planar chain they are a few dozen lines of arithmetic,
compiled here.

The chain, with absolute angles ``beta_k = theta_1 + ... + theta_k`` and
``e(b) = (cos b, sin b)``::

    P_1 = j_1,  P_{k+1} = P_k + L_k e(beta_k)         (joint k + 1, k = 1..5)
    c_k = P_k + x_k e(beta_k)                          (mass centre of body k)
    M = sum_k m_k Jc_k^T Jc_k + I_k w_k w_k^T + diag(I_rotor)
    C v = sum_k m_k Jc_k^T abias_k

with ``Jc_k[:, i] = S (c_k - P_i)`` for ``i <= k`` (``S r = (-r_y, r_x)``),
``w_k = (1, .., 1, 0, ..)`` (k ones), and the velocity-product acceleration
``abias_k = sum_{i<=k} thetadot_i S d/dt(c_k - P_i)``; no gravity (the rig
lies on a table). The rotor inertias act on the relative joint rates (gear
ratio 1), as the MultibodyPlant's reflected inertias do. ``I_k`` is the
central inertia about z. The test suite checks every term against the
MultibodyPlant to round-off; the MultibodyPlant stays the integrator of the
tree and the AutoDiffXd path of the loop closure.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.dynamics_kernel import (_flex_modes_joints, _lilly_orin_kernel, _modal_rates, _mv, _njit,
                                                  _wrap, check_shapes)

__all__ = ["rigid_tree_terms", "design_plant_rates"]


@_njit
def _rigid_tree_terms(x, j1, body_length, mass, com, inertia, rotor, j6, payload_com, out_M, out_v):
    """Fill out_M (6, 6) with M and out_v (15,) with [C v (6), Jdot_c v (3), g (3), rho (3)]; return J_c (3, 6).

    Rows of J_c, Jdot_c v and g: [angle, x, y] of B6's frame at joint 6 minus
    the ground's (eq. 1); rho is the payload mass centre [x, y, phi].
    """
    th = x[:6]
    thd = x[6:12]
    beta = np.empty(6)
    omega = np.empty(6)
    b = 0.0
    w = 0.0
    for k in range(6):
        b += th[k]
        w += thd[k]
        beta[k] = b
        omega[k] = w
    # joint positions P_1..P_6 and their rates
    P = np.empty((6, 2))
    Pd = np.empty((6, 2))
    P[0, 0] = j1[0]
    P[0, 1] = j1[1]
    Pd[0, 0] = 0.0
    Pd[0, 1] = 0.0
    for k in range(5):
        c = np.cos(beta[k])
        s = np.sin(beta[k])
        P[k + 1, 0] = P[k, 0] + body_length[k] * c
        P[k + 1, 1] = P[k, 1] + body_length[k] * s
        # d/dt (L e(beta)) = omega L S e(beta)
        Pd[k + 1, 0] = Pd[k, 0] - omega[k] * body_length[k] * s
        Pd[k + 1, 1] = Pd[k, 1] + omega[k] * body_length[k] * c
    for i in range(6):
        for j in range(6):
            out_M[i, j] = 0.0
        out_M[i, i] = rotor[i]
    Cv = np.zeros(6)
    Jc = np.empty((2, 6))
    for k in range(6):
        c = np.cos(beta[k])
        s = np.sin(beta[k])
        cx = P[k, 0] + com[k] * c
        cy = P[k, 1] + com[k] * s
        cdx = Pd[k, 0] - omega[k] * com[k] * s
        cdy = Pd[k, 1] + omega[k] * com[k] * c
        ax = 0.0
        ay = 0.0
        for i in range(k + 1):
            rx = cx - P[i, 0]
            ry = cy - P[i, 1]
            Jc[0, i] = -ry
            Jc[1, i] = rx
            # thetadot_i S d/dt(c_k - P_i)
            ax -= thd[i] * (cdy - Pd[i, 1])
            ay += thd[i] * (cdx - Pd[i, 0])
        m = mass[k]
        for i in range(k + 1):
            for j in range(k + 1):
                out_M[i, j] += m * (Jc[0, i] * Jc[0, j] + Jc[1, i] * Jc[1, j]) + inertia[k]
            Cv[i] += m * (Jc[0, i] * ax + Jc[1, i] * ay)
    J = np.zeros((3, 6))
    jdx = 0.0
    jdy = 0.0
    for i in range(6):
        J[0, i] = 1.0
    for i in range(5):  # joint 6 itself does not move B6's origin
        rx = P[5, 0] - P[i, 0]
        ry = P[5, 1] - P[i, 1]
        J[1, i] = -ry
        J[2, i] = rx
        jdx -= thd[i] * (Pd[5, 1] - Pd[i, 1])
        jdy += thd[i] * (Pd[5, 0] - Pd[i, 0])
    for i in range(6):
        out_v[i] = Cv[i]
    out_v[6] = 0.0
    out_v[7] = jdx
    out_v[8] = jdy
    out_v[9] = _wrap(beta[5])
    out_v[10] = P[5, 0] - j6[0]
    out_v[11] = P[5, 1] - j6[1]
    c3 = np.cos(beta[2])
    s3 = np.sin(beta[2])
    out_v[12] = P[2, 0] + payload_com * c3
    out_v[13] = P[2, 1] + payload_com * s3
    out_v[14] = _wrap(beta[2] - np.pi)
    return J


def rigid_tree_terms(x, geometry, out_M=None, out_v=None):
    """Terms of the cut rigid tree at state ``x = [theta (6), thetadot (6)]`` (rad, rad/s), compiled.

    ``geometry``: ``(j1, body_length, mass, com, inertia, rotor, j6, payload_com)``,
    the joint-1 position (m), the five body lengths joint to joint (m), the
    six bodies' masses (kg), mass-centre offsets from their inboard joints
    along the body axis (m) and central inertias about z (kg m^2), the six
    rotor inertias (kg m^2), the joint-6 ground position (m) and the payload
    mass-centre offset x_P (m).

    Returns ``(M, Cv, J_c, Jdot_c v, g, rho)``: M (6, 6) kg m^2; C v (6) N m;
    J_c (3, 6) and Jdot_c v (3), rows [angle, x, y] of B6's frame at joint 6;
    g (3) the closure error of eq. (1) in the same row order (rad, m, m);
    rho (3) the payload pose [x, y, phi] (m, m, rad). ``out_M`` (6, 6) and
    ``out_v`` (15,) are reused when given (the outputs are views of them).
    """
    M = np.empty((6, 6)) if out_M is None else out_M
    v = np.empty(15) if out_v is None else out_v
    check_shapes("rigid_tree_terms", x=(x, (12,)), out_M=(M, (6, 6)), out_v=(v, (15,)))
    J = _rigid_tree_terms(np.ascontiguousarray(x, dtype=float), *geometry, M, v)
    return M, v[0:6], J, v[6:9], v[9:12], v[12:15]


@_njit
def _design_plant_readings(x, tree, modes, M, v, G, joints):
    """The design plant's terms at state ``x``: M, [C v, Jdot_c v, g, rho] and G of eq. (46) into the buffers,
    the encoder readings [theta, theta_dot] (12) into ``joints``; returns J_c (3, 6).

    ``tree`` is :func:`rigid_tree_terms`' geometry, ``modes`` that of
    :func:`~drake_flexloop.model.dynamics_kernel.flexible_modes_joints` followed by its (Psi_1, Psi_2).
    """
    j1, body_length, mass, com, inertia, rotor, j6, payload_com = tree
    fm_tip_x, s_len, xP, LP, fj1, fj6, Psi1, Psi2 = modes
    n_e = G.shape[0]
    J = _rigid_tree_terms(x[:12], j1, body_length, mass, com, inertia, rotor, j6, payload_com, M, v)
    _flex_modes_joints(x[:6], x[6:12], x[12:12 + 2 * n_e], fm_tip_x, s_len, xP, LP, fj1, fj6, Psi1, Psi2,
                       G, joints)
    return J


@_njit
def _design_plant_rates_from(x, tau, M, v, J, G, alpha, Mh_inv, Minv_K, Minv_D, out):
    """d/dt of the design plant's state (12 + 2 N_e) into ``out``, from :func:`_design_plant_readings`' terms."""
    thd = x[6:12].copy()
    # Lilly-Orin (10)-(12): thetaddot = M^-1 (tau - C v + J_c^T lambda), one factorisation of M
    thdd, _ = _lilly_orin_kernel(M, tau - v[0:6], J, v[6:9], v[9:12], _mv(J, thd), alpha)
    n_e = G.shape[0]
    for i in range(6):
        out[i] = thd[i]
        out[6 + i] = thdd[i]
    _modal_rates(G, tau, x[12:12 + 2 * n_e], Mh_inv, Minv_K, Minv_D, out[12:12 + 2 * n_e])


@_njit
def _design_plant_rates(x, tau, tree, alpha, modes, Mh_inv, Minv_K, Minv_D, out):
    """d/dt of the design plant's state [theta, thetadot (cut tree, 12), q_e, qdot_e] into ``out``."""
    n_e = Mh_inv.shape[0]
    M = np.empty((6, 6))
    v = np.empty(15)
    G = np.empty((n_e, 6))
    joints = np.empty(12)
    J = _design_plant_readings(x, tree, modes, M, v, G, joints)
    _design_plant_rates_from(x, tau, M, v, J, G, alpha, Mh_inv, Minv_K, Minv_D, out)


def design_plant_rates(x, tau, tree_geometry, alpha: float, modes_geometry, Psi, Mh_inv, Minv_K, Minv_D, out):
    """The design plant's whole state derivative in one compiled call (float): fills ``out`` and returns it.

    ``x = [theta, thetadot (12: the cut tree, rad, rad/s), q_e, qdot_e]``, ``tau`` (6, N m). The rigid
    loop: ``thetaddot = M^-1 (tau - C v + J_c^T lambda)`` with the Lilly-Orin lambda of eqs. (10)-(12) and
    Baumgarte rate ``alpha`` (what the MultibodyPlant plus LoopClosure integrate); the elastic part:
    eq. (46) with the held ``Mh_inv`` = Mhat_ee^-1, ``Minv_K``, ``Minv_D``. ``tree_geometry`` is
    :func:`rigid_tree_terms`' geometry, ``modes_geometry`` and ``Psi`` those of
    :func:`~drake_flexloop.model.dynamics_kernel.flexible_modes_joints`. A building block of a compiled
    closed loop (docs/design.md, "The closed loop's speed"); tested against the DesignPlant diagram.
    """
    n_e = Mh_inv.shape[0]
    check_shapes("design_plant_rates", x=(x, (12 + 2 * n_e,)), tau=(tau, (6,)), out=(out, (12 + 2 * n_e,)),
                 Psi_1=(Psi[0], (4, n_e // 2)), Psi_2=(Psi[1], (4, n_e // 2)))
    _design_plant_rates(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(tau, dtype=float),
                        tuple(tree_geometry), float(alpha), (*modes_geometry, Psi[0], Psi[1]), Mh_inv, Minv_K,
                        Minv_D, out)
    return out
