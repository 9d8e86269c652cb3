"""Iterative learning of the flexible feedforward's path (experiments/learning.py)."""

import numpy as np
import pytest

from drake_flexloop.experiments.learning import START_TAPER_S, PathCorrection, learn, update
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides


def test_an_update_removes_a_constant_error_and_starts_at_rest():
    """A payload 2 mm to the right of and 1 mrad off its path all along: one step of gain 1 moves the path 2 mm
    left and -1 mrad (the low-pass passes a constant exactly), from zero at t = 0 with zero rates."""
    t = np.arange(0.0, 2.0 + 1e-9, 0.005)
    error = np.tile([2e-3, 0.0, 1e-3], (t.size, 1))
    corr = update(None, t, error, gain=1.0, cutoff_hz=3.0)
    delta, rate, acc = corr(t)
    late = t > START_TAPER_S
    assert np.allclose(delta[late], -error[late], atol=1e-12)
    assert np.all(delta[0] == 0.0) and np.all(rate[0] == 0.0) and np.all(acc[0] == 0.0)  # the plant starts at rest
    assert np.all(np.abs(acc) < 1e-12 + 60 / (10 * START_TAPER_S**2) * 2e-3)  # the taper's own, bounded
    half = update(corr, t, -0.5 * error, gain=1.0, cutoff_hz=3.0)  # overshoot: half of it back
    assert np.allclose(half(t)[0][late], -0.5 * error[late], atol=1e-12)
    after = corr(np.array([2.5]))
    assert np.allclose(after[0], delta[-1]) and np.all(after[1] == 0.0) and np.all(after[2] == 0.0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        update(None, t, error, gain=1.0, cutoff_hz=150.0)


def test_learning_refuses_what_it_cannot_learn():
    sc = load_scenario("x_translation_c050")
    with pytest.raises(ValueError, match="flexible"):
        learn(sc)
    flex = apply_overrides(sc, feedforward="flexible")
    with pytest.raises(ValueError, match="gain"):
        learn(flex, gain=2.0)
    with pytest.raises(ValueError, match="iterations"):
        learn(flex, iterations=0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        learn(flex, cutoff_hz=100.0)  # the 5 ms log's Nyquist
    with pytest.raises(ValueError, match="duration"):
        learn(apply_overrides(flex, duration=1.0))  # the line takes 2 s


def test_one_iteration_halves_the_truth_plants_error():
    """L1 on the truth plant, ideal sensors, to 2.6 s: the first learned path at least halves the x-y RMS error.

    The flexible feedforward makes the truth payload follow the inverted path to within a few per cent, so a
    step of gain 1 leaves the error's share above the 3 Hz learning filter and those few per cent; the error is
    mostly the slow loop's low-frequency lag."""
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", sensors="ideal", feedforward="flexible",
                         duration=2.6)
    res = learn(sc, iterations=1)
    first, second = res.rows
    assert second["rms_error_m"] < 0.5 * first["rms_error_m"]
    assert isinstance(res.correction, PathCorrection) and second["largest_correction_m"] > 0.0


def test_learn_writes_its_set_with_the_settings(tmp_path):
    """drake-flexloop learn on the design plant (which the flexible feedforward inverts: nothing to learn):
    the set, the settings in the json, each run's seed, exit 0."""
    import json

    from drake_flexloop.cli import main

    out = tmp_path / "learn"
    assert main(["learn", "x_translation_c050", "--plant", "design", "--sensors", "ideal", "--reference", "dynamic",
                 "--iterations", "1", "--duration", "2.0", "--out", str(out)]) == 0
    doc = json.loads((out / "learning.json").read_text())
    assert doc["settings"]["plant"] == "design" and doc["settings"]["feedforward"] == "flexible"
    assert [r["seed"] for r in doc["rows"]] == [1, 2]
    assert doc["rows"][0]["rms_error_m"] < 1e-6 and doc["provenance"]["scenario_file"]
    assert {p.name for p in out.iterdir()} == {"learning.md", "learning.json", "learning.png"}
