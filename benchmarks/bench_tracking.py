"""Benchmark TR (benchmarks/README.md): tracking beyond the paper, on the truth plant, against the paper's feedforward.

L1 (diagrams/x_translation_c050.yaml) and the circle (diagrams/circle.yaml) on the truth plant at the scenario
files' 2 functions per link, each run with the paper's option (M_rhorho = M_P, C_rho = O, rho_mud = rho_d) and
with the flexible feedforward (the design plant's exact inverse, docs/tracking.md), with its dynamic and its
settled reference, in the same process:

* ideal sensors (deterministic): the x-y and phi RMS errors and the residual vibration (RMS tip deflection of
  links 4 and 5 over the last second) as ratios to the paper's; targets: x-y and phi at most 1/10 (L1: at most
  1.7 mm and 11 mrad), residual vibration at most 1/5;
* the 1 ms sensors: runs are chaotic at round-off (benchmarks/README.md), so each option runs with the same
  noise seeds as the paper's and the ratio is the median of the per-seed ratios; target: x-y and phi at most 1/3.

Also the wall time of the complete reference (the offline plan) and of each run.

Run: .venv/bin/python benchmarks/bench_tracking.py [--seeds K] [--quick]  (or make bench)
Writes build/bench/tracking.json.
"""

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, reference_source, run_scenario, scenario_rig

SCENARIOS = ("x_translation_c050", "circle")
OPTIONS = (("paper", "rigid"), ("flexible", "dynamic"), ("flexible", "settled"))
TARGETS = {"ideal": {"rms_error_m": 0.1, "rms_error_phi_rad": 0.1, "residual_tip_rms_m": 0.2},
           "sampled": {"rms_error_m": 1 / 3, "rms_error_phi_rad": 1 / 3}}
L1_ABSOLUTE = {"rms_error_m": 1.7e-3, "rms_error_phi_rad": 11e-3}  # the target as stated, beside the ratio


def _run(name, ff, ref, sensors, seed=None, duration=None):
    sc = apply_overrides(load_scenario(name), plant="truth", sensors=sensors, feedforward=ff, reference=ref,
                         duration=duration)
    if seed is not None:
        sc = dataclasses.replace(sc, seed=seed)
    t0 = time.perf_counter()
    s = run_scenario(sc).summary
    return s, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="noise seeds of the 1 ms runs (default 3)")
    ap.add_argument("--quick", action="store_true", help="L1 only, one seed")
    a = ap.parse_args()
    scenarios = SCENARIOS[:1] if a.quick else SCENARIOS
    seeds = list(range(1, 2 if a.quick else a.seeds + 1))
    out = {"ideal": {}, "sampled": {}, "plan_wall_s": {}, "seeds": seeds}
    ok = True
    for name in scenarios:
        sc = apply_overrides(load_scenario(name), plant="truth", feedforward="flexible", reference="settled")
        rig = scenario_rig(sc)
        t0 = time.perf_counter()
        reference_source(sc, rig)
        out["plan_wall_s"][name] = time.perf_counter() - t0
        print(f"{name}: the settled complete reference in {out['plan_wall_s'][name]:.1f} s", file=sys.stderr)
        rows = {}
        for ff, ref in OPTIONS:
            s, wall = _run(name, ff, ref, "ideal")
            rows[f"{ff}+{ref}"] = dict({k: s[k] for k in ("rms_error_m", "max_error_m", "rms_error_phi_rad",
                                                           "residual_tip_rms_m")}, wall_s=wall)
            print(f"  ideal {ff}+{ref}: {1e3 * s['rms_error_m']:.3g} mm, {1e3 * s['rms_error_phi_rad']:.3g} mrad, "
                  f"residual {1e3 * s['residual_tip_rms_m']:.3g} mm ({wall:.0f} s)", file=sys.stderr)
        paper = rows["paper+rigid"]
        for key, r in rows.items():
            r["ratios"] = {m: r[m] / paper[m] for m in TARGETS["ideal"]}
            if key != "paper+rigid":
                r["meets"] = {m: r["ratios"][m] <= TARGETS["ideal"][m] for m in TARGETS["ideal"]}
                if name == "x_translation_c050":
                    r["meets"].update({f"{m}_absolute": r[m] <= v for m, v in L1_ABSOLUTE.items()})
        ok &= all(rows["flexible+settled"]["meets"].values())
        out["ideal"][name] = rows
        sampled = {}
        for ff, ref in OPTIONS:
            runs = [_run(name, ff, ref, "sampled", seed) for seed in seeds]
            sampled[f"{ff}+{ref}"] = {"runs": [dict({k: s[k] for k in ("rms_error_m", "rms_error_phi_rad",
                                                                        "residual_tip_rms_m")}, wall_s=w)
                                               for s, w in runs]}
        base = sampled["paper+rigid"]["runs"]
        for key, r in sampled.items():
            r["median_ratios"] = {m: statistics.median(x[m] / b[m] for x, b in zip(r["runs"], base))
                                  for m in ("rms_error_m", "rms_error_phi_rad", "residual_tip_rms_m")}
            if key != "paper+rigid":
                r["meets"] = {m: r["median_ratios"][m] <= v for m, v in TARGETS["sampled"].items()}
            print(f"  1 ms {key}: median ratios " + ", ".join(f"{m} {v:.3g}" for m, v in r["median_ratios"].items()),
                  file=sys.stderr)
        ok &= all(sampled["flexible+settled"]["meets"].values())
        out["sampled"][name] = sampled
    out["all_targets_met"] = bool(ok)
    path = Path("build/bench/tracking.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"TR: every target met by flexible + settled: {ok}; wrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
