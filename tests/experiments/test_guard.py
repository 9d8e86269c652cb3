"""Tests of the divergence guard, the per-step summary maxima, progress and the run refusals (experiments/guard.py)."""

import dataclasses
import io

import numpy as np
import pytest

from drake_flexloop.experiments.guard import GuardConfig, Progress, SimulationDiverged
from drake_flexloop.experiments.scenario import load_scenario, load_scenario_from_string
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, check_cost, run_scenario


@pytest.fixture(scope="module")
def l1():
    """The paper's x-translation with ideal sensors (deterministic)."""
    return apply_overrides(load_scenario("x_translation_c050"), sensors="ideal")


def test_gauge_spillover_run_is_stopped_by_the_guard(l1):
    """Clamped-free modes with the gauge fit at mu = 0.8 diverge (docs/design.md): the guard stops the run before the end, naming time, quantity and bound."""
    sc = apply_overrides(l1, basis="clamped_free", plant="truth")
    with pytest.raises(SimulationDiverged) as info:
        run_scenario(sc)
    err = info.value
    assert 0.0 < err.time_s < sc.duration
    assert err.value > err.bound
    assert "tip deflection" in err.quantity
    assert f"t = {err.time_s:.4f} s" in str(err) and "guard.max_tip_deflection_fraction" in str(err)


def test_same_run_with_the_guard_off_goes_past_the_trip_time(l1):
    """With guard.enabled false the same run is not stopped at the trip time: the guard, not the plant, stopped it."""
    sc = apply_overrides(l1, basis="clamped_free", plant="truth")
    with pytest.raises(SimulationDiverged) as info:
        run_scenario(sc)
    t_trip = info.value.time_s
    off = dataclasses.replace(apply_overrides(sc, duration=min(sc.duration, t_trip + 0.05)),
                              guard=GuardConfig(enabled=False))
    try:
        r = run_scenario(off)
    except Exception as exc:  # the integrator may give up on the exploding state: also past t_trip
        assert "failed" in str(exc)
    else:
        assert r.t[-1] > t_trip
        # the tip deflection at the end is beyond the bound the guard used (the run really diverged)
        assert np.abs(r["tip_deflection"][-1]).max() > 0.25 * 0.327


def test_correct_run_is_not_stopped_and_says_ok(l1):
    """The paper's line on the design plant runs to the end with status ok and the seed recorded."""
    r = run_scenario(apply_overrides(l1, duration=0.5))
    assert r.summary["status"] == "ok" and r.summary["seed"] == l1.seed
    assert r.summary["max_tip_deflection_m"] < 0.25 * 0.327


def test_summary_maxima_do_not_depend_on_the_log_period(l1):
    """Max tip deflection and closure error come from the run's 1 ms checks, so a 10 ms log gives the same maxima as a 1 ms log."""
    base = apply_overrides(l1, duration=0.6)
    fine = run_scenario(dataclasses.replace(base, log_period=0.001)).summary
    coarse = run_scenario(dataclasses.replace(base, log_period=0.01)).summary
    # the logs' publish events shift the step times by round-off only (both are multiples of the 1 ms step)
    assert coarse["max_tip_deflection_m"] == pytest.approx(fine["max_tip_deflection_m"], rel=1e-12)
    assert coarse["closure_error_max_m"] == pytest.approx(fine["closure_error_max_m"], rel=1e-6, abs=1e-15)


def test_energy_never_exceeds_initial_plus_work(l1):
    """On the truth plant E(t) <= E(0) + int max(tau^T thetadot, 0) dt (no source of energy but the torques), so the guard's bound holds with room."""
    sc = apply_overrides(l1, plant="truth", duration=1.0)
    # factor 1 (plus the 1 J slack): a plant that made energy would trip SimulationDiverged here
    tight = dataclasses.replace(sc, guard=dataclasses.replace(sc.guard, energy_factor=1.0))
    r = run_scenario(tight)
    assert r.summary["status"] == "ok" and r.summary["max_energy_j"] > 0.1  # the line does move the rig


def test_progress_without_a_terminal_writes_lines_not_carriage_returns(l1):
    """To a file, progress is whole lines with the time left, never a carriage return."""
    stream = io.StringIO()
    run_scenario(apply_overrides(l1, duration=0.2), progress=Progress(0.2, "l1", stream, every_s=0.0))
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.strip().splitlines()
    assert len(lines) > 2 and all("left" in line for line in lines)
    assert "100.0 %" in lines[-1]


def test_absurd_runs_are_refused_before_they_start(l1):
    """A 1e9 s run at 1 ms steps is refused, naming duration and integrator.max_step_size."""
    with pytest.raises(ValueError, match=r"duration = 1e\+09 s with integrator.max_step_size = 0.001 s"):
        build_scenario(apply_overrides(l1, duration=1e9))
    assert check_cost(l1) == pytest.approx(l1.duration / l1.integrator.max_step_size)


@pytest.mark.parametrize("name", ["../../escape", "", ".hidden", "a/b", "x" * 101])
def test_scenario_names_that_are_not_file_names_are_refused(name):
    """The name becomes a file name, so path separators, a leading dot and the empty string are refused, naming the field."""
    with pytest.raises(ValueError, match=r"name = .* is not a valid scenario name"):
        load_scenario_from_string(f"name: {name!r}\n")


def test_log_period_that_would_hide_the_signal_is_refused():
    """log_period above 10 ms is refused, naming the field and its valid range."""
    with pytest.raises(ValueError, match=r"log_period = 0\.5 is out of range; valid: \(0, 0\.01\]"):
        load_scenario_from_string("name: x\nlog_period: 0.5\n")


@pytest.mark.parametrize("override", [dict(mu=0.5), dict(C1=0.3), dict(feedforward="full"), dict(sensors="ideal")])
def test_controller_overrides_on_the_torque_pulse_are_refused(override):
    """The open-loop torque pulse has no controller and no sensors: such overrides are refused, not recorded and ignored."""
    (key,) = override
    with pytest.raises(ValueError, match=rf"{key} = .*not used by the open-loop torque pulse"):
        apply_overrides(load_scenario("s1_torque_pulse"), **override)
