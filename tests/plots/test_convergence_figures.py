"""Tests of drake_flexloop.plots.convergence_figures.

The basis figure is drawn in tests/analysis/test_basis_convergence.py, which builds the (costly) study.
"""

from drake_flexloop.analysis.frequency_convergence import frequency_convergence
from drake_flexloop.plots.convergence_figures import frequency_convergence_figure


def gids(ax, prefix):
    return [line.get_gid() for line in ax.get_lines() if (line.get_gid() or "").startswith(prefix)]


def test_frequency_convergence_figure_has_a_line_per_mode(rig_params):
    """The convergence figure has two axes with a line per mode, Table 3 and the 1/N slope."""
    data = frequency_convergence(rig_params, [2, 5, 10], n_modes=6)
    ax_f, ax_e = frequency_convergence_figure(data).get_axes()
    assert len(gids(ax_f, "mode ")) == len(gids(ax_e, "mode ")) == 6
    assert gids(ax_f, "table3") == ["table3"] and gids(ax_e, "slope") == ["slope"]
