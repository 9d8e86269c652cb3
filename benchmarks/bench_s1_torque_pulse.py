"""Benchmark S1 (benchmarks/README.md): torque pulse on the free loop, open loop.

Joint 1 gets +1 N m for 0 <= t < 0.5 s from rest at rho = [-0.3, 0.8, 0],
links undeformed; simulated to 2 s, stopping and restarting at the switch.
Reports rho at 0.5, 1.0, 1.5, 2.0 s, the loop-closure violation, the tip
deflections of the four links, the wall time (median of 3; the diagram build
apart) and the real-time factor, on the truth plant at 2 and 10 modes per
link and on the design plant; the accuracy evidence is a run at half the
integrator tolerance and, at 2 modes per link, one at 1e-12 with
runge_kutta5 (the reference; at 10 modes per link the half-tolerance run
stands in for it, since explicit steps must stay below ~20 us there).

Run: .venv/bin/python benchmarks/bench_s1_torque_pulse.py  (or make bench)
Writes build/bench/s1.json.
"""

import dataclasses
import json
import statistics
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.experiments.scenario import IntegratorConfig, load_scenario

TARGET_WALL_S = 0.2  # at 2 modes per link, truth plant
TARGET_POSE_ERR_M = 1e-6


def _samples(res):
    return np.array(res.summary["samples"]["rho"])


def main():
    base = load_scenario("s1_torque_pulse")
    rows = []
    for plant, N in (("truth", 2), ("truth", 10), ("design", 2)):
        sc = apply_overrides(base, plant=plant, modes_per_link=N)
        print(f"S1 {plant} plant, N = {N} ...", file=sys.stderr, flush=True)
        walls, builds = [], []
        # 10 modes per link reach ~10 kHz: explicit steps of ~20 us, so one run
        for _ in range(3 if N <= 2 else 1):
            built = build_scenario(sc)
            builds.append(built.build_time_s)
            res = run_scenario(sc, built=built)
            walls.append(res.summary["wall_time_s"])
        half = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, accuracy=sc.integrator.accuracy / 2))
        ref = dataclasses.replace(sc, integrator=IntegratorConfig(scheme="runge_kutta5", accuracy=1e-12, max_step_size=0.01))
        r_half = run_scenario(half)
        r_ref = run_scenario(ref) if N <= 2 else r_half  # the 1e-12 reference only where it is affordable
        rho, rho_half, rho_ref = _samples(res), _samples(r_half), _samples(r_ref)
        idx = [int(np.argmin(np.abs(res.t - t))) for t in res.summary["samples"]["t"]]
        wall = statistics.median(walls)
        rows.append({
            "plant": plant, "modes_per_link": N, "integrator": dataclasses.asdict(sc.integrator),
            "t": res.summary["samples"]["t"], "rho": rho.tolist(),
            "tip_deflection_m": res["tip_deflection"][idx].tolist(),
            "closure_error_at_2s_m": float(np.abs(res["closure_error"][-1, :2]).max()),
            "closure_error_max_m": res.summary["closure_error_max_m"],
            "wall_time_s_median": wall, "build_time_s_median": statistics.median(builds),
            "realtime_factor": sc.duration / wall,
            "half_tolerance_max_difference_m": float(np.abs(rho - rho_half)[:, :2].max()),
            "half_tolerance_max_difference_rad": float(np.abs(rho - rho_half)[:, 2].max()),
            "reference_max_error_m": float(np.abs(rho - rho_ref)[:, :2].max()),
            "reference_max_error_rad": float(np.abs(rho - rho_ref)[:, 2].max()),
            "derivative_evaluations": res.summary["num_derivative_evaluations"],
        })
    for r in rows:
        print(f"\n{r['plant']} plant, N = {r['modes_per_link']}: wall {r['wall_time_s_median']:.3f} s (build {r['build_time_s_median']:.3f} s), "
              f"RTF {r['realtime_factor']:.1f}, closure at 2 s {r['closure_error_at_2s_m']:.1e} m, "
              f"error vs RK5 1e-12: {r['reference_max_error_m']:.1e} m / {r['reference_max_error_rad']:.1e} rad, "
              f"half-tolerance difference {r['half_tolerance_max_difference_m']:.1e} m")
        for t, rho, tip in zip(r["t"], r["rho"], r["tip_deflection_m"]):
            print(f"  t = {t:.1f} s  rho = [{rho[0]:.7f}, {rho[1]:.7f}, {rho[2]:.7f}]  tips (mm) = {np.round(1e3 * np.array(tip), 4).tolist()}")
    t2 = next(r for r in rows if r["plant"] == "truth" and r["modes_per_link"] == 2)
    print(f"\ntarget (truth, N = 2): wall < {TARGET_WALL_S} s with pose error < {TARGET_POSE_ERR_M} m: "
          f"{'met' if t2['wall_time_s_median'] < TARGET_WALL_S and t2['reference_max_error_m'] < TARGET_POSE_ERR_M else 'MISSED'}")
    out = Path("build/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "s1.json").write_text(json.dumps(rows, indent=2))
    print(f"wrote {out / 's1.json'}")


if __name__ == "__main__":
    main()
