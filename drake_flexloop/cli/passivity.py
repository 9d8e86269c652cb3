"""The commands of the passivity analysis and the sweeps: ``passivity`` (one configuration: the positive-real
tests of tau_hat -> rhodot_mu and the closed loop), ``passivity-maps`` (the shipped maps and the closed-loop
study) and ``sweep`` (a sweep file's points on Dask, into one table)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from drake_flexloop.cli.common import (ESTIMATOR_CHOICES, ESTIMATOR_HELP, MAX_WORKERS, PROG, _C1,
                                       _MODES_PER_LINK, _MU, _RHO, CliError, SimulationFailed, _add_workers_flag,
                                       _float_in, _int_in, add_model_options, provenance_of)
from drake_flexloop.cli.inputs import (_build_rig, _check_basis, _ill_conditioned, _load_params, _model_basis,
                                       _pose_source)
from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.outputs import (PROVENANCE_FILE, OutputSet, check_out_folder, display_path, json_ready,
                                    write_provenance, writing)

__all__ = ["PASSIVITY_MAP_SWEEPS", "cmd_passivity", "cmd_passivity_maps", "cmd_sweep"]

#: The studies of ``passivity-maps --only``, in run order, and the shipped sweep (``sweeps/<name>.yaml``) each
#: runs.
PASSIVITY_MAP_SWEEPS = {"mu": "passivity_mu", "payload": "passivity_payload", "workspace": "passivity_workspace",
                        "C1": "passivity_C1", "closed_loop": "closed_loop_study"}
PASSIVITY_MAP_STUDIES = tuple(PASSIVITY_MAP_SWEEPS)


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
        "--rho", nargs=3, type=_RHO, metavar=("X", "Y", "PHI"), default=None,
        help="payload pose [x, y, phi] in m, m, rad (default: the model's reference_pose, -0.3 0.8 0)",
    )
    p.add_argument("--mu", type=_MU, default=None, help="mu of the mu-tip (7), in [0, 1] (default: controller.mu_line, 0.8)")
    p.add_argument("--C1", type=_C1, default=None, help="load share of arm 1, in (0, 1) (default: controller.C1, 0.5)")
    p.add_argument("--zeta-s", type=_float_in(0.0), default=0.0,
                   help="modal damping ratio added to the flexible modes, >= 0 (default 0)")
    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES, default="gauges",
                   help=ESTIMATOR_HELP + "; the closed-loop verdict is the loop's with this estimator (default: gauges)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument(
        "--out", metavar="DIR", type=Path, default=Path("build/passivity"),
        help="folder for the figures, replaced as a whole (default: build/passivity); ignored with --json",
    )
    p.set_defaults(func=cmd_passivity)


def cmd_passivity(args: argparse.Namespace) -> int:
    """``passivity``: the report of :func:`drake_flexloop.analysis.passivity_report.passivity_report`."""
    from drake_flexloop.analysis.passivity_report import REPORT_FIGURES, passivity_report, passivity_table
    from drake_flexloop.model.params import check_C1, check_mu
    from drake_flexloop.plots import save
    from drake_flexloop.plots.passivity_figures import PASSIVITY_DPI, REPORT_FIGURE_FUNCTIONS

    params, model = _load_params(args)
    try:
        mu = check_mu(params.controller.mu_line if args.mu is None else args.mu,
                      name="--mu" if args.mu is not None else f"{model}: controller.mu_line")
        C1 = check_C1(params.controller.C1 if args.C1 is None else args.C1,
                      name="--C1" if args.C1 is not None else f"{model}: controller.C1")
    except ValueError as err:
        raise CliError(str(err)) from None
    N = params.flexibility.analysis_modes_per_link if args.modes_per_link is None else args.modes_per_link
    basis = _model_basis(args, params, model)
    if not args.json:
        check_out_folder(args.out, "passivity",
                         owns=lambda name: name in REPORT_FIGURES.values() or name == PROVENANCE_FILE)
    rig = _build_rig(params, N, basis)
    rho, pose = _pose_source(args, rig, model)
    try:
        report = passivity_report(rig, args.plant, rho=rho, mu=mu, C1=C1, zeta_s=args.zeta_s,
                                  estimator=args.estimator, keep=not args.json)
    except (UnreachablePoseError, SingularConfigurationError) as err:
        raise CliError(f"{pose}: {err}") from None
    except np.linalg.LinAlgError as err:
        raise CliError(_ill_conditioned(basis, N, err)) from None
    report = {"model": model, **report}
    if args.json:
        print(json.dumps(json_ready(report), indent=2))
        return 0
    print(passivity_table(report, command=f"{PROG} passivity"))
    print()
    with writing(args.out), OutputSet(args.out) as outset:
        names = []
        for key, make in REPORT_FIGURE_FUNCTIONS.items():
            save(make(report), outset.path(REPORT_FIGURES[key]), dpi=PASSIVITY_DPI)
            names.append(REPORT_FIGURES[key])
        names.append(write_provenance(outset, provenance_of(args), names))
        outset.commit()
    for name in names:
        print(f"wrote {display_path(outset.final(name))}")
    return 0


# ---------------------------------------------------------------------------
# passivity-maps
# ---------------------------------------------------------------------------


def _add_passivity_maps_parser(sub) -> None:
    p = sub.add_parser(
        "passivity-maps",
        help="the truth plant's passivity index across mu, payload, workspace and C1, and the closed-loop study",
        description=(
            "Runs the shipped sweeps of the passivity maps of the truth plant (nu against mu, payload scale, "
            "workspace and C1, with the undamped residue asymmetry) and of the closed-loop study of eq. (54), each "
            "into --out/<sweep>/ (results.parquet and its figure), as 'drake-flexloop sweep' does. A study whose "
            "folder holds part of its points resumes. The full set takes about 5 min on 2 CPUs."
        ),
    )
    p.add_argument("--model", metavar="PATH", type=Path, default=None,
                   help="rig parameter file (default: models/testbed.yaml of the package)")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("docs/passivity"),
                   help="output folder; each study writes its own sub-folder (default: docs/passivity)")
    p.add_argument("--modes-per-link", metavar="N", type=_MODES_PER_LINK, default=None,
                   help="assumed modes per link, 1 to %d (default: the sweep files', 10)" % MAX_MODES_PER_LINK)
    _add_workers_flag(p)
    p.add_argument("--only", metavar="NAME", nargs="+", choices=PASSIVITY_MAP_STUDIES,
                   default=list(PASSIVITY_MAP_STUDIES),
                   help=f"studies to run (default: all of {' '.join(PASSIVITY_MAP_STUDIES)})")
    p.set_defaults(func=cmd_passivity_maps)


def cmd_passivity_maps(args: argparse.Namespace) -> int:
    """``passivity-maps``: the sweep of each study of ``--only`` into ``--out``/<sweep>/ with its figure."""
    from drake_flexloop.sweeps.spec import SweepFileError, load_sweep, with_fixed

    check_out_folder(args.out, "passivity-maps")
    model = None
    if args.model is not None:
        params, model = _load_params(args)
        _check_basis(params.flexibility.basis, f"{model}: flexibility.basis")
        model = str(Path(model).resolve())
    for key in args.only:
        try:
            sweep = with_fixed(load_sweep(PASSIVITY_MAP_SWEEPS[key]), modes_per_link=args.modes_per_link, model=model)
        except SweepFileError as err:
            raise CliError(str(err)) from None
        _run_sweep_cli(sweep, args.out / sweep.name, scheduler=None, workers=args.workers, label=key)
    return 0


def _run_sweep_cli(sweep, out: Path, *, scheduler, workers, label: str) -> None:
    """Run ``sweep`` into ``out`` (:func:`drake_flexloop.sweeps.runner.run_sweep`), draw its figure from the
    table, print one line. CliError (exit 2) for a folder of another sweep or a scheduler that cannot be
    used; SimulationFailed (exit 1) if the figure cannot be drawn from the table."""
    from drake_flexloop.parallel import SchedulerError
    from drake_flexloop.plots import save
    from drake_flexloop.plots.sweep_figures import SWEEP_DPI, SWEEP_FIGURES
    from drake_flexloop.sweeps.runner import RESULTS, SweepOutError, run_sweep

    t0 = time.perf_counter()
    try:
        table = run_sweep(sweep, out, scheduler=scheduler, workers=workers)
    except (SweepOutError, SchedulerError) as err:
        raise CliError(str(err)) from None
    written = [out / RESULTS]
    counts = table["status"].value_counts().to_dict()
    text = ", ".join(f"{counts.get(k, 0)} {k}" for k in ("ok", "failed", "diverged"))
    note = ""
    if sweep.figure is not None and counts.get("ok", 0) == 0:
        note = f"; no point ok, so no {sweep.figure}.png"
    elif sweep.figure is not None:
        try:
            fig = SWEEP_FIGURES[sweep.figure](table)
        except Exception as err:  # the table is written; the figure of it failed
            raise SimulationFailed(f"{label}: the table {out / RESULTS} is written, but drawing {sweep.figure} "
                                   f"from it failed: {type(err).__name__}: {err}") from None
        written.append(save(fig, out / f"{sweep.figure}.png", dpi=SWEEP_DPI))
    print(f"{label}: {len(table)} points ({text}) in {time.perf_counter() - t0:.1f} s: "
          f"{', '.join(str(p) for p in written)}{note}")


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------


def _add_sweep_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="a sweep file's points (simulations, passivity points, closed-loop verdicts) on Dask, into one table",
        description=(
            "Runs every point of the sweep file SWEEP (a path, or the name of a shipped sweep: smoke, passivity_10k, "
            "monte_carlo_l1, passivity_mu, passivity_payload, passivity_workspace, passivity_C1, closed_loop_study) "
            "on Dask "
            "and writes DIR/results.parquet, one row per point with its settings, its figures, status (ok, failed, "
            "diverged), error and wall time. Without --scheduler an embedded cluster of --workers processes runs "
            "it; with it, the cluster of that scheduler. Rerun into the same --out, a sweep skips the points it "
            "has done; progress on stderr."
        ),
    )
    p.add_argument("sweep", metavar="SWEEP", help="sweep file (YAML), or a shipped sweep's name")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="output folder, this sweep's alone (default: build/sweeps/<name>)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="a Dask scheduler's address, e.g. tcp://host:8786 (default: an embedded cluster)")
    p.add_argument("--workers", metavar="K", type=_int_in(1, MAX_WORKERS), default=None,
                   help="worker processes of the embedded cluster, 1 to %d (default: the number of CPUs)"
                        % MAX_WORKERS)
    p.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    """``sweep``: every point of the sweep file into ``--out``/results.parquet."""
    from drake_flexloop.sweeps.spec import SweepFileError, load_sweep

    if args.scheduler is not None and args.workers is not None:
        raise CliError("--workers is for the embedded cluster; with --scheduler the cluster's workers run it")
    try:
        sweep = load_sweep(args.sweep)
    except SweepFileError as err:
        raise CliError(str(err)) from None
    out = args.out if args.out is not None else Path("build") / "sweeps" / sweep.name
    check_out_folder(out, "sweep")
    _run_sweep_cli(sweep, out, scheduler=args.scheduler, workers=args.workers, label=sweep.name)
    return 0
