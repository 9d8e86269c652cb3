"""Design against truth: one manoeuvre on both plants with both feedforwards.

:func:`compare_plants` runs a scenario on the design plant (rigid
MultibodyPlant loop + eq. 46) and on the truth plant (full flexible loop),
each with the paper's feedforward (M_rhorho = M_P, C_rho = 0) and the full
rigid one (eqs. 39, 45), and splits the tracking error into its parts: how
much is flexibility (truth against design at the same feedforward) and how
much is the feedforward (paper against full on the same plant).
:func:`payload_gap` is the distance between two runs' payload paths.

``drake-flexloop compare SCENARIO`` writes the comparison
(``docs/design_vs_truth/``); ``examples/truth_vs_design.py`` is the short
version, on one feedforward. The figure is
:func:`drake_flexloop.plots.simulation_figures.design_vs_truth_figure`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from drake_flexloop.experiments.scenario import Scenario
from drake_flexloop.experiments.simulation import SimulationResult, apply_overrides, run_scenario

__all__ = ["PLANTS", "FEEDFORWARDS", "compare_plants", "payload_gap", "comparison_text", "comparison_document"]

#: The two plants, in run order.
PLANTS = ("design", "truth")
#: The two feedforwards of the controller (``controller.feedforward``).
FEEDFORWARDS = ("paper", "full")


def payload_gap(a: SimulationResult, b: SimulationResult) -> np.ndarray:
    """Distance between the payload positions of two runs, sample by sample, m.

    ``|rho_xy,a(t_k) - rho_xy,b(t_k)|`` over the samples both runs logged
    (runs of one scenario are logged at the same period; the shorter one,
    e.g. a run that stopped early, sets the length).
    """
    return np.linalg.norm(_xy_difference(a, b), axis=1)


def _xy_difference(a: SimulationResult, b: SimulationResult) -> np.ndarray:
    """rho_xy,a - rho_xy,b over the samples both runs logged, (n, 2), m."""
    n = min(len(a.t), len(b.t))
    return a["rho"][:n, :2] - b["rho"][:n, :2]


def compare_plants(sc: Scenario, *, feedforwards: Sequence[str] = FEEDFORWARDS, progress: bool = False) -> dict:
    """Run ``sc`` on both plants with each feedforward; return the results and a table.

    Returns ``{"runs": {(plant, feedforward): SimulationResult}, "table": [...],
    "split": {...}}``; the split compares the x-y RMS errors (m):
    ``flexibility_<ff>`` = RMS of (rho_truth - rho_design) at feedforward ff,
    ``feedforward_<plant>`` = RMS of (rho_paper - rho_full) on that plant
    (only when both feedforwards are run). ``feedforwards`` defaults to
    both, in :data:`FEEDFORWARDS` order.
    """
    feedforwards = tuple(feedforwards)
    unknown = [ff for ff in feedforwards if ff not in FEEDFORWARDS]
    if unknown or not feedforwards:
        raise ValueError(f"feedforwards must be some of {FEEDFORWARDS}, got {feedforwards!r}")
    runs = {}
    for plant in PLANTS:
        for ff in feedforwards:
            runs[(plant, ff)] = run_scenario(apply_overrides(sc, plant=plant, feedforward=ff, reference="rigid"),
                                             progress=progress)
    table = []
    for (plant, ff), r in runs.items():
        s = r.summary
        table.append({k: s[k] for k in ("plant", "feedforward", "rms_error_m", "max_error_m", "rms_error_phi_rad",
                                         "max_error_phi_rad", "max_tip_deflection_m", "wall_time_s")})

    def _rms_diff(a, b):
        d = _xy_difference(a, b)
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))

    split = {f"flexibility_{ff}": _rms_diff(runs[("truth", ff)], runs[("design", ff)]) for ff in feedforwards}
    if set(feedforwards) == set(FEEDFORWARDS):
        split.update({f"feedforward_{p}": _rms_diff(runs[(p, "paper")], runs[(p, "full")]) for p in PLANTS})
    return {"runs": runs, "table": table, "split": split}


def comparison_text(res: dict, name: str, *, command: str) -> str:
    """A comparison of :func:`compare_plants` (of the scenario ``name``) as text: a heading starting with
    ``command``, each run's x-y payload error (RMS and largest, mm) and the RMS payload differences of the split
    (mm)."""
    lines = [f"{command}: {name}, x-y payload error (rms, max) in mm"]
    for row in res["table"]:
        lines.append(f"  {row['plant']:>6} plant, {row['feedforward']:>5} feedforward: "
                     f"{1000 * row['rms_error_m']:7.3f}, {1000 * row['max_error_m']:7.3f}")
    lines.append("rms payload difference (mm): " + ", ".join(f"{k} {1000 * v:.3f}" for k, v in res["split"].items()))
    return "\n".join(lines)


def comparison_document(res: dict, provenance: dict | None = None) -> dict:
    """The JSON document of a comparison of :func:`compare_plants`: its ``table`` (one row per run, SI units),
    ``split_rms_m`` (the RMS payload differences, m) and the ``provenance`` record."""
    return {"table": res["table"], "split_rms_m": res["split"], "provenance": provenance}
