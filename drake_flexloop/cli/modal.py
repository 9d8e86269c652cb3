"""The commands of the modal analysis, eq. (22): ``modes`` (one pose: frequencies against Table 3, J_alpha,
Figs. 4-7), ``convergence`` (the frequencies against N) and ``bases`` (the assumed-mode bases compared)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.cli.common import (PROG, _MODES_PER_LINK, _RHO, CliError, _int_in, _StderrProgress,
                                       add_model_options, provenance_of)
from drake_flexloop.cli.inputs import (_build_rig, _ill_conditioned, _load_params, _model_basis, _pose_source)
from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.outputs import (PROVENANCE_FILE, FileBatch, OutputSet, check_out_folder, write_provenance,
                                    writing)

__all__ = ["MODES_FIGURES", "cmd_modes", "cmd_convergence", "cmd_bases"]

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
#: Modes per link of the convergence table and of its (denser) figure.
CONVERGENCE_TABLE_N = (2, 10, 20, 40)
CONVERGENCE_FIGURE_N = (2, 3, 4, 5, 6, 8, 10, 12, 14, 17, 20, 24, 28, 34, 40)
#: Largest ``--sweep-points`` of ``modes`` (each point is one eigenproblem (22) per sweep).
MAX_SWEEP_POINTS = 1000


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
        "--rho", nargs=3, type=_RHO, metavar=("X", "Y", "PHI"), default=None,
        help="payload pose [x, y, phi] in m, m, rad (default: the model's reference_pose, -0.3 0.8 0)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument(
        "--out", metavar="DIR", type=Path, default=Path("build/modes"),
        help="folder for the figures, replaced as a whole (default: build/modes); ignored with --json",
    )
    p.add_argument(
        "--sweep-points", metavar="K", type=_int_in(2, MAX_SWEEP_POINTS, reason=": each point is one eigenproblem (22)"),
        default=31,
        help="points of the eps_P sweep (Fig. 5) and of the y sweep (Figs. 6-7), 2 to %d (default: 31)"
        % MAX_SWEEP_POINTS,
    )
    p.set_defaults(func=cmd_modes)


def _modes_owns(name: str) -> bool:
    return name in MODES_FIGURES.values() or name == PROVENANCE_FILE


def _modes_figures(ma, params: RigParams, args: argparse.Namespace, outset) -> list[str]:
    """Write Figs. 4-7 into the set ``outset``; returns the file names."""
    from drake_flexloop.analysis.modal_sweeps import nodal_quality_vs_payload_scale, sweep_y
    from drake_flexloop.plots import modal_figures as figures
    from drake_flexloop.plots import save

    rho, N, basis = ma.rho, ma.rig.N, ma.rig.basis_name
    k = args.sweep_points
    fig = figures.mode_shapes_figure(ma, n_modes=min(6, ma.rig.n_e))
    save(fig, outset.path(MODES_FIGURES[4]))

    eps = np.logspace(np.log10(EPS_P_RANGE[0]), np.log10(EPS_P_RANGE[1]), k)
    data5 = nodal_quality_vs_payload_scale(
        params, eps, N, rho=rho, basis=basis, progress=_StderrProgress("Fig. 5 sweep, eps_P")
    )
    save(figures.nodal_quality_vs_payload_scale_figure(data5), outset.path(MODES_FIGURES[5]))

    ys = np.linspace(Y_RANGE[0], Y_RANGE[1], k)
    data67 = sweep_y(
        params, ys, x=float(rho[0]), phi=float(rho[2]), modes_per_link=N, basis=basis,
        progress=_StderrProgress("Figs. 6-7 sweep, y"),
    )
    for y, reason in data67["skipped"]:
        print(f"{PROG} modes: skipped y = {y:g} m in Figs. 6-7: {reason}", file=sys.stderr)
    save(figures.nodal_quality_vs_y_figure(data67), outset.path(MODES_FIGURES[6]))
    save(figures.frequencies_vs_y_figure(data67), outset.path(MODES_FIGURES[7]))
    return [MODES_FIGURES[i] for i in (4, 5, 6, 7)]


def _modal(rig, rho, pose: str):
    """:func:`~drake_flexloop.model.modal.modal_analysis` at ``rho``, with errors named after ``pose``."""
    from drake_flexloop.model.modal import modal_analysis

    try:
        return modal_analysis(rig, rho)
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError(f"{pose}: {err}") from None
    except np.linalg.LinAlgError as err:
        raise CliError(_ill_conditioned(rig.basis_name, rig.N, err)) from None


def cmd_modes(args: argparse.Namespace) -> int:
    """``modes``: modal analysis at ``--rho``; JSON on stdout, or a table and Figs. 4-7."""
    from drake_flexloop.analysis.modes_report import modes_report, modes_table

    params, model = _load_params(args)
    N = params.flexibility.analysis_modes_per_link if args.modes_per_link is None else args.modes_per_link
    basis = _model_basis(args, params, model)
    if not args.json:
        check_out_folder(args.out, "modes", owns=_modes_owns)
    rig = _build_rig(params, N, basis)
    rho, pose = _pose_source(args, rig, model)
    ma = _modal(rig, rho, pose)
    report = modes_report(ma, model)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(modes_table(report, command=f"{PROG} modes"))
    print()
    with writing(args.out), OutputSet(args.out) as outset:
        names = _modes_figures(ma, params, args, outset)
        names.append(write_provenance(outset, provenance_of(args), names))
        outset.commit()
    for name in names:
        print(f"wrote {outset.final(name)}")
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
                   help="output folder; only the two files are replaced (default: docs)")
    p.add_argument("--table-modes", metavar="N", nargs="+", type=_MODES_PER_LINK, default=list(CONVERGENCE_TABLE_N),
                   help="modes per link of the table columns (default: 2 10 20 40)")
    p.add_argument("--figure-modes", metavar="N", nargs="+", type=_MODES_PER_LINK,
                   default=list(CONVERGENCE_FIGURE_N),
                   help="modes per link of the figure (default: 2 ... 40); the table's are added")
    p.add_argument("--n-modes", metavar="K", type=_int_in(1), default=8,
                   help="number of frequencies, lowest first, at most 4 x the smallest --table-modes (default: 8)")
    p.set_defaults(func=cmd_convergence)


def cmd_convergence(args: argparse.Namespace) -> int:
    """``convergence``: write ``convergence.md`` and ``convergence.png`` into ``--out``."""
    from drake_flexloop.analysis.frequency_convergence import convergence_markdown, frequency_convergence
    from drake_flexloop.plots import save
    from drake_flexloop.plots.convergence_figures import frequency_convergence_figure

    params, model = _load_params(args)
    basis = _model_basis(args, params, model)
    n_min = min(args.table_modes)
    if args.n_modes > 4 * n_min:
        raise CliError(f"argument --n-modes: {args.n_modes} is more than the 4N = {4 * n_min} frequencies of the "
                       f"table's N = {n_min} column (--table-modes); valid: 1 to {4 * n_min}")
    check_out_folder(args.out, "convergence")
    Ns = sorted(set(args.table_modes) | set(args.figure_modes) | {10})
    try:
        data = frequency_convergence(
            params, Ns, n_modes=args.n_modes, basis=basis, progress=_StderrProgress("convergence, N")
        )
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError("{}: reference_pose = [{:g}, {:g}, {:g}]: {}".format(model, *params.reference_pose, err)) from None
    except ValueError as err:  # an ill-conditioned basis at one of the N
        raise CliError(str(err)) from None
    except np.linalg.LinAlgError as err:
        raise CliError(_ill_conditioned(basis, max(Ns), err)) from None
    with writing(args.out), FileBatch(args.out) as batch:
        save(frequency_convergence_figure(data), batch.path("convergence.png"))
        text = convergence_markdown(data, args.table_modes, figure_file="convergence.png", source=model)
        batch.path("convergence.md").write_text(text, encoding="utf-8")
        batch.commit()
    print(f"wrote {batch.final('convergence.md')}")
    print(f"wrote {batch.final('convergence.png')}")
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
    p.add_argument("--max-modes-per-link", metavar="N", type=_MODES_PER_LINK, default=40,
                   help="largest number of functions per link, 1 to %d (default: 40)" % MAX_MODES_PER_LINK)
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs"),
                   help="output folder; only the two files are replaced (default: docs)")
    p.set_defaults(func=cmd_bases)


def cmd_bases(args: argparse.Namespace) -> int:
    """``bases``: write ``basis_convergence.md`` and ``basis_convergence.png`` into ``--out``."""
    from drake_flexloop.analysis.basis_convergence import convergence_study, format_report
    from drake_flexloop.plots import save
    from drake_flexloop.plots.convergence_figures import basis_convergence_figure

    params, model = _load_params(args)
    check_out_folder(args.out, "bases")
    try:
        study = convergence_study(
            params, bases=args.bases, counts=range(1, args.max_modes_per_link + 1),
            progress=lambda msg: print(f"{PROG} bases: {msg}", file=sys.stderr, flush=True),
        )
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError("{}: reference_pose = [{:g}, {:g}, {:g}]: {}".format(model, *params.reference_pose, err)) from None
    except ValueError as err:  # an unknown basis of --bases (named), a bad count
        raise CliError(str(err)) from None
    with writing(args.out), FileBatch(args.out) as batch:
        save(basis_convergence_figure(study), batch.path("basis_convergence.png"))
        batch.path("basis_convergence.md").write_text(
            format_report(study, figure="basis_convergence.png", command=f"{PROG} bases"), encoding="utf-8")
        batch.commit()
    print(f"wrote {batch.final('basis_convergence.md')}")
    print(f"wrote {batch.final('basis_convergence.png')}")
    return 0
