"""Linearise the rig with Drake and compute the passivity index of tau_hat -> rhodot_mu against mu.

Section 3 of the paper: with the load-sharing torques of eq. (28) and the
mu-tip output of eq. (7), the map G(s) from tau_hat to rhodot_mu (eq. 29)
is positive real, hence passive, for every mu < 1 only if every mode has a
node at the payload (Lemma 1). This script builds the analysis diagram
(plant between the load-sharing map and the mu-tip rate), linearises it at
rest at the reference pose with Drake's ``Linearize``, reduces it to a
minimal realisation and computes the passivity index

    nu = (1/2) min_w lambda_min(G(jw) + G^H(jw))

(negative: a shortage of passivity) for a range of mu, on the truth plant
(the full flexible loop, nearly but not exactly nodal) and on the design
plant (whose residues are symmetric by construction). A little structural
damping zeta_s makes nu finite: without it, a lossless mode with a
non-symmetric residue gives nu = -inf.

    python examples/passivity_vs_mu.py [--zeta-s Z] [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) uses 4 values of mu instead of 11.
"""

import argparse
import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from drake_flexloop.analysis.analysis_diagram import linearize_analysis
from drake_flexloop.analysis.positive_real import passivity_index
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.plots import save


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--zeta-s", type=float, default=0.02, help="modal damping ratio (default 0.02)")
    parser.add_argument("--C1", type=float, default=0.5, help="load-sharing parameter (default 0.5)")
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1")
    args = parser.parse_args(argv)
    mus = np.array([0.0, 0.5, 0.8, 0.95]) if args.quick else np.r_[np.arange(0.0, 0.91, 0.1), 0.95]

    rig = build_rig(load_rig(), modes_per_link=2)  # the simulation model: 2 modes per link
    nu = {"truth": [], "design": []}
    print(f"zeta_s = {args.zeta_s}, C1 = {args.C1}, reference pose {rig.reference_pose.tolist()}")
    print("   mu   nu truth     at (Hz)   nu design")
    for mu in mus:
        row = {}
        for plant in ("truth", "design"):
            # Drake's Linearize of tau_hat -> rho_mu_dot, reduced to a minimal realisation, plus zeta_s.
            lin = linearize_analysis(rig, plant, mu=float(mu), C1=args.C1, zeta_s=args.zeta_s)
            row[plant] = passivity_index(lin.model, confirm=False)  # confirm=True adds the KYP LMI check
            nu[plant].append(row[plant].nu)
        f = row["truth"].frequency_hz
        print(f"{mu:5.2f}  {row['truth'].nu:+.3e}  {'   -   ' if f is None else f'{f:7.3f}'}  "
              f"{row['design'].nu:+.3e}")

    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(mus, nu["truth"], "o-", label="truth plant (full flexible loop)")
    ax.plot(mus, nu["design"], "s--", label="design plant (eq. 46)")
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xlabel("mu (eq. 7)")
    ax.set_ylabel("passivity index nu (SI units)")
    ax.set_title(f"tau_hat -> rhodot_mu at the reference pose, zeta_s = {args.zeta_s:g}")
    ax.grid(True, alpha=0.3)
    ax.legend()
    path = save(fig, args.out / "passivity_vs_mu.png")
    print(f"wrote {path}")


if __name__ == "__main__":
    # A C1 or zeta_s out of range: one line and exit status 1, not a traceback.
    try:
        main()
    except ValueError as err:
        sys.exit(f"{Path(__file__).name}: error: {err}")
