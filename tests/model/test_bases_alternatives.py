"""Tests of the alternative link bases of drake_flexloop.model.bases (issue #6): loaded_cantilever,
tip_shape_bases, polynomial_bases.

The single-link tests use link B4 of the rig (l = 0.327 m, m = 0.188 kg,
EI = 39.3 N m^2) and its stator as tip body (m = 2.100 kg, c = 0.206 kg m,
J = 24.3e-3 kg m^2 about the link tip, Table 1): a heavy tip, c != 0, so the
full tip-body coupling is exercised. Closed forms are solved here
independently of the package: brentq on the textbook determinants in the
cosh / sinh / cos / sin form.
"""

import inspect

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq

from drake_flexloop.model.bases import available_bases, make_basis
from drake_flexloop.model.beam_modes import clamped_clamped_beta_l, clamped_free_beta_l
from drake_flexloop.model.loaded_cantilever import (
    LoadedCantileverBasis,
    _loaded_eigenvalue_count,
    loaded_cantilever_beta_l,
)
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.shape_basis import ShapeBasis, TipBody

LENGTH = 0.327  # m, link B4
RHO = 0.188 / 0.327  # kg/m
EI = 39.3  # N m^2
TIP = TipBody(mass=2.100, first_moment=0.206, second_moment=24.3e-3)  # B4 stator, about the tip
NO_TIP = TipBody(0.0, 0.0, 0.0)
OMEGA_SCALE = np.sqrt(EI / (RHO * LENGTH**4))  # rad/s per (beta l)^2

ALL_BASES = ("clamped_free", "clamped_free_static", "craig_bampton", "legendre", "loaded", "polynomial")
# The bases whose span contains the static tip-moment and tip-force shapes (x^2, x^3) for N >= 2.
STATIC_BASES = ("clamped_free_static", "craig_bampton", "legendre", "polynomial")


def basis(name, n, tip=TIP):
    """make_basis with the link data every basis accepts (the loaded one uses them)."""
    return make_basis(name, LENGTH, n, tip=tip, mass_per_length=RHO, EI=EI)


def ritz_frequencies(b, tip=None):
    """Rayleigh-Ritz frequencies (rad/s) of the cantilever in basis b, with an optional tip body."""
    mi = b.modal_integrals(RHO, EI)
    M = np.array(mi.psi_psi)
    if tip is not None:
        T = np.vstack([b.tip_values(), b.tip_slopes()])  # (2, n): v(l), v'(l) per unit q
        M = M + T.T @ tip.inertia @ T
    return np.sqrt(scipy.linalg.eigh(mi.stiffness, M, eigvals_only=True))


def textbook_roots(det, z_max, n_grid=40000):
    """Roots of det(z) on (0, z_max] by a sign scan and brentq (independent of the package)."""
    z = np.linspace(1e-3, z_max, n_grid)
    d = det(z)
    i = np.flatnonzero(np.sign(d[:-1]) != np.sign(d[1:]))
    return np.array([brentq(det, z[k], z[k + 1], xtol=1e-15, rtol=1e-15) for k in i])


def tip_body_determinant(tip):
    """Textbook frequency determinant of a cantilever with tip body, V = a (cosh - cos) + b (sinh - sin)."""
    mu = tip.mass / (RHO * LENGTH)
    gamma = tip.first_moment / (RHO * LENGTH**2)
    kappa = tip.second_moment / (RHO * LENGTH**3)

    def det(z):
        ch, sh, c, s = np.cosh(z), np.sinh(z), np.cos(z), np.sin(z)
        # u-derivatives 0..3 at the tip u = 1 of the two clamped-root solutions.
        Va = (ch - c, z * (sh + s), z**2 * (ch + c), z**3 * (sh - s))
        Vb = (sh - s, z * (ch - c), z**2 * (sh + s), z**3 * (ch + c))
        # EI v'' = omega^2 (c v + J v'), EI v''' = -omega^2 (m v + c v'), made dimensionless.
        moment = [V[2] - z**4 * (gamma * V[0] + kappa * V[1]) for V in (Va, Vb)]
        shear = [V[3] + z**4 * (mu * V[0] + gamma * V[1]) for V in (Va, Vb)]
        return moment[0] * shear[1] - moment[1] * shear[0]

    return det


@pytest.fixture(scope="module")
def free_exact():
    """First six clamped-free frequencies, rad/s, from brentq on 1 + cos z cosh z = 0."""
    z = textbook_roots(lambda z: 1.0 + np.cos(z) * np.cosh(z), 18.0)
    assert z.size == 6
    return z**2 * OMEGA_SCALE


@pytest.fixture(scope="module")
def tip_exact():
    """First five frequencies, rad/s, of the cantilever carrying TIP, from the textbook determinant."""
    # z < 12 keeps cosh z < 1e5, so the determinant's cancellation (of
    # products ~cosh^2 down to ~cosh) costs at most 1e-10 relative in z.
    z = textbook_roots(tip_body_determinant(TIP), 12.0)
    assert z.size == 5
    return z**2 * OMEGA_SCALE


# -- frequencies of one link: closed forms --------------------------------------

# (basis, N, modes checked, rtol). "exact": the span contains the exact
# eigenfunctions, so Ritz returns them to rounding (1e-9 allows for eigh on
# cond(K) up to ~1e6). Otherwise rtol is about 3x the truncation error
# measured at that N, and the claim is convergence from above.
FREE_CASES = [
    ("clamped_free", 10, 6, 1e-9),  # exact: the modes themselves
    ("loaded", 10, 6, 1e-9),  # exact: with no tip body the loaded modes are the clamped-free ones
    ("clamped_free_static", 8, 6, 1e-9),  # exact: spans clamped-free modes 1..6
    ("craig_bampton", 20, 4, 3e-5),  # measured 7e-6 (mode 4)
    ("legendre", 12, 4, 3e-7),  # measured 7e-8 (mode 4)
    ("polynomial", 6, 2, 5e-5),  # measured 1.4e-5 (mode 2); higher modes need more degrees
]


@pytest.mark.parametrize(("name", "n", "modes", "rtol"), FREE_CASES)
def test_free_cantilever_frequencies_match_closed_form(free_exact, name, n, modes, rtol):
    """Ritz frequencies of a bare cantilever equal (beta_i l)^2 sqrt(EI / rho l^4), approached from above."""
    omega = ritz_frequencies(basis(name, n, tip=NO_TIP))[:modes]
    # From above up to rounding: eigh's relative error here is < 1e-10.
    assert np.all(omega >= free_exact[:modes] * (1 - 1e-10))
    np.testing.assert_allclose(omega, free_exact[:modes], rtol=rtol, atol=0)


TIP_CASES = [
    ("loaded", 6, 5, 1e-9),  # exact: the modes of this very tip body
    ("clamped_free_static", 20, 4, 3e-10),  # measured 9e-11 (mode 4)
    ("craig_bampton", 20, 4, 1e-7),  # measured 2e-8
    ("legendre", 12, 4, 1e-10),  # measured 1e-12: spectral convergence
    ("polynomial", 6, 2, 3e-9),  # measured 8e-10 (mode 2)
    ("clamped_free", 40, 4, 0.07),  # measured 2.1 %: the slow 1/N of the paper's basis
]


@pytest.mark.parametrize(("name", "n", "modes", "rtol"), TIP_CASES)
def test_tip_body_cantilever_frequencies_match_closed_form(tip_exact, name, n, modes, rtol):
    """With the stator as tip mass and inertia, Ritz frequencies match the textbook determinant's roots, from above."""
    omega = ritz_frequencies(basis(name, n), tip=TIP)[:modes]
    assert np.all(omega >= tip_exact[:modes] * (1 - 1e-10))
    np.testing.assert_allclose(omega, tip_exact[:modes], rtol=rtol, atol=0)


def test_clamped_free_converges_slowly_with_a_tip_body(tip_exact):
    """With the tip body the clamped-free error falls like 1/N (halves from N = 20 to 40), from above."""
    e20 = ritz_frequencies(basis("clamped_free", 20), tip=TIP)[:4] / tip_exact[:4] - 1
    e40 = ritz_frequencies(basis("clamped_free", 40), tip=TIP)[:4] / tip_exact[:4] - 1
    assert np.all(e40 > 0)
    # Ratio 2 for order 1; allow 1.7..2.6 for the pre-asymptotic range.
    assert np.all((e20 / e40 > 1.7) & (e20 / e40 < 2.6)), e20 / e40


def test_loaded_natural_frequencies_are_the_textbook_roots(tip_exact):
    """LoadedCantileverBasis.natural_frequencies equals the brentq roots of the textbook determinant to 1e-10."""
    # Both are root finders to ~1e-15 in z; the textbook form's cancellation
    # limits it to ~1e-10 (fixture), which sets the tolerance.
    b = basis("loaded", 5)
    np.testing.assert_allclose(b.natural_frequencies(EI), tip_exact, rtol=1e-10, atol=0)


# -- the loaded basis: roots for any n, boundary conditions, orthogonality --------


def test_loaded_roots_without_tip_body_are_clamped_free_for_300_modes():
    """With a zero tip body the root finder returns the clamped-free roots to 1e-14 relative, for 300 modes."""
    # 300 modes reach beta l ~ 940, where cosh overflows: only the O(1)
    # determinant and the bisection on the Wittrick-Williams count work there.
    z = loaded_cantilever_beta_l(300, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(z, clamped_free_beta_l(300), rtol=1e-14, atol=0)


def test_loaded_roots_with_a_huge_tip_body_tend_to_clamped_clamped():
    """A tip body of 1e6 times the link's mass and inertia gives two slow modes, then the clamped-clamped roots."""
    mu = kappa = 1e6
    z = loaded_cantilever_beta_l(10, mu, 0.0, kappa)
    # The two slow modes: the tip body on the massless cantilever's tip
    # stiffness EI / l^3 [[12, -6], [-6, 4]] on (v, l v'), so z^4 are the
    # eigenvalues of that matrix over diag(mu, kappa); the link's own mass
    # corrects them by O(1 / mu) relative, so 1e-4 on z.
    z4 = np.linalg.eigvalsh(np.array([[12.0, -6.0], [-6.0, 4.0]]) / mu)
    np.testing.assert_allclose(z[:2], z4 ** 0.25, rtol=1e-4)
    # The tip is nearly held: the rest are clamped-clamped roots, shifted by O(1 / mu).
    np.testing.assert_allclose(z[2:], clamped_clamped_beta_l(8), rtol=1e-5, atol=0)


def test_clamped_clamped_roots_match_tabulated():
    """clamped_clamped_beta_l gives Blevins' roots 4.7300, 7.8532, 10.9956, 14.1372 to 1e-12."""
    tabulated = [4.730040744862704, 7.853204624095838, 10.99560783800167, 14.13716549125746]
    np.testing.assert_allclose(clamped_clamped_beta_l(4), tabulated, rtol=1e-12)


def test_loaded_count_brackets_each_root():
    """The Wittrick-Williams count is i - 1 just below the i-th root and i just above it, for 40 roots."""
    b = basis("loaded", 40)
    z = b.beta_l
    count = _loaded_eigenvalue_count
    below = count(z * (1 - 1e-6), b.mu, b.gamma, b.kappa)
    above = count(z * (1 + 1e-6), b.mu, b.gamma, b.kappa)
    np.testing.assert_array_equal(below, np.arange(40))
    np.testing.assert_array_equal(above, np.arange(1, 41))


def test_loaded_modes_satisfy_tip_body_boundary_conditions():
    """Each loaded mode has EI psi''(l) = omega^2 (c psi + J psi') and EI psi'''(l) = -omega^2 (m psi + c psi'), 50 modes."""
    # Both sides grow like omega^2 while psi(l), psi'(l) shrink (the tip
    # nearly held), so they are differences of large terms: measured
    # relative residuals rise from 1e-15 (mode 1) to 2e-8 (modes 38-41), the
    # conditioning of the null vector. Tolerance 1e-7.
    b = basis("loaded", 50)
    w2 = b.natural_frequencies(EI) ** 2
    v, dv = b.tip_values(), b.tip_slopes()
    tip = np.array([LENGTH])
    moment = EI * b.curvatures(tip)[0]
    shear = EI * b.third_derivatives(tip)[0]
    moment_rhs = w2 * (TIP.first_moment * v + TIP.second_moment * dv)
    shear_rhs = -w2 * (TIP.mass * v + TIP.first_moment * dv)
    np.testing.assert_allclose(moment, moment_rhs, rtol=1e-7, atol=0)
    np.testing.assert_allclose(shear, shear_rhs, rtol=1e-7, atol=0)
    # Clamped root and the documented normalisation.
    assert np.all(np.abs(b.values(0.0)[0]) < 1e-12)
    assert np.all(np.abs(b.slopes(0.0)[0] / b.beta) < 1e-12)
    np.testing.assert_allclose(np.diag(b.modal_integrals(1.0, 1.0).psi_psi), LENGTH, rtol=1e-12)
    assert np.all(b.curvatures(0.0)[0] > 0)


def test_loaded_modes_are_orthogonal_with_the_tip_body():
    """int rho psi_i psi_j + t_i^T [[m, c], [c, J]] t_j and the stiffness are diagonal to 1e-10 (60 modes)."""
    # Quadrature is exact to rounding; the modes' own accuracy (roots to
    # ~1e-15, null vectors to ~1e-13) sets the 1e-10 on normalised entries.
    b = basis("loaded", 60)
    mi = b.modal_integrals(RHO, EI)
    T = np.vstack([b.tip_values(), b.tip_slopes()])
    for A in (mi.psi_psi + T.T @ TIP.inertia @ T, mi.stiffness):
        d = np.sqrt(np.diag(A))
        np.testing.assert_allclose(A / np.outer(d, d), np.eye(60), rtol=0, atol=1e-10)


# -- mass and stiffness matrices ------------------------------------------------

SPD_CASES = [(name, n) for name in ALL_BASES for n in (1, 2, 5, 12) if not (name == "polynomial" and n > 6)]


@pytest.mark.parametrize(("name", "n"), SPD_CASES)
def test_mass_and_stiffness_are_symmetric_positive_definite(name, n):
    """gram = int rho phi phi^T, psi_psi and the stiffness are exactly symmetric and Cholesky-factorable."""
    mi = basis(name, n).modal_integrals(RHO, EI)
    for A in (mi.gram, mi.psi_psi, mi.stiffness):
        np.testing.assert_array_equal(A, A.T)
        np.linalg.cholesky(A)
    assert np.isfinite(mi.condition_number) and mi.condition_number >= 1.0


def test_polynomial_gram_condition_grows_exponentially():
    """cond(gram) of the monomials grows by a factor 18-33 per function: 1e7 at N = 4, beyond 1e12 at N = 8."""
    cond = np.array([basis("polynomial", n).modal_integrals(RHO, EI).condition_number for n in range(2, 9)])
    # Hilbert-like: measured factors 18, 29, 32, 32, 32, 33 (e^3.5 = 33 asymptotically).
    assert np.all(np.diff(np.log(cond)) > np.log(15))
    assert 1e6 < cond[2] < 1e8 and cond[-1] > 1e12
    # The same space in the Legendre form stays well conditioned.
    assert basis("legendre", 8).modal_integrals(RHO, EI).condition_number < 1e8


def test_polynomial_closed_form_integrals_match_quadrature():
    """The closed-form monomial integrals equal Gauss-Legendre quadrature of the same functions to 1e-13."""
    b = basis("polynomial", 5)
    exact = b._unit_integrals()
    quad = ShapeBasis._unit_integrals(b)  # the default quadrature path
    for e, q in zip(exact, quad, strict=True):
        np.testing.assert_allclose(e, q, rtol=1e-13, atol=0)


def test_legendre_spans_the_polynomial_space():
    """legendre and polynomial give the same Ritz frequencies (same span x^2..x^(N+1)) to 1e-9 at N = 5."""
    # Monomials at N = 5: cond(psi_psi) ~ 1e7, so eigh on them carries
    # ~eps cond ~ 2e-9 relative (measured 1.3e-10 on mode 4): tolerance 1e-9.
    for tip in (NO_TIP, TIP):
        a = ritz_frequencies(basis("legendre", 5), tip=tip)[:4]
        p = ritz_frequencies(basis("polynomial", 5), tip=tip)[:4]
        np.testing.assert_allclose(a, p, rtol=1e-9, atol=0)


def test_static_bases_orthogonality_and_tip_motion():
    """clamped_free_static is stiffness-orthogonal, int psi^2 = l, psi_2 has zero tip slope, psi_k>2 no tip motion."""
    # K-orthogonality is by two-pass Gram-Schmidt: rounding, 1e-12 normalised.
    for name in ("clamped_free_static", "craig_bampton"):
        b = basis(name, 8)
        mi = b.modal_integrals(1.0, 1.0)
        d = np.sqrt(np.diag(mi.stiffness))
        np.testing.assert_allclose(mi.stiffness / np.outer(d, d), np.eye(8), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.diag(mi.psi_psi), LENGTH, rtol=1e-12)
        assert abs(b.tip_slopes()[1] * LENGTH) < 1e-12
        assert np.all(np.abs(b.tip_values()[2:]) < 1e-11)
        assert np.all(np.abs(b.tip_slopes()[2:] * LENGTH) < 1e-11)


@pytest.mark.parametrize("name", ["clamped_free_static", "craig_bampton", "legendre", "polynomial"])
def test_derivatives_match_central_differences(name):
    """Slopes, curvatures and third derivatives agree with central differences of the function below."""
    # Central differences with h = 1e-5 l: truncation h^2 |f'''| / 6 ~ 1e-10
    # relative for these smooth low-order shapes, rounding eps / h ~ 1e-11;
    # tolerance 1e-7 of each derivative's scale.
    b = basis(name, 5)
    rng = np.random.default_rng(6)
    h = 1e-5 * LENGTH
    x = rng.uniform(h, LENGTH - h, size=30)
    for lower, upper in ((b.values, b.slopes), (b.slopes, b.curvatures), (b.curvatures, b.third_derivatives)):
        fd = (lower(x + h) - lower(x - h)) / (2 * h)
        exact = upper(x)
        # Per-function scale, floored where a derivative vanishes identically (the third derivative of u^2 is zero).
        scale = np.maximum(np.abs(exact).max(axis=0), 1e-3 * np.abs(exact).max())
        np.testing.assert_allclose(fd / scale, exact / scale, rtol=0, atol=1e-7)


# -- static tip loads -----------------------------------------------------------


def static_deflection(b, load):
    """v(x) on a grid from K q = f, f the generalised force of a tip force or a tip moment."""
    K = b.modal_integrals(RHO, EI).stiffness
    f = b.tip_values() if load == "force" else b.tip_slopes()
    x = np.linspace(0.0, LENGTH, 41)
    return x, b.values(x) @ np.linalg.solve(K, f)


@pytest.mark.parametrize(("name", "n"), [(name, n) for name in STATIC_BASES for n in (2, 5)])
def test_static_tip_force_and_moment_are_exact(name, n):
    """K q = F psi(l) and K q = M psi'(l) give v = F x^2 (3l - x) / (6 EI) and M x^2 / (2 EI) exactly."""
    # The bases contain x^2 and x^3, so Ritz returns the exact static
    # solution; only the solve's rounding (cond K ~ 1e5 at N = 5) remains.
    # Tolerance 1e-9 of the tip deflection.
    b = basis(name, n)
    x, v_force = static_deflection(b, "force")
    exact_force = x**2 * (3 * LENGTH - x) / (6 * EI)
    np.testing.assert_allclose(v_force, exact_force, rtol=0, atol=1e-9 * exact_force[-1])
    x, v_moment = static_deflection(b, "moment")
    exact_moment = x**2 / (2 * EI)
    np.testing.assert_allclose(v_moment, exact_moment, rtol=0, atol=1e-9 * exact_moment[-1])


def test_one_function_holds_the_tip_moment_exactly():
    """At N = 1 the static bases are the tip-moment shape u^2: a tip moment is exact, a tip force is not."""
    for name in STATIC_BASES:
        b = basis(name, 1)
        x, v = static_deflection(b, "moment")
        np.testing.assert_allclose(v, x**2 / (2 * EI), rtol=0, atol=1e-12 * LENGTH**2 / EI)
        x, v = static_deflection(b, "force")
        assert abs(v[-1] / (LENGTH**3 / (3 * EI)) - 1) > 0.05  # Ritz stiffens: 25 % at the tip


def test_clamped_free_modes_miss_the_tip_loads():
    """Ten clamped-free modes give zero tip curvature under a tip moment and zero tip shear under a tip force."""
    # Exact: tip curvature M / EI and tip shear force -F. Every clamped-free mode has
    # zero tip curvature and zero tip shear, so the basis cannot carry either load at
    # the tip (the reason for its 1/N convergence in the loop).
    b = basis("clamped_free", 10)
    K = b.modal_integrals(RHO, EI).stiffness
    tip = np.array([LENGTH])
    q_moment = np.linalg.solve(K, b.tip_slopes())  # M = 1 N m
    q_force = np.linalg.solve(K, b.tip_values())  # F = 1 N
    assert abs(b.curvatures(tip)[0] @ q_moment) < 1e-10 / EI
    assert abs(b.third_derivatives(tip)[0] @ q_force) < 1e-9 / EI
    for name in STATIC_BASES:  # ... while the static bases carry both
        s = basis(name, 2)
        Ks = s.modal_integrals(RHO, EI).stiffness
        np.testing.assert_allclose(s.curvatures(tip)[0] @ np.linalg.solve(Ks, s.tip_slopes()), 1 / EI, rtol=1e-10)
        np.testing.assert_allclose(
            EI * s.third_derivatives(tip)[0] @ np.linalg.solve(Ks, s.tip_values()), -1.0, rtol=1e-10
        )


# -- the rig: every basis through the unchanged public API ----------------------


def test_public_signatures_do_not_depend_on_the_basis():
    """build_rig, modal_analysis and make_basis keep their signatures; make_basis's new options are keyword-only."""
    rig_params = inspect.signature(build_rig).parameters
    assert list(rig_params)[:3] == ["params", "modes_per_link", "basis"]
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in list(rig_params.values())[1:])
    assert list(inspect.signature(modal_analysis).parameters) == ["rig", "rho"]
    params = inspect.signature(make_basis).parameters
    required = [p for p, v in params.items() if v.default is inspect.Parameter.empty]
    assert required == ["name", "length", "n"]
    for extra in ("tip", "mass_per_length", "EI"):
        assert params[extra].kind is inspect.Parameter.KEYWORD_ONLY and params[extra].default is None


def test_every_basis_is_registered():
    """available_bases lists the paper's basis and the five alternatives."""
    assert set(ALL_BASES) <= set(available_bases())


@pytest.mark.parametrize("name", ALL_BASES)
def test_modal_analysis_runs_for_every_basis(rig_params, name):
    """build_rig(basis=name) and modal_analysis give 8 finite, positive, ascending frequencies at N = 2."""
    ma = modal_analysis(build_rig(rig_params, modes_per_link=2, basis=name))
    f = ma.frequencies_hz
    assert f.shape == (8,)
    assert np.all(np.isfinite(f)) and np.all(f > 0) and np.all(np.diff(f) >= 0)
    assert ma.rig.basis_name == name


@pytest.fixture(scope="module")
def converged_hz(rig_params):
    """Converged first eight frequencies: legendre at N = 12, checked against craig_bampton at N = 20."""
    ref = modal_analysis(build_rig(rig_params, modes_per_link=12, basis="legendre")).frequencies_hz[:8]
    other = modal_analysis(build_rig(rig_params, modes_per_link=20, basis="craig_bampton")).frequencies_hz[:8]
    # Two independent bases, both converged: they agree to rounding (measured 3e-9).
    np.testing.assert_allclose(other, ref, rtol=1e-7)
    return ref


def test_same_span_bases_give_identical_frequencies(rig_params):
    """At N = 2 the four bases spanning x^2, x^3 give the same closed-loop frequencies to 1e-9."""
    # Different coordinates of one space: only rounding separates them.
    f = [modal_analysis(build_rig(rig_params, modes_per_link=2, basis=b)).frequencies_hz for b in STATIC_BASES]
    for g in f[1:]:
        np.testing.assert_allclose(g, f[0], rtol=1e-9)


def test_acceptance_two_functions_six_modes_four_functions_eight(rig_params, converged_hz):
    """legendre: first six within 0.25 % of converged at N = 2, first eight within 0.25 % at N = 4 (issue #6)."""
    f2 = modal_analysis(build_rig(rig_params, modes_per_link=2, basis="legendre")).frequencies_hz[:6]
    f4 = modal_analysis(build_rig(rig_params, modes_per_link=4, basis="legendre")).frequencies_hz[:8]
    err2 = f2 / converged_hz[:6] - 1
    err4 = f4 / converged_hz - 1
    # Ritz: from above (rounding 1e-8); measured max 0.052 % and 0.002 %.
    assert np.all(err2 > -1e-8) and np.all(err4 > -1e-8)
    assert np.all(err2 < 2.5e-3), err2
    assert np.all(err4 < 2.5e-3), err4


def test_clamped_free_needs_far_more_functions(rig_params, converged_hz):
    """The paper's basis at N = 2 misses the first six by more than 10 %, and at N = 10 still by more than 1 %."""
    f2 = modal_analysis(build_rig(rig_params, modes_per_link=2)).frequencies_hz[:6]
    f10 = modal_analysis(build_rig(rig_params, modes_per_link=10)).frequencies_hz[:6]
    assert np.max(f2 / converged_hz[:6] - 1) > 0.10
    assert np.max(f10 / converged_hz[:6] - 1) > 0.01


# -- options and errors -----------------------------------------------------------


def test_unknown_basis_raises_naming_basis_and_the_valid_list(rig_params):
    """An unknown name raises ValueError naming 'basis' and listing all registered bases, also via build_rig."""
    for call in (lambda: make_basis("chebyshev", LENGTH, 2),
                 lambda: build_rig(rig_params, modes_per_link=2, basis="chebyshev")):
        with pytest.raises(ValueError, match="basis") as info:
            call()
        for name in ALL_BASES:
            assert repr(name) in str(info.value)


def test_loaded_needs_tip_and_mass_per_length():
    """make_basis('loaded') without the tip body or rho raises ValueError; the other bases ignore both."""
    with pytest.raises(ValueError, match="tip"):
        make_basis("loaded", LENGTH, 2)
    with pytest.raises(ValueError, match="mass_per_length"):
        make_basis("loaded", LENGTH, 2, tip=TIP)
    a = make_basis("craig_bampton", LENGTH, 3)
    b = make_basis("craig_bampton", LENGTH, 3, tip=TIP, mass_per_length=RHO, EI=EI)
    x = np.linspace(0, LENGTH, 5)
    np.testing.assert_array_equal(a.values(x), b.values(x))
    assert isinstance(basis("loaded", 2), LoadedCantileverBasis)


def test_tip_body_validation():
    """TipBody rejects negative mass or inertia, non-finite values and J m < c^2."""
    for bad in ((-1.0, 0.0, 1.0), (1.0, 0.0, -1.0), (1.0, np.nan, 1.0), (1.0, 2.0, 1.0)):
        with pytest.raises(ValueError, match="tip"):
            TipBody(*bad)
    np.testing.assert_array_equal(TIP.inertia, [[2.1, 0.206], [0.206, 24.3e-3]])


@pytest.mark.parametrize("name", ALL_BASES)
def test_zero_functions_are_allowed(name):
    """n = 0 gives empty evaluators and a 2 x 2 Gram matrix for every basis."""
    b = basis(name, 0)
    assert b.values(np.linspace(0, LENGTH, 3)).shape == (3, 0)
    assert b.modal_integrals(RHO, EI).gram.shape == (2, 2)
