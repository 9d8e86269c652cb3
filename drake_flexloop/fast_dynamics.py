"""Compiled constrained forward dynamics of the full flexible loop (float only).

The same model as :mod:`drake_flexloop.dynamics` (eq. 2 of the cut chain,
constraint (14), Lilly-Orin eqs. 10-12 with Baumgarte stabilisation), written
as one numba-compiled kernel over the flat arrays of :class:`~drake_flexloop.rig.Rig`,
so that a derivative evaluation of the truth plant costs microseconds instead
of the ~0.4 ms of the vectorised numpy version. The numpy version stays the
reference (and the AutoDiffXd path); the test suite checks that both agree to
round-off. Without numba installed, :func:`lilly_orin` falls back to numpy.
"""

from __future__ import annotations

import numpy as np

from . import dynamics
from .rig import Rig

try:  # numba is an optional accelerator
    import numba

    _njit = numba.njit(cache=True, fastmath=False)
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def _njit(f):
        return f


__all__ = ["HAVE_NUMBA", "FastDynamics"]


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
def _kernel(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
            lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
            Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau, alpha):
    n = q.shape[0]
    npad = 6 + 5 * N
    qp = np.zeros(npad)
    qdp = np.zeros(npad)
    for k in range(n):
        qp[keep[k]] = q[k]
        qdp[keep[k]] = qd[k]
    Q = np.zeros((5, N))
    Qd = np.zeros((5, N))
    for b in range(5):
        for i in range(N):
            Q[b, i] = qp[6 + b * N + i]
            Qd[b, i] = qdp[6 + b * N + i]
    beta = A @ qp
    bdot = A @ qdp
    Mp = np.zeros((npad, npad))
    fp = np.zeros(npad)
    Jp = np.zeros((2, npad))
    ap = np.zeros(2)
    J = np.zeros((2, npad))
    a = np.zeros(2)
    rq = np.zeros((2, N))
    P = lw.shape[1]
    J3 = np.zeros((2, npad))  # inboard joint of the payload (joint 3)
    a3 = np.zeros(2)
    for b in range(5):
        c = np.cos(beta[b])
        s = np.sin(beta[b])
        bd = bdot[b]
        col0 = 6 + b * N
        Arow = A[b]
        v = 0.0
        vp = 0.0
        vpd = 0.0
        for i in range(N):
            v += Q[b, i] * psi_tip[b, i]
            vp += Q[b, i] * dpsi_tip[b, i]
            vpd += Qd[b, i] * dpsi_tip[b, i]
        cv = np.cos(vp)
        sv = np.sin(vp)
        if b == 2:
            J3[:, :] = Jp
            a3[:] = ap
        # rotor mass centre (rigid in the body frame)
        rq[:, :] = 0.0
        _point(Jp, ap, c, s, bd, Arow, col0, N, rotor_com[b], 0.0, rq, 0.0, 0.0, 1.0, Qd[b], J, a)
        m = rotor_m[b]
        for k in range(npad):
            fp[k] -= m * (J[0, k] * a[0] + J[1, k] * a[1])
            for l in range(npad):
                Mp[k, l] += m * (J[0, k] * J[0, l] + J[1, k] * J[1, l])
        # link virtual mass points
        for p in range(P):
            w = lw[b, p]
            if w == 0.0:
                continue
            defl = 0.0
            for i in range(N):
                defl += lupsi[b, p, i] * Q[b, i]
                rq[0, i] = 0.0
                rq[1, i] = lupsi[b, p, i]
            _point(Jp, ap, c, s, bd, Arow, col0, N, lux[b, p], defl, rq, 0.0, 0.0, lu0[b, p], Qd[b], J, a)
            for k in range(npad):
                fp[k] -= w * (J[0, k] * a[0] + J[1, k] * a[1])
                for l in range(npad):
                    Mp[k, l] += w * (J[0, k] * J[0, l] + J[1, k] * J[1, l])
        # stator mass centre on the tip frame axis
        if st_m[b] > 0.0:
            x = st_com[b]
            for i in range(N):
                rq[0, i] = -x * sv * dpsi_tip[b, i]
                rq[1, i] = psi_tip[b, i] + x * cv * dpsi_tip[b, i]
            _point(Jp, ap, c, s, bd, Arow, col0, N, tip_x[b] + x * cv, v + x * sv, rq,
                   -x * vpd * vpd * cv, -x * vpd * vpd * sv, 1.0, Qd[b], J, a)
            m = st_m[b]
            for k in range(npad):
                fp[k] -= m * (J[0, k] * a[0] + J[1, k] * a[1])
                for l in range(npad):
                    Mp[k, l] += m * (J[0, k] * J[0, l] + J[1, k] * J[1, l])
        # rotational inertia: rotor at beta_b, stator at the tip-frame angle
        for k in range(npad):
            for l in range(npad):
                Mp[k, l] += rotor_J[b] * A[b, k] * A[b, l] + st_J[b] * A_tip[b, k] * A_tip[b, l]
        # advance to the outboard joint: p_{b+1} = p_b + R d_b
        x = s_len[b]
        for i in range(N):
            rq[0, i] = -x * sv * dpsi_tip[b, i]
            rq[1, i] = psi_tip[b, i] + x * cv * dpsi_tip[b, i]
        _point(Jp, ap, c, s, bd, Arow, col0, N, tip_x[b] + x * cv, v + x * sv, rq,
               -x * vpd * vpd * cv, -x * vpd * vpd * sv, 1.0, Qd[b], J, a)
        Jp[:, :] = J
        ap[:] = a
    # ---- arm 1: payload mass centre = joint 3 + R(beta_3) (x_P, 0)
    c = np.cos(beta[2])
    s = np.sin(beta[2])
    J1 = np.zeros((3, npad))
    a1 = np.zeros(3)
    rq[:, :] = 0.0
    _point(J3, a3, c, s, bdot[2], A[2], 6 + 2 * N, N, xP, 0.0, rq, 0.0, 0.0, 1.0, Qd[2], J, a)
    J1[0:2, :] = J
    J1[2, :] = A[2]
    a1[0:2] = a
    # ---- arm 2 backwards from joint 6
    J2 = np.zeros((3, npad))
    a2 = np.zeros(3)
    zeroJ = np.zeros((2, npad))
    zero2 = np.zeros(2)
    pos2 = j6.copy()
    beta_b = A_back @ qp
    bdot_b = A_back @ qdp
    for b in (2, 3, 4):
        c = np.cos(beta_b[b])
        s = np.sin(beta_b[b])
        col0 = 6 + b * N
        if b == 2:
            rq[:, :] = 0.0
            r0 = LP - xP
            r1 = 0.0
            rqq0 = 0.0
            rqq1 = 0.0
        else:
            v = 0.0
            vp = 0.0
            vpd = 0.0
            for i in range(N):
                v += Q[b, i] * psi_tip[b, i]
                vp += Q[b, i] * dpsi_tip[b, i]
                vpd += Qd[b, i] * dpsi_tip[b, i]
            cv = np.cos(vp)
            sv = np.sin(vp)
            x = s_len[b]
            for i in range(N):
                rq[0, i] = -x * sv * dpsi_tip[b, i]
                rq[1, i] = psi_tip[b, i] + x * cv * dpsi_tip[b, i]
            r0 = tip_x[b] + x * cv
            r1 = v + x * sv
            rqq0 = -x * vpd * vpd * cv
            rqq1 = -x * vpd * vpd * sv
        _point(zeroJ, zero2, c, s, bdot_b[b], A_back[b], col0, N, r0, r1, rq, rqq0, rqq1, 0.0, Qd[b], J, a)
        J2[0:2, :] -= J
        a2[0:2] -= a
        pos2[0] -= c * r0 - s * r1
        pos2[1] -= s * r0 + c * r1
    J2[2, :] = A_back[2]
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
        f[6:] -= Kee @ qe + Dee @ qed
    # closure residual g = F_1 - F_2 (angle wrapped) and its rate; the payload
    # mass centre through arm 1 is joint 3 + R(beta_3) (x_P, 0)
    g = np.zeros(3)
    p = j1.copy()
    for b in range(2):
        c = np.cos(beta[b])
        s = np.sin(beta[b])
        v = 0.0
        vp = 0.0
        for i in range(N):
            v += Q[b, i] * psi_tip[b, i]
            vp += Q[b, i] * dpsi_tip[b, i]
        r0 = tip_x[b] + s_len[b] * np.cos(vp)
        r1 = v + s_len[b] * np.sin(vp)
        p[0] += c * r0 - s * r1
        p[1] += s * r0 + c * r1
    c = np.cos(beta[2])
    s = np.sin(beta[2])
    g[0] = p[0] + c * xP - pos2[0]
    g[1] = p[1] + s * xP - pos2[1]
    dphi = beta[2] - beta_b[2]
    g[2] = dphi - 2.0 * np.pi * np.ceil((dphi - np.pi) / (2.0 * np.pi))
    gdot = Jc @ qd
    Jdqd = a1 - a2
    # ---- Lilly-Orin (10-12)
    L = np.linalg.cholesky(M)
    # solve M X = [f, Jc^T]
    rhs = np.empty((n, 4))
    rhs[:, 0] = f
    rhs[:, 1:] = Jc.T
    Y = np.linalg.solve(L, rhs)
    X = np.linalg.solve(L.T, Y)
    qdd_op = X[:, 0]
    MinvJt = np.ascontiguousarray(X[:, 1:])
    rhodd = Jc @ qdd_op + Jdqd + 2.0 * alpha * gdot + alpha * alpha * g
    lam = -np.linalg.solve(Jc @ MinvJt, rhodd)
    qdd = qdd_op + MinvJt @ lam
    return qdd, lam, g, gdot


class FastDynamics:
    """Constrained forward dynamics of one rig, compiled (float only).

    ``accel(q, qdot, tau)`` returns ``(qddot, lambda, g, gdot)`` exactly as
    :func:`drake_flexloop.dynamics.forward_dynamics_lilly_orin` does, with the
    Baumgarte rate and the elastic damping matrix fixed at construction.
    """

    def __init__(self, rig: Rig, *, baumgarte_rate: float = 0.0, damping=None):
        if baumgarte_rate < 0:
            raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
        self.rig = rig
        self.alpha = float(baumgarte_rate)
        ne = rig.n_e
        self.damping = np.zeros((ne, ne)) if damping is None else np.asarray(damping, dtype=float)
        r = rig
        self._args = (
            int(r.N), r.tip_x, r.stator_length, r.rotor_com, r.rotor_mass, r.rotor_inertia_cm,
            r.stator_mass, r.stator_com, r.stator_inertia_cm,
            np.ascontiguousarray(r.link_u0), np.ascontiguousarray(r.link_ux),
            np.ascontiguousarray(r.link_upsi), np.ascontiguousarray(r.link_w),
            np.ascontiguousarray(r.psi_tip), np.ascontiguousarray(r.dpsi_tip),
            np.ascontiguousarray(r.A), np.ascontiguousarray(r.A_tip), np.ascontiguousarray(r.A_back),
            np.ascontiguousarray(r.keep, dtype=np.int64),
            np.ascontiguousarray(r.K_ee), np.ascontiguousarray(self.damping), r.motor_inertia,
            np.asarray(r.joint1_position, dtype=float), np.asarray(r.joint6_position, dtype=float),
            float(r.payload_com), float(r.payload_length),
        )

    def accel(self, q, qdot, tau):
        """Constrained accelerations (Lilly-Orin with Baumgarte), float arrays."""
        q = np.ascontiguousarray(q, dtype=float)
        qdot = np.ascontiguousarray(qdot, dtype=float)
        tau = np.ascontiguousarray(tau, dtype=float)
        if HAVE_NUMBA:
            qdd, lam, g, gdot = _kernel(*self._args, q, qdot, tau, self.alpha)
            return qdd, lam, g, gdot
        out = dynamics.forward_dynamics_lilly_orin(
            self.rig, q, qdot, tau, baumgarte_rate=self.alpha, damping=self.damping
        )
        return out.qddot, out.lam, out.g, out.gdot
