"""Benchmark SW (benchmarks/README.md): sweeps on the embedded Dask cluster.

1. ``sweeps/passivity_10k.yaml`` (10,000 passivity points, N = 2, mu x the
   payload's x-y workspace) as ``drake-flexloop sweep`` runs it: an embedded
   cluster of 2 worker processes started by the run, the table written at
   the end. One run: its wall time (target < 300 s), points per second, and
   the points' own median time.
2. Parallel efficiency at 2 workers against 1, in one run: the first
   ``--subset`` points of the same sweep on an open cluster of 1 worker and
   on one of 2 (clusters started beforehand, their start-up timed apart),
   alternately (the order swapped every repeat), ``--repeats`` times, each
   into a fresh folder. Efficiency = T1 / (2 T2), the median of the paired
   ratios (target >= 0.8).
3. Scheduling overhead per point, from the same 2-worker runs: (T2 x 2 -
   the points' own wall times) / points: what a point costs beyond its own
   computation (batching, the scheduler, moving rows, writing the parts and
   the table, a worker's idle tail). Reported in ms and as a fraction of a
   20 ms point (target <= 10 %, i.e. <= 2 ms per point).
4. ``sweeps/monte_carlo_l1.yaml`` (200 L1 runs on the truth plant, 1 ms
   sensors, noise seeds, +/-5 % payload mass and EI): wall time on 2 workers
   and the distribution of the RMS error (median, 5th and 95th percentiles),
   and its figure to build/bench/monte_carlo_l1.png (``--no-monte-carlo``
   skips it).

Run: .venv/bin/python benchmarks/bench_sweeps.py [--quick] [--no-map] [--no-monte-carlo]  (or make bench)
Writes build/bench/sweeps.json.
"""

import argparse
import contextlib
import json
import logging
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drake_flexloop.parallel import dask_session
from drake_flexloop.plots import save
from drake_flexloop.plots.sweep_figures import SWEEP_DPI, SWEEP_FIGURES
from drake_flexloop.sweeps.runner import run_sweep
from drake_flexloop.sweeps.spec import load_sweep

TARGET_10K_S = 300.0
TARGET_EFFICIENCY = 0.8
TARGET_OVERHEAD_FRACTION = 0.10
REFERENCE_POINT_S = 0.020
OUT = Path("build/bench")


def _subset(sweep, n):
    """The sweep with only its first n points (same settings, same ids)."""
    import dataclasses

    return dataclasses.replace(sweep, points=sweep.points[:n], name=f"{sweep.name}_first_{n}")


def _quiet() -> None:
    """Dask's INFO lines (clusters closing) off: the bench prints its own figures."""
    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.core",
                 "distributed.worker"):
        logging.getLogger(name).setLevel(logging.ERROR)


def _cluster(stack: contextlib.ExitStack, n: int):
    """An embedded cluster of n workers as the sweeps open it (drake_flexloop.parallel), closed with ``stack``:
    its client and its start-up time (s)."""
    t0 = time.perf_counter()
    client, _ = stack.enter_context(dask_session(workers=n))
    return client, time.perf_counter() - t0


def _timed(sweep, client, root: Path, tag: str):
    out = Path(tempfile.mkdtemp(prefix=f"{tag}-", dir=root))
    t0 = time.perf_counter()
    table = run_sweep(sweep, out, client=client, progress=False)
    return time.perf_counter() - t0, table


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a 1,000-point map instead of 10,000, fewer repeats")
    ap.add_argument("--subset", type=int, default=1000, help="points of the efficiency runs (default 1000)")
    ap.add_argument("--repeats", type=int, default=5, help="paired 1- and 2-worker runs (default 5)")
    ap.add_argument("--no-map", action="store_true", help="skip the 10,000-point map")
    ap.add_argument("--no-monte-carlo", action="store_true", help="skip the Monte Carlo of L1")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    _quiet()
    root = Path(tempfile.mkdtemp(prefix="bench-sweeps-"))
    try:
        return _bench(args, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _bench(args, root: Path) -> int:
    result = {}
    sweep = load_sweep("passivity_10k")
    big = _subset(sweep, 1000) if args.quick else sweep
    repeats = 1 if args.quick else args.repeats

    # 2 and 3: efficiency and overhead on open clusters
    sub = _subset(sweep, args.subset)
    with contextlib.ExitStack() as stack:
        k1, start1 = _cluster(stack, 1)
        k2, start2 = _cluster(stack, 2)
        _timed(_subset(sweep, 20), k1, root, "warm1")  # imports and first compilations on each worker
        _timed(_subset(sweep, 40), k2, root, "warm2")
        t1s, t2s, ratios, overheads, point_s = [], [], [], [], []
        for r in range(repeats):
            if r % 2 == 0:  # the order alternates, so that a drift of the machine's load hits both alike
                t1, _ = _timed(sub, k1, root, "w1")
                t2, table = _timed(sub, k2, root, "w2")
            else:
                t2, table = _timed(sub, k2, root, "w2")
                t1, _ = _timed(sub, k1, root, "w1")
            own = float(table["wall_time_s"].sum())
            t1s.append(t1)
            t2s.append(t2)
            ratios.append(t1 / (2.0 * t2))
            overheads.append((2.0 * t2 - own) / len(table))
            point_s.append(float(table["wall_time_s"].median()))
            print(f"efficiency run {r + 1}/{repeats}: 1 worker {t1:.1f} s, 2 workers {t2:.1f} s, "
                  f"efficiency {ratios[-1]:.3f}, overhead {1e3 * overheads[-1]:.2f} ms/point", flush=True)
    eff = statistics.median(ratios)
    ovh = statistics.median(overheads)
    result["efficiency"] = {
        "points": len(sub.points), "repeats": repeats, "t1_s": t1s, "t2_s": t2s, "paired_efficiency": ratios,
        "efficiency_median": eff, "target": TARGET_EFFICIENCY, "met": eff >= TARGET_EFFICIENCY,
        "cluster_start_s": {"1": start1, "2": start2},
    }
    result["overhead"] = {
        "per_point_s": overheads, "median_per_point_s": ovh, "point_median_s": statistics.median(point_s),
        "fraction_of_20ms_point": ovh / REFERENCE_POINT_S, "target_fraction": TARGET_OVERHEAD_FRACTION,
        "met": ovh / REFERENCE_POINT_S <= TARGET_OVERHEAD_FRACTION,
    }

    # 1: the 10k map as the command runs it (its own embedded cluster)
    if args.no_map:
        return _report(result)
    t0 = time.perf_counter()
    table = run_sweep(big, root / "map", workers=2, progress=True)
    wall = time.perf_counter() - t0
    counts = table["status"].value_counts().to_dict()
    save(SWEEP_FIGURES["nu_workspace"](table), OUT / "passivity_10k.png", dpi=SWEEP_DPI)
    target = TARGET_10K_S * len(big.points) / 10_000
    result["passivity_10k"] = {
        "points": len(big.points), "wall_time_s": wall, "points_per_s": len(big.points) / wall,
        "point_median_s": float(table["wall_time_s"].median()), "status": counts,
        "target_s": target, "met": wall < target,
    }
    print(f"passivity map: {len(big.points)} points in {wall:.1f} s ({len(big.points) / wall:.1f} points/s), "
          f"target < {target:.0f} s", flush=True)

    # 4: the Monte Carlo of L1
    if not args.no_monte_carlo:
        mc = load_sweep("monte_carlo_l1")
        if args.quick:
            mc = _subset(mc, 20)
        t0 = time.perf_counter()
        table = run_sweep(mc, root / "mc", workers=2, progress=True)
        wall = time.perf_counter() - t0
        ok = table[table["status"] == "ok"]
        rms = 1e3 * ok["rms_error_m"].to_numpy(dtype=float)
        save(SWEEP_FIGURES["monte_carlo"](table), OUT / "monte_carlo_l1.png", dpi=SWEEP_DPI)
        result["monte_carlo_l1"] = {
            "runs": len(table), "wall_time_s": wall, "status": table["status"].value_counts().to_dict(),
            "rms_error_mm": {"median": float(np.median(rms)), "p5": float(np.percentile(rms, 5)),
                             "p95": float(np.percentile(rms, 95)), "min": float(rms.min()), "max": float(rms.max())},
            "nu_median": float(ok["nu"].median()) if "nu" in ok else None,
            "run_median_s": float(ok["sim_wall_time_s"].median()),
        }
        print(f"Monte Carlo: {len(table)} runs in {wall:.1f} s, RMS error median {np.median(rms):.3f} mm "
              f"(5-95 %: {np.percentile(rms, 5):.3f} to {np.percentile(rms, 95):.3f})", flush=True)

    return _report(result)


def _report(result: dict) -> int:
    (OUT / "sweeps.json").write_text(json.dumps(result, indent=1))
    e, o = result["efficiency"], result["overhead"]
    m = result.get("passivity_10k")
    mtext = (f"10k map {m['wall_time_s']:.1f} s (target < {m['target_s']:.0f} s: {'met' if m['met'] else 'MISSED'}); "
             if m else "")
    print(f"SW: {mtext}"
          f"efficiency {e['efficiency_median']:.3f} (target >= {TARGET_EFFICIENCY}: {'met' if e['met'] else 'MISSED'}); "
          f"overhead {1e3 * o['median_per_point_s']:.2f} ms/point = {100 * o['fraction_of_20ms_point']:.1f} % of "
          f"a 20 ms point (target <= 10 %: {'met' if o['met'] else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
