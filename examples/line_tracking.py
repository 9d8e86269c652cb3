"""Build the design plant, simulate the paper's line manoeuvre, and plot the tracking.

The scenario ``diagrams/x_translation_c050.yaml`` is the x-translation of
Section 6 (Figs. 8-11): the payload moves from [-0.6, 0.8, 0] to
[0, 0.8, 0] in 2 s under the passivity-based controller of eq. (54), with
C1 = 0.5 and mu = 0.8, on the design plant (rigid MultibodyPlant loop plus the
elastic modes of eq. 46), sampled sensors with noise. This script builds the
Drake Diagram, simulates it, prints the tracking errors and writes the
tracking figure (after the paper's Fig. 8).

    python examples/line_tracking.py [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) simulates 0.5 s instead of 4 s.
"""

import argparse
import os
import sys
from pathlib import Path

from drake_flexloop.experiments.guard import SimulationFailedError
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.plots import save
from drake_flexloop.plots.simulation_figures import tracking_figure


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1",
                        help="simulate 0.5 s only")
    args = parser.parse_args(argv)

    # 1. The scenario: a dataclass loaded from YAML (every field with its unit).
    sc = load_scenario("x_translation_c050")  # a name in diagrams/, or a path to any YAML file
    sc = apply_overrides(sc, plant="design", duration=0.5 if args.quick else None)

    # 2. The Diagram: trajectory -> controller (eq. 54) -> torque hold -> plant -> sensors -> mu-tip estimator.
    built = build_scenario(sc, compiled_loop=True)  # the loop as one compiled system, for speed
    print(f"diagram {built.diagram.get_name()!r}: {len(built.diagram.GetSystems())} subsystems, "
          f"{built.rig.N} modes per link")

    # 3. Simulate; the result holds every logged signal, sampled at sc.log_period.
    result = run_scenario(sc, built=built)
    s = result.summary
    print(f"simulated {s['sim_time_s']:g} s in {s['wall_time_s']:.2f} s wall")
    print(f"payload error: x-y rms {1000 * s['rms_error_m']:.1f} mm (max {1000 * s['max_error_m']:.1f} mm), "
          f"phi rms {s['rms_error_phi_rad']:.3f} rad")
    print(f"largest tip deflection {1000 * s['max_tip_deflection_m']:.1f} mm")
    rho, rho_d = result.signals["rho"], result.signals["rho_d"]  # (k, 3) arrays, [x, y, phi]
    print(f"final pose {rho[-1].round(4).tolist()} against desired {rho_d[-1].round(4).tolist()}")

    # 4. Plot (a matplotlib Figure, no pyplot needed) and save.
    path = save(tracking_figure(result), args.out / "line_tracking.png")
    print(f"wrote {path}")


if __name__ == "__main__":
    # A scenario the loader refuses, or a run that failed: one line and exit status 1, not a traceback.
    try:
        main()
    except (ValueError, SimulationFailedError) as err:
        sys.exit(f"{Path(__file__).name}: error: {err}")
