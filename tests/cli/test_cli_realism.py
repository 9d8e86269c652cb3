"""Tests of ``drake-flexloop realism`` (the rig-realism study), run in-process on a tiny study."""

import json
import re

import pytest

from drake_flexloop.analysis import rig_realism as rr
from drake_flexloop.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
X = "x_translation_c050"
TINY = ["realism", "--scenarios", X, "--modes-per-link", "2", "--variants", "paper", "rig", "--duration", "0.2",
        "--no-sensitivity", "--workers", "1"]
#: A table cell of rig_realism.md, as the report writes it.
CELL = re.compile(r"^(?:ok (?P<rms>\S+) mm / (?P<chatter>\S+) N m|diverged (?P<t>\S+) s|(?P<other>not run|failed.*))"
                  r"<br>g = (?P<g>\S+ /s|n/a)$")


def run(capsys, argv):
    try:
        status = main(argv)
    except SystemExit as exc:
        status = exc.code
    out, err = capsys.readouterr()
    return status, out, err


def _table(text: str, scenario: str) -> dict[str, list[str]]:
    """{variant: [cell, ...]} of the scenario's table in rig_realism.md, and its header's N."""
    lines = text.splitlines()
    i = lines.index(f"### {scenario}")
    header = lines[i + 2]
    body = []
    for line in lines[i + 4:]:
        if not line.startswith("|"):
            break
        body.append(line)
    Ns = [int(h.strip().removeprefix("N = ")) for h in header.strip("|").split("|")[1:]]
    cells = {}
    for line in body:
        parts = [p.strip() for p in line.strip("|").split("|")]
        cells[parts[0].strip("`")] = dict(zip(Ns, parts[1:]))
    return cells


def test_tiny_study_writes_the_set_and_its_tables_are_the_rows(capsys, tmp_path):
    """Two cells: the Markdown, rows.json and the figures; each table cell parses back to its row of rows.json
    (to the 3 digits printed); a second run replaces the whole set."""
    out = tmp_path / "realism"
    status, stdout, err = run(capsys, [*TINY, "--out", str(out)])
    assert status == 0, err
    names = {"rig_realism.md", "rows.json", f"stability_{X}.png", "linear_growth_vs_N.png"}
    assert {p.name for p in out.iterdir()} == names
    for n in names - {"rig_realism.md", "rows.json"}:
        assert (out / n).read_bytes()[:8] == PNG_MAGIC
    assert "realism: 2/2 cells" in err and "wrote" in stdout
    doc = json.loads((out / "rows.json").read_text())
    assert doc["scenarios"] == [X] and doc["duration_s"] == 0.2 and doc["wall_time_s"] > 0
    assert doc["sensitivity"] == [] and doc["provenance"]["command"] == "realism"
    rows = {(r["variant"], r["N"]): r for r in doc["rows"]}
    assert set(rows) == {("paper", 2), ("rig", 2)}
    assert rows[("rig", 2)]["pieces"] == list(rr.RIG_SET) and rows[("paper", 2)]["pieces"] == []
    text = (out / "rig_realism.md").read_text()
    assert "drake-flexloop realism --scenarios x_translation_c050" in text  # the command that made it
    table = _table(text, X)
    assert set(table) == {"paper", "rig"}
    for (variant, N), r in rows.items():
        m = CELL.match(table[variant][N])
        assert m, table[variant][N]
        assert float(m["g"].removesuffix(" /s")) == pytest.approx(r["linear_growth_per_s"], rel=5e-3)
        if r["status"] == "ok":
            assert float(m["rms"]) == pytest.approx(r["rms_error_mm"], rel=5e-3)
            assert float(m["chatter"]) == pytest.approx(r["torque_chatter_nm"], rel=5e-3)
        elif r["status"] == "diverged":
            assert float(m["t"]) == pytest.approx(r["diverged_at_s"], rel=5e-3)
        else:
            assert m["other"].startswith(r["status"])
    assert {r["status"] for r in rows.values()} == {"ok"}  # N = 2 runs 0.2 s with either model
    # a second run, of another scenario, replaces the set as a whole: no figure of the first is left
    other = "x_translation_c025"
    status, _, err = run(capsys, ["realism", "--scenarios", other, "--modes-per-link", "2", "--variants", "paper",
                                  "--duration", "0.1", "--no-sensitivity", "--workers", "1", "--out", str(out)])
    assert status == 0, err
    assert {p.name for p in out.iterdir()} == {"rig_realism.md", "rows.json", f"stability_{other}.png",
                                               "linear_growth_vs_N.png"}
    assert [(r["scenario"], r["variant"]) for r in json.loads((out / "rows.json").read_text())["rows"]] == [
        (other, "paper")]
    assert [p.name for p in tmp_path.iterdir()] == ["realism"]  # no temporary folder left


def test_every_cell_failed_is_exit_1_and_writes_nothing(capsys, tmp_path, monkeypatch):
    """A failed cell is a row; but when all failed the study failed: exit 1, one line, no set written."""

    def broken(*a, **k):
        raise RuntimeError("no stepper today")

    monkeypatch.setattr(rr, "nonlinear_run", broken)
    out = tmp_path / "realism"
    status, stdout, err = run(capsys, [*TINY, "--out", str(out)])
    assert status == 1 and stdout == ""
    lines = [line for line in err.splitlines() if line.startswith("drake-flexloop")]
    assert lines == ["drake-flexloop realism: error: every one of the 2 cells failed; the first: "
                     "x_translation_c050 N = 2 paper: RuntimeError: no stepper today"]
    assert not out.exists()


def test_some_cells_failed_is_a_table(capsys, tmp_path, monkeypatch):
    """One failed cell of two: exit 0, the failed cell in the table and its message in rows.json."""
    real = rr.nonlinear_run

    def paper_fails(scenario, N, variant, **kw):
        if variant.name == "paper":
            raise RuntimeError("no stepper today")
        return real(scenario, N, variant, **kw)

    monkeypatch.setattr(rr, "nonlinear_run", paper_fails)
    out = tmp_path / "realism"
    status, _, err = run(capsys, [*TINY, "--out", str(out)])
    assert status == 0, err
    assert _table((out / "rig_realism.md").read_text(), X)["paper"][2] == "failed<br>g = n/a"
    doc = json.loads((out / "rows.json").read_text())
    assert [(r["status"], r["message"]) for r in doc["rows"]] == [("failed", "RuntimeError: no stepper today"),
                                                                  ("ok", "")]
