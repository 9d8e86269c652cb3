"""The full flexible loop's dynamics as kernels: eq. (2) of the cut chain, constraint (14), Lilly-Orin.

:func:`_assemble` is the one source of M(q), f_non(q, qdot), J_c, Jdot_c qdot
and the closure residual g (eqs. 2, 14), over the flat arrays of
:class:`~drake_flexloop.model.rig.Rig` (:func:`kernel_arguments`). It is a
kernel of :mod:`drake_flexloop.model.kernels`: compiled, it is the float truth
plant (:class:`FastDynamics`, a derivative evaluation in microseconds), its
implicit stepper and the compiled loop; its generic form runs the same source
on AutoDiffXd (:mod:`drake_flexloop.model.dynamics` applies either). The
energies (:func:`_kinetic_energy_kernel`, :func:`_elastic_energy_kernel`,
:func:`_energy_kernel`) are kernels on top of it. Without numba the kernels
run as Python.

Eq. (6) on the cut chain at a deformed configuration (F_1, F_2, their
Jacobians over the padded coordinates, biases and the closure residual) is the
kernel :func:`_cut_chain_arms`, which :func:`_assemble` calls and
:func:`drake_flexloop.model.kinematics.arm_kinematics` applies (compiled for
floats, generic for AutoDiffXd).

The module also holds the design plant's compiled maps of eq. (46) and the
payload poses (float only).
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.model.rig import Rig

from drake_flexloop.model.kernels import HAVE_NUMBA
from drake_flexloop.model.kernels import kernel as _njit
from drake_flexloop.model.kernels import wrap as _wrap
from drake_flexloop.model.kinematics_kernel import (arm_poses_from_tips_into, rest_arm_jacobians_into,
                                                    tip_geometry, tip_maps)
from drake_flexloop.model.lilly_orin import _inv3, lilly_orin_from


@_njit
def _mv(A, x):
    """A x by loops: at the kernels' sizes (3 to 14) numba's BLAS call costs more than the arithmetic."""
    m, k = A.shape
    y = np.empty(m)
    for i in range(m):
        acc = 0.0
        for j in range(k):
            acc += A[i, j] * x[j]
        y[i] = acc
    return y


@_njit
def _mtv(A, x):
    """A^T x by loops (see :func:`_mv`)."""
    m, k = A.shape
    y = np.zeros(k)
    for i in range(m):
        xi = x[i]
        for j in range(k):
            y[j] += A[i, j] * xi
    return y


@_njit
def _mm(A, B):
    """A B by loops (see :func:`_mv`)."""
    m, k = A.shape
    n = B.shape[1]
    C = np.zeros((m, n))
    for i in range(m):
        for p in range(k):
            a = A[i, p]
            for j in range(n):
                C[i, j] += a * B[p, j]
    return C



__all__ = ["HAVE_NUMBA", "FastDynamics", "kernel_arguments", "rest_arm_jacobians", "tip_maps", "flexible_modes_maps", "flexible_modes_joints", "modal_rates", "closure_force", "payload_poses"]


def check_shapes(function: str, **arrays) -> None:
    """Raise ValueError unless each named array has its expected shape: ``name=(array, shape)``.

    The compiled kernels do not bound-check (numba's default), so their public wrappers check the shapes
    of what they are given, once per call (a few tenths of a microsecond).
    """
    for name, (a, shape) in arrays.items():
        got = np.shape(a)
        if got != tuple(shape):
            raise ValueError(f"{function}: {name} has shape {got}; valid: {tuple(shape)}")


@_njit
def _link_coordinates(qp, qdp, N):
    """(Q, Qd) (5, N): each body's elastic coordinates and rates, read from the padded q and qdot."""
    Q = np.zeros((5, N))
    Qd = np.zeros((5, N))
    for b in range(5):
        for i in range(N):
            Q[b, i] = qp[6 + b * N + i]
            Qd[b, i] = qdp[6 + b * N + i]
    return Q, Qd


@_njit
def _tip_values(Q, Qd, psi_tip, dpsi_tip, b, N):
    """Tip deflection v(l), slope v'(l) and slope rate of body b from its elastic coordinates."""
    v = 0.0
    vp = 0.0
    vpd = 0.0
    for i in range(N):
        v += Q[b, i] * psi_tip[b, i]
        vp += Q[b, i] * dpsi_tip[b, i]
        vpd += Qd[b, i] * dpsi_tip[b, i]
    return v, vp, vpd


@_njit
def _point(Jp, ap, c, s, bd, Arow, col0, N, r0, r1, rq, rqq0, rqq1, u0, Qd_b, J, a):
    """World-frame Jacobian J (2, npad) and bias a (2,) of a body point.

    Body-frame position r = (r0, r1) with dr/dq_b = rq (2, N) and second-order
    term rqq; the point moves as u0 * (inboard joint) + R(beta) r.
    """
    npad = Arow.shape[0]
    W0 = c * r0 - s * r1
    W1 = s * r0 + c * r1
    # S W = (-W1, W0)
    for k in range(npad):
        J[0, k] = u0 * Jp[0, k] - W1 * Arow[k]
        J[1, k] = u0 * Jp[1, k] + W0 * Arow[k]
    t0 = 0.0
    t1 = 0.0
    for i in range(N):
        g0 = c * rq[0, i] - s * rq[1, i]
        g1 = s * rq[0, i] + c * rq[1, i]
        J[0, col0 + i] += g0
        J[1, col0 + i] += g1
        t0 += g0 * Qd_b[i]
        t1 += g1 * Qd_b[i]
    bd2 = bd * bd
    a[0] = u0 * ap[0] - W0 * bd2 + 2.0 * bd * (-t1) + (c * rqq0 - s * rqq1)
    a[1] = u0 * ap[1] - W1 * bd2 + 2.0 * bd * t0 + (s * rqq0 + c * rqq1)


@_njit
def _add_point_mass(Mp, fp, m, J, a, hi, live, Arow, col0, n_own):
    """Mp += m J^T J and fp -= m J^T a for one translating mass point.

    Only the columns below ``hi`` can be nonzero in J (the body's chain and
    its own elastic columns come first in the padded coordinates); the
    others would add exact zeros. Of those, a row k of m J^T J is added only
    where column k of J can be nonzero by structure: the inboard joint's
    columns ``live``, the body angle's row ``Arow`` and the point's own
    elastic columns ``col0 .. col0 + n_own`` (a decision on parameters and
    sparsity, never on a state's values, so that a derivative carried by an
    entry whose value happens to be zero is kept).
    """
    for k in range(hi):
        fp[k] -= m * (J[0, k] * a[0] + J[1, k] * a[1])
        if m != 0.0 and (live[k] or Arow[k] != 0.0 or (k >= col0 and k < col0 + n_own)):
            mk0 = m * J[0, k]
            mk1 = m * J[1, k]
            for l in range(hi):
                Mp[k, l] += mk0 * J[0, l] + mk1 * J[1, l]


@_njit
def _link_points(Mp, fp, Jp, ap, c, s, bd, Arow, col0, N, lux, lupsi, lu0, lw, Q_b, Qd_b, C, d, c0, c1, hi,
                 live):
    """Mp += sum_p w_p J_p^T J_p and fp -= sum_p w_p J_p^T a_p over a link's mass points.

    A point at body-frame (x_p, v(x_p)) with v = psi_p . q_b moves with
    J_p = u0_p [Jp] + (-W_1, W_0) A_b + R (0, psi_p) on the link's columns and
    bias a_p = u0_p ap - W bd^2 + 2 bd S R (0, psi_p . qdot_b), W = R r_p
    (:func:`_point` with no second-order term). Both are assembled through
    the (3 + N) coefficients of each row on B = [Jp_x, Jp_y, A_b, e_col0..];
    a column m of B^T T is added where B's column can be nonzero by structure
    (``live``: the inboard joint's columns, or the body angle's row).
    """
    npad = Mp.shape[0]
    nc = 3 + N
    C[:, :] = 0.0
    d[:] = 0.0
    P = lw.shape[0]
    bd2 = bd * bd
    for p in range(P):
        w = lw[p]
        if w == 0.0:
            continue
        defl = 0.0
        for i in range(N):
            defl += lupsi[p, i] * Q_b[i]
        r0 = lux[p]
        W0 = c * r0 - s * defl
        W1 = s * r0 + c * defl
        u0 = lu0[p]
        t0 = 0.0
        t1 = 0.0
        c0[0] = u0
        c0[1] = 0.0
        c0[2] = -W1
        c1[0] = 0.0
        c1[1] = u0
        c1[2] = W0
        for i in range(N):
            g0 = -s * lupsi[p, i]
            g1 = c * lupsi[p, i]
            c0[3 + i] = g0
            c1[3 + i] = g1
            t0 += g0 * Qd_b[i]
            t1 += g1 * Qd_b[i]
        a0 = u0 * ap[0] - W0 * bd2 + 2.0 * bd * (-t1)
        a1 = u0 * ap[1] - W1 * bd2 + 2.0 * bd * t0
        for k in range(nc):
            d[k] += w * (c0[k] * a0 + c1[k] * a1)
            wk0 = w * c0[k]
            wk1 = w * c1[k]
            for l in range(nc):
                C[k, l] += wk0 * c0[l] + wk1 * c1[l]
    # T = C B (nc, npad): rows 0..2 of B are dense, rows 3.. are unit columns;
    # only the columns below hi can be nonzero
    T = np.zeros((nc, npad))
    for k in range(nc):
        for m in range(hi):
            T[k, m] = C[k, 0] * Jp[0, m] + C[k, 1] * Jp[1, m] + C[k, 2] * Arow[m]
        for i in range(N):
            T[k, col0 + i] += C[k, 3 + i]
    # Mp += B^T T, fp -= B^T d
    for m in range(hi):
        b0 = Jp[0, m]
        b1 = Jp[1, m]
        b2 = Arow[m]
        fp[m] -= b0 * d[0] + b1 * d[1] + b2 * d[2]
        if live[m] or b2 != 0.0:
            for l in range(hi):
                Mp[m, l] += b0 * T[0, l] + b1 * T[1, l] + b2 * T[2, l]
    for i in range(N):
        fp[col0 + i] -= d[3 + i]
        for l in range(hi):
            Mp[col0 + i, l] += T[3 + i, l]


@_njit
def _tip_rq(rq, x, sv, cv, psi, dpsi, N):
    """d r / d q_b of a point at distance x along a tip frame rotated by v' (cos cv, sin sv)."""
    for i in range(N):
        rq[0, i] = -x * sv * dpsi[i]
        rq[1, i] = psi[i] + x * cv * dpsi[i]


@_njit(inline=True)
def _tip_frame_point(Jp, ap, c, s, bd, Arow, col0, N, X, x, v, cv, sv, vpd, psi, dpsi, u0, Qd_b, rq, J, a):
    """World-frame Jacobian J (2, npad) and bias a (2,) of the point at distance x along body b's tip frame.

    The tip frame sits at the link tip (X, v) of the body frame and is turned by the tip slope v' (cos cv,
    sin sv): the point is r = (X + x cos v', v + x sin v') with dr/dq_b of :func:`_tip_rq` and second-order term
    -x v'dot^2 (cos v', sin v'), moving as u0 * (inboard joint: Jp, ap) + R(beta_b) r (:func:`_point`); eq. (6)'s
    step from a body's inboard joint to its outboard joint (x = l_s) and its stator's mass centre. Returns
    (r_0, r_1), m. Inlined into its compiled callers (it is called twice per body in the mass loop of
    :func:`_assemble`).
    """
    _tip_rq(rq, x, sv, cv, psi, dpsi, N)
    r0 = X + x * cv
    r1 = v + x * sv
    _point(Jp, ap, c, s, bd, Arow, col0, N, r0, r1, rq, -x * vpd * vpd * cv, -x * vpd * vpd * sv, u0, Qd_b, J, a)
    return r0, r1


@_njit(inline=True)
def _chain_step(p, Jp, ap, c, s, bd, Arow, col0, N, X, x, v, cv, sv, vpd, psi, dpsi, Qd_b, rq, J, a):
    """Eq. (6)'s step outward through body b: ``p_{b+1} = p_b + R(beta_b) d_b`` (m) and the outboard joint's
    Jacobian and bias into ``Jp`` (2, npad), ``ap`` (2), from the inboard joint's in the same arrays.

    d_b = (X + x cos v', v + x sin v') is the outboard joint on the tip frame, x = l_s
    (:func:`_tip_frame_point`); ``J``, ``a``, ``rq`` are scratch. The one walk of arm 1 from joint 1: the
    mass loop of :func:`_assemble` and :func:`_cut_chain_arms_into` both advance by it.
    """
    r0, r1 = _tip_frame_point(Jp, ap, c, s, bd, Arow, col0, N, X, x, v, cv, sv, vpd, psi, dpsi, 1.0, Qd_b, rq, J, a)
    Jp[:, :] = J
    ap[:] = a
    p[0] += c * r0 - s * r1
    p[1] += s * r0 + c * r1


@_njit
def _cut_chain_arms(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j1, j6, xP, LP, qp, qdp):
    """Eq. (6) on the cut chain at the padded coordinates and rates (qp, qdp): (rho1, rho2, g, J1, J2, a1, a2).

    ``rho1 = F_1(theta_1, q_1e)`` walks from joint 1 through B1, B2 (``p_{b+1} = p_b + R(beta_b) d_b``, d_b to
    the outboard joint along the tip frame, :func:`_tip_frame_point`) to the payload mass centre
    ``p_3 + R(beta_3) (x_P, 0)``; ``rho2 = F_2(theta_2, q_2e)`` walks back from joint 6 with the backward angles
    ``A_back qp``: ``j_6 - R d_5 - R d_4 - R(beta_3') (L_P - x_P, 0)``; ``phi = beta_3 - pi`` wrapped (m, m, rad).
    J1, J2 (3, npad) are their Jacobians over the padded coordinates, a1, a2 (3) their biases Jdot qdot
    (m/s^2, rad/s^2); g = F_1 - F_2 is the closure residual (eqs. 1, 14) with the angle wrapped once,
    ``wrap(beta_3 - beta_3')``. Any scalar type. :func:`_cut_chain_arms_into` with arrays of its own;
    :func:`_assemble` calls that with its scratch.
    """
    npad = qp.shape[0]
    Q, Qd = _link_coordinates(qp, qdp, N)
    rho1 = np.empty(3)
    rho2 = np.empty(3)
    g = np.empty(3)
    J1 = np.zeros((3, npad))
    J2 = np.zeros((3, npad))
    a1 = np.zeros(3)
    a2 = np.zeros(3)
    _cut_chain_arms_into(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j1, j6, xP, LP, qp, qdp, Q, Qd,
                         _mv(A, qp), _mv(A, qdp), np.zeros((2, npad)), np.zeros(2), np.zeros((2, npad)), np.zeros(2),
                         np.zeros((2, N)), rho1, rho2, g, J1, J2, a1, a2)
    return rho1, rho2, g, J1, J2, a1, a2


@_njit
def _cut_chain_arms_into(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j1, j6, xP, LP, qp, qdp, Q, Qd, beta, bdot,
                         Jp, ap, J, a, rq, rho1, rho2, g, J1, J2, a1, a2):
    """:func:`_cut_chain_arms` into caller-owned arrays: rho1, rho2, g (3), J1, J2 (3, npad), a1, a2 (3).

    ``Q``, ``Qd`` (5, N) are qp, qdp per body, ``beta``, ``bdot`` (5) = A qp, A qdp; ``Jp``, ``J`` (2, npad),
    ``ap``, ``a`` (2) and ``rq`` (2, N) are scratch. Arm 1 from joint 1 to joint 3 through B1, B2
    (:func:`_chain_step`), then :func:`_cut_chain_from_joint3_into`. Any scalar type.
    """
    Jp[:, :] = 0.0
    ap[:] = 0.0
    p = np.empty(2)  # scratch of the state's scalar type (not a copy of the float parameter)
    p[0] = j1[0]
    p[1] = j1[1]
    for b in range(2):
        c = np.cos(beta[b])
        s = np.sin(beta[b])
        v, vp, vpd = _tip_values(Q, Qd, psi_tip, dpsi_tip, b, N)
        _chain_step(p, Jp, ap, c, s, bdot[b], A[b], 6 + b * N, N, tip_x[b], s_len[b], v, np.cos(vp), np.sin(vp),
                    vpd, psi_tip[b], dpsi_tip[b], Qd[b], rq, J, a)
    _cut_chain_from_joint3_into(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j6, xP, LP, qp, qdp, Q, Qd, beta,
                                bdot, p, Jp, ap, J, a, rq, rho1, rho2, g, J1, J2, a1, a2)


@_njit
def _cut_chain_from_joint3_into(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j6, xP, LP, qp, qdp, Q, Qd, beta,
                                bdot, p3, J3, a3, J, a, rq, rho1, rho2, g, J1, J2, a1, a2):
    """Eq. (6) on the cut chain from arm 1's joint 3: the payload step of arm 1, arm 2 and the closure residual.

    ``p3`` (2), ``J3`` (2, npad), ``a3`` (2): joint 3's position, Jacobian and bias, reached from joint 1 by
    :func:`_chain_step` through B1, B2 (in :func:`_cut_chain_arms_into`, or in the mass loop of
    :func:`_assemble`, which walks the same steps). F_1 is the payload mass centre
    ``p_3 + R(beta_3) (x_P, 0)``; F_2 walks back from joint 6 with the backward angles ``A_back qp``:
    ``j_6 - R d_5 - R d_4 - R(beta_3') (L_P - x_P, 0)``; g = F_1 - F_2 with the angle wrapped once. Outputs as
    :func:`_cut_chain_arms_into`; ``J``, ``a``, ``rq`` are scratch. Any scalar type.
    """
    npad = qp.shape[0]
    J2[:, :] = 0.0
    a2[:] = 0.0
    a1[2] = 0.0
    # ---- arm 1: the payload mass centre = joint 3 + R(beta_3) (x_P, 0)
    c = np.cos(beta[2])
    s = np.sin(beta[2])
    rq[:, :] = 0.0
    _point(J3, a3, c, s, bdot[2], A[2], 6 + 2 * N, N, xP, 0.0, rq, 0.0, 0.0, 1.0, Qd[2], J, a)
    J1[0:2, :] = J
    J1[2, :] = A[2]
    a1[0:2] = a
    rho1[0] = p3[0] + c * xP
    rho1[1] = p3[1] + s * xP
    rho1[2] = _wrap(beta[2] - np.pi)
    # ---- arm 2 backwards from joint 6
    zeroJ = np.zeros((2, npad))
    zero2 = np.zeros(2)
    pos2 = np.empty(2)
    pos2[0] = j6[0]
    pos2[1] = j6[1]
    beta_b = _mv(A_back, qp)
    bdot_b = _mv(A_back, qdp)
    for b in (2, 3, 4):
        c = np.cos(beta_b[b])
        s = np.sin(beta_b[b])
        col0 = 6 + b * N
        if b == 2:
            rq[:, :] = 0.0
            r0 = LP - xP
            r1 = 0.0
            _point(zeroJ, zero2, c, s, bdot_b[b], A_back[b], col0, N, r0, r1, rq, 0.0, 0.0, 0.0, Qd[b], J, a)
        else:
            v, vp, vpd = _tip_values(Q, Qd, psi_tip, dpsi_tip, b, N)
            r0, r1 = _tip_frame_point(zeroJ, zero2, c, s, bdot_b[b], A_back[b], col0, N, tip_x[b], s_len[b], v,
                                      np.cos(vp), np.sin(vp), vpd, psi_tip[b], dpsi_tip[b], 0.0, Qd[b], rq, J, a)
        J2[0:2, :] -= J
        a2[0:2] -= a
        pos2[0] -= c * r0 - s * r1
        pos2[1] -= s * r0 + c * r1
    J2[2, :] = A_back[2]
    rho2[0] = pos2[0]
    rho2[1] = pos2[1]
    rho2[2] = _wrap(beta_b[2] - np.pi)
    g[0] = rho1[0] - pos2[0]
    g[1] = rho1[1] - pos2[1]
    g[2] = _wrap(beta[2] - beta_b[2])


@_njit
def _assemble(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
              lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
              Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau):
    """The terms of eq. (2) under constraint (14) at (q, qdot, tau): (M, f, J_c, Jdot_c qdot, g, gdot).

    M (n, n) mass matrix with the motor inertias, f (n) the generalised force
    (tau, velocity terms, -K_ee q_e - D_ee qdot_e), J_c (3, n) the closure
    Jacobian, its bias, the closure residual g = F_1 - F_2 and gdot = J_c qdot.
    """
    n = q.shape[0]
    npad = 6 + 5 * N
    qp = np.zeros(npad)
    qdp = np.zeros(npad)
    for k in range(n):
        qp[keep[k]] = q[k]
        qdp[keep[k]] = qd[k]
    Q, Qd = _link_coordinates(qp, qdp, N)
    beta = _mv(A, qp)
    bdot = _mv(A, qdp)
    Mp = np.zeros((npad, npad))
    fp = np.zeros(npad)
    Jp = np.zeros((2, npad))
    ap = np.zeros(2)
    J = np.zeros((2, npad))
    a = np.zeros(2)
    rq = np.zeros((2, N))
    P = lw.shape[1]
    Cb = np.zeros((3 + N, 3 + N))
    db = np.zeros(3 + N)
    c0 = np.zeros(3 + N)
    c1 = np.zeros(3 + N)
    # live[k]: column k of the inboard joint's Jacobian Jp can be nonzero (structure, not values)
    live = np.zeros(npad, dtype=np.bool_)
    has_points = np.zeros(5, dtype=np.bool_)
    for b in range(5):
        for p in range(P):
            if lw[b, p] != 0.0:
                has_points[b] = True
    # arm 1's walk from joint 1 (eq. 6): p, Jp, ap at the inboard joint of body b; joint 3's kept for the closure
    p = np.empty(2)  # scratch of the state's scalar type (not a copy of the float parameter)
    p[0] = j1[0]
    p[1] = j1[1]
    p3 = np.empty(2)
    J3 = np.empty((2, npad))
    a3 = np.empty(2)
    for b in range(5):
        if b == 2:
            p3[:] = p
            J3[:, :] = Jp
            a3[:] = ap
        c = np.cos(beta[b])
        s = np.sin(beta[b])
        bd = bdot[b]
        col0 = 6 + b * N
        Arow = A[b]
        v, vp, vpd = _tip_values(Q, Qd, psi_tip, dpsi_tip, b, N)
        cv = np.cos(vp)
        sv = np.sin(vp)
        # the columns this body's points can move with (the inboard point's,
        # the body angle's and tip angle's rows, its own elastic columns) all
        # lie below hi
        hi = col0 + N
        for k in range(col0 + N, npad):
            if live[k] or Arow[k] != 0.0 or A_tip[b, k] != 0.0:
                hi = k + 1
        # rotor mass centre (rigid in the body frame)
        rq[:, :] = 0.0
        _point(Jp, ap, c, s, bd, Arow, col0, N, rotor_com[b], 0.0, rq, 0.0, 0.0, 1.0, Qd[b], J, a)
        _add_point_mass(Mp, fp, rotor_m[b], J, a, hi, live, Arow, col0, 0)
        # link virtual mass points: each point's Jacobian is a combination of
        # the rows B = [Jp_x, Jp_y, A_b, e_(col0+i)] (the inboard joint's point
        # Jacobian, the body angle's row, the link's own elastic columns), so
        # sum_p w J^T J = B^T C B and sum_p w J^T a = B^T d with C, d of size
        # 3 + N accumulated over the points: O(N^2) per point, not O(npad^2).
        if has_points[b]:
            _link_points(Mp, fp, Jp, ap, c, s, bd, Arow, col0, N, lux[b], lupsi[b], lu0[b], lw[b],
                         Q[b], Qd[b], Cb, db, c0, c1, hi, live)
        # stator mass centre on the tip frame axis
        if st_m[b] > 0.0:
            _tip_frame_point(Jp, ap, c, s, bd, Arow, col0, N, tip_x[b], st_com[b], v, cv, sv, vpd, psi_tip[b],
                             dpsi_tip[b], 1.0, Qd[b], rq, J, a)
            _add_point_mass(Mp, fp, st_m[b], J, a, hi, live, Arow, col0, N)
        # rotational inertia: rotor at beta_b, stator at the tip-frame angle
        for k in range(hi):
            rk = rotor_J[b] * A[b, k]
            sk = st_J[b] * A_tip[b, k]
            if rk != 0.0 or sk != 0.0:
                for l in range(hi):
                    Mp[k, l] += rk * A[b, l] + sk * A_tip[b, l]
        # advance to the outboard joint: p_{b+1} = p_b + R d_b
        _chain_step(p, Jp, ap, c, s, bd, Arow, col0, N, tip_x[b], s_len[b], v, cv, sv, vpd, psi_tip[b], dpsi_tip[b],
                    Qd[b], rq, J, a)
        for k in range(npad):
            if Arow[k] != 0.0:
                live[k] = True
        for i in range(N):
            live[col0 + i] = True
    # ---- eq. (6) from joint 3 (the walk above) and through arm 2: J1, J2, their biases and the closure residual
    J1 = np.empty((3, npad))
    J2 = np.empty((3, npad))
    a1 = np.empty(3)
    a2 = np.empty(3)
    g = np.empty(3)
    rho = np.empty((2, 3))
    _cut_chain_from_joint3_into(N, tip_x, s_len, psi_tip, dpsi_tip, A, A_back, j6, xP, LP, qp, qdp, Q, Qd, beta,
                                bdot, p3, J3, a3, J, a, rq, rho[0], rho[1], g, J1, J2, a1, a2)
    # ---- reduce to the true coordinates
    M = np.empty((n, n))
    f = np.empty(n)
    Jc = np.empty((3, n))
    for k in range(n):
        f[k] = fp[keep[k]]
        for l in range(n):
            M[k, l] = Mp[keep[k], keep[l]]
        for r in range(3):
            Jc[r, k] = J1[r, keep[k]] - J2[r, keep[k]]
    for k in range(6):
        M[k, k] += Im[k]
        f[k] += tau[k]
    if N > 0:
        qe = q[6:]
        qed = qd[6:]
        f[6:] -= _mv(Kee, qe) + _mv(Dee, qed)
    gdot = _mv(Jc, qd)
    Jdqd = a1 - a2
    return M, f, Jc, Jdqd, g, gdot


@_njit
def _kernel(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
            lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
            Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau, alpha):
    """Constrained accelerations: :func:`_assemble`, then Lilly-Orin (10-12): (qddot, lambda, g, gdot)."""
    M, f, Jc, Jdqd, g, gdot = _assemble(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                                        lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                                        Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau)
    qdd, lam = _lilly_orin_kernel(M, f, Jc, Jdqd, g, gdot, alpha)
    return qdd, lam, g, gdot


@_njit
def _add_quadratic(e, x, M, off):
    """``e + sum_ij x[off + i] M[i, j] x[off + j]``, accumulated entry by entry (any scalar type): twice the
    energy of a quadratic form, 1/2 qdot^T M qdot with ``off = 0``, 1/2 q_e^T K_ee q_e with ``off = 6``."""
    m = M.shape[0]
    for i in range(m):
        for j in range(m):
            e += x[off + i] * M[i, j] * x[off + j]
    return e


@_njit
def _kinetic_energy_kernel(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                           lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                           Kee, Dee, Im, j1, j6, xP, LP, q, qd):
    """Kinetic energy T = 1/2 qdot^T M(q) qdot (J), M of eq. (2) with the motor inertias (:func:`_assemble`).
    Any scalar type."""
    M = _assemble(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                  lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                  Kee, Dee, Im, j1, j6, xP, LP, q, qd, np.zeros(6))[0]
    return 0.5 * _add_quadratic(0.0, qd, M, 0)


@_njit
def _elastic_energy_kernel(Kee, q):
    """Elastic energy V = 1/2 q_e^T K_ee q_e (J) of q = [theta, q_e] (no gravity: the rig lies on a table)."""
    return 0.5 * _add_quadratic(0.0, q, Kee, 6)


@_njit
def _energy_kernel(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                   lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                   Kee, Dee, Im, j1, j6, xP, LP, q, qd):
    """Kinetic plus elastic energy (J): 1/2 qdot^T M(q) qdot (M of eq. 2 with the motor inertias, of
    :func:`_assemble`) + 1/2 q_e^T K_ee q_e, as one sum (:func:`_add_quadratic`). Any scalar type."""
    M = _assemble(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                  lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                  Kee, Dee, Im, j1, j6, xP, LP, q, qd, np.zeros(6))[0]
    return 0.5 * _add_quadratic(_add_quadratic(0.0, qd, M, 0), q, Kee, 6)


@_njit
def _cholesky(M):
    """Lower-triangular L with L L^T = M for a symmetric positive definite M (raises if it is not)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        acc = M[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            raise ValueError("mass matrix is not positive definite")
        d = np.sqrt(acc)
        L[j, j] = d
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / d
    return L


@_njit
def _chol_solve(L, B):
    """X = (L L^T)^-1 B for lower-triangular L, by two triangular sweeps (B is (n, k)).

    The sweeps run on the columns of B as contiguous rows of X^T, against
    the rows of L and of L^T, so every inner loop is a contiguous dot product.
    """
    n, k = B.shape
    XT = np.ascontiguousarray(B.T)
    LT = np.ascontiguousarray(L.T)
    for c in range(k):
        x = XT[c]
        for i in range(n):
            acc = x[i]
            Li = L[i]
            for j in range(i):
                acc -= Li[j] * x[j]
            x[i] = acc / Li[i]
        for i in range(n - 1, -1, -1):
            acc = x[i]
            Ui = LT[i]
            for j in range(i + 1, n):
                acc -= Ui[j] * x[j]
            x[i] = acc / Ui[i]
    return np.ascontiguousarray(XT.T)


@_njit
def _lilly_orin_factors(M, f, J, Jdv, g, gdot, alpha):
    """Lilly-Orin (:func:`lilly_orin_from`) for the generalised force f and the mass matrix M, compiled:
    (qddot, lambda, L, M^-1 J^T, S^-1), with the factors it computes on the way (the Cholesky factor L of M,
    M^-1 J^T and S^-1 = (J M^-1 J^T)^-1), which the implicit stepper's Jacobian reuses.
    """
    n = M.shape[0]
    L = _cholesky(M)
    # solve M X = [f, J^T]
    rhs = np.empty((n, 4))
    rhs[:, 0] = f
    rhs[:, 1:] = J.T
    X = _chol_solve(L, rhs)
    qdd_op = np.ascontiguousarray(X[:, 0])
    MinvJt = np.ascontiguousarray(X[:, 1:])
    qdd = np.empty(n)
    lam = np.empty(3)
    Sinv = lilly_orin_from(J, qdd_op, MinvJt, Jdv, g, gdot, alpha, qdd, lam)
    return qdd, lam, L, MinvJt, Sinv


@_njit
def _lilly_orin_kernel(M, f, J, Jdv, g, gdot, alpha):
    """Lilly-Orin (:func:`lilly_orin_from`) for f and M, compiled: (qddot, lambda), the per-evaluation path
    of the truth plant (M^-1 [f, J^T] by sweeps of the Cholesky factor, without keeping the factors)."""
    n = M.shape[0]
    L = _cholesky(M)
    # X (4, n): the rows of M^-1 [f, J^T]^T, each by a forward and a backward sweep
    X = np.empty((4, n))
    for i in range(n):
        X[0, i] = f[i]
        for r in range(3):
            X[1 + r, i] = J[r, i]
    for c in range(4):
        x = X[c]
        for i in range(n):
            acc = x[i]
            for j in range(i):
                acc -= L[i, j] * x[j]
            x[i] = acc / L[i, i]
        for i in range(n - 1, -1, -1):
            acc = x[i]
            for j in range(i + 1, n):
                acc -= L[j, i] * x[j]
            x[i] = acc / L[i, i]
    qdd = np.empty(n)
    lam = np.empty(3)
    lilly_orin_from(J, X[0], X[1:4].T, Jdv, g, gdot, alpha, qdd, lam)
    return qdd, lam


def kernel_arguments(rig: Rig, damping=None, *, elastic_forces: bool = True) -> tuple:
    """The parameters of :func:`_assemble` (and of :func:`_kernel`, :func:`_energy_kernel`) for one rig.

    ``damping``: the (N_e, N_e) matrix D_ee on qdot_e (default zero). With
    ``elastic_forces=False`` K_ee and D_ee are passed as zeros, so that the
    force :func:`_assemble` returns is the velocity terms f_non plus tau only
    (the energy kernels read K_ee, so they take the default).
    """
    r = rig
    ne = r.n_e
    D = np.zeros((ne, ne)) if damping is None else np.ascontiguousarray(damping, dtype=float)
    if D.shape != (ne, ne):
        raise ValueError(f"damping must be ({ne}, {ne}) for N_e = {ne} elastic coordinates, got {D.shape}")
    K = np.ascontiguousarray(r.K_ee)
    if not elastic_forces:
        K = np.zeros((ne, ne))
        D = np.zeros((ne, ne))
    return (
        int(r.N), r.tip_x, r.stator_length, r.rotor_com, r.rotor_mass, r.rotor_inertia_cm,
        r.stator_mass, r.stator_com, r.stator_inertia_cm,
        np.ascontiguousarray(r.link_u0), np.ascontiguousarray(r.link_ux),
        np.ascontiguousarray(r.link_upsi), np.ascontiguousarray(r.link_w),
        np.ascontiguousarray(r.psi_tip), np.ascontiguousarray(r.dpsi_tip),
        np.ascontiguousarray(r.A), np.ascontiguousarray(r.A_tip), np.ascontiguousarray(r.A_back),
        np.ascontiguousarray(r.keep, dtype=np.int64),
        K, D, r.motor_inertia,
        np.asarray(r.joint1_position, dtype=float), np.asarray(r.joint6_position, dtype=float),
        float(r.payload_com), float(r.payload_length),
    )


class FastDynamics:
    """Constrained forward dynamics of one rig, compiled (float only).

    ``accel(q, qdot, tau)`` returns ``(qddot, lambda, g, gdot)`` exactly as
    :func:`drake_flexloop.model.dynamics.forward_dynamics_lilly_orin` does for
    float arrays (the same kernel, :func:`_kernel`), with the Baumgarte rate and
    the elastic damping matrix fixed at construction.
    """

    def __init__(self, rig: Rig, *, baumgarte_rate: float = 0.0, damping=None):
        if baumgarte_rate < 0:
            raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
        self.rig = rig
        self.alpha = float(baumgarte_rate)
        self._args = kernel_arguments(rig, damping)
        self.damping = self._args[20]

    @property
    def args(self) -> tuple:
        """The parameter arguments of :func:`_kernel` (:func:`kernel_arguments` of the rig and damping), before
        q, qdot, tau and alpha: what the compiled closed loop packs for its truth loop."""
        return self._args

    def energy(self, q, qdot) -> float:
        """Kinetic plus elastic energy (J) at (q, qdot), compiled (:func:`_energy_kernel`)."""
        return float(_energy_kernel(*self._args, np.ascontiguousarray(q, dtype=float),
                                    np.ascontiguousarray(qdot, dtype=float)))

    def accel(self, q, qdot, tau):
        """Constrained accelerations (Lilly-Orin with Baumgarte), float arrays: (qddot, lambda, g, gdot)."""
        q = np.ascontiguousarray(q, dtype=float)
        qdot = np.ascontiguousarray(qdot, dtype=float)
        tau = np.ascontiguousarray(tau, dtype=float)
        return _kernel(*self._args, q, qdot, tau, self.alpha)


def rest_arm_jacobians(rig: Rig, theta, tips=None):
    """J_1theta, J_1e, J_2theta, J_2e of eq. (6) at (theta, q_e = 0), compiled (float).

    Each link enters F_i only through its tip deflection v(l) and slope
    v'(l), so ``J_ie = J_i,tip Psi_i`` with Psi_i the tip values and slopes of
    the shape functions (:func:`tip_maps`; ``tips`` if the caller keeps them) and J_i,tip of the arm kernels
    (:func:`~drake_flexloop.model.kinematics_kernel.rest_arm_jacobians_into`). theta rad; J_itheta m/rad
    (rows x, y) and 1 (row phi).
    """
    theta = np.ascontiguousarray(theta, dtype=float)
    check_shapes("rest_arm_jacobians", theta=(theta, (6,)))
    rho, Jt, Jtip = np.empty((2, 3)), np.empty((2, 3, 3)), np.empty((2, 3, 4))
    rest_arm_jacobians_into(theta, *tip_geometry(rig), rho, Jt, Jtip)
    Psi1, Psi2 = tip_maps(rig) if tips is None else tips
    return Jt[0], _mm(Jtip[0], Psi1), Jt[1], _mm(Jtip[1], Psi2)


@_njit
def _flex_modes_kernel(theta, tip_x, s_len, xP, LP, j1, j6, Psi1, Psi2):
    """The maps of eq. (46) at (theta, q_e = 0): (G, H), the one source of both (any scalar type).

    G (N_e, 6) = -blockdiag(J_1e^T J_1theta^-T, J_2e^T J_2theta^-T) maps tau to the generalised force on q_e;
    H (6, N_e) = blockdiag(J_1theta^-1 J_1e, J_2theta^-1 J_2e) maps q_e to the joint-angle correction. The arm
    Jacobians of eq. (6) from :func:`~drake_flexloop.model.kinematics_kernel.rest_arm_jacobians_into`, J_ie =
    J_i,tip Psi_i (:func:`tip_maps`).
    """
    rho = np.empty((2, 3))
    Jt = np.empty((2, 3, 3))
    Jtip = np.empty((2, 3, 4))
    rest_arm_jacobians_into(theta, tip_x, s_len, xP, LP, j1, j6, rho, Jt, Jtip)
    J1e = _mm(Jtip[0], Psi1)
    J2e = _mm(Jtip[1], Psi2)
    A1 = _inv3(Jt[0])
    A2 = _inv3(Jt[1])
    n1 = J1e.shape[1]
    n2 = J2e.shape[1]
    G = np.zeros((n1 + n2, 6))
    H = np.zeros((6, n1 + n2))
    G[:n1, 0:3] = -_mm(J1e.T, A1.T)
    G[n1:, 3:6] = -_mm(J2e.T, A2.T)
    H[0:3, :n1] = _mm(A1, J1e)
    H[3:6, n1:] = _mm(A2, J2e)
    return G, H


def flexible_modes_maps(rig: Rig, theta, tips=None):
    """(G, H) of eq. (46) at the rigid configuration theta (float, compiled).

    ``G tau`` is the generalised force on q_e, ``-J_ie^T J_itheta^-T tau_i``;
    ``H q_e`` is the joint-angle correction ``J_itheta^-1 J_ie q_ie``.
    ``tips``: :func:`tip_maps` of the rig, if the caller keeps them.
    """
    Psi1, Psi2 = tip_maps(rig) if tips is None else tips
    return _flex_modes_kernel(np.ascontiguousarray(theta, dtype=float), *tip_geometry(rig),
                              np.ascontiguousarray(Psi1), np.ascontiguousarray(Psi2))


@_njit
def _flex_modes_joints(theta_r, theta_dot_r, x, tip_x, s_len, xP, LP, j1, j6, Psi1, Psi2, G, joints):
    """G (N_e, 6) of eq. (46) into ``G``; the encoder angles and rates [theta, theta_dot] (12) into ``joints``."""
    Gk, H = _flex_modes_kernel(theta_r, tip_x, s_len, xP, LP, j1, j6, Psi1, Psi2)
    n_e = Gk.shape[0]
    for i in range(n_e):
        for j in range(6):
            G[i, j] = Gk[i, j]
    for i in range(6):
        a = 0.0
        b = 0.0
        for j in range(n_e):
            a += H[i, j] * x[j]
            b += H[i, j] * x[n_e + j]
        joints[i] = theta_r[i] - a
        joints[6 + i] = theta_dot_r[i] - b


def flexible_modes_joints(geometry, Psi, theta_r, theta_dot_r, x, G, joints):
    """The design plant's elastic maps and encoder readings at one state (float, compiled).

    Fills ``G`` (N_e, 6) with the map of eq. (46), ``G tau`` the generalised
    force on q_e, and ``joints`` (12) with ``theta = theta_rigid - H q_e``
    and ``theta_dot = theta_dot_rigid - H qdot_e`` (H of
    :func:`flexible_modes_maps`); ``x = [q_e, qdot_e]``. ``geometry``:
    :func:`~drake_flexloop.model.kinematics_kernel.tip_geometry` of the rig;
    ``Psi``: :func:`tip_maps`.
    """
    n_e = G.shape[0] if np.ndim(G) == 2 else -1
    check_shapes("flexible_modes_joints", theta_r=(theta_r, (6,)), theta_dot_r=(theta_dot_r, (6,)),
                 x=(x, (2 * n_e,)), G=(G, (Psi[0].shape[1] + Psi[1].shape[1], 6)), joints=(joints, (12,)))
    _flex_modes_joints(theta_r, theta_dot_r, x, *geometry, Psi[0], Psi[1], G, joints)


@_njit
def _modal_rates(G, tau, x, Mh_inv, Minv_K, Minv_D, out):
    """[qdot_e, Mhat^-1 (G tau - K q_e - D qdot_e)] into ``out``."""
    n_e = G.shape[0]
    f = _mv(G, tau)
    for i in range(n_e):
        a = 0.0
        for j in range(n_e):
            a += Mh_inv[i, j] * f[j] - Minv_K[i, j] * x[j] - Minv_D[i, j] * x[n_e + j]
        out[i] = x[n_e + i]
        out[n_e + i] = a


def modal_rates(G, tau, x, Mh_inv, Minv_K, Minv_D, out):
    """d/dt [q_e, qdot_e] of eq. (46) with the mass matrix held (float, compiled): fills ``out`` (2 N_e)."""
    n_e = Mh_inv.shape[0]
    check_shapes("modal_rates", G=(G, (n_e, 6)), tau=(tau, (6,)), x=(x, (2 * n_e,)), Minv_K=(Minv_K, (n_e, n_e)),
                 Minv_D=(Minv_D, (n_e, n_e)), out=(out, (2 * n_e,)))
    _modal_rates(G, tau, x, Mh_inv, Minv_K, Minv_D, out)
    return out


@_njit
def _closure_force_kernel(M, Cv, J, Jdv, g, v, tau, alpha):
    """J^T lambda of :func:`closure_force`, all of it in one compiled call."""
    _, lam = _lilly_orin_kernel(M, tau - Cv, J, Jdv, g, _mv(J, v), alpha)
    return _mtv(J, lam)


def closure_force(M, Cv, J, Jdv, g, v, tau, alpha: float):
    """Lilly-Orin loop-closure generalised force J^T lambda (eqs. 10-12) with Baumgarte rate alpha.

    ``lambda = -(J M^-1 J^T)^-1 (J M^-1 (tau - C v) + Jdot v + 2 alpha J v + alpha^2 g)``
    for a 3-row constraint Jacobian J (float, compiled; :func:`_lilly_orin_kernel`). Float arrays;
    contiguous ones are used as they are.
    """
    check_shapes("closure_force", M=(M, (6, 6)), Cv=(Cv, (6,)), J=(J, (3, 6)), Jdv=(Jdv, (3,)), g=(g, (3,)),
                 v=(v, (6,)), tau=(tau, (6,)))
    c = np.ascontiguousarray
    return _closure_force_kernel(c(M, dtype=float), c(Cv, dtype=float), c(J, dtype=float), c(Jdv, dtype=float),
                                 c(g, dtype=float), c(v, dtype=float), c(tau, dtype=float), float(alpha))


@_njit
def _pose_kernel(q, N, tip_x, s_len, psi_tip, dpsi_tip, xP, LP, j1, j6):
    """Payload pose through both arms (F_1, F_2 of eq. 6, (3) each) at q of the flexible rig: the link tips
    ``psi(l) . q_b``, ``psi'(l) . q_b`` of B1, B2 and B4, B5, then
    :func:`~drake_flexloop.model.kinematics_kernel.arm_poses_from_tips_into`."""
    tips = np.zeros((2, 4))
    for k in range(4):  # links B1, B2, B4, B5: arm k // 2, tip column k % 2
        b = k if k < 2 else k + 1
        v = 0.0
        vp = 0.0
        for i in range(N):
            v += q[6 + k * N + i] * psi_tip[b, i]
            vp += q[6 + k * N + i] * dpsi_tip[b, i]
        tips[k // 2, k % 2] = v
        tips[k // 2, 2 + k % 2] = vp
    rho = np.empty((2, 3))
    Jt = np.empty((2, 3, 3))
    Jtip = np.empty((2, 3, 4))
    arm_poses_from_tips_into(q[:6], tips, tip_x, s_len, xP, LP, j1, j6, rho, Jt, Jtip)
    return rho[0].copy(), rho[1].copy()


def payload_poses(rig: Rig, q):
    """(F_1, F_2): payload pose [x, y, phi] through each arm at q (float, compiled)."""
    return _pose_kernel(
        np.ascontiguousarray(q, dtype=float), int(rig.N), rig.tip_x, rig.stator_length,
        np.ascontiguousarray(rig.psi_tip), np.ascontiguousarray(rig.dpsi_tip),
        float(rig.payload_com), float(rig.payload_length),
        np.asarray(rig.joint1_position, dtype=float), np.asarray(rig.joint6_position, dtype=float),
    )
