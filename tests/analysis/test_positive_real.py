"""Positive-real tests, passivity index, minimal realisation and modal damping on textbook systems."""

import numpy as np
import pytest

from drake_flexloop.analysis.lti import StateSpace, add_modal_damping, minimal_realization, modal_decomposition
from drake_flexloop.analysis.frequency_test import frequency_sweep
from drake_flexloop.analysis.hamiltonian_test import hamiltonian_imaginary_eigenvalues
from drake_flexloop.analysis.kyp_lmi import kyp_test
from drake_flexloop.analysis.positive_real import passivity_index, positive_real_tests
from drake_flexloop.analysis.residue_test import residue_test


def _ss(A, B, C, D):
    return StateSpace(np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D))


def _mode(w, b, c):
    """s / (s^2 + w^2) c b^T with states [eta, etadot]."""
    b, c = np.asarray(b, float), np.asarray(c, float)
    A = np.array([[0.0, 1.0], [-w**2, 0.0]])
    B = np.vstack([np.zeros_like(b), b])
    C = np.column_stack([np.zeros_like(c), c])
    return A, B, C


def _sum(*parts, D):
    """Parallel sum of (A, B, C) parts with one D."""
    import scipy.linalg

    A = scipy.linalg.block_diag(*[p[0] for p in parts])
    B = np.vstack([p[1] for p in parts])
    C = np.hstack([p[2] for p in parts])
    return StateSpace(A, B, C, D)


@pytest.fixture
def first_order():
    """G = 1/(s + 1): strictly positive real on the axis except at infinity."""
    return _ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])


@pytest.fixture
def double_pole():
    """G = 1/(s + 1)^2: Re G(jw) = (1 - w^2)/(1 + w^2)^2, minimum -1/8 at w = sqrt(3)."""
    return _ss([[-1.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])


@pytest.fixture
def lossless_pr():
    """A lossless MIMO PR system: R0/s with R0 = diag(2, 1) plus two modes with c = b."""
    rigid = (np.zeros((2, 2)), np.eye(2), np.diag([2.0, 1.0]))
    m1 = _mode(3.0, [1.0, 0.5], [1.0, 0.5])
    m2 = _mode(7.0, [0.2, -1.0], [0.2, -1.0])
    return _sum(rigid, m1, m2, D=np.zeros((2, 2)))


@pytest.fixture
def lossless_not_pr():
    """The same modes with c != b (non-Hermitian residues), as the truth plant's."""
    rigid = (np.zeros((2, 2)), np.eye(2), np.diag([2.0, 1.0]))
    m1 = _mode(3.0, [1.0, 0.5], [1.0, 0.7])
    m2 = _mode(7.0, [0.2, -1.0], [0.2, -1.0])
    return _sum(rigid, m1, m2, D=np.zeros((2, 2)))


def test_textbook_positive_real_accepted(first_order, lossless_pr):
    """1/(s+1) and a lossless system with Hermitian PSD residues pass all four tests."""
    for sys in (first_order, lossless_pr):
        rep = positive_real_tests(sys)
        assert rep.verdicts == {"residue": True, "kyp_lmi": True, "frequency_sweep": True, "passivity_index": True}
        assert rep.index.nu == pytest.approx(0.0, abs=1e-12)
        assert rep.kyp.lmi_max_eig <= rep.kyp.lmi_tolerance
        assert rep.kyp.P_min_eig > 0  # a minimal realisation: P > 0


def test_textbook_not_positive_real_rejected(double_pole, lossless_not_pr):
    """1/(s+1)^2, a lossless system with a non-Hermitian residue and 1/(s-1) fail all four tests."""
    unstable = _ss([[1.0]], [[1.0]], [[1.0]], [[0.0]])
    for sys in (double_pole, lossless_not_pr, unstable):
        rep = positive_real_tests(sys)
        assert set(rep.verdicts.values()) == {False}, rep.verdicts
    # The KYP rejections are certified, not read off a status flag.
    rep = positive_real_tests(lossless_not_pr)
    assert rep.kyp.status == "infeasible" and rep.kyp.certificate["valid"]
    assert rep.kyp.certificate["adjoint_rel"] < 1e-12


def test_index_closed_form(double_pole):
    """nu of 1/(s+1)^2 is min Re G = -1/8 at w = sqrt(3) rad/s (SISO: G + G^H = 2 Re G)."""
    ix = passivity_index(double_pole)
    assert ix.nu == pytest.approx(-0.125, rel=1e-9)
    assert 2 * np.pi * ix.frequency_hz == pytest.approx(np.sqrt(3.0), rel=1e-5)
    assert ix.confirmed
    assert abs(ix.lmi_gap) < 1e-8  # the LMI bound meets the frequency bound


def test_index_minus_infinity_for_asymmetric_axis_residue(lossless_not_pr):
    """A non-Hermitian residue on the axis makes nu = -inf, reported at that mode's frequency."""
    ix = passivity_index(lossless_not_pr)
    assert np.isneginf(ix.nu)
    assert ix.frequency_hz == pytest.approx(3.0 / (2 * np.pi), rel=1e-9)


def test_residue_test_reports_evidence(lossless_not_pr):
    """The residue test reports the worst residue's asymmetry and smallest eigenvalue (relative)."""
    rt = residue_test(lossless_not_pr)
    # residue at j3 of s/(s^2+9) c b^T is c b^T / 2; Rmax = the rigid residue, 2
    R = 0.5 * np.outer([1.0, 0.7], [1.0, 0.5])
    assert rt.worst_asymmetry_rel == pytest.approx(np.linalg.norm(R - R.T, 2) / 2.0, rel=1e-9)
    assert rt.worst_min_eig_rel == pytest.approx(np.linalg.eigvalsh(0.5 * (R + R.T))[0] / 2.0, rel=1e-9)
    assert rt.lossless and rt.all_simple


def test_double_pole_on_axis_is_not_simple():
    """1/s^2 (a Jordan block at 0) fails the residue test: the pole is not first order."""
    rt = residue_test(_ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]))
    assert not rt.all_simple and not rt.positive_real


@pytest.mark.parametrize("delta", [1e-6])
def test_boundary_both_sides(double_pole, delta):
    """python-control style: G - (nu - 1e-6) I passes every test, G - (nu + 1e-6) I fails every test."""
    nu = passivity_index(double_pole).nu
    above = positive_real_tests(double_pole.shifted(nu - delta))
    below = positive_real_tests(double_pole.shifted(nu + delta))
    assert set(above.verdicts.values()) == {True}, above.verdicts
    assert set(below.verdicts.values()) == {False}, below.verdicts


def test_kyp_shifted_lmi_matches_index(double_pole):
    """The LMI's largest nu on G - nu0 I is nu - nu0 (the index is shift-covariant)."""
    r = kyp_test(double_pole.shifted(-0.3))
    assert r.nu_max == pytest.approx(-0.125 + 0.3, abs=1e-8)


def test_kyp_solvers_agree(double_pole):
    """Clarabel and SCS find the same largest nu on a small problem, SCS to its looser accuracy."""
    a = kyp_test(double_pole, solver="clarabel").nu_max
    b = kyp_test(double_pole, solver="scs", lmi_rtol=1e-3).nu_max
    assert a == pytest.approx(-0.125, abs=1e-8)
    assert b == pytest.approx(-0.125, abs=1e-3)


def test_hamiltonian_crossings(double_pole):
    """Above nu the Hermitian part is singular at two frequencies around sqrt(3); below, nowhere."""
    assert len(hamiltonian_imaginary_eigenvalues(double_pole, -0.125 - 1e-4)) == 0
    w = hamiltonian_imaginary_eigenvalues(double_pole, -0.125 + 1e-4)
    assert len(w) == 2 and w.min() < np.sqrt(3.0) < w.max()


def test_sweep_avoids_axis_poles(lossless_pr):
    """The frequency grid never sits on an imaginary-axis pole."""
    sw = frequency_sweep(lossless_pr)
    for w0 in (3.0, 7.0):
        assert np.min(np.abs(sw.w - w0)) > 1e-9 * w0


def test_minimal_realization_removes_hidden_parts():
    """An uncontrollable pole, an unobservable one and a 1/s^2 position are removed; G is kept."""
    # states: [pos, vel] of a rigid mode (output: velocity), an uncontrollable decaying mode,
    # an unobservable oscillator, and one observable and controllable oscillator
    A = np.zeros((7, 7))
    A[0, 1] = 1.0  # pos' = vel
    A[2, 2] = -50.0  # uncontrollable
    A[3:5, 3:5] = [[0.0, 1.0], [-4.0, 0.0]]  # unobservable
    A[5:7, 5:7] = [[0.0, 1.0], [-9.0, -0.3]]
    B = np.zeros((7, 1))
    B[1, 0] = 1.0
    B[4, 0] = 1.0
    B[6, 0] = 1.0
    C = np.zeros((1, 7))
    C[0, 1] = 2.0
    C[0, 2] = 1.0
    C[0, 6] = 1.0
    sys = StateSpace(A, B, C, np.zeros((1, 1)))
    rng = np.random.default_rng(5)
    s = rng.normal(size=6) + 1j * rng.normal(size=6)
    # scramble the coordinates so the structure is hidden
    T = rng.normal(size=(7, 7))
    sys_t = StateSpace(np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T, sys.D)
    real = minimal_realization(sys_t)
    assert real.n_states == 3  # velocity of the rigid mode + the oscillator
    np.testing.assert_allclose(real.evaluate(s), sys.evaluate(s), rtol=1e-10)


def test_modal_damping_moves_poles_and_keeps_residue():
    """Modal damping turns s/(s^2 + w^2) c b^T into s/(s^2 + 2 zeta w s + w^2) c b^T."""
    w, z = 5.0, 0.02
    A, B, C = _mode(w, [1.0, -0.4], [0.3, 0.9])
    rng = np.random.default_rng(1)
    T = rng.normal(size=(2, 2))
    sys = StateSpace(np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T, np.zeros((2, 2)))
    damped = add_modal_damping(modal_decomposition(sys), z)
    p = damped.poles()
    np.testing.assert_allclose(sorted(p.imag), [-w * np.sqrt(1 - z**2), w * np.sqrt(1 - z**2)], rtol=1e-12)
    np.testing.assert_allclose(p.real, -z * w, rtol=1e-12)
    s = np.array([0.3j, 4.9j, 1.0 + 2.0j])
    ref = (s / (s**2 + 2 * z * w * s + w**2))[:, None, None] * np.outer([0.3, 0.9], [1.0, -0.4])[None]
    np.testing.assert_allclose(damped.evaluate(s), ref, rtol=1e-10)


def test_modal_damping_rejects_negative_zeta(lossless_pr):
    """zeta_s < 0 is refused with a message that names it."""
    with pytest.raises(ValueError, match="zeta_s"):
        add_modal_damping(modal_decomposition(lossless_pr), -0.01)


def test_bad_arguments(first_order):
    """An unknown solver and a non-square system are refused."""
    with pytest.raises(ValueError, match="solver"):
        kyp_test(first_order, solver="mosek")
    with pytest.raises(ValueError, match="square"):
        residue_test(StateSpace([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]]))


def test_the_guides_import_paths_still_work():
    """docs/guide.md named residue_test, kyp_test and frequency_sweep in analysis.positive_real: they stay there."""
    from drake_flexloop.analysis import positive_real

    assert positive_real.residue_test is residue_test
    assert positive_real.kyp_test is kyp_test
    assert positive_real.frequency_sweep is frequency_sweep
