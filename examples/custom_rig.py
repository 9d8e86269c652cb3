"""Define your own rig: edit a copy of models/testbed.yaml and rerun the modes.

Everything about the rig lives in one YAML file (units in its comments).
This script copies ``models/testbed.yaml``, lengthens link B1 from 0.406 m
to ``--link-length`` and scales the payload's mass, first and second moments
by ``--payload-scale`` (same mass centre, a heavier payload), loads the copy
with the strict loader (a bad value fails here, naming the field), and
compares the closed-loop frequencies and nodal qualities (eqs. 22, 55) of
the two rigs at the reference pose. A heavier payload makes the modes more
nearly nodal (Lemma 3: J_alpha falls), as in Fig. 5 of the paper.

To simulate with the new rig, point a scenario at it: ``model: path/to/my_rig.yaml``
in a copy of a ``diagrams/*.yaml`` file (relative paths are taken from the
repository root).

    python examples/custom_rig.py [--link-length L] [--payload-scale S] [--out DIR] [--quick]

``--quick`` (or DRAKE_FLEXLOOP_QUICK=1) uses 4 modes per link instead of 10.
"""

import argparse
import os
import sys
import re
from pathlib import Path

from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH, load_rig


def replace_once(text, pattern, new):
    """``text`` with the one match of the regular expression ``pattern`` replaced by ``new``."""
    out, n = re.subn(pattern, new, text, count=1, flags=re.MULTILINE)
    if n != 1:
        raise ValueError(f"pattern {pattern!r} not found in the model file")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--link-length", type=float, default=0.45, help="new length of link B1, m (was 0.406)")
    parser.add_argument("--payload-scale", type=float, default=2.0, help="factor on the payload's mass and moments")
    parser.add_argument("--out", type=Path, default=Path("build/examples"), help="output directory")
    parser.add_argument("--quick", action="store_true", default=os.environ.get("DRAKE_FLEXLOOP_QUICK") == "1")
    args = parser.parse_args(argv)
    N = 4 if args.quick else 10

    # 1. Copy the model file and edit the copy, keeping its comments.
    text = Path(DEFAULT_RIG_PATH).read_text()
    text = replace_once(text, r"^(\s+length:) 0\.406 ", rf"\g<1> {args.link_length:g} ")  # B1 link
    payload = load_rig().payload
    block = text.index("\npayload:")
    head, tail = text[:block], text[block:]
    for key, value in (("mass", payload.mass), ("first_moment", payload.first_moment),
                       ("second_moment", payload.second_moment)):
        tail = replace_once(tail, rf"^(\s+{key}:) \S+", rf"\g<1> {args.payload_scale * value:.6g}")
    path = args.out / "my_rig.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(head + tail)
    print(f"wrote {path}")

    # 2. Load both rigs (strict: unknown keys or out-of-range values raise ValueError naming the field).
    rigs = {"testbed": load_rig(), "my rig": load_rig(path)}
    p = rigs["my rig"]
    print(f"my rig: B1 link {p.bodies.B1.link.length} m (body {p.bodies.B1.length:.3f} m), "
          f"payload {p.payload.mass:g} kg")

    # 3. The modes of each at the reference pose, N modes per link.
    results = {name: modal_analysis(build_rig(params, modes_per_link=N)) for name, params in rigs.items()}
    print(f"\nclosed-loop modes at rho = {results['testbed'].rho.tolist()}, {N} modes per link")
    print(" mode  testbed (Hz)  J_alpha    my rig (Hz)  J_alpha")
    a, b = results["testbed"], results["my rig"]
    for k in range(6):
        print(f"{k + 1:5d}  {a.frequencies_hz[k]:11.3f}  {a.nodal_quality[k]:7.3f}  "
              f"{b.frequencies_hz[k]:12.3f}  {b.nodal_quality[k]:7.3f}")


if __name__ == "__main__":
    # A new value the strict loader refuses: one line and exit status 1, not a traceback.
    try:
        main()
    except ValueError as err:
        sys.exit(f"{Path(__file__).name}: error: {err}")
