"""Tests of ``drake-flexloop simulate``, run in-process on short runs (0.2-0.5 s of the paper's scenarios)."""

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from drake_flexloop.cli import SIMULATE_FIGURES, main

REPO_ROOT = Path(__file__).resolve().parents[2]

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SUMMARY_KEYS = (
    "rms_error_m", "max_error_m", "rms_error_phi_rad", "max_error_phi_rad", "max_tip_deflection_m",
    "closure_error_max_m", "wall_time_s", "sim_time_s", "realtime_factor",
)
C050_TEXT = (REPO_ROOT / "diagrams" / "x_translation_c050.yaml").read_text()


def simulate(capsys, *args):
    """Run ``simulate`` with ``args``; return (exit status, stdout, stderr); a usage error's SystemExit is its status."""
    try:
        status = main(["simulate", *args])
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def scenario_file(tmp_path, old, new, name="variant.yaml"):
    """x_translation_c050.yaml with the text ``old`` replaced by ``new``, written to ``tmp_path``."""
    assert old in C050_TEXT, old
    path = tmp_path / name
    # the shipped file's relative model path is relative to diagrams/: make it absolute
    text = C050_TEXT.replace("model: ../models/", f"model: {REPO_ROOT / 'models'}/")
    path.write_text(text.replace(old, new))
    return path


def assert_one_line_error(err, *needles):
    """stderr is one ``drake-flexloop simulate: error:`` line without a traceback, naming each needle."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("drake-flexloop simulate: error:"), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], (needle, err)


@pytest.fixture(scope="module")
def json_run(tmp_path_factory):
    """``simulate x_translation_c050 --json --no-figures --duration 0.5``: (status, report, stderr, out dir)."""
    out = tmp_path_factory.mktemp("c050")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        status = main(["simulate", "x_translation_c050", "--json", "--no-figures", "--duration", "0.5",
                       "--out", str(out)])
    return status, json.loads(stdout.getvalue()), stderr.getvalue(), out


def test_json_is_one_object_with_finite_summary(json_run):
    """--json prints one JSON object whose summary values are finite, with the samples up to --duration."""
    status, report, _, _ = json_run
    assert status == 0
    for key in SUMMARY_KEYS:
        assert math.isfinite(report[key]), (key, report[key])
    assert report["sim_time_s"] == 0.5
    assert report["scenario"] == "x_translation_c050"
    assert report["samples"]["t"] == [0.5]  # the file's sample_times beyond 0.5 s are dropped
    assert np.all(np.isfinite(report["samples"]["rho"]))
    assert report["closure_error_max_m"] < 1e-9  # the design plant closes the loop exactly
    assert report["model"] == "models/rig.yaml"  # the experiment files' rig


def test_model_flag_replaces_the_rig(capsys, tmp_path):
    """--model testbed.yaml (a shipped file by name) runs the paper's rig and the summary says so.

    The paper's rig has no 200 Hz amplifier filter, so the estimator reads
    the strains at once: its first 0.05 s differs from the file's run.
    """
    runs = {}
    for extra in ((), ("--model", "testbed.yaml")):
        status, out, _ = simulate(capsys, "x_translation_c050", "--json", "--no-figures", "--duration", "0.05",
                                  "--out", str(tmp_path / str(len(extra))), *extra)
        assert status == 0
        runs[extra[-1] if extra else "file"] = json.loads(out)
    assert runs["testbed.yaml"]["model"] == "models/testbed.yaml" and runs["file"]["model"] == "models/rig.yaml"
    assert runs["testbed.yaml"]["max_tip_deflection_m"] != runs["file"]["max_tip_deflection_m"]


def test_progress_goes_to_stderr(capsys, tmp_path):
    """A run of more than a second of wall time prints progress lines on stderr (scenario, percentage, time left)."""
    status, out, err = simulate(capsys, "x_translation_c050", "--json", "--no-figures", "--duration", "2",
                                "--out", str(tmp_path))
    assert status == 0 and json.loads(out)["sim_time_s"] == 2.0
    progress = [line for line in err.splitlines() if line.startswith("x_translation_c050: t = ")]
    assert progress and "%" in progress[-1] and "left" in progress[-1], err
    assert "\r" not in err  # not a terminal: one line per update


def test_logs_and_summary_are_written(json_run):
    """The NPZ holds t, every logged signal and the summary; summary.json equals the printed report."""
    _, report, _, out = json_run
    npz_path, summary_path = out / "x_translation_c050.npz", out / "summary.json"
    assert [Path(p).resolve() for p in report["outputs"]] == [npz_path.resolve(), summary_path.resolve()]
    assert json.loads(summary_path.read_text()) == report
    with np.load(npz_path) as data:
        t = data["t"]
        assert t[0] == 0.0 and abs(t[-1] - 0.5) < 1e-12
        for name in ("rho", "rho_d", "theta", "theta_meas", "q_e", "closure_error", "tau", "tau_hat",
                     "rho_mu", "rho_est", "tip_deflection"):
            assert data[name].shape[0] == len(t), name
        assert data["tip_deflection"].shape == (len(t), 4)
        summary = json.loads(data["summary"].item())
        scenario = json.loads(data["scenario"].item())
        err = data["rho"][:, :2] - data["rho_d"][:, :2]
    assert summary["rms_error_m"] == report["rms_error_m"]
    assert scenario["controller"]["C1"] == 0.5 and scenario["duration"] == 0.5
    # The logs reproduce the summary: rms of the Euclidean x-y error against rho_d.
    assert np.sqrt(np.mean(np.sum(err**2, axis=1))) == pytest.approx(report["rms_error_m"], rel=1e-12)


def test_flags_override_the_scenario(capsys, tmp_path):
    """--sensors ideal, --feedforward full and --modes-per-link 1 reach the run's summary."""
    status, out, _ = simulate(capsys, "x_translation_c050", "--json", "--no-figures", "--duration", "0.2",
                              "--sensors", "ideal", "--feedforward", "full", "--modes-per-link", "1",
                              "--out", str(tmp_path))
    assert status == 0
    report = json.loads(out)
    assert (report["sensors"], report["feedforward"], report["modes_per_link"]) == ("ideal", "full", 1)
    assert report["sim_time_s"] == 0.2
    assert "samples" not in report  # the file's first sample time, 0.5 s, is after the end


def test_C1_and_mu_flags_override_the_controller(capsys, tmp_path):
    """--C1 0.25 --mu 0.5 set the load share and the mu-tip parameter of the run."""
    status, out, _ = simulate(capsys, "x_translation_c050", "--json", "--no-figures", "--duration", "0.1",
                              "--C1", "0.25", "--mu", "0.5", "--out", str(tmp_path))
    assert status == 0
    report = json.loads(out)
    assert (report["C1"], report["mu"]) == (0.25, 0.5)


def test_C1_flag_out_of_range_exits_2_naming_the_flag(capsys, tmp_path):
    """--C1 1.5 is outside (0, 1): exit 2 naming --C1, its value and the range, nothing written."""
    status, out, err = simulate(capsys, "x_translation_c050", "--C1", "1.5", "--out", str(tmp_path / "o"))
    assert status == 2 and out == ""
    assert_one_line_error(err, "--C1", "1.5", "(0, 1)")
    assert not (tmp_path / "o").exists()


def test_no_noise_keeps_the_sampled_sensors(capsys, tmp_path):
    """--no-noise turns the noise off and leaves the sampled sensors of the file."""
    status, out, _ = simulate(capsys, "x_translation_c050", "--json", "--no-figures", "--duration", "0.2",
                              "--no-noise", "--out", str(tmp_path))
    assert status == 0
    report = json.loads(out)
    assert report["noise"] is False and report["sensors"] == "sampled"


def test_figures_are_written_by_default(capsys, tmp_path):
    """Without --no-figures a line run writes fig8_tracking.png and fig9_joint_angles.png, and says so."""
    status, out, _ = simulate(capsys, "x_translation_c050", "--duration", "0.3", "--sensors", "ideal",
                              "--out", str(tmp_path))
    assert status == 0
    for name in SIMULATE_FIGURES["line"].values():
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC, name
        assert name in out
    assert "payload error" in out and "summary.json" in out


def test_torque_pulse_writes_its_figure_and_no_tracking_errors(capsys, tmp_path):
    """An open-loop torque pulse writes torque_pulse_response.png; its summary has no tracking errors."""
    path = tmp_path / "pulse.yaml"
    path.write_text("name: pulse\nmanoeuvre: torque_pulse\n"
                    "torque_pulse: {joint: 1, torque: 0.5, t_on: 0.0, t_off: 0.05}\nduration: 0.1\n")
    status, out, _ = simulate(capsys, str(path), "--json", "--out", str(tmp_path / "o"))
    assert status == 0
    report = json.loads(out)
    assert "rms_error_m" not in report and report["feedforward"] is None
    assert report["max_tip_deflection_m"] > 0
    (name,) = SIMULATE_FIGURES["torque_pulse"].values()
    assert (tmp_path / "o" / name).read_bytes()[:8] == PNG_MAGIC


def test_default_out_is_build_slash_name(capsys, tmp_path, monkeypatch):
    """Without --out the files go to build/<scenario name> under the working directory."""
    monkeypatch.chdir(tmp_path)
    status, _, _ = simulate(capsys, "x_translation_c050", "--no-figures", "--duration", "0.1")
    assert status == 0
    assert (tmp_path / "build" / "x_translation_c050" / "x_translation_c050.npz").is_file()
    assert (tmp_path / "build" / "x_translation_c050" / "summary.json").is_file()


def test_scenario_path_runs(capsys, tmp_path):
    """SCENARIO may be a YAML path; its name field names the outputs."""
    path = scenario_file(tmp_path, "name: x_translation_c050", "name: my_variant")
    status, out, _ = simulate(capsys, str(path), "--json", "--no-figures", "--duration", "0.1",
                              "--out", str(tmp_path / "o"))
    assert status == 0
    assert json.loads(out)["scenario"] == "my_variant"
    assert (tmp_path / "o" / "my_variant.npz").is_file()


def test_missing_scenario_exits_2(capsys, tmp_path):
    """A scenario that is neither a file nor a name in diagrams/ gives exit 2 and one line naming it."""
    status, out, err = simulate(capsys, str(tmp_path / "nope.yaml"))
    assert status == 2 and out == ""
    assert_one_line_error(err, "nope.yaml", "does not exist")


def test_malformed_yaml_exits_2(capsys, tmp_path):
    """A scenario file that is not YAML gives exit 2 and one line saying so."""
    path = tmp_path / "bad.yaml"
    path.write_text("name: [unclosed\n  controller: {C1: 0.5\n")
    status, _, err = simulate(capsys, str(path))
    assert status == 2
    assert_one_line_error(err, "bad.yaml", "malformed YAML")


def test_zeta_below_one_exits_2_naming_the_field(capsys, tmp_path):
    """The paper's zeta = 0.4 has no real gains of eq. (56): exit 2 naming controller.zeta."""
    path = scenario_file(tmp_path, "zeta: 1.0", "zeta: 0.4")
    status, _, err = simulate(capsys, str(path))
    assert status == 2
    assert_one_line_error(err, "controller.zeta", "0.4")


def test_C1_out_of_range_exits_2_naming_the_field(capsys, tmp_path):
    """C1 = 1.2 is outside (0, 1): exit 2 naming controller.C1."""
    path = scenario_file(tmp_path, "C1: 0.5", "C1: 1.2")
    status, _, err = simulate(capsys, str(path))
    assert status == 2
    assert_one_line_error(err, "controller.C1")


def test_unreachable_line_exits_2(capsys, tmp_path):
    """A line ending 1.5 m out, beyond both arms' reach, gives exit 2 naming the line's end."""
    path = scenario_file(tmp_path, "end: [0.0, 0.8, 0.0]", "end: [1.5, 0.8, 0.0]")
    status, _, err = simulate(capsys, str(path), "--no-figures", "--out", str(tmp_path / "o"))
    assert status == 2
    assert_one_line_error(err, "end")
    assert not (tmp_path / "o").exists()


def test_unknown_basis_exits_2(capsys, tmp_path):
    """--basis with an unregistered name gives exit 2 and one line naming it."""
    status, _, err = simulate(capsys, "x_translation_c050", "--basis", "no_such_basis", "--out", str(tmp_path))
    assert status == 2
    assert_one_line_error(err, "no_such_basis")


def test_failed_simulation_exits_1_on_one_line(capsys, tmp_path, monkeypatch):
    """An integrator error (as a diverging run ends) gives exit 1 and one line, nothing on stdout."""
    import drake_flexloop.experiments.simulation

    def diverge(*args, **kwargs):
        raise RuntimeError("Error control wants to select step smaller than minimum allowed")

    monkeypatch.setattr(drake_flexloop.experiments.simulation, "run_scenario", diverge)
    status, out, err = simulate(capsys, "x_translation_c050", "--json", "--out", str(tmp_path / "o"))
    assert status == 1 and out == ""
    assert_one_line_error(err, "simulation failed", "RuntimeError", "minimum allowed")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--sensors", "perfect"], "--sensors"),
        (["--plant", "real"], "--plant"),
        (["--feedforward", "none"], "--feedforward"),
        (["--duration", "-1"], "--duration"),
        (["--modes-per-link", "two"], "--modes-per-link"),
    ],
)
def test_bad_flag_values_are_one_line_usage_errors(capsys, args, needle):
    """An unknown flag value is a usage error: SystemExit(2) and one stderr line naming the flag."""
    with pytest.raises(SystemExit) as info:
        main(["simulate", "x_translation_c050", *args])
    assert info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert_one_line_error(err, needle)


def test_exact_estimator_keeps_the_clamped_free_loop_bounded_where_the_gauge_fit_diverges(capsys, tmp_path):
    """--estimator exact vs gauges on the truth plant with 2 clamped-free modes at mu = 0.8 (docs/design.md).

    The gauge fit v = q1 x^2 + q2 x^3 misreads the second clamped-free mode's tip, and that measurement
    spillover grows modes 5-6 until the divergence guard stops the run (exit 1, no set written); the exact
    mu-tip of eqs. (7) and (9) from the plant's coordinates has no spillover and the run stays bounded
    (exit 0), its summary naming the estimator.
    """
    common = ["x_translation_c050", "--sensors", "ideal", "--basis", "clamped_free", "--plant", "truth",
              "--duration", "1.5", "--no-figures", "--json"]
    status, out, err = simulate(capsys, *common, "--estimator", "exact", "--out", str(tmp_path / "exact"))
    assert status == 0, err
    summary = json.loads(out)
    assert (summary["estimator"], summary["sensors"], summary["status"]) == ("exact", "ideal", "ok")
    assert summary["max_tip_deflection_m"] < 0.05 and summary["max_error_m"] < 0.1
    assert json.loads((tmp_path / "exact" / "summary.json").read_text())["estimator"] == "exact"
    status, out, err = simulate(capsys, *common, "--estimator", "gauges", "--out", str(tmp_path / "gauges"))
    assert (status, out) == (1, "")
    (line,) = [x for x in err.strip().splitlines() if " t = " not in x or "error" in x]
    assert line.startswith("drake-flexloop simulate: error:") and "diverged" in line, err
    assert not (tmp_path / "gauges").exists()
