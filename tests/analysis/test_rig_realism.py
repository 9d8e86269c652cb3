"""The rig-realism study's building blocks (analysis/rig_realism.py)."""

import dataclasses

import numpy as np
import pytest

from drake_flexloop.analysis import rig_realism as rr
from drake_flexloop.analysis import rig_realism_report as rep
from drake_flexloop.model.rig_loading import load_rig


def test_rig_set_on_the_paper_rig_is_the_rig_file():
    """The paper's rig with the pieces of RIG_SET on is models/rig.yaml, field for field (one home: that file)."""
    assert rr.rig_params_of(rr.paper_params(), rr.RIG_SET) == rr.rig_file_params()
    assert rr.paper_params() == load_rig()


def test_pieces_set_the_model_fields_they_name():
    """Each piece sets its fields and nothing else; the encoder resolution is separate; an unknown name is refused."""
    p0 = load_rig()
    p = rr.rig_params_of(p0, ("damping", "amplifier", "strain_rate_filter"), encoder_counts=16384)
    d = p.flexibility.structural_damping()
    assert (d.model, d.ratio) == ("ratio", 0.01)
    assert (p.sensors.gauge_filter_cutoff, p.sensors.gauge_filter_order) == (200.0, 2)
    assert p.sensors.strain_rate_filter_cutoff == 50.0
    assert p.sensors.encoder_rate_filter_cutoff is None and p.actuators == p0.actuators
    assert p.sensors.encoder_counts_per_rev == 16384
    assert rr.rig_params_of(p0, ()) == p0
    with pytest.raises(ValueError, match="physics piece 'gravity' is unknown"):
        rr.rig_params_of(p0, ("gravity",))


def test_variants_switch_each_piece_off_and_on_in_turn():
    """paper, the rig set, the rig set less each of its pieces, and plus each other piece: all distinct."""
    vs = rr.variants()
    sets = {v.name: set(v.pieces) for v in vs}
    assert sets["paper"] == set() and sets["rig"] == set(rr.RIG_SET)
    for p in rr.RIG_SET:
        assert sets[f"rig - {p}"] == set(rr.RIG_SET) - {p}
    for p in set(rr.physics_pieces()) - set(rr.RIG_SET):
        assert sets[f"rig + {p}"] == set(rr.RIG_SET) | {p}
    assert len({frozenset(s) for s in sets.values()}) == len(vs)


def test_torque_chatter_closed_form():
    """RMS of the sample-to-sample change: 0 for a constant; for an alternating +-a on one of six joints, 2a / sqrt(6)."""
    assert rr.torque_chatter(np.ones((10, 6))) == 0.0
    tau = np.zeros((11, 6))
    tau[::2, 0] = 1.5
    tau[1::2, 0] = -1.5
    assert rr.torque_chatter(tau) == pytest.approx(3.0 / np.sqrt(6.0), rel=1e-14)


def test_a_cell_at_two_functions_per_link():
    """L1 (C1 = 0.5) at N = 2 with the paper's model for 0.2 s: the linear loop is stable and the run is ok;
    so is a variant with the torque lag (which the discrete plant integrates itself)."""
    row = rr.nonlinear_run("x_translation_c050", 2, rr.Variant("paper", ()), duration=0.2)
    assert row.status == "ok" and row.linear_growth_per_s < 0.0
    assert row.rms_error_mm > 0.0 and row.torque_chatter_nm > 0.0 and row.encoder_counts == 4096
    lag = rr.nonlinear_run("x_translation_c050", 2, rr.Variant("lag", ("torque_lag",)), linear=False, duration=0.2)
    assert lag.status == "ok" and lag.rms_error_mm != row.rms_error_mm


# ---------------------------------------------------------------------------
# The study runner (run_cells) and its report
# ---------------------------------------------------------------------------


class _FakeRuns:
    """Stands in for nonlinear_run: records each call, returns a row with a growth rate only when asked."""

    def __init__(self, fail=()):
        self.calls = []
        self.fail = set(fail)

    def __call__(self, scenario, N, variant, *, encoder_counts=None, linear=True, duration=None, accuracy=None):
        self.calls.append((scenario, N, variant.name, encoder_counts, linear, duration, accuracy))
        if (scenario, N, variant.name) in self.fail:
            raise RuntimeError("the stepper refused\nsecond line")
        counts = 4096 if encoder_counts is None else encoder_counts
        return rr.StudyRow(scenario, N, variant.name, variant.pieces, counts, -float(N) if linear else None, "ok",
                           rms_error_mm=1e-3 * counts, torque_chatter_nm=0.5)


def test_run_cells_runs_each_distinct_cell_once_and_the_linear_loop_once_per_pieces(monkeypatch):
    """A sensitivity cell at the file's 4096 counts is the matrix cell (one run); cells differing only in their
    counts share one linear growth rate (the linear model has no quantisation); rows come back in order."""
    fake = _FakeRuns()
    monkeypatch.setattr(rr, "nonlinear_run", fake)
    rig, paper = rr.variant_named("rig"), rr.variant_named("paper")
    cells = [rr.StudyCell("circle", 4, rig), rr.StudyCell("circle", 4, paper),
             ("circle", 4, "rig", 4096), ("circle", 4, "rig", 1024), rr.StudyCell("circle", 10, rig, 1024)]
    rows = rr.run_cells(cells, duration=0.5)
    assert [c[:5] for c in fake.calls] == [("circle", 4, "rig", None, True), ("circle", 4, "paper", None, True),
                                          ("circle", 4, "rig", 1024, False), ("circle", 10, "rig", 1024, True)]
    assert all(c[5] == 0.5 for c in fake.calls)
    assert [(r.variant, r.N, r.encoder_counts) for r in rows] == [("rig", 4, 4096), ("paper", 4, 4096),
                                                                  ("rig", 4, 4096), ("rig", 4, 1024),
                                                                  ("rig", 10, 1024)]
    assert [r.linear_growth_per_s for r in rows] == [-4.0, -4.0, -4.0, -4.0, -10.0]
    assert rows[3].rms_error_mm == pytest.approx(1.024)
    assert rows[0] is not rows[2] and rows[0] == rows[2]


def test_a_failed_cell_is_a_row_not_an_error(monkeypatch):
    """A cell that raises is a row with status "failed" and the error's first line; the others run."""
    monkeypatch.setattr(rr, "nonlinear_run", _FakeRuns(fail={("circle", 4, "paper")}))
    rows = rr.run_cells([("circle", 4, "paper"), ("circle", 4, "rig")])
    assert [r.status for r in rows] == ["failed", "ok"]
    assert rows[0].message == "RuntimeError: the stepper refused" and rows[0].linear_growth_per_s is None
    assert rows[0].pieces == () and rows[0].encoder_counts == 4096


def test_progress_estimate_is_finite_monotone_and_exact_when_the_costs_are(monkeypatch):
    """With cells that take exactly their cell_cost, the time left is exact after every cell: finite,
    non-increasing, 0 at the end; done counts up by one and the elapsed time never decreases."""
    now = [0.0]
    real_costs = {}

    def timed(scenario, N, variant, **kw):
        now[0] += real_costs[(scenario, N, variant.name)]
        return _FakeRuns()(scenario, N, variant, **kw)

    cells = [rr.StudyCell(s, N, rr.variant_named(v)) for s in ("circle", "x_translation_c050") for N in (2, 10)
             for v in ("paper", "rig")]
    for c in cells:
        real_costs[(c.scenario, c.N, c.variant.name)] = 3.0 * rr.cell_cost(c)  # a machine 3x slower
    monkeypatch.setattr(rr, "nonlinear_run", timed)
    seen = []
    rr.run_cells(cells, progress=seen.append, clock=lambda: now[0])
    assert [p.done for p in seen] == list(range(1, len(cells) + 1)) and {p.total for p in seen} == {len(cells)}
    elapsed = [p.elapsed_s for p in seen]
    left = [p.remaining_s for p in seen]
    assert elapsed == sorted(elapsed) and all(np.isfinite(left)) and left[-1] == 0.0
    assert all(a >= b for a, b in zip(left, left[1:]))
    assert all(a + b == pytest.approx(elapsed[-1]) for a, b in zip(elapsed, left))
    assert len({round(c, 6) for c in real_costs.values()}) > 2  # the cells differ in cost: a count-based estimate fails


def test_worker_processes_return_the_rows_in_the_cells_order():
    """Two spawned workers: one row per cell, in the cells' order, a cell's error a failed row (cells that fail
    at once, so the test costs only the workers' start)."""
    cells = [("no_such_scenario_a", 2, "paper"), ("no_such_scenario_b", 2, "rig"), ("no_such_scenario_c", 4, "rig")]
    rows = rr.run_cells(cells, workers=2)
    assert [(r.scenario, r.N, r.variant, r.status) for r in rows] == [(s, N, v, "failed") for s, N, v in cells]
    assert all(r.scenario in r.message for r in rows), [r.message for r in rows]


def _row(variant, N, status, g, **kw):
    return rr.StudyRow("circle", N, variant, rr.variant_named(variant).pieces, kw.pop("counts", 4096), g, status,
                       **kw)


def test_linear_against_nonlinear_counts_each_kind():
    rows = [_row("paper", 4, "diverged", 3.0, diverged_at_s=0.4), _row("rig", 4, "ok", -0.5, rms_error_mm=9.0,
                                                                       torque_chatter_nm=4.0),
            _row("rig - strain_rate_filter", 4, "diverged", -0.4, diverged_at_s=1.2),
            _row("rig - damping", 4, "ok", 0.2, rms_error_mm=20.0, torque_chatter_nm=5.0),
            _row("rig + torque_lag", 4, "not run", -0.5), _row("rig + adc", 4, "failed", None)]
    g = rep.linear_vs_nonlinear(rows)
    assert {k: [r.variant for r in v] for k, v in g.items()} == {
        "stable, ok": ["rig"], "unstable, diverged": ["paper"], "stable, diverged": ["rig - strain_rate_filter"],
        "unstable, ok": ["rig - damping"], "no verdict": ["rig + torque_lag", "rig + adc"]}
    text = rep.report_markdown(rows, scenarios=["circle"])
    assert ("Of the 6 cells of the matrix (at the files' accuracy), 4 have both verdicts; they agree in 2 (1 linearly stable and ran to the "
            "end, 1 linearly unstable and diverged) and disagree in 2: 1 linearly stable but diverged, 1 linearly "
            "unstable but ran to the end. 2 have no verdict") in text
    assert ("Linearly stable but diverged, by variant: `rig - strain_rate_filter` 1 (g = -0.4 /s). The cells: "
            "circle N = 4 `rig - strain_rate_filter` (diverged 1.2 s, g = -0.4 /s).") in text
    # the fs/4 hypothesis, tested by the rows: stable without the filter, diverged; the rig ran to the end
    assert ("Of the 1 cells of `rig - strain_rate_filter` at N >= 4, 1 diverged (at 1.2 s); 1 are linearly stable "
            "and 0 linearly unstable. Linearly stable and diverged, with the `rig` variant's run (the same cell with "
            "the filter) ok: 1. The hypothesis holds in every linearly stable cell.") in text
    # the same cell linearly unstable: the rows do not test the hypothesis
    rows[2] = _row("rig - strain_rate_filter", 4, "diverged", 11.8, diverged_at_s=0.75)
    assert ("1 diverged (at 0.75 s); 0 are linearly stable and 1 linearly unstable (g = +11.8 /s). Linearly stable "
            "and diverged, with the `rig` variant's run (the same cell with the filter) ok: 0. No cell is linearly "
            "stable") in rep.report_markdown(rows, scenarios=["circle"])
    assert rep.FS4_HYPOTHESIS in text


def test_report_tables_hold_the_rows():
    """Each scenario table's cell is the row's verdict and growth rate; a cell not in the study is a dash."""
    rows = [_row("paper", 2, "ok", -0.509, rms_error_mm=1.2468, torque_chatter_nm=10.94),
            _row("paper", 4, "diverged", 84.04, diverged_at_s=0.803),
            _row("rig", 2, "not run", -0.547), _row("rig", 4, "failed", None, diverged_at_s=0.25)]
    text = rep.report_markdown(rows, scenarios=["circle"])
    lines = text.splitlines()
    table = lines[lines.index("### circle") + 4:][:2]
    assert lines[lines.index("### circle") + 2] == "| variant | N = 2 | N = 4 |"
    assert table == ["| `paper` | ok 1.25 mm / 10.9 N m<br>g = -0.509 /s | diverged 0.803 s<br>g = +84 /s |",
                         "| `rig` | not run<br>g = -0.547 /s | failed 0.25 s<br>g = n/a |"]
    assert "![stability map, circle](stability_circle.png)" in text
    assert "](rig_realism/stability_circle.png)" in rep.report_markdown(rows, figure_dir="rig_realism/")


def _check_row(variant, N, status, g, scenario="x_translation_c050", accuracy=1e-2):
    pieces = rr.variant_named(variant).pieces
    return rr.StudyRow(scenario, N, variant, pieces, 4096, g, status, rms_error_mm=10.0 if status == "ok" else None,
                       torque_chatter_nm=1.0 if status == "ok" else None,
                       diverged_at_s=1.0 if status == "diverged" else None, accuracy=accuracy)


def test_accuracy_check_reruns_the_suspect_cells_and_confirms_the_rig():
    """Re-run at 1e-4: an 'ok' cell whose linear growth over its 4 s reaches e^3 (g = +1 /s: g T = 4), and the
    rig variant at N = 4 and 10; not one that grows too slowly to show (g T = 0.4) or that diverged already."""
    rows = [_check_row("rig - amplifier", 4, "ok", 1.0), _check_row("rig - damping", 4, "ok", 0.1),
            _check_row("rig - strain_rate_filter", 4, "diverged", 12.0), _check_row("rig", 2, "ok", -0.5),
            _check_row("rig", 4, "ok", -0.5), _check_row("rig", 10, "ok", -0.5), _check_row("paper", 10, "diverged", 80.0)]
    cells = rr.accuracy_check_cells(rows)
    assert [(c.variant.name, c.N) for c in cells] == [("rig - amplifier", 4), ("rig", 4), ("rig", 10)]
    assert all(c.accuracy == rr.CHECK_ACCURACY == 1e-4 for c in cells)
    # the short run of the same cell grows less than e^3 (g T = 0.75): not suspect
    assert [c.variant.name for c in rr.accuracy_check_cells(rows[:1], duration=0.75)] == []


def test_accuracy_check_section_pairs_each_rerun_with_its_matrix_cell():
    from drake_flexloop.analysis.rig_realism_report import report_markdown

    rows = [_check_row("rig - amplifier", 4, "ok", 9.0), _check_row("rig", 4, "ok", -0.5)]
    check = [_check_row("rig - amplifier", 4, "diverged", None, accuracy=1e-4), _check_row("rig", 4, "ok", None, accuracy=1e-4)]
    text = report_markdown(rows, accuracy_check=check, scenarios=["x_translation_c050"])
    section = text.split("## Integration accuracy", 1)[1].split("##", 1)[0]
    assert "| x_translation_c050 N = 4 `rig - amplifier` | +9 /s | +36 | ok 10 mm / 1 N m | diverged 1 s |" in section
    assert "| x_translation_c050 N = 4 `rig` | -0.5 /s | -2 | ok 10 mm / 1 N m | ok 10 mm / 1 N m |" in section
    assert "1 of the 2 re-run cells change their verdict at 1e-4." in section


def test_conclusions_take_the_accuracy_checks_verdict():
    """A cell re-run at 1e-4 counts with the re-run's verdict: 'rig - amplifier' ok at 1e-2 but diverged at 1e-4."""
    from drake_flexloop.analysis.rig_realism_report import final_verdicts, report_markdown

    rows = [_check_row("rig - amplifier", 4, "ok", 9.0), _check_row("rig", 4, "ok", -0.5)]
    check = [_check_row("rig - amplifier", 4, "diverged", None, accuracy=1e-4)]
    assert final_verdicts(rows, check)[("x_translation_c050", 4, "rig - amplifier")].status == "diverged"
    text = report_markdown(rows, accuracy_check=check, scenarios=["x_translation_c050"])
    section = text.split("## Conclusions", 1)[1].split("##", 1)[0]
    assert "* `rig - amplifier`: 0 of 1 cells ran to the end, 1 diverged (at 1 s); linearly unstable in 1 of 1" in section
    assert "* `rig`: 1 of 1 cells ran to the end; linearly unstable in 0 of 1" in section
