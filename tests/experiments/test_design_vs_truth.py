"""Tests of drake_flexloop.experiments.design_vs_truth and of ``drake-flexloop compare``, on 0.05 s runs."""

import json

import numpy as np
import pytest

from drake_flexloop.experiments.design_vs_truth import PLANTS, compare_plants, payload_gap
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_line():
    return apply_overrides(load_scenario("x_translation_c050"), duration=0.05)


def test_one_feedforward_gives_both_plants_and_the_flexibility_split(short_line):
    """feedforwards=("paper",) runs the design and truth plants once each; the split is their RMS payload gap."""
    res = compare_plants(short_line, feedforwards=("paper",))
    assert list(res["runs"]) == [(p, "paper") for p in PLANTS]
    assert [(r["plant"], r["feedforward"]) for r in res["table"]] == [(p, "paper") for p in PLANTS]
    assert list(res["split"]) == ["flexibility_paper"]
    design, truth = res["runs"][("design", "paper")], res["runs"][("truth", "paper")]
    gap = payload_gap(design, truth)
    assert gap.shape == (min(len(design.t), len(truth.t)),)
    assert res["split"]["flexibility_paper"] == pytest.approx(np.sqrt(np.mean(gap**2)), rel=1e-12)
    assert np.all(payload_gap(design, design) == 0.0)


def test_unknown_feedforward_is_rejected(short_line):
    with pytest.raises(ValueError, match="feedforwards"):
        compare_plants(short_line, feedforwards=("rigid",))


def test_cli_compare_writes_figure_and_json(capsys, tmp_path):
    """drake-flexloop compare writes <name>_design_vs_truth.png and .json with four runs and the full split."""
    from drake_flexloop.cli import main

    assert main(["compare", "x_translation_c050", "--duration", "0.05", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "wrote" in out and "x_translation_c050_design_vs_truth.json" in out
    data = json.loads((tmp_path / "x_translation_c050_design_vs_truth.json").read_text())
    assert len(data["table"]) == 4
    assert set(data["split_rms_m"]) == {"flexibility_paper", "flexibility_full", "feedforward_design",
                                        "feedforward_truth"}
    assert (tmp_path / "x_translation_c050_design_vs_truth.png").read_bytes()[:8] == PNG_MAGIC
    assert main(["compare", "no_such_scenario", "--out", str(tmp_path)]) == 2
    assert "compare: error:" in capsys.readouterr().err
