"""Tests of drake_flexloop.analysis.passivity_maps (map points, the closed-loop case), the sweep figures drawn
from their tables (drake_flexloop.plots.sweep_figures) and ``drake-flexloop passivity-maps``."""

import numpy as np
import pandas as pd
import pytest

from drake_flexloop.analysis.passivity_maps import closed_loop_case, map_point
from drake_flexloop.model.rig import build_rig
from drake_flexloop.plots.sweep_figures import SWEEP_FIGURES
from drake_flexloop.sweeps.points import compute_point
from drake_flexloop.sweeps.spec import FIGURES, load_sweep


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


def test_map_point_zeta_monotone(rig2):
    """More modal damping, smaller shortage: nu rises towards 0 with zeta_s (N = 2, mu = 0.8)."""
    pt = map_point(rig2, rho=(-0.3, 0.8, 0.0), mu=0.8, C1=0.5, zetas=(0.0, 0.005, 0.01, 0.05))
    assert pt["ok"] and pt["nu"][0] is None  # zeta_s = 0: -inf
    nus = np.array(pt["nu"][1:])
    assert np.all(nus < 0) and np.all(np.diff(nus) > 0)
    assert all(pt["confirmed"][1:])
    assert pt["asymmetry"] > 0.05


def test_hamiltonian_confirmation_alone(rig2):
    """lmi=False runs no SDP and confirms by the Hamiltonian test: at mu = 0.8 (a minimum on the axis) it has no
    imaginary eigenvalue just below nu and some just above, so confirmed; with the minimum at w -> infinity
    nothing is left to confirm it, so confirmed is None, where the LMI confirms it."""
    from drake_flexloop.analysis.analysis_diagram import linearize_analysis
    from drake_flexloop.analysis.lti import add_modal_damping
    from drake_flexloop.analysis.positive_real import passivity_index

    def index(mu, lmi):
        lin = linearize_analysis(rig2, "truth", mu=mu, C1=0.5, rho=(-0.3, 0.8, 0.0))
        return passivity_index(add_modal_damping(lin.minimal, 0.01), confirm=True, lmi=lmi)

    ham, full = index(0.8, False), index(0.8, True)
    assert ham.lmi is None and full.lmi is not None and ham.nu == full.nu
    assert ham.hamiltonian["n_imaginary_below"] == 0 and ham.hamiltonian["n_imaginary_above"] > 0
    assert ham.confirmed is True
    # G(s) = 1 + 1/(s + 1): Re G(jw) = 1 + 1/(1 + w^2) falls to its infimum 1 as w -> infinity, so nu = 1
    # at no finite frequency; the Hamiltonian test has no crossing to check there, only the LMI confirms
    from drake_flexloop.analysis.lti import StateSpace

    g = StateSpace(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    at_inf_ham, at_inf_full = passivity_index(g, lmi=False), passivity_index(g, lmi=True)
    assert at_inf_ham.nu == pytest.approx(1.0, rel=1e-12) and at_inf_ham.frequency_hz is None
    assert at_inf_ham.hamiltonian is None and at_inf_ham.confirmed is None and at_inf_full.confirmed is True


def test_map_point_unreachable_is_reported(rig2):
    """An unreachable pose gives ok = False and the reason, not an exception (a map keeps going)."""
    pt = map_point(rig2, rho=(1.5, 1.5, 0.0), mu=0.8, C1=0.5, zetas=(0.01,))
    assert not pt["ok"] and "unreachable" in pt["error"]


def test_closed_loop_case(rig_params):
    """Closed-loop verdicts the theory fixes: the damped design plant is stable at every mu (Lemma 1 + passivity);
    the truth plant with the gauge estimator is unstable at mu = 0.8 and stable at mu = 0.

    Design plant: its residues are (1 - mu) bhat bhat^T, Hermitian PSD for every mu (Lemma 1),
    so with modal damping G is positive real and the passive controller of eq. (54) closes a
    stable loop for every mu in [0, 1] (at mu = 1 the modes are unobservable but damped).
    Truth plant, 2 clamped-free modes per link, gauges, undamped: at mu = 0 the mu-tip uses the
    joint angles only (c_alpha = b_alpha, positive real), so stable; at mu = 0.8 the gauge fit's
    spillover destabilises it (docs/design.md), which a nonlinear simulation confirms
    (tests/analysis/test_nonlinear_confirms_linear.py).
    """
    c = closed_loop_case(build_rig(rig_params, modes_per_link=1), plant="design", zeta_s=0.01, sampled=False,
                         estimator="exact")
    assert c["at_mu"]["verdict"] == "stable" and c["at_mu"]["max_real_eig"] < 0
    assert all(c["grid_stable"]) and c["largest_stable_mu"] == 1.0
    c = closed_loop_case(build_rig(rig_params, modes_per_link=2), plant="truth", zeta_s=0.0, sampled=False,
                         estimator="gauges")
    assert c["at_mu"]["verdict"] == "unstable" and c["at_mu"]["max_real_eig"] > 0
    assert c["grid_stable"][0] is True and c["monotone"]
    assert 0.0 < c["largest_stable_mu"] < 0.8


def _table(compute, points):
    return pd.DataFrame.from_records([compute_point(compute, p) for p in points])


def test_every_figure_name_has_a_function_and_every_map_sweep_a_figure():
    """The figure names a sweep file may give are those the plots draw, and each shipped map names one."""
    assert set(FIGURES) == set(SWEEP_FIGURES)
    for name in ("passivity_mu", "passivity_payload", "passivity_workspace", "passivity_C1", "closed_loop_study",
                 "passivity_10k", "monte_carlo_l1"):
        assert load_sweep(name).figure in FIGURES


def test_figures_from_tables():
    """Each map's figure draws from a table of points (N = 1, tiny grids); Lemma 3 at N = 1: a 100 times heavier
    payload has a smaller shortage; an unreachable point is failed in the table and the map still draws."""
    base = dict(modes_per_link=1, C1=0.5, zeta_s=0.01, x=-0.3, y=0.8, phi=0.0, mu=0.8)
    mu = _table("passivity", [dict(base, mu=m, zeta_s=z) for m in (0.0, 0.8) for z in (0.01, 0.05)])
    pay = _table("passivity", [dict(base, payload_scale=e) for e in (1.0, 100.0)])
    ws = _table("passivity", [dict(base, x=x, y=y) for y in (0.7, 0.8) for x in (-0.4, -0.2, 1.5)])
    c1 = _table("passivity", [dict(base, C1=c) for c in (0.25, 0.75)])
    assert pay["nu"][1] > pay["nu"][0]
    assert list(ws["status"]) == ["ok", "ok", "failed"] * 2 and "unreachable" in ws["error"][2]
    for name, t in (("nu_vs_mu", mu), ("nu_vs_payload", pay), ("nu_workspace", ws), ("nu_vs_C1", c1)):
        assert SWEEP_FIGURES[name](t).axes


def test_cli_passivity_maps_writes_table_and_figure(capsys, tmp_path):
    """drake-flexloop passivity-maps --only C1 runs the shipped sweep passivity_C1 at the given N into
    --out/passivity_C1/: its table, one row per C1 of the file, and its figure."""
    from drake_flexloop.cli import main
    from drake_flexloop.sweeps.runner import read_results

    status = main(["passivity-maps", "--out", str(tmp_path), "--only", "C1", "--modes-per-link", "1",
                   "--workers", "1"])
    assert status == 0
    out = capsys.readouterr().out
    assert out.startswith("C1: 19 points (19 ok") and "nu_vs_C1.png" in out
    table = read_results(tmp_path / "passivity_C1")
    assert len(table) == 19 and set(table["modes_per_link"]) == {1}
    np.testing.assert_allclose(sorted(table["C1"]), np.linspace(0.05, 0.95, 19))
    assert (tmp_path / "passivity_C1" / "nu_vs_C1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
