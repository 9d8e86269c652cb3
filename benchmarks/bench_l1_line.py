"""Benchmark L1 (benchmarks/README.md): the paper's line manoeuvre under control.

Line from [-0.6, 0.8, 0] to [0, 0.8, 0] in 2 s, C1 = 0.5, mu = 0.8, gains of
eq. (56) at Omega_c = 2.3 rad/s, zeta = 1, simulated to 4 s, sensor noise on
with a fixed seed (diagrams/x_translation_c050.yaml). Reports the tracking
error of rho (RMS and maximum, mm and mrad), the largest link-tip deflection,
the wall time (median of 3 runs; building the diagram is timed apart) and the
real-time factor, for the design plant with the 1 ms sensor model and with
ideal sensors, and for the truth plant; and the accuracy evidence: each run
repeated at half the fixed step (or a 10x tighter accuracy with error
control), with the largest difference in the payload x-y path.

Run: .venv/bin/python benchmarks/bench_l1_line.py  (or make bench)
Writes build/bench/l1.json.
"""

import dataclasses
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.experiments.scenario import load_scenario

TARGET_RTF = {"ideal": 10.0, "sampled": 5.0}


def timed_runs(sc, repeats=3, compiled_loop=True):
    """``repeats`` runs of ``sc``, each built afresh (the compiled loop where it applies, as ``run_scenario``): (last result, wall times, build times, compile times), s."""
    walls, builds, compiles, res = [], [], [], None
    for _ in range(repeats):
        built = build_scenario(sc, compiled_loop=compiled_loop)
        builds.append(built.build_time_s)
        compiles.append(built.compile_time_s)
        res = run_scenario(sc, built=built)
        walls.append(res.summary["wall_time_s"])
    return res, walls, builds, compiles


def _run(sc, repeats=3):
    res, walls, builds, _ = timed_runs(sc, repeats)
    return res, statistics.median(walls), statistics.median(builds)


def main():
    base = load_scenario("x_translation_c050")
    rows = []
    for plant, sensors in (("design", "sampled"), ("design", "ideal"), ("truth", "sampled"), ("truth", "ideal")):
        sc = apply_overrides(base, plant=plant, sensors=sensors)
        print(f"L1 {plant} plant, {sensors} sensors ...", file=sys.stderr, flush=True)
        res, wall, build = _run(sc)
        it = sc.integrator
        if it.use_error_control:
            tight_it = dataclasses.replace(it, accuracy=it.accuracy / 10)
        else:  # fixed steps: the accuracy evidence is a run at half the step
            tight_it = dataclasses.replace(it, max_step_size=it.max_step_size / 2)
        tight = dataclasses.replace(sc, integrator=tight_it)
        res_t = run_scenario(tight)
        dev = float(np.abs(res["rho"][:, :2] - res_t["rho"][:, :2]).max())
        s = res.summary
        rtf = sc.duration / wall
        rows.append({
            "plant": plant, "sensors": sensors, "integrator": dataclasses.asdict(sc.integrator),
            "rms_error_mm": 1e3 * s["rms_error_m"], "max_error_mm": 1e3 * s["max_error_m"],
            "rms_error_phi_mrad": 1e3 * s["rms_error_phi_rad"], "max_error_phi_mrad": 1e3 * s["max_error_phi_rad"],
            "max_tip_deflection_mm": 1e3 * s["max_tip_deflection_m"],
            "wall_time_s_median": wall, "build_time_s_median": build, "realtime_factor": rtf,
            "target_realtime_factor": TARGET_RTF[sensors], "target_met": rtf >= TARGET_RTF[sensors],
            "derivative_evaluations": s["num_derivative_evaluations"], "steps": s["num_steps"],
            "us_per_derivative_evaluation": 1e6 * wall / s["num_derivative_evaluations"],
            "accuracy_check_max_xy_difference_m": dev,
        })
    hdr = f"{'plant':7s}{'sensors':9s}{'rms mm':>8s}{'max mm':>8s}{'rms mrad':>10s}{'max mrad':>10s}{'tip mm':>8s}{'wall s':>8s}{'RTF':>7s}{'target':>8s}{'dxy(h/2) m':>15s}"
    print(hdr)
    for r in rows:
        print(f"{r['plant']:7s}{r['sensors']:9s}{r['rms_error_mm']:8.2f}{r['max_error_mm']:8.2f}{r['rms_error_phi_mrad']:10.2f}"
              f"{r['max_error_phi_mrad']:10.2f}{r['max_tip_deflection_mm']:8.3f}{r['wall_time_s_median']:8.2f}{r['realtime_factor']:7.2f}"
              f"{('met' if r['target_met'] else 'MISSED') + ' ' + str(r['target_realtime_factor']):>8s}{r['accuracy_check_max_xy_difference_m']:15.2e}")
    out = Path("build/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "l1.json").write_text(json.dumps(rows, indent=2))
    print(f"wrote {out / 'l1.json'}")


if __name__ == "__main__":
    main()
