"""How reproducible is a sampled run? Rerun a scenario with its start pose moved by round-off.

With the 1 ms quantised encoders the closed loop is chaotic at round-off
level (docs/design.md, "Sampled runs are reproducible only bit for bit").
This script runs a scenario K times, moving the start x by k * EPS metres
(k = 0, +-1, +-2, ...), and prints each run's summary figures and their
spread, so that a sampled summary from a changed code can be judged against
the spread of the unchanged one. Usage:

    python scripts/sampled_run_spread.py x_translation_c050 --runs 7 --eps 1e-15 [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

FIGURES = ("rms_error_m", "max_error_m", "rms_error_phi_rad", "max_error_phi_rad", "max_tip_deflection_m")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scenario")
    p.add_argument("--runs", type=int, default=7, help="number of runs, >= 1 (default 7)")
    p.add_argument("--eps", type=float, default=1e-15, help="step of the start-x perturbation, m (default 1e-15)")
    p.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scenario's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    a = p.parse_args(argv)
    if a.runs < 1 or not np.isfinite(a.eps):
        print(f"sampled_run_spread: --runs {a.runs} / --eps {a.eps}: valid: runs >= 1, eps finite", file=sys.stderr)
        return 2
    sc0 = apply_overrides(load_scenario(a.scenario), duration=a.duration)
    start = sc0.initial_pose
    if start is None:
        manoeuvre = build_scenario(sc0).manoeuvre  # where the run starts: the manoeuvre's first pose
        start = None if manoeuvre is None else tuple(float(x) for x in manoeuvre.eval(0.0)[0])
    ks = [0] + [s * k for k in range(1, a.runs) for s in (1, -1)][: a.runs - 1]
    rows = []
    for k in ks:
        sc = sc0
        if start is not None:
            sc = dataclasses.replace(sc0, initial_pose=(start[0] + k * a.eps, start[1], start[2]))
        elif k:
            continue  # an open-loop run without a start pose: one run only
        s = run_scenario(sc).summary
        rows.append({"dx_m": k * a.eps, **{f: s[f] for f in FIGURES if f in s}})
        if not a.json:
            print(f"dx = {k * a.eps:+.1e} m: " + ", ".join(f"{f} {s[f]:.6g}" for f in FIGURES if f in s), flush=True)
    spread = {f: [min(r[f] for r in rows), max(r[f] for r in rows)] for f in FIGURES if f in rows[0]}
    if a.json:
        print(json.dumps({"scenario": sc0.name, "runs": rows, "spread": spread}, indent=1))
    else:
        for f, (lo, hi) in spread.items():
            print(f"{f}: {lo:.6g} .. {hi:.6g}  (width {100 * (hi - lo) / max(abs(lo), 1e-300):.1f} % of the minimum)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
