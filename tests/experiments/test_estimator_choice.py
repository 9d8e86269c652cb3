"""The estimator as a scenario choice (issue 12 item 5): ``estimator: gauges | exact``.

``gauges`` (the default) is the rig's strain-gauge fit (:class:`MuTipEstimator`
behind the ideal or sampled sensors); ``exact`` is the mu-tip of eqs. (7) and
(9) from the plant's coordinates (:class:`MuTipExact`), with ideal sensors only.
"""

import dataclasses

import numpy as np
import pytest

from drake_flexloop.experiments.scenario import Scenario, load_scenario, load_scenario_from_string
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario


def _short(sc, duration=0.2, **kw):
    return apply_overrides(sc, duration=duration, **kw)


def test_default_is_the_gauge_fit():
    """A scenario without the field, and every shipped closed-loop file, use the gauge fit."""
    assert Scenario(name="x").estimator == "gauges"
    assert load_scenario_from_string("name: x\n").estimator == "gauges"
    for name in ("x_translation_c050", "x_translation_c025", "x_translation_c075", "circle"):
        assert load_scenario(name).estimator == "gauges", name


def test_unknown_estimator_is_refused_naming_the_field():
    with pytest.raises(ValueError, match=r"estimator.*kalman"):
        load_scenario_from_string("name: x\nsensors: ideal\nestimator: kalman\n")


def test_exact_estimator_with_sampled_sensors_is_refused_naming_both_fields():
    """The exact mu-tip reads the plant's coordinates: with sampled sensors it is refused, in the file or as overrides."""
    with pytest.raises(ValueError, match=r"estimator = 'exact' with sensors = 'sampled'.*valid: sensors = 'ideal'"):
        load_scenario_from_string("name: x\nsensors: sampled\nestimator: exact\n")
    c050 = load_scenario("x_translation_c050")  # sensors: sampled
    with pytest.raises(ValueError, match=r"estimator = 'exact' with sensors = 'sampled'"):
        apply_overrides(c050, estimator="exact")
    with pytest.raises(ValueError, match=r"estimator = 'exact' with sensors = 'sampled'"):
        apply_overrides(c050, estimator="exact", sensors="sampled")
    sc = apply_overrides(c050, estimator="exact", sensors="ideal")
    assert (sc.estimator, sc.sensors) == ("exact", "ideal")


def test_estimator_override_on_the_torque_pulse_is_refused():
    with pytest.raises(ValueError, match=r"estimator = 'exact'.*not used by the open-loop torque pulse"):
        apply_overrides(load_scenario("s1_torque_pulse"), estimator="exact")


def test_build_scenario_wires_the_chosen_estimator():
    """gauges: MuTipEstimator behind the sensors; exact: MuTipExact reading the plant, no sensors."""
    base = load_scenario("x_translation_c050")
    gauges = build_scenario(apply_overrides(base, sensors="ideal"))
    exact = build_scenario(apply_overrides(base, sensors="ideal", estimator="exact"))
    assert type(gauges.estimator).__name__.startswith("MuTipEstimator") and gauges.sensors is not None
    assert type(exact.estimator).__name__.startswith("MuTipExact") and exact.sensors is None


def test_exact_estimator_reads_the_true_payload_pose():
    """With the exact estimator the controller's rho is the plant's rho (eq. 9 through arm 2 from the
    true coordinates; they differ only by the loop-closure error), and the gauge fit's is not (its
    x^2, x^3 fit misreads clamped-free modes); every summary names the estimator."""
    base = apply_overrides(load_scenario("x_translation_c050"), sensors="ideal", plant="truth",
                           basis="clamped_free")
    runs = {e: run_scenario(_short(base, estimator=e, duration=0.3)) for e in ("gauges", "exact")}
    for e, r in runs.items():
        assert r.summary["estimator"] == e
    ex = runs["exact"]
    closure = ex.summary["closure_error_max_m"]
    err_exact = np.abs(ex["rho_est"] - ex["rho"])[:, :2].max()
    err_gauges = np.abs(runs["gauges"]["rho_est"] - runs["gauges"]["rho"])[:, :2].max()
    assert err_exact <= 2 * closure + 1e-12, (err_exact, closure)
    assert err_gauges > 10 * err_exact
    np.testing.assert_array_equal(ex["theta_meas"], ex["theta"])  # no sensors: the plant's own angles


def test_gauges_choice_is_the_default_run():
    """estimator = 'gauges' given explicitly is the default run, bit for bit."""
    sc = _short(load_scenario("x_translation_c050"))
    a = run_scenario(sc)
    b = run_scenario(dataclasses.replace(sc, estimator="gauges"))
    for name in ("rho", "tau", "q_e", "rho_mu"):
        np.testing.assert_array_equal(a[name], b[name])
    assert a.summary["estimator"] == "gauges"


def test_torque_pulse_summary_has_no_estimator():
    r = run_scenario(_short(load_scenario("s1_torque_pulse"), duration=0.05))
    assert r.summary["estimator"] is None
