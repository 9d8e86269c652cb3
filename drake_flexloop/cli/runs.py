"""The commands that run a scenario: ``simulate`` (logs, summary and Figs. 8-12), ``animate`` (an HTML
animation), ``compare`` (the design and the truth plant with both feedforwards) and ``compile`` (the kernels
into numba's cache)."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

from drake_flexloop.cli.common import (_C1, _MU, _POSITIVE_DURATION, ESTIMATOR_CHOICES, ESTIMATOR_HELP,
                                       FEEDFORWARD_CHOICES, FEEDFORWARD_HELP, N_LIMIT_REASON, PROG,
                                       REFERENCE_CHOICES, REFERENCE_HELP, CliError, _float_in, _int_in,
                                       provenance_of)
from drake_flexloop.cli.inputs import (_initial_pose_field, _load_scenario, _run, _scenario_basis,
                                       _scenario_file)
from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.outputs import (FileBatch, OutputSet, check_out_file, check_out_folder, display_path,
                                    json_ready, writing)

__all__ = ["SIMULATE_FIGURES", "MAX_FPS", "cmd_simulate", "cmd_animate", "cmd_compare", "cmd_compile"]

#: Figure files of ``simulate``, by manoeuvre (the paper's figure numbers for
#: line and circle; Figs. 8, 10 and 11 differ only in C1, so one file name).
SIMULATE_FIGURES = {
    "line": {"tracking": "fig8_tracking.png", "joint_angles": "fig9_joint_angles.png"},
    "circle": {"circle": "fig12_circle.png"},
    "torque_pulse": {"torque_pulse": "torque_pulse_response.png"},
}
#: Largest ``--fps`` of ``animate``: every frame is stored in the page (about 1.5 kB per frame and second).
MAX_FPS = 240.0
#: Largest ``--exaggerate`` of ``animate``.
MAX_EXAGGERATION = 1000.0
#: Flags of ``simulate`` that only a closed loop uses: refused on the open-loop torque pulse.
CLOSED_LOOP_FLAGS = {"mu": "--mu", "C1": "--C1", "feedforward": "--feedforward", "reference": "--reference",
                     "sensors": "--sensors", "no_noise": "--no-noise", "estimator": "--estimator"}


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------


def _add_simulate_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a scenario of diagrams/: logs, summary and Figs. 8-12",
        description=(
            "Simulates a scenario (a name in diagrams/ or a YAML path) with Drake: the passivity-based "
            "closed loop of eq. (54) on the line or circle of Section 6, or an open-loop torque pulse. "
            "Flags override the scenario file. Writes <name>.npz (t, every logged signal, the summary, "
            "the scenario and the provenance as JSON), summary.json and the figures after the paper's "
            "Figs. 8-12 into --out, replacing the folder's previous set as a whole; progress on stderr."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="scenario name in diagrams/ (e.g. x_translation_c050, circle) or a YAML file path")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output folder, replaced as a whole (default: build/<scenario name>)")
    p.add_argument("--json", action="store_true",
                   help="print the summary and the files written as one JSON object on stdout, nothing else")
    p.add_argument("--no-noise", action="store_true",
                   help="sensor noise off (the sampling and quantisation of --sensors sampled stay); closed loop only")
    p.add_argument("--sensors", choices=("ideal", "sampled"), default=None,
                   help="ideal: true states; sampled: encoders and strain gauges at the sample period; closed loop only")
    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES, default=None,
                   help=ESTIMATOR_HELP + " (--sensors ideal only); default: the scenario's; closed loop only")
    p.add_argument("--feedforward", choices=FEEDFORWARD_CHOICES, default=None,
                   help=FEEDFORWARD_HELP + "; closed loop only")
    p.add_argument("--reference", choices=REFERENCE_CHOICES, default=None, help=REFERENCE_HELP + "; closed loop only")
    p.add_argument("--plant", choices=("design", "truth"), default=None,
                   help="design: rigid loop plus eq. (46); truth: the full flexible loop")
    p.add_argument("--model", metavar="PATH", type=Path, default=None,
                   help="rig parameter file replacing the scenario's (e.g. models/testbed.yaml, the paper's rig "
                        "without the high-frequency physics of models/rig.yaml)")
    p.add_argument("--modes-per-link", metavar="N", type=_int_in(0, MAX_MODES_PER_LINK, reason=N_LIMIT_REASON),
                   default=None, help="assumed modes per link, 0 to %d (0: rigid rig; default: the scenario's)"
                   % MAX_MODES_PER_LINK)
    p.add_argument("--basis", metavar="NAME", default=None,
                   help="assumed-mode basis (default: the scenario's, else the model file's)")
    p.add_argument("--C1", metavar="C1", type=_C1, default=None,
                   help="load share of arm 1 in (0, 1), C2 = 1 - C1 (default: the scenario's); closed loop only")
    p.add_argument("--mu", metavar="MU", type=_MU, default=None,
                   help="mu-tip parameter in [0, 1], eq. (7) (default: the scenario's); closed loop only")
    p.add_argument("--duration", metavar="T", type=_POSITIVE_DURATION, default=None,
                   help="simulated time in s (default: the scenario's); later sample_times are dropped")
    p.add_argument("--no-figures", action="store_true", help="write the logs and summary only (no figures in the set)")
    p.set_defaults(func=cmd_simulate)


#: The comment that ends an HTML page ``animate`` writes: what proves the file its own (and so one that a
#: later ``simulate`` into the folder may replace).
ANIMATE_MARK = "<!-- written by drake-flexloop animate -->"


def _animate_wrote(path: Path) -> bool:
    """Whether the file ``path`` is a page ``animate`` wrote (it ends with :data:`ANIMATE_MARK`)."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.fstat(f.fileno()).st_size - 256))
            return ANIMATE_MARK.encode() in f.read()
    except OSError:
        return False


def _simulate_set_files(folder: Path) -> set[str]:
    """The files of the ``simulate`` set in ``folder``, as its ``summary.json`` lists them (its ``outputs``,
    the provenance naming ``simulate``): none if there is no such record."""
    try:
        summary = json.loads((Path(folder) / "summary.json").read_text(encoding="utf-8"))
        if summary["provenance"]["command"] != "simulate":
            return set()
        return {Path(str(name)).name for name in summary["outputs"]} | {"summary.json"}
    except (OSError, ValueError, KeyError, TypeError):
        return set()


def _simulate_owns(folder: Path):
    """What ``simulate`` may replace in ``folder``: the files its earlier set there records as its own
    (:func:`_simulate_set_files`) and a page ``animate`` wrote; anything else (a user's ``.npz`` among it) is
    not its own, and the folder is refused."""
    own = _simulate_set_files(folder)

    def owns(name: str) -> bool:
        return name in own or (name == "animation.html" and _animate_wrote(Path(folder) / name))

    return owns


def _refuse_unused_flags(args: argparse.Namespace, sc, flags: dict[str, str]) -> None:
    """CliError naming the first flag of ``flags`` given for an open-loop torque pulse, which would ignore it."""
    if sc.manoeuvre != "torque_pulse":
        return
    for dest, flag in flags.items():
        value = getattr(args, dest, None)
        if value is not None and value is not False:
            raise CliError(
                f"{flag}: scenario {sc.name!r} is an open-loop torque pulse (manoeuvre: torque_pulse), which has no "
                f"controller, sensors, estimator or noise, so {flag} would be ignored; valid: omit {flag}"
            )


def _load_simulate_scenario(args: argparse.Namespace):
    """The scenario of ``args.scenario`` with the command-line overrides applied."""
    sc = _load_scenario(args.scenario)
    _refuse_unused_flags(args, sc, CLOSED_LOOP_FLAGS)
    return _load_scenario(
        args.scenario, plant=args.plant, sensors=args.sensors, noise=False if args.no_noise else None,
        feedforward=args.feedforward, modes_per_link=args.modes_per_link, basis=args.basis,
        C1=args.C1, mu=args.mu, duration=args.duration, estimator=args.estimator, model=args.model,
        reference=args.reference,
    )


def _write_simulation_figures(result, sc, outset) -> list[str]:
    """The figures of the scenario's manoeuvre (:data:`SIMULATE_FIGURES`) in the set; their names."""
    from drake_flexloop.plots import save
    from drake_flexloop.plots import simulation_figures as sim_figures

    draw = {
        "tracking": sim_figures.tracking_figure,
        "joint_angles": sim_figures.joint_angles_figure,
        "circle": sim_figures.circle_figure,
        "torque_pulse": sim_figures.torque_pulse_figure,
    }
    names = []
    for kind, name in SIMULATE_FIGURES[sc.manoeuvre].items():
        save(draw[kind](result), outset.path(name))
        names.append(name)
    return names


def cmd_simulate(args: argparse.Namespace) -> int:
    """``simulate``: run a scenario; write logs, ``summary.json`` and figures into ``--out`` as one set."""
    from drake_flexloop.experiments import simulation
    from drake_flexloop.experiments.simulation_report import summary_text, write_logs

    sc = _load_simulate_scenario(args)
    _scenario_basis(args, sc)
    out = Path("build") / sc.name if args.out is None else args.out
    check_out_folder(out, "simulate", owns=_simulate_owns(out))
    # With --json, stdout carries the JSON object only: anything the library prints goes to stderr.
    quiet = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    with quiet:
        built = _run(args.scenario, lambda: simulation.build_scenario(sc, compiled_loop=True),
                     pose=_initial_pose_field(sc))
        result = _run(args.scenario, lambda: simulation.run_scenario(sc, progress=True, built=built),
                      pose=_initial_pose_field(sc))
        summary = dict(result.summary)
        summary.setdefault("seed", int(sc.seed))
        summary.setdefault("status", "ok")
        result.summary = summary
        record = provenance_of(args, scenario=sc, scenario_file=_scenario_file(args.scenario))
        names = [f"{sc.name}.npz"]
        with writing(out), OutputSet(out) as outset:
            write_logs(result, sc, outset.path(names[0]), record)
            if not args.no_figures:
                names += _write_simulation_figures(result, sc, outset)
            names.append("summary.json")
            report = json_ready(dict(summary, outputs=[display_path(outset.final(n)) for n in names],
                                     provenance=record))
            text = json.dumps(report, indent=2, allow_nan=False)
            outset.path("summary.json").write_text(text + "\n", encoding="utf-8")
            outset.commit()
    if args.json:
        print(text)
        return 0
    print(summary_text(summary, command=f"{PROG} simulate"))
    for name in names:
        print(f"wrote {display_path(outset.final(name))}")
    return 0


# ---------------------------------------------------------------------------
# animate
# ---------------------------------------------------------------------------


def _add_animate_parser(sub) -> None:
    from drake_flexloop.plots.animation import DEFAULT_EXAGGERATION, DEFAULT_FPS

    p = sub.add_parser(
        "animate",
        help="simulate a scenario and write a standalone HTML animation of the rig",
        description=(
            "Simulates a scenario of diagrams/ (a name or a YAML path) and writes one HTML file that "
            "animates the run with Drake's Meshcat recording: base, rotors, stators, the links deformed "
            "by q_e, the payload and the desired payload pose. The file needs no network to display; "
            "Meshcat's server listens on localhost only and is shut down before the command exits."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="scenario name in diagrams/ (e.g. x_translation_c050, circle) or a YAML file path")
    p.add_argument("--plant", choices=("design", "truth"), default=None,
                   help="design: rigid loop plus eq. (46); truth: the full flexible loop (default: the scenario's)")
    p.add_argument("--out", metavar="FILE.html", type=Path, default=None,
                   help="output file, ending in .html (default: build/<scenario name>/animation.html)")
    p.add_argument("--exaggerate", metavar="K", type=_float_in(0.0, MAX_EXAGGERATION, low_open=True),
                   default=DEFAULT_EXAGGERATION,
                   help="factor on the drawn deformation about each joint-to-joint chord "
                        f"(default: {DEFAULT_EXAGGERATION:g}; 1 draws the true shape; at most {MAX_EXAGGERATION:g})")
    p.add_argument("--duration", metavar="T", type=_POSITIVE_DURATION, default=None,
                   help="simulated time in s (default: the scenario's)")
    p.add_argument("--fps", metavar="F", type=_float_in(0.0, MAX_FPS, low_open=True,
                                                        note="frames per second (every frame is stored in the page)"),
                   default=DEFAULT_FPS,
                   help=f"frames per second of the recording, at most {MAX_FPS:g} (default: {DEFAULT_FPS:g})")
    p.set_defaults(func=cmd_animate)


def cmd_animate(args: argparse.Namespace) -> int:
    """``animate``: simulate a scenario and write its HTML animation to ``--out``."""
    from drake_flexloop.experiments import simulation
    from drake_flexloop.plots.animation import write_animation

    sc = _load_scenario(args.scenario, plant=args.plant, duration=args.duration)
    _scenario_basis(args, sc)
    out = Path("build") / sc.name / "animation.html" if args.out is None else args.out
    check_out_file(out, command="animate")
    built = _run(args.scenario, lambda: simulation.build_scenario(sc, compiled_loop=True),
                 pose=_initial_pose_field(sc))
    result = _run(args.scenario, lambda: simulation.run_scenario(sc, progress=True, built=built),
                  pose=_initial_pose_field(sc))
    with writing(out), FileBatch(out.parent) as batch:
        page = write_animation(result, batch.path(out.name), exaggerate=args.exaggerate, fps=args.fps)
        with open(page, "a", encoding="utf-8") as f:
            f.write(f"\n{ANIMATE_MARK}\n")
        batch.commit()
    s = result.summary
    print(f"{PROG} animate: {sc.name}, {sc.plant} plant, {s['sim_time_s']:g} s, "
          f"max tip deflection {1000 * s['max_tip_deflection_m']:.2f} mm drawn x{args.exaggerate:g}")
    print(f"wrote {display_path(out)}")
    return 0


# ---------------------------------------------------------------------------
# compare
# ---------------------------------------------------------------------------


def _add_compare_parser(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="one scenario on the design and the truth plant, with both feedforwards",
        description=(
            "Runs a scenario of diagrams/ (a name or a YAML path) on the design plant (rigid loop plus eq. (46)) "
            "and on the truth plant, each with the paper's and the full feedforward, and writes "
            "<name>_design_vs_truth.png (the four runs overlaid) and <name>_design_vs_truth.json (the tracking "
            "errors, and the RMS payload differences due to flexibility and to the feedforward) into --out."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="scenario name in diagrams/ (e.g. x_translation_c050, circle) or a YAML file path")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs/design_vs_truth"),
                   help="output folder; only the two files are replaced (default: docs/design_vs_truth)")
    p.add_argument("--duration", metavar="T", type=_POSITIVE_DURATION, default=None,
                   help="simulated time in s (default: the scenario's)")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """``compare``: :func:`~drake_flexloop.experiments.design_vs_truth.compare_plants`, its figure and JSON."""
    from drake_flexloop.experiments.design_vs_truth import compare_plants, comparison_document, comparison_text
    from drake_flexloop.plots import save
    from drake_flexloop.plots.simulation_figures import design_vs_truth_figure

    sc = _load_scenario(args.scenario, duration=args.duration)
    if sc.manoeuvre == "torque_pulse":
        raise CliError(f"{args.scenario}: compare runs a closed-loop manoeuvre on both plants with both feedforwards, "
                       "and this scenario is an open-loop torque pulse (manoeuvre: torque_pulse); valid: a line or "
                       "circle scenario")
    _scenario_basis(args, sc)
    check_out_folder(args.out, "compare")
    res = _run(args.scenario, lambda: compare_plants(sc, progress=True))
    png, js = f"{sc.name}_design_vs_truth.png", f"{sc.name}_design_vs_truth.json"
    record = provenance_of(args, scenario=sc, scenario_file=_scenario_file(args.scenario))
    with writing(args.out), FileBatch(args.out) as batch:
        save(design_vs_truth_figure(res, sc.name), batch.path(png))
        batch.path(js).write_text(json.dumps(comparison_document(res, record), indent=2))
        batch.commit()
    print(comparison_text(res, sc.name, command=f"{PROG} compare"))
    print(f"wrote {display_path(batch.final(png))}")
    print(f"wrote {display_path(batch.final(js))}")
    return 0


# ---------------------------------------------------------------------------
# compile
# ---------------------------------------------------------------------------


def _add_compile_parser(sub) -> None:
    p = sub.add_parser(
        "compile",
        help="compile the simulation kernels into numba's cache (once per install; make setup runs it)",
        description=(
            "Builds the x-translation on the design and the truth plant, with ideal and with sampled sensors, "
            "and runs each for two sample periods: every compiled kernel of the closed loop and of the truth "
            "plant's stepper is compiled and written to numba's on-disk cache. Later runs load them in a "
            "fraction of a second, and report that time as compile_time_s, apart from wall_time_s. Each "
            "SCENARIO given besides (a file of a law of one's own, say) is built as its compiled loop too, "
            "so that the loop compiled for its law is cached."
        ),
    )
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario files (or shipped names) whose compiled loops to build as well")
    p.set_defaults(func=cmd_compile)


def cmd_compile(args: argparse.Namespace) -> int:
    """``compile``: build (and so warm up, :func:`~drake_flexloop.experiments.simulation.warm_up`) four diagrams,
    each as one compiled loop and as separate blocks."""
    from drake_flexloop.experiments.simulation import apply_overrides, build_scenario

    base = _load_scenario("x_translation_c050")
    t0 = time.perf_counter()
    for plant in ("design", "truth"):
        for sensors in ("ideal", "sampled"):
            t1 = time.perf_counter()
            kernels = 0.0
            for compiled in (True, False):  # the loop as one system (for runs) and as its blocks
                built = build_scenario(apply_overrides(base, plant=plant, sensors=sensors), compiled_loop=compiled)
                kernels += built.compile_time_s
            print(f"{PROG} compile: {plant} plant, {sensors} sensors: {time.perf_counter() - t1:.1f} s "
                  f"(kernels {kernels:.1f} s)", flush=True)
    for name in args.scenarios:
        t1 = time.perf_counter()
        sc = _load_scenario(name)
        built = build_scenario(sc, compiled_loop=True)
        print(f"{PROG} compile: {name}: {time.perf_counter() - t1:.1f} s (kernels {built.compile_time_s:.1f} s)",
              flush=True)
    print(f"{PROG} compile: done in {time.perf_counter() - t0:.1f} s")
    return 0
