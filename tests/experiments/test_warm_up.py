"""The kernels' warm-up runs before the timed simulation and leaves the run as it would be without it."""

import numpy as np
import pytest

import drake_flexloop.experiments.simulation as simulation
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario


@pytest.mark.parametrize("plant", ["design", "truth"])
def test_warm_up_does_not_change_the_run(monkeypatch, plant):
    """Warmed and unwarmed builds give the same logs bit for bit (sampled sensors, noise on: the seed's
    noise stream, the sensors' and the plant's discrete state all come from the run's own context)."""
    sc = apply_overrides(load_scenario("x_translation_c050"), plant=plant, sensors="sampled", duration=0.2)
    warmed = build_scenario(sc)
    assert warmed.compile_time_s > 0.0
    a = run_scenario(sc, built=warmed)
    monkeypatch.setattr(simulation, "warm_up", lambda built: None)
    cold = build_scenario(sc)
    assert cold.compile_time_s < warmed.compile_time_s
    b = run_scenario(sc, built=cold)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert a.summary["compile_time_s"] == warmed.compile_time_s
    assert a.summary["wall_time_s"] > 0.0
