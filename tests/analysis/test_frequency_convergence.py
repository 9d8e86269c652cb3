"""Tests of drake_flexloop.analysis.frequency_convergence: frequencies against N and the convergence page."""

import numpy as np
import pytest

from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ, convergence_markdown, frequency_convergence


def test_frequencies_fall_as_modes_per_link_grow(rig_params):
    """With nested clamped-free bases each frequency is non-increasing in N (Rayleigh-Ritz)."""
    data = frequency_convergence(rig_params, [4, 2, 3, 6])
    np.testing.assert_array_equal(data["modes_per_link"], [2, 3, 4, 6])
    f = data["frequencies_hz"]
    assert f.shape == (4, 8)
    # Interlacing guarantees it exactly; 1e-12 relative allows for rounding.
    assert np.all(np.diff(f, axis=0) <= 1e-12 * f[1:])
    assert data["extrapolated_from"] == (3, 6)
    assert np.all(data["extrapolated_hz"] < f[-1])


def test_convergence_markdown_tabulates_table3(rig_params):
    """The page has a column per requested N, Table 3's values and the figure link; a missing N raises."""
    data = frequency_convergence(rig_params, [2, 5, 10], n_modes=6)
    text = convergence_markdown(data, [2, 10], figure_file="convergence.png")
    assert "| N = 2 | N = 10 |" in text
    for f in PAPER_TABLE3_HZ:
        assert f"| {f:.1f} |" in text
    assert "![Frequencies versus modes per link](convergence.png)" in text
    assert "frequency_convergence.py: convergence_markdown" in text
    with pytest.raises(ValueError, match="N = \\[20"):
        convergence_markdown(data, [20])
