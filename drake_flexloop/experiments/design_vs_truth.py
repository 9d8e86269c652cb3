"""Design against truth: one manoeuvre on both plants with both feedforwards.

:func:`compare_plants` runs a scenario on the design plant (rigid
MultibodyPlant loop + eq. 46) and on the truth plant (full flexible loop),
each with the paper's feedforward (M_rhorho = M_P, C_rho = 0) and the full
rigid one (eqs. 39, 45), and splits the tracking error into its parts: how
much is flexibility (truth against design at the same feedforward) and how
much is the feedforward (paper against full on the same plant).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.simulation import apply_overrides, run_scenario
from drake_flexloop.experiments.scenario import Scenario

__all__ = ["compare_plants", "write_comparison"]


def compare_plants(sc: Scenario, *, progress: bool = False) -> dict:
    """Run ``sc`` on both plants with both feedforwards; return the results and a table.

    Returns ``{"runs": {(plant, feedforward): SimulationResult}, "table": [...],
    "split": {...}}``; the split compares the x-y RMS errors (m):
    ``flexibility_<ff>`` = RMS of (rho_truth - rho_design) at feedforward ff,
    ``feedforward_<plant>`` = RMS of (rho_paper - rho_full) on that plant.
    """
    runs = {}
    for plant in ("design", "truth"):
        for ff in ("paper", "full"):
            runs[(plant, ff)] = run_scenario(apply_overrides(sc, plant=plant, feedforward=ff), progress=progress)
    table = []
    for (plant, ff), r in runs.items():
        s = r.summary
        table.append({k: s[k] for k in ("plant", "feedforward", "rms_error_m", "max_error_m", "rms_error_phi_rad",
                                         "max_error_phi_rad", "max_tip_deflection_m", "wall_time_s")})

    def _rms_diff(a, b):
        n = min(len(a.t), len(b.t))
        d = a["rho"][:n, :2] - b["rho"][:n, :2]
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))

    split = {
        **{f"flexibility_{ff}": _rms_diff(runs[("truth", ff)], runs[("design", ff)]) for ff in ("paper", "full")},
        **{f"feedforward_{p}": _rms_diff(runs[(p, "paper")], runs[(p, "full")]) for p in ("design", "truth")},
    }
    return {"runs": runs, "table": table, "split": split}


def write_comparison(sc: Scenario, out_dir, *, progress: bool = False) -> dict:
    """Run :func:`compare_plants`, write ``<name>_design_vs_truth.png`` and ``.json`` into out_dir."""
    from drake_flexloop.plots import save
    from drake_flexloop.plots.simulation_figures import tracking_comparison_figure

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = compare_plants(sc, progress=progress)
    labelled = {f"{p} plant, {ff} feedforward": r for (p, ff), r in res["runs"].items()}
    fig = tracking_comparison_figure(labelled)
    fig.suptitle(f"{sc.name}: desired, design plant and truth plant")
    png = out / f"{sc.name}_design_vs_truth.png"
    save(fig, png)
    js = out / f"{sc.name}_design_vs_truth.json"
    js.write_text(json.dumps({"table": res["table"], "split_rms_m": res["split"]}, indent=2))
    return {"figure": str(png), "json": str(js), "table": res["table"], "split": res["split"]}
