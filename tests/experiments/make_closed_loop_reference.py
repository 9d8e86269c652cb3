"""Write tests/experiments/data/closed_loop_reference.npz: the closed loop's trajectories before the speed work.

The regression test ``test_closed_loop_reference.py`` compares today's
diagrams against this file. It was written once, from the package as it
was before the closed-loop diagram was optimised (commit a5b17b0, with
this script copied into that checkout). Rerunning it on today's code would
compare the code with itself: rerun it only when a change of the physics is
meant to move the trajectories, and say so in the commit.

Cases: L1 (x_translation_c050, to 1.5 s) and the circle (to 2 s), at 2 and 4
modes per link, on the design and the truth plant, with ideal and with the
1 ms sampled sensors (seed 1). At 4 modes per link the fixed RK3 step is
0.25 ms (the fastest mode, 794 Hz, needs h < 0.35 ms).

A sampled run is chaotic at the rounding level (the encoder quantisation
turns a 1e-16 difference into a count now and then), so for each sampled
case the file also holds the summaries of the same run started 1, 2 and
3e-15 m to either side in x (``{case}/summary_spread``, 6 rows): the
spread that rounding alone gives the reference code.

Run: python tests/experiments/make_closed_loop_reference.py
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

#: (name, scenario, duration in s)
MANOEUVRES = (("l1", "x_translation_c050", 1.5), ("circle", "circle", 2.0))
#: Offsets of the start pose in x, m, for the rounding spread of the sampled cases.
SPREAD_OFFSETS = (1e-15, -1e-15, 2e-15, -2e-15, 3e-15, -3e-15)
#: Fixed RK3 step per modes per link, s.
STEP = {2: 1.0e-3, 4: 2.5e-4}
SIGNALS = ("rho", "theta", "q_e", "tau", "rho_mu")
SUMMARY = ("rms_error_m", "max_error_m", "rms_error_phi_rad", "max_error_phi_rad", "max_tip_deflection_m")


def case_scenario(manoeuvre: str, N: int, plant: str, sensors: str):
    """The scenario of one reference case."""
    scenario, duration = {m: (s, d) for m, s, d in MANOEUVRES}[manoeuvre]
    sc = apply_overrides(load_scenario(scenario), plant=plant, sensors=sensors, modes_per_link=N, duration=duration)
    return dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, max_step_size=STEP[N]))


def cases():
    """Keys ``(manoeuvre, N, plant, sensors)`` of every reference case."""
    return [(m, N, p, s) for m, _, _ in MANOEUVRES for N in (2, 4) for p in ("design", "truth")
            for s in ("ideal", "sampled")]


def key(case) -> str:
    m, N, p, s = case
    return f"{m}_N{N}_{p}_{s}"


def offset_scenario(sc, dx: float):
    """``sc`` started ``dx`` m from its manoeuvre's first pose in x."""
    rho0 = np.array(build_scenario(sc).manoeuvre.eval(0.0)[0], dtype=float)
    rho0[0] += dx
    return dataclasses.replace(sc, initial_pose=tuple(rho0.tolist()))


def main() -> None:
    out = {}
    for case in cases():
        print(key(case), file=sys.stderr, flush=True)
        res = run_scenario(case_scenario(*case))
        k = key(case)
        out[f"{k}/t"] = res.t
        for name in SIGNALS:
            out[f"{k}/{name}"] = res[name]
        out[f"{k}/summary"] = np.array([res.summary[n] for n in SUMMARY])
        if case[3] == "sampled":
            rows = []
            for dx in SPREAD_OFFSETS:
                r = run_scenario(offset_scenario(case_scenario(*case), dx))
                rows.append([r.summary[n] for n in SUMMARY])
            out[f"{k}/summary_spread"] = np.array(rows)
    path = Path(__file__).parent / "data" / "closed_loop_reference.npz"
    path.parent.mkdir(exist_ok=True)
    np.savez_compressed(path, **out)
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
