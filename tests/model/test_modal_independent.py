"""Independent checks of the modal model: K_ee and M of one link against the closed-form cantilever,
and J_alpha of eq. (55) recomputed from a solve of eq. (22) that shares no code with model.modal.

The numbers typed here are the paper's Table 1 (docs/model.md section 3), never output of the code.
"""

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from drake_flexloop.model.dynamics import mass_matrix, stiffness_matrix
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.flexible_loop_plant import FlexibleLoopPlant

#: Table 1 (docs/model.md section 3): EI of every link, N m^2.
EI_TABLE = 39.3
#: Table 1: (length m, mass kg) of the links B1, B2, B4, B5, in q_e order.
LINKS_TABLE = {"B1": (0.406, 0.196), "B2": (0.360, 0.177), "B4": (0.327, 0.188), "B5": (0.390, 0.157)}
#: Table 1: the B5 stator's mass (kg), first moment (kg m) and second moment (kg m^2) about its
#: inboard end (the link tip), as printed (count_joint6_motor_in_b5_stator = false, the default).
B5_STATOR_TABLE = (2.532, 92.5e-3, 131.3e-3)


def _cantilever_roots(n):
    """beta_i l, the first n roots of 1 + cos z cosh z = 0, by bracketing each near (i - 1/2) pi."""
    f = lambda z: np.cos(z) + 1.0 / np.cosh(z)  # same roots, no overflow  # noqa: E731
    return np.array([scipy.optimize.brentq(f, (i + 0.5) * np.pi - 1.2, (i + 0.5) * np.pi + 1.2, xtol=1e-15)
                     for i in range(n)])


def _textbook_mode(bl, length, x):
    """psi(x), psi'(x) of the clamped-free mode cosh - cos - s (sinh - sin) (docs/model.md section 4)."""
    b = bl / length
    s = (np.cosh(bl) + np.cos(bl)) / (np.sinh(bl) + np.sin(bl))
    y = b * x
    psi = np.cosh(y) - np.cos(y) - s * (np.sinh(y) - np.sin(y))
    dpsi = b * (np.sinh(y) + np.sin(y) - s * (np.cosh(y) - np.cos(y)))
    return psi, dpsi


@pytest.fixture(scope="module")
def rig3(rig_params):
    rig = build_rig(rig_params, modes_per_link=3, basis="clamped_free")
    return rig


def test_cantilever_roots_are_the_textbook_values():
    """This file's root finder gives the textbook beta_i l = 1.8751, 4.6941, 7.8548 (docs/model.md section 4)."""
    np.testing.assert_allclose(_cantilever_roots(3), [1.8751, 4.6941, 7.8548], atol=6e-5)


def test_link_stiffness_and_mass_are_the_closed_form_cantilever(rig3):
    """For each link, K_ee and int rho psi psi^T are diagonal with K_ii / M_ii = EI beta_i^4 / rho (Table 1's EI)."""
    rig = rig3
    N = rig.N
    bl = _cantilever_roots(N)
    for k, (name, (length, mass)) in enumerate(LINKS_TABLE.items()):
        b = (0, 1, 3, 4)[k]  # body index of link k (B3, index 2, is the rigid payload)
        K = rig.K_ee[k * N:(k + 1) * N, k * N:(k + 1) * N]
        # int rho psi_i psi_j over the link, from the virtual mass points the dynamics uses
        upsi, w = rig.link_upsi[b], rig.link_w[b]
        Mlink = (upsi * w[:, None]).T @ upsi
        rho = mass / length
        # Exact modes are orthogonal in mass and in stiffness whatever their scaling: off-diagonal
        # terms are quadrature rounding only (the bases' quadrature integrates to ~1e-15 relative).
        off = ~np.eye(N, dtype=bool)
        assert np.max(np.abs(Mlink[off])) < 1e-12 * np.max(np.diag(Mlink)), name
        assert np.max(np.abs(K[off])) < 1e-10 * np.max(np.diag(K)), name
        # omega_i^2 = K_ii / M_ii of the bare link = (beta_i l)^4 EI / (rho l^4): the closed form
        omega2 = np.diag(K) / np.diag(Mlink)
        np.testing.assert_allclose(omega2, bl**4 * EI_TABLE / (rho * length**4), rtol=1e-9, err_msg=name)
        # the documented scaling int psi^2 = l gives the link's mass as every modal mass
        np.testing.assert_allclose(np.diag(Mlink), mass, rtol=1e-12, err_msg=name)


def test_b5_elastic_mass_block_is_link_plus_clamped_stator(rig3):
    """M's q_e5 block (B5, last in the cut chain) is m_L 1 + m t t^T + c (t t'^T + t' t^T) + J t' t'^T, t = psi(l).

    Only B5's link and its stator move with q_e5 when joint 6 is cut: link points move
    by psi(x) q, and a stator point at tip-frame abscissa s by (psi(l) + s psi'(l)) q, so
    its kinetic energy has mass m, first moment c and second moment J about the tip
    (Table 1); the link's part is m_L delta_ij for int psi^2 = l.
    """
    rig = rig3
    N = rig.N
    length, m_link = LINKS_TABLE["B5"]
    m, c, J = B5_STATOR_TABLE
    t, tp = _textbook_mode(_cantilever_roots(N), length, length)
    expected = m_link * np.eye(N) + m * np.outer(t, t) + c * (np.outer(t, tp) + np.outer(tp, t)) + J * np.outer(tp, tp)
    q = modal_analysis(rig).q_bar
    blk = slice(6 + 3 * N, 6 + 4 * N)
    M = mass_matrix(rig, q)
    # Table 1 gives 3-4 digits; the code reads the same table, so agreement is to round-off
    np.testing.assert_allclose(M[blk, blk], expected, rtol=1e-10, atol=1e-12 * np.abs(expected).max())
    # and the tip values the kinematics uses are the textbook modes' (|psi(l)| = 2)
    np.testing.assert_allclose(rig.psi_tip[4], t, rtol=1e-10)
    np.testing.assert_allclose(rig.dpsi_tip[4], tp, rtol=1e-10)


def _plant_poses(rig):
    """F_1(q) and F_2(q) from the truth plant's outputs: rho = F_1, closure_error = F_1 - F_2."""
    plant = FlexibleLoopPlant(rig)
    ctx = plant.CreateDefaultContext()
    plant.GetInputPort("tau").FixValue(ctx, np.zeros(6))
    n = rig.n

    def poses(q):
        ctx.SetContinuousState(np.r_[q, np.zeros(n)])
        F1 = plant.GetOutputPort("rho").Eval(ctx).copy()
        return F1, F1 - plant.GetOutputPort("closure_error").Eval(ctx)

    return poses


def test_nodal_quality_matches_an_independent_solve_of_eq22(rig3):
    """J_alpha (eq. 55) equals ||rho_alpha|| / (1/2 ||J_1th th_1a + J_2th th_2a||) from finite differences and eigh."""
    rig = rig3
    n = rig.n
    ma = modal_analysis(rig)
    q0 = ma.q_bar
    poses = _plant_poses(rig)
    h = 1e-6  # central differences: truncation ~h^2 ~ 1e-12, rounding ~eps/h ~ 1e-10 (relative)

    def d(f, v):
        a, b = f(q0 + h * v), f(q0 - h * v)
        return [(x - y) / (2 * h) for x, y in zip(a, b)]

    E = np.eye(n)
    cols = [d(poses, E[i]) for i in range(n)]
    J1 = np.array([c[0] for c in cols]).T  # dF_1/dq (3, n)
    J2 = np.array([c[1] for c in cols]).T
    Jc = J1 - J2
    # eq. (22) on any basis of the constraint's null space (the modes q = R z do not depend on it)
    R = scipy.linalg.null_space(Jc, rcond=1e-8)
    assert R.shape[1] == n - 3
    M, K = mass_matrix(rig, q0), stiffness_matrix(rig)
    w2, Z = scipy.linalg.eigh(R.T @ K @ R, R.T @ M @ R)
    assert np.all(np.abs(w2[:3]) < 1e-8 * w2[-1])  # the M = 3 rigid modes
    np.testing.assert_allclose(np.sqrt(w2[3:]), ma.omega, rtol=1e-7)
    Q = R @ Z[:, 3:]
    J_alpha = []
    for a in range(Q.shape[1]):
        rho_a = d(poses, Q[:, a])[0]  # payload motion of the mode, through arm 1
        den = 0.5 * np.linalg.norm(J1[:, 0:3] @ Q[0:3, a] + J2[:, 3:6] @ Q[3:6, a])
        J_alpha.append(np.linalg.norm(rho_a) / den)
    # each J_alpha is a ratio of finite differences accurate to ~1e-9 relative
    np.testing.assert_allclose(ma.nodal_quality, J_alpha, rtol=1e-6)
