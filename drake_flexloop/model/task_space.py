"""The rig's rigid task-space model: M_rhorho (39) and C_rho (45).

For the rigid loop, eqs. (39) and (45) of the paper give the payload's
task-space motion equation

    M_rhorho(rho) rhoddot + C_rho(rho, rhodot) rhodot = tau_hat,
    M_rhorho = J_1theta^-T M_zz,rr J_1theta^-1,                              (39)

evaluated at the rigid inverse kinematics ``theta_i = F_ri^-1(rho)``. This
module computes it in closed form, fast enough for a controller that calls
it at every integrator stage, for float and (through the same code) for
AutoDiffXd and complex scalars.

Closed form
-----------
The kinetic energy of the rigid loop splits into the payload's, which is
``1/2 rhodot^T diag{m_P, m_P, I_P} rhodot`` exactly because ``rho`` locates
the payload mass centre (``I_P`` centroidal), and each arm's. Describe arm i
by the *absolute* angles ``beta = (beta_a, beta_b, beta_3)`` of its two
bodies, listed from the ground, and of the payload:

* arm 1: ``(beta_1, beta_2, beta_3)`` = bodies B1, B2 from joint 1;
* arm 2: ``(beta_5, beta_4, beta_3)`` = bodies B5, B4 from joint 6
  (arm 2 is listed from the payload in the paper; here from its ground).

Then ``rho_xy = base_i + s_i sum_k ell_ik e(beta_k)`` with ``e(b) = (cos b,
sin b)``, ``s_1 = +1``, ``s_2 = -1``, ``ell_1 = (L_1, L_2, x_P)``, ``ell_2 =
(L_5, L_4, L_P - x_P)``, and ``phi = beta_3 - pi``, so the Jacobian
``J_beta = d rho / d beta`` is explicit and so is its inverse ``X = J_beta^-1``
(a 2 x 2 block and a column). Each arm's kinetic energy is
``1/2 betadot^T A(beta) betadot`` with

    A = [[J'_a + m_b L_a^2, c'_b L_a cos(beta_b - beta_a), 0],
         [sym,              J'_b,                          0],
         [0,                0,                             0]] + P^T I_m P,

where ``m``, ``c'``, ``J'`` are the lumped rigid body's (rotor + link +
stator) mass and first and second moments about its *ground-side* joint,
``L`` its joint-to-joint length, ``P`` the constant map ``theta_i = P
beta`` and ``I_m`` the arm's three motor inertias (docs/model.md section 3: they act on
the relative joint rates). So

    M_rhorho(rho) = diag{m_P, m_P, I_P} + sum_i X_i^T A_i X_i,

which is eq. (39): both are the kinetic energy of the closed loop written in
``rhodot`` (the tests compare it with ``J_1theta^-T M_zz,rr J_1theta^-1``
from :mod:`drake_flexloop.model.modal`).

Derivative and C_rho
--------------------
``beta_i(rho)`` has ``d beta_i / d rho = X_i``, and ``dJ_beta / d beta_j``
has one non-zero column ``u_j = -s ell_j (e(beta_j), 0)``. With ``W = A X U``
(``U`` the columns ``u_j``) the derivative is exact and explicit:

    dM/drho_k = sum_i X_i^T [ (X_0k - X_1k) dA_01 (E_01 + E_10)
                              - W diag(X[:, k]) - (W diag(X[:, k]))^T ] X_i,

``dA_01 = c'_b L_a sin(beta_b - beta_a)``. ``C_rho`` uses the Christoffel
symbols of ``M_rhorho``, ``C_kj = 1/2 sum_i (dM_kj/drho_i + dM_ki/drho_j -
dM_ij/drho_k) rhodot_i``, so that ``C_rho rhodot = Mdot rhodot - 1/2
d(rhodot^T M rhodot)/drho`` (eq. 45) and ``Mdot - 2 C_rho`` is skew.

Inverse kinematics is the rig's one
(:func:`drake_flexloop.model.kinematics_kernel.rigid_ik_beta`, with the rig's
elbow branches). For non-float scalars (AutoDiffXd, complex) the
float solution is refined by one Newton step in the scalar type, ``beta =
beta_0 + X(beta_0) (rho - F(beta_0))``, which carries the exact first
derivative ``d beta / d rho = X``.

Units: m, rad, kg, kg m^2; M_rhorho in kg (x, y rows and columns), kg m
(cross terms with phi) and kg m^2 (phi).
"""

from __future__ import annotations

import weakref

import numpy as np

from drake_flexloop.model.kernels import generic, kernel
from drake_flexloop.model.kinematics import rigid_ik_absolute
from drake_flexloop.model.kinematics_kernel import ARM_JOINT_MAP, ARM_STRIDE, arm_geometry, arm_table, rigid_arm_poses_into
from drake_flexloop.model.scalar_math import values, wrap_angle
from drake_flexloop.model.rig import PAYLOAD, Rig

__all__ = [
    "TaskSpaceModel",
    "task_space_model",
    "lumped_rigid_bodies",
    "task_space_mass_matrix",
    "task_space_mass_matrix_derivative",
    "task_space_coriolis",
    "task_space_parameters",
]

# Array index of the bodies of each arm, from the arm's ground: (a, b).
_ARM_BODIES = ((0, 1), (4, 3))
# theta_i = P_i beta_i: arm 1 (theta_1, theta_2, theta_3) from (beta_1, beta_2, beta_3);
# arm 2 (theta_4, theta_5, theta_6) from (beta_5, beta_4, beta_3), docs/model.md section 2:
# theta_4 = beta_4 - beta_3, theta_5 = beta_5 - beta_4, theta_6 = -beta_5.
_P = ARM_JOINT_MAP
_T = np.linalg.inv(_P)  # beta_i = T_i theta_i (exact: entries 0, +-1)
_T = np.round(_T)


def lumped_rigid_bodies(rig: Rig):
    """Mass data of the five bodies as rigid bodies (links undeformed): the one source of the lumped bodies.

    Each flexible body lumps its rotor, link and stator; the payload is as
    given. Moments are about the body's *inboard* joint, along its axis. The
    task-space model (39), (45) and the design plant's MultibodyPlant
    (:func:`drake_flexloop.systems.rigid_loop_plant.lumped_body_inertias`) both use it.

    Returns
    -------
    mass : (5,) ndarray, kg
    first_moment : (5,) ndarray, kg m
    second_moment : (5,) ndarray, kg m^2 (polar, about z)

    Notes
    -----
    The link's mass integrals come from the rig's virtual mass points, which
    reproduce ``int rho phi phi^T dxi`` with ``phi = (1, xi, ...)`` exactly
    (:mod:`drake_flexloop.model.rig`): ``sum w u0^2 = m``, ``sum w u0 ux =`` first
    moment, ``sum w ux^2 =`` second moment. So the result does not depend on
    the number of modes per link.
    """
    w, u0, ux = rig.link_w, rig.link_u0, rig.link_ux
    x_st = rig.tip_x + rig.stator_com  # stator mass centre, body x
    mass = rig.rotor_mass + (w * u0 * u0).sum(axis=1) + rig.stator_mass
    first = rig.rotor_mass * rig.rotor_com + (w * u0 * ux).sum(axis=1) + rig.stator_mass * x_st
    second = (
        rig.rotor_inertia_cm
        + rig.rotor_mass * rig.rotor_com**2
        + (w * ux * ux).sum(axis=1)
        + rig.stator_inertia_cm
        + rig.stator_mass * x_st**2
    )
    # The payload has no link and no stator.
    mass[PAYLOAD] = rig.rotor_mass[PAYLOAD]
    first[PAYLOAD] = rig.rotor_mass[PAYLOAD] * rig.rotor_com[PAYLOAD]
    second[PAYLOAD] = rig.rotor_inertia_cm[PAYLOAD] + rig.rotor_mass[PAYLOAD] * rig.rotor_com[PAYLOAD] ** 2
    return mass, first, second


#: Slots of :func:`task_space_parameters`: the arms' table of
#: :func:`~drake_flexloop.model.kinematics_kernel.arm_table` (per arm: ground joint, s ell (3), elbow side), then
#: A_0 (2, 3, 3), A_12 (2), diag{m_P, m_P, I_P} (3). ``_TP_SELL + ARM_STRIDE * i + j`` is arm i's s ell_j.
_TP_SELL, _TP_A0, _TP_A12, _TP_MP, _TP_SIZE = 2, 12, 30, 32, 35


@kernel
def beta_from_theta_into(theta, rho_phi, beta):
    """Absolute angles (2, 3) of joint angles theta (6, rad), beta_3 set to ``rho_phi + pi`` (unwrapped, as
    :func:`rigid_ik_beta`): arm 1 beta_1 = t_1, beta_2 = t_1 + t_2; arm 2 beta_5 = -t_6, beta_4 = beta_5 - t_5."""
    beta[0, 0] = theta[0]
    beta[0, 1] = theta[0] + theta[1]
    beta[1, 0] = -theta[5]
    beta[1, 1] = -theta[5] - theta[4]
    beta[0, 2] = rho_phi + np.pi
    beta[1, 2] = rho_phi + np.pi


@kernel
def _add_congruence(X, A, out):
    """out += X^T A X for (3, 3) arrays, by loops (any scalar type)."""
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for p in range(3):
                for q in range(3):
                    acc = acc + X[p, a] * A[p, q] * X[q, b]
            out[a, b] = out[a, b] + acc


@kernel
def mass_and_coriolis_into(tp, beta, rho_dot, M, dM, C):
    """M_rhorho (39) into ``M`` (3, 3), its derivative dM[k] = dM/drho_k into ``dM`` (3, 3, 3) and C_rho (45)
    by the Christoffel symbols into ``C`` (3, 3), at the absolute angles ``beta`` (2, 3) of the rigid loop
    and the payload rate ``rho_dot`` (3). The closed form of the module docstring; kg, kg m, kg m^2 (and per
    second for C). Any scalar type."""
    for a in range(3):
        for b in range(3):
            M[a, b] = 0.0
            for k in range(3):
                dM[k, a, b] = 0.0
    for a in range(3):
        M[a, a] = M[a, a] + tp[_TP_MP + a]
    X = np.empty((3, 3))
    A = np.empty((3, 3))
    W = np.empty((3, 3))
    G = np.empty((3, 3))
    cb = np.empty(3)
    sb = np.empty(3)
    for i in range(2):
        for j in range(3):
            cb[j] = np.cos(beta[i, j])
            sb[j] = np.sin(beta[i, j])
        sl0 = tp[_TP_SELL + ARM_STRIDE * i]
        sl1 = tp[_TP_SELL + ARM_STRIDE * i + 1]
        sl2 = tp[_TP_SELL + ARM_STRIDE * i + 2]
        # X = J_beta^-1 for J_beta = [[B, v], [0, 1]], B_0j = -s ell_j sin beta_j, B_1j = s ell_j cos beta_j
        B00, B01, v0 = -sl0 * sb[0], -sl1 * sb[1], -sl2 * sb[2]
        B10, B11, v1 = sl0 * cb[0], sl1 * cb[1], sl2 * cb[2]
        det = B00 * B11 - B01 * B10
        X[0, 0] = B11 / det
        X[0, 1] = -B01 / det
        X[1, 0] = -B10 / det
        X[1, 1] = B00 / det
        X[0, 2] = -(X[0, 0] * v0 + X[0, 1] * v1)
        X[1, 2] = -(X[1, 0] * v0 + X[1, 1] * v1)
        X[2, 0] = 0.0
        X[2, 1] = 0.0
        X[2, 2] = 1.0
        delta = beta[i, 1] - beta[i, 0]
        a12 = tp[_TP_A12 + i] * np.cos(delta)
        for a in range(3):
            for b in range(3):
                A[a, b] = tp[_TP_A0 + 9 * i + 3 * a + b]
        A[0, 1] = A[0, 1] + a12
        A[1, 0] = A[1, 0] + a12
        # M += X^T A X; W = A X U with U_0j = -s ell_j cos beta_j, U_1j = -s ell_j sin beta_j, U_2j = 0
        _add_congruence(X, A, M)
        for a in range(3):
            for j in range(3):
                sl = tp[_TP_SELL + ARM_STRIDE * i + j]
                acc = 0.0
                for p in range(3):
                    ax = 0.0
                    for q in range(3):
                        ax = ax + A[a, q] * X[q, p]
                    if p == 0:
                        acc = acc + ax * (-sl * cb[j])
                    elif p == 1:
                        acc = acc + ax * (-sl * sb[j])
                W[a, j] = acc
        da = tp[_TP_A12 + i] * np.sin(delta)
        for k in range(3):
            # G_k = dA_k (E_01 + E_10) - W diag(X[:, k]) - (W diag(X[:, k]))^T, dA_k = dA (X_0k - X_1k)
            dak = da * (X[0, k] - X[1, k])
            for a in range(3):
                for b in range(3):
                    G[a, b] = -W[a, b] * X[b, k] - W[b, a] * X[a, k]
            G[0, 1] = G[0, 1] + dak
            G[1, 0] = G[1, 0] + dak
            _add_congruence(X, G, dM[k])
    # C_kj = 1/2 sum_i (dM_kj/drho_i + dM_ki/drho_j - dM_ij/drho_k) rhodot_i
    for k in range(3):
        for j in range(3):
            acc = 0.0
            for i in range(3):
                acc = acc + (dM[i, k, j] + dM[j, k, i] - dM[k, i, j]) * rho_dot[i]
            C[k, j] = 0.5 * acc


@kernel
def _mass_and_coriolis_along(tp, theta, rho, rho_dot, M, C):
    """:func:`mass_and_coriolis_into` at each row of a path (theta (k, 6), rho (k, 3), rho_dot (k, 3))."""
    beta = np.empty((2, 3))
    dM = np.empty((3, 3, 3))
    for r in range(theta.shape[0]):
        beta_from_theta_into(theta[r], rho[r, 2], beta)
        mass_and_coriolis_into(tp, beta, rho_dot[r], M[r], dM, C[r])



class TaskSpaceModel:
    """Closed-form rigid task-space model of the rig (see the module docstring).

    Build it once per rig (:func:`task_space_model` caches one); every method
    takes a payload pose ``rho = [x, y, phi]`` (m, m, rad).

    Parameters
    ----------
    rig : Rig
        The rig. Only its rigid geometry and rigid mass distribution are used
        (the links undeformed), so a rig with any number of modes per link
        gives the same model as the rigid rig (N = 0).
    """

    def __init__(self, rig: Rig):
        self.rig = rig
        L = rig.body_length
        x_P, L_P = rig.payload_com, rig.payload_length
        self._base = np.array([rig.joint1_position, rig.joint6_position], dtype=float)  # (2, 2)
        self._s = np.array([1.0, -1.0])  # (2,)
        self._ell = np.array([[L[0], L[1], x_P], [L[4], L[3], L_P - x_P]])  # (2, 3)
        self._s_ell = self._s[:, None] * self._ell  # (2, 3)
        m, c, J = lumped_rigid_bodies(rig)
        # Moments about the ground-side joint of each body: the inboard joint
        # for arm 1, the outboard joint for arm 2 (c' = m L - c, J' = J - 2 c L + m L^2).
        c_g = c.copy()
        J_g = J.copy()
        for b in (3, 4):
            c_g[b] = m[b] * L[b] - c[b]
            J_g[b] = J[b] - 2.0 * c[b] * L[b] + m[b] * L[b] ** 2
        A11 = np.empty(2)
        A12 = np.empty(2)
        A22 = np.empty(2)
        for i, (a, b) in enumerate(_ARM_BODIES):
            A11[i] = J_g[a] + m[b] * L[a] ** 2
            A12[i] = c_g[b] * L[a]
            A22[i] = J_g[b]
        self._A12 = A12
        I_m = rig.motor_inertia
        D = np.stack([_P[i].T @ np.diag(I_m[3 * i:3 * i + 3]) @ _P[i] for i in range(2)])
        A0 = D.copy()
        A0[:, 0, 0] += A11
        A0[:, 1, 1] += A22
        self._A0 = A0  # (2, 3, 3): the constant part of A
        self._M_payload = np.diag(
            [rig.rotor_mass[PAYLOAD], rig.rotor_mass[PAYLOAD], rig.rotor_inertia_cm[PAYLOAD]]
        )
        self._geometry = arm_geometry(rig)
        #: The flat parameter array of the kernels (:func:`task_space_parameters`).
        self.parameters = task_space_parameters(rig, self)

    # ---- kinematics in absolute angles --------------------------------------

    @staticmethod
    def beta_from_theta(theta):
        """Absolute angles (2, 3) [arm 1: beta_1, beta_2, beta_3; arm 2: beta_5, beta_4, beta_3] of theta (6,).

        Any scalar type; leading batch axes are allowed (``theta`` (..., 6)).
        """
        theta = np.asarray(theta)
        th = theta.reshape(theta.shape[:-1] + (2, 3))
        return (_T @ th[..., None])[..., 0]

    def jacobian_beta(self, beta):
        """J_beta = d rho / d beta of each arm, (..., 2, 3, 3), for beta (..., 2, 3)."""
        beta = np.asarray(beta)
        c = np.cos(beta)
        s = np.sin(beta)
        J = np.zeros(beta.shape[:-1] + (3, 3), dtype=c.dtype)
        J[..., 0, :] = -self._s_ell * s
        J[..., 1, :] = self._s_ell * c
        J[..., 2, 2] = 1.0
        return J

    def pose_from_beta(self, beta):
        """rho = [x, y, phi] through each arm, (..., 2, 3), phi wrapped to (-pi, pi]."""
        beta = np.asarray(beta)
        c = np.cos(beta)
        s = np.sin(beta)
        xy = np.stack([(self._s_ell * c).sum(axis=-1), (self._s_ell * s).sum(axis=-1)], axis=-1)
        xy = xy + self._base
        phi = wrap_angle(beta[..., 2] - np.pi)
        return np.concatenate([xy, phi[..., None]], axis=-1)

    def arm_motion(self, arm: int, theta_i, thetadot_i, thetaddot_i):
        """Rigid pose, rate and acceleration of the payload through one arm.

        ``rho = F_i(theta_i, 0)``, ``rhodot = J_itheta thetadot_i``,
        ``rhoddot = J_itheta thetaddot_i + Jdot_itheta thetadot_i``, for
        ``arm`` 1 or 2 and arrays (..., 3) of that arm's joint angles, rates
        and accelerations. Returns three (..., 3) arrays.
        """
        if arm not in (1, 2):
            raise ValueError(f"arm must be 1 or 2, got {arm!r}")
        i = arm - 1
        T = _T[i]
        beta = np.asarray(theta_i) @ T.T
        bd = np.asarray(thetadot_i) @ T.T
        bdd = np.asarray(thetaddot_i) @ T.T
        c, s = np.cos(beta), np.sin(beta)
        sl = self._s_ell[i]
        # d e(b)/dt = bd S e(b); d^2/dt^2 = bdd S e - bd^2 e
        x = self._base[i, 0] + (sl * c).sum(axis=-1)
        y = self._base[i, 1] + (sl * s).sum(axis=-1)
        xd = (-sl * s * bd).sum(axis=-1)
        yd = (sl * c * bd).sum(axis=-1)
        xdd = (sl * (-s * bdd - c * bd**2)).sum(axis=-1)
        ydd = (sl * (c * bdd - s * bd**2)).sum(axis=-1)
        phi = wrap_angle(beta[..., 2] - np.pi)
        rho = np.stack([x, y, phi], axis=-1)
        rhodot = np.stack([xd, yd, bd[..., 2]], axis=-1)
        rhoddot = np.stack([xdd, ydd, bdd[..., 2]], axis=-1)
        return rho, rhodot, rhoddot

    @staticmethod
    def _inverse(J):
        """X = J^-1 for J = [[B, v], [0, 1]] (2 x 2 block B), any scalar type, (..., 3, 3)."""
        B00, B01, B10, B11 = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
        v0, v1 = J[..., 0, 2], J[..., 1, 2]
        det = B00 * B11 - B01 * B10
        X = np.zeros(J.shape, dtype=J.dtype)
        X[..., 0, 0] = B11 / det
        X[..., 0, 1] = -B01 / det
        X[..., 1, 0] = -B10 / det
        X[..., 1, 1] = B00 / det
        X[..., 0, 2] = -(X[..., 0, 0] * v0 + X[..., 0, 1] * v1)
        X[..., 1, 2] = -(X[..., 1, 0] * v0 + X[..., 1, 1] * v1)
        X[..., 2, 2] = 1.0
        return X

    def beta_from_rho(self, rho):
        """Absolute angles (2, 3) of the rigid IK theta_i = F_ri^-1(rho).

        Float ``rho`` (3,) uses the rig's inverse kinematics directly
        (:func:`drake_flexloop.model.kinematics.rigid_ik_absolute`). For
        other scalar types (AutoDiffXd object arrays, complex) the float
        solution at the values of ``rho`` is refined by one Newton step in the
        scalar type, which gives the exact value and first derivative.

        Raises
        ------
        UnreachablePoseError, SingularConfigurationError
            As :func:`drake_flexloop.model.kinematics.rigid_inverse_kinematics`.
        """
        rho = np.asarray(rho)
        generic = rho.dtype != float
        rho_f = values(rho) if generic else rho
        beta = rigid_ik_absolute(self.rig, rho_f)
        if not generic:
            return beta
        X = self._inverse(self.jacobian_beta(beta))
        F = self.pose_from_beta(beta)  # (2, 3); phi of F equals rho_f[2] up to wrapping
        res = rho[None, :] - F
        res[:, 2] = rho[2] - rho_f[2]
        return beta + (X @ res[:, :, None])[:, :, 0]

    # ---- mass matrix and its derivative ----------------------------------------

    def _terms(self, beta, rho_dot=None):
        """M (3, 3), dM (3, 3, 3) and C (3, 3) at the absolute angles beta (2, 3) by :func:`mass_and_coriolis_into`
        (compiled for floats, its generic form for other scalar types)."""
        rd = np.zeros(3) if rho_dot is None else np.asarray(rho_dot)
        floats = np.asarray(beta).dtype == float and rd.dtype == float
        fn = mass_and_coriolis_into if floats else generic(mass_and_coriolis_into)
        dtype = np.result_type(np.asarray(beta).dtype, rd.dtype)  # float, complex or object (AutoDiffXd)
        M = np.empty((3, 3), dtype=dtype)
        dM = np.empty((3, 3, 3), dtype=dtype)
        C = np.empty((3, 3), dtype=dtype)
        fn(self.parameters, np.asarray(beta), rd, M, dM, C)
        return M, dM, C

    def mass_matrix(self, rho):
        """M_rhorho(rho) of eq. (39), (3, 3), symmetric positive definite."""
        return self._terms(self.beta_from_rho(rho))[0]

    def mass_matrix_and_derivative(self, rho):
        """M_rhorho(rho) (3, 3) and dM (3, 3, 3) with dM[k] = dM_rhorho / drho_k."""
        M, dM, _ = self._terms(self.beta_from_rho(rho))
        return M, dM

    def coriolis(self, rho, rho_dot):
        """C_rho(rho, rhodot) of eq. (45), (3, 3), with Mdot - 2 C_rho skew-symmetric."""
        return self._terms(self.beta_from_rho(rho), rho_dot)[2]

    def mass_and_coriolis(self, rho, rho_dot):
        """M_rhorho(rho) and C_rho(rho, rhodot) in one pass (one inverse kinematics)."""
        M, _, C = self._terms(self.beta_from_rho(rho), rho_dot)
        return M, C

    def mass_and_coriolis_along(self, theta, rho, rho_dot):
        """M_rhorho (k, 3, 3) of eq. (39) and C_rho (k, 3, 3) of eq. (45) along a path, in one compiled pass:
        ``theta`` (k, 6) the path's rigid joint angles (its inverse kinematics, known), ``rho`` (k, 3) and
        ``rho_dot`` (k, 3) its poses and rates. Float arrays."""
        theta = np.ascontiguousarray(theta, dtype=float)
        rho = np.ascontiguousarray(rho, dtype=float)
        rho_dot = np.ascontiguousarray(rho_dot, dtype=float)
        M = np.empty((theta.shape[0], 3, 3))
        C = np.empty((theta.shape[0], 3, 3))
        _mass_and_coriolis_along(self.parameters, theta, rho, rho_dot, M, C)
        return M, C

    def rigid_arm_poses(self, theta):
        """F_i(theta_i, 0) (..., 2, 3) and J_itheta(theta_i, 0) (..., 2, 3, 3) of eq. (6) for joint angles theta
        (..., 6): each arm's rigid payload pose [x, y, phi] (m, rad; phi wrapped to (-pi, pi]) and Jacobian. The
        arm kernels of :mod:`drake_flexloop.model.kinematics_kernel` point by point
        (:func:`~drake_flexloop.model.kinematics_kernel.rigid_arm_poses_into`: compiled for floats, its generic
        form for other scalar types)."""
        theta = np.asarray(theta)
        if theta.shape[-1:] != (6,):
            raise ValueError(f"theta must have shape (..., 6), got {theta.shape}")
        lead = theta.shape[:-1]
        floats = theta.dtype.kind in "fiub"
        th = np.ascontiguousarray(theta.reshape(-1, 6), dtype=float) if floats else theta.reshape(-1, 6)
        dtype = float if floats else object
        F = np.empty((th.shape[0], 2, 3), dtype=dtype)
        J = np.empty((th.shape[0], 2, 3, 3), dtype=dtype)
        (rigid_arm_poses_into if floats else generic(rigid_arm_poses_into))(self._geometry, th, F, J)
        return F.reshape(lead + (2, 3)), J.reshape(lead + (2, 3, 3))


def task_space_parameters(rig: Rig, model: "TaskSpaceModel | None" = None) -> np.ndarray:
    """The flat float array (35,) the task-space kernels read (:func:`rigid_ik_beta`,
    :func:`mass_and_coriolis_into`): the arms' ground bases, s ell, the constant part A_0 and the coefficient
    A_12 of each arm's kinetic-energy matrix, diag{m_P, m_P, I_P} and the elbow sides (module docstring)."""
    m = task_space_model(rig) if model is None else model
    tp = np.concatenate([arm_table(rig), m._A0.ravel(), m._A12, np.diag(m._M_payload)])
    assert tp.size == _TP_SIZE
    return np.ascontiguousarray(tp, dtype=float)


_MODELS: "weakref.WeakKeyDictionary[Rig, TaskSpaceModel]" = weakref.WeakKeyDictionary()


def task_space_model(rig: Rig) -> TaskSpaceModel:
    """The :class:`TaskSpaceModel` of ``rig``, built once and cached per rig object."""
    model = _MODELS.get(rig)
    if model is None:
        model = TaskSpaceModel(rig)
        _MODELS[rig] = model
    return model


def task_space_mass_matrix(rig0: Rig, rho):
    """M_rhorho(rho) = J_1theta^-T M_zz,rr J_1theta^-1 of eq. (39), (3, 3).

    Parameters
    ----------
    rig0 : Rig
        The rigid rig (N = 0): arms (rotors, links, stators), payload and
        motor inertias. A flexible rig gives the same result (its rigid part).
    rho : array_like (3,)
        Payload pose [x, y, phi], m, m, rad; float or AutoDiffXd.
    """
    return task_space_model(rig0).mass_matrix(rho)


def task_space_mass_matrix_derivative(rig0: Rig, rho):
    """M_rhorho(rho) and dM[k] = dM_rhorho/drho_k, (3, 3) and (3, 3, 3), exact closed form."""
    return task_space_model(rig0).mass_matrix_and_derivative(rho)


def task_space_coriolis(rig0: Rig, rho, rho_dot):
    """C_rho(rho, rhodot) of eq. (45), (3, 3), by the Christoffel symbols of M_rhorho.

    ``C_rho rhodot = Mdot rhodot - 1/2 d(rhodot^T M_rhorho rhodot)/drho`` and
    ``Mdot - 2 C_rho`` is skew-symmetric. Units: kg/s (x, y), kg m/s and
    kg m^2/s for the phi rows and columns.
    """
    return task_space_model(rig0).coriolis(rho, rho_dot)
