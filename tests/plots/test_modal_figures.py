"""Tests of drake_flexloop.plots.modal_figures: data of Figs. 4-7 and of the convergence page, and the figures.

Sweeps use N = 2 modes per link to stay fast; the physics claims checked
here (J_alpha falls with payload size, frequencies fall with N, the drawn
loop stays closed) do not depend on N.
"""

import numpy as np
import pytest
from matplotlib.figure import Figure

from drake_flexloop.plots import modal_figures as figures
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig


@pytest.fixture(scope="module")
def ma2(rig_params):
    """Modal analysis at the reference pose with 2 modes per link."""
    return modal_analysis(build_rig(rig_params, modes_per_link=2))


def gids(ax, prefix):
    """gids of the lines of ``ax`` that start with ``prefix``."""
    return [line.get_gid() for line in ax.get_lines() if (line.get_gid() or "").startswith(prefix)]


def test_mode_shape_drawing_keeps_the_loop_closed(ma2):
    """Undeformed and mode-displaced drawings end arm 2 on ground joint 6 at (-0.6, 0) to 1e-9 m."""
    data = figures.mode_shape_data(ma2, 6)
    joint6 = data["ground_joints"][1]
    np.testing.assert_allclose(joint6, [-0.6, 0.0], atol=1e-15)
    assert np.linalg.norm(data["undeformed"][4][-1] - joint6) < 1e-9
    for shape in data["deformed"]:
        # Linearised displacement with J_c q_alpha = 0: the central difference
        # error (h^2 ~ 1e-10 relative) times the scale bounds the miss.
        assert np.linalg.norm(shape[4][-1] - joint6) < 1e-9
        assert np.linalg.norm(shape[0][0] - data["ground_joints"][0]) < 1e-12


def test_mode_shape_largest_displacement_is_the_requested_one(ma2):
    """The point that moves most in each drawn mode moves max_displacement (0.05 m here) to 1e-12."""
    data = figures.mode_shape_data(ma2, 4, max_displacement=0.05)
    for shape in data["deformed"]:
        d = max(np.max(np.linalg.norm(p - u, axis=1)) for p, u in zip(shape, data["undeformed"]))
        assert d == pytest.approx(0.05, rel=1e-12)
    assert data["scale"].shape == (4,)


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


def test_nodal_quality_falls_as_the_payload_grows(rig_params):
    """J_alpha of each of the first six modes falls as eps_P grows from 0.1 to 100 (Fig. 5, Lemma 3)."""
    data = figures.nodal_quality_vs_payload_scale(rig_params, [0.1, 1.0, 10.0, 100.0], 2)
    J = data["nodal_quality"]
    assert J.shape == (4, 6)
    assert np.all(np.diff(J, axis=0) < 0)
    assert np.all(J[-1] < 0.1 * J[0])


def test_payload_scale_figure_has_one_line_per_mode(rig_params):
    """Fig. 5 has one log-log axes with a line per mode."""
    data = figures.nodal_quality_vs_payload_scale(rig_params, [0.1, 1.0, 100.0], 2, n_modes=5)
    fig = figures.nodal_quality_vs_payload_scale_figure(data)
    (ax,) = fig.get_axes()
    assert gids(ax, "mode ") == [f"mode {k}" for k in range(1, 6)]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"


def test_sweep_y_skips_unreachable_poses(rig_params):
    """sweep_y records an unreachable y (1.5 m) in ``skipped`` and analyses the others."""
    calls = []
    data = figures.sweep_y(rig_params, [0.9, 1.5, 0.3], modes_per_link=2, progress=lambda i, n: calls.append((i, n)))
    np.testing.assert_array_equal(data["y"], [0.9, 0.3])
    assert [y for y, _ in data["skipped"]] == [1.5]
    assert "unreachable" in data["skipped"][0][1]
    assert data["frequencies_hz"].shape == data["nodal_quality"].shape == (2, 6)
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_frequencies_vary_little_with_y(rig_params):
    """From y = 0.9 to 0.3 m at x = -0.3 the first six frequencies change by less than 10 % (Fig. 7)."""
    data = figures.sweep_y(rig_params, np.linspace(0.9, 0.3, 4), modes_per_link=2)
    f = data["frequencies_hz"]
    assert np.all((f.max(axis=0) - f.min(axis=0)) / f.min(axis=0) < 0.10)


def test_y_figures_have_one_line_per_mode(rig_params):
    """Figs. 6 and 7 each have one axes with a line per mode; Fig. 7 also marks Table 3."""
    data = figures.sweep_y(rig_params, [0.9, 0.6, 0.3], modes_per_link=2)
    for make in (figures.nodal_quality_vs_y_figure, figures.frequencies_vs_y_figure):
        (ax,) = make(data).get_axes()
        assert gids(ax, "mode ") == [f"mode {k}" for k in range(1, 7)]
    (ax,) = figures.frequencies_vs_y_figure(data).get_axes()
    assert gids(ax, "table3") == ["table3"]


def test_frequencies_fall_as_modes_per_link_grow(rig_params):
    """With nested clamped-free bases each frequency is non-increasing in N (Rayleigh-Ritz)."""
    data = figures.frequency_convergence(rig_params, [4, 2, 3, 6])
    np.testing.assert_array_equal(data["modes_per_link"], [2, 3, 4, 6])
    f = data["frequencies_hz"]
    assert f.shape == (4, 8)
    # Interlacing guarantees it exactly; 1e-12 relative allows for rounding.
    assert np.all(np.diff(f, axis=0) <= 1e-12 * f[1:])
    assert data["extrapolated_from"] == (3, 6)
    assert np.all(data["extrapolated_hz"] < f[-1])


def test_convergence_figure_and_markdown(rig_params):
    """The convergence figure has two axes with a line per mode, and the page tabulates Table 3."""
    data = figures.frequency_convergence(rig_params, [2, 5, 10], n_modes=6)
    fig = figures.frequency_convergence_figure(data)
    ax_f, ax_e = fig.get_axes()
    assert len(gids(ax_f, "mode ")) == len(gids(ax_e, "mode ")) == 6
    text = figures.convergence_markdown(data, [2, 10], figure_file="convergence.png")
    assert "| N = 2 | N = 10 |" in text
    for f in figures.PAPER_TABLE3_HZ:
        assert f"| {f:.1f} |" in text
    assert "![Frequencies versus modes per link](convergence.png)" in text
    with pytest.raises(ValueError, match="N = \\[20"):
        figures.convergence_markdown(data, [20])


def test_save_writes_a_png(tmp_path, ma2):
    """save() creates missing directories and writes a PNG file."""
    data = figures.nodal_quality_vs_payload_scale_figure(
        figures.nodal_quality_vs_payload_scale(ma2.rig.params, [1.0, 2.0], 2)
    )
    path = figures.save(data, tmp_path / "a" / "b.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
