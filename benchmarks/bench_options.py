"""Benchmark OP (benchmarks/README.md): every controller option and a law of one's own at the compiled speed.

Each eq. (54) feedforward and reference (paper, full, flexible; rigid, static, dynamic, settled) and the shipped
own law (examples/own_law/joint_pd.py) run as ``run_scenario`` runs them (the compiled closed loop), on L1 and the
circle: the truth plant at N = 2 with the 1 ms sensors, and the design plant with ideal sensors. Each row is the
median real-time factor (simulated s / wall s of the run itself; the complete reference is built once per
scenario before the timed runs and reported apart) of ``--runs`` runs. Targets: at least 5x on the truth plant
with the 1 ms sensors, at least 10x on the design plant with ideal sensors. For the own law also the Drake-block
run of the same kernel (LawController among the separate blocks), alternating with the compiled runs, and the
median of the paired ratios. Run: .venv/bin/python benchmarks/bench_options.py [--runs K] [--quick]
(or make bench). Writes build/bench/options.json.
"""

import argparse
import dataclasses
import json
import statistics
import sys
from pathlib import Path

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

REPO_ROOT = Path(__file__).resolve().parents[1]
OPTIONS = (("paper", "rigid"), ("paper", "static"), ("full", "rigid"), ("full", "dynamic"),
           ("flexible", "dynamic"), ("flexible", "settled"))
CASES = (("truth", "sampled", 5.0), ("design", "ideal", 10.0))
OWN_LAW = REPO_ROOT / "examples" / "own_law" / "joint_pd.yaml"


def _rtf(sc, runs):
    """Median real-time factor of ``runs`` compiled runs (the build, and so the complete reference, apart)."""
    walls = []
    for _ in range(runs):
        built = build_scenario(sc, compiled_loop=True)
        assert built.compiled_loop, "not compiled"
        walls.append(run_scenario(sc, built=built).summary["wall_time_s"])
    return sc.duration / statistics.median(walls), walls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per row (default 5)")
    ap.add_argument("--quick", action="store_true", help="L1 only, 3 runs")
    a = ap.parse_args()
    runs = 3 if a.quick else a.runs
    scenarios = ("x_translation_c050",) if a.quick else ("x_translation_c050", "circle")
    out, ok = {"rows": [], "own_law": {}}, True
    for name in scenarios:
        for plant, sensors, target in CASES:
            for ff, ref in OPTIONS:
                sc = apply_overrides(load_scenario(name), plant=plant, sensors=sensors, feedforward=ff, reference=ref)
                rtf, walls = _rtf(sc, runs)
                meets = rtf >= target
                ok &= meets
                out["rows"].append(dict(scenario=name, plant=plant, sensors=sensors, feedforward=ff, reference=ref,
                                        realtime_factor=rtf, wall_s=walls, target=target, meets=meets))
                print(f"{name:20s} {plant:6s} {sensors:7s} {ff:8s} {ref:8s} {rtf:6.1f}x real time "
                      f"(target {target:g}x){'' if meets else '  MISSED'}", flush=True)
    # the own law: compiled against its Drake block, alternating, paired ratios
    sc = load_scenario(OWN_LAW)
    compiled, blocks, ratios = [], [], []
    for _ in range(runs):
        built = build_scenario(sc, compiled_loop=True)
        c = run_scenario(sc, built=built).summary["wall_time_s"]
        b = run_scenario(sc, built=build_scenario(sc)).summary["wall_time_s"]
        compiled.append(c)
        blocks.append(b)
        ratios.append(b / c)
    rtf = sc.duration / statistics.median(compiled)
    ok &= rtf >= 10.0
    out["own_law"] = dict(realtime_factor=rtf, blocks_realtime_factor=sc.duration / statistics.median(blocks),
                          speed_up_over_blocks=statistics.median(ratios), compiled_wall_s=compiled, blocks_wall_s=blocks,
                          target=10.0, meets=rtf >= 10.0)
    print(f"own law (joint PD), design plant, ideal sensors, L1: {rtf:.1f}x real time compiled (target 10x), "
          f"{sc.duration / statistics.median(blocks):.1f}x as blocks; speed-up {statistics.median(ratios):.1f} "
          "(median of paired ratios)", flush=True)
    path = REPO_ROOT / "build" / "bench" / "options.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(f"wrote {path.relative_to(REPO_ROOT)}; {'every target met' if ok else 'a target MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
