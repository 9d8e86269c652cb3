"""Tests of drake_flexloop.analysis.passivity_maps: map points, parallel runs, the closed-loop case, and
their figures (drake_flexloop.plots.passivity_figures) and command (``drake-flexloop passivity-maps``)."""

import json

import numpy as np
import pytest

from drake_flexloop.analysis.passivity_maps import (
    MAP_FILES,
    STUDIES,
    closed_loop_case,
    map_point,
    nu_over_workspace,
    nu_vs_C1,
    nu_vs_mu,
    nu_vs_payload,
    run_map,
    run_points,
)
from drake_flexloop.plots.passivity_figures import (
    MAP_FIGURES,
    nu_vs_C1_figure,
    nu_vs_mu_figure,
    nu_vs_payload_figure,
    workspace_figure,
)


def test_map_point_zeta_monotone(rig_params):
    """More modal damping, smaller shortage: nu rises towards 0 with zeta_s (N = 2, mu = 0.8)."""
    pt = map_point(rig_params, 2, rho=(-0.3, 0.8, 0.0), mu=0.8, C1=0.5, zetas=(0.0, 0.005, 0.01, 0.05))
    assert pt["ok"] and pt["nu"][0] is None  # zeta_s = 0: -inf
    nus = np.array(pt["nu"][1:])
    assert np.all(nus < 0) and np.all(np.diff(nus) > 0)
    assert all(pt["confirmed"][1:])
    assert pt["asymmetry"] > 0.05


def test_map_point_unreachable_is_reported(rig_params):
    """An unreachable pose gives ok = False and the reason, not an exception (a map keeps going)."""
    pt = map_point(rig_params, 2, rho=(1.5, 1.5, 0.0), mu=0.8, C1=0.5, zetas=(0.01,))
    assert not pt["ok"] and "unreachable" in pt["error"]


def test_parallel_equals_serial(rig_params):
    """Two spawned worker processes return the same points, in order, as a serial run, with progress calls."""
    tasks = [dict(params=rig_params, modes_per_link=1, rho=(-0.3, 0.8, 0.0), mu=m, C1=0.5, zetas=(0.01,))
             for m in (0.2, 0.9)]
    calls = []
    par = run_points(tasks, workers=2, progress=lambda d, t: calls.append((d, t)))
    ser = run_points(tasks, workers=1)
    # spawned workers may order floating-point sums differently (BLAS threads):
    # the same points to the last few digits, not bit for bit
    np.testing.assert_allclose([p["nu"] for p in par], [p["nu"] for p in ser], rtol=1e-9, atol=1e-15)
    assert calls[-1] == (2, 2)


def test_sweeps_and_figures(rig_params):
    """Each sweep returns its grid and points, and its figure draws (N = 1, tiny grids)."""
    kw = dict(modes_per_link=1, workers=1)
    d1 = nu_vs_mu(rig_params, mus=[0.0, 0.8], zetas=(0.01, 0.05), **kw)
    d2 = nu_vs_payload(rig_params, eps=[1.0, 100.0], **kw)
    d3 = nu_over_workspace(rig_params, xs=[-0.4, -0.2], ys=[0.7, 0.8], **kw)
    d4 = nu_vs_C1(rig_params, C1s=[0.25, 0.75], **kw)
    assert len(d3["points"]) == 4 and all(p["ok"] for p in d3["points"])
    # Lemma 3 at N = 1: a 100 times heavier payload has a smaller shortage
    assert d2["points"][1]["nu"][0] > d2["points"][0]["nu"][0]
    for fig in (nu_vs_mu_figure(d1), nu_vs_payload_figure(d2), workspace_figure(d3), nu_vs_C1_figure(d4)):
        assert fig.axes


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
    c = closed_loop_case(rig_params, 1, plant="design", zeta_s=0.01, sampled=False, estimator="exact")
    assert c["at_mu"]["verdict"] == "stable" and c["at_mu"]["max_real_eig"] < 0
    assert all(c["grid_stable"]) and c["largest_stable_mu"] == 1.0
    c = closed_loop_case(rig_params, 2, plant="truth", zeta_s=0.0, sampled=False, estimator="gauges")
    assert c["at_mu"]["verdict"] == "unstable" and c["at_mu"]["max_real_eig"] > 0
    assert c["grid_stable"][0] is True and c["monotone"]
    assert 0.0 < c["largest_stable_mu"] < 0.8


def test_every_study_has_a_file_and_every_map_a_figure():
    """run_map's studies, their output files, the maps' figures and the CLI's --only choices agree."""
    from drake_flexloop.cli import PASSIVITY_MAP_STUDIES

    assert tuple(PASSIVITY_MAP_STUDIES) == STUDIES
    assert set(MAP_FILES) == set(STUDIES)
    assert set(MAP_FIGURES) == set(STUDIES) - {"closed_loop"}
    with pytest.raises(ValueError, match="unknown study"):
        run_map("nope")


def test_cli_passivity_maps_writes_json_and_png(capsys, tmp_path):
    """drake-flexloop passivity-maps --only C1 writes nu_vs_C1.json (the data of run_map) and nu_vs_C1.png."""
    from drake_flexloop.cli import main

    status = main(["passivity-maps", "--out", str(tmp_path), "--only", "C1", "--modes-per-link", "1",
                   "--workers", "1"])
    assert status == 0
    out = capsys.readouterr().out
    assert out.startswith("C1: ") and "nu_vs_C1.json" in out and "nu_vs_C1.png" in out
    data = json.loads((tmp_path / "nu_vs_C1.json").read_text(encoding="utf-8"))
    assert data["kind"] == "C1" and data["modes_per_link"] == 1 and data["wall_time_s"] > 0
    assert len(data["points"]) == len(data["C1s"])
    assert (tmp_path / "nu_vs_C1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
