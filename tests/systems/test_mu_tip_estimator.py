"""Tests of MuTipEstimator and arm2_pose_from_tips (eqs. 6, 8, 9 and the gauge fit of Section 6)."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_flexloop.model import kinematics as K
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.kinematics import arm1_pose_rigid
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator, tip_deflection_map

N_MODES = 2
INPUTS = ("theta", "theta_dot", "strain", "strain_rate")
OUTPUTS = ("rho", "rho_dot", "rho_mu", "rho_mu_dot")


@pytest.fixture(scope="module")
def rig(rig_params):
    return build_rig(rig_params, modes_per_link=N_MODES)


@pytest.fixture(scope="module")
def theta_ref(rig):
    """Rigid IK at the reference pose [-0.3, 0.8, 0]."""
    return K.rigid_inverse_kinematics(rig, rig.reference_pose)


def tip_matrix(rig):
    """(4, 2N): [v_4(l), v_5(l), v_4'(l), v_5'(l)] = M q_2e for the rig's basis."""
    N = rig.N
    B4, B5 = rig.bases[2], rig.bases[3]
    M = np.zeros((4, 2 * N))
    M[0, :N], M[1, N:] = B4.tip_values(), B5.tip_values()
    M[2, :N], M[3, N:] = B4.tip_slopes(), B5.tip_slopes()
    return M


def cubic_strains(rig, coeffs):
    """Gauge strains h v''(x_g) of v = a x^2 + b x^3 per link; coeffs = (a4, b4, a5, b5)."""
    s = rig.params.sensors
    h = s.gauge_distance_from_neutral_axis
    a4, b4, a5, b5 = coeffs
    x4, x5 = np.array(s.gauge_positions_link4), np.array(s.gauge_positions_link5)
    return np.concatenate([h * (2 * a4 + 6 * b4 * x4), h * (2 * a5 + 6 * b5 * x5)])


def cubic_tips(rig, coeffs):
    """[v_4(l), v_5(l), v_4'(l), v_5'(l)] of the cubics, l the link lengths."""
    a4, b4, a5, b5 = coeffs
    l4, l5 = rig.bases[2].length, rig.bases[3].length
    return np.array([a4 * l4**2 + b4 * l4**3, a5 * l5**2 + b5 * l5**3,
                     2 * a4 * l4 + 3 * b4 * l4**2, 2 * a5 * l5 + 3 * b5 * l5**2])


def q2e_with_tips(rig, tips):
    """Clamped-free coordinates q_2e (N = 2) whose tip values and slopes equal ``tips``."""
    assert rig.N == 2
    M = tip_matrix(rig)
    # reorder to per-link 2x2 blocks [psi(l); psi'(l)] q_k = [v_k; v_k']
    q = np.zeros(4)
    for k, (rows, cols) in enumerate((((0, 2), slice(0, 2)), ((1, 3), slice(2, 4)))):
        q[cols] = np.linalg.solve(M[list(rows), cols], tips[list(rows)])
    return q


def make_context(system, u):
    context = system.CreateDefaultContext()
    for i, name in enumerate(INPUTS):
        system.GetInputPort(name).FixValue(context, u[6 * i:6 * i + 6])
    return context


def evaluate(system, u):
    context = make_context(system, u)
    return {name: np.array(system.GetOutputPort(name).Eval(context)) for name in OUTPUTS}


def test_arm2_pose_from_tips_matches_chain_kinematics(rig, theta_ref):
    """F_2 and its Jacobians from the tips equal the cut chain's (payload_pose_arm2, the blocks -J_2theta, -J_2e of
    constraint_jacobian, eq. 14) for random theta_2, q_2e."""
    rng = np.random.default_rng(20000)
    M = tip_matrix(rig)
    for _ in range(20):
        theta2 = theta_ref[3:] + rng.normal(0.0, 0.3, 3)
        q2e = rng.normal(0.0, 0.01, 2 * rig.N)
        tips = M @ q2e
        rho, J_theta, J_tip = K.arm2_pose_from_tips(rig, theta2, tips[:2], tips[2:])
        q = np.zeros(rig.n)
        q[3:6] = theta2
        q[6 + 2 * rig.N:] = q2e
        Jc = K.constraint_jacobian(rig, q)
        sl = rig.slices()
        # Two evaluations of the same trigonometric sums: rounding only
        # (lengths ~ 1 m, so 1e-12 m and 1e-12 per unit).
        np.testing.assert_allclose(rho, K.payload_pose_arm2(rig, theta2, q2e), rtol=0, atol=1e-12)
        np.testing.assert_allclose(J_theta, -Jc[:, sl["theta2"]], rtol=0, atol=1e-12)
        # Chain rule through the tips: J_2e = (d rho / d tips) (d tips / d q_2e).
        np.testing.assert_allclose(J_tip @ M, -Jc[:, sl["q2e"]], rtol=0, atol=1e-12)


def test_arm2_pose_from_tips_jacobians_match_finite_differences(rig, theta_ref):
    """The Jacobians of arm2_pose_from_tips equal central differences, and AutoDiffXd gives the same values and gradients."""
    rng = np.random.default_rng(7)
    theta2 = theta_ref[3:] + rng.normal(0.0, 0.2, 3)
    tips = np.array([4e-3, -3e-3, 1e-2, -2e-2])
    x0 = np.concatenate([theta2, tips])

    def f(x):
        return K.arm2_pose_from_tips(rig, x[:3], x[3:5], x[5:7])[0]

    h = 1e-6
    fd = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(7)])
    rho, J_theta, J_tip = K.arm2_pose_from_tips(rig, x0[:3], x0[3:5], x0[5:7])
    # Central differences: truncation h^2 |f'''| / 6 ~ 1e-13, rounding
    # 1e-16 / h ~ 1e-10: 1e-8 is a safe bound.
    np.testing.assert_allclose(np.hstack([J_theta, J_tip]), fd, rtol=0, atol=1e-8)
    xa = InitializeAutoDiff(x0).ravel()
    rho_ad, J_theta_ad, J_tip_ad = K.arm2_pose_from_tips(rig, xa[:3], xa[3:5], xa[5:7])
    np.testing.assert_allclose(ExtractValue(rho_ad).ravel(), rho, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ExtractGradient(rho_ad), np.hstack([J_theta, J_tip]), rtol=0, atol=1e-14)
    np.testing.assert_allclose(ExtractValue(J_theta_ad), J_theta, rtol=0, atol=1e-15)
    np.testing.assert_allclose(ExtractValue(J_tip_ad), J_tip, rtol=0, atol=1e-15)


def test_arm1_pose_rigid_matches_kinematics(rig, theta_ref):
    """arm1_pose_rigid equals rigid_forward_kinematics and the cut chain's J_1theta (constraint_jacobian) at q_e = 0."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        theta = theta_ref + rng.normal(0.0, 0.3, 6)
        rho1, J = arm1_pose_rigid(rig, theta[:3])
        q = np.zeros(rig.n)
        q[:6] = theta
        np.testing.assert_allclose(rho1, K.rigid_forward_kinematics(rig, theta)[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, K.constraint_jacobian(rig, q)[:, 0:3], rtol=0, atol=1e-12)


def test_tip_map_recovers_cubic_tips(rig):
    """For strains of an exact cubic the least-squares fit returns its tip deflections and slopes."""
    coeffs = (0.05, -0.08, -0.03, 0.06)  # 1/m, 1/m^2: tips of a few mm
    T = tip_deflection_map(rig)
    # Consistent data: least squares is exact up to the fit's conditioning
    # (cond ~ 1e2) times rounding, far below 1e-12 m.
    np.testing.assert_allclose(T @ cubic_strains(rig, coeffs), cubic_tips(rig, coeffs), rtol=0, atol=1e-13)


def test_cubic_deflection_gives_exact_arm2_pose(rig, theta_ref):
    """For cubic deflections seen through their strains, rho and rho_dot equal arm 2's exact kinematics with that deflection."""
    coeffs = np.array([0.05, -0.08, -0.03, 0.06])
    coeff_rates = np.array([0.2, 0.1, -0.3, 0.25])
    theta = theta_ref + np.array([0.0, 0.0, 0.0, 0.02, -0.03, 0.01])
    theta_dot = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.2])
    u = np.concatenate([theta, theta_dot, cubic_strains(rig, coeffs), cubic_strains(rig, coeff_rates)])
    y = evaluate(MuTipEstimator(rig, mu=0.8, C1=0.5), u)
    # Arm 2's exact FK depends on the deflection only through the tips, so
    # any q_2e with the cubics' tip values gives the cubics' pose.
    q2e = q2e_with_tips(rig, cubic_tips(rig, coeffs))
    q2e_dot = q2e_with_tips(rig, cubic_tips(rig, coeff_rates))
    np.testing.assert_allclose(y["rho"], K.payload_pose_arm2(rig, theta[3:], q2e), rtol=0, atol=1e-12)
    q = np.zeros(rig.n)
    q[:6] = theta
    q[6 + 2 * rig.N:] = q2e
    J = K.arm_jacobians(rig, q)
    rho_dot = J["J_2theta"] @ theta_dot[3:] + J["J_2e"] @ q2e_dot
    np.testing.assert_allclose(y["rho_dot"], rho_dot, rtol=0, atol=1e-12)
    # The deflection matters: it moves the payload by millimetres.
    assert np.linalg.norm(y["rho"][:2] - K.payload_pose_arm2(rig, theta[3:])[:2]) > 1e-3


def test_mu_one_gives_rho(rig, theta_ref):
    """With mu = 1, rho_mu = rho and rho_mu_dot = rho_dot (eq. 9)."""
    rng = np.random.default_rng(5)
    u = np.concatenate([theta_ref + rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 6),
                        rng.normal(0, 1e-4, 6), rng.normal(0, 1e-3, 6)])
    y = evaluate(MuTipEstimator(rig, mu=1.0, C1=0.25), u)
    np.testing.assert_array_equal(y["rho_mu"], y["rho"])
    np.testing.assert_array_equal(y["rho_mu_dot"], y["rho_dot"])


def test_mu_zero_gives_load_shared_rigid_poses(rig, theta_ref):
    """With mu = 0, rho_mu = C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0) and its rate uses the rigid J_itheta; strains do not enter."""
    rng = np.random.default_rng(6)
    theta = theta_ref + rng.normal(0, 0.05, 6)  # F_1 != F_2: the weights are visible
    theta_dot = rng.normal(0, 0.3, 6)
    C1 = 0.25
    F1, F2 = K.rigid_forward_kinematics(rig, theta)
    assert np.linalg.norm(F1 - F2) > 1e-2
    q = np.zeros(rig.n)
    q[:6] = theta
    J = K.arm_jacobians(rig, q)
    est = MuTipEstimator(rig, mu=0.0, C1=C1)
    for strain_scale in (0.0, 1e-4):
        u = np.concatenate([theta, theta_dot, strain_scale * rng.normal(size=6), strain_scale * rng.normal(size=6)])
        y = evaluate(est, u)
        # Same sums as kinematics' chain code in another order: rounding only.
        np.testing.assert_allclose(y["rho_mu"], C1 * F1 + (1 - C1) * F2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            y["rho_mu_dot"], C1 * J["J_1theta"] @ theta_dot[:3] + (1 - C1) * J["J_2theta"] @ theta_dot[3:],
            rtol=0, atol=1e-12,
        )


def test_rho_mu_dot_is_the_derivative_of_rho_mu_along_a_motion(rig, theta_ref):
    """Along theta(t) = theta + t theta_dot, strain(t) = strain + t strain_rate, rho_dot and rho_mu_dot equal central differences."""
    rng = np.random.default_rng(8)
    theta = theta_ref + rng.normal(0, 0.05, 6)
    theta_dot = rng.normal(0, 0.5, 6)
    strain = rng.normal(0, 1e-4, 6)
    strain_rate = rng.normal(0, 1e-3, 6)
    est = MuTipEstimator(rig, mu=0.8, C1=0.5)
    y = evaluate(est, np.concatenate([theta, theta_dot, strain, strain_rate]))
    h = 1e-6  # s

    def at(t):
        return evaluate(est, np.concatenate([theta + t * theta_dot, theta_dot, strain + t * strain_rate, strain_rate]))

    plus, minus = at(h), at(-h)
    # Central difference: truncation h^2 |d^3 rho/dt^3| / 6 ~ 1e-13 m/s,
    # rounding 1e-16 m / h ~ 1e-10 m/s; allow 1e-8 m/s (rad/s) on rates of ~0.5.
    for pose, rate in (("rho", "rho_dot"), ("rho_mu", "rho_mu_dot")):
        np.testing.assert_allclose(y[rate], (plus[pose] - minus[pose]) / (2 * h), rtol=0, atol=1e-8)


def test_autodiff_gradients_match_finite_differences(rig, theta_ref):
    """MuTipEstimator converts to AutoDiffXd; its values equal the float system's and its gradients central differences."""
    rng = np.random.default_rng(9)
    u0 = np.concatenate([theta_ref + rng.normal(0, 0.05, 6), rng.normal(0, 0.3, 6),
                         rng.normal(0, 1e-4, 6), rng.normal(0, 1e-3, 6)])
    est = MuTipEstimator(rig, mu=0.8, C1=0.75)
    ad = est.ToAutoDiffXd()
    assert ad.mu == 0.8 and ad.C1 == 0.75
    context = make_context(ad, InitializeAutoDiff(u0).ravel())
    y0 = evaluate(est, u0)
    # Steps h = 1e-6 for angles and rates, 1e-8 for strains and strain rates. Truncation:
    # h^2 |y'''| / 6; per unit strain the tips move by up to ~40 (the phi column), so
    # |y'''| <~ 40^3 and the error is 1e-16 * 6e4 / 6 ~ 1e-12. Rounding: eps |y| / h with
    # |y| <~ 1 is 2e-16 / 1e-8 = 2e-8 per column. Both stay under the 1e-7 of each column.
    scale = np.concatenate([np.ones(12), np.full(12, 1e-2)])
    for name in OUTPUTS:
        y = ad.GetOutputPort(name).Eval(context)
        np.testing.assert_allclose(ExtractValue(y).ravel(), y0[name], rtol=0, atol=1e-15)
        G = ExtractGradient(y)
        fd = np.zeros_like(G)
        for j in range(24):
            du = np.zeros(24)
            du[j] = 1e-6 * scale[j]
            fd[:, j] = (evaluate(est, u0 + du)[name] - evaluate(est, u0 - du)[name]) / (2 * du[j])
        # Truncation ~ (1e-6)^2 relative; rounding 1e-16 / 1e-6 = 1e-10 per
        # unit input (1e-6 per unit strain): compare relative to each column.
        col = np.maximum(np.abs(G).max(axis=0), 1.0)
        assert np.all(np.abs(G - fd) <= 1e-7 * col), name


def test_feedthrough_follows_the_declared_prerequisites(rig):
    """rho and rho_mu depend on theta and strain only; the rates also on theta_dot and strain_rate."""
    est = MuTipEstimator(rig, mu=0.8, C1=0.5)

    def feeds(i, o):
        return est.HasDirectFeedthrough(est.GetInputPort(i).get_index(), est.GetOutputPort(o).get_index())

    for o in ("rho", "rho_mu"):
        assert feeds("theta", o) and feeds("strain", o)
        assert not feeds("theta_dot", o) and not feeds("strain_rate", o)
    for o in ("rho_dot", "rho_mu_dot"):
        assert all(feeds(i, o) for i in INPUTS)


@pytest.mark.parametrize("mu", [-0.1, 1.1, math.nan, math.inf])
def test_bad_mu_raises(rig, mu):
    """mu outside [0, 1] raises ValueError naming mu and its range."""
    with pytest.raises(ValueError, match=r"mu = .* is out of range; valid: \[0, 1\]"):
        MuTipEstimator(rig, mu=mu, C1=0.5)


@pytest.mark.parametrize("C1", [0.0, 1.0, -0.5, 2.0, math.nan])
def test_bad_C1_raises(rig, C1):
    """C1 outside (0, 1) raises ValueError naming C1 and its range."""
    with pytest.raises(ValueError, match=r"C1 = .* is out of range; valid: \(0, 1\)"):
        MuTipEstimator(rig, mu=0.8, C1=C1)


def test_non_numbers_and_degenerate_gauges_raise(rig):
    """A non-number mu and gauges that cannot fit two coefficients raise ValueError naming them."""
    with pytest.raises(ValueError, match=r"mu = '0.8' has the wrong type"):
        MuTipEstimator(rig, mu="0.8", C1=0.5)
    with pytest.raises(ValueError, match=r"C1 = True has the wrong type"):
        MuTipEstimator(rig, mu=0.8, C1=True)
    same = dataclasses.replace(rig.params.sensors, gauge_positions_link5=(0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match=r"sensors.gauge_positions_link5 .* cannot fit"):
        MuTipEstimator(rig, mu=0.8, C1=0.5, sensors=same)
