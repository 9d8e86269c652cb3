"""The arm kinematics of eq. (6) and the rigid inverse kinematics, as kernels.

``_arm_pose_into`` is the one source of eq. (6) with its Jacobians: one arm,
listed from its ground joint, from its two links' tip deflections and slopes
(a link enters F_i only through them, the stator being clamped to the tip;
so J_ie = J_i,tip Psi_i with Psi_i of :func:`tip_maps`).
:func:`arm_poses_from_tips_into` runs it over both arms from the per-arm
table (:data:`ARM_SIGN`, :data:`ARM_BODIES`, :data:`ARM_JOINTS`, lengths of
:func:`tip_geometry`), :func:`rest_arm_jacobians_into` at zero tips (the maps
of eq. 46, :func:`~drake_flexloop.model.kinematics.arm_jacobians`, the truth
plant's ``rho``). ``_arm2_pose_from_tips_into`` (``F_2`` from the tips of links
4 and 5) and ``_arm1_pose_rigid_into`` (``F_1(theta_1, 0)`` and ``J_1theta``)
apply it with the lengths of :func:`arm_geometry`, for the estimator, the law
and the load sharing. They write into caller-owned arrays and do not check
their arguments (numba does not bound-check);
:func:`~drake_flexloop.model.kinematics.arm2_pose_from_tips`,
:func:`~drake_flexloop.model.kinematics.arm1_pose_rigid` and
:func:`~drake_flexloop.model.kinematics.arm_jacobians` are their checked
array forms (compiled for floats, the generic form of
:mod:`drake_flexloop.model.kernels` for AutoDiffXd), which hold the
equations in their docstrings.

:func:`rigid_ik_beta` (the rigid inverse kinematics of both arms, from the
per-arm table :func:`arm_table`, as absolute angles) with
:func:`theta_from_beta_into` (those angles as joint angles) is the one
inverse kinematics of the rig:
:func:`~drake_flexloop.model.kinematics.rigid_inverse_kinematics` is its
checked form, the law and :class:`~drake_flexloop.model.task_space.TaskSpaceModel`
call it.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.kernels import kernel as _njit
from drake_flexloop.model.kernels import wrap as _wrap
from drake_flexloop.model.rig import Rig

__all__ = ["arm_geometry", "arm_table", "rigid_ik_beta", "theta_from_beta_into", "arm_ik_into", "IK_OK",
           "IK_UNREACHABLE", "IK_SINGULAR", "N_ARMS", "ARM_STRIDE", "ARM_JOINT_MAP", "SINGULAR_SIN_TOL",
           "rigid_arm_poses_into", "rest_arm_jacobians_into", "arm_poses_from_tips_into", "tip_geometry", "tip_maps", "ARM_SIGN", "ARM_BODIES",
           "ARM_JOINTS", "ARM_TIP_COLUMNS"]

#: The arms of the rig.
N_ARMS = 2

#: Slots of :func:`arm_geometry`.
_X4, _X5, _S4, _S5, _D3, _J6X, _J6Y, _L1, _L2, _XP, _J1X, _J1Y = range(12)


def arm_geometry(rig: Rig) -> np.ndarray:
    """The 12 lengths the compiled arm kinematics read, m.

    ``[X_4, X_5, l_s4, l_s5, L_P - x_P, j_6x, j_6y, L_1, L_2, x_P, j_1x, j_1y]``:
    tip-frame x of links 4 and 5 (rotor + link), their stator lengths, the
    payload from its mass centre to joint 4, joint 6's ground position, the
    rigid lengths of B1 and B2, the payload mass-centre offset from joint 3
    and joint 1's ground position.
    """
    return np.array([rig.tip_x[3], rig.tip_x[4], rig.stator_length[3], rig.stator_length[4],
                     rig.payload_length - rig.payload_com, rig.joint6_position[0], rig.joint6_position[1],
                     rig.body_length[0], rig.body_length[1], rig.payload_com, rig.joint1_position[0],
                     rig.joint1_position[1]], dtype=float)


#: The arms listed from their ground joints, row i for arm i + 1: the sign ``s`` of eq. (6) walked from the ground
#: (``+1``: arm 1 from joint 1 towards the payload; ``-1``: arm 2 from joint 6, ``F_2 = j_6 - sum R d``), the two
#: flexible bodies (B1, B2; B5, B4) and the joints (theta_1, theta_2, theta_3; theta_6, theta_5, theta_4).
ARM_SIGN = np.array([1.0, -1.0])
ARM_BODIES = np.array([[0, 1], [4, 3]])
ARM_JOINTS = np.array([[0, 1, 2], [5, 4, 3]])
#: Each arm's link tips from its ground as columns of ``tips`` (arm 2 lists v_4, v_5: B5 is column 1).
ARM_TIP_COLUMNS = np.array([[0, 1], [1, 0]])


@_njit
def _arm_pose_into(bx, by, sg, Xa, sa, Xb, sb, dP, ta, tb, tc, va, vb, vpa, vpb, rho, J_theta, J_tip):
    """Eq. (6) through one arm from its link tips: F_i (3) into rho, J_itheta (3, 3) into J_theta and d rho / d tips
    (3, 4) into J_tip.

    The arm is listed from its ground joint at (bx, by): bodies a, b (tip-frame x ``X``, stator length ``s``, m),
    then the payload's mass centre at ``dP`` (m) from the wrist; joint angles ``ta, tb, tc`` (rad) in that order,
    link tips ``va, vb`` (m) and slopes ``vpa, vpb`` (rad). ``sg = +1`` (arm 1, from joint 1): ``beta_a = t_a``,
    ``beta_b = beta_a + v_a' + t_b``, ``beta_P = beta_b + v_b' + t_c`` and ``F = j + W_a + W_b + W_P``;
    ``sg = -1`` (arm 2, from joint 6 with beta_6 = 0): ``beta_a = -t_a - v_a'``, ``beta_b = beta_a - t_b - v_b'``,
    ``beta_P = beta_b - t_c`` and ``F = j - W_a - W_b - W_P``; ``W_k = R(beta_k) (X_k + s_k cos v_k',
    v_k + s_k sin v_k')``, ``W_P = dP e(beta_P)``, ``phi = beta_P - pi`` wrapped. Columns are in the caller's
    joint order: ground first for ``sg = +1`` (theta_1..3; v_1, v_2, v_1', v_2'), payload first for ``sg = -1``
    (theta_4..6; v_4, v_5, v_4', v_5'). Any scalar type.
    """
    own = sg < 0.0  # arm 2 meets each link at its tip: the link's slope turns the link itself
    ba = sg * ta
    if own:
        ba = ba + sg * vpa
    bb = ba
    if not own:
        bb = bb + sg * vpa
    bb = bb + sg * tb
    if own:
        bb = bb + sg * vpb
    bP = bb
    if not own:
        bP = bP + sg * vpb
    bP = bP + sg * tc
    ca, na = np.cos(ba), np.sin(ba)
    cb, nb = np.cos(bb), np.sin(bb)
    cP, nP = np.cos(bP), np.sin(bP)
    dax, day = Xa + sa * np.cos(vpa), va + sa * np.sin(vpa)
    dbx, dby = Xb + sb * np.cos(vpb), vb + sb * np.sin(vpb)
    WPx, WPy = dP * cP, dP * nP
    Wax, Way = ca * dax - na * day, na * dax + ca * day
    Wbx, Wby = cb * dbx - nb * dby, nb * dbx + cb * dby
    Ubx, Uby = Wbx + WPx, Wby + WPy
    Uax, Uay = Wax + Ubx, Way + Uby
    # the slope of a link turns its tip frame: s (-sin, cos) of the tip-frame angle
    aax, aay = -sa * np.sin(ba + vpa), sa * np.cos(ba + vpa)
    abx, aby = -sb * np.sin(bb + vpb), sb * np.cos(bb + vpb)
    rho[0] = bx + sg * Uax
    rho[1] = by + sg * Uay
    rho[2] = _wrap(bP - np.pi)
    ja, jb, jc, ka, kb = 0, 1, 2, 0, 1
    if own:
        ja, jc, ka, kb = 2, 0, 1, 0
    J_theta[0, ja], J_theta[0, jb], J_theta[0, jc] = -Uay, -Uby, -WPy
    J_theta[1, ja], J_theta[1, jb], J_theta[1, jc] = Uax, Ubx, WPx
    J_theta[2, ja], J_theta[2, jb], J_theta[2, jc] = sg, sg, sg
    # a slope turns what lies beyond the link's tip frame: arm 1 the outboard bodies, arm 2 the link itself too
    Vax, Vay, Vbx, Vby = Ubx, Uby, WPx, WPy
    if own:
        Vax, Vay, Vbx, Vby = Uax, Uay, Ubx, Uby
    J_tip[0, ka], J_tip[0, kb] = sg * -na, sg * -nb
    J_tip[1, ka], J_tip[1, kb] = sg * ca, sg * cb
    J_tip[2, ka], J_tip[2, kb] = 0.0, 0.0
    J_tip[0, 2 + ka], J_tip[0, 2 + kb] = -Vay + sg * aax, -Vby + sg * abx
    J_tip[1, 2 + ka], J_tip[1, 2 + kb] = Vax + sg * aay, Vbx + sg * aby
    J_tip[2, 2 + ka], J_tip[2, 2 + kb] = sg, sg


@_njit
def _arm2_pose_from_tips_into(g, th4, th5, th6, v4, v5, vp4, vp5, rho, J_theta, J_tip):
    """F_2 (3) into rho, J_2theta (3, 3) into J_theta and d rho / d tips (3, 4) into J_tip.

    Eq. (6) through arm 2 (:func:`drake_flexloop.model.kinematics.arm2_pose_from_tips`
    has the equations): :func:`_arm_pose_into` on arm 2's row; ``g`` is :func:`arm_geometry`.
    Angles rad, deflections m.
    """
    _arm_pose_into(g[_J6X], g[_J6Y], -1.0, g[_X5], g[_S5], g[_X4], g[_S4], g[_D3], th6, th5, th4, v5, v4, vp5, vp4,
                   rho, J_theta, J_tip)


@_njit
def _arm1_pose_rigid_into(g, t1, t2, t3, rho, J_theta):
    """F_1(theta_1, 0) (3) into rho and J_1theta(theta_1, 0) (3, 3) into J_theta.

    Eq. (6) of the rigid arm 1 (:func:`drake_flexloop.model.kinematics.arm1_pose_rigid`): :func:`_arm_pose_into`
    on arm 1's row at zero tips, where a link's tip-frame x and stator length enter only as their sum, the rigid
    length L of ``g`` (:func:`arm_geometry`). rad, m.
    """
    J_tip = np.empty((3, 4))
    _arm_pose_into(g[_J1X], g[_J1Y], 1.0, g[_L1], 0.0, g[_L2], 0.0, g[_XP], t1, t2, t3, 0.0, 0.0, 0.0, 0.0,
                   rho, J_theta, J_tip)


@_njit
def arm_poses_from_tips_into(theta, tips, tip_x, s_len, xP, LP, j1, j6, rho, J_theta, J_tip):
    """Eq. (6) of both arms from their link tips: F_i(theta_i, q_ie) into ``rho`` (2, 3), J_itheta into
    ``J_theta`` (2, 3, 3) and J_i,tip = d F_i / d tips_i into ``J_tip`` (2, 3, 4), so that J_ie = J_i,tip Psi_i.

    ``theta`` (6, rad); ``tips`` (2, 4): arm 1 ``[v_1(l), v_2(l), v_1'(l), v_2'(l)]``, arm 2 ``[v_4(l), v_5(l),
    v_4'(l), v_5'(l)]`` (m, rad), the columns of J_tip in the same order. :func:`_arm_pose_into` arm by arm
    (``ARM_SIGN``, ``ARM_BODIES``, ``ARM_JOINTS``, ``ARM_TIP_COLUMNS``); ``tip_x``, ``s_len`` (5) the bodies'
    tip-frame x and stator lengths, ``xP``, ``LP`` the payload's mass-centre offset and length, ``j1``, ``j6``
    the ground joints (m). Any scalar type.
    """
    for i in range(N_ARMS):
        a, b = ARM_BODIES[i, 0], ARM_BODIES[i, 1]
        ka, kb = ARM_TIP_COLUMNS[i, 0], ARM_TIP_COLUMNS[i, 1]
        bx, by, dP = j1[0], j1[1], xP
        if i == 1:
            bx, by, dP = j6[0], j6[1], LP - xP
        _arm_pose_into(bx, by, ARM_SIGN[i], tip_x[a], s_len[a], tip_x[b], s_len[b], dP, theta[ARM_JOINTS[i, 0]],
                       theta[ARM_JOINTS[i, 1]], theta[ARM_JOINTS[i, 2]], tips[i, ka], tips[i, kb], tips[i, 2 + ka],
                       tips[i, 2 + kb], rho[i], J_theta[i], J_tip[i])


@_njit
def rest_arm_jacobians_into(theta, tip_x, s_len, xP, LP, j1, j6, rho, J_theta, J_tip):
    """:func:`arm_poses_from_tips_into` with the links undeformed (zero tips): F_i(theta_i, 0), J_itheta and
    J_i,tip at the joint angles theta (6, rad). Any scalar type."""
    tips = np.zeros((N_ARMS, 4))
    arm_poses_from_tips_into(theta, tips, tip_x, s_len, xP, LP, j1, j6, rho, J_theta, J_tip)


def tip_geometry(rig: Rig):
    """The rig's lengths :func:`arm_poses_from_tips_into` reads: ``(tip_x, stator_length, x_P, L_P, j_1, j_6)``
    (m): the bodies' tip-frame x and stator lengths (5 each), the payload's mass-centre offset and length, the
    ground joints 1 and 6 (2 each)."""
    return (np.ascontiguousarray(rig.tip_x, dtype=float), np.ascontiguousarray(rig.stator_length, dtype=float),
            float(rig.payload_com), float(rig.payload_length), np.asarray(rig.joint1_position, dtype=float),
            np.asarray(rig.joint6_position, dtype=float))


def tip_maps(rig: Rig):
    """(Psi_1, Psi_2): the (4, 2N) maps from q_1e and q_2e to each arm's link tips.

    ``[v_a(l), v_b(l), v_a'(l), v_b'(l)] = Psi_i q_ie`` for the links a, b of
    arm i (B1, B2 and B4, B5): tip deflections (m) and slopes (rad) of the
    shape functions, the ``tips`` of :func:`arm_poses_from_tips_into`. Callers that evaluate often compute
    them once and pass them on.
    """
    N = rig.N
    maps = []
    for a, b in ((0, 1), (3, 4)):
        P = np.zeros((4, 2 * N))
        P[0, :N] = rig.psi_tip[a]
        P[1, N:] = rig.psi_tip[b]
        P[2, :N] = rig.dpsi_tip[a]
        P[3, N:] = rig.dpsi_tip[b]
        maps.append(np.ascontiguousarray(P))
    return tuple(maps)


# ---------------------------------------------------------------------------
# Rigid inverse kinematics
# ---------------------------------------------------------------------------

#: Smallest |sin| of an elbow angle accepted before a pose counts as singular.
SINGULAR_SIN_TOL = 1e-4

#: Status of :func:`rigid_ik_beta` and :func:`arm_ik_into`.
IK_OK, IK_UNREACHABLE, IK_SINGULAR = 0, 1, 2

#: Slots of one arm's row of :func:`arm_table`: its ground joint (2), s ell of its two bodies and of the payload
#: from the ground (3), the elbow side (1: 1.0 right of base -> wrist); rows of ``ARM_STRIDE`` entries.
_A_BASE, _A_SELL, _A_ELBOW, ARM_STRIDE = 0, 2, 5, 6

#: ``theta_i = ARM_JOINT_MAP[i] beta_i``: each arm's joint angles from its absolute angles listed from its
#: ground (arm 1: beta_1, beta_2, beta_3 to theta_1, theta_2, theta_3; arm 2: beta_5, beta_4, beta_3 to
#: theta_4 = beta_4 - beta_3, theta_5 = beta_5 - beta_4, theta_6 = -beta_5; docs/model.md section 2).
ARM_JOINT_MAP = np.array([
    [[1.0, 0.0, 0.0], [-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]],
    [[0.0, 1.0, -1.0], [1.0, -1.0, 0.0], [-1.0, 0.0, 0.0]],
])


def arm_table(rig: Rig) -> np.ndarray:
    """Each arm's rigid geometry as the inverse kinematics reads it: (N_ARMS * ARM_STRIDE,) floats.

    Row i (arm i + 1, listed from its ground joint): the ground joint's position (m), ``s ell`` of its two
    bodies and of the payload's mass centre from the wrist (m; ``s = +1`` for arm 1 from joint 1, ``-1`` for
    arm 2 from joint 6: ``(L_1, L_2, x_P)`` and ``-(L_5, L_4, L_P - x_P)``), and the elbow side (1.0: the elbow
    right of the line base -> wrist; the model file's "outward" for arm 1, "inward" for arm 2). The first
    entries of :func:`~drake_flexloop.model.task_space.task_space_parameters`.
    """
    L, x_P, L_P = rig.body_length, rig.payload_com, rig.payload_length
    out1, out2 = rig.elbow_outward
    rows = [
        [rig.joint1_position[0], rig.joint1_position[1], L[0], L[1], x_P, 1.0 if out1 else 0.0],
        [rig.joint6_position[0], rig.joint6_position[1], -L[4], -L[3], -(L_P - x_P), 0.0 if out2 else 1.0],
    ]
    return np.ascontiguousarray(np.array(rows, dtype=float).ravel())


@_njit
def _two_link_into(bx, by, wx, wy, L1, L2, right, out, k):
    """Planar two-link IK from the base (bx, by) to the wrist (wx, wy): the two links' absolute angles into
    ``out[k], out[k + 1]``; the elbow right of base -> wrist if ``right`` > 0.5. Returns an IK status; when the
    wrist is out of reach, the base-to-wrist distance (m) is in ``out[k]``."""
    dx = wx - bx
    dy = wy - by
    r = np.sqrt(dx * dx + dy * dy)
    if r > L1 + L2 or r < abs(L1 - L2):
        out[k] = r
        return IK_UNREACHABLE
    cg = (r * r - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if cg > 1.0:  # rounding at the reach limits only (checked above)
        cg = 1.0 + 0.0 * cg
    if cg < -1.0:
        cg = -1.0 + 0.0 * cg
    sg = np.sqrt(1.0 - cg * cg)
    if sg < SINGULAR_SIN_TOL:
        out[k] = sg
        return IK_SINGULAR
    if right < 0.5:
        sg = -sg
    # gamma > 0 turns the first link clockwise from base -> wrist: the elbow right of that line
    gamma = np.arctan2(sg, cg)
    b1 = np.arctan2(dy, dx) - np.arctan2(L2 * np.sin(gamma), L1 + L2 * np.cos(gamma))
    out[k] = b1
    out[k + 1] = b1 + gamma
    return IK_OK


@_njit
def arm_ik_into(kt, i, rho, c3, s3, beta_i):
    """The rigid inverse kinematics of arm ``i`` (0 or 1) into ``beta_i`` (3): the absolute angles of its two
    bodies from the ground and ``beta_3 = rho[2] + pi``, whose cosine and sine are ``c3``, ``s3``. ``kt`` is
    :func:`arm_table` (or a table that starts with it). Returns an IK status; on :data:`IK_UNREACHABLE`
    ``beta_i[0]`` is the base-to-wrist distance (m), on :data:`IK_SINGULAR` the elbow's |sin|. Any scalar type."""
    row = ARM_STRIDE * i
    sl_a = kt[row + _A_SELL]
    # the wrist: rho less the payload's s ell e(beta_3)
    wx = rho[0] - kt[row + _A_SELL + 2] * c3
    wy = rho[1] - kt[row + _A_SELL + 2] * s3
    status = _two_link_into(kt[row + _A_BASE], kt[row + _A_BASE + 1], wx, wy, abs(sl_a),
                            abs(kt[row + _A_SELL + 1]), kt[row + _A_ELBOW], beta_i, 0)
    if status != IK_OK:
        return status
    # an arm listed with s = -1 points its bodies back towards its ground
    if sl_a < 0.0:
        beta_i[0] = beta_i[0] + np.pi
        beta_i[1] = beta_i[1] + np.pi
    beta_i[2] = rho[2] + np.pi
    return IK_OK


@_njit
def rigid_ik_beta(kt, rho, beta):
    """The rigid inverse kinematics theta_i = F_ri^-1(rho) as absolute angles: ``beta`` (2, 3) [arm 1: beta_1,
    beta_2, beta_3; arm 2: beta_5, beta_4, beta_3] with beta_3 = phi + pi, for the payload pose ``rho`` (3:
    m, m, rad); ``kt`` is :func:`arm_table` or a table that starts with it (the task-space parameters).
    Returns :data:`IK_OK`, or the first failing arm's :data:`IK_UNREACHABLE` or :data:`IK_SINGULAR` (an arm
    straight or folded). Any scalar type (closed form: exact derivatives)."""
    b3 = rho[2] + np.pi
    c3 = np.cos(b3)
    s3 = np.sin(b3)
    for i in range(N_ARMS):
        status = arm_ik_into(kt, i, rho, c3, s3, beta[i])
        if status != IK_OK:
            return status
    return IK_OK


@_njit
def theta_from_beta_into(beta, theta):
    """Joint angles theta (6, rad, wrapped to (-pi, pi]) of the absolute angles ``beta`` (2, 3) of
    :func:`rigid_ik_beta`: ``theta_i = ARM_JOINT_MAP[i] beta_i``. Any scalar type."""
    for i in range(N_ARMS):
        for r in range(3):
            acc = 0.0
            for j in range(3):
                P = ARM_JOINT_MAP[i, r, j]
                if P != 0.0:
                    acc = acc + P * beta[i, j]
            theta[3 * i + r] = _wrap(acc)


@_njit
def rigid_arm_poses_into(g, theta, F, J):
    """F_i(theta_i, 0) (k, 2, 3) into ``F`` and J_itheta(theta_i, 0) (k, 2, 3, 3) into ``J`` of eq. (6) at each
    row of the joint angles ``theta`` (k, 6): ``_arm1_pose_rigid_into`` and ``_arm2_pose_from_tips_into`` at
    zero tip deflection, point by point. ``g`` is :func:`arm_geometry`; m, rad. Any scalar type."""
    J_tip = np.empty((3, 4))
    for r in range(theta.shape[0]):
        _arm1_pose_rigid_into(g, theta[r, 0], theta[r, 1], theta[r, 2], F[r, 0], J[r, 0])
        _arm2_pose_from_tips_into(g, theta[r, 3], theta[r, 4], theta[r, 5], 0.0, 0.0, 0.0, 0.0, F[r, 1], J[r, 1],
                                  J_tip)
