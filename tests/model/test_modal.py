"""Tests of drake_flexloop.model.modal: eigenproblem (22), orthonormality (23-24), eqs. (29)-(31), (34), (40), (55)."""

import numpy as np
import pytest
import scipy.linalg

from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_variants import scale_EI, scale_payload

TABLE3_HZ = np.array([4.1, 5.4, 8.4, 9.8, 27.3, 29.6])


@pytest.fixture(scope="module")
def ma3(rig_params):
    return modal_analysis(build_rig(rig_params, modes_per_link=3))


@pytest.fixture(scope="module")
def ma10(rig_params):
    return modal_analysis(build_rig(rig_params, modes_per_link=10))


def test_table3_within_three_percent(ma10):
    """At 10 clamped-free modes per link the first six frequencies are within 3 % of Table 3 (docs/model.md section 8)."""
    f = ma10.frequencies_hz[:6]
    assert np.all(np.abs(f / TABLE3_HZ - 1) < 0.03), f


def test_nodal_quality_pattern(ma10):
    """J_alpha < 0.06 for modes 2, 5, 6 and larger for modes 1, 3, 4, as the paper reports (eq. 55)."""
    J = ma10.nodal_quality[:6]
    assert np.all(J[[1, 4, 5]] < 0.06), J
    assert J[[0, 2, 3]].min() > J[[1, 4, 5]].max(), J


def test_orthonormality(ma3):
    """Mode shapes obey eqs. (23)-(24): z^T M_zz z = 1, z^T K_zz z = omega^2, z^T M_zz Z_r = 0."""
    Z = ma3.z_modes
    np.testing.assert_allclose(Z.T @ ma3.M_zz @ Z, np.eye(Z.shape[1]), atol=1e-10)
    np.testing.assert_allclose(Z.T @ ma3.K_zz @ Z, np.diag(ma3.omega**2), atol=1e-8 * ma3.omega.max() ** 2)
    Zr = np.zeros((ma3.M_zz.shape[0], 3))
    Zr[:3] = np.eye(3)
    np.testing.assert_allclose(Z.T @ ma3.M_zz @ Zr, 0.0, atol=1e-10)
    np.testing.assert_allclose(ma3.K_zz @ Zr, 0.0, atol=1e-12)


def test_reduced_eigenproblem_equals_full(ma3):
    """Solving (22) in full, eigh(K_zz, M_zz), gives 3 zero (rigid) and the same N_e flexible eigenvalues."""
    w2 = scipy.linalg.eigh(ma3.K_zz, ma3.M_zz, eigvals_only=True)
    assert np.all(np.abs(w2[:3]) < 1e-8 * w2[-1])
    np.testing.assert_allclose(np.sqrt(w2[3:]), ma3.omega, rtol=1e-9)


def test_modes_satisfy_constraint(ma3):
    """q_alpha = R z_alpha lies in the null space of J_c, and rho_alpha is the same through both arms (eq. 31)."""
    np.testing.assert_allclose(ma3.J_c @ ma3.q_modes, 0.0, atol=1e-12)
    np.testing.assert_allclose(ma3.rho_modes, ma3.rho_modes_arm2, atol=1e-12)


def test_lemma2_identity(ma3):
    """rho_alpha = J_1theta M_zz,rr^-1 (M_zz,rr J_1theta^-1 Jhat_e1 - M_zz,re) z_e,alpha (proof of Lemma 2)."""
    N_e = ma3.rig.n_e
    Jhat = np.zeros((3, N_e))
    Jhat[:, : 2 * ma3.rig.N] = ma3.J_1e
    D = ma3.M_zz_rr @ np.linalg.solve(ma3.J_1theta, Jhat) - ma3.M_zz_re
    rho_pred = ma3.J_1theta @ np.linalg.solve(ma3.M_zz_rr, D @ ma3.z_modes[3:])
    np.testing.assert_allclose(ma3.rho_modes, rho_pred, atol=1e-12)


def test_lemma3_large_payload_is_nodal(rig_params):
    """As the payload grows (eps_P -> inf) the Lemma 2 residual and every J_alpha shrink towards 0 (Lemma 3)."""
    res, Jmax = [], []
    for eps in [1.0, 10.0, 100.0, 1000.0]:
        ma = modal_analysis(build_rig(scale_payload(rig_params, eps), modes_per_link=3))
        res.append(ma.lemma2_residual)
        Jmax.append(ma.nodal_quality.max())
    assert np.all(np.diff(res) < 0) and np.all(np.diff(Jmax) < 0)
    # the residual falls roughly like 1/eps_P: the arm terms of (36)-(37) stay fixed
    assert res[-1] < 0.01 * res[0]


def test_stiffness_scaling(rig_params):
    """With EI scaled by 1e6 the 3 rigid modes remain and every flexible frequency scales by exactly 1e3."""
    ma = modal_analysis(build_rig(rig_params, modes_per_link=3))
    ma_s = modal_analysis(build_rig(scale_EI(rig_params, 1e6), modes_per_link=3))
    np.testing.assert_allclose(ma_s.omega, 1e3 * ma.omega, rtol=1e-9)
    w2 = scipy.linalg.eigh(ma_s.K_zz, ma_s.M_zz, eigvals_only=True)
    assert np.sum(np.abs(w2) < 1e-8 * w2[-1]) == 3


def test_frequencies_decrease_with_more_modes(rig_params):
    """Nested clamped-free bases make each frequency non-increasing in N (Rayleigh-Ritz), above the converged value."""
    prev = None
    for N in [2, 4, 8, 16]:
        f = modal_analysis(build_rig(rig_params, modes_per_link=N)).frequencies_hz[:8]
        if prev is not None:
            assert np.all(f <= prev * (1 + 1e-12)), (N, f, prev)
        prev = f


def test_transfer_function_matches_direct_solution(ma3):
    """G(s) of eq. (29) equals the direct solution of (21) with tau of (28) and rhodot_mu of (7)."""
    C1, mu = 0.4, 0.8
    ma = ma3
    rig = ma.rig
    N2 = 2 * rig.N
    B_tau = np.vstack([C1 * ma.J_1theta.T, (1 - C1) * ma.J_2theta.T])  # tau = B_tau tau_hat, (28)
    # rhodot_mu = C_out qdot, eq. (7)
    C_out = np.zeros((3, rig.n))
    C_out[:, 0:3] = C1 * ma.J_1theta
    C_out[:, 3:6] = (1 - C1) * ma.J_2theta
    C_out[:, 6:6 + N2] = C1 * mu * ma.J_1e
    C_out[:, 6 + N2:] = (1 - C1) * mu * ma.J_2e
    for s in [0.3j, 1.0 + 2.0j, 40.0j + 0.5, 200.0j]:
        Bz = ma.R[:6].T @ B_tau  # R^T [1 O]^T tau
        dz = np.linalg.solve(s**2 * ma.M_zz + ma.K_zz, Bz)
        G_direct = s * C_out @ ma.R @ dz
        G29 = ma.transfer_function(s, C1=C1, mu=mu)[0]
        np.testing.assert_allclose(G29, G_direct, rtol=1e-9, atol=1e-12 * np.abs(G_direct).max())


def test_c_alpha_decomposition(ma3):
    """c_alpha = (1 - mu) b_alpha + mu rho_alpha, so c = b at mu = 0 (eqs. 27, 30, 31)."""
    for mu in [0.0, 0.5, 0.8, 1.0]:
        np.testing.assert_allclose(ma3.c_modes(C1=0.3, mu=mu), (1 - mu) * ma3.b_modes(C1=0.3) + mu * ma3.rho_modes, atol=1e-13)
    with pytest.raises(ValueError, match="C1"):
        ma3.b_modes(C1=0.0)
    with pytest.raises(ValueError, match="mu"):
        ma3.c_modes(C1=0.5, mu=-0.1)


def test_M_ee_hat_is_schur_complement(ma3):
    """Mhat_ee of eq. (40) is symmetric positive definite and K_ee z_e = omega^2 Mhat_ee z_e for each mode."""
    Mh = ma3.M_ee_hat
    np.testing.assert_allclose(Mh, Mh.T, atol=1e-14)
    assert np.linalg.eigvalsh(Mh).min() > 0
    Ze = ma3.z_modes[3:]
    np.testing.assert_allclose(ma3.rig.K_ee @ Ze, Mh @ Ze * ma3.omega**2, atol=1e-8 * ma3.omega.max() ** 2)


def test_frequencies_vary_little_with_y(rig_params):
    """From y = 0.9 to 0.5 m at x = -0.3 the first four frequencies change by less than 25 % (Fig. 7)."""
    rig = build_rig(rig_params, modes_per_link=3)
    F = np.array([modal_analysis(rig, [-0.3, y, 0.0]).frequencies_hz[:4] for y in [0.9, 0.7, 0.5]])
    assert np.all(F.max(axis=0) / F.min(axis=0) < 1.25), F


def test_unreachable_pose_raises(rig_params):
    """modal_analysis at a pose outside the workspace raises UnreachablePoseError."""
    rig = build_rig(rig_params, modes_per_link=2)
    with pytest.raises(kin.UnreachablePoseError):
        modal_analysis(rig, [-0.3, 1.5, 0.0])


def test_rigid_rig_has_no_flexible_modes(rig_params):
    """With 0 modes per link there are no flexible modes and the rigid residue is J M_rr^-1 J^T > 0."""
    ma = modal_analysis(build_rig(rig_params, modes_per_link=0))
    assert ma.omega.size == 0
    assert np.linalg.eigvalsh(ma.rigid_residue).min() > 0
