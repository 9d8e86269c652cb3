"""Tests of build_rig's refusals: ill-conditioned bases and absurd mode counts (model/rig.py)."""

import numpy as np
import pytest

from drake_flexloop.model.rig import ILL_CONDITIONED, MAX_MODES_PER_LINK, build_rig


def test_monomials_at_eight_per_link_are_refused_with_advice(rig_params):
    """The monomial basis at N = 8 (Gram condition ~1e13 > 1e12, a Hilbert-like matrix) is refused, naming basis, N and legendre."""
    with pytest.raises(ValueError, match=r"basis 'polynomial' with 8 functions per link is ill-conditioned.*legendre"):
        build_rig(rig_params, modes_per_link=8, basis="polynomial")


def test_monomials_at_seven_per_link_still_build(rig_params):
    """N = 7 monomials (condition ~4e11, below the limit) build, and their Gram matrix is below ILL_CONDITIONED."""
    rig = build_rig(rig_params, modes_per_link=7, basis="polynomial")
    assert max(b.modal_integrals(1.0, 1.0).condition_number for b in rig.bases) < ILL_CONDITIONED


def test_the_same_span_in_legendre_is_accepted(rig_params):
    """Legendre functions span the same polynomials orthogonally, so N = 8 is well conditioned."""
    rig = build_rig(rig_params, modes_per_link=8, basis="legendre")
    assert rig.N == 8


def test_check_can_be_turned_off_for_studies(rig_params):
    """The convergence study builds ill-conditioned rigs on purpose (to report them) with check_conditioning=False."""
    rig = build_rig(rig_params, modes_per_link=8, basis="polynomial", check_conditioning=False)
    assert np.isfinite(rig.K_ee).all()


def test_too_many_modes_per_link_are_refused(rig_params):
    """N above MAX_MODES_PER_LINK is refused before any basis is built, naming the valid range."""
    with pytest.raises(ValueError, match=rf"modes_per_link = {MAX_MODES_PER_LINK + 1} is out of range; valid: 0 to"):
        build_rig(rig_params, modes_per_link=MAX_MODES_PER_LINK + 1, basis="legendre")
