"""Tests of drake_flexloop.plots.modal_figures (Figs. 4-7) and of drake_flexloop.plots.save.

The data come from drake_flexloop.analysis.modal_sweeps at N = 2 modes per
link (tested in tests/analysis/test_modal_sweeps.py); here only the drawing.
"""

import pytest
from matplotlib.figure import Figure

from drake_flexloop.analysis.modal_sweeps import nodal_quality_vs_payload_scale, sweep_y
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.plots import modal_figures as figures
from drake_flexloop.plots import save


@pytest.fixture(scope="module")
def ma2(rig_params):
    """Modal analysis at the reference pose with 2 modes per link."""
    return modal_analysis(build_rig(rig_params, modes_per_link=2))


def gids(ax, prefix):
    """gids of the lines of ``ax`` that start with ``prefix``."""
    return [line.get_gid() for line in ax.get_lines() if (line.get_gid() or "").startswith(prefix)]


def test_mode_shapes_figure_has_six_panels_with_five_bodies_each(ma2):
    """Fig. 4 is a 2 x 3 grid; each panel draws the five bodies undeformed and deformed and is titled."""
    fig = figures.mode_shapes_figure(ma2, 6)
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 6
    for k, ax in enumerate(axes):
        assert len(gids(ax, "deformed:")) == 5
        assert len(gids(ax, "undeformed:")) == 5
        assert ax.get_title().startswith(f"mode {k + 1}: ")
        assert "Hz" in ax.get_title() and "J_\\alpha" in ax.get_title()


def test_payload_scale_figure_has_one_line_per_mode(rig_params):
    """Fig. 5 has one log-log axes with a line per mode."""
    data = nodal_quality_vs_payload_scale(rig_params, [0.1, 1.0, 100.0], 2, n_modes=5)
    fig = figures.nodal_quality_vs_payload_scale_figure(data)
    (ax,) = fig.get_axes()
    assert gids(ax, "mode ") == [f"mode {k}" for k in range(1, 6)]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"


def test_y_figures_have_one_line_per_mode(rig_params):
    """Figs. 6 and 7 each have one axes with a line per mode; Fig. 7 also marks Table 3."""
    data = sweep_y(rig_params, [0.9, 0.6, 0.3], modes_per_link=2)
    for make in (figures.nodal_quality_vs_y_figure, figures.frequencies_vs_y_figure):
        (ax,) = make(data).get_axes()
        assert gids(ax, "mode ") == [f"mode {k}" for k in range(1, 7)]
    (ax,) = figures.frequencies_vs_y_figure(data).get_axes()
    assert gids(ax, "table3") == ["table3"]


def test_save_writes_a_png(tmp_path, ma2):
    """save() creates missing directories and writes a PNG file."""
    fig = figures.nodal_quality_vs_payload_scale_figure(nodal_quality_vs_payload_scale(ma2.rig.params, [1.0, 2.0], 2))
    path = save(fig, tmp_path / "a" / "b.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_save_closes_a_pyplot_figure(tmp_path):
    """A figure made with pyplot is written and then closed (it leaves pyplot's registry)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    save(fig, tmp_path / "p.png", dpi=50)
    assert (tmp_path / "p.png").stat().st_size > 0
    assert not plt.fignum_exists(fig.number)
