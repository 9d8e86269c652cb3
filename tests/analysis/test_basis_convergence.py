"""Tests of drake_flexloop.analysis.basis_convergence: Richardson extrapolation and the basis study (issue #6)."""

import numpy as np
import pytest

from drake_flexloop.analysis.basis_convergence import (
    ConvergenceStudy,
    convergence_study,
    format_report,
    richardson_extrapolate,
)
from drake_flexloop.plots.convergence_figures import basis_convergence_figure


def test_richardson_recovers_a_pure_power_law():
    """For f = 3 + 2 N^-1.5 at N = 5, 10, 20 the observed order is 1.5 and f_inf = 3, to 1e-12."""
    n = np.array([5.0, 10.0, 20.0])
    f = 3.0 + 2.0 * n**-1.5
    p, f_inf = richardson_extrapolate(*f, ratio=2.0)
    # Exact in exact arithmetic; differences of O(0.1) numbers lose ~1e-15.
    assert p == pytest.approx(1.5, abs=1e-12)
    assert f_inf == pytest.approx(3.0, abs=1e-12)


def test_richardson_refuses_a_non_monotone_sequence():
    """Differences of opposite sign give NaN (no power law to extrapolate), not a number."""
    p, f_inf = richardson_extrapolate([1.0], [0.5], [0.7])
    assert np.isnan(p[0]) and np.isnan(f_inf[0])
    with pytest.raises(ValueError, match="ratio"):
        richardson_extrapolate(1.0, 0.5, 0.25, ratio=1.0)


@pytest.fixture(scope="module")
def study(rig_params) -> ConvergenceStudy:
    """A small study: three bases, N in {1, 2, 4, 7, 8, 9}, reference legendre at 10, Richardson 5/10/20."""
    return convergence_study(
        rig_params,
        bases=["clamped_free", "polynomial", "legendre"],
        counts=[1, 2, 4, 7, 8, 9],
        reference=("legendre", 10),
        richardson_counts=((5, 10, 20),),
    )


def test_ill_conditioned_polynomials_are_reported_not_fatal(study):
    """The monomials stop at N = 8 (cond(Gram) > 1e12) and N = 9 is skipped; no exception reaches the caller."""
    seq = study.sequences["polynomial"]
    assert seq.status[:4] == ("ok",) * 4
    assert seq.status[4] == "ill-conditioned" and seq.status[5] == "skipped"
    assert seq.gram_condition[4] > 1e12
    assert seq.last_meaningful_count() == 7 and seq.first_failure() == (8, "ill-conditioned")
    assert np.all(np.isnan(seq.frequencies_hz[4:]))
    # The same space in Legendre form is computed throughout.
    assert study.sequences["legendre"].status == ("ok",) * 6


def test_errors_are_ritz_upper_bounds_and_shrink(study):
    """Every error is positive up to rounding (Ritz from above) and the clamped-free max error falls with N."""
    for basis in study.bases:
        err = study.relative_errors(basis)
        assert np.all(err[~np.isnan(err)] > -5e-8)  # rounding of the reference, measured ~1e-8
    cf = study.max_error("clamped_free", 4)
    assert np.all(np.diff(cf) < 0)
    assert study.first_count_within("legendre", 2.5e-3, 6) == 2
    assert study.best_basis(4, 8) in ("polynomial", "legendre")
    # N = 1 has only 4 modes: the first six are "missing", not "zero error".
    assert np.isnan(study.error_at("legendre", 1, 6))


def test_richardson_confirms_the_reference(study):
    """The 5/10/20 clamped-free extrapolation agrees with the reference within 1 % (it is pre-asymptotic there)."""
    # Measured: 0.36 % (observed order) and 0.34 % (orders 1, 2 imposed) at
    # 5/10/20; the full study's 40/80/160 brings these to 0.03 % and 0.001 %.
    est = study.richardson[0]
    assert est.counts == (5, 10, 20)
    np.testing.assert_allclose(est.extrapolated_hz, study.reference_hz, rtol=1e-2)
    np.testing.assert_allclose(est.fixed_order_hz, study.reference_hz, rtol=1e-2)
    assert np.all(np.abs(est.order[:4] - 1) < 0.3)


def test_report_and_figure(study):
    """format_report writes the converged values, the N = 1, 2, 4, 8 table and a recommendation; the figure has two panels."""
    text = format_report(study, table_counts=(1, 2, 4, 8))
    assert "## Converged values" in text and "## Recommendation" in text
    assert "| `legendre` | 2 |" in text and "| `polynomial` | 8 |" in text
    assert "ill-conditioned" in text
    fig = basis_convergence_figure(study)
    assert len(fig.axes) == 2


def test_unknown_basis_is_rejected(rig_params):
    """An unknown basis name raises ValueError naming 'basis' before any work is done."""
    with pytest.raises(ValueError, match="basis"):
        convergence_study(rig_params, bases=["chebyshev"], counts=[1])


def test_cli_bases_writes_report_and_figure(capsys, tmp_path):
    """drake-flexloop bases writes basis_convergence.md and .png into --out; an unknown basis exits 2."""
    from drake_flexloop.cli import main

    status = main(["bases", "--out", str(tmp_path), "--bases", "legendre", "craig_bampton",
                   "--max-modes-per-link", "4"])
    assert status == 0
    text = (tmp_path / "basis_convergence.md").read_text(encoding="utf-8")
    assert "drake-flexloop bases" in text and "| `legendre` | 2 |" in text
    assert (tmp_path / "basis_convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["bases", "--out", str(tmp_path), "--bases", "chebyshev", "--max-modes-per-link", "1"]) == 2
    assert "valid values of basis" in capsys.readouterr().err
