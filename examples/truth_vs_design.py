"""Swap in the truth plant and compare it with the design plant on the same manoeuvre.

The design plant is what the controller was designed on: a rigid
MultibodyPlant loop plus the elastic modes of eq. (46), linear in q_e. The
truth plant is the full nonlinear flexible loop of eq. (2) under the closure
constraint (1), integrated with Lilly-Orin (eqs. 10-12). Both expose the same
ports, so a scenario switches with one word: ``plant: truth`` in the YAML,
or ``apply_overrides(sc, plant="truth")``, which is what ``compare_plants``
does for each plant. The script runs the paper's x-translation (C1 = 0.5,
mu = 0.8) on both with the scenario's feedforward, prints the tracking
errors and how far apart the two payload paths are, and overlays them.
``drake-flexloop compare SCENARIO`` is the long version, with both
feedforwards.

    python examples/truth_vs_design.py [--scenario NAME] [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) simulates 0.5 s instead of 4 s.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.design_vs_truth import PLANTS, compare_plants, payload_gap
from drake_flexloop.experiments.guard import SimulationFailedError
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides
from drake_flexloop.plots import save
from drake_flexloop.plots.simulation_figures import tracking_comparison_figure


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="x_translation_c050", help="a name in diagrams/ or a YAML path")
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1")
    args = parser.parse_args(argv)

    sc = apply_overrides(load_scenario(args.scenario), duration=0.5 if args.quick else None)
    ff = sc.controller.feedforward
    runs = compare_plants(sc, feedforwards=(ff,))["runs"]
    results = {plant: runs[(plant, ff)] for plant in PLANTS}
    for plant, r in results.items():
        s = r.summary
        print(f"{plant:>6} plant: x-y error rms {1000 * s['rms_error_m']:6.2f} mm, "
              f"max {1000 * s['max_error_m']:6.2f} mm; phi rms {s['rms_error_phi_rad']:.4f} rad; "
              f"max tip deflection {1000 * s['max_tip_deflection_m']:.2f} mm; {s['wall_time_s']:.1f} s wall")

    # Both runs are logged at the same period; compare the payload paths sample by sample.
    d = results["design"]
    gap = payload_gap(d, results["truth"])
    print(f"truth - design payload position: rms {1000 * np.sqrt(np.mean(gap**2)):.2f} mm, "
          f"max {1000 * gap.max():.2f} mm (at t = {d.t[np.argmax(gap)]:.2f} s)")

    path = save(tracking_comparison_figure(results), args.out / "truth_vs_design.png")
    print(f"wrote {path}")


if __name__ == "__main__":
    # A scenario the loader refuses, or a run that failed: one line and exit status 1, not a traceback.
    try:
        main()
    except (ValueError, SimulationFailedError) as err:
        sys.exit(f"{Path(__file__).name}: error: {err}")
