"""An L-stable implicit integrator of the truth dynamics, compiled (float only).

The truth plant's equations (eq. 2 of the cut chain under constraint (14),
accelerations by Lilly-Orin, eqs. 10-12, with Baumgarte stabilisation) are
stiff: the elastic frequencies grow like N^2 with the number N of shape
functions per link, so an explicit integrator's step shrinks with the
fastest mode (794 Hz at N = 4, tens of kHz at N = 10) although the motion of
interest lives below 100 Hz. This module integrates them over an interval
with the torque command held (and optionally passed through the torque
loop's first-order lag, in its exact form), by Alexander's three-stage, stiffly accurate,
L-stable SDIRK method of order 3 (R. Alexander, SIAM J. Numer. Anal. 14,
1977; Hairer & Wanner, Solving ODEs II, section IV.6, table 6.5), with
error control:

* stage i solves ``V_i = v~_i + h gamma a(q~_i + h gamma V_i, V_i)`` for
  the stage velocity V_i (q~_i, v~_i from the earlier stages) by simplified
  Newton iterations with the iteration matrix
  ``W = I - h gamma J_v - (h gamma)^2 J_q`` (n x n, the second-order form
  of ``I - h gamma J`` on the first-order system);
* ``J_q = da/dq`` and ``J_v = da/dqdot`` are approximated by their stiff
  part, the elastic stiffness and damping seen through the constrained
  inverse mass, and the Baumgarte terms: with ``P = M^-1 - M^-1 J_c^T
  (J_c M^-1 J_c^T)^-1 J_c M^-1``, ``J_q = -P [0 K_ee] - M^-1 J_c^T
  S^-1 alpha^2 J_c`` and ``J_v = -P [0 D_ee] - 2 alpha M^-1 J_c^T S^-1
  J_c``. The omitted terms (velocity products, geometric stiffness) are of
  the order of the rigid motion's rates squared, so the iterations still
  converge in one to three steps; the approximation changes the cost, not
  the converged answer. One Jacobian serves a whole call (a time step of
  the plant) unless the iterations fail; W is refactored for each substep.
* the local error is the difference from an embedded second-order solution
  (weights ``bhat`` on the first two stages, ``sum bhat = 1``,
  ``sum bhat c = 1/2``), filtered through ``W^-1`` as Hairer & Wanner do
  (section IV.8) so that a stiff component does not inflate it, measured in
  the max norm scaled by ``atol + rtol |y|``; the step size follows the
  usual controller ``h <- h min(4, max(0.2, 0.9 err^(-1/3)))``.

The result is the state at the end of the interval, the step size to try
next, and counts (steps, acceleration evaluations, rejected steps).
"""

from __future__ import annotations

import math

import numpy as np

from drake_flexloop.model.dynamics_kernel import HAVE_NUMBA, _assemble, _chol_solve, _lilly_orin_factors, _njit
from drake_flexloop.model.actuation import lagged_torque_into

__all__ = ["warm_up", "lagged_torque", "StepperCarry", "SDIRK_GAMMA", "SDIRK_A", "SDIRK_BHAT", "STATUS_OK", "STATUS_TOO_MANY_STEPS", "STATUS_STEP_TOO_SMALL",
           "STATUS_NOT_FINITE", "integrate_interval"]

#: gamma of Alexander's SDIRK3: the root in (1/6, 1/2) of x^3 - 3 x^2 + 3 x / 2 - 1/6 = 0.
SDIRK_GAMMA = 0.43586652150845899941601945
_TAU2 = (1.0 + SDIRK_GAMMA) / 2.0
_B1 = -(6.0 * SDIRK_GAMMA**2 - 16.0 * SDIRK_GAMMA + 1.0) / 4.0
_B2 = (6.0 * SDIRK_GAMMA**2 - 20.0 * SDIRK_GAMMA + 5.0) / 4.0
#: The Butcher matrix (stiffly accurate: the last row is the weights b).
SDIRK_A = np.array([[SDIRK_GAMMA, 0.0, 0.0],
                    [_TAU2 - SDIRK_GAMMA, SDIRK_GAMMA, 0.0],
                    [_B1, _B2, SDIRK_GAMMA]])
#: The stage times c (fractions of the step).
SDIRK_C = np.array([SDIRK_GAMMA, _TAU2, 1.0])
_BH2 = (0.5 - SDIRK_GAMMA) / (_TAU2 - SDIRK_GAMMA)
#: Embedded second-order weights on the three stages.
SDIRK_BHAT = np.array([1.0 - _BH2, _BH2, 0.0])
_E = SDIRK_A[2] - SDIRK_BHAT  # error weights

STATUS_OK = 0
STATUS_TOO_MANY_STEPS = 1
STATUS_STEP_TOO_SMALL = 2
STATUS_NOT_FINITE = 3

_NEWTON_MAX = 7
_ETA_MIN = 0.05
_NEWTON_KAPPA = 0.01  # stop when the estimated iteration error is below kappa (scaled)


@_njit
def _lu_factor(W, piv):
    """In-place LU factorisation with partial pivoting of the square matrix W (row swaps in piv)."""
    n = W.shape[0]
    for k in range(n):
        p = k
        big = abs(W[k, k])
        for i in range(k + 1, n):
            if abs(W[i, k]) > big:
                big = abs(W[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = W[k, j]
                W[k, j] = W[p, j]
                W[p, j] = tmp
        d = W[k, k]
        if d == 0.0:
            return False
        for i in range(k + 1, n):
            W[i, k] /= d
            lik = W[i, k]
            if lik != 0.0:
                for j in range(k + 1, n):
                    W[i, j] -= lik * W[k, j]
    return True


@_njit
def _lu_solve(LU, piv, b, x):
    """x = W^-1 b from the factors of :func:`_lu_factor` (x may not alias b)."""
    n = LU.shape[0]
    for i in range(n):
        x[i] = b[i]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = x[k]
            x[k] = x[p]
            x[p] = tmp
    for i in range(n):
        acc = x[i]
        for j in range(i):
            acc -= LU[i, j] * x[j]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * x[j]
        x[i] = acc / LU[i, i]


@_njit
def _accel_and_jacobian(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                        lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                        Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau, alpha, want_jac, Jq, Jv):
    """Constrained accelerations (Lilly-Orin with Baumgarte) at (q, qd); with want_jac also J_q, J_v (in place)."""
    M, f, Jc, Jdv, g, gdot = _assemble(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                                       lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                                       Kee, Dee, Im, j1, j6, xP, LP, q, qd, tau)
    n = M.shape[0]
    qdd, _, L, MinvJt, Sinv = _lilly_orin_factors(M, f, Jc, Jdv, g, gdot, alpha)
    if want_jac:
        ne = n - 6
        G = MinvJt @ (Sinv @ Jc)  # M^-1 J^T S^-1 J_c (n, n)
        Jq[:, :] = -alpha * alpha * G
        Jv[:, :] = -2.0 * alpha * G
        if ne > 0:
            # P E K = M^-1 E K - M^-1 J^T S^-1 J M^-1 E K with E = [0; I]: one solve with E K (and E D)
            damped = False
            for i in range(ne):
                for j in range(ne):
                    if Dee[i, j] != 0.0:
                        damped = True
            rhs2 = np.zeros((n, 2 * ne if damped else ne))
            rhs2[6:, :ne] = Kee
            if damped:
                rhs2[6:, ne:] = Dee
            R = _chol_solve(L, rhs2)
            PR = R - MinvJt @ (Sinv @ (Jc @ R))
            Jq[:, 6:] -= PR[:, :ne]
            if damped:
                Jv[:, 6:] -= PR[:, ne:]
    return qdd


@_njit
def _scaled_max(dx, ref0, ref1, rtol, atol):
    """max_i |dx_i| / (atol_i + rtol max(|ref0_i|, |ref1_i|)): the scaled max norm, one absolute tolerance per component."""
    e = 0.0
    for i in range(dx.shape[0]):
        s = atol[i] + rtol * max(abs(ref0[i]), abs(ref1[i]))
        r = abs(dx[i]) / s
        if r > e:
            e = r
    return e


@_njit
def _factor_iteration_matrix(W, piv, Jq, Jv, hg):
    """W = I - h gamma J_v - (h gamma)^2 J_q (the second-order form of I - h gamma J), LU-factored in place."""
    n = W.shape[0]
    for r in range(n):
        for c in range(n):
            W[r, c] = -hg * Jv[r, c] - hg * hg * Jq[r, c]
        W[r, r] += 1.0
    return _lu_factor(W, piv)


@_njit
def _integrate(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
               lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
               Kee, Dee, Im, j1, j6, xP, LP, q0, v0, tau, tau_m0, inv_tc, alpha, H, h_try, eta_in, rtol, atol,
               max_steps, h_min, kappa, eta_min, Jq, Jv, jac_valid, Af, Bf, z0, z_atol, W, piv, h_lu):
    n = q0.shape[0]
    atol_x = np.full(n, atol)
    mz = z0.shape[0]
    z = z0.copy()
    Qs = np.empty((3, n))
    Fz = np.empty((3, mz))
    Wz = np.empty((mz, mz))
    pivz = np.empty(mz, dtype=np.int64)
    Zi = np.empty(mz)
    ezf = np.empty(mz)
    eta = max(eta_in, eta_min)
    g = SDIRK_GAMMA
    a = SDIRK_A
    e_w = _E
    q = q0.copy()
    v = v0.copy()
    F = np.empty(n)
    dV = np.empty(n)
    fv = np.empty(n)
    Vs = np.empty((3, n))
    As = np.empty((3, n))
    t = 0.0
    h = min(h_try, H)
    have_jac = jac_valid
    tau_s = tau.copy()  # the torque at the stage's time (the held command unless the lag is on)
    # carried from the last call (h_lu[0]): the step size the factors in W are for (0: none); they go
    # with the Jacobian
    hW = h_lu[0] if jac_valid else 0.0
    hWz = 0.0  # the step size the filter's factors in Wz are for
    A2p = np.zeros(n)
    A3p = np.zeros(n)
    hp = 0.0
    # the predictor's history is this call's: across the interval's boundary the torque changes, and an
    # extrapolation of the stage accelerations (dominated by the fast modes) predicts worse than none
    prev_valid = False
    fresh = 0  # Jacobians formed in this call
    steps = 0
    evals = 0
    rejects = 0
    h_next = h_try
    while t < H * (1.0 - 1e-12):
        if steps + rejects >= max_steps:
            h_lu[0] = hW
            return q, v, z, h_next, eta, steps, evals, rejects, fresh, STATUS_TOO_MANY_STEPS
        last = False
        h_prop = h
        if t + h >= H * (1.0 - 1e-12):
            h = H - t
            last = True
        hg = h * g
        ok = True
        have_W = False
        if have_jac:
            if hW == h:
                have_W = True  # the factors of the same Jacobian and step size (the last substep's, or the last call's)
            else:
                # the Jacobian, refactored for this substep's h
                have_W = _factor_iteration_matrix(W, piv, Jq, Jv, hg)
                hW = h if have_W else 0.0
        for i in range(3):
            if inv_tc > 0.0:
                # the torque loop's first-order lag, exact for the held command, at the stage's time
                lagged_torque_into(tau_s, tau, tau_m0, inv_tc, t + SDIRK_C[i] * h)
            qt = q.copy()
            vt = v.copy()
            for j in range(i):
                qt += h * a[i, j] * Vs[j]
                vt += h * a[i, j] * As[j]
            # predictor: the stage acceleration extrapolated linearly from the two
            # latest stage accelerations (of this step, or the last stages of the
            # previous accepted step)
            V = vt.copy()
            if i == 0:
                if prev_valid:
                    s_ = SDIRK_C[0] * h / ((1.0 - SDIRK_C[1]) * hp)
                    V += hg * (A3p + s_ * (A3p - A2p))
            elif i == 1:
                if prev_valid:
                    V += hg * (As[0] + (SDIRK_C[1] - SDIRK_C[0]) / SDIRK_C[0] * (As[0] - A3p))
                else:
                    V += hg * As[0]
            else:
                V += hg * (As[1] + (1.0 - SDIRK_C[1]) / (SDIRK_C[1] - SDIRK_C[0]) * (As[1] - As[0]))
            dnorm_prev = 0.0
            converged = False
            # a measured contraction can be far below the iteration's true rate (a
            # second correction at round-off); it is floored at _ETA_MIN
            eta = max(eta, eta_min)
            for m in range(_NEWTON_MAX):
                Q = qt + hg * V
                acc = _accel_and_jacobian(N, tip_x, s_len, rotor_com, rotor_m, rotor_J, st_m, st_com, st_J,
                                          lu0, lux, lupsi, lw, psi_tip, dpsi_tip, A, A_tip, A_back, keep,
                                          Kee, Dee, Im, j1, j6, xP, LP, Q, V, tau_s, alpha, not have_W, Jq, Jv)
                evals += 1
                if not have_W:
                    have_jac = True
                    fresh += 1
                    have_W = _factor_iteration_matrix(W, piv, Jq, Jv, hg)
                    hW = h if have_W else 0.0
                    if not have_W:
                        break
                for r in range(n):
                    F[r] = vt[r] + hg * acc[r] - V[r]
                _lu_solve(W, piv, F, dV)
                V = V + dV
                dnorm = _scaled_max(dV, V, vt, rtol, atol_x)
                if not math.isfinite(dnorm):
                    ok = False
                    break
                if m > 0:
                    theta = dnorm / dnorm_prev if dnorm_prev > 0.0 else 0.0
                    if theta >= 0.99:
                        ok = False
                        break
                    eta = theta / (1.0 - theta)
                # eta: the contraction estimate theta / (1 - theta), carried over from the
                # last iterations (Hairer & Wanner IV.8): eta dnorm bounds the remaining error
                if eta * dnorm <= kappa:
                    converged = True
                    break
                dnorm_prev = dnorm
            if not (ok and converged):
                ok = False
                eta = 1.0
                have_jac = False  # a fresh Jacobian for the retry
                hW = 0.0
                break
            Vs[i] = V
            As[i] = (V - vt) / hg
            Qs[i] = qt + hg * V
        if not ok:
            rejects += 1
            h *= 0.25
            if h < h_min:
                h_lu[0] = hW
                return q, v, z, h, eta, steps, evals, rejects, fresh, STATUS_STEP_TOO_SMALL
            continue
        # stiffly accurate: the last stage is the new state
        q1 = q.copy()
        v1 = v.copy()
        for j in range(3):
            q1 += h * a[2, j] * Vs[j]
            v1 += h * a[2, j] * As[j]
        eq = np.zeros(n)
        ev = np.zeros(n)
        for j in range(3):
            eq += h * e_w[j] * Vs[j]
            ev += h * e_w[j] * As[j]
        # filter through (I - h gamma J)^-1 in the second-order form
        _lu_solve(W, piv, ev + hg * (Jq @ eq), fv)
        fq = eq + hg * fv
        err = max(_scaled_max(fq, q, q1, rtol, atol_x), _scaled_max(fv, v, v1, rtol, atol_x))
        z1 = z.copy()
        if mz > 0:
            # the linear filter dz/dt = Af z + Bf q_e, driven by the stages' q_e (one-way coupled):
            # the same SDIRK stages, each a linear solve with I - h gamma Af (refactored when h changes)
            if hWz != h:
                for r in range(mz):
                    for c in range(mz):
                        Wz[r, c] = -hg * Af[r, c]
                    Wz[r, r] += 1.0
                _lu_factor(Wz, pivz)
                hWz = h
            for i in range(3):
                zt = z.copy()
                for j in range(i):
                    zt += h * a[i, j] * Fz[j]
                _lu_solve(Wz, pivz, zt + hg * (Bf @ Qs[i][6:]), Zi)
                Fz[i] = (Zi - zt) / hg
            ez = np.zeros(mz)
            for j in range(3):
                z1 += h * a[2, j] * Fz[j]
                ez += h * e_w[j] * Fz[j]
            _lu_solve(Wz, pivz, ez, ezf)
            err = max(err, _scaled_max(ezf, z, z1, rtol, z_atol))
        if not math.isfinite(err):
            h_lu[0] = hW
            return q, v, z, h, eta, steps, evals, rejects, fresh, STATUS_NOT_FINITE
        fac = 0.9 * (max(err, 1e-10)) ** (-1.0 / 3.0)
        fac = min(4.0, max(0.2, fac))
        if err <= 1.0:
            t += h
            q = q1
            v = v1
            z = z1
            steps += 1
            A2p[:] = As[1]
            A3p[:] = As[2]
            hp = h
            prev_valid = True
            if last:
                # a step cut short by the interval's end keeps the longer proposal
                h_next = max(h * fac, h_prop) if h < h_prop else h * fac
                break
            h = h * fac
            h_next = h
        else:
            rejects += 1
            h = h * fac
            if h < h_min:
                h_lu[0] = hW
                return q, v, z, h, eta, steps, evals, rejects, fresh, STATUS_STEP_TOO_SMALL
    h_lu[0] = hW
    return q, v, z, h_next, eta, steps, evals, rejects, fresh, STATUS_OK


def _writable(a) -> np.ndarray:
    """``a`` as a C-contiguous, writable float array (itself when it is one): numba's dispatcher takes
    read-only arrays (Drake's state views, broadcasts) by a slow path, about 10 us per call."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=float)


def integrate_interval(fast, q0, v0, tau, H: float, h_try: float, *, rtol: float, atol: float, eta: float = 1.0,
                       max_steps: int = 100_000, h_min: float = 1e-12, kappa: float | None = None,
                       eta_min: float | None = None, jacobian=None, output_filter=None, torque_lag=None):
    """Integrate the truth dynamics over an interval of H seconds with the torque ``tau`` (6, N m) held.

    ``fast`` is the :class:`~drake_flexloop.model.dynamics_kernel.FastDynamics`
    of the rig (its Baumgarte rate and elastic damping matrix are used).
    ``q0``, ``v0`` (n) the start state, ``h_try`` (s) the first step size to
    try, ``rtol``/``atol`` the local error tolerances (max norm over q and
    qdot); ``eta`` the Newton contraction estimate carried over from the
    last call (1 to start); ``jacobian`` an optional ``(J_q, J_v, valid)``
    of two (n, n) arrays, updated in place, that carries the approximate
    Jacobian from one call to the next (used if ``valid``; formed afresh
    otherwise, and whenever the iterations fail), or ``(J_q, J_v, valid,
    carry)`` with ``carry`` a :class:`StepperCarry` that also carries the
    iteration matrix's factors (one factorisation per call saved when the
    Jacobian and the substep stay the same). Returns ``(q, qdot,
    h_next, eta, steps, evaluations, rejected, jacobians, status)``:
    ``jacobians`` the number of Jacobians formed, ``status`` one of the
    ``STATUS_*`` codes (0: reached H).

    ``output_filter``: an optional ``(A_f, B_f, z0, z_atol)``, a linear
    filter ``dz/dt = A_f z + B_f q_e`` driven by the elastic coordinates
    (the strain-gauge amplifiers), integrated by the same stages (each a
    linear solve) and under the same error control with absolute tolerance
    ``z_atol`` (a scalar, or one per component of z, in z's units); then the
    state at H comes first: ``(z, q, qdot, ...)``.

    ``torque_lag``: an optional ``(tau_m0, T)``: the joints receive the
    motors' torque ``tau_m``, the first-order lag ``T dtau_m/dt = tau -
    tau_m`` of the held command ``tau`` from ``tau_m0`` (6, N m) at the
    interval's start, used in its exact form ``tau + (tau_m0 - tau)
    exp(-t / T)`` at each stage's time (docs/model.md section 15). Its value
    at H is :func:`lagged_torque` ``(tau, tau_m0, T, H)``.
    """
    if not HAVE_NUMBA:  # pragma: no cover - the stepper needs the compiled kernel
        raise RuntimeError("the implicit truth-plant stepper needs numba (pip install numba)")
    args = fast._args
    n = len(q0)
    if jacobian is None:
        Jq, Jv, valid = np.empty((n, n)), np.empty((n, n)), False
    else:
        Jq, Jv, valid = jacobian[:3]
    carry = jacobian[3] if jacobian is not None and len(jacobian) > 3 else StepperCarry.empty(n)
    if output_filter is None:
        Af, Bf, z0, z_atol = np.zeros((0, 0)), np.zeros((0, max(n - 6, 0))), np.zeros(0), np.zeros(0)
    else:
        Af, Bf, z0, z_atol = output_filter
        z_atol = np.asarray(z_atol, dtype=float)
        if z_atol.shape != np.shape(z0):
            z_atol = np.array(np.broadcast_to(z_atol, np.shape(z0)))
    tau = _writable(tau)
    if torque_lag is None:
        tau_m0, inv_tc = tau, 0.0
    else:
        tau_m0, inv_tc = _writable(torque_lag[0]), 1.0 / float(torque_lag[1])
    out = _integrate(*args, _writable(q0), _writable(v0), tau, tau_m0, inv_tc, float(fast.alpha), float(H),
                     float(h_try), float(eta), float(rtol), float(atol), int(max_steps), float(h_min),
                     _NEWTON_KAPPA if kappa is None else float(kappa), _ETA_MIN if eta_min is None else float(eta_min),
                     Jq, Jv, bool(valid), _writable(Af), _writable(Bf), _writable(z0), _writable(z_atol), carry.W,
                     carry.piv, carry.h_lu)
    q, v, z = out[0], out[1], out[2]
    return (z, q, v) + tuple(out[3:]) if output_filter is not None else (q, v) + tuple(out[3:])


class StepperCarry:
    """What :func:`integrate_interval` carries from one call to the next besides J_q, J_v (arrays updated in place).

    ``W`` (n, n) and ``piv`` (n): the LU factors of the iteration matrix
    ``I - h gamma J_v - (h gamma)^2 J_q``; ``h_lu`` (1): the step size h they
    are for (0: none). Valid with the Jacobian it came with.
    """

    __slots__ = ("W", "piv", "h_lu")

    def __init__(self, W, piv, h_lu):
        self.W, self.piv, self.h_lu = W, piv, h_lu

    @classmethod
    def empty(cls, n: int) -> "StepperCarry":
        """A carry with nothing to carry (no factors)."""
        return cls(np.zeros((n, n)), np.zeros(n, dtype=np.int64), np.zeros(1))

    @staticmethod
    def size(n: int) -> int:
        """Floats of :meth:`to_vector`."""
        return n * n + n + 1

    def to_vector(self) -> np.ndarray:
        """All of it as one float vector (the pivots as floats), for a discrete state."""
        return np.concatenate([self.W.ravel(), self.piv.astype(float), self.h_lu])

    @classmethod
    def from_vector(cls, x, n: int) -> "StepperCarry":
        """The carry of :meth:`to_vector` (copies)."""
        x = np.asarray(x, dtype=float)
        return cls(x[: n * n].reshape(n, n).copy(), x[n * n: n * n + n].astype(np.int64), x[n * n + n:].copy())


def lagged_torque(tau, tau_m0, time_constant: float, t: float) -> np.ndarray:
    """The torque loop's lagged torque (N m) ``t`` s after ``tau_m0`` under the held command ``tau``: the exact
    solution ``tau + (tau_m0 - tau) exp(-t / T)`` of ``T dtau_m/dt = tau - tau_m`` (docs/model.md section 15)."""
    tau = np.ascontiguousarray(tau, dtype=float)
    out = np.empty_like(tau)
    lagged_torque_into(out, tau, np.ascontiguousarray(tau_m0, dtype=float), 1.0 / float(time_constant), float(t))
    return out


def warm_up(fast, q0) -> None:
    """Compile (or load from numba's cache) the stepper for this rig's sizes: one tiny step from rest at ``q0``.

    Called when a discrete truth plant is built, so that the compile time
    falls in the build, not in the timed simulation.
    """
    n = len(q0)
    integrate_interval(fast, q0, np.zeros(n), np.zeros(6), 1e-9, 1e-9, rtol=1e-3, atol=1e-3,
                       jacobian=(np.empty((n, n)), np.empty((n, n)), False))
