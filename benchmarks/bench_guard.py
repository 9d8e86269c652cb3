"""Benchmark G1: the cost of the divergence guard in wall time (target: under 5 %).

The guard (drake_flexloop/experiments/guard.py) checks the state after every
integrator step. This script runs the paper's x-translation (L1, 4 s) with
the guard on and off, alternating on/off pairs so that drifts of a shared
machine hit both alike, on the design plant with the 1 ms sensors and on the
truth plant (N = 2) with ideal sensors, and reports the median wall times
and the median of the paired ratios on/off.

Run: .venv/bin/python benchmarks/bench_guard.py [--pairs 5]  (or make bench)
Writes build/bench/guard.json.
"""

import argparse
import dataclasses
import json
import statistics
import sys
from pathlib import Path

from drake_flexloop.experiments.guard import GuardConfig
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

TARGET_OVERHEAD = 0.05


def _wall(sc) -> float:
    built = build_scenario(sc)
    return run_scenario(sc, built=built).summary["wall_time_s"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--pairs", type=int, default=5, help="on/off pairs per case (default 5)")
    a = p.parse_args(argv)
    base = load_scenario("x_translation_c050")
    rows = []
    for plant, sensors in (("design", "sampled"), ("truth", "ideal")):
        on = apply_overrides(base, plant=plant, sensors=sensors)
        off = dataclasses.replace(on, guard=GuardConfig(enabled=False))
        _wall(on)  # warm-up (compiled kernels, caches)
        walls_on, walls_off, ratios = [], [], []
        for k in range(a.pairs):
            w_on, w_off = (_wall(on), _wall(off)) if k % 2 == 0 else reversed((_wall(off), _wall(on)))
            walls_on.append(w_on)
            walls_off.append(w_off)
            ratios.append(w_on / w_off)
            print(f"G1 {plant}/{sensors} pair {k + 1}: on {w_on:.3f} s, off {w_off:.3f} s", file=sys.stderr, flush=True)
        overhead = statistics.median(ratios) - 1.0
        rows.append({"plant": plant, "sensors": sensors, "median_on_s": statistics.median(walls_on),
                     "median_off_s": statistics.median(walls_off), "median_ratio_on_off": 1.0 + overhead,
                     "overhead": overhead, "target_overhead": TARGET_OVERHEAD,
                     "meets_target": overhead < TARGET_OVERHEAD})
    print(f"{'case':<18} {'guard on (s)':>12} {'guard off (s)':>13} {'ratio (median of pairs)':>24}")
    for r in rows:
        print(f"{r['plant'] + '/' + r['sensors']:<18} {r['median_on_s']:12.3f} {r['median_off_s']:13.3f} "
              f"{r['median_ratio_on_off']:24.3f}  {'meets' if r['meets_target'] else 'MISSES'} the 5 % target")
    out = Path("build/bench/guard.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
