"""Transmission zeros of the mu-tip map (drake_flexloop.analysis.zeros): closed forms, the rank drop of G(s) at
each zero, python-control's zeros, and the positive-real theorem (no zero in Re s > 0 where G is positive
real)."""

import numpy as np
import pytest

from drake_flexloop.analysis.analysis_diagram import linearize_analysis
from drake_flexloop.analysis.lti import StateSpace
from drake_flexloop.analysis.hermitian_part import as_modal
from drake_flexloop.analysis.zeros import mu_tip_zeros, transmission_zeros, zeros_against_mu
from drake_flexloop.model.rig import build_rig


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


def test_closed_forms():
    """(s - 2)/((s + 1)(s + 3)) has its one zero at 2; diag((s + 4)/((s + 1)(s + 2)), (s - 5)/(s + 3)) has
    zeros -4 and 5 (the zeros of a diagonal system are its entries' zeros)."""
    siso = StateSpace(np.array([[0.0, 1.0], [-3.0, -4.0]]), np.array([[0.0], [1.0]]), np.array([[-2.0, 1.0]]),
                      np.zeros((1, 1)))
    np.testing.assert_allclose(transmission_zeros(siso), [2.0], rtol=1e-12)
    A = np.array([[0.0, 1.0, 0.0], [-2.0, -3.0, 0.0], [0.0, 0.0, -3.0]])
    B = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    C = np.array([[4.0, 1.0, 0.0], [0.0, 0.0, -8.0]])  # (s - 5)/(s + 3) = 1 - 8/(s + 3)
    D = np.array([[0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(np.sort(transmission_zeros(StateSpace(A, B, C, D)).real), [-4.0, 5.0], rtol=1e-12)
    with pytest.raises(ValueError, match="square"):
        transmission_zeros(StateSpace(A, B, C[:1], D[:1]))


def test_G_loses_rank_at_each_zero_and_python_control_agrees(rig2):
    """The truth plant at mu = 0.95 (zeros in the right half plane): at each zero the smallest singular value of
    G(z), evaluated from the modal blocks (not the pencil), is below 1e-6 of the largest, where at a point
    between zeros it is of order one; python-control finds the same zeros."""
    control = pytest.importorskip("control")
    lin = linearize_analysis(rig2, "truth", mu=0.95, C1=0.5, rho=(-0.3, 0.8, 0.0))
    z = transmission_zeros(lin.minimal)
    assert len(z) > 0
    modal = as_modal(lin.minimal)
    for zk in z:
        sv = np.linalg.svd(modal.evaluate([zk])[0], compute_uv=False)
        assert sv[-1] <= 1e-6 * sv[0], (zk, sv)
    away = np.linalg.svd(modal.evaluate([1.0 + 7.0j])[0], compute_uv=False)
    assert away[-1] >= 1e-3 * away[0]
    ss = lin.minimal.state_space()
    theirs = control.ss(ss.A, ss.B, ss.C, ss.D).zeros()
    key = lambda v: (round(v.real, 3), round(v.imag, 3))  # noqa: E731
    np.testing.assert_allclose(sorted(z, key=key), sorted(theirs, key=key), rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("plant, mus", [("design", (0.0, 0.5, 0.9)), ("truth", (0.0,))])
def test_positive_real_maps_have_no_right_half_plane_zero(rig2, plant, mus):
    """A positive-real square G(s) has no zero in Re s > 0. The design plant is positive real for every mu < 1
    (Lemma 1), the truth plant at mu = 0 (its collocated joint output): none of their zeros is there."""
    for mu in mus:
        r = mu_tip_zeros(rig2, plant, mu=mu, C1=0.5)
        assert len(r["zeros"]) > 0 and r["rhp"] == 0 and r["max_real"] <= r["tol"], (plant, mu, r["max_real"])


def test_the_first_right_half_plane_zero_is_bracketed(rig2):
    """zeros_against_mu's crossing: the truth plant has a zero in Re s > 0 at the mu it reports and none just
    below it (2^-20 of the grid step), and the grid's first point with one lies above it."""
    res = zeros_against_mu(rig2, "truth", mus=np.linspace(0.0, 1.0, 6), C1=0.5)
    mu_c = res["first_rhp_mu"]
    assert mu_c is not None and 0.0 < mu_c <= 1.0
    step = 0.2
    assert mu_tip_zeros(rig2, "truth", mu=mu_c)["rhp"] > 0
    assert mu_tip_zeros(rig2, "truth", mu=mu_c - step / 2**19)["rhp"] == 0
    first = next(m for m, n in zip(res["mu"], res["rhp"]) if n > 0)
    assert first >= mu_c
