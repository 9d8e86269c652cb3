"""Benchmark P1 (benchmarks/README.md): linearise with Drake and decide positive-realness.

At the reference pose, mu = 0.8, C1 = 0.5: Drake's ``Linearize`` of the
analysis diagram tau_hat -> rho_mu_dot (:mod:`drake_flexloop.analysis.analysis_diagram`),
its minimal realisation, and the positive-real verdict (the residue test,
the primary one), for the design plant (the benchmark's) and the truth
plant, at 2 and 10 modes per link. The diagram build is timed apart; each
stage is the median of RUNS runs after one warm-up. Also timed: all four
tests of :func:`drake_flexloop.analysis.positive_real.positive_real_tests` (residue, KYP
LMI, frequency sweep, index).

Accuracy evidence: the agreement of Drake's poles and residues with the
modal formula (29) (``compare_with_modal``), and the verdicts of the four
tests (they must agree).

Target: Linearize plus the verdict under 1 s at one configuration (10 modes
per link). A goal, not a gate: the script reports and exits 0. Writes
``build/bench/p1.json`` and the figure ``docs/passivity_p1_timing.png``.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from drake_flexloop.analysis.analysis_diagram import build_analysis_diagram, compare_with_modal, linearize_analysis
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.analysis.positive_real import positive_real_tests
from drake_flexloop.analysis.residue_test import residue_test
from drake_flexloop.model.rig import build_rig

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "bench" / "p1.json"
FIG = ROOT / "docs" / "passivity_p1_timing.png"
RUNS = 5
MODES = (2, 10)
PLANTS = ("design", "truth")
TARGET_S = 1.0


def run_one(params, plant: str, N: int) -> dict:
    rig = build_rig(params, modes_per_link=N)
    t0 = time.perf_counter()
    build_analysis_diagram(rig, plant, mu=0.8, C1=0.5)
    build_s = time.perf_counter() - t0
    linearize_analysis(rig, plant, mu=0.8, C1=0.5)  # warm-up
    lin_t, red_t, ver_t, all_t, tot_t = [], [], [], [], []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        lin = linearize_analysis(rig, plant, mu=0.8, C1=0.5)
        t1 = time.perf_counter()
        rt = residue_test(lin.model)
        t2 = time.perf_counter()
        rep = positive_real_tests(lin.model)
        t3 = time.perf_counter()
        lin_t.append(lin.timing["linearize"])
        red_t.append(lin.timing["minimal_realization"])
        ver_t.append(t2 - t1)
        tot_t.append((t1 - t0) - lin.timing["build"] + (t2 - t1))
        all_t.append(t3 - t2)
    cmp = compare_with_modal(lin)
    med = statistics.median
    return {
        "plant": plant, "modes_per_link": N, "states_linearized": lin.full.n_states,
        "states_minimal": lin.minimal.n_states, "build_s": build_s,
        "linearize_s": med(lin_t), "minimal_realization_s": med(red_t), "residue_verdict_s": med(ver_t),
        "linearize_plus_verdict_s": med(tot_t), "all_four_tests_s": med(all_t),
        "positive_real": bool(rt.positive_real), "verdicts": rep.verdicts, "verdicts_agree": rep.agree,
        "linearize_vs_modal_max_rel_err": cmp["max_rel_err"],
        "pole_max_rel_err": cmp["pole_max_rel_err"], "residue_max_err_rel": cmp["residue_max_err_rel"],
    }


def figure(rows):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_flexloop.plots import save
    from drake_flexloop.plots.passivity_figures import PASSIVITY_DPI

    labels = [f"{r['plant']}\nN = {r['modes_per_link']}\n({r['states_linearized']} -> {r['states_minimal']})" for r in rows]
    parts = [("linearize_s", "Drake Linearize"), ("minimal_realization_s", "minimal realisation"),
             ("residue_verdict_s", "residue verdict")]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    for key, name in parts:
        v = np.array([r[key] for r in rows])
        ax.bar(x, v, 0.5, bottom=bottom, label=name)
        bottom += v
    ax.plot(x, [r["all_four_tests_s"] + r["linearize_s"] + r["minimal_realization_s"] for r in rows], "k_", ms=30,
            mew=2, label="... + all four tests")
    ax.axhline(TARGET_S, color="C3", ls="--", lw=0.8, label="P1 target 1 s")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("wall time (s), median of %d" % RUNS)
    ax.set_title("P1: Linearize tau_hat -> rhodot_mu and decide positive-realness (mu 0.8, C1 0.5, reference pose)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, FIG, dpi=PASSIVITY_DPI)


def main() -> int:
    params = load_rig()
    rows = [run_one(params, p, N) for p in PLANTS for N in MODES]
    print(f"{'plant':<7} {'N':>3} {'states':>9} {'build':>7} {'Linearize':>9} {'minreal':>8} {'verdict':>8} "
          f"{'lin+verd':>8} {'4 tests':>8}  PR     eq.(29) err")
    for r in rows:
        print(f"{r['plant']:<7} {r['modes_per_link']:>3} {r['states_linearized']:>4}->{r['states_minimal']:<4}"
              f"{r['build_s']:7.3f} {r['linearize_s']:9.3f} {r['minimal_realization_s']:8.3f} "
              f"{r['residue_verdict_s']:8.4f} {r['linearize_plus_verdict_s']:8.3f} {r['all_four_tests_s']:8.3f}  "
              f"{str(r['positive_real']):<6} {r['linearize_vs_modal_max_rel_err']:.1e}")
    for r in rows:
        if r["modes_per_link"] == 10:
            ok = r["linearize_plus_verdict_s"] < TARGET_S
            print(f"P1 target (< {TARGET_S:g} s, {r['plant']} plant, N = 10): "
                  f"{r['linearize_plus_verdict_s']:.3f} s -> {'met' if ok else 'MISSED'}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"machine": platform.platform(), "cpus": os.cpu_count(), "runs": RUNS, "rows": rows},
                              indent=2), encoding="utf-8")
    figure(rows)
    print(f"wrote {OUT.relative_to(ROOT)} and {FIG.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
