"""Compute the closed-loop modes at a payload pose of your choosing and plot one mode shape.

Eq. (22) of the paper: the loop linearised at rest at a pose rho (rigid
inverse kinematics, links straight), its null-space coordinates z = col{theta_1,
q_e} (eq. 16), and the eigenproblem -omega^2 M_zz z + K_zz z = 0. Printed
per mode: frequency and the payload nodal quality J_alpha of eq. (55) (zero
for a mode with a node at the payload). The figure shows the rig undeformed
and displaced in the chosen mode, drawn from the package's polylines.

    python examples/mode_shape.py [--rho X Y PHI] [--mode K] [--modes-per-link N] [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) uses 4 modes per link instead of 10.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from drake_flexloop.analysis.modal_sweeps import mode_shape_data
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import BODY_NAMES, build_rig
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.plots import save


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rho", nargs=3, type=float, default=[-0.2, 0.65, 0.1], metavar=("X", "Y", "PHI"),
                        help="payload pose, m, m, rad (default: -0.2 0.65 0.1)")
    parser.add_argument("--mode", type=int, default=1, help="mode to draw, from 1 (default 1)")
    parser.add_argument("--modes-per-link", type=int, default=None, help="assumed modes per link (default 10)")
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1")
    args = parser.parse_args(argv)
    N = args.modes_per_link or (4 if args.quick else 10)

    # The rig: models/testbed.yaml compiled with N clamped-free modes per link.
    rig = build_rig(load_rig(), modes_per_link=N)
    ma = modal_analysis(rig, np.array(args.rho))  # eq. (22) at rho; raises for unreachable poses
    print(f"rho = {args.rho} (m, m, rad), {N} modes per link, {rig.n_e} elastic modes")
    print(" mode   f (Hz)   J_alpha (eq. 55)")
    for a in range(6):
        print(f"{a + 1:5d} {ma.frequencies_hz[a]:8.3f}   {ma.nodal_quality[a]:.3f}")

    # One mode shape: linearised displacement field of the rig in mode K.
    if not 1 <= args.mode <= len(ma.frequencies_hz):
        parser.error(f"--mode {args.mode} is out of range; valid: 1 to {len(ma.frequencies_hz)} (the loop's modes)")
    k = args.mode - 1
    data = mode_shape_data(ma, n_modes=k + 1, max_displacement=0.08)
    fig = Figure(figsize=(6.0, 5.5), layout="constrained")
    ax = fig.add_subplot()
    for pts in data["undeformed"]:
        ax.plot(pts[:, 0], pts[:, 1], color="0.75", lw=3)
    for name, pts in zip(BODY_NAMES, data["deformed"][k]):
        ax.plot(pts[:, 0], pts[:, 1], lw=2, label=name)
    ax.plot(*data["ground_joints"].T, "k^", ms=9)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize="small")
    ax.set_title(f"mode {args.mode}: {ma.frequencies_hz[k]:.2f} Hz, J_alpha = {ma.nodal_quality[k]:.3f}")
    path = save(fig, args.out / f"mode_shape_{args.mode}.png")
    print(f"wrote {path}")


if __name__ == "__main__":
    # An unreachable pose or a bad mode count: one line and exit status 1, not a traceback.
    try:
        main()
    except ValueError as err:
        sys.exit(f"{Path(__file__).name}: error: {err}")
