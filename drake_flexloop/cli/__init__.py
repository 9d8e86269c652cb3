"""Command line interface: ``drake-flexloop <command> [options]``.

Commands (one ``cmd_<name>`` function each, thin over the library), by module:

:mod:`~drake_flexloop.cli.modal`: the modal analysis, eq. (22)

``modes``
    Modal analysis of the closed loop, eq. (22), at one payload pose: the
    frequencies against Table 3 of the paper, the nodal qualities J_alpha of
    eq. (55), the Lemma 2 residual of eq. (34); with ``--json`` one JSON
    object on stdout, otherwise a table and Figs. 4-7 as PNG files
    (:mod:`drake_flexloop.analysis.modes_report`).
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

:mod:`~drake_flexloop.cli.runs`: runs of a scenario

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
    stderr (:mod:`drake_flexloop.experiments.simulation_report`).
``animate``
    Simulates a scenario (flags ``--plant``, ``--duration``) and writes a
    standalone HTML animation of the rig (:mod:`drake_flexloop.plots.animation`)
    to ``--out`` (default ``build/<name>/animation.html``); ``--exaggerate K``
    scales the drawn deformation.
``compare``
    Runs a scenario on the design and the truth plant with both feedforwards
    (:mod:`drake_flexloop.experiments.design_vs_truth`) and writes the overlaid
    runs and the split of the tracking error into ``--out`` (default
    ``docs/design_vs_truth``).
``compile``
    Builds the x-translation on both plants with both sensor models, so that
    every compiled kernel is in numba's on-disk cache (``make setup`` runs it).

:mod:`~drake_flexloop.cli.passivity`: passivity and sweeps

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
    and the closed-loop study, each a shipped sweep, into ``--out`` (default
    ``docs/passivity``), with ``--workers`` processes.
``sweep``
    Every point of a sweep file (:mod:`drake_flexloop.sweeps`) on Dask, an
    embedded cluster or a scheduler's, into one table ``results.parquet``.

:mod:`~drake_flexloop.cli.studies`: the studies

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

The package parses and dispatches; what a command computes, prints and
writes is built below it: the reports by the study that owns them, the
output sets and the provenance by :mod:`drake_flexloop.outputs`.
:mod:`~drake_flexloop.cli.common` holds what every command shares (the
errors, the number options, one-line usage errors, Ctrl-C, the progress
lines), :mod:`~drake_flexloop.cli.inputs` the reading of the model and
scenario files.

Adding a command: write ``_add_<name>_parser(subparsers)`` in the module of
its group that registers its options (reuse
:func:`~drake_flexloop.cli.common.add_model_options` for ``--model``,
``--modes-per-link`` and ``--basis``; give every number option a type of
``_float_in`` or ``_int_in`` of :mod:`~drake_flexloop.cli.common`, so that
NaN, inf and out-of-range values are usage errors naming the flag) and sets
``func=cmd_<name>``, call it from :func:`build_parser`, list the command in
the README's "Command line" and in section 4 of ``docs/guide.md``
(``tests/cli/test_command_lists.py`` checks both), and make
``cmd_<name>(args) -> int`` raise :class:`CliError` for bad input, check
``--out`` with :func:`~drake_flexloop.outputs.check_out_folder` (or
:func:`~drake_flexloop.outputs.check_out_file`) before computing anything,
and write its files through :class:`~drake_flexloop.outputs.OutputSet` (a
folder of its own) or :class:`~drake_flexloop.outputs.FileBatch` (files in a
shared folder) inside :func:`~drake_flexloop.outputs.writing`.

Outputs. A command that owns its ``--out`` folder (``simulate``, ``modes``,
``passivity``, ``realism``, ``tracking``, ``learn``) writes the whole set into a
temporary folder beside it (``.<name>.tmp-<pid>-...``) and swaps it into place
at the end, so the folder holds either the previous complete set or the new
one; an existing folder is replaced only if it holds nothing but files the
command can prove its own (``simulate``: those its earlier set's
``summary.json`` lists, and an ``animation.html`` ``animate`` wrote, which
ends with its mark); a folder holding anything else (a user's
``lab_measurements_2019.npz``) is refused, naming the file, and left as it
is. A symlinked ``--out`` is written through: the folder it points to
receives the set, the link stays. Every command holds an exclusive lock on
its ``--out`` folder (the file's folder for ``animate``) while it runs:
``fcntl.flock`` on ``.drake-flexloop.lock`` inside, which names the pid,
the command and the start time; a second command into the folder is
refused (exit 2) naming them. The lock file, and a folder made only to hold
it, are removed at the end. Commands whose folder is shared with other files
(``convergence``, ``bases``, ``passivity-maps``, ``sweep``, ``compare``, and
``animate`` for its one file) write each file beside its target and rename
it over the target at the end.
On failure, Ctrl-C or SIGTERM nothing is left behind; temporary folders
and files carry the pid in their names, and those of a run that was killed
(SIGKILL) are removed by the next run into the same target. ``summary.json`` and the NPZ of
``simulate``, and ``provenance.json`` of ``modes`` and ``passivity``, record
the command line, the scenario and its file, the seed, the package version
and, from a git checkout, the commit
(:func:`~drake_flexloop.cli.common.provenance_of`).

Exit status (:data:`EXIT_STATUS`, also in ``drake-flexloop --help``): 0
success; 1 the computation failed (a simulation stopped by the divergence
guard, an integrator failure); 2 bad input, every case (a flag value that is
not a finite number in its range, a missing, unreadable, binary or malformed
model or scenario file, an unknown or ill-conditioned basis, an unreachable
or singular pose, an ``--out`` that cannot be written, a flag the scenario
does not use, an ``--out`` another command is writing, usage errors); 130
interrupted (Ctrl-C); 143 terminated (SIGTERM, which unwinds as Ctrl-C
does). Every failure is one line on stderr, ``drake-flexloop <command>:
error: <message>`` (``...: interrupted`` for Ctrl-C, ``...: terminated``
for SIGTERM), without a traceback. :func:`main` returns the
status, except for usage errors, where argparse raises ``SystemExit(2)``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
from collections.abc import Sequence

from drake_flexloop import __version__
from drake_flexloop.cli import modal, passivity, runs, studies
from drake_flexloop.cli.common import (COMMAND_ERRORS, EXIT_STATUS, PROG, CliError, SimulationFailed,
                                       Terminated, _end_progress_line, _Interrupted, _interrupted, _one_line,
                                       _one_line_usage_errors, _sigint_raises, add_model_options, exit_status)
from drake_flexloop.cli.modal import MODES_FIGURES, cmd_bases, cmd_convergence, cmd_modes
from drake_flexloop.cli.passivity import cmd_passivity, cmd_passivity_maps, cmd_sweep
from drake_flexloop.cli.runs import MAX_FPS, SIMULATE_FIGURES, cmd_animate, cmd_compare, cmd_compile, cmd_simulate
from drake_flexloop.cli.studies import cmd_learn, cmd_realism, cmd_tracking
from drake_flexloop.outputs import git_state, release_out_locks

__all__ = [
    "CliError",
    "SimulationFailed",
    "EXIT_STATUS",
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
    "cmd_sweep",
    "cmd_realism",
    "cmd_tracking",
    "cmd_learn",
    "cmd_compare",
    "cmd_compile",
    "SIMULATE_FIGURES",
    "MODES_FIGURES",
    "MAX_FPS",
]

#: Each command's parser, in the order ``drake-flexloop --help`` lists them.
_COMMAND_PARSERS = (
    modal._add_modes_parser,
    modal._add_convergence_parser,
    modal._add_bases_parser,
    runs._add_simulate_parser,
    runs._add_animate_parser,
    passivity._add_passivity_parser,
    passivity._add_passivity_maps_parser,
    passivity._add_sweep_parser,
    studies._add_realism_parser,
    studies._add_tracking_parser,
    studies._add_learn_parser,
    runs._add_compare_parser,
    runs._add_compile_parser,
)


def _version_text() -> str:
    """The ``--version`` line: the program, the package version and, from a git checkout, the commit."""
    git = git_state()
    if git is None:
        return f"{PROG} {__version__}"
    return f"{PROG} {__version__} (git {git[0][:12]}{', with uncommitted changes' if git[1] else ''})"


class _VersionAction(argparse.Action):
    """``--version``: the package version and, from a git checkout, the commit."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(_version_text())
        parser.exit(0)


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
    for add in _COMMAND_PARSERS:
        add(sub)
    _one_line_usage_errors(parser, None)
    for name, p in sub.choices.items():
        _one_line_usage_errors(p, name)
        p.epilog = EXIT_STATUS
        p.formatter_class = argparse.RawDescriptionHelpFormatter
        p.set_defaults(_parser=p)
    return parser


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
    stdout = sys.stdout
    sys.stdout = _CheckedStdout(stdout)
    try:
        with _sigint_raises():
            status = args.func(args)
            sys.stdout.flush()  # a full device fails here, inside the command, not at the interpreter's exit
            return status
    except Terminated:
        return _interrupted(args.command, terminated=True)
    except KeyboardInterrupt:
        return _interrupted(args.command)
    except COMMAND_ERRORS as err:
        if _Interrupted.seen:  # an integrator error raised while unwinding from Ctrl-C
            return _interrupted(args.command)
        _end_progress_line()
        print(f"{PROG} {args.command}: error: {_one_line(str(err))}", file=sys.stderr)
        return exit_status(err)
    except BrokenPipeError:  # stdout closed early (``| head``)
        _discard_stdout(stdout)
        return 0
    except _StdoutFailed as failed:  # stdout on a full or failing device (``> /dev/full``)
        _discard_stdout(stdout)
        err = failed.args[0]
        print(f"{PROG} {args.command}: error: cannot write to stdout: {err.strerror or err}", file=sys.stderr)
        return 1
    except Exception:
        # Ctrl-C inside compiled code (numba, Drake) surfaces as another exception (SystemError,
        # RuntimeError): still an interrupt. Anything else is a bug: its traceback is wanted.
        if _Interrupted.seen:
            return _interrupted(args.command)
        raise
    finally:
        if isinstance(sys.stdout, _CheckedStdout):
            sys.stdout = stdout
        release_out_locks()


class _StdoutFailed(Exception):
    """Writing stdout failed (other than a closed pipe); ``args[0]`` is the OSError."""


class _CheckedStdout:
    """stdout for a command: a write or flush that fails (a full device) raises :class:`_StdoutFailed`, told
    apart from the command's own OSErrors; a closed pipe stays BrokenPipeError."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            raise
        except OSError as err:
            raise _StdoutFailed(err) from None

    def flush(self):
        try:
            return self._stream.flush()
        except BrokenPipeError:
            raise
        except OSError as err:
            raise _StdoutFailed(err) from None

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _discard_stdout(stream) -> None:
    """Point stdout (its file descriptor too, when it has one) at the null device: what is still buffered
    goes nowhere at the interpreter's exit instead of failing again there."""
    with contextlib.suppress(OSError, ValueError, AttributeError, io.UnsupportedOperation):
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, stream.fileno())
        os.close(null)
    with contextlib.suppress(OSError):
        sys.stdout = open(os.devnull, "w")
