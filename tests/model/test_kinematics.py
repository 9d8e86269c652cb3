"""Tests of drake_flexloop.model.kinematics: FK/IK, Jacobians (eq. 6), closure (eqs. 1, 14, 17)."""

import numpy as np
import pytest

from drake_flexloop.control.mu_tip import mu_tip_pose
from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.dynamics import null_space_basis
from drake_flexloop.model.modal import null_space_from_svd, reference_configuration
from drake_flexloop.model.rig import build_rig


@pytest.fixture(scope="module")
def rig3(rig_params):
    return build_rig(rig_params, modes_per_link=3)


def _random_q(rig, rng, qe_scale=0.01):
    """A reachable configuration near the reference with deformed links (not closed)."""
    q = reference_configuration(rig, [-0.3 + 0.1 * rng.uniform(-1, 1), 0.75 + 0.05 * rng.uniform(-1, 1), 0.1 * rng.uniform(-1, 1)])
    q[6:] = qe_scale * rng.standard_normal(rig.n_e)
    return q


def _fd_jacobian(f, q, h=1e-6):
    cols = []
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = h
        cols.append((f(q + e) - f(q - e)) / (2 * h))
    return np.array(cols).T


def test_ik_round_trip(rig3):
    """Rigid IK followed by rigid FK through either arm returns the pose, and the loop closes."""
    rng = np.random.default_rng(0)
    for _ in range(10):
        rho = np.array([rng.uniform(-0.55, -0.05), rng.uniform(0.55, 0.9), rng.uniform(-0.2, 0.2)])
        theta = kin.rigid_inverse_kinematics(rig3, rho)
        r1, r2 = kin.rigid_forward_kinematics(rig3, theta)
        # Round-off only: trigonometric identities at the 1e-16 level, times ~1 m.
        np.testing.assert_allclose(r1, rho, atol=1e-12)
        np.testing.assert_allclose(r2, rho, atol=1e-12)
        q = np.zeros(rig3.n)
        q[:6] = theta
        assert np.max(np.abs(kin.closure_residual(rig3, q))) < 1e-12
        # joint 6 reached through the cut chain is at the ground, beta_6 = 0
        np.testing.assert_allclose(kin.joint_positions(rig3, q)[5], rig3.joint6_position, atol=1e-12)


def test_reference_pose_geometry(rig3):
    """At rho = [-0.3, 0.8, 0] the elbows point outward and joints 3-4 are horizontal (docs/model.md section 2)."""
    q = reference_configuration(rig3)
    p = kin.joint_positions(rig3, q)
    assert p[1, 0] > 0.0  # arm 1's elbow on the x > 0 side
    assert p[4, 0] < -0.6  # arm 2's elbow on the x < -0.6 side
    np.testing.assert_allclose(p[2, 1], p[3, 1], atol=1e-12)
    np.testing.assert_allclose(p[2, 0] - p[3, 0], rig3.payload_length, atol=1e-12)
    # the mass centre sits 0.2971 m from joint 3 (c/m of the payload)
    np.testing.assert_allclose(p[2, 0] - (-0.3), 4.667 / 15.71, atol=1e-12)


def test_inward_elbow_choice(rig_params):
    """Switching an elbow choice to inward moves that elbow to the other side of its base-wrist line."""
    import dataclasses

    p_in = dataclasses.replace(rig_params, elbows=dataclasses.replace(rig_params.elbows, arm1="inward", arm2="inward"))
    rig = build_rig(p_in, modes_per_link=0)
    q = reference_configuration(rig)
    p = kin.joint_positions(rig, q)
    assert p[1, 0] < 0.0
    assert p[4, 0] > -0.6
    assert np.max(np.abs(kin.closure_residual(rig, q))) < 1e-12


def test_arm_jacobians_match_finite_differences(rig3):
    """J_1theta, J_1e, J_2theta, J_2e (eq. 6) equal central differences of F_1 and F_2 on a deformed rig."""
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = _random_q(rig3, rng)
        ak = kin.arm_kinematics(rig3, q)
        J1_fd = _fd_jacobian(lambda x: kin.arm_kinematics(rig3, x).rho1, q)
        J2_fd = _fd_jacobian(lambda x: kin.arm_kinematics(rig3, x).rho2, q)
        # Central differences with h = 1e-6: truncation ~h^2 |F'''| ~ 1e-12 times the
        # scale of psi''' (~10 for these modes), round-off ~1e-16/h = 1e-10.
        np.testing.assert_allclose(ak.J1[:, rig3.keep], J1_fd, atol=1e-8)
        np.testing.assert_allclose(ak.J2[:, rig3.keep], J2_fd, atol=1e-8)
        J = kin.arm_jacobians(rig3, q)
        sl = rig3.slices()
        for name, J_fd, block in (("J_1theta", J1_fd, "theta1"), ("J_1e", J1_fd, "q1e"), ("J_2theta", J2_fd, "theta2"),
                                  ("J_2e", J2_fd, "q2e")):
            np.testing.assert_allclose(J[name], J_fd[:, sl[block]], atol=1e-8)
        # F_1 does not depend on arm 2's coordinates, nor F_2 on arm 1's.
        assert np.all(J1_fd[:, sl["theta2"]] == 0) and np.max(np.abs(J1_fd[:, sl["q2e"]])) == 0
        assert np.max(np.abs(J2_fd[:, sl["theta1"]])) == 0 and np.max(np.abs(J2_fd[:, sl["q1e"]])) == 0


def test_constraint_jacobian_is_eq14(rig3):
    """J_c equals [J_1theta, -J_2theta, J_1e, -J_2e] and the finite-difference Jacobian of F_1 - F_2."""
    rng = np.random.default_rng(2)
    q = _random_q(rig3, rng)
    J = kin.arm_jacobians(rig3, q)
    Jc = kin.constraint_jacobian(rig3, q)
    expected = np.hstack([J["J_1theta"], -J["J_2theta"], J["J_1e"], -J["J_2e"]])
    np.testing.assert_allclose(Jc, expected, atol=1e-14)
    Jc_fd = _fd_jacobian(lambda x: kin.closure_residual(rig3, x), q)
    np.testing.assert_allclose(Jc, Jc_fd, atol=1e-8)


def test_constraint_bias_matches_finite_difference(rig3):
    """Jdot_c qdot equals the central difference of J_c(q + t qdot) qdot at t = 0."""
    rng = np.random.default_rng(3)
    q = _random_q(rig3, rng)
    qdot = rng.standard_normal(rig3.n)
    qdot[6:] *= 0.3
    h = 1e-6
    fd = (kin.constraint_jacobian(rig3, q + h * qdot) @ qdot - kin.constraint_jacobian(rig3, q - h * qdot) @ qdot) / (2 * h)
    # same error budget as the Jacobian check, with |qdot| ~ 3
    np.testing.assert_allclose(kin.constraint_bias(rig3, q, qdot), fd, atol=1e-7)


def test_eq17_relations(rig3):
    """R from the SVD of J_c takes the form (16) and obeys eq. (17): J_1theta = J_2theta Rhat_theta_r, etc."""
    q = reference_configuration(rig3)
    Jc = kin.constraint_jacobian(rig3, q)
    R = null_space_from_svd(rig3, Jc)
    np.testing.assert_allclose(Jc @ R, 0.0, atol=1e-12)
    n, N2 = rig3.n, 2 * rig3.N
    np.testing.assert_allclose(R[0:3, 0:3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[0:3, 3:], 0.0, atol=1e-12)
    np.testing.assert_allclose(R[6:, 0:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(R[6:, 3:], np.eye(n - 6), atol=1e-12)
    J = kin.arm_jacobians(rig3, q)
    Rtr, Rte1, Rte2 = R[3:6, 0:3], R[3:6, 3:3 + N2], R[3:6, 3 + N2:]
    np.testing.assert_allclose(J["J_1theta"], J["J_2theta"] @ Rtr, atol=1e-12)
    np.testing.assert_allclose(J["J_1e"], J["J_2theta"] @ Rte1, atol=1e-12)
    np.testing.assert_allclose(J["J_2e"], -J["J_2theta"] @ Rte2, atol=1e-12)
    # and the closed form used by the null-space dynamics
    np.testing.assert_allclose(null_space_basis(rig3, Jc), R, atol=1e-10)


def test_small_deflection_moves_payload_by_J1e(rig3):
    """A small tip deflection of link 1 moves the payload by J_1e q_1e to first order (flexible FK)."""
    q = reference_configuration(rig3)
    J = kin.arm_jacobians(rig3, q)
    dq = np.zeros(rig3.n)
    dq[6] = 1e-5
    drho = kin.payload_pose(rig3, q + dq) - kin.payload_pose(rig3, q)
    # One-sided: the second-order remainder is ~ 1/2 (psi'(l) q)^2 * 1 m ~ 2e-9 m
    # (tip rotation 7e-5 rad); the symmetric difference removes it, leaving ~1e-13.
    np.testing.assert_allclose(drho, J["J_1e"][:, 0] * 1e-5, atol=1e-8)
    drho_sym = 0.5 * (kin.payload_pose(rig3, q + dq) - kin.payload_pose(rig3, q - dq))
    np.testing.assert_allclose(drho_sym, J["J_1e"][:, 0] * 1e-5, atol=1e-12)


def test_mu_tip_pose_limits(rig3):
    """rho_mu of eq. (9) is rho at mu = 1 and the C-weighted rigid FK at mu = 0."""
    rng = np.random.default_rng(4)
    q = _random_q(rig3, rng)
    rho = kin.payload_pose(rig3, q)
    np.testing.assert_allclose(mu_tip_pose(rig3, q, mu=1.0, C1=0.3), rho, atol=1e-15)
    r1, r2 = kin.rigid_forward_kinematics(rig3, q[:6])
    np.testing.assert_allclose(mu_tip_pose(rig3, q, mu=0.0, C1=0.3), 0.3 * r1 + 0.7 * r2, atol=1e-15)
    with pytest.raises(ValueError, match="mu"):
        mu_tip_pose(rig3, q, mu=1.2, C1=0.3)
    with pytest.raises(ValueError, match="C1"):
        mu_tip_pose(rig3, q, mu=0.5, C1=1.0)


@pytest.mark.parametrize("rho", [[-0.3, 1.4, 0.0], [2.0, 0.0, 0.0], [-0.3, 0.0, 0.0]])
def test_unreachable_pose_raises(rig3, rho):
    """A pose out of reach raises UnreachablePoseError naming rho and the reach range, never NaN."""
    with pytest.raises(kin.UnreachablePoseError, match=r"rho = .*unreachable.*\[") as err:
        kin.rigid_inverse_kinematics(rig3, rho)
    assert "arm" in str(err.value)


def test_straight_arm_is_singular(rig3):
    """A pose that stretches arm 1 straight raises SingularConfigurationError."""
    # Put joint 3 exactly at full reach of arm 1 along +y from joint 1: the mass centre is
    # then x_P along the payload axis (phi = 0 -> axis along -x).
    L = rig3.body_length[0] + rig3.body_length[1]
    rho = [-rig3.payload_com, L, 0.0]
    with pytest.raises(kin.SingularConfigurationError, match="straight or folded"):
        kin.rigid_inverse_kinematics(rig3, rho)


@pytest.mark.parametrize("rho", [[np.nan, 0.8, 0.0], [0.0, 0.8], "abc"])
def test_bad_pose_input(rig3, rho):
    """Non-finite or malformed rho raises ValueError instead of propagating NaN."""
    with pytest.raises(ValueError, match="rho"):
        kin.rigid_inverse_kinematics(rig3, rho)


def test_wrap_angle():
    """wrap_angle maps to (-pi, pi] and keeps pi."""
    a = np.array([np.pi, -np.pi, 3 * np.pi + 0.1, -0.2, 7.0])
    w = kin.wrap_angle(a)
    assert np.all(w <= np.pi) and np.all(w > -np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)


def test_payload_poses_equal_the_chain(rig3):
    """F_1, F_2 as the truth plant outputs them (dynamics_kernel.payload_poses: the arm kernels from the link tips,
    compiled) equal the cut chain's kernel (arm_kinematics: dynamics_kernel._cut_chain_arms) and, for F_1's position,
    the numpy walk chain_state on a deformed rig, to rounding (lengths ~1 m)."""
    from drake_flexloop.model.dynamics_kernel import payload_poses

    rng = np.random.default_rng(5)
    for _ in range(5):
        q = _random_q(rig3, rng)
        ak = kin.arm_kinematics(rig3, q)
        r1, r2 = payload_poses(rig3, q)
        np.testing.assert_allclose(r1, ak.rho1, rtol=0, atol=1e-13)
        np.testing.assert_allclose(r2, ak.rho2, rtol=0, atol=1e-13)
        # and the numpy position walk of the chain (chain_state): joint 3 + R(beta_3) (x_P, 0)
        cs = kin.chain_state(rig3, q)
        np.testing.assert_allclose(r1[:2], cs.p[2] + cs.R[2] @ [rig3.payload_com, 0.0], rtol=0, atol=1e-13)
