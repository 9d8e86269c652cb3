"""The studies' commands: ``realism`` (which of the rig's physics keeps the loop stable at N = 2..10),
``tracking`` (every feedforward and reference against plant, N and sensors) and ``learn`` (iterative learning
of the flexible feedforward's path). Each writes its set into ``--out`` as a whole when it ends."""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from collections import Counter
from pathlib import Path

from drake_flexloop.cli.common import (_MODES_PER_LINK, _POSITIVE_DURATION, PROG, CliError, SimulationFailed,
                                       _add_workers_flag, _end_progress_line, _float_in, _int_in, _Interrupted,
                                       _minutes, _StudyProgress, provenance_of)
from drake_flexloop.cli.inputs import _load_scenario, _scenario_file
from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.outputs import OutputSet, check_out_folder, display_path, json_ready, writing

__all__ = ["cmd_realism", "cmd_tracking", "cmd_learn"]

#: The study's scenarios, N and encoder resolutions (those of :mod:`drake_flexloop.analysis.rig_realism`,
#: repeated here so that building the parser does not import that module and its Drake diagrams).
REALISM_SCENARIOS = ("x_translation_c025", "x_translation_c050", "x_translation_c075", "circle")
REALISM_N = (2, 4, 6, 10)
REALISM_COUNTS = (1024, 4096, 16384, 65536)
#: Largest N of ``realism``: the study's range of the discrete truth plant.
REALISM_MAX_N = 10

#: The study's scenarios, plants, sensors and options (those of :mod:`drake_flexloop.experiments.tracking`,
#: repeated so that building the parser does not import Drake).
TRACKING_SCENARIOS = ("x_translation_c050", "circle")
TRACKING_PLANTS = ("design:2", "truth:2", "truth:10")
TRACKING_OPTIONS = ("paper", "paper+static", "paper+dynamic", "full", "full+static", "full+dynamic", "flexible",
                    "flexible+settled")


def _add_study_flags(p) -> None:
    """A study's ``--duration T`` (every run's simulated time, s; checked by :func:`_check_study_duration`) and
    ``--workers K``."""
    p.add_argument("--duration", metavar="T", type=_POSITIVE_DURATION, default=None,
                   help="simulated time of every run in s (default: each scenario's)")
    _add_workers_flag(p)


def _check_study_duration(duration: float | None, scenarios, **overrides) -> None:
    """A study's ``--duration`` checked on each scenario (with ``overrides``) before any run, as a run checks it
    (``check_duration``): a duration the runs would refuse is bad input, not a table of failed runs."""
    if duration is None:
        return
    import io

    from drake_flexloop.experiments.simulation import check_duration

    for s in scenarios:
        sc = _load_scenario(s, duration=duration, **overrides)
        try:
            check_duration(sc, stream=io.StringIO())  # its long-run warning: the study's progress says it
        except ValueError as err:
            raise CliError(f"argument --duration {duration:g}: {s}: {err}") from None


def _write_study(command: str, out: Path, statuses: list, unit: str, wall_s: float, write, *,
                 first_failure: str) -> int:
    """A study's set: ``write(path_of)`` (the report writer, returning its file names) into ``out`` as one set,
    then on stdout the tally of ``statuses`` over the ``unit`` (cells, runs), the wall time and each file.
    SimulationFailed, naming ``first_failure`` (the first job and its error), when every job failed: no set."""
    if all(st == "failed" for st in statuses):
        raise SimulationFailed(f"every one of the {len(statuses)} {unit} failed; the first: {first_failure}")
    with writing(out), OutputSet(out) as outset:
        names = write(outset.path)
        outset.commit()
    tally = ", ".join(f"{v} {k}" for k, v in Counter(statuses).items())
    print(f"{PROG} {command}: {len(statuses)} {unit} ({tally}) in {_minutes(wall_s)}")
    for name in names:
        print(f"wrote {display_path(outset.final(name))}")
    return 0


# ---------------------------------------------------------------------------
# realism
# ---------------------------------------------------------------------------


def _add_realism_parser(sub) -> None:
    p = sub.add_parser(
        "realism",
        help="the rig-realism study: which high-frequency physics keeps the loop stable at N = 2..10",
        description=(
            "Runs the rig-realism study (drake_flexloop.analysis.rig_realism): each scenario at each N with each "
            "variant of the rig's physics (the paper's model, the rig set of models/rig.yaml, the rig set less "
            "each piece and plus each other piece), the 1 ms sampled loop's linear growth rate and the nonlinear "
            "run on the discrete truth plant; and the rig variant at other encoder resolutions. Writes "
            "rig_realism.md, rows.json and the figures into --out as one set; progress on stderr. The full "
            "study (144 cells) takes about 25 min on one CPU. A cell that fails is a result in the table; exit 1 "
            "only if every cell failed."
        ),
    )
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("build/realism"),
                   help="output folder, replaced as a whole when the study ends (default: build/realism)")
    p.add_argument("--scenarios", metavar="NAME", nargs="+", choices=REALISM_SCENARIOS,
                   default=list(REALISM_SCENARIOS),
                   help=f"scenarios (default: all of {' '.join(REALISM_SCENARIOS)})")
    p.add_argument("--modes-per-link", metavar="N", nargs="+",
                   type=_int_in(1, REALISM_MAX_N, reason=": the study's range of the discrete truth plant"),
                   default=list(REALISM_N),
                   help=f"shape functions per link, 1 to {REALISM_MAX_N} (default: {' '.join(map(str, REALISM_N))})")
    p.add_argument("--variants", metavar="NAME", nargs="+", default=None,
                   help="variants, quoted when they hold spaces (e.g. paper rig 'rig - damping'; default: all)")
    p.add_argument("--encoder-counts", metavar="K", nargs="+", type=_int_in(2), default=None,
                   help="encoder counts per revolution of the sensitivity runs, integers >= 2 (default: "
                        f"{' '.join(map(str, REALISM_COUNTS))}); the rig variant on x_translation_c050 and circle "
                        "at N = 4 and 10, those of them in --scenarios and --modes-per-link")
    p.add_argument("--no-sensitivity", action="store_true", help="skip the encoder-resolution runs")
    p.add_argument("--no-accuracy-check", action="store_true",
                   help="skip re-running, at the stepper accuracy 1e-4, the cells that ran to the end although "
                        "linearly unstable, and the rig variant's cells at N = 4 and 10")
    _add_study_flags(p)
    p.set_defaults(func=cmd_realism)


def _realism_owns(name: str) -> bool:
    """Files of a ``realism`` set."""
    return name in ("rig_realism.md", "rows.json", "linear_growth_vs_N.png", "encoder_sensitivity.png") or (
        name.startswith("stability_") and name.endswith(".png"))


def cmd_realism(args: argparse.Namespace) -> int:
    """``realism``: the rig-realism study into ``--out``: ``rig_realism.md``, ``rows.json``, the figures."""
    from drake_flexloop.analysis import rig_realism as rr
    from drake_flexloop.analysis.rig_realism_report import progress_text
    from drake_flexloop.plots.rig_realism_figures import write_report

    scenarios = list(dict.fromkeys(args.scenarios))
    Ns = sorted(set(args.modes_per_link))
    try:
        vs = [rr.variant_named(n) for n in dict.fromkeys(args.variants)] if args.variants else rr.variants()
    except ValueError as err:
        raise CliError(f"argument --variants: {err}") from None
    sens_scenarios = [s for s in rr.SENSITIVITY_SCENARIOS if s in scenarios]
    sens_N = [n for n in rr.SENSITIVITY_N if n in Ns]
    if args.encoder_counts is not None:
        if args.no_sensitivity:
            raise CliError(f"argument --encoder-counts {' '.join(map(str, args.encoder_counts))}: the counts of the "
                           "sensitivity runs, which --no-sensitivity skips; valid: one of the two flags")
        if not (sens_scenarios and sens_N):
            raise CliError(f"argument --encoder-counts {' '.join(map(str, args.encoder_counts))}: no sensitivity "
                           f"cell in --scenarios {' '.join(scenarios)} and --modes-per-link "
                           f"{' '.join(map(str, Ns))}; valid: with {' or '.join(rr.SENSITIVITY_SCENARIOS)} and "
                           f"N = {' or '.join(map(str, rr.SENSITIVITY_N))} among them")
    counts = sorted(set(args.encoder_counts or rr.SENSITIVITY_COUNTS))
    _check_study_duration(args.duration, scenarios, plant="truth", modes_per_link=max(Ns))
    check_out_folder(args.out, "realism", owns=_realism_owns)
    cells = rr.study_cells(scenarios, Ns, vs)
    sens = [] if args.no_sensitivity else rr.sensitivity_cells(counts, sens_scenarios, sens_N)
    record = provenance_of(args)  # the code that runs: taken now, a study lasts long enough for HEAD to move
    t0 = time.perf_counter()
    cell_text = functools.partial(progress_text, default_counts=rr.default_encoder_counts())
    rows = rr.run_cells(cells + sens, workers=args.workers, duration=args.duration,
                        progress=_StudyProgress("realism", "cells", cell_text))
    matrix, sensitivity = rows[:len(cells)], rows[len(cells):]
    check = []
    if not args.no_accuracy_check:
        check_cells = rr.accuracy_check_cells(matrix, duration=args.duration)
        if check_cells:
            check = rr.run_cells(check_cells, workers=args.workers, duration=args.duration, linear=False,
                                 progress=_StudyProgress("realism, accuracy check", "cells", cell_text))
            rows = rows + check
    wall = time.perf_counter() - t0
    command = " ".join([PROG, *args._argv])
    first = rows[0]
    return _write_study("realism", args.out, [r.status for r in rows], "cells", wall, lambda path_of: write_report(
        matrix, sensitivity, path_of=path_of, scenarios=scenarios, wall_time_s=wall, duration_s=args.duration,
        command=command, provenance=record, accuracy_check=check),
        first_failure=f"{first.scenario} N = {first.N} {first.variant}: {first.message}")


# ---------------------------------------------------------------------------
# tracking
# ---------------------------------------------------------------------------


def _plant_case(text: str) -> tuple[str, int]:
    """An argparse ``type``: ``design:N`` or ``truth:N`` as (plant, N)."""
    plant, _, n = text.partition(":")
    if plant not in ("design", "truth") or not n.isdigit() or not 1 <= int(n) <= MAX_MODES_PER_LINK:
        raise argparse.ArgumentTypeError(f"invalid plant {text!r}; valid: design:N or truth:N with N from 1 to "
                                         f"{MAX_MODES_PER_LINK} (e.g. truth:10)")
    return plant, int(n)


def _option(text: str) -> tuple[str, str]:
    """An argparse ``type``: an option of :data:`TRACKING_OPTIONS` as (feedforward, reference)."""
    if text not in TRACKING_OPTIONS:
        raise argparse.ArgumentTypeError(f"invalid option {text!r}; valid: {', '.join(TRACKING_OPTIONS)}")
    ff, _, ref = text.partition("+")
    return ff, ref or ("dynamic" if ff == "flexible" else "rigid")


def _add_tracking_parser(sub) -> None:
    p = sub.add_parser(
        "tracking",
        help="the tracking study: every feedforward and reference against plant, N and sensors",
        description=(
            "Runs the tracking study (drake_flexloop.experiments.tracking): each scenario on each plant with each "
            "sensor model under each feedforward and reference option of eq. (54): paper and full with the "
            "rigid reference (the paper's rho_mud = rho_d) or the complete reference of eq. (47), static or "
            "dynamic, and the flexible feedforward (the design plant's exact inverse) with its dynamic or settled "
            "reference. Writes tracking.md (the errors and their ratios to the paper's option), rows.json and the "
            "figures (the ratios; the payload paths after Fig. 8) into --out as one set; progress on stderr. The "
            "full study (96 runs) takes about 30 min on 2 CPUs. A run that fails is a result in the table; exit 1 "
            "only if every run failed."
        ),
    )
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("build/tracking"),
                   help="output folder, replaced as a whole when the study ends (default: build/tracking)")
    p.add_argument("--scenarios", metavar="NAME", nargs="+", choices=TRACKING_SCENARIOS,
                   default=list(TRACKING_SCENARIOS), help=f"scenarios (default: {' '.join(TRACKING_SCENARIOS)})")
    p.add_argument("--plants", metavar="PLANT:N", nargs="+", type=_plant_case,
                   default=[_plant_case(c) for c in TRACKING_PLANTS],
                   help=f"plants with their functions per link (default: {' '.join(TRACKING_PLANTS)})")
    p.add_argument("--sensors", metavar="S", nargs="+", choices=("ideal", "sampled"), default=["ideal", "sampled"],
                   help="sensor models (default: ideal sampled)")
    p.add_argument("--options", metavar="OPTION", nargs="+", type=_option, default=None,
                   help=f"options, among {' '.join(TRACKING_OPTIONS)} (default: all; paper is always run, the "
                        "ratios' reference)")
    _add_study_flags(p)
    p.set_defaults(func=cmd_tracking)


def _tracking_owns(name: str) -> bool:
    """Files of a ``tracking`` set."""
    return name in ("tracking.md", "rows.json", "tracking_ratios.png") or (
        name.startswith("tracking_paths_") and name.endswith(".png"))


def cmd_tracking(args: argparse.Namespace) -> int:
    """``tracking``: the tracking study into ``--out``: ``tracking.md``, ``rows.json``, the figures."""
    from drake_flexloop.experiments import tracking as tr
    from drake_flexloop.plots.tracking_figures import write_report

    scenarios, plants = list(dict.fromkeys(args.scenarios)), list(dict.fromkeys(args.plants))
    sensors = list(dict.fromkeys(args.sensors))
    options = list(dict.fromkeys(args.options)) if args.options else list(tr.OPTIONS)
    # with flexible+settled among the options, a duration too short to settle is refused before any run
    settled = ("flexible", "settled") in options
    _check_study_duration(args.duration, scenarios, **(dict(feedforward="flexible", reference="settled")
                                                       if settled else {}))
    check_out_folder(args.out, "tracking", owns=_tracking_owns)
    cases = tr.tracking_cases(scenarios, plants, sensors, options, path_of=(tr.path_case(plants, sensors),))
    record = provenance_of(args)
    t0 = time.perf_counter()
    rows = tr.run_cases(cases, workers=args.workers, duration=args.duration,
                        progress=_StudyProgress("tracking", "runs", tr.run_text))
    wall = time.perf_counter() - t0
    command = " ".join([PROG, *args._argv])
    first = rows[0]
    return _write_study("tracking", args.out, [r["status"] for r in rows], "runs", wall, lambda path_of: write_report(
        rows, path_of=path_of, command=command, wall_time_s=wall, provenance=record),
        first_failure=f"{first['scenario']} {first['plant']} N = {first['modes_per_link']}: {first['error']}")


# ---------------------------------------------------------------------------
# learn
# ---------------------------------------------------------------------------


def _add_learn_parser(sub) -> None:
    p = sub.add_parser(
        "learn",
        help="iterative learning of the flexible feedforward's path on repeated runs",
        description=(
            "Runs a scenario with the flexible feedforward again and again (drake_flexloop.experiments.learning): "
            "each run, with fresh sensor noise, inverts the design plant along the payload path corrected by the "
            "accumulated, low-passed errors of the runs before. Writes learning.md (the errors per iteration), "
            "learning.json (with the settings) and learning.png into --out as one set; progress on stderr. Exit 1 "
            "when a run fails, naming its iteration."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name in diagrams/ or a YAML file path")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output folder, replaced as a whole (default: build/learning/<scenario name>)")
    p.add_argument("--plant", choices=("design", "truth"), default="truth", help="the plant (default: truth)")
    p.add_argument("--sensors", choices=("ideal", "sampled"), default=None, help="default: the scenario's")
    p.add_argument("--reference", choices=("dynamic", "settled"), default="settled",
                   help="the flexible feedforward's reference (default: settled)")
    p.add_argument("--modes-per-link", metavar="N", type=_MODES_PER_LINK, default=None,
                   help="functions per link (default: the scenario's)")
    p.add_argument("--iterations", metavar="K", type=_int_in(1, 50), default=4,
                   help="learning iterations after the first run, 1 to 50 (default: 4)")
    p.add_argument("--gain", metavar="G", type=_float_in(0.0, 2.0, low_open=True, high_open=True), default=1.0,
                   help="the update's gain, in (0, 2) (default: 1)")
    p.add_argument("--cutoff", metavar="HZ", type=_float_in(0.0, low_open=True, note="Hz"), default=None,
                   help="the learning filter's cut-off in Hz, below the log's Nyquist frequency (100 Hz for the "
                        "shipped scenarios' 5 ms log; default: 3, below the first elastic mode)")
    p.add_argument("--duration", metavar="T", type=_POSITIVE_DURATION, default=None,
                   help="simulated time in s (default: the scenario's)")
    p.set_defaults(func=cmd_learn)


def _learn_owns(name: str) -> bool:
    return name in ("learning.md", "learning.json", "learning.png")


def cmd_learn(args: argparse.Namespace) -> int:
    """``learn``: the iterative learning of the flexible feedforward into ``--out``."""
    from drake_flexloop.experiments import learning as lr
    from drake_flexloop.plots import save
    from drake_flexloop.plots.tracking_figures import TRACKING_DPI, learning_figure

    if _load_scenario(args.scenario).manoeuvre == "torque_pulse":
        raise CliError(f"{args.scenario}: an open-loop torque pulse has no feedforward to learn; valid: a line or "
                       "circle scenario")
    sc = _load_scenario(args.scenario, plant=args.plant, sensors=args.sensors, feedforward="flexible",
                        reference=args.reference, modes_per_link=args.modes_per_link, duration=args.duration)
    cutoff = lr.DEFAULT_CUTOFF_HZ if args.cutoff is None else args.cutoff
    try:
        lr.check_cutoff(cutoff, sc.log_period)
    except ValueError as err:
        raise CliError(f"argument --cutoff {cutoff:g}: {err}") from None
    out = args.out if args.out is not None else Path("build/learning") / sc.name
    check_out_folder(out, "learn", owns=_learn_owns)
    record = provenance_of(args, scenario=sc, scenario_file=_scenario_file(args.scenario))

    def progress(k, n, row):  # one line per iteration, kept: the errors as they fall
        if _Interrupted.seen:
            raise KeyboardInterrupt
        print(lr.iteration_text(k, n, row), file=sys.stderr, flush=True)

    try:
        result = lr.learn(sc, iterations=args.iterations, gain=args.gain, cutoff_hz=cutoff, progress=progress)
    except lr.LearningFailed as err:
        _end_progress_line()
        raise SimulationFailed(f"{sc.name}: {err}") from None
    except ValueError as err:
        raise CliError(f"{args.scenario}: {err}") from None
    command = " ".join([PROG, *args._argv])
    with writing(out), OutputSet(out) as outset:
        outset.path("learning.md").write_text(lr.report_markdown(result, command=command), encoding="utf-8")
        doc = lr.report_document(result, iterations=args.iterations, gain=args.gain, cutoff_hz=cutoff,
                                 provenance=record)
        outset.path("learning.json").write_text(json.dumps(json_ready(doc), indent=1) + "\n", encoding="utf-8")
        save(learning_figure(result), outset.path("learning.png"), dpi=TRACKING_DPI)
        outset.commit()
    first, last = result.rows[0], result.rows[-1]
    print(f"{PROG} learn: {sc.name}: x-y RMS {1e3 * first['rms_error_m']:.3g} mm -> {1e3 * last['rms_error_m']:.3g} mm "
          f"in {len(result.rows) - 1} iterations ({_minutes(result.wall_time_s)})")
    for name in ("learning.md", "learning.json", "learning.png"):
        print(f"wrote {display_path(outset.final(name))}")
    return 0
