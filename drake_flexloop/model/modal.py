"""Modal analysis of the linearised closed loop (Sections 3-4 of the paper).

At a configuration ``qbar = col{thetabar, 0}`` (rigid inverse kinematics of a
payload pose, links undeformed):

* ``R`` spans the null space of ``J_c`` (eq. 14), found from the SVD of
  ``J_c`` and post-multiplied by a square matrix to take the form of
  eq. (16), so that ``z = col{theta_1, q_e}``;
* ``M_zz = R^T M R`` and ``K_zz = R^T K R`` (eqs. 19-20);
* the eigenproblem (22), ``-omega^2 M_zz z + K_zz z = 0``, solved on its
  elastic part: with ``z_r = -M_zz,rr^-1 M_zz,re z_e`` it becomes
  ``K_ee z_e = omega^2 Mhat_ee z_e`` with ``Mhat_ee`` of eq. (40), a
  symmetric-definite problem with exactly the ``N_e`` flexible modes (the
  ``M = 3`` rigid modes ``Z_r = [1 O]^T`` are removed exactly);
* mode shapes ``q_alpha = R z_alpha``, normalised as in eqs. (23)-(24);
* the payload modal amplitude ``rho_alpha`` (31), the nodal quality
  ``J_alpha`` (55), the Lemma 2 residual (34), and ``c_alpha``, ``b_alpha``
  of eqs. (27) and (30), which give G(s) of eq. (29).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from drake_flexloop.model.dynamics import mass_matrix, stiffness_matrix
from drake_flexloop.model.kinematics import (
    SingularConfigurationError,
    arm_jacobians,
    check_jacobian_invertible,
    closure_residual,
    constraint_jacobian,
    rigid_inverse_kinematics,
)
from drake_flexloop.model.params import StructuralDamping, check_C1, check_mu, check_structural_damping
from drake_flexloop.model.rig import Rig

__all__ = [
    "ModalAnalysis",
    "modal_analysis",
    "modal_damping_matrix",
    "structural_damping",
    "structural_damping_matrix",
    "modal_damping_ratios",
    "null_space_from_svd",
    "reference_configuration",
]


def reference_configuration(rig: Rig, rho=None):
    """qbar = col{thetabar, 0} for a payload pose rho (default: Table 3's pose)."""
    rho = rig.reference_pose if rho is None else np.asarray(rho, dtype=float)
    q = np.zeros(rig.n)
    q[:6] = rigid_inverse_kinematics(rig, rho)
    return q


def null_space_from_svd(rig: Rig, J_c):
    """R (n, n-3) in the form of eq. (16) from the SVD of J_c.

    The right singular vectors of the ``n - M`` zero singular values span
    the null space; post-multiplying by the inverse of their rows for
    ``z = col{theta_1, q_e}`` gives ``R_theta_r = [1; Rhat_theta_r]``,
    ``R_theta_e = [O; Rhat_theta_e]``, ``R_er = O``, ``R_ee = 1``.
    """
    J_c = np.asarray(J_c, dtype=float)
    U, s, Vt = np.linalg.svd(J_c)
    if s[-1] <= 1e-10 * s[0]:
        raise SingularConfigurationError(f"J_c is rank deficient here (singular values {s.tolist()})")
    Nb = Vt[3:].T  # (n, n - 3)
    z_idx = np.r_[0:3, 6:rig.n]
    T = Nb[z_idx]
    R = np.linalg.solve(T.T, Nb.T).T  # Nb T^-1
    # The z rows are the identity by construction; set them exactly so that
    # K_zz = R^T K R has the exact block form of eq. (20).
    R[z_idx] = np.eye(rig.n - 3)
    return R


@dataclass(frozen=True, eq=False)
class ModalAnalysis:
    """Results of the modal analysis at one configuration.

    Frequencies in rad/s (``omega``) and Hz; mode shapes mass-normalised,
    ``z_alpha^T M_zz z_beta = delta`` (eq. 23). Arrays of modes have the
    mode index last.
    """

    rig: Rig
    rho: np.ndarray  # payload pose [x, y, phi], m, m, rad
    q_bar: np.ndarray  # (n,) configuration
    J_1theta: np.ndarray
    J_1e: np.ndarray
    J_2theta: np.ndarray
    J_2e: np.ndarray
    J_c: np.ndarray  # (3, n), eq. (14)
    R: np.ndarray  # (n, n - 3), eq. (16)
    M: np.ndarray  # (n, n)
    M_zz: np.ndarray  # (n - 3, n - 3), eq. (19)
    K_zz: np.ndarray
    M_ee_hat: np.ndarray  # (N_e, N_e), eq. (40)
    omega: np.ndarray  # (N_e,) rad/s, ascending
    z_modes: np.ndarray  # (n - 3, N_e)
    q_modes: np.ndarray  # (n, N_e), q_alpha = R z_alpha

    # ---- partitions of eq. (20)
    @property
    def M_zz_rr(self):
        """M_zz,rr = R_theta_r^T M_theta_theta R_theta_r, (3, 3)."""
        return self.M_zz[:3, :3]

    @property
    def M_zz_re(self):
        """M_zz,re = R_theta_r^T [M_theta_theta R_theta_e + M_theta_e], (3, N_e)."""
        return self.M_zz[:3, 3:]

    @property
    def M_zz_ee(self):
        """M_zz,ee, (N_e, N_e)."""
        return self.M_zz[3:, 3:]

    @property
    def frequencies_hz(self):
        """omega_alpha / (2 pi), Hz, ascending."""
        return self.omega / (2 * np.pi)

    @property
    def theta_modes(self):
        """theta_alpha: joint parts of the mode shapes (mode slopes at each joint), (6, N_e)."""
        return self.q_modes[:6]

    @property
    def qe_modes(self):
        """q_e,alpha: elastic parts of the mode shapes, (N_e, N_e)."""
        return self.q_modes[6:]

    @property
    def rho_modes(self):
        """rho_alpha = J_1theta theta_1alpha + J_1e q_1e,alpha (eq. 31), (3, N_e)."""
        N2 = 2 * self.rig.N
        return self.J_1theta @ self.q_modes[0:3] + self.J_1e @ self.q_modes[6:6 + N2]

    @property
    def rho_modes_arm2(self):
        """rho_alpha through arm 2: J_2theta theta_2alpha + J_2e q_2e,alpha (eq. 31), (3, N_e)."""
        N2 = 2 * self.rig.N
        return self.J_2theta @ self.q_modes[3:6] + self.J_2e @ self.q_modes[6 + N2:]

    @property
    def nodal_quality(self):
        """J_alpha of eq. (55): ||rho_alpha|| / (1/2 ||J_1theta theta_1alpha + J_2theta theta_2alpha||).

        Unweighted: rho_alpha = [x, y, phi] in m and rad (docs/model.md section 8). Zero
        for a perfect payload node.
        """
        num = np.linalg.norm(self.rho_modes, axis=0)
        den = 0.5 * np.linalg.norm(self.J_1theta @ self.q_modes[0:3] + self.J_2theta @ self.q_modes[3:6], axis=0)
        return num / den

    @property
    def lemma2_residual(self) -> float:
        """||M_zz,rr J_1theta^-1 Jhat_e1 - M_zz,re|| / ||M_zz,re|| (eq. 34), Frobenius norms.

        Zero if and only if every mode has a payload node (Lemma 2).
        """
        N_e = self.rig.n_e
        if N_e == 0:
            return 0.0
        Jhat_e1 = np.zeros((3, N_e))
        Jhat_e1[:, : 2 * self.rig.N] = self.J_1e
        D = self.M_zz_rr @ np.linalg.solve(self.J_1theta, Jhat_e1) - self.M_zz_re
        return float(np.linalg.norm(D) / np.linalg.norm(self.M_zz_re))

    def b_modes(self, *, C1: float):
        """b_alpha = C1 J_1theta theta_1alpha + C2 J_2theta theta_2alpha (eq. 30), (3, N_e)."""
        check_C1(C1)
        return C1 * self.J_1theta @ self.q_modes[0:3] + (1 - C1) * self.J_2theta @ self.q_modes[3:6]

    def c_modes(self, *, C1: float, mu: float):
        """c_alpha of eq. (27) = (1 - mu) b_alpha + mu rho_alpha, (3, N_e)."""
        check_C1(C1)
        check_mu(mu)
        N2 = 2 * self.rig.N
        t1, t2 = self.q_modes[0:3], self.q_modes[3:6]
        e1, e2 = self.q_modes[6:6 + N2], self.q_modes[6 + N2:]
        return C1 * (self.J_1theta @ t1 + mu * self.J_1e @ e1) + (1 - C1) * (self.J_2theta @ t2 + mu * self.J_2e @ e2)

    @property
    def rigid_residue(self):
        """J_1theta M_zz,rr^-1 J_1theta^T, the residue of the 1/s term of eq. (29), (3, 3)."""
        return self.J_1theta @ np.linalg.solve(self.M_zz_rr, self.J_1theta.T)

    def transfer_function(self, s, *, C1: float, mu: float):
        """G(s) of eq. (29) from tau_hat to rhodot_mu at complex frequencies s, (len(s), 3, 3)."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        c, b = self.c_modes(C1=C1, mu=mu), self.b_modes(C1=C1)
        res = np.einsum("ia,ja->aij", c, b)  # (N_e, 3, 3)
        w2 = self.omega**2
        modal = np.einsum("ka,aij->kij", s[:, None] / (s[:, None] ** 2 + w2[None, :]), res)
        return modal + (1.0 / s)[:, None, None] * self.rigid_residue


def modal_analysis(rig: Rig, rho=None) -> ModalAnalysis:
    """Closed-loop vibration modes at the payload pose rho (eqs. 16-24, 31, 34, 40, 55).

    Parameters
    ----------
    rig : Rig
        The compiled rig (basis and modes per link included).
    rho : array_like (3,), optional
        Payload pose [x, y, phi] in m, m, rad; default the reference pose
        [-0.3, 0.8, 0] of Table 3.

    Raises
    ------
    UnreachablePoseError, SingularConfigurationError
        For a pose outside the workspace or at an arm singularity.
    """
    rho = rig.reference_pose if rho is None else np.asarray(rho, dtype=float)
    q_bar = reference_configuration(rig, rho)
    g = closure_residual(rig, q_bar)
    if np.max(np.abs(g)) > 1e-9:
        raise RuntimeError(f"inverse kinematics did not close the loop (residual {g.tolist()})")
    Jd = arm_jacobians(rig, q_bar)
    check_jacobian_invertible(Jd["J_1theta"], "J_1theta")
    check_jacobian_invertible(Jd["J_2theta"], "J_2theta")
    J_c = constraint_jacobian(rig, q_bar)
    R = null_space_from_svd(rig, J_c)
    M = mass_matrix(rig, q_bar)
    K = stiffness_matrix(rig)
    M_zz = R.T @ M @ R
    M_zz = 0.5 * (M_zz + M_zz.T)
    K_zz = R.T @ K @ R
    N_e = rig.n_e
    Mrr, Mre, Mee = M_zz[:3, :3], M_zz[:3, 3:], M_zz[3:, 3:]
    if N_e:
        X = np.linalg.solve(Mrr, Mre)  # M_rr^-1 M_re
        M_ee_hat = Mee - Mre.T @ X
        M_ee_hat = 0.5 * (M_ee_hat + M_ee_hat.T)
        w2, Ze = scipy.linalg.eigh(rig.K_ee, M_ee_hat)
        if np.any(w2 <= 0):
            raise RuntimeError(f"non-positive eigenvalue omega^2 = {w2.min()} in eq. (22)")
        omega = np.sqrt(w2)
        z_modes = np.vstack([-X @ Ze, Ze])
    else:
        M_ee_hat = np.zeros((0, 0))
        omega = np.zeros(0)
        z_modes = np.zeros((rig.n - 3, 0))
    q_modes = R @ z_modes
    return ModalAnalysis(
        rig=rig,
        rho=rho,
        q_bar=q_bar,
        J_1theta=Jd["J_1theta"],
        J_1e=Jd["J_1e"],
        J_2theta=Jd["J_2theta"],
        J_2e=Jd["J_2e"],
        J_c=J_c,
        R=R,
        M=M,
        M_zz=M_zz,
        K_zz=K_zz,
        M_ee_hat=M_ee_hat,
        omega=omega,
        z_modes=z_modes,
        q_modes=q_modes,
    )


def modal_damping_matrix(rig: Rig, zeta: float, rho=None, *, modes: ModalAnalysis | None = None):
    """D_ee (N_e, N_e) that gives every elastic mode of (K_ee, Mhat_ee) the damping ratio zeta.

    ``D = Mhat Phi diag(2 zeta omega_alpha) Phi^T Mhat`` with Phi the
    mass-normalised elastic parts of the modes of eq. (22) at the payload
    pose rho (default the reference pose) and Mhat = Mhat_ee of eq. (40), so
    that ``Phi^T D Phi = diag(2 zeta omega_alpha)``. Units N m s (per elastic
    coordinate). Zero for zeta = 0 or a rigid rig. ``modes``: the
    :func:`modal_analysis` at rho, if the caller has it. The constant-ratio
    case of :func:`structural_damping_matrix`.
    """
    zeta = float(zeta)
    if not np.isfinite(zeta) or zeta < 0:
        raise ValueError(f"modal damping ratio = {zeta!r} is out of range; valid: [0, inf)")
    return structural_damping_matrix(rig, StructuralDamping(model="ratio", ratio=zeta), rho, modes=modes)


def structural_damping(damping=None, damping_ratio: float = 0.0) -> StructuralDamping:
    """A checked :class:`~drake_flexloop.model.params.StructuralDamping` from a plant's two arguments.

    ``damping``: a description (docs/model.md section 11), or None; then a
    positive ``damping_ratio`` (the older constant-ratio argument) gives the
    model "ratio" and zero gives "none". Both set: ValueError.
    """
    ratio = float(damping_ratio)
    if not np.isfinite(ratio) or ratio < 0:
        raise ValueError(f"damping_ratio = {damping_ratio!r} is out of range; valid: [0, inf)")
    if damping is None:
        return StructuralDamping(model="ratio", ratio=ratio) if ratio > 0 else StructuralDamping()
    if not isinstance(damping, StructuralDamping):
        raise ValueError(f"damping = {damping!r} has the wrong type; expected a StructuralDamping or None")
    if ratio > 0:
        raise ValueError(f"damping_ratio = {ratio!r} and damping = {damping!r} both set the structural damping; "
                         "valid: one of them")
    for name in ("ratio", "rayleigh_alpha", "rayleigh_beta"):
        v = getattr(damping, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v) or v < 0:
            raise ValueError(f"damping.{name} = {v!r} is out of range; valid: a finite number >= 0")
    for i, v in enumerate(damping.ratios):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v) or v < 0:
            raise ValueError(f"damping.ratios[{i}] = {v!r} is out of range; valid: a finite number >= 0")
    return check_structural_damping(damping, "damping")


def modal_damping_ratios(damping: StructuralDamping, omega) -> np.ndarray:
    """The damping ratio of each mode of frequency ``omega`` (rad/s, ascending) under ``damping``.

    "none": 0; "ratio": ``ratio``; "per_mode": ``ratios[k]`` for mode k,
    the last entry for the modes beyond the list; "rayleigh":
    ``(rayleigh_alpha / omega + rayleigh_beta omega) / 2``.
    """
    omega = np.asarray(omega, dtype=float)
    if damping.model == "none":
        return np.zeros_like(omega)
    if damping.model == "ratio":
        return np.full_like(omega, float(damping.ratio))
    if damping.model == "per_mode":
        r = np.asarray(damping.ratios, dtype=float)
        return r[np.minimum(np.arange(omega.size), r.size - 1)]
    return 0.5 * (damping.rayleigh_alpha / omega + damping.rayleigh_beta * omega)


def structural_damping_matrix(rig: Rig, damping=None, rho=None, *, modes: ModalAnalysis | None = None):
    """D_ee (N_e, N_e), N m s per elastic coordinate, of a structural damping description.

    ``damping``: a :class:`~drake_flexloop.model.params.StructuralDamping`
    (default: the rig's, ``rig.params.flexibility.structural_damping()``) or
    a float (the constant ratio). With Mhat = Mhat_ee of eq. (40) and Phi the
    mass-normalised elastic parts of the modes of eq. (22), both at the
    payload pose rho (default the reference pose; ``modes``: the
    :func:`modal_analysis` there, if the caller has it):

    * "none": D = 0 (exact zeros, no modal analysis);
    * "ratio", "per_mode": ``D = Mhat Phi diag(2 zeta_alpha omega_alpha) Phi^T Mhat``
      with zeta_alpha of :func:`modal_damping_ratios`, so that
      ``Phi^T D Phi = diag(2 zeta_alpha omega_alpha)``;
    * "rayleigh": ``D = rayleigh_alpha Mhat + rayleigh_beta K_ee`` (no eigenvectors
      needed), which gives each mode ``zeta = (alpha / omega + beta omega) / 2``.

    A constant float matrix: the plants use it for float and AutoDiffXd alike.
    """
    if damping is None:
        damping = rig.params.flexibility.structural_damping()
    elif not isinstance(damping, StructuralDamping):
        damping = structural_damping(None, damping)
    else:
        damping = structural_damping(damping)
    if rig.N == 0 or damping.model == "none":
        return np.zeros((rig.n_e, rig.n_e))
    if damping.model == "ratio" and damping.ratio == 0 and modes is None:
        return np.zeros((rig.n_e, rig.n_e))
    ma = modal_analysis(rig, rho) if modes is None else modes
    Mh = ma.M_ee_hat
    if damping.model == "rayleigh":
        return damping.rayleigh_alpha * Mh + damping.rayleigh_beta * np.asarray(rig.K_ee, dtype=float)
    Phi = ma.z_modes[3:]
    zeta = modal_damping_ratios(damping, ma.omega)
    return Mh @ Phi @ np.diag(2.0 * zeta * ma.omega) @ Phi.T @ Mh
