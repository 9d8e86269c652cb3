"""The tracking study (experiments/tracking.py), its report and figures, and the residual-vibration figure of a run."""

import json

import numpy as np
import pytest

from drake_flexloop.experiments import tracking as tr
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import _residual_vibration, apply_overrides, manoeuvre_end


def test_the_residual_vibration_is_the_rms_tip_deflection_of_links_4_and_5_over_the_last_second():
    """Links 4 and 5 ring at 5 Hz with amplitudes 3 and 4 mm over the last second (whole periods), links 1 and 2
    at 1 m: the RMS of the two gauged links is sqrt((3^2 + 4^2) / 4) mm = 2.5 mm."""
    sc = load_scenario("x_translation_c050")  # the move ends at 2 s, the run at 4 s
    t = np.arange(0.0, 4.0 + 1e-9, 0.005)
    ring = np.sin(2 * np.pi * 5.0 * t)
    tips = np.stack([np.ones_like(t), np.ones_like(t), 3e-3 * ring, 4e-3 * ring], axis=1)
    tips[t < 3.0 - 1e-9, 2:] = 1.0  # before the last second: ignored
    value = _residual_vibration(sc, {"tip_deflection": tips}, t)
    # the window holds 201 samples of whole periods plus one end point (sin = 0 there)
    expected = np.sqrt((9e-6 + 16e-6) / 2 * (200 / 2) / 201)
    assert value == pytest.approx(expected, rel=1e-9)
    assert manoeuvre_end(sc) == 2.0
    short = apply_overrides(sc, duration=2.5)
    assert _residual_vibration(short, {"tip_deflection": tips}, t) is None


def test_ratios_are_taken_against_the_papers_option_of_the_same_group():
    base = dict(scenario="s", plant="truth", modes_per_link=2, sensors="ideal", status="ok")
    metrics = {m: 2.0 for m in tr.METRICS}
    rows = [dict(base, feedforward="paper", reference="rigid", **metrics),
            dict(base, feedforward="flexible", reference="dynamic", **{m: 0.5 for m in tr.METRICS}),
            dict(base, sensors="sampled", feedforward="paper", reference="rigid", **dict(metrics, status="failed")),
            dict(base, sensors="sampled", feedforward="full", reference="rigid", **metrics)]
    out = tr.with_ratios(rows)
    assert out[0]["rms_error_m_ratio"] == 1.0
    assert all(out[1][f"{m}_ratio"] == 0.25 for m in tr.METRICS)
    assert out[3]["rms_error_m_ratio"] is None  # its paper run failed


def test_the_cases_always_hold_the_papers_option():
    cases = tr.tracking_cases(["x_translation_c050"], [("truth", 2)], ["ideal"], [("flexible", "settled")])
    assert [(c.feedforward, c.reference) for c in cases] == [tr.PAPER_OPTION, ("flexible", "settled")]
    assert all(c.keep_path for c in cases)
    with pytest.raises(ValueError, match="options"):
        tr.tracking_cases(options=[("full", "settled")])
    assert tr.option_label("flexible", "settled") == "flexible + settled"
    assert tr.option_label("full", "rigid") == "full"


def test_ideal_sensors_beyond_two_functions_run_an_l_stable_integrator():
    """The scenario's fixed-step RK3 is unstable for the 13 kHz mode at N = 10; the study runs radau3."""
    sc = tr.case_scenario(tr.TrackingCase("x_translation_c050", "truth", 10, "ideal", "paper", "rigid"))
    assert (sc.integrator.scheme, sc.integrator.use_error_control) == ("radau3", True)
    sc = tr.case_scenario(tr.TrackingCase("x_translation_c050", "truth", 2, "ideal", "paper", "rigid"))
    assert sc.integrator.scheme == "runge_kutta3"


def test_a_short_study_writes_its_set(tmp_path):
    """Two 0.3 s runs in one worker: rows with ratios, the paths kept, the report and figures written."""
    from drake_flexloop.plots.tracking_figures import write_report

    cases = tr.tracking_cases(["x_translation_c050"], [("truth", 2)], ["ideal"], [("flexible", "dynamic")])
    rows = tr.run_cases(cases, duration=0.3)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    paper, flexible = rows
    assert flexible["rms_error_m_ratio"] == pytest.approx(flexible["rms_error_m"] / paper["rms_error_m"], rel=1e-12)
    assert flexible["rms_error_m"] < paper["rms_error_m"]
    assert len(flexible["path"]["t"]) == len(flexible["path"]["rho"])
    names = write_report(rows, path_of=tmp_path, command="test")
    assert set(names) == {"tracking.md", "rows.json", "tracking_ratios.png", "tracking_paths_x_translation_c050.png"}
    assert all((tmp_path / n).stat().st_size > 0 for n in names)
    assert "| flexible |" in (tmp_path / "tracking.md").read_text()
    assert len(json.loads((tmp_path / "rows.json").read_text())["rows"]) == 2


def test_a_rigid_rig_has_no_residual_vibration():
    sc = apply_overrides(load_scenario("x_translation_c050"), modes_per_link=0)
    t = np.arange(0.0, 4.0 + 1e-9, 0.005)
    assert _residual_vibration(sc, {"tip_deflection": np.zeros((t.size, 4))}, t) is None


def test_simulate_draws_the_figures_of_a_sampled_run_with_a_complete_reference(tmp_path):
    """Figs. 8-12 of a sampled run take its feedforward from the complete reference (the paper's formula with
    rho_mud = rho_d does not apply): the set is written, exit 0."""
    from drake_flexloop.cli import main

    out = tmp_path / "run"
    assert main(["simulate", "x_translation_c050", "--feedforward", "flexible", "--duration", "0.1", "--out",
                 str(out)]) == 0
    assert any(p.suffix == ".png" for p in out.iterdir())
