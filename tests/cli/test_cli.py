"""Tests of drake_flexloop.cli: the ``modes`` and ``convergence`` commands, run in-process."""

import contextlib
import io
import json

import numpy as np
import pytest

from drake_flexloop.cli import MODES_FIGURES, main
from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run_json(capsys, *args):
    """Run ``modes --json`` with extra arguments; return (exit status, parsed stdout, stderr)."""
    status = main(["modes", "--json", *args])
    out, err = capsys.readouterr()
    return status, json.loads(out), err


@pytest.fixture(scope="module")
def report_n10():
    """The JSON report of ``modes --modes-per-link 10 --json`` (the paper's Table 3 run)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["modes", "--modes-per-link", "10", "--json"])
    assert status == 0
    return json.loads(buf.getvalue())


def test_json_is_the_only_stdout_and_has_the_keys(capsys):
    """--json prints exactly one JSON object on stdout, with every documented key."""
    status, report, _ = run_json(capsys, "--modes-per-link", "2")
    assert status == 0
    for key in ("frequencies_hz", "nodal_quality", "lemma2_residual", "modes_per_link", "rho", "basis",
                "paper_table3_hz", "relative_error_vs_table3"):
        assert key in report, key
    assert report["paper_table3_hz"] == list(PAPER_TABLE3_HZ)
    assert report["basis"] == "clamped_free"


def test_json_frequencies_positive_ascending_and_4N_of_them(report_n10):
    """At N = 10 there are 4N = 40 frequencies, positive and ascending, and one J_alpha per mode."""
    f = np.array(report_n10["frequencies_hz"])
    assert report_n10["modes_per_link"] == 10
    assert len(f) == len(report_n10["nodal_quality"]) == 40
    assert np.all(f > 0)
    assert np.all(np.diff(f) > 0)


def test_json_defaults_are_the_model_files(capsys):
    """Without options the pose is the reference pose and N is analysis_modes_per_link (10)."""
    status, report, _ = run_json(capsys)
    assert status == 0
    assert report["rho"] == [-0.3, 0.8, 0.0]
    assert report["modes_per_link"] == 10


def test_first_six_within_3_percent_of_table3(report_n10):
    """At 10 modes per link the first six frequencies lie within 3 % of Table 3 (docs/model.md section 8)."""
    rel = np.array(report_n10["relative_error_vs_table3"])
    f = np.array(report_n10["frequencies_hz"][:6])
    np.testing.assert_allclose(rel, (f - PAPER_TABLE3_HZ) / np.array(PAPER_TABLE3_HZ), rtol=1e-12)
    assert rel.shape == (6,)
    assert np.all(np.abs(rel) < 0.03), rel


def test_nodal_quality_pattern_of_the_paper(report_n10):
    """J_alpha < 0.06 for modes 2, 5, 6 and larger for modes 1, 3, 4 (Section 6 of the paper)."""
    J = np.array(report_n10["nodal_quality"][:6])
    assert np.all(J[[1, 4, 5]] < 0.06), J
    assert np.all(J[[0, 2, 3]] > 0.06), J
    assert 0.0 <= report_n10["lemma2_residual"] < 0.1


def test_unreachable_rho_exits_2_naming_rho(capsys):
    """A payload pose out of reach gives exit status 2 and one stderr line naming rho."""
    status = main(["modes", "--json", "--modes-per-link", "2", "--rho", "-0.3", "2.0", "0"])
    out, err = capsys.readouterr()
    assert status == 2
    assert out == ""
    assert "rho" in err and "unreachable" in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_singular_rho_exits_2(capsys, rig_params):
    """A pose that stretches arm 1 straight (J_1theta singular) gives exit status 2 and one line."""
    from drake_flexloop.model.rig import build_rig

    rig = build_rig(rig_params, modes_per_link=1)
    # phi = 0 puts joint 3 at (x + x_P, y): with x = -x_P it sits straight
    # above joint 1, 1e-10 m inside arm 1's reach L1 + L2.
    x = -float(rig.payload_com)
    y = float(rig.body_length[0] + rig.body_length[1]) - 1e-10
    status = main(["modes", "--json", "--modes-per-link", "1", "--rho", repr(x), repr(y), "0"])
    out, err = capsys.readouterr()
    assert status == 2
    assert out == ""
    assert "--rho" in err and "straight or folded" in err
    assert len(err.strip().splitlines()) == 1


def test_malformed_model_exits_2_naming_the_field(capsys, tmp_path):
    """A model file with a negative EI gives exit status 2 and a message naming the field."""
    text = DEFAULT_RIG_PATH.read_text(encoding="utf-8").replace("EI: 39.3", "EI: -39.3", 1)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text, encoding="utf-8")
    status = main(["modes", "--json", "--model", str(bad)])
    _, err = capsys.readouterr()
    assert status == 2
    assert "bodies.B1.link.EI" in err
    assert len(err.strip().splitlines()) == 1


def test_missing_model_and_unknown_basis_exit_2(capsys, tmp_path):
    """A model file that does not exist, or an unknown basis, gives exit status 2 without a traceback."""
    assert main(["modes", "--json", "--model", str(tmp_path / "nope.yaml")]) == 2
    assert "cannot read model file" in capsys.readouterr().err
    assert main(["modes", "--json", "--basis", "no_such_basis"]) == 2
    assert "no_such_basis" in capsys.readouterr().err


def test_table_run_writes_the_four_figures(capsys, tmp_path):
    """Without --json, modes prints the table and writes Figs. 4-7 as PNG files into --out."""
    out_dir = tmp_path / "modes"
    status = main(["modes", "--modes-per-link", "2", "--sweep-points", "3", "--out", str(out_dir)])
    out, err = capsys.readouterr()
    assert status == 0
    assert "Table 3" in out and "J_alpha" in out
    for name in MODES_FIGURES.values():
        path = out_dir / name
        assert path.read_bytes()[:8] == PNG_MAGIC, name
        assert str(path) in out
    assert "3/3" in err  # the sweeps' progress counter


def test_convergence_writes_table_and_figure(capsys, tmp_path):
    """convergence writes a Markdown table with Table 3 and a PNG figure into --out."""
    status = main(["convergence", "--out", str(tmp_path), "--table-modes", "2", "10",
                   "--figure-modes", "2", "3", "5", "--n-modes", "6"])
    capsys.readouterr()
    assert status == 0
    text = (tmp_path / "convergence.md").read_text(encoding="utf-8")
    assert "| N = 2 | N = 10 |" in text
    assert "Table 3" in text and "29.6" in text
    assert (tmp_path / "convergence.png").read_bytes()[:8] == PNG_MAGIC


def test_usage_error_is_argparse_exit_2(capsys):
    """A malformed --rho (two numbers) is a usage error: SystemExit with status 2, one stderr line."""
    with pytest.raises(SystemExit) as info:
        main(["modes", "--rho", "0.1", "0.2"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("drake-flexloop modes: error: argument --rho")


def test_compile_builds_the_four_diagrams(capsys):
    """``compile`` warms the kernels of both plants with both sensor models and says how long each took."""
    assert main(["compile"]) == 0
    out = capsys.readouterr().out.splitlines()
    for plant in ("design", "truth"):
        for sensors in ("ideal", "sampled"):
            assert any(f"{plant} plant, {sensors} sensors:" in line and "kernels" in line for line in out), out
    assert out[-1].startswith("drake-flexloop compile: done in")


def test_the_parsers_copies_of_the_library_choices_are_the_same():
    """The parser repeats the library's choices (so that building it imports no Drake); each copy equals its
    source, so an option added to the library and not to the command line (or renamed in one) fails here."""
    import typing

    from drake_flexloop.cli import common, studies
    from drake_flexloop.experiments import tracking
    from drake_flexloop.experiments.scenario import ControllerConfig
    from drake_flexloop.systems.assembly import ESTIMATORS
    from drake_flexloop.systems.passivity_controller import FEEDFORWARDS

    assert [studies._option(o) for o in studies.TRACKING_OPTIONS] == list(tracking.OPTIONS)
    assert [studies._plant_case(p) for p in studies.TRACKING_PLANTS] == list(tracking.PLANTS)
    assert studies.TRACKING_SCENARIOS == tracking.SCENARIOS
    assert common.FEEDFORWARD_CHOICES == FEEDFORWARDS
    assert common.ESTIMATOR_CHOICES == ESTIMATORS
    kinds = typing.get_args(typing.get_type_hints(ControllerConfig)["reference"])
    assert common.REFERENCE_CHOICES == next(typing.get_args(k) for k in kinds if typing.get_origin(k) is typing.Literal)
