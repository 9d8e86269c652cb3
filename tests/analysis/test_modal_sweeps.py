"""Tests of drake_flexloop.analysis.modal_sweeps: the data of Figs. 4-7.

Sweeps use N = 2 modes per link to stay fast; the physics claims checked
here (J_alpha falls with payload size, the drawn loop stays closed) do not
depend on N.
"""

import numpy as np
import pytest

from drake_flexloop.analysis.modal_sweeps import first_modes, mode_shape_data, nodal_quality_vs_payload_scale, sweep_y
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig


@pytest.fixture(scope="module")
def ma2(rig_params):
    """Modal analysis at the reference pose with 2 modes per link."""
    return modal_analysis(build_rig(rig_params, modes_per_link=2))


def test_first_modes_pads_with_nan():
    """first_modes keeps the first n entries and pads a shorter array with NaN."""
    np.testing.assert_array_equal(first_modes(np.array([1.0, 2.0, 3.0]), 2), [1.0, 2.0])
    out = first_modes(np.array([1.0]), 3)
    assert out[0] == 1.0 and np.all(np.isnan(out[1:]))


def test_mode_shape_drawing_keeps_the_loop_closed(ma2):
    """Undeformed and mode-displaced drawings end arm 2 on ground joint 6 at (-0.6, 0) to 1e-9 m."""
    data = mode_shape_data(ma2, 6)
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
    data = mode_shape_data(ma2, 4, max_displacement=0.05)
    for shape in data["deformed"]:
        d = max(np.max(np.linalg.norm(p - u, axis=1)) for p, u in zip(shape, data["undeformed"]))
        assert d == pytest.approx(0.05, rel=1e-12)
    assert data["scale"].shape == (4,)


def test_nodal_quality_falls_as_the_payload_grows(rig_params):
    """J_alpha of each of the first six modes falls as eps_P grows from 0.1 to 100 (Fig. 5, Lemma 3)."""
    data = nodal_quality_vs_payload_scale(rig_params, [0.1, 1.0, 10.0, 100.0], 2)
    J = data["nodal_quality"]
    assert J.shape == (4, 6)
    assert np.all(np.diff(J, axis=0) < 0)
    assert np.all(J[-1] < 0.1 * J[0])


def test_sweep_y_skips_unreachable_poses(rig_params):
    """sweep_y records an unreachable y (1.5 m) in ``skipped`` and analyses the others."""
    calls = []
    data = sweep_y(rig_params, [0.9, 1.5, 0.3], modes_per_link=2, progress=lambda i, n: calls.append((i, n)))
    np.testing.assert_array_equal(data["y"], [0.9, 0.3])
    assert [y for y, _ in data["skipped"]] == [1.5]
    assert "unreachable" in data["skipped"][0][1]
    assert data["frequencies_hz"].shape == data["nodal_quality"].shape == (2, 6)
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_frequencies_vary_little_with_y(rig_params):
    """From y = 0.9 to 0.3 m at x = -0.3 the first six frequencies change by less than 10 % (Fig. 7)."""
    data = sweep_y(rig_params, np.linspace(0.9, 0.3, 4), modes_per_link=2)
    f = data["frequencies_hz"]
    assert np.all((f.max(axis=0) - f.min(axis=0)) / f.min(axis=0) < 0.10)
