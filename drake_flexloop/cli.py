"""Command line interface: ``drake-flexloop <command> [options]``.

Commands (one ``cmd_<name>`` function each, thin over the library):

``modes``
    Modal analysis of the closed loop, eq. (22), at one payload pose: the
    frequencies against Table 3 of the paper, the nodal qualities J_alpha of
    eq. (55), the Lemma 2 residual of eq. (34); with ``--json`` one JSON
    object on stdout, otherwise a table and Figs. 4-7 as PNG files.
``convergence``
    The frequencies for several numbers of modes per link: writes
    ``convergence.md`` (table, Table 3, commentary) and ``convergence.png``
    into ``--out`` (the repository keeps them in ``docs/``).
``bases``
    Compares the assumed-mode bases (issue #6): the first eight frequencies
    for 1..``--max-modes-per-link`` functions per link and each basis,
    against converged values, with a recommendation; writes
    ``basis_convergence.md`` and ``basis_convergence.png`` into ``--out``
    (:mod:`drake_flexloop.analysis.basis_convergence`).
``simulate``
    Runs a scenario of ``diagrams/`` (a name or a YAML path) with Drake,
    the paper's closed loop or an open-loop torque pulse, with flags that
    override the file (``--plant``, ``--sensors``, ``--no-noise``,
    ``--feedforward``, ``--modes-per-link``, ``--basis``, ``--C1``, ``--mu``,
    ``--duration``).
    Writes the logs (``<name>.npz``), ``summary.json`` and the figures after
    the paper's Figs. 8-12 (:mod:`drake_flexloop.plots.simulation_figures`) into
    ``--out`` (default ``build/<name>``); with ``--json`` prints the summary
    and the files written as one JSON object on stdout. Progress goes to
    stderr.

``passivity``
    Linearises the analysis diagram tau_hat -> rhodot_mu of the truth (default)
    or design plant with Drake at ``--rho``, reduces it to a minimal
    realisation and runs the positive-real tests of
    :mod:`drake_flexloop.analysis.positive_real` (residue, KYP LMI, frequency sweep,
    passivity index), the comparison with eq. (29) and the closed-loop
    eigenvalues (:mod:`drake_flexloop.analysis.passivity_report`); ``--json`` prints
    one JSON object, otherwise a table and figures into ``--out``.

``passivity-maps``
    Regenerates the passivity maps of the truth plant (the index against mu,
    payload scale, workspace and C1; :mod:`drake_flexloop.analysis.passivity_maps`)
    as JSON and PNG files and the closed-loop study as JSON into ``--out``
    (default ``docs/passivity``), with ``--workers`` processes.

``compare``
    Runs a scenario on the design and the truth plant with both feedforwards
    (:mod:`drake_flexloop.experiments.design_vs_truth`) and writes the overlaid
    runs and the split of the tracking error into ``--out`` (default
    ``docs/design_vs_truth``).

``animate``
    Simulates a scenario (flags ``--plant``, ``--duration``) and writes a
    standalone HTML animation of the rig (:mod:`drake_flexloop.plots.animation`)
    to ``--out`` (default ``build/<name>/animation.html``); ``--exaggerate K``
    scales the drawn deformation.

Adding a command: write ``_add_<name>_parser(subparsers)`` that registers
its options (reuse :func:`add_model_options` for ``--model``,
``--modes-per-link`` and ``--basis``) and sets ``func=cmd_<name>``, call it
from :func:`build_parser`, and make ``cmd_<name>(args) -> int`` raise
:class:`CliError` for bad input.

Exit status: 0 on success; 1 when a simulation stops with an error (an
integrator failure or a non-finite state: in practice a diverging run); 2
for bad input (an unreadable or malformed model
or scenario file, an unknown basis, an unreachable or singular payload pose
or trajectory, infeasible gains), reported as one line on stderr without a
traceback, and for usage errors (argparse; ``simulate`` reports those on one
line too).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.params import DEFAULT_RIG_PATH, RigParams, check_C1, check_mu, load_rig

__all__ = [
    "CliError",
    "SimulationFailed",
    "main",
    "build_parser",
    "add_model_options",
    "cmd_modes",
    "cmd_convergence",
    "cmd_bases",
    "cmd_simulate",
    "cmd_animate",
    "cmd_passivity",
    "cmd_passivity_maps",
    "cmd_compare",
    "SIMULATE_FIGURES",
]

PROG = "drake-flexloop"

#: Figure files of ``modes`` (without --json), by the paper's figure number.
MODES_FIGURES = {
    4: "fig4_mode_shapes.png",
    5: "fig5_nodal_quality_vs_payload.png",
    6: "fig6_nodal_quality_vs_y.png",
    7: "fig7_frequencies_vs_y.png",
}
#: Payload scale range of Fig. 5 and payload y range of Figs. 6-7 (the paper's).
EPS_P_RANGE = (0.1, 100.0)
Y_RANGE = (0.9, 0.3)  # m, swept from 0.9 down to 0.3
#: Rows of the ``modes`` table printed without --json.
TABLE_ROWS = 8
#: Modes per link of the convergence table and of its (denser) figure.
CONVERGENCE_TABLE_N = (2, 10, 20, 40)
CONVERGENCE_FIGURE_N = (2, 3, 4, 5, 6, 8, 10, 12, 14, 17, 20, 24, 28, 34, 40)
#: Figure files of ``simulate``, by manoeuvre (the paper's figure numbers for
#: line and circle; Figs. 8, 10 and 11 differ only in C1, so one file name).
SIMULATE_FIGURES = {
    "line": {"tracking": "fig8_tracking.png", "joint_angles": "fig9_joint_angles.png"},
    "circle": {"circle": "fig12_circle.png"},
    "torque_pulse": {"torque_pulse": "torque_pulse_response.png"},
}


class CliError(Exception):
    """Bad input to a command; :func:`main` prints it on one line and exits with 2."""

    exit_status = 2


class SimulationFailed(CliError):
    """A simulation that stopped with an error (a diverging run); exit status 1."""

    exit_status = 1


# ---------------------------------------------------------------------------
# Shared helpers
# ---------------------------------------------------------------------------


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _at_least_two(text: str) -> int:
    value = _positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2, got {value}")
    return value


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """Register ``--model``, ``--modes-per-link`` and ``--basis`` on a subcommand."""
    parser.add_argument(
        "--model", metavar="PATH", type=Path, default=None,
        help="rig parameter file (default: models/testbed.yaml of the package)",
    )
    parser.add_argument(
        "--modes-per-link", metavar="N", type=_positive_int, default=None,
        help="assumed modes per link (default: flexibility.analysis_modes_per_link of the model, 10)",
    )
    parser.add_argument(
        "--basis", metavar="NAME", default=None,
        help="assumed-mode basis (default: flexibility.basis of the model, clamped_free)",
    )


def _one_line(message: str) -> str:
    """A multi-line message (e.g. a YAML parser's, with a source excerpt and a caret) on one line."""
    parts = [line.strip() for line in message.splitlines()]
    return " ".join(p for p in parts if p and set(p) != {"^"})


def _display_path(path: Path) -> str:
    """``path`` relative to the working directory when inside it, else as is."""
    try:
        return os.path.relpath(path) if Path(path).resolve().is_relative_to(Path.cwd()) else str(path)
    except ValueError:  # another drive on Windows
        return str(path)


def _load_params(args: argparse.Namespace) -> tuple[RigParams, str]:
    """The model of ``--model`` (or the default) and its name for messages."""
    path = DEFAULT_RIG_PATH if args.model is None else args.model
    try:
        params = load_rig(path)
    except OSError as err:
        raise CliError(f"cannot read model file {_display_path(path)}: {err.strerror or err}") from None
    except ValueError as err:
        raise CliError(str(err)) from None
    return params, _display_path(path)


def _build_rig(params: RigParams, modes_per_link: int, basis: str):
    from drake_flexloop.model.rig import build_rig

    try:
        return build_rig(params, modes_per_link=modes_per_link, basis=basis)
    except ValueError as err:  # unknown basis, bad N
        raise CliError(str(err)) from None


class _StderrProgress:
    """A counter line on stderr: rewritten in place on a terminal, else a few checkpoints.

    ``unit`` follows the count (``"3/21 points"``); with ``elapsed`` the
    seconds since the counter was made follow it too.
    """

    def __init__(self, label: str, stream=None, *, unit: str = "", elapsed: bool = False):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.unit = f" {unit}" if unit else ""
        self.clock = time.perf_counter if elapsed else None
        self.t0 = time.perf_counter()

    def _text(self, done: int, total: int) -> str:
        text = f"{self.label}: {done}/{total}{self.unit}"
        if self.clock is not None:
            text += f", {self.clock() - self.t0:6.1f} s"
        return text

    def __call__(self, done: int, total: int) -> None:
        if self.tty:
            end = "\n" if done == total else ""
            self.stream.write(f"\r{self._text(done, total)}{end}")
        elif done == total or done in {total // 4, total // 2, (3 * total) // 4} - {0}:
            self.stream.write(f"{self._text(done, total)}\n")
        self.stream.flush()


# ---------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------


def _add_modes_parser(sub) -> None:
    p = sub.add_parser(
        "modes",
        help="modal analysis at one pose: frequencies vs Table 3, J_alpha, Figs. 4-7",
        description=(
            "Closed-loop modal analysis, eq. (22) of Damaren (IJRR 2000), at one payload pose. "
            "Prints the frequencies against Table 3 and the nodal qualities J_alpha (eq. 55); "
            "without --json also writes Figs. 4-7 as PNG files into --out."
        ),
    )
    add_model_options(p)
    p.add_argument(
        "--rho", nargs=3, type=float, metavar=("X", "Y", "PHI"), default=None,
        help="payload pose [x, y, phi] in m, m, rad (default: the model's reference_pose, -0.3 0.8 0)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument(
        "--out", metavar="DIR", type=Path, default=Path("build/modes"),
        help="directory for the figures (default: build/modes); ignored with --json",
    )
    p.add_argument(
        "--sweep-points", metavar="K", type=_at_least_two, default=31,
        help="points of the eps_P sweep (Fig. 5) and of the y sweep (Figs. 6-7) (default: 31)",
    )
    p.set_defaults(func=cmd_modes)


def _modes_report(ma, model: str) -> dict[str, Any]:
    """The JSON-ready summary of one modal analysis (the ``modes --json`` output)."""
    from drake_flexloop.analysis.frequency_convergence import PAPER_TABLE3_EXPERIMENT_HZ, PAPER_TABLE3_HZ

    f = np.asarray(ma.frequencies_hz, dtype=float)
    k = min(len(f), len(PAPER_TABLE3_HZ))
    table3 = np.asarray(PAPER_TABLE3_HZ[:k])
    return {
        "model": model,
        "basis": ma.rig.basis_name,
        "modes_per_link": ma.rig.N,
        "n_elastic_modes": ma.rig.n_e,
        "rho": [float(v) for v in ma.rho],
        "frequencies_hz": f.tolist(),
        "nodal_quality": np.asarray(ma.nodal_quality, dtype=float).tolist(),
        "lemma2_residual": float(ma.lemma2_residual),
        "paper_table3_hz": list(PAPER_TABLE3_HZ),
        "paper_table3_experiment_hz": list(PAPER_TABLE3_EXPERIMENT_HZ),
        "relative_error_vs_table3": ((f[:k] - table3) / table3).tolist(),
    }


def _modes_table(report: dict[str, Any], rows: int = TABLE_ROWS) -> str:
    """Plain-text table of a :func:`_modes_report`."""
    out = [
        f"{PROG} modes: {report['model']}, basis {report['basis']}, "
        f"{report['modes_per_link']} modes per link ({report['n_elastic_modes']} elastic modes)",
        "rho = [{:g}, {:g}, {:g}] (m, m, rad); Lemma 2 residual (eq. 34) = {:.4f}".format(
            *report["rho"], report["lemma2_residual"]
        ),
        "",
        f"{'mode':>4}  {'freq (Hz)':>10}  {'Table 3 (Hz)':>12}  {'rel. diff':>9}  {'J_alpha (eq. 55)':>16}",
    ]
    f, J = report["frequencies_hz"], report["nodal_quality"]
    t3, rel = report["paper_table3_hz"], report["relative_error_vs_table3"]
    n = min(rows, len(f))
    for a in range(n):
        ref = f"{t3[a]:12.1f}" if a < len(rel) else f"{'-':>12}"
        diff = f"{100 * rel[a]:+8.1f}%" if a < len(rel) else f"{'-':>9}"
        out.append(f"{a + 1:4d}  {f[a]:10.3f}  {ref}  {diff}  {J[a]:16.4f}")
    if len(f) > n:
        out.append(f"(modes {n + 1}-{len(f)} not shown; --json lists all)")
    return "\n".join(out)


def _modes_figures(ma, params: RigParams, args: argparse.Namespace) -> list[Path]:
    """Write Figs. 4-7 into ``args.out``; returns the paths."""
    from drake_flexloop.analysis.modal_sweeps import nodal_quality_vs_payload_scale, sweep_y
    from drake_flexloop.plots import modal_figures as figures
    from drake_flexloop.plots import save

    rho, N, basis = ma.rho, ma.rig.N, ma.rig.basis_name
    k = args.sweep_points
    written = []
    fig = figures.mode_shapes_figure(ma, n_modes=min(6, ma.rig.n_e))
    written.append(save(fig, args.out / MODES_FIGURES[4]))

    eps = np.logspace(np.log10(EPS_P_RANGE[0]), np.log10(EPS_P_RANGE[1]), k)
    data5 = nodal_quality_vs_payload_scale(
        params, eps, N, rho=rho, basis=basis, progress=_StderrProgress("Fig. 5 sweep, eps_P")
    )
    written.append(save(figures.nodal_quality_vs_payload_scale_figure(data5), args.out / MODES_FIGURES[5]))

    ys = np.linspace(Y_RANGE[0], Y_RANGE[1], k)
    data67 = sweep_y(
        params, ys, x=float(rho[0]), phi=float(rho[2]), modes_per_link=N, basis=basis,
        progress=_StderrProgress("Figs. 6-7 sweep, y"),
    )
    for y, reason in data67["skipped"]:
        print(f"{PROG} modes: skipped y = {y:g} m in Figs. 6-7: {reason}", file=sys.stderr)
    written.append(save(figures.nodal_quality_vs_y_figure(data67), args.out / MODES_FIGURES[6]))
    written.append(save(figures.frequencies_vs_y_figure(data67), args.out / MODES_FIGURES[7]))
    return written


def cmd_modes(args: argparse.Namespace) -> int:
    """``modes``: modal analysis at ``--rho``; JSON on stdout, or a table and Figs. 4-7."""
    from drake_flexloop.model.modal import modal_analysis

    params, model = _load_params(args)
    N = params.flexibility.analysis_modes_per_link if args.modes_per_link is None else args.modes_per_link
    basis = params.flexibility.basis if args.basis is None else args.basis
    rig = _build_rig(params, N, basis)
    rho = rig.reference_pose if args.rho is None else np.asarray(args.rho, dtype=float)
    try:
        ma = modal_analysis(rig, rho)
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError("--rho {:g} {:g} {:g}: {}".format(*rho, err)) from None
    report = _modes_report(ma, model)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(_modes_table(report))
    print()
    for path in _modes_figures(ma, params, args):
        print(f"wrote {path}")
    return 0


# ---------------------------------------------------------------------------
# convergence
# ---------------------------------------------------------------------------


def _add_convergence_parser(sub) -> None:
    p = sub.add_parser(
        "convergence",
        help="frequencies vs modes per link: writes convergence.md and convergence.png",
        description=(
            "Runs eq. (22) at the reference pose for several numbers of modes per link and writes "
            "a Markdown table (with Table 3 of the paper) and a figure into --out."
        ),
    )
    p.add_argument("--model", metavar="PATH", type=Path, default=None,
                   help="rig parameter file (default: models/testbed.yaml of the package)")
    p.add_argument("--basis", metavar="NAME", default=None,
                   help="assumed-mode basis (default: flexibility.basis of the model)")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs"),
                   help="output directory (default: docs)")
    p.add_argument("--table-modes", metavar="N", nargs="+", type=_positive_int, default=list(CONVERGENCE_TABLE_N),
                   help="modes per link of the table columns (default: 2 10 20 40)")
    p.add_argument("--figure-modes", metavar="N", nargs="+", type=_positive_int,
                   default=list(CONVERGENCE_FIGURE_N),
                   help="modes per link of the figure (default: 2 ... 40); the table's are added")
    p.add_argument("--n-modes", metavar="K", type=_positive_int, default=8,
                   help="number of frequencies, lowest first (default: 8)")
    p.set_defaults(func=cmd_convergence)


def cmd_convergence(args: argparse.Namespace) -> int:
    """``convergence``: write ``convergence.md`` and ``convergence.png`` into ``--out``."""
    from drake_flexloop.analysis.frequency_convergence import convergence_markdown, frequency_convergence
    from drake_flexloop.model.bases import available_bases
    from drake_flexloop.plots import save
    from drake_flexloop.plots.convergence_figures import frequency_convergence_figure

    params, model = _load_params(args)
    basis = params.flexibility.basis if args.basis is None else args.basis
    if basis not in available_bases():
        raise CliError(f"unknown basis {basis!r}; valid values of basis: {', '.join(available_bases())}")
    Ns = sorted(set(args.table_modes) | set(args.figure_modes) | {10})
    data = frequency_convergence(
        params, Ns, n_modes=args.n_modes, basis=basis, progress=_StderrProgress("convergence, N")
    )
    fig_path = save(frequency_convergence_figure(data), args.out / "convergence.png")
    text = convergence_markdown(data, args.table_modes, figure_file=fig_path.name, source=model)
    md_path = args.out / "convergence.md"
    md_path.write_text(text, encoding="utf-8")
    print(f"wrote {md_path}")
    print(f"wrote {fig_path}")
    return 0


# ---------------------------------------------------------------------------
# bases
# ---------------------------------------------------------------------------


def _add_bases_parser(sub) -> None:
    p = sub.add_parser(
        "bases",
        help="compare the assumed-mode bases: writes basis_convergence.md and basis_convergence.png",
        description=(
            "Runs eq. (22) at the reference pose for each assumed-mode basis and 1..N functions per link, "
            "gets converged values (Richardson extrapolation of clamped_free, confirmed by the best basis "
            "at a high count) and writes a Markdown report with a recommendation and a figure into --out."
        ),
    )
    p.add_argument("--model", metavar="PATH", type=Path, default=None,
                   help="rig parameter file (default: models/testbed.yaml of the package)")
    p.add_argument("--bases", metavar="NAME", nargs="+", default=None,
                   help="bases to compare (default: every registered basis)")
    p.add_argument("--max-modes-per-link", metavar="N", type=_positive_int, default=40,
                   help="largest number of functions per link (default: 40)")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs"),
                   help="output directory (default: docs)")
    p.set_defaults(func=cmd_bases)


def cmd_bases(args: argparse.Namespace) -> int:
    """``bases``: write ``basis_convergence.md`` and ``basis_convergence.png`` into ``--out``."""
    from drake_flexloop.analysis.basis_convergence import convergence_study, format_report
    from drake_flexloop.plots import save
    from drake_flexloop.plots.convergence_figures import basis_convergence_figure

    params, _ = _load_params(args)
    try:
        study = convergence_study(
            params, bases=args.bases, counts=range(1, args.max_modes_per_link + 1),
            progress=lambda msg: print(f"{PROG} bases: {msg}", file=sys.stderr, flush=True),
        )
    except ValueError as err:  # unknown basis
        raise CliError(str(err)) from None
    fig_path = save(basis_convergence_figure(study), args.out / "basis_convergence.png")
    md_path = args.out / "basis_convergence.md"
    md_path.write_text(format_report(study, figure=fig_path.name, command=f"{PROG} bases"), encoding="utf-8")
    print(f"wrote {md_path}")
    print(f"wrote {fig_path}")
    return 0


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text}")
    return value


def _one_line_usage_errors(parser: argparse.ArgumentParser, command: str) -> None:
    """Make ``parser`` report usage errors as one stderr line (still ``SystemExit(2)``)."""

    def error(message: str):
        parser.exit(2, f"{PROG} {command}: error: {message} (see {PROG} {command} --help)\n")

    parser.error = error


def _add_simulate_parser(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a scenario of diagrams/: logs, summary and Figs. 8-12",
        description=(
            "Simulates a scenario (a name in diagrams/ or a YAML path) with Drake: the passivity-based "
            "closed loop of eq. (54) on the line or circle of Section 6, or an open-loop torque pulse. "
            "Flags override the scenario file. Writes <name>.npz (t, every logged signal, the summary as "
            "JSON), summary.json and the figures after the paper's Figs. 8-12 into --out; progress on stderr."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO",
                   help="scenario name in diagrams/ (e.g. x_translation_c050, circle) or a YAML file path")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output directory (default: build/<scenario name>)")
    p.add_argument("--json", action="store_true",
                   help="print the summary and the files written as one JSON object on stdout, nothing else")
    p.add_argument("--no-noise", action="store_true",
                   help="sensor noise off (the sampling and quantisation of --sensors sampled stay)")
    p.add_argument("--sensors", choices=("ideal", "sampled"), default=None,
                   help="ideal: true states; sampled: encoders and strain gauges at the sample period")
    p.add_argument("--feedforward", choices=("paper", "full"), default=None,
                   help="paper: M_rhorho = M_P, C_rho = 0; full: rigid eqs. (39) and (45)")
    p.add_argument("--plant", choices=("design", "truth"), default=None,
                   help="design: rigid loop plus eq. (46); truth: the full flexible loop")
    p.add_argument("--modes-per-link", metavar="N", type=_non_negative_int, default=None,
                   help="assumed modes per link (0: rigid rig; default: the scenario's)")
    p.add_argument("--basis", metavar="NAME", default=None,
                   help="assumed-mode basis (default: the scenario's, else the model file's)")
    p.add_argument("--C1", metavar="C1", type=float, default=None,
                   help="load share of arm 1 in (0, 1), C2 = 1 - C1 (default: the scenario's)")
    p.add_argument("--mu", metavar="MU", type=float, default=None,
                   help="mu-tip parameter in [0, 1], eq. (7) (default: the scenario's)")
    p.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                   help="simulated time in s (default: the scenario's); later sample_times are dropped")
    p.add_argument("--no-figures", action="store_true", help="write the logs and summary only")
    _one_line_usage_errors(p, "simulate")
    p.set_defaults(func=cmd_simulate)


def _json_ready(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists; non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_ready(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _load_scenario(scenario: str, **overrides):
    """The scenario ``scenario`` (a name in diagrams/ or a YAML path) with ``apply_overrides(**overrides)``."""
    from drake_flexloop.experiments.simulation import apply_overrides
    from drake_flexloop.experiments.scenario import load_scenario

    try:
        sc = load_scenario(scenario)
    except OSError as err:
        raise CliError(f"cannot read scenario file {scenario}: {err.strerror or err}") from None
    except ValueError as err:  # missing file, malformed YAML, unknown key, out-of-range field
        raise CliError(str(err)) from None
    try:
        return apply_overrides(sc, **overrides)
    except ValueError as err:
        raise CliError(str(err)) from None


def _load_simulate_scenario(args: argparse.Namespace):
    """The scenario of ``args.scenario`` with the command-line overrides applied."""
    return _load_scenario(
        args.scenario, plant=args.plant, sensors=args.sensors, noise=False if args.no_noise else None,
        feedforward=args.feedforward, modes_per_link=args.modes_per_link, basis=args.basis,
        C1=args.C1, mu=args.mu, duration=args.duration,
    )


def _write_simulation_logs(result, sc, out: Path) -> list[Path]:
    """``<name>.npz`` (t, every signal, summary and scenario as JSON strings) in ``out``."""
    import dataclasses

    out.mkdir(parents=True, exist_ok=True)
    arrays = {"t": np.asarray(result.t)}
    for name, value in result.signals.items():
        if name in ("t", "summary", "scenario"):
            raise RuntimeError(f"logged signal name {name!r} clashes with an NPZ entry")
        arrays[name] = np.asarray(value)
    arrays["summary"] = np.array(json.dumps(_json_ready(result.summary)))
    arrays["scenario"] = np.array(json.dumps(_json_ready(dataclasses.asdict(sc))))
    npz = out / f"{sc.name}.npz"
    np.savez_compressed(npz, **arrays)
    return [npz]


def _write_simulation_figures(result, sc, out: Path) -> list[Path]:
    """The figures of the scenario's manoeuvre (:data:`SIMULATE_FIGURES`) in ``out``."""
    from drake_flexloop.plots import save
    from drake_flexloop.plots import simulation_figures as sim_figures

    draw = {
        "tracking": sim_figures.tracking_figure,
        "joint_angles": sim_figures.joint_angles_figure,
        "circle": sim_figures.circle_figure,
        "torque_pulse": sim_figures.torque_pulse_figure,
    }
    return [save(draw[kind](result), out / name) for kind, name in SIMULATE_FIGURES[sc.manoeuvre].items()]


def _simulation_text(summary: dict[str, Any]) -> str:
    """A few human-readable lines of a run's summary (``simulate`` without --json)."""
    lines = [
        f"{PROG} simulate: {summary['scenario']}, {summary['plant']} plant, {summary['sensors']} sensors"
        f"{'' if summary['noise'] else ' (no noise)'}, {summary['modes_per_link']} modes per link",
    ]
    if "rms_error_m" in summary:
        lines.append(
            "payload error: x-y rms {:.4g} m, max {:.4g} m; phi rms {:.4g} rad, max {:.4g} rad".format(
                summary["rms_error_m"], summary["max_error_m"],
                summary["rms_error_phi_rad"], summary["max_error_phi_rad"],
            )
        )
    lines.append(
        "max tip deflection {:.4g} m; max closure error {:.3g} m".format(
            summary["max_tip_deflection_m"], summary["closure_error_max_m"]
        )
    )
    lines.append(
        "{:g} s simulated in {:.3g} s wall ({:.3g} x real time)".format(
            summary["sim_time_s"], summary["wall_time_s"], summary["realtime_factor"]
        )
    )
    return "\n".join(lines)


def cmd_simulate(args: argparse.Namespace) -> int:
    """``simulate``: run a scenario; write logs, ``summary.json`` and figures into ``--out``."""
    import contextlib

    from drake_flexloop.experiments.simulation import build_scenario, run_scenario
    from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError

    sc = _load_simulate_scenario(args)
    out = Path("build") / sc.name if args.out is None else args.out
    # With --json, stdout carries the JSON object only: anything the library prints goes to stderr.
    quiet = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    with quiet:
        try:
            built = build_scenario(sc)  # unknown basis, unreachable trajectory, infeasible gains
        except ValueError as err:
            raise CliError(f"{args.scenario}: {err}") from None
        try:
            result = run_scenario(sc, progress=True, built=built)
        except (UnreachablePoseError, SingularConfigurationError) as err:  # initial_pose
            raise CliError(f"{args.scenario}: {err}") from None
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as err:
            # Drake's integrator errors, non-finite states: almost always a diverging run.
            sys.stderr.write("\n")
            raise SimulationFailed(
                f"{args.scenario}: the simulation failed ({type(err).__name__}: {err}); "
                "a diverging run usually ends so: try a shorter --duration to see the growth"
            ) from None
        written = _write_simulation_logs(result, sc, out)
        if not args.no_figures:
            written += _write_simulation_figures(result, sc, out)
    summary_path = out / "summary.json"
    written.append(summary_path)
    report = _json_ready(dict(result.summary, outputs=[_display_path(p) for p in written]))
    summary_path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
        return 0
    print(_simulation_text(result.summary))
    for path in written:
        print(f"wrote {_display_path(path)}")
    return 0


# ---------------------------------------------------------------------------
# passivity
# ---------------------------------------------------------------------------


def _add_passivity_parser(sub) -> None:
    p = sub.add_parser(
        "passivity",
        help="linearise tau_hat -> rhodot_mu with Drake: positive-real tests, passivity index, closed loop",
        description=(
            "Positive-realness of G(s) of eq. (29) from Drake's linearisation of the truth or design plant "
            "with the load sharing (28) and the mu-tip rate (7): residue test, KYP LMI, frequency sweep and "
            "passivity index, the comparison with the modal formula, and the closed loop of eq. (54)."
        ),
    )
    add_model_options(p)
    p.add_argument("--plant", choices=("truth", "design"), default="truth", help="plant to linearise (default: truth)")
    p.add_argument(
        "--rho", nargs=3, type=float, metavar=("X", "Y", "PHI"), default=None,
        help="payload pose [x, y, phi] in m, m, rad (default: the model's reference_pose, -0.3 0.8 0)",
    )
    p.add_argument("--mu", type=float, default=None, help="mu of the mu-tip (7), in [0, 1] (default: controller.mu_line, 0.8)")
    p.add_argument("--C1", type=float, default=None, help="load share of arm 1, in (0, 1) (default: controller.C1, 0.5)")
    p.add_argument("--zeta-s", type=float, default=0.0, help="modal damping ratio added to the flexible modes, >= 0 (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument(
        "--out", metavar="DIR", type=Path, default=Path("build/passivity"),
        help="directory for the figures (default: build/passivity); ignored with --json",
    )
    p.set_defaults(func=cmd_passivity)


def cmd_passivity(args: argparse.Namespace) -> int:
    """``passivity``: the report of :func:`drake_flexloop.analysis.passivity_report.passivity_report`."""
    from drake_flexloop.analysis.passivity_report import REPORT_FIGURES, passivity_report
    from drake_flexloop.plots import save
    from drake_flexloop.plots.passivity_figures import PASSIVITY_DPI, REPORT_FIGURE_FUNCTIONS

    params, model = _load_params(args)
    mu = params.controller.mu_line if args.mu is None else args.mu
    C1 = params.controller.C1 if args.C1 is None else args.C1
    try:
        mu = check_mu(mu, name="--mu")
        C1 = check_C1(C1, name="--C1")
    except ValueError as err:
        raise CliError(str(err)) from None
    if not (np.isfinite(args.zeta_s) and args.zeta_s >= 0.0):
        raise CliError(f"--zeta-s {args.zeta_s:g} is out of range; valid: >= 0")
    N = params.flexibility.analysis_modes_per_link if args.modes_per_link is None else args.modes_per_link
    basis = params.flexibility.basis if args.basis is None else args.basis
    rig = _build_rig(params, N, basis)
    rho = rig.reference_pose if args.rho is None else np.asarray(args.rho, dtype=float)
    try:
        report = passivity_report(rig, args.plant, rho=rho, mu=mu, C1=C1, zeta_s=args.zeta_s, keep=not args.json)
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError("--rho {:g} {:g} {:g}: {}".format(*rho, err)) from None
    report = {"model": model, **report}
    if args.json:
        print(json.dumps(_json_ready(report), indent=2))
        return 0
    print(_passivity_table(report))
    print()
    for key, make in REPORT_FIGURE_FUNCTIONS.items():
        path = save(make(report), args.out / REPORT_FIGURES[key], dpi=PASSIVITY_DPI)
        print(f"wrote {_display_path(path)}")
    return 0


def _passivity_table(r: dict[str, Any]) -> str:
    """Plain-text summary of a passivity report."""
    nu = "-inf" if r["passivity_index_is_minus_infinity"] else f"{r['passivity_index']:.6g}"
    wf = "-" if r["worst_frequency_hz"] is None else f"{r['worst_frequency_hz']:.4g} Hz"
    t = r["tests"]
    rows = [
        f"{PROG} passivity: {r['model']}, {r['plant']} plant, basis {r['basis']}, {r['modes_per_link']} modes per link",
        "rho = [{:g}, {:g}, {:g}], mu = {:g}, C1 = {:g}, zeta_s = {:g}".format(*r["rho"], r["mu"], r["C1"], r["zeta_s"]),
        f"states: {r['states']['linearized']} linearised, {r['states']['minimal']} minimal; "
        f"Linearize {r['timing_s']['linearize']:.3f} s, total {r['timing_s']['total']:.2f} s",
        "",
        f"{'test':<18} {'positive real':>13}  evidence",
        f"{'residue (a)':<18} {str(r['verdicts']['residue']):>13}  worst asymmetry {t['residue']['worst_asymmetry_rel']:.3g}"
        f" at {t['residue']['worst_frequency_hz'] or 0:.4g} Hz, min eig {t['residue']['worst_min_eig_rel']:.3g}",
        f"{'KYP LMI (b)':<18} {str(r['verdicts']['kyp_lmi']):>13}  {t['kyp_lmi']['status']}, nu_max "
        f"{t['kyp_lmi']['nu_max'] if t['kyp_lmi']['nu_max'] is not None else '-'}; {t['kyp_lmi']['note']}",
        f"{'sweep (c)':<18} {str(r['verdicts']['frequency_sweep']):>13}  min eig {t['frequency_sweep']['min_eig']:.4g}"
        f" at {t['frequency_sweep']['min_frequency_hz']:.4g} Hz ({t['frequency_sweep']['n_points']} points)",
        f"{'index (d)':<18} {str(r['verdicts']['passivity_index']):>13}  nu = {nu} at {wf}",
        "",
        f"verdicts agree: {r['verdicts_agree']}; Linearize vs eq. (29): max rel. err {r['linearize_vs_modal_max_rel_err']:.2e}",
    ]
    if "closed_loop" in r:
        cl = r["closed_loop"]
        rows.append(
            f"closed loop (eq. 54): continuous {cl['continuous']['verdict']} (max Re {cl['continuous']['max_real_eig']:.4g} 1/s); "
            f"1 ms sampled {cl['sampled']['verdict']} (max |z| {cl['sampled']['max_modulus']:.6f}); "
            f"exact mu-tip {cl['continuous_exact_mu_tip']['verdict']} (max Re {cl['continuous_exact_mu_tip']['max_real_eig']:.4g})"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------------------
# passivity-maps
# ---------------------------------------------------------------------------

#: The studies of ``passivity-maps --only``, in run order: the names of
#: :data:`drake_flexloop.analysis.passivity_maps.STUDIES` (repeated here so that
#: building the parser does not import that module and its Drake diagrams).
PASSIVITY_MAP_STUDIES = ("mu", "payload", "workspace", "C1", "closed_loop")


def _add_passivity_maps_parser(sub) -> None:
    p = sub.add_parser(
        "passivity-maps",
        help="the truth plant's passivity index across mu, payload, workspace and C1, and the closed-loop study",
        description=(
            "Regenerates the passivity maps of the truth plant (nu against mu, payload scale, workspace and C1, "
            "with the undamped residue asymmetry) as JSON and PNG files, and the closed-loop study of eq. (54) "
            "as JSON, into --out; progress on stderr. The full set takes about 15 min on 2 CPUs."
        ),
    )
    p.add_argument("--model", metavar="PATH", type=Path, default=None,
                   help="rig parameter file (default: models/testbed.yaml of the package)")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs/passivity"),
                   help="output directory (default: docs/passivity)")
    p.add_argument("--modes-per-link", metavar="N", type=_positive_int, default=10,
                   help="assumed modes per link (default: 10)")
    p.add_argument("--workers", metavar="K", type=_positive_int, default=max(1, os.cpu_count() or 1),
                   help="worker processes (default: the number of CPUs)")
    p.add_argument("--only", metavar="NAME", nargs="+", choices=PASSIVITY_MAP_STUDIES,
                   default=list(PASSIVITY_MAP_STUDIES),
                   help=f"studies to run (default: all of {' '.join(PASSIVITY_MAP_STUDIES)})")
    p.set_defaults(func=cmd_passivity_maps)


def cmd_passivity_maps(args: argparse.Namespace) -> int:
    """``passivity-maps``: each study of ``--only`` as ``<name>.json`` (a map also ``<name>.png``) in ``--out``."""
    from drake_flexloop.analysis.passivity_maps import MAP_FILES, run_map
    from drake_flexloop.plots import save
    from drake_flexloop.plots.passivity_figures import MAP_FIGURES, PASSIVITY_DPI

    params, _ = _load_params(args)
    args.out.mkdir(parents=True, exist_ok=True)
    for key in args.only:
        progress = _StderrProgress(key, unit="points", elapsed=True)
        data = run_map(key, params, modes_per_link=args.modes_per_link, workers=args.workers, progress=progress)
        written = [args.out / f"{MAP_FILES[key]}.json"]
        written[0].write_text(json.dumps(data, indent=1), encoding="utf-8")
        if key in MAP_FIGURES:
            written.append(save(MAP_FIGURES[key](data), args.out / f"{MAP_FILES[key]}.png", dpi=PASSIVITY_DPI))
        print(f"{key}: {', '.join(str(path) for path in written)} ({data['wall_time_s']:.1f} s)")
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
                   help="output directory (default: docs/design_vs_truth)")
    p.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                   help="simulated time in s (default: the scenario's)")
    _one_line_usage_errors(p, "compare")
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """``compare``: :func:`~drake_flexloop.experiments.design_vs_truth.compare_plants`, its figure and JSON."""
    from drake_flexloop.experiments.design_vs_truth import compare_plants
    from drake_flexloop.plots import save
    from drake_flexloop.plots.simulation_figures import design_vs_truth_figure

    sc = _load_scenario(args.scenario, duration=args.duration)
    try:
        res = compare_plants(sc, progress=True)
    except ValueError as err:  # unknown basis, unreachable trajectory or pose, infeasible gains
        raise CliError(f"{args.scenario}: {err}") from None
    except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as err:  # Drake's integrator errors
        sys.stderr.write("\n")
        raise SimulationFailed(f"{args.scenario}: the simulation failed ({type(err).__name__}: {err})") from None
    png = save(design_vs_truth_figure(res, sc.name), args.out / f"{sc.name}_design_vs_truth.png")
    js = args.out / f"{sc.name}_design_vs_truth.json"
    js.write_text(json.dumps({"table": res["table"], "split_rms_m": res["split"]}, indent=2))
    print(f"{PROG} compare: {sc.name}, x-y payload error (rms, max) in mm")
    for row in res["table"]:
        print(f"  {row['plant']:>6} plant, {row['feedforward']:>5} feedforward: "
              f"{1000 * row['rms_error_m']:7.3f}, {1000 * row['max_error_m']:7.3f}")
    print("rms payload difference (mm): " + ", ".join(f"{k} {1000 * v:.3f}" for k, v in res["split"].items()))
    print(f"wrote {_display_path(png)}")
    print(f"wrote {_display_path(js)}")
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
                   help="output file (default: build/<scenario name>/animation.html)")
    p.add_argument("--exaggerate", metavar="K", type=_positive_float, default=DEFAULT_EXAGGERATION,
                   help="factor on the drawn deformation about each joint-to-joint chord "
                        f"(default: {DEFAULT_EXAGGERATION:g}; 1 draws the true shape)")
    p.add_argument("--duration", metavar="T", type=_positive_float, default=None,
                   help="simulated time in s (default: the scenario's)")
    p.add_argument("--fps", metavar="F", type=_positive_float, default=DEFAULT_FPS,
                   help=f"frames per second of the recording (default: {DEFAULT_FPS:g})")
    _one_line_usage_errors(p, "animate")
    p.set_defaults(func=cmd_animate)


def cmd_animate(args: argparse.Namespace) -> int:
    """``animate``: simulate a scenario and write its HTML animation to ``--out``."""
    from drake_flexloop.plots.animation import write_animation
    from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
    from drake_flexloop.experiments.scenario import load_scenario

    try:
        sc = load_scenario(args.scenario)
        sc = apply_overrides(sc, plant=args.plant, duration=args.duration)
    except OSError as err:
        raise CliError(f"cannot read scenario file {args.scenario}: {err.strerror or err}") from None
    except ValueError as err:  # missing file, malformed YAML, unknown key, out-of-range field
        raise CliError(str(err)) from None
    out = Path("build") / sc.name / "animation.html" if args.out is None else args.out
    try:
        built = build_scenario(sc)  # unknown basis, unreachable trajectory, infeasible gains
        result = run_scenario(sc, progress=True, built=built)
    except ValueError as err:  # includes unreachable or singular initial poses
        raise CliError(f"{args.scenario}: {err}") from None
    except (RuntimeError, ArithmeticError) as err:  # Drake's integrator errors: a diverging run
        sys.stderr.write("\n")
        raise SimulationFailed(f"{args.scenario}: the simulation failed ({type(err).__name__}: {err})") from None
    path = write_animation(result, out, exaggerate=args.exaggerate, fps=args.fps)
    s = result.summary
    print(f"{PROG} animate: {sc.name}, {sc.plant} plant, {s['sim_time_s']:g} s, "
          f"max tip deflection {1000 * s['max_tip_deflection_m']:.2f} mm drawn x{args.exaggerate:g}")
    print(f"wrote {_display_path(path)}")
    return 0


# ---------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``drake-flexloop`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="The two-arm flexible closed-loop rig of Damaren (IJRR 2000), with Drake.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_modes_parser(sub)
    _add_convergence_parser(sub)
    _add_bases_parser(sub)
    _add_simulate_parser(sub)
    _add_animate_parser(sub)
    _add_passivity_parser(sub)
    _add_passivity_maps_parser(sub)
    _add_compare_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``drake-flexloop`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    Bad input gives status 2 and one line ``drake-flexloop <command>: error:
    <message>`` on stderr; a failed simulation gives status 1 and such a
    line. Usage errors raise ``SystemExit(2)`` from argparse.
    """
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CliError as err:
        print(f"{PROG} {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return err.exit_status


if __name__ == "__main__":
    sys.exit(main())
