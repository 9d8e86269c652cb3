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
    override the file (``--plant``, ``--sensors``, ``--estimator``,
    ``--no-noise``, ``--feedforward``, ``--modes-per-link``, ``--basis``,
    ``--C1``, ``--mu``, ``--duration``).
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
    eigenvalues (:mod:`drake_flexloop.analysis.passivity_report`), whose verdict
    ``closed_loop_stable`` is that of the loop with ``--estimator`` (the rig's
    gauge fit, default, or the exact mu-tip); ``--json`` prints one JSON
    object, otherwise a table and figures into ``--out``.

``passivity-maps``
    Regenerates the passivity maps of the truth plant (the index against mu,
    payload scale, workspace and C1; :mod:`drake_flexloop.analysis.passivity_maps`)
    as JSON and PNG files and the closed-loop study as JSON into ``--out``
    (default ``docs/passivity``), with ``--workers`` processes.

``realism``
    The rig-realism study (:mod:`drake_flexloop.analysis.rig_realism`): each
    scenario at N = 2..10 with each variant of the rig's physics, the sampled
    loop's linear growth rate and the nonlinear run, and the encoder
    resolution; writes ``rig_realism.md``, ``rows.json`` and the figures
    into ``--out`` (default ``build/realism``) as one set, with ``--workers``
    processes (the repository keeps a copy in ``docs/rig_realism.md``).

``tracking``
    The tracking study (:mod:`drake_flexloop.experiments.tracking`): every
    feedforward and reference option (the paper's, the full rigid one, the
    complete reference of eq. 47, the flexible inverse) on the design plant
    and the truth plant at N = 2 and 10, ideal and 1 ms sensors, L1 and the
    circle; writes ``tracking.md``, ``rows.json`` and the figures into
    ``--out`` (default ``build/tracking``) as one set, with ``--workers``
    processes (the repository keeps a copy in ``docs/tracking/``).

``learn``
    Iterative learning of the flexible feedforward on a scenario
    (:mod:`drake_flexloop.experiments.learning`): each run inverts the design
    plant along the path corrected by the filtered error of the run before;
    writes ``learning.md``, ``learning.json`` and ``learning.png`` into
    ``--out`` (default ``build/learning/<scenario>``).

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
``--modes-per-link`` and ``--basis``; give every number option a type of
:func:`_float_in` or :func:`_int_in`, so that NaN, inf and out-of-range
values are usage errors naming the flag) and sets ``func=cmd_<name>``, call
it from :func:`build_parser`, and make ``cmd_<name>(args) -> int`` raise
:class:`CliError` for bad input, check ``--out`` with :func:`check_out_folder`
(or :func:`check_out_file`) before computing anything, and write its files
through :class:`OutputSet` (a folder of its own) or :class:`FileBatch` (files
in a shared folder).

Outputs. A command that owns its ``--out`` folder (``simulate``, ``modes``,
``passivity``, ``realism``) writes the whole set into a temporary folder beside
it (``.<name>.tmp-<pid>-...``) and swaps it into place at the end, so the folder
holds either the previous complete set or the new one; an existing folder is
replaced only if it holds nothing but files the command writes. Commands
whose folder is shared with other files (``convergence``, ``bases``,
``passivity-maps``, ``compare``, and ``animate`` for its one file) write each
file beside its target and rename it over the target at the end. On failure
or Ctrl-C nothing is left behind. ``summary.json`` and the NPZ of
``simulate``, and ``provenance.json`` of ``modes`` and ``passivity``, record
the command line, the scenario and its file, the seed, the package version
and, from a git checkout, the commit (:func:`provenance`).

Exit status (:data:`EXIT_STATUS`, also in ``drake-flexloop --help``): 0
success; 1 the computation failed (a simulation stopped by the divergence
guard, an integrator failure); 2 bad input, every case (a flag value that is
not a finite number in its range, a missing, unreadable, binary or malformed
model or scenario file, an unknown or ill-conditioned basis, an unreachable
or singular pose, an ``--out`` that cannot be written, a flag the scenario
does not use, usage errors); 130 interrupted (Ctrl-C). Every failure is one
line on stderr, ``drake-flexloop <command>: error: <message>`` (``...:
interrupted`` for Ctrl-C), without a traceback. :func:`main` returns the
status, except for usage errors, where argparse raises ``SystemExit(2)``.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import datetime
import errno
import functools
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_flexloop import __version__
from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH, load_rig

__all__ = [
    "CliError",
    "SimulationFailed",
    "EXIT_STATUS",
    "main",
    "build_parser",
    "add_model_options",
    "check_out_folder",
    "check_out_file",
    "OutputSet",
    "FileBatch",
    "provenance",
    "cmd_modes",
    "cmd_convergence",
    "cmd_bases",
    "cmd_simulate",
    "cmd_animate",
    "cmd_passivity",
    "cmd_passivity_maps",
    "cmd_realism",
    "cmd_tracking",
    "cmd_learn",
    "cmd_compare",
    "SIMULATE_FIGURES",
    "MODES_FIGURES",
    "MAX_FPS",
]

PROG = "drake-flexloop"

#: The exit-code contract, as ``drake-flexloop --help`` prints it.
EXIT_STATUS = """\
exit status:
  0    success
  1    the computation failed: a simulation stopped by the divergence guard, an integrator failure
  2    bad input, every case: a flag value that is not a finite number in its range; a missing,
       unreadable, binary or malformed model or scenario file; an unknown or ill-conditioned
       basis; an unreachable or singular pose; an --out that cannot be written; a flag the
       scenario does not use; usage errors (no command: the commands are listed, status 2)
  130  interrupted (Ctrl-C); nothing is left half-written in --out
Every failure is one line on stderr, "drake-flexloop COMMAND: error: MESSAGE", without a traceback."""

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
#: The provenance file of the sets of ``modes`` and ``passivity`` (``simulate`` keeps it in summary.json).
PROVENANCE_FILE = "provenance.json"
#: Largest ``--fps`` of ``animate``: every frame is stored in the page (about 1.5 kB per frame and second).
MAX_FPS = 240.0
#: Largest ``--exaggerate`` of ``animate``.
MAX_EXAGGERATION = 1000.0
#: Largest ``--sweep-points`` of ``modes`` (each point is one eigenproblem (22) per sweep).
MAX_SWEEP_POINTS = 1000
#: Largest ``--workers`` of ``passivity-maps``.
MAX_WORKERS = 256
#: Why N is bounded, for the messages of the ``--modes-per-link`` options.
N_LIMIT_REASON = (
    " per link: the cost grows as N^3, about 40 s and 0.2 GB for one pose at N = 200 and minutes and 2 GB at "
    "N = 1000 (modes repeats it at 2 x --sweep-points poses), and beyond 200 the bases' accuracy is not verified"
)


class CliError(Exception):
    """Bad input to a command; :func:`main` prints it on one line and exits with 2."""

    exit_status = 2


class SimulationFailed(CliError):
    """A computation that failed (a diverging simulation, an integrator failure); exit status 1."""

    exit_status = 1


# ---------------------------------------------------------------------------
# Number options: finite, in range, or a usage error naming the flag
# ---------------------------------------------------------------------------


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


def _float_in(low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
              high_open: bool = False, note: str = "") -> Callable[[str], float]:
    """An argparse ``type``: a finite float in the interval, else a message with the value and the interval.

    argparse puts the flag in front (``argument --mu: inf is not a finite
    number; valid: [0, 1] ...``).
    """
    lo = "(" if low_open or low == -math.inf else "["
    hi = ")" if high_open or high == math.inf else "]"
    interval = "finite numbers" if (low, high) == (-math.inf, math.inf) else f"{lo}{_fmt(low)}, {_fmt(high)}{hi}"
    valid = interval + (f" {note}" if note else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; valid: {valid}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number; valid: {valid}")
        above = value > low if low_open else value >= low
        below = value < high if high_open else value <= high
        if not (above and below):
            raise argparse.ArgumentTypeError(f"{text} is out of range; valid: {valid}")
        return value

    parse.__name__ = "number"
    return parse


def _int_in(low: int, high: int | None = None, *, reason: str = "") -> Callable[[str], int]:
    """An argparse ``type``: an integer in [low, high], else a message with the value, the range and ``reason``.

    ``reason`` follows "above the limit of <high>" as is (start it with " per link: ..." or ": ...").
    """
    valid = f"integers >= {low}" if high is None else f"{low} to {high}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; valid: {valid}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value} is out of range; valid: {valid}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"{value} is above the limit of {high}{reason}; valid: {valid}")
        return value

    parse.__name__ = "integer"
    return parse


_POSITIVE_DURATION = _float_in(0.0, low_open=True, note="s")
_MODES_PER_LINK = _int_in(1, MAX_MODES_PER_LINK, reason=N_LIMIT_REASON)
_RHO = _float_in(note="(x and y in m, phi in rad)")
_MU = _float_in(0.0, 1.0, note="(eq. 7: mu = 0 joints only, 1 the payload)")
_C1 = _float_in(0.0, 1.0, low_open=True, high_open=True,
                note="(load share of arm 1, C2 = 1 - C1; the paper disallows 0 and 1, Section 4)")


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """Register ``--model``, ``--modes-per-link`` and ``--basis`` on a subcommand."""
    parser.add_argument(
        "--model", metavar="PATH", type=Path, default=None,
        help="rig parameter file (default: models/testbed.yaml of the package)",
    )
    parser.add_argument(
        "--modes-per-link", metavar="N", type=_MODES_PER_LINK, default=None,
        help="assumed modes per link, 1 to %d (default: flexibility.analysis_modes_per_link of the model, 10)"
        % MAX_MODES_PER_LINK,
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
    except (ValueError, OSError):  # another drive on Windows; a vanished working directory
        return str(path)


# ---------------------------------------------------------------------------
# Input files: model, scenario, basis
# ---------------------------------------------------------------------------


def _not_text(err: UnicodeDecodeError) -> str:
    return f"it is not a text file (byte 0x{err.object[err.start]:02x} at offset {err.start} is not UTF-8)"


def _load_params(args: argparse.Namespace) -> tuple[RigParams, str]:
    """The model of ``--model`` (or the default) and its name for messages."""
    path = DEFAULT_RIG_PATH if args.model is None else args.model
    shown = _display_path(path)
    where = f"--model {shown}" if args.model is not None else f"model file {shown}"
    if Path(path).is_dir():
        raise CliError(f"{where}: cannot read model file: it is a directory; valid: a rig YAML file")
    try:
        params = load_rig(path)
    except OSError as err:
        raise CliError(f"{where}: cannot read model file: {err.strerror or err}; valid: a readable rig YAML file") from None
    except UnicodeDecodeError as err:
        raise CliError(f"{where}: cannot read model file: {_not_text(err)}; valid: a rig YAML file") from None
    except ValueError as err:  # malformed YAML, a missing or unknown key, a value out of range: names the field
        raise CliError(str(err)) from None
    return params, shown


def _check_basis(basis: str, where: str) -> None:
    """CliError unless ``basis`` is a registered basis; ``where`` names its source (flag or field)."""
    from drake_flexloop.model.bases import available_bases

    if basis not in available_bases():
        named = f"{where} {basis}" if where.startswith("--") else f"{where} = {basis!r}"
        raise CliError(f"{named} is not a known basis; valid: {', '.join(available_bases())}")


def _model_basis(args: argparse.Namespace, params: RigParams, model: str) -> str:
    """The basis of ``--basis``, else the model file's ``flexibility.basis``, checked and named by source."""
    if args.basis is not None:
        _check_basis(args.basis, "--basis")
        return args.basis
    _check_basis(params.flexibility.basis, f"{model}: flexibility.basis")
    return params.flexibility.basis


def _build_rig(params: RigParams, modes_per_link: int, basis: str):
    from drake_flexloop.model.rig import build_rig

    try:
        return build_rig(params, modes_per_link=modes_per_link, basis=basis)
    except ValueError as err:  # bad N, an ill-conditioned basis (the message says what to use)
        raise CliError(str(err)) from None
    except np.linalg.LinAlgError as err:
        raise CliError(_ill_conditioned(basis, modes_per_link, err)) from None


def _ill_conditioned(basis: str, N: int, err: Exception) -> str:
    return (f"basis {basis!r} at N = {N} per link: the eigenproblem failed ({_one_line(str(err))}), "
            "the basis is numerically ill-conditioned there; use basis 'legendre' or fewer functions per link")


def _pose_source(args: argparse.Namespace, rig, model: str) -> tuple[np.ndarray, str]:
    """The pose of ``--rho``, else the model file's ``reference_pose``, and how to name it in a message."""
    if args.rho is not None:
        rho = np.asarray(args.rho, dtype=float)
        return rho, "--rho {:g} {:g} {:g}".format(*rho)
    rho = rig.reference_pose
    return rho, "{}: reference_pose = [{:g}, {:g}, {:g}]".format(model, *rho)


def _load_scenario(scenario: str, **overrides):
    """The scenario ``scenario`` (a name in diagrams/ or a YAML path) with ``apply_overrides(**overrides)``."""
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import apply_overrides

    try:
        sc = load_scenario(scenario)
    except OSError as err:
        raise CliError(f"cannot read scenario file {scenario}: {err.strerror or err}") from None
    except UnicodeDecodeError as err:
        raise CliError(f"cannot read scenario file {scenario}: {_not_text(err)}; valid: a scenario YAML file") from None
    except ValueError as err:  # missing file, malformed YAML, unknown key, out-of-range field
        raise CliError(str(err)) from None
    _check_output_name(sc.name, scenario)
    try:
        return apply_overrides(sc, **overrides)
    except ValueError as err:
        raise CliError(f"{scenario}: {err}") from None


def _check_output_name(name: str, scenario: str) -> None:
    """CliError unless the scenario ``name`` can name files inside ``--out`` (no path, no hidden file)."""
    bad = (not name.strip() or name != name.strip() or name.startswith(".") or len(name.encode()) > 200
           or any(c in name for c in "/\\\0:") or any(ord(c) < 32 for c in name))
    if bad:
        raise CliError(
            f"{scenario}: name = {name!r} cannot name the output files (it would write outside --out or a hidden "
            "file); valid: a non-empty file name without '/', '\\\\', ':' or a leading '.', e.g. my_run"
        )


# ---------------------------------------------------------------------------
# Outputs: checked before anything runs, written as a whole or not at all
# ---------------------------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _as_created(path: Path, *, folder: bool) -> None:
    """Give a path made by ``tempfile`` (mode 0700 or 0600) the mode a plain mkdir or open would have."""
    os.chmod(path, (0o777 if folder else 0o666) & ~_umask())


def _nearest_existing(path: Path) -> Path:
    """``path`` if it exists (as anything), else its nearest existing ancestor (absolute)."""
    p = Path(os.path.abspath(path))
    while not (p.exists() or p.is_symlink()) and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, flag: str, shown: str) -> None:
    """CliError unless a folder can be made (and removed) in ``folder``: the real test, also for root."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".drake-flexloop-probe-", dir=folder))
    except OSError as err:
        raise CliError(f"{flag} {shown}: cannot write in {_display_path(folder)} ({err.strerror or err}); "
                       "valid: a place you can write in") from None


def _replaceable_entries(folder: Path, owns: Callable[[str], bool]) -> list[str]:
    """Entries of ``folder`` that are not plain files named as ``owns`` accepts."""
    foreign = []
    for entry in sorted(os.listdir(folder)):
        p = folder / entry
        if p.is_symlink() or not p.is_file() or not owns(entry):
            foreign.append(entry + ("/" if p.is_dir() and not p.is_symlink() else ""))
    return foreign


def check_out_folder(path: Path, command: str, *, owns: Callable[[str], bool] | None = None,
                     flag: str = "--out") -> None:
    """Check, before anything runs, that ``path`` can become an output folder; CliError (exit 2) if not.

    Refused: an existing file at ``path``, a path under a file, a place
    where nothing can be written. With ``owns`` (a folder that
    :class:`OutputSet` replaces as a whole) also a folder holding entries
    that ``owns`` does not accept (files the command does not write), and
    the working folder or one holding it.
    """
    p = Path(path)
    shown = _display_path(p)
    if p.exists() and not p.is_dir():
        raise CliError(f"{flag} {shown} is a file; valid: a folder (an existing one or one to be created)")
    anchor = _nearest_existing(p)
    if not anchor.is_dir():
        raise CliError(f"{flag} {shown} is under {_display_path(anchor)}, which is a file, not a folder; "
                       "valid: a folder path")
    if owns is None:
        _probe_writable(anchor, flag, shown)
        return
    if p.is_dir():
        real, cwd = p.resolve(), Path.cwd().resolve()
        if real == cwd or real in cwd.parents:
            raise CliError(f"{flag} {shown} is the working folder or holds it, and {command} replaces its "
                           "--out folder as a whole; valid: a folder of its own, e.g. build/<name>")
        try:
            foreign = _replaceable_entries(p, owns)
        except OSError as err:
            raise CliError(f"{flag} {shown}: cannot list the folder ({err.strerror or err})") from None
        if foreign:
            listed = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise CliError(f"{flag} {shown} holds files that {command} does not write ({listed}), and the new set "
                           f"replaces the folder as a whole; valid: a new or empty folder, or one holding an "
                           f"earlier {command} set")
    _probe_writable(_nearest_existing(p.parent), flag, shown)


def check_out_file(path: Path, *, suffixes: Sequence[str] = (".html",), flag: str = "--out") -> None:
    """Check, before anything runs, that the file ``path`` can be written; CliError (exit 2) if not."""
    p = Path(path)
    shown = _display_path(p)
    if p.is_dir():
        raise CliError(f"{flag} {shown} is a folder; valid: a file path ending in {' or '.join(suffixes)}")
    if p.suffix.lower() not in suffixes:
        raise CliError(f"{flag} {shown} does not end in {' or '.join(suffixes)}; valid: a file path such as "
                       f"build/run/animation{suffixes[0]}")
    anchor = _nearest_existing(p.parent)
    if not anchor.is_dir():
        raise CliError(f"{flag} {shown} is under {_display_path(anchor)}, which is a file, not a folder; "
                       "valid: a file path in a folder")
    _probe_writable(anchor, flag, shown)


@contextlib.contextmanager
def _signals_deferred():
    """Hold SIGINT back while files are renamed into place (delivered, as KeyboardInterrupt, after)."""
    can = hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread()
    if can:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if can:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _exchange(a: Path, b: Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


class OutputSet:
    """A folder written as one set: files go to :meth:`path` (a temporary folder beside ``target``),
    and :meth:`commit` swaps it into place, replacing the previous set.

    Use as a context manager: leaving it without :meth:`commit` (an error, Ctrl-C) removes the
    temporary folder, and ``target`` keeps its previous contents. The temporary folder is made
    in the nearest existing ancestor of ``target`` (the same file system), named
    ``.<name>.tmp-<pid>-...``; missing parents of ``target`` are made at the commit only.
    """

    def __init__(self, target: Path):
        self.target = Path(target)
        self._abs = Path(os.path.abspath(target))
        self.tmp: Path | None = None

    def __enter__(self) -> OutputSet:
        where = _nearest_existing(self._abs.parent)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self._abs.name}.tmp-{os.getpid()}-", dir=where))
        _as_created(self.tmp, folder=True)
        return self

    def path(self, name: str) -> Path:
        """Where to write the set's file ``name`` now."""
        return self.tmp / name

    def final(self, name: str) -> Path:
        """Where the file ``name`` will be after :meth:`commit` (as the user gave ``target``)."""
        return self.target / name

    def commit(self) -> None:
        """Move the set into place: the previous set (if any) is replaced in one step and removed."""
        with _signals_deferred():
            parent = self._abs.parent
            parent.mkdir(parents=True, exist_ok=True)
            if self.tmp.parent != parent:
                moved = parent / self.tmp.name
                os.rename(self.tmp, moved)
                self.tmp = moved
            old = None
            if self._abs.exists() or self._abs.is_symlink():
                if _exchange(self.tmp, self._abs):
                    old = self.tmp
                else:
                    old = Path(tempfile.mkdtemp(prefix=f".{self._abs.name}.old-{os.getpid()}-", dir=parent))
                    os.rmdir(old)
                    os.rename(self._abs, old)
                    os.rename(self.tmp, self._abs)
            else:
                os.rename(self.tmp, self._abs)
            self.tmp = None
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, *exc) -> bool:
        if self.tmp is not None:
            with _signals_deferred():  # a second Ctrl-C must not leave half a temporary folder
                shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        return False


class FileBatch:
    """Files for a shared folder, each written beside its target and renamed over it at :meth:`commit`.

    The same interface as :class:`OutputSet` (:meth:`path`, :meth:`final`,
    :meth:`commit`, a context manager that removes what was not committed),
    for folders that hold other files too (``docs/``): only the batch's own
    files are replaced. ``folder`` is made at the commit if missing.
    """

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self._staged: dict[str, Path] = {}

    def __enter__(self) -> FileBatch:
        self._where = _nearest_existing(self.folder)
        return self

    def path(self, name: str) -> Path:
        """Where to write the file ``name`` now (a hidden file with the same suffix)."""
        suffix = Path(name).suffix
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.tmp-{os.getpid()}-", suffix=suffix, dir=self._where)
        os.close(fd)
        self._staged[name] = Path(tmp)
        _as_created(Path(tmp), folder=False)
        return Path(tmp)

    def final(self, name: str) -> Path:
        return self.folder / name

    def commit(self) -> None:
        """Rename every written file over its target."""
        with _signals_deferred():
            self.folder.mkdir(parents=True, exist_ok=True)
            for name, tmp in list(self._staged.items()):
                os.replace(tmp, self.folder / name)
                del self._staged[name]

    def __exit__(self, *exc) -> bool:
        with _signals_deferred():
            for tmp in self._staged.values():
                with contextlib.suppress(OSError):
                    tmp.unlink()
        self._staged.clear()
        return False


@functools.lru_cache(maxsize=1)
def _git_state() -> tuple[str, bool] | None:
    """(commit, modified) of the git checkout the package runs from, or None (not a checkout, no git)."""
    pkg = Path(__file__).resolve().parent

    def git(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run(["git", "-C", str(pkg), *argv], capture_output=True, text=True, timeout=10,
                              stdin=subprocess.DEVNULL)

    try:
        # the package's own files must be tracked: a wheel installed into a venv inside some other
        # checkout is not "running from a checkout"
        if git("ls-files", "--error-unmatch", Path(__file__).name).returncode != 0:
            return None
        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        status = git("status", "--porcelain", "--untracked-files=no", "--", ".")
        return head.stdout.strip(), bool(status.stdout.strip())
    except (OSError, subprocess.SubprocessError):
        return None


def _version_text() -> str:
    git = _git_state()
    if git is None:
        return f"{PROG} {__version__}"
    return f"{PROG} {__version__} (git {git[0][:12]}{', with uncommitted changes' if git[1] else ''})"


def _json_value(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    return value


def provenance(args: argparse.Namespace, *, scenario=None, scenario_file: str | None = None) -> dict[str, Any]:
    """Where a set of results came from: the command line, the scenario, the seed, the version, the commit.

    ``overrides`` has every option given on the command line (with its
    parsed value); ``git_commit`` and ``git_modified`` (uncommitted changes
    to the package) are present only when the package runs from a git checkout.
    """
    parser = getattr(args, "_parser", None)
    overrides = {}
    for action in getattr(parser, "_actions", []):
        if not action.option_strings or action.dest in ("help", "json"):
            continue
        value = getattr(args, action.dest, None)
        if value != action.default:
            overrides[max(action.option_strings, key=len)] = _json_value(value)
    record: dict[str, Any] = {
        "command": args.command,
        "argv": [PROG, *getattr(args, "_argv", [])],
        "overrides": overrides,
    }
    if scenario is not None:
        record.update(scenario=scenario.name, scenario_file=None if scenario_file is None else str(scenario_file),
                      seed=int(scenario.seed))
    record["package_version"] = __version__
    git = _git_state()
    if git is not None:
        record["git_commit"], record["git_modified"] = git
    record["created_utc"] = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    return record


def _write_provenance(outset, args: argparse.Namespace, files: list[str]) -> str:
    record = dict(provenance(args), files=sorted(files))
    outset.path(PROVENANCE_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return PROVENANCE_FILE


@contextlib.contextmanager
def _writing(out: Path):
    """A write that fails after the computation (disk full, a folder removed meanwhile): exit 1, one line.

    The :class:`OutputSet` or :class:`FileBatch` inside has removed what it
    wrote, so ``out`` keeps its previous files.
    """
    try:
        yield
    except OSError as err:
        where = f" ({_display_path(Path(err.filename))})" if getattr(err, "filename", None) else ""
        raise SimulationFailed(f"cannot write the results to {_display_path(out)}: {err.strerror or err}{where}; "
                               "its previous files are kept") from None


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

    def _line(self, text: str, last: bool) -> None:
        """One progress line of a study: rewritten in place on a terminal, else one line per call."""
        if self.tty:
            self.stream.write(f"\r\033[K{text}" + ("\n" if last else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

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
    params, model = _load_params(args)
    N = params.flexibility.analysis_modes_per_link if args.modes_per_link is None else args.modes_per_link
    basis = _model_basis(args, params, model)
    if not args.json:
        check_out_folder(args.out, "modes", owns=_modes_owns)
    rig = _build_rig(params, N, basis)
    rho, pose = _pose_source(args, rig, model)
    ma = _modal(rig, rho, pose)
    report = _modes_report(ma, model)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(_modes_table(report))
    print()
    with _writing(args.out), OutputSet(args.out) as outset:
        names = _modes_figures(ma, params, args, outset)
        names.append(_write_provenance(outset, args, names))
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
    with _writing(args.out), FileBatch(args.out) as batch:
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
    with _writing(args.out), FileBatch(args.out) as batch:
        save(basis_convergence_figure(study), batch.path("basis_convergence.png"))
        batch.path("basis_convergence.md").write_text(
            format_report(study, figure="basis_convergence.png", command=f"{PROG} bases"), encoding="utf-8")
        batch.commit()
    print(f"wrote {batch.final('basis_convergence.md')}")
    print(f"wrote {batch.final('basis_convergence.png')}")
    return 0


# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------


def _one_line_usage_errors(parser: argparse.ArgumentParser, command: str | None) -> None:
    """Make ``parser`` report usage errors as one stderr line (still ``SystemExit(2)``)."""
    who = PROG if command is None else f"{PROG} {command}"

    def error(message: str):
        parser.exit(2, f"{who}: error: {message} (see {who} --help)\n")

    parser.error = error


#: Flags of ``simulate`` that only a closed loop uses: refused on the open-loop torque pulse.
CLOSED_LOOP_FLAGS = {"mu": "--mu", "C1": "--C1", "feedforward": "--feedforward", "reference": "--reference",
                     "sensors": "--sensors", "no_noise": "--no-noise", "estimator": "--estimator"}
#: The feedforwards and references of ``--feedforward`` and ``--reference`` (PassivityController's and the
#: scenario's, repeated so that building the parser does not import Drake).
FEEDFORWARD_CHOICES = ("paper", "full", "flexible")
FEEDFORWARD_HELP = ("paper: M_rhorho = M_P, C_rho = 0; full: rigid eqs. (39) and (45); flexible: the design plant's "
                    "exact inverse along the path, elastic motion included (docs/tracking.md)")
REFERENCE_CHOICES = ("rigid", "static", "dynamic", "settled")
REFERENCE_HELP = ("the mu-tip reference rho_mud: rigid = rho_d (the paper's experiments); static, dynamic: with the "
                  "desired elastic motion of eq. (47), Mhat_ee = O or not; settled (--feedforward flexible only): "
                  "the dynamic one with the path corrected by micrometres so that the links come to rest 0.5 s "
                  "after the move (default: the scenario's; rigid, or dynamic with --feedforward flexible)")
#: The estimators of ``--estimator`` (those of drake_flexloop.systems.assembly.ESTIMATORS, repeated so that
#: building the parser does not import Drake).
ESTIMATOR_CHOICES = ("gauges", "exact")
ESTIMATOR_HELP = ("gauges: the rig's strain-gauge fit (x^2, x^3 on links 4 and 5, Section 6); exact: the mu-tip of "
                  "eqs. (7) and (9) from the plant's coordinates")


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


def _simulate_owns(name: str) -> bool:
    """Files of a ``simulate`` set (and ``animate``'s default file, which belongs to a run of the folder)."""
    figures = {n for kinds in SIMULATE_FIGURES.values() for n in kinds.values()}
    return name.endswith(".npz") or name in figures or name in ("summary.json", "animation.html")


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


def _scenario_basis(args: argparse.Namespace, sc) -> None:
    """Check the basis a run will use, naming where it comes from (--basis, the scenario, the model file)."""
    if sc.modes_per_link == 0:
        return
    if getattr(args, "basis", None) is not None:
        _check_basis(args.basis, "--basis")
    elif sc.basis is not None:
        _check_basis(sc.basis, f"{args.scenario}: basis")
    else:
        from drake_flexloop.experiments.scenario import resolve_model_path

        path = resolve_model_path(sc)
        try:
            params = load_rig(path)
        except (OSError, ValueError):
            return  # the run reports it, naming the file
        _check_basis(params.flexibility.basis, f"{_display_path(path)}: flexibility.basis")


def _scenario_file(scenario: str) -> str | None:
    """The scenario file as a provenance record names it: ``diagrams/<name>.yaml`` for a shipped one
    (wherever the package is installed), else the path as given; None if it cannot be found."""
    from drake_flexloop.experiments.scenario import find_scenario_file
    from drake_flexloop.resources import data_dir

    try:
        path = find_scenario_file(scenario).resolve()
    except (OSError, ValueError):
        return None
    shipped = data_dir("diagrams").resolve()
    if path.parent == shipped:
        return f"diagrams/{path.name}"
    return str(scenario)


def _run(label: str, fn: Callable[[], Any], *, pose: str | None = None) -> Any:
    """Run a simulation step; its errors as the contract wants: bad input 2, a failed run 1.

    ``ValueError`` (an unknown basis, an unreachable trajectory or pose,
    infeasible gains, an absurd estimated cost) is bad input, an unreachable
    or singular pose named by ``pose`` when given. A run stopped
    by the divergence guard, or an integrator failure (``RuntimeError``,
    ``ArithmeticError``, ``LinAlgError``), is a failed computation.
    """
    try:
        from drake_flexloop.experiments.guard import SimulationFailedError
    except ImportError:  # a library without the guard
        SimulationFailedError = ()
    try:
        return fn()
    except SimulationFailedError as err:  # the guard's own one-line message: time, quantity, value, bound
        _end_progress_line()
        raise SimulationFailed(f"{label}: {err}") from None
    except np.linalg.LinAlgError as err:
        _end_progress_line()
        raise SimulationFailed(f"{label}: the simulation failed ({type(err).__name__}: {err})") from None
    except (UnreachablePoseError, SingularConfigurationError) as err:
        _end_progress_line()
        raise CliError(f"{label}: {pose + ': ' if pose else ''}{err}") from None
    except ValueError as err:
        _end_progress_line()
        raise CliError(f"{label}: {err}") from None
    except (RuntimeError, ArithmeticError) as err:  # Drake's integrator errors
        _end_progress_line()
        raise SimulationFailed(
            f"{label}: the simulation failed ({type(err).__name__}: {_one_line(str(err))}); "
            "a diverging run usually ends so: try a shorter --duration to see the growth"
        ) from None


def _initial_pose_field(sc) -> str | None:
    """``initial_pose = [...]`` of a scenario that sets one (to name it when it is unreachable), else None."""
    return None if sc.initial_pose is None else "initial_pose = [{:g}, {:g}, {:g}]".format(*sc.initial_pose)


def _end_progress_line() -> None:
    """On a terminal, clear a progress line left without its newline, so that a message starts a line."""
    if getattr(sys.stderr, "isatty", lambda: False)():
        sys.stderr.write("\r\033[K")
        sys.stderr.flush()


def _write_simulation_logs(result, sc, path: Path, record: dict[str, Any]) -> None:
    """``<name>.npz`` (t, every signal; summary, scenario and provenance as JSON strings) at ``path``."""
    import dataclasses

    arrays = {"t": np.asarray(result.t)}
    for name, value in result.signals.items():
        if name in ("t", "summary", "scenario", "provenance"):
            raise RuntimeError(f"logged signal name {name!r} clashes with an NPZ entry")
        arrays[name] = np.asarray(value)
    arrays["summary"] = np.array(json.dumps(_json_ready(result.summary)))
    arrays["scenario"] = np.array(json.dumps(_json_ready(dataclasses.asdict(sc))))
    arrays["provenance"] = np.array(json.dumps(_json_ready(record)))
    np.savez_compressed(path, **arrays)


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


def _simulation_text(summary: dict[str, Any]) -> str:
    """A few human-readable lines of a run's summary (``simulate`` without --json)."""
    open_loop = summary.get("estimator") is None  # the torque pulse: no sensors, no estimator
    stepper = summary.get("plant_stepper")
    lines = [
        f"{PROG} simulate: {summary['scenario']}, {summary['plant']} plant"
        + (f" (discrete, {1e3 * stepper['time_step_s']:g} ms steps)" if stepper else "")
        + (", open loop" if open_loop else f", {summary['sensors']} sensors"
           f"{'' if summary['noise'] else ' (no noise)'}, {summary['estimator']} estimator")
        + f", {summary['modes_per_link']} modes per link",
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
    """``simulate``: run a scenario; write logs, ``summary.json`` and figures into ``--out`` as one set."""
    from drake_flexloop.experiments import simulation

    sc = _load_simulate_scenario(args)
    _scenario_basis(args, sc)
    out = Path("build") / sc.name if args.out is None else args.out
    check_out_folder(out, "simulate", owns=_simulate_owns)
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
        record = provenance(args, scenario=sc, scenario_file=_scenario_file(args.scenario))
        names = [f"{sc.name}.npz"]
        with _writing(out), OutputSet(out) as outset:
            _write_simulation_logs(result, sc, outset.path(names[0]), record)
            if not args.no_figures:
                names += _write_simulation_figures(result, sc, outset)
            names.append("summary.json")
            report = _json_ready(dict(summary, outputs=[_display_path(outset.final(n)) for n in names],
                                      provenance=record))
            text = json.dumps(report, indent=2, allow_nan=False)
            outset.path("summary.json").write_text(text + "\n", encoding="utf-8")
            outset.commit()
    if args.json:
        print(text)
        return 0
    print(_simulation_text(summary))
    for name in names:
        print(f"wrote {_display_path(outset.final(name))}")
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
    from drake_flexloop.analysis.passivity_report import REPORT_FIGURES, passivity_report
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
        print(json.dumps(_json_ready(report), indent=2))
        return 0
    print(_passivity_table(report))
    print()
    with _writing(args.out), OutputSet(args.out) as outset:
        names = []
        for key, make in REPORT_FIGURE_FUNCTIONS.items():
            save(make(report), outset.path(REPORT_FIGURES[key]), dpi=PASSIVITY_DPI)
            names.append(REPORT_FIGURES[key])
        names.append(_write_provenance(outset, args, names))
        outset.commit()
    for name in names:
        print(f"wrote {_display_path(outset.final(name))}")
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
        est = r.get("estimator", "gauges")
        which = "exact mu-tip" if est == "exact" else "gauge estimator"
        rows.append(
            f"closed-loop verdict (--estimator {est}, {which}, continuous, ideal sensors): "
            f"{'stable' if r['closed_loop_stable'] else 'unstable'} (max Re {r['closed_loop_max_real_eig']:.4g} 1/s)"
        )
        rows.append(
            f"closed loop (eq. 54): gauges continuous {cl['continuous']['verdict']} (max Re {cl['continuous']['max_real_eig']:.4g} 1/s); "
            f"gauges 1 ms sampled {cl['sampled']['verdict']} (max |z| {cl['sampled']['max_modulus']:.6f}); "
            f"exact mu-tip continuous {cl['continuous_exact_mu_tip']['verdict']} "
            f"(max Re {cl['continuous_exact_mu_tip']['max_real_eig']:.4g} 1/s)"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------------------
# passivity-maps
# ---------------------------------------------------------------------------

#: The studies of ``passivity-maps --only``, in run order, and the shipped sweep (``sweeps/<name>.yaml``) each
#: runs.
PASSIVITY_MAP_SWEEPS = {"mu": "passivity_mu", "payload": "passivity_payload", "workspace": "passivity_workspace",
                        "C1": "passivity_C1", "closed_loop": "closed_loop_study"}
PASSIVITY_MAP_STUDIES = tuple(PASSIVITY_MAP_SWEEPS)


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


# ---------------------------------------------------------------------------
# realism
# ---------------------------------------------------------------------------

#: The study's scenarios, N and encoder resolutions (those of :mod:`drake_flexloop.analysis.rig_realism`,
#: repeated here so that building the parser does not import that module and its Drake diagrams).
REALISM_SCENARIOS = ("x_translation_c025", "x_translation_c050", "x_translation_c075", "circle")
REALISM_N = (2, 4, 6, 10)
REALISM_COUNTS = (1024, 4096, 16384, 65536)
#: Largest N of ``realism``: the study's range of the discrete truth plant.
REALISM_MAX_N = 10


def _add_workers_flag(p) -> None:
    """``--workers K``: the worker processes of a study's embedded cluster, 1 to MAX_WORKERS (default: one per CPU)."""
    p.add_argument("--workers", metavar="K", type=_int_in(1, MAX_WORKERS), default=max(1, os.cpu_count() or 1),
                   help="worker processes, 1 to %d (default: the number of CPUs)" % MAX_WORKERS)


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


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def _write_study(command: str, out: Path, statuses: list, unit: str, wall_s: float, write, *,
                 first_failure: str) -> int:
    """A study's set: ``write(path_of)`` (the report writer, returning its file names) into ``out`` as one set,
    then on stdout the tally of ``statuses`` over the ``unit`` (cells, runs), the wall time and each file.
    SimulationFailed, naming ``first_failure`` (the first job and its error), when every job failed: no set."""
    if all(st == "failed" for st in statuses):
        raise SimulationFailed(f"every one of the {len(statuses)} {unit} failed; the first: {first_failure}")
    with _writing(out), OutputSet(out) as outset:
        names = write(outset.path)
        outset.commit()
    tally = ", ".join(f"{v} {k}" for k, v in Counter(statuses).items())
    print(f"{PROG} {command}: {len(statuses)} {unit} ({tally}) in {_minutes(wall_s)}")
    for name in names:
        print(f"wrote {_display_path(outset.final(name))}")
    return 0


class _StudyProgress(_StderrProgress):
    """A study's progress on stderr, from each :class:`~drake_flexloop.parallel.JobProgress`: jobs done (of
    ``unit``), elapsed, the estimate of the time left, and the last job, ``describe(result)``.

    On a terminal the line is rewritten in place; otherwise one line per job (a study runs for minutes).
    An interrupt seen while a job ran (Ctrl-C inside compiled code can surface as the job's error, which
    the study records as a failed one) stops the study here.
    """

    def __init__(self, label: str, unit: str, describe: Callable[[Any], str], stream=None):
        super().__init__(label, stream, unit=unit)
        self.describe = describe

    def __call__(self, p) -> None:
        if _Interrupted.seen:
            raise KeyboardInterrupt
        text = (f"{self._text(p.done, p.total)}, {_minutes(p.elapsed_s)}, about {_minutes(p.remaining_s)} left "
                f"({self.describe(p.result)})")
        self._line(text, p.done == p.total)


def _realism_cell_text(default_counts: int) -> Callable:
    """A realism cell's row in a progress line: scenario, N, variant (its encoder counts when not the file's
    ``default_counts``) and verdict."""
    from drake_flexloop.analysis.rig_realism_report import verdict_text

    def text(r) -> str:
        counts = "" if r.encoder_counts == default_counts else f", {r.encoder_counts} counts"
        return f"{r.scenario} N = {r.N} {r.variant}{counts}: {verdict_text(r)}"

    return text


def cmd_realism(args: argparse.Namespace) -> int:
    """``realism``: the rig-realism study into ``--out``: ``rig_realism.md``, ``rows.json``, the figures."""
    from drake_flexloop.analysis import rig_realism as rr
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
    record = provenance(args)  # the code that runs: taken now, a study lasts long enough for HEAD to move
    t0 = time.perf_counter()
    cell_text = _realism_cell_text(rr.default_encoder_counts())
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

#: The study's scenarios, plants, sensors and options (those of :mod:`drake_flexloop.experiments.tracking`,
#: repeated so that building the parser does not import Drake).
TRACKING_SCENARIOS = ("x_translation_c050", "circle")
TRACKING_PLANTS = ("design:2", "truth:2", "truth:10")
TRACKING_OPTIONS = ("paper", "paper+static", "paper+dynamic", "full", "full+static", "full+dynamic", "flexible",
                    "flexible+settled")


def _plant_case(text: str) -> tuple[str, int]:
    plant, _, n = text.partition(":")
    if plant not in ("design", "truth") or not n.isdigit() or not 1 <= int(n) <= MAX_MODES_PER_LINK:
        raise argparse.ArgumentTypeError(f"invalid plant {text!r}; valid: design:N or truth:N with N from 1 to "
                                         f"{MAX_MODES_PER_LINK} (e.g. truth:10)")
    return plant, int(n)


def _option(text: str) -> tuple[str, str]:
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


def _tracking_run_text(row: dict) -> str:
    """A tracking run's row in a progress line: scenario, plant, N, sensors, option, and its x-y RMS or status."""
    from drake_flexloop.experiments.tracking import option_label

    what = f"{1e3 * row['rms_error_m']:.3g} mm" if row["status"] == "ok" else row["status"]
    return (f"{row['scenario']} {row['plant']} N = {row['modes_per_link']} {row['sensors']} "
            f"{option_label(row['feedforward'], row['reference'])}: {what}")


def _path_case(plants, sensors) -> tuple:
    """The (plant, N, sensors) whose payload paths the figure shows: the first truth plant (else the first
    plant), with ideal sensors when they are run."""
    plant = next((c for c in plants if c[0] == "truth"), plants[0])
    return (*plant, "ideal" if "ideal" in sensors else sensors[0])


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
    cases = tr.tracking_cases(scenarios, plants, sensors, options, path_of=(_path_case(plants, sensors),))
    record = provenance(args)
    t0 = time.perf_counter()
    rows = tr.run_cases(cases, workers=args.workers, duration=args.duration,
                        progress=_StudyProgress("tracking", "runs", _tracking_run_text))
    wall = time.perf_counter() - t0
    command = " ".join([PROG, *args._argv])
    first = rows[0]
    return _write_study("tracking", args.out, [r["status"] for r in rows], "runs", wall, lambda path_of: write_report(
        rows, path_of=path_of, command=command, wall_time_s=wall, provenance=record),
        first_failure=f"{first['scenario']} {first['plant']} N = {first['modes_per_link']}: {first['error']}")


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
    record = provenance(args, scenario=sc, scenario_file=_scenario_file(args.scenario))

    def progress(k, n, row):  # one line per iteration, kept: the errors as they fall
        if _Interrupted.seen:
            raise KeyboardInterrupt
        print(f"learn: iteration {k}/{n}: {1e3 * row['rms_error_m']:.3g} mm x-y RMS, "
              f"{1e3 * row['rms_error_phi_rad']:.3g} mrad phi RMS", file=sys.stderr, flush=True)

    try:
        result = lr.learn(sc, iterations=args.iterations, gain=args.gain, cutoff_hz=cutoff, progress=progress)
    except lr.LearningFailed as err:
        _end_progress_line()
        raise SimulationFailed(f"{sc.name}: {err}") from None
    except ValueError as err:
        raise CliError(f"{args.scenario}: {err}") from None
    command = " ".join([PROG, *args._argv])
    with _writing(out), OutputSet(out) as outset:
        outset.path("learning.md").write_text(lr.report_markdown(result, command=command), encoding="utf-8")
        c = sc.controller
        settings = {"plant": sc.plant, "sensors": sc.sensors, "noise": sc.noise, "first_seed": sc.seed,
                    "feedforward": c.feedforward, "reference": c.reference, "modes_per_link": sc.modes_per_link,
                    "duration_s": sc.duration, "iterations": args.iterations, "gain": args.gain, "cutoff_hz": cutoff}
        doc = {"settings": settings, "rows": result.rows, "wall_time_s": result.wall_time_s, "provenance": record}
        outset.path("learning.json").write_text(json.dumps(_json_ready(doc), indent=1) + "\n", encoding="utf-8")
        save(learning_figure(result), outset.path("learning.png"), dpi=TRACKING_DPI)
        outset.commit()
    first, last = result.rows[0], result.rows[-1]
    print(f"{PROG} learn: {sc.name}: x-y RMS {1e3 * first['rms_error_m']:.3g} mm -> {1e3 * last['rms_error_m']:.3g} mm "
          f"in {len(result.rows) - 1} iterations ({_minutes(result.wall_time_s)})")
    for name in ("learning.md", "learning.json", "learning.png"):
        print(f"wrote {_display_path(outset.final(name))}")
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
    from drake_flexloop.experiments.design_vs_truth import compare_plants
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
    record = provenance(args, scenario=sc, scenario_file=_scenario_file(args.scenario))
    with _writing(args.out), FileBatch(args.out) as batch:
        save(design_vs_truth_figure(res, sc.name), batch.path(png))
        batch.path(js).write_text(json.dumps({"table": res["table"], "split_rms_m": res["split"],
                                              "provenance": record}, indent=2))
        batch.commit()
    print(f"{PROG} compare: {sc.name}, x-y payload error (rms, max) in mm")
    for row in res["table"]:
        print(f"  {row['plant']:>6} plant, {row['feedforward']:>5} feedforward: "
              f"{1000 * row['rms_error_m']:7.3f}, {1000 * row['max_error_m']:7.3f}")
    print("rms payload difference (mm): " + ", ".join(f"{k} {1000 * v:.3f}" for k, v in res["split"].items()))
    print(f"wrote {_display_path(batch.final(png))}")
    print(f"wrote {_display_path(batch.final(js))}")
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
    check_out_file(out)
    built = _run(args.scenario, lambda: simulation.build_scenario(sc, compiled_loop=True),
                 pose=_initial_pose_field(sc))
    result = _run(args.scenario, lambda: simulation.run_scenario(sc, progress=True, built=built),
                  pose=_initial_pose_field(sc))
    with _writing(out), FileBatch(out.parent) as batch:
        write_animation(result, batch.path(out.name), exaggerate=args.exaggerate, fps=args.fps)
        batch.commit()
    s = result.summary
    print(f"{PROG} animate: {sc.name}, {sc.plant} plant, {s['sim_time_s']:g} s, "
          f"max tip deflection {1000 * s['max_tip_deflection_m']:.2f} mm drawn x{args.exaggerate:g}")
    print(f"wrote {_display_path(out)}")
    return 0


# ---------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------


class _VersionAction(argparse.Action):
    """``--version``: the package version and, from a git checkout, the commit."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(_version_text())
        parser.exit(0)


def _add_compile_parser(sub) -> None:
    p = sub.add_parser(
        "compile",
        help="compile the simulation kernels into numba's cache (once per install; make setup runs it)",
        description=(
            "Builds the x-translation on the design and the truth plant, with ideal and with sampled sensors, "
            "and runs each for two sample periods: every compiled kernel of the closed loop and of the truth "
            "plant's stepper is compiled and written to numba's on-disk cache. Later runs load them in a "
            "fraction of a second, and report that time as compile_time_s, apart from wall_time_s."
        ),
    )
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
    print(f"{PROG} compile: done in {time.perf_counter() - t0:.1f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``drake-flexloop`` argument parser with every subcommand; usage errors are one stderr line."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="The two-arm flexible closed-loop rig of Damaren (IJRR 2000), with Drake.",
        epilog=EXIT_STATUS,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction, help="print the version (and git commit) and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_modes_parser(sub)
    _add_convergence_parser(sub)
    _add_bases_parser(sub)
    _add_simulate_parser(sub)
    _add_animate_parser(sub)
    _add_passivity_parser(sub)
    _add_passivity_maps_parser(sub)
    _add_sweep_parser(sub)
    _add_realism_parser(sub)
    _add_tracking_parser(sub)
    _add_learn_parser(sub)
    _add_compare_parser(sub)
    _add_compile_parser(sub)
    _one_line_usage_errors(parser, None)
    for name, p in sub.choices.items():
        _one_line_usage_errors(p, name)
        p.epilog = EXIT_STATUS
        p.formatter_class = argparse.RawDescriptionHelpFormatter
        p.set_defaults(_parser=p)
    return parser


class _Interrupted:
    """Set by the SIGINT handler of :func:`main`: an error raised while unwinding from Ctrl-C is still Ctrl-C."""

    seen = False


@contextlib.contextmanager
def _sigint_raises():
    """SIGINT raises KeyboardInterrupt (as by default) and is remembered in :class:`_Interrupted`."""
    _Interrupted.seen = False
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        _Interrupted.seen = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``drake-flexloop`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status.

    The statuses are :data:`EXIT_STATUS`: bad input gives 2, a failed
    computation 1, each with one line ``drake-flexloop <command>: error:
    <message>`` on stderr; Ctrl-C gives 130 and one line ``drake-flexloop
    <command>: interrupted``. Usage errors, which argparse finds (an unknown
    flag or choice, a number flag that is not finite or out of range, no
    command: then the help, listing the commands, goes to stdout), raise
    ``SystemExit(2)`` after their one stderr line, as argparse does, and
    ``--help`` and ``--version`` ``SystemExit(0)``; the console script exits
    with the same statuses either way.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv:
        parser.print_help()
        parser.exit(2, f"{PROG}: error: no command given; the commands are listed above "
                       f"(see {PROG} COMMAND --help)\n")
    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the subcommand, so that the message names it
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args._argv = argv
    try:
        with _sigint_raises():
            return args.func(args)
    except KeyboardInterrupt:
        return _interrupted(args.command)
    except CliError as err:
        if _Interrupted.seen:  # an integrator error raised while unwinding from Ctrl-C
            return _interrupted(args.command)
        _end_progress_line()
        print(f"{PROG} {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return err.exit_status
    except BrokenPipeError:  # stdout closed early (``| head``)
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")
        return 0
    except Exception:
        # Ctrl-C inside compiled code (numba, Drake) surfaces as another exception (SystemError,
        # RuntimeError): still an interrupt. Anything else is a bug: its traceback is wanted.
        if _Interrupted.seen:
            return _interrupted(args.command)
        raise


def _interrupted(command: str) -> int:
    _end_progress_line()
    print(f"{PROG} {command}: interrupted", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())
