"""Regenerate the figures of docs/guide.md (run from the repository root: python docs/make_guide_figures.py).

Every figure is drawn by the package through its command line, exactly as a
user would get it:

* ``guide/rig_reference_pose.png``: the labelled rig at the reference pose
  (:func:`drake_flexloop.plots.animation.rig_figure`);
* ``guide/table3.json``: ``drake-flexloop modes --json`` at 10 modes per link;
* ``guide/fig4..fig7``: ``drake-flexloop modes --out docs/guide``;
* ``guide/<scenario>/fig8_tracking.png`` (and ``fig9_joint_angles.png`` for C1 = 0.5),
  ``guide/circle/fig12_circle.png``: ``drake-flexloop simulate`` of the
  paper's x-translations (C1 = 0.5, 0.25, 0.75) and circle.

The HTML animation (3 MB) is not stored; ``drake-flexloop animate`` writes it.
"""

import contextlib
import io
import json
import sys
from pathlib import Path

from drake_flexloop.cli import main
from drake_flexloop.model.params import load_rig
from drake_flexloop.model.rig import build_rig
from drake_flexloop.plots import save
from drake_flexloop.plots.animation import rig_figure

HERE = Path(__file__).resolve().parent
OUT = HERE / "guide"
SCENARIOS = ("x_translation_c050", "x_translation_c025", "x_translation_c075", "circle")


def run(*argv):
    print("drake-flexloop", *argv, file=sys.stderr, flush=True)
    status = main(list(argv))
    if status:
        raise SystemExit(f"drake-flexloop {' '.join(argv)} exited with {status}")


def main_figures():
    OUT.mkdir(parents=True, exist_ok=True)
    rig = build_rig(load_rig(), modes_per_link=2)
    print(save(rig_figure(rig), OUT / "rig_reference_pose.png"))
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        run("modes", "--modes-per-link", "10", "--json")
    (OUT / "table3.json").write_text(json.dumps(json.loads(buf.getvalue()), indent=2) + "\n")
    run("modes", "--out", str(OUT))
    for name in SCENARIOS:
        run("simulate", name, "--out", str(OUT / name))
        # keep only the figures the guide shows (the logs are large; the numbers are quoted in the guide)
        keep = {"fig8_tracking.png", "fig12_circle.png"}
        if name == SCENARIOS[0]:
            keep.add("fig9_joint_angles.png")
        for f in (OUT / name).iterdir():
            if f.name not in keep:
                f.unlink()


if __name__ == "__main__":
    main_figures()
