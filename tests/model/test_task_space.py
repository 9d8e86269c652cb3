"""Tests of drake_flexloop.model.task_space: M_rhorho (39), its derivative and C_rho (45)."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.dynamics import forward_dynamics_null_space
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.kinematics import rigid_arm_jacobians
from drake_flexloop.model.task_space import (
    lumped_rigid_bodies,
    task_space_coriolis,
    task_space_mass_matrix,
    task_space_mass_matrix_derivative,
    task_space_model,
)

M_P = np.array([15.7, 15.7, 0.537])  # the paper's controller model


@pytest.fixture(scope="module")
def rig0(rig_params):
    return build_rig(rig_params, modes_per_link=0)


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


def _poses(n, seed):
    rng = np.random.default_rng(seed)
    return [
        np.array([rng.uniform(-0.5, -0.1), rng.uniform(0.6, 0.9), rng.uniform(-0.3, 0.3)]) for _ in range(n)
    ]


def test_lumped_bodies_match_the_tables(rig0, rig_params):
    """Lumped rigid mass data equal rotor + uniform link + stator of Table 1 (and the payload as given)."""
    m, c, J = lumped_rigid_bodies(rig0)
    B = rig_params.bodies
    for b, body in zip((0, 1, 3, 4), (B.B1, B.B2, B.B4, B.B5)):
        r, L, s = body.rotor, body.link, body.stator
        a = r.length + L.length
        m_ref = r.mass + L.mass + s.mass
        c_ref = r.first_moment + L.mass * (r.length + L.length / 2) + s.first_moment + s.mass * a
        J_ref = (
            r.second_moment
            + L.mass * (r.length**2 + r.length * L.length + L.length**2 / 3)
            + s.second_moment
            + 2 * a * s.first_moment
            + s.mass * a**2
        )
        # The virtual mass points reproduce the beam integrals to round-off.
        np.testing.assert_allclose([m[b], c[b], J[b]], [m_ref, c_ref, J_ref], rtol=1e-12)
    P = rig_params.payload
    np.testing.assert_allclose([m[2], c[2], J[2]], [P.mass, P.first_moment, P.second_moment], rtol=1e-14)


def test_rigid_arm_jacobians_match_the_chain(rig0):
    """The closed-form J_1theta, J_2theta equal the blocks J_1theta, -J_2theta of the cut chain's constraint
    Jacobian (eq. 14) at zero deflection."""
    for rho in _poses(8, 1):
        theta = kin.rigid_inverse_kinematics(rig0, rho)
        Jc = kin.constraint_jacobian(rig0, theta)
        J = rigid_arm_jacobians(rig0, theta)
        np.testing.assert_allclose(J[0], Jc[:, 0:3], atol=1e-13)
        np.testing.assert_allclose(J[1], -Jc[:, 3:6], atol=1e-13)


def test_mass_matrix_equals_eq39_from_modal_analysis(rig0):
    """The closed form equals J_1theta^-T M_zz,rr J_1theta^-1 built from dynamics.mass_matrix and R (eq. 16)."""
    for rho in [rig0.reference_pose] + _poses(6, 2):
        ma = modal_analysis(rig0, rho)
        X = np.linalg.inv(ma.J_1theta)
        ref = X.T @ ma.M_zz_rr @ X
        M = task_space_mass_matrix(rig0, rho)
        # Two independent routes: round-off of a few ulps times cond(J_1theta) ~ 10.
        np.testing.assert_allclose(M, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_flexible_rig_gives_the_rigid_part(rig0, rig2):
    """A rig with 2 modes per link gives the same M_rhorho: only the undeformed mass distribution enters."""
    rho = rig0.reference_pose
    np.testing.assert_allclose(task_space_mass_matrix(rig2, rho), task_space_mass_matrix(rig0, rho), rtol=1e-12)


def test_mass_matrix_spd_and_far_from_M_P(rig0):
    """At the reference pose M_rhorho is SPD and far from M_P = diag(15.7, 15.7, 0.537), above all in phi."""
    M = task_space_mass_matrix(rig0, rig0.reference_pose)
    np.testing.assert_allclose(M, M.T, atol=1e-14 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    d = np.diag(M)
    # Measured: diag = (21.69 kg, 29.09 kg, 1.826 kg m^2); ratios 1.38, 1.85, 3.40.
    np.testing.assert_allclose(d, [21.69, 29.09, 1.826], rtol=2e-3)
    ratio = d / M_P
    assert ratio[2] > 3.0 and ratio[2] > ratio[0] and ratio[2] > ratio[1]
    assert np.all(ratio > 1.3)


def test_derivative_matches_complex_step_and_finite_differences(rig0):
    """dM/drho equals a complex-step derivative to round-off and central differences to truncation error."""
    model = task_space_model(rig0)
    for rho in [rig0.reference_pose] + _poses(4, 3):
        M, dM = task_space_mass_matrix_derivative(rig0, rho)
        scale = np.abs(dM).max()
        for k in range(3):
            r = rho.astype(complex)
            r[k] += 1e-30j
            cs = model.mass_matrix(r).imag / 1e-30
            # Complex step has no subtraction error: agreement to round-off.
            np.testing.assert_allclose(dM[k], cs, atol=1e-12 * scale)
            h = 1e-5
            e = np.zeros(3)
            e[k] = h
            fd = (model.mass_matrix(rho + e) - model.mass_matrix(rho - e)) / (2 * h)
            # Central differences: truncation h^2 |M'''| / 6 ~ 1e-10 |M'''|; observed <= 1e-7 relative.
            np.testing.assert_allclose(dM[k], fd, atol=1e-6 * scale)
        np.testing.assert_allclose(M, model.mass_matrix(rho), rtol=1e-15)


def test_coriolis_satisfies_eq45_and_skew_symmetry(rig0):
    """C_rho rhodot = Mdot rhodot - 1/2 d(rhodot^T M rhodot)/drho (eq. 45) and Mdot - 2 C_rho is skew."""
    rng = np.random.default_rng(4)
    model = task_space_model(rig0)
    for rho in [rig0.reference_pose] + _poses(4, 5):
        rd = rng.standard_normal(3) * [0.3, 0.3, 1.0]
        M, dM = task_space_mass_matrix_derivative(rig0, rho)
        C = task_space_coriolis(rig0, rho, rd)
        Mdot = np.einsum("ikj,i->kj", dM, rd)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-13 * np.abs(Mdot).max())
        # gradient of the quadratic form by complex step (exact), independent of dM
        grad = np.empty(3)
        for k in range(3):
            r = rho.astype(complex)
            r[k] += 1e-30j
            grad[k] = (rd @ model.mass_matrix(r) @ rd).imag / 1e-30
        np.testing.assert_allclose(C @ rd, Mdot @ rd - 0.5 * grad, atol=1e-12 * np.abs(Mdot @ rd).max())


def test_the_batched_model_along_a_path_equals_the_model_pose_by_pose(rig0):
    """mass_and_coriolis_along (one vectorised pass over a path of k poses, from their joint angles) equals
    mass_and_coriolis at each pose (its own inverse kinematics; checked above by complex step and eq. 45)."""
    rng = np.random.default_rng(6)
    model = task_space_model(rig0)
    rho = np.array([rig0.reference_pose] + _poses(6, 7))
    rd = rng.standard_normal(rho.shape) * [0.3, 0.3, 1.0]
    theta = np.array([kin.rigid_inverse_kinematics(rig0, r) for r in rho])
    M, C = model.mass_and_coriolis_along(theta, rho, rd)
    for k in range(len(rho)):
        M_k, C_k = model.mass_and_coriolis(rho[k], rd[k])
        np.testing.assert_allclose(M[k], M_k, rtol=0, atol=1e-13 * np.abs(M_k).max())
        np.testing.assert_allclose(C[k], C_k, rtol=0, atol=1e-13 * np.abs(C_k).max())


def test_task_space_dynamics_agree_with_null_space_forward_dynamics(rig0):
    """tau from (28) with tau_hat = M rhoddot + C rhodot makes the null-space dynamics give rhoddot."""
    rng = np.random.default_rng(6)
    for C1 in (0.25, 0.5, 0.75):
        for rho in [rig0.reference_pose] + _poses(3, 7):
            rd = rng.standard_normal(3) * [0.3, 0.3, 1.0]
            rdd_wanted = rng.standard_normal(3) * [1.0, 1.0, 3.0]
            theta = kin.rigid_inverse_kinematics(rig0, rho)
            J = rigid_arm_jacobians(rig0, theta)
            qdot = np.concatenate([np.linalg.solve(J[0], rd), np.linalg.solve(J[1], rd)])
            M = task_space_mass_matrix(rig0, rho)
            C = task_space_coriolis(rig0, rho, rd)
            tau_hat = M @ rdd_wanted + C @ rd
            tau = np.concatenate([C1 * J[0].T @ tau_hat, (1 - C1) * J[1].T @ tau_hat])
            res = forward_dynamics_null_space(rig0, theta, qdot, tau)
            ak = kin.arm_kinematics(rig0, theta, qdot)
            rdd = ak.J1[:, :3] @ res.qddot[:3] + ak.a1
            # Two independent methods (closed form vs. cut-chain M, f_non and R of eq. 16):
            # round-off times cond(M_zz) ~ 1e3 gives ~1e-12 relative.
            np.testing.assert_allclose(rdd, rdd_wanted, atol=1e-9 * np.abs(rdd_wanted).max())
            # and through arm 2 the same payload acceleration (the loop stays closed)
            rdd2 = ak.J2[:, 3:6] @ res.qddot[3:6] + ak.a2
            np.testing.assert_allclose(rdd2, rdd_wanted, atol=1e-9 * np.abs(rdd_wanted).max())


def test_autodiff_path_gives_exact_values_and_gradients(rig0):
    """On AutoDiffXd, M_rhorho has the float value and the gradient dM/drho (IK by a Newton step)."""
    rho = _poses(1, 8)[0]
    M, dM = task_space_mass_matrix_derivative(rig0, rho)
    rho_ad = InitializeAutoDiff(rho)[:, 0]
    M_ad = task_space_mass_matrix(rig0, rho_ad)
    np.testing.assert_allclose(ExtractValue(M_ad.ravel())[:, 0], M.ravel(), atol=1e-14 * np.abs(M).max())
    G = ExtractGradient(M_ad.ravel())  # (9, 3)
    np.testing.assert_allclose(G, dM.reshape(3, 9).T, atol=1e-12 * np.abs(dM).max())
    # C_rho on AutoDiffXd too (its value)
    rd = np.array([0.1, -0.2, 0.3])
    C_ad = task_space_coriolis(rig0, rho_ad, rd)
    np.testing.assert_allclose(ExtractValue(C_ad.ravel())[:, 0], task_space_coriolis(rig0, rho, rd).ravel(), atol=1e-13)


def test_unreachable_pose_raises(rig0):
    """A pose no arm reaches raises UnreachablePoseError (a ValueError)."""
    with pytest.raises(kin.UnreachablePoseError):
        task_space_mass_matrix(rig0, [-0.3, 2.0, 0.0])
