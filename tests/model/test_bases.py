"""Tests of the clamped-free modes (drake_flexloop.model.beam_modes), the basis interface and registry
(shape_basis, bases) and the modal integrals (modal_integrals).

Unless a test says otherwise the link is l = 0.7 m (not 1, so that a missing
factor of l shows up) with rho = 1.3 kg/m and EI = 39.3 N m^2 (docs/model.md).
"""

from typing import ClassVar

import numpy as np
import pytest
import scipy.linalg

from drake_flexloop.model import shape_basis
from drake_flexloop.model.bases import available_bases, make_basis
from drake_flexloop.model.beam_modes import ClampedFreeBasis, clamped_free_beta_l
from drake_flexloop.model.modal_integrals import ModalIntegrals, gauss_legendre
from drake_flexloop.model.shape_basis import ShapeBasis, register_basis

LENGTH = 0.7  # m
RHO = 1.3  # kg/m
EI = 39.3  # N m^2, the rig's links (docs/model.md section 3)
EPS = np.finfo(float).eps

# Roots of 1 + cos z cosh z = 0 as tabulated (e.g. Blevins, Formulas for
# Natural Frequency and Mode Shape, Table 8-1), to 16 significant figures.
TABULATED_BETA_L = np.array(
    [1.875104068711961, 4.694091132974175, 7.854757438237613, 10.99554073487547, 14.13716839104647]
)


def naive_values(basis: ClampedFreeBasis, x: np.ndarray) -> np.ndarray:
    """The textbook formula cosh - cos - sigma (sinh - sin), with sigma from cosh and sinh."""
    beta_l = basis.beta * basis.length
    sigma = (np.cosh(beta_l) + np.cos(beta_l)) / (np.sinh(beta_l) + np.sin(beta_l))
    y = np.multiply.outer(x, basis.beta)
    return np.cosh(y) - np.cos(y) - sigma * (np.sinh(y) - np.sin(y))


# -- the frequency equation -------------------------------------------------


def test_beta_l_matches_tabulated_roots():
    """The first five roots equal the tabulated values to 1e-12 relative."""
    # The table has 16 digits; the roots are well conditioned (Newton on an
    # O(1) function with O(1) derivative), so only rounding separates them.
    beta_l = clamped_free_beta_l(5)
    np.testing.assert_allclose(beta_l, TABULATED_BETA_L, rtol=1e-12, atol=0)


def test_beta_l_solves_frequency_equation_for_many_modes():
    """For 400 modes every root satisfies cos z + sech z = 0 to rounding and the roots increase."""
    beta_l = clamped_free_beta_l(400)
    assert beta_l.shape == (400,)
    assert np.all(np.diff(beta_l) > 2.8)  # 2.82 for the first gap, then tends to pi
    residual = np.cos(beta_l) + 1.0 / np.cosh(np.minimum(beta_l, 700.0))
    # |d/dz (cos z + sech z)| ~ 1, so the residual is the root's absolute
    # error; z up to 1255 carries a rounding error of ulp(z) ~ 2.3e-13.
    assert np.all(np.abs(residual) <= 4.0 * np.spacing(beta_l))


def test_beta_l_approaches_asymptote():
    """beta_i l - (i - 1/2) pi equals 2 (-1)^(i+1) e^(-(i - 1/2) pi) to leading order."""
    n = 200
    i = np.arange(1, n + 1)
    z0 = (i - 0.5) * np.pi
    beta_l = clamped_free_beta_l(n)
    # Bound for modes 2..200: |delta| <= 2.05 e^(-z0) (the leading term is
    # 2 e^(-z0); the correction is largest for mode 2, where |delta| is
    # 1.018 times it), plus four ulps of z for forming z0 + delta.
    assert np.all(np.abs(beta_l - z0)[1:] <= 2.05 * np.exp(-z0[1:]) + 4.0 * np.spacing(beta_l[1:]))
    # Leading-order term, sign included, for modes 4..8, where delta is
    # still resolvable in z (delta / ulp(z) > 1e4): the relative correction
    # is O(e^(-z0)) <= 2e-5 and rounding in z - z0 adds ulp(z)/delta <= 1e-4.
    k = slice(3, 8)
    ratio = (beta_l - z0)[k] / (2.0 * (-1.0) ** (i[k] + 1) * np.exp(-z0[k]))
    np.testing.assert_allclose(ratio, 1.0, rtol=0, atol=1e-4)


# -- orthogonality and closed forms ----------------------------------------


def test_modes_are_orthonormal_in_l():
    """int_0^l psi_i psi_j dx = l delta_ij to 1e-10 for 60 modes."""
    # Quadrature is exact to rounding (ShapeBasis.quadrature_points); what
    # remains is rounding of trig arguments up to beta l ~ 187, ~1e-14.
    basis = ClampedFreeBasis(LENGTH, 60)
    integrals = basis.modal_integrals(RHO, EI)
    np.testing.assert_allclose(integrals.psi_psi / (RHO * LENGTH), np.eye(60), rtol=0, atol=1e-10)


def test_curvatures_are_orthogonal_with_beta4_l():
    """int_0^l psi_i'' psi_j'' dx = beta_i^4 l delta_ij to 1e-9 relative for 60 modes."""
    # Scaled by beta_i^2 beta_j^2 l the matrix is I; relative 1e-9 leaves
    # five orders of margin over the ~1e-14 rounding seen in practice.
    basis = ClampedFreeBasis(LENGTH, 60)
    stiffness = basis.modal_integrals(RHO, EI).stiffness
    scale = EI * LENGTH * np.outer(basis.beta**2, basis.beta**2)
    np.testing.assert_allclose(stiffness / scale, np.eye(60), rtol=0, atol=1e-9)


def test_first_moments_match_closed_forms():
    """int psi_i dx = 2 sigma_i / beta_i and int x psi_i dx = 2 / beta_i^2 for 60 modes."""
    # Both follow from integrating psi = psi'''' / beta^4 by parts with the
    # four boundary conditions. The integrands x^k psi are O(2 l^k) and
    # oscillate, so the integrals (down to 2 / beta_60^2 ~ 1e-4 l^2) are
    # the result of cancellation: the attainable error is absolute, a few
    # eps times l^(k+1). Tolerance: 1e-13 l^(k+1), plus 1e-12 relative.
    basis = ClampedFreeBasis(LENGTH, 60)
    integrals = basis.modal_integrals(RHO, EI)
    np.testing.assert_allclose(
        integrals.psi / RHO, 2.0 * basis.sigma / basis.beta, rtol=1e-12, atol=1e-13 * LENGTH
    )
    np.testing.assert_allclose(
        integrals.x_psi / RHO, 2.0 / basis.beta**2, rtol=1e-12, atol=1e-13 * LENGTH**2
    )


def test_cantilever_frequencies_match_closed_form():
    """Eigenvalues of (stiffness, psi_psi) give (beta_i l)^2 sqrt(EI / (rho l^4)) to 1e-10."""
    # Ten modes per link, as for the paper's eigenproblem (22). eigh's
    # backward error is ~eps ||K||, i.e. relative eps (beta_10 / beta_1)^4
    # ~ 2e-11 on omega_1^2, so 1e-10 relative on omega holds.
    basis = ClampedFreeBasis(LENGTH, 10)
    integrals = basis.modal_integrals(RHO, EI)
    omega_squared = scipy.linalg.eigh(integrals.stiffness, integrals.psi_psi, eigvals_only=True)
    omega = np.sqrt(omega_squared)
    expected = clamped_free_beta_l(10) ** 2 * np.sqrt(EI / (RHO * LENGTH**4))
    np.testing.assert_allclose(omega, expected, rtol=1e-10, atol=0)


# -- boundary conditions and derivatives ------------------------------------


def test_boundary_conditions_clamped_root_and_free_tip():
    """psi(0) = psi'(0) = 0, psi''(l) = psi'''(l) = 0 and psi_i(l) = 2 (-1)^(i+1), for 100 modes."""
    # Each derivative is beta^k times a sum of O(1) terms whose trig
    # arguments (up to beta l ~ 313) carry ~6e-14 rounding, so 1e-12 in
    # units of beta^k is rounding with margin.
    n = 100
    basis = ClampedFreeBasis(LENGTH, n)
    beta = basis.beta
    tip = np.array([LENGTH])
    assert np.all(np.abs(basis.values(0.0)[0]) <= 1e-12)
    assert np.all(np.abs(basis.slopes(0.0)[0] / beta) <= 1e-12)
    assert np.all(np.abs(basis.curvatures(tip)[0] / beta**2) <= 1e-12)
    assert np.all(np.abs(basis.third_derivatives(tip)[0] / beta**3) <= 1e-12)
    sign = (-1.0) ** np.arange(n)  # (-1)^(i+1) for i = 1..n
    np.testing.assert_allclose(basis.tip_values(), 2.0 * sign, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(basis.tip_values(), basis.values(tip)[0])
    np.testing.assert_array_equal(basis.tip_slopes(), basis.slopes(tip)[0])


def test_tip_shear_vanishes_by_finite_difference_of_curvatures():
    """A one-sided difference of psi'' at the tip vanishes, independently of third_derivatives."""
    # Backward second-order difference (3 f(l) - 4 f(l - h) + f(l - 2h)) / 2h
    # has error h^2 |psi''''| / 3 ~ (h beta)^2 beta^2 (2/3); with h = 1e-5 l
    # and beta l <= 23.6 (8 modes) that is < 1e-6 in units of beta^3, while
    # rounding adds eps beta^2 / (h beta) ~ 1e-9 in those units.
    basis = ClampedFreeBasis(LENGTH, 8)
    h = 1e-5 * LENGTH
    c = basis.curvatures(np.array([LENGTH, LENGTH - h, LENGTH - 2 * h]))
    shear = (3.0 * c[0] - 4.0 * c[1] + c[2]) / (2.0 * h)
    assert np.all(np.abs(shear / basis.beta**3) <= 2e-6)


@pytest.mark.parametrize(
    ("derivative", "antiderivative"),
    [("slopes", "values"), ("curvatures", "slopes"), ("third_derivatives", "curvatures")],
)
def test_derivatives_match_central_differences(derivative, antiderivative):
    """Each derivative agrees with a central difference of the one below it at random points."""
    # Central difference error h^2 |f'''| / 6 ~ (h beta)^2 / 6 times the
    # derivative's own scale beta^k; with h = 1e-5 l and beta l <= 23.6
    # (8 modes) that is 1e-8 relative, and rounding eps / (h beta) ~ 1e-11.
    # Tolerance 1e-7 in units of 2 beta^k (the derivative's amplitude).
    rng = np.random.default_rng(20000301)
    basis = ClampedFreeBasis(LENGTH, 8)
    h = 1e-5 * LENGTH
    x = rng.uniform(h, LENGTH - h, size=50)
    lower = getattr(basis, antiderivative)
    exact = getattr(basis, derivative)(x)
    fd = (lower(x + h) - lower(x - h)) / (2.0 * h)
    order = {"slopes": 1, "curvatures": 2, "third_derivatives": 3}[derivative]
    scale = 2.0 * basis.beta**order
    np.testing.assert_allclose(fd / scale, exact / scale, rtol=0, atol=1e-7)


# -- numerical stability ----------------------------------------------------


def test_high_modes_are_finite_and_bounded():
    """At 150 modes (beta l up to 470) every shape is finite and |psi| <= 2 on a fine grid."""
    # max |psi_i| = 2 is attained at the tip; the grid resolves each
    # wavelength with > 100 points. 1e-12 allows rounding of O(1) terms.
    basis = ClampedFreeBasis(LENGTH, 150)
    x = np.linspace(0.0, LENGTH, 50001)
    psi = basis.values(x)
    assert np.all(np.isfinite(psi))
    assert np.abs(psi).max() <= 2.0 + 1e-12
    np.testing.assert_allclose(np.abs(psi).max(axis=0), 2.0, rtol=0, atol=1e-12)
    # Derivatives are O(beta^k): the bracket of O(1) terms is at most ~3.
    for k, method in ((1, basis.slopes), (2, basis.curvatures), (3, basis.third_derivatives)):
        scaled = method(x) / basis.beta**k
        assert np.all(np.isfinite(scaled))
        assert np.abs(scaled).max() <= 3.0


def test_stable_form_matches_naive_formula_for_low_modes():
    """For 8 modes the stable form equals the textbook formula within the latter's cancellation."""
    # The textbook formula subtracts quantities of size cosh(beta l), so its
    # absolute error is ~eps cosh(beta_i l) (1e-11 for mode 4, 2e-6 for
    # mode 8); allow 8 times that. Modes 1..4 thereby agree to 1e-10.
    basis = ClampedFreeBasis(LENGTH, 8)
    x = np.linspace(0.0, LENGTH, 2001)
    error = np.abs(naive_values(basis, x) - basis.values(x)).max(axis=0)
    allowed = 1e-14 + 8.0 * EPS * np.cosh(basis.beta * LENGTH)
    assert np.all(error <= allowed)
    assert np.all(error[:4] <= 1e-10)


def test_naive_formula_fails_where_stable_form_does_not():
    """From mode 30 on the textbook formula is off by O(1) or more; the stable form is not."""
    basis = ClampedFreeBasis(LENGTH, 150)
    x = np.linspace(0.0, LENGTH, 2001)
    naive_error = np.abs(naive_values(basis, x) - basis.values(x)).max(axis=0)
    assert np.all(naive_error[29:] >= 1.0)
    np.testing.assert_allclose(np.abs(basis.tip_values()), 2.0, rtol=0, atol=1e-12)


# -- modal integrals and the gram matrix ------------------------------------


def test_gram_is_symmetric_positive_definite_with_named_blocks():
    """gram = int rho phi phi^T is symmetric positive definite, its blocks the named integrals."""
    basis = ClampedFreeBasis(LENGTH, 10)
    integrals = basis.modal_integrals(RHO, EI)
    gram = integrals.gram
    assert gram.shape == (12, 12)
    np.testing.assert_array_equal(gram, gram.T)
    assert np.linalg.eigvalsh(gram).min() > 0.0
    np.linalg.cholesky(gram)
    assert gram[0, 0] == integrals.mass
    assert gram[0, 1] == gram[1, 0] == integrals.first_moment
    assert gram[1, 1] == integrals.second_moment
    np.testing.assert_array_equal(gram[0, 2:], integrals.psi)
    np.testing.assert_array_equal(gram[2:, 0], integrals.psi)
    np.testing.assert_array_equal(gram[1, 2:], integrals.x_psi)
    np.testing.assert_array_equal(gram[2:, 1], integrals.x_psi)
    np.testing.assert_array_equal(gram[2:, 2:], integrals.psi_psi)
    # Rigid moments of a uniform rod: closed forms, to rounding.
    np.testing.assert_allclose(
        [integrals.mass, integrals.first_moment, integrals.second_moment],
        [RHO * LENGTH, RHO * LENGTH**2 / 2, RHO * LENGTH**3 / 3],
        rtol=1e-15,
    )


def test_modal_integrals_are_cached_and_read_only():
    """Repeated (rho, EI) return the same read-only object; a different EI a new one."""
    basis = ClampedFreeBasis(LENGTH, 4)
    first = basis.modal_integrals(RHO, EI)
    assert basis.modal_integrals(RHO, EI) is first
    other = basis.modal_integrals(RHO, 2.0 * EI)
    assert other is not first
    np.testing.assert_allclose(other.stiffness, 2.0 * first.stiffness, rtol=1e-15)
    np.testing.assert_array_equal(other.psi_psi, first.psi_psi)
    with pytest.raises(ValueError):
        first.psi_psi[0, 0] = 0.0
    with pytest.raises(ValueError, match="mass_per_length"):
        basis.modal_integrals(-1.0, EI)
    with pytest.raises(ValueError, match="EI"):
        basis.modal_integrals(RHO, 0.0)


def test_gauss_legendre_is_exact_for_polynomials():
    """An N-point rule on [0, l] integrates x^k exactly for k <= 2N - 1, weights summing to l."""
    x, w = gauss_legendre(7, LENGTH)
    assert np.all((x > 0) & (x < LENGTH))
    np.testing.assert_allclose(w.sum(), LENGTH, rtol=1e-15)
    k = np.arange(14)
    # Relative 1e-14: a sum of 7 positive terms, each rounded.
    np.testing.assert_allclose(w @ x[:, None] ** k, LENGTH ** (k + 1) / (k + 1), rtol=1e-14)


# -- interface: registry, validation, n = 0 ---------------------------------


def test_make_basis_builds_clamped_free():
    """make_basis('clamped_free', l, n) returns the clamped-free basis of that size."""
    basis = make_basis("clamped_free", LENGTH, 3)
    assert isinstance(basis, ClampedFreeBasis)
    assert (basis.name, basis.length, basis.n) == ("clamped_free", LENGTH, 3)
    assert "clamped_free" in available_bases()


def test_make_basis_rejects_unknown_name():
    """An unknown basis name raises ValueError naming 'basis' and the valid names."""
    with pytest.raises(ValueError, match="basis") as info:
        make_basis("chebyshev", LENGTH, 2)
    assert "clamped_free" in str(info.value)


def test_registered_basis_uses_shared_machinery(monkeypatch):
    """A newly registered basis (polynomials x^(i+1)) gets validation and exact integrals."""
    monkeypatch.setattr(shape_basis, "_BASES", dict(shape_basis._BASES))

    @register_basis
    class PolynomialBasis(ShapeBasis):
        name: ClassVar[str] = "polynomial_test"

        def _values(self, x):
            p = np.arange(2, self.n + 2)
            return x[:, None] ** p

        def _slopes(self, x):
            p = np.arange(2, self.n + 2)
            return p * x[:, None] ** (p - 1)

        def _curvatures(self, x):
            p = np.arange(2, self.n + 2)
            return p * (p - 1) * x[:, None] ** (p - 2)

    basis = make_basis("polynomial_test", LENGTH, 3)
    assert isinstance(basis, PolynomialBasis)
    p = np.arange(2, 5)
    psi_psi = basis.modal_integrals(RHO, EI).psi_psi
    # Gauss-Legendre with >= 32 nodes is exact for these degree <= 8 integrands.
    degree = p[:, None] + p + 1
    np.testing.assert_allclose(psi_psi, RHO * LENGTH**degree / degree, rtol=1e-13)
    with pytest.raises(ValueError, match=r"\[0, l\]"):
        basis.values([2 * LENGTH])


def test_points_outside_link_are_rejected():
    """x outside [0, l] by more than 1e-12 l raises ValueError; within it, x is clipped."""
    basis = ClampedFreeBasis(LENGTH, 3)
    for bad in (-1e-9, LENGTH * (1 + 1e-9)):
        for method in (basis.values, basis.slopes, basis.curvatures, basis.third_derivatives):
            with pytest.raises(ValueError, match="x must lie"):
                method(np.array([0.1, bad]))
    np.testing.assert_array_equal(basis.values([LENGTH * (1 + 1e-13)]), basis.values([LENGTH]))
    np.testing.assert_array_equal(basis.values([-1e-14 * LENGTH]), basis.values([0.0]))
    with pytest.raises(ValueError, match="finite"):
        basis.values([np.nan])
    with pytest.raises(ValueError, match="1-D"):
        basis.values(np.zeros((2, 2)))


def test_scalar_and_array_points_give_rows():
    """A scalar x gives one row; k points give k rows of n columns."""
    basis = ClampedFreeBasis(LENGTH, 3)
    assert basis.values(0.3).shape == (1, 3)
    assert basis.slopes(np.linspace(0, LENGTH, 5)).shape == (5, 3)
    np.testing.assert_array_equal(basis.values(0.3)[0], basis.values([0.1, 0.3])[1])


def test_zero_modes_give_empty_arrays():
    """n = 0 is allowed and every evaluator returns arrays with a zero-length mode axis."""
    basis = make_basis("clamped_free", LENGTH, 0)
    x = np.linspace(0.0, LENGTH, 4)
    for method in (basis.values, basis.slopes, basis.curvatures, basis.third_derivatives):
        assert method(x).shape == (4, 0)
    assert basis.tip_values().shape == (0,)
    assert basis.tip_slopes().shape == (0,)
    assert basis.beta.shape == basis.sigma.shape == (0,)
    assert clamped_free_beta_l(0).shape == (0,)
    integrals = basis.modal_integrals(RHO, EI)
    assert isinstance(integrals, ModalIntegrals)
    assert integrals.psi.shape == integrals.x_psi.shape == (0,)
    assert integrals.psi_psi.shape == integrals.stiffness.shape == (0, 0)
    assert integrals.gram.shape == (2, 2)
    np.linalg.cholesky(integrals.gram)


def test_constructor_validates_length_and_n():
    """Non-positive length or negative / non-integer n are rejected with the field named."""
    with pytest.raises(ValueError, match="length"):
        ClampedFreeBasis(0.0, 2)
    with pytest.raises(ValueError, match="n must be"):
        ClampedFreeBasis(LENGTH, -1)
    with pytest.raises(TypeError, match="n must be"):
        ClampedFreeBasis(LENGTH, 2.0)


def test_the_guides_import_paths_still_work():
    """docs/guide.md named ShapeBasis and ClampedFreeBasis in drake_flexloop.model.bases: they stay there."""
    from drake_flexloop.model import bases

    assert bases.ShapeBasis is ShapeBasis
    assert bases.ClampedFreeBasis is ClampedFreeBasis
