"""Benchmark M1 (benchmarks/README.md): modal analysis, eq. (22), at the reference pose.

For N = 2, 10 and 40 clamped-free modes per link: build the rig once (its
time is reported apart), then time ``modal_analysis(rig)`` (inverse
kinematics, J_c and R of eqs. 14-16, M and K, the reduced eigenproblem of
eqs. 22 and 40) as the median of 20 runs after one warm-up run. Prints a
table with the first six frequencies and the median wall time, says whether
the 10 ms target at N = 10 is met, and writes the results to
``build/bench/m1.json``.

Accuracy evidence (benchmarks/README.md asks for some with every timing): the
relative residual of the full eigenproblem (22), max over modes of
``||K_zz z - omega^2 M_zz z|| / ||K_zz z||``, which checks that the reduced
problem solved by ``modal.py`` is (22); and the change of the first six
frequencies from N to the next N, which measures the discretisation error
(the clamped-free basis converges like 1/N; docs/convergence.md).

The target is a goal, not a gate: a missed target is reported, and the
script still exits 0 so that ``make bench`` runs every benchmark.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_HZ
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig

MODES_PER_LINK = (2, 10, 40)
RUNS = 20  # timed runs per N (median reported)
TARGET_N = 10
TARGET_MS = 10.0  # ms per analysis at N = 10
OUT = Path(__file__).resolve().parent.parent / "build" / "bench" / "m1.json"


def eigen_residual(ma) -> float:
    """max_alpha ||K_zz z - omega^2 M_zz z|| / ||K_zz z|| over the modes of (22)."""
    Kz = ma.K_zz @ ma.z_modes
    Mz = ma.M_zz @ ma.z_modes
    r = np.linalg.norm(Kz - Mz * ma.omega**2, axis=0) / np.linalg.norm(Kz, axis=0)
    return float(r.max())


def run_one(params, N: int) -> dict:
    t0 = time.perf_counter()
    rig = build_rig(params, modes_per_link=N)
    build_s = time.perf_counter() - t0
    ma = modal_analysis(rig)  # warm-up (caches, first-call imports)
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        ma = modal_analysis(rig)
        times.append(time.perf_counter() - t0)
    return {
        "modes_per_link": N,
        "n_elastic_modes": rig.n_e,
        "build_ms": 1e3 * build_s,
        "median_ms": 1e3 * statistics.median(times),
        "min_ms": 1e3 * min(times),
        "max_ms": 1e3 * max(times),
        "runs": RUNS,
        "frequencies_hz": [float(f) for f in ma.frequencies_hz[:6]],
        "nodal_quality": [float(j) for j in ma.nodal_quality[:6]],
        "lemma2_residual": float(ma.lemma2_residual),
        "eigen_residual_eq22": eigen_residual(ma),
    }


def main() -> int:
    params = load_rig()
    results = [run_one(params, N) for N in MODES_PER_LINK]
    target = next(r for r in results if r["modes_per_link"] == TARGET_N)
    met = target["median_ms"] <= TARGET_MS

    print(f"M1: modal analysis at rho = {list(params.reference_pose)}, clamped-free basis, "
          f"median of {RUNS} runs (rig build timed apart)")
    head = f"{'N':>3} {'N_e':>4} {'build ms':>9} {'median ms':>10} {'min..max ms':>14}  " + " ".join(
        f"{'f' + str(a + 1) + ' Hz':>8}" for a in range(6)) + f"  {'eig. res.':>9}"
    print(head)
    for r in results:
        print(f"{r['modes_per_link']:3d} {r['n_elastic_modes']:4d} {r['build_ms']:9.2f} {r['median_ms']:10.2f} "
              f"{r['min_ms']:6.2f}..{r['max_ms']:<6.2f}  "
              + " ".join(f"{f:8.3f}" for f in r["frequencies_hz"]) + f"  {r['eigen_residual_eq22']:9.1e}")
    print("Table 3 (paper, N = 10)" + " " * 23 + " ".join(f"{f:8.1f}" for f in PAPER_TABLE3_HZ))
    for a, b in zip(results, results[1:]):
        change = max(abs(fb - fa) / fb for fa, fb in zip(a["frequencies_hz"], b["frequencies_hz"]))
        print(f"largest relative change of f1..f6 from N = {a['modes_per_link']} to {b['modes_per_link']}: "
              f"{100 * change:.1f} %")
    print(f"target: {TARGET_MS:g} ms per analysis at N = {TARGET_N}: "
          f"{'met' if met else 'MISSED'} ({target['median_ms']:.2f} ms)")

    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({
        "benchmark": "M1",
        "target": {"modes_per_link": TARGET_N, "median_ms": TARGET_MS, "met": met},
        "paper_table3_hz": list(PAPER_TABLE3_HZ),
        "results": results,
        "environment": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
        },
    }, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {OUT.relative_to(Path.cwd()) if OUT.is_relative_to(Path.cwd()) else OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
