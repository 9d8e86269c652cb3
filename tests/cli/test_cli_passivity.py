"""Tests of ``drake-flexloop passivity``, run in-process."""

import json

import pytest

from drake_flexloop.cli import main
from drake_flexloop.analysis.passivity_report import REPORT_FIGURES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KEYS = ("positive_real", "tests", "passivity_index", "worst_frequency_hz", "linearize_vs_modal_max_rel_err",
        "closed_loop_stable", "closed_loop_max_real_eig")


def run_json(capsys, *args):
    """``passivity --json args``: (status, parsed stdout or None, stderr); a usage error's SystemExit is its status."""
    try:
        status = main(["passivity", "--json", *args])
    except SystemExit as exc:  # argparse: --mu, --C1, --zeta-s out of range or not finite
        status = exc.code
    out, err = capsys.readouterr()
    return status, (json.loads(out) if status == 0 else None), err


def test_acceptance_point(capsys):
    """Defaults: truth plant, reference pose, mu 0.8, C1 0.5, 10 modes per link; every key, verdicts agree."""
    status, r, _ = run_json(capsys)
    assert status == 0
    for key in KEYS:
        assert key in r, key
    assert (r["plant"], r["mu"], r["C1"], r["modes_per_link"], r["rho"]) == ("truth", 0.8, 0.5, 10, [-0.3, 0.8, 0.0])
    assert set(r["tests"]) == {"residue", "kyp_lmi", "frequency_sweep", "passivity_index"}
    assert r["positive_real"] is False
    assert r["verdicts_agree"] and set(r["verdicts"].values()) == {False}
    # undamped: a non-Hermitian axis residue makes the index -inf (JSON null, with the flag)
    assert r["passivity_index"] is None and r["passivity_index_is_minus_infinity"] is True
    assert isinstance(r["worst_frequency_hz"], float)
    assert r["linearize_vs_modal_max_rel_err"] < 1e-4
    # 10 clamped-free modes per link, gauge estimator, undamped: the strain-gauge fit's spillover makes the
    # loop unstable (docs/design.md; at 2 modes per link a nonlinear run confirms it,
    # tests/analysis/test_nonlinear_confirms_linear.py); the flag and the eigenvalue must say the same
    assert r["closed_loop_stable"] is False and r["closed_loop_max_real_eig"] > 0
    assert r["states"] == {"linearized": 92, "minimal": 83, "removed": 9, "removed_blocks": r["states"]["removed_blocks"]}


@pytest.mark.parametrize("mu, stable", [(0.0, True), (0.8, False)])
def test_closed_loop_verdict(capsys, mu, stable):
    """At 2 modes per link the closed-loop flag is True at mu = 0 and False at mu = 0.8, matching its eigenvalue.

    mu = 0: the mu-tip uses the joint angles only, c_alpha = b_alpha, G is positive real
    and the passive controller of eq. (54) gives a stable loop. mu = 0.8: the gauge-fit
    spillover (docs/design.md), confirmed by a nonlinear simulation in
    tests/analysis/test_nonlinear_confirms_linear.py.
    """
    status, r, _ = run_json(capsys, "--modes-per-link", "2", "--mu", str(mu))
    assert status == 0
    assert r["closed_loop_stable"] is stable
    assert (r["closed_loop_max_real_eig"] < 0) is stable


def test_design_plant_json(capsys):
    """--plant design at mu = 0.8 is positive real by every test, with a finite index of 0."""
    status, r, _ = run_json(capsys, "--plant", "design", "--modes-per-link", "2")
    assert status == 0
    assert r["positive_real"] is True and set(r["verdicts"].values()) == {True}
    assert r["passivity_index"] == 0.0


def test_zeta_s_gives_finite_index(capsys):
    """--zeta-s 0.01 on the truth plant gives a finite negative index and a frequency."""
    status, r, _ = run_json(capsys, "--zeta-s", "0.01", "--modes-per-link", "2")
    assert status == 0
    assert r["passivity_index"] < 0 and r["worst_frequency_hz"] > 0
    assert r["tests"]["passivity_index"]["confirmed"] is True


@pytest.mark.parametrize(
    "args, match",
    [
        (["--mu", "1.5"], "--mu"),
        (["--mu", "-0.2"], "--mu"),
        (["--C1", "0"], "--C1"),
        (["--C1", "1"], "--C1"),
        (["--zeta-s", "-0.01"], "--zeta-s"),
        (["--rho", "2", "2", "0"], "unreachable"),
    ],
)
def test_bad_input_exits_2(capsys, args, match):
    """Out-of-range mu, C1, zeta_s and an unreachable pose exit with status 2 and one line naming the problem."""
    status, _, err = run_json(capsys, "--modes-per-link", "2", *args)
    assert status == 2
    assert match in err and err.count("\n") == 1


def test_table_and_figures(capsys, tmp_path):
    """Without --json: a table on stdout and the three figures as PNG files."""
    status = main(["passivity", "--modes-per-link", "2", "--out", str(tmp_path)])
    out, _ = capsys.readouterr()
    assert status == 0
    assert "residue (a)" in out and "KYP LMI (b)" in out and "closed loop" in out
    for name in REPORT_FIGURES.values():
        assert (tmp_path / name).read_bytes()[:8] == PNG_MAGIC


def test_estimator_chooses_the_closed_loop_verdict(capsys):
    """--estimator gauges | exact gives the two verdicts of docs/passivity.md section 7 (truth plant, zeta_s = 0.01,
    continuous loop, mu = 0.8): unstable with the gauge fit (its spillover), stable with the exact mu-tip, whose
    rightmost eigenvalue is the rigid payload under the gains (Re about -0.64 1/s, slower than Omega_c = 2.3).
    Both loops are in the report either way; the verdict and ``estimator`` follow the flag."""
    reports = {}
    for est in ("gauges", "exact"):
        status, r, err = run_json(capsys, "--modes-per-link", "2", "--zeta-s", "0.01", "--estimator", est)
        assert status == 0, err
        reports[est] = r
    g, e = reports["gauges"], reports["exact"]
    assert (g["estimator"], e["estimator"]) == ("gauges", "exact")
    assert g["closed_loop_stable"] is False and g["closed_loop_max_real_eig"] > 1.0
    assert e["closed_loop_stable"] is True and -1.0 < e["closed_loop_max_real_eig"] < -0.3
    # the same three loops in both reports; the verdict is the chosen one's
    for loop in ("continuous", "sampled", "continuous_exact_mu_tip"):
        assert g["closed_loop"][loop]["verdict"] == e["closed_loop"][loop]["verdict"], loop
        assert g["closed_loop"][loop]["max_real_eig"] == e["closed_loop"][loop]["max_real_eig"], loop
    assert g["closed_loop_max_real_eig"] == g["closed_loop"]["continuous"]["max_real_eig"]
    assert e["closed_loop_max_real_eig"] == e["closed_loop"]["continuous_exact_mu_tip"]["max_real_eig"]
    assert g["closed_loop"]["continuous"]["verdict"] == "unstable"
    assert e["closed_loop"]["continuous_exact_mu_tip"]["verdict"] == "stable"


def test_table_names_the_estimator_of_the_verdict(capsys, tmp_path):
    """Without --json the table says which estimator's loop gives the closed-loop verdict."""
    status = main(["passivity", "--modes-per-link", "2", "--zeta-s", "0.01", "--estimator", "exact",
                   "--out", str(tmp_path)])
    out, _ = capsys.readouterr()
    assert status == 0
    assert "closed-loop verdict (--estimator exact, exact mu-tip, continuous, ideal sensors): stable" in out
