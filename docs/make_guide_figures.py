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
import shutil
import sys
import tempfile
from pathlib import Path

from drake_flexloop.cli import main
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig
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
    with tempfile.TemporaryDirectory() as tmp:
        # each command writes its own complete set into a fresh folder; the guide keeps the figures
        run("modes", "--out", str(Path(tmp) / "modes"))
        for f in sorted((Path(tmp) / "modes").glob("fig*.png")):
            shutil.copy2(f, OUT / f.name)
        for name in SCENARIOS:
            run("simulate", name, "--out", str(Path(tmp) / name))
            # keep only the figures the guide shows (the logs are large; the numbers are quoted in the guide)
            keep = {"fig8_tracking.png", "fig12_circle.png"}
            if name == SCENARIOS[0]:
                keep.add("fig9_joint_angles.png")
            (OUT / name).mkdir(parents=True, exist_ok=True)
            for f in (Path(tmp) / name).iterdir():
                if f.name in keep:
                    shutil.copy2(f, OUT / name / f.name)
            summary = json.loads((Path(tmp) / name / "summary.json").read_text())
            print(f"{name}: x-y RMS {1e3 * summary['rms_error_m']:.1f} mm, max {1e3 * summary['max_error_m']:.1f} mm; "
                  f"phi RMS {summary['rms_error_phi_rad']:.3f} rad, max {summary['max_error_phi_rad']:.3f} rad; "
                  f"final {1e3 * summary['final_error_m']:.1f} mm", file=sys.stderr)


if __name__ == "__main__":
    main_figures()
