"""What every command shares: the errors and their exit statuses, the number options, one-line usage errors,
Ctrl-C, the progress lines on stderr and the provenance of a command line.

Give every number option a type of :func:`_float_in` or :func:`_int_in`, so
that NaN, inf and out-of-range values are usage errors naming the flag.
Raise :class:`CliError` for bad input (exit 2) and :class:`SimulationFailed`
for a computation that failed (exit 1); the output errors of
:mod:`drake_flexloop.outputs` map to the same statuses (:func:`exit_status`).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from drake_flexloop.model.rig import MAX_MODES_PER_LINK
from drake_flexloop.outputs import OutPathError, OutWriteError, provenance

__all__ = ["PROG", "EXIT_STATUS", "CliError", "SimulationFailed", "Terminated", "COMMAND_ERRORS", "exit_status",
           "add_model_options", "provenance_of"]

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
  143  terminated (SIGTERM); as for Ctrl-C
Every failure is one line on stderr, "drake-flexloop COMMAND: error: MESSAGE", without a traceback."""

#: Largest ``--workers`` of ``passivity-maps``, ``sweep`` and the studies.
MAX_WORKERS = 256
#: Why N is bounded, for the messages of the ``--modes-per-link`` options.
N_LIMIT_REASON = (
    " per link: the cost grows as N^3, about 40 s and 0.2 GB for one pose at N = 200 and minutes and 2 GB at "
    "N = 1000 (modes repeats it at 2 x --sweep-points poses), and beyond 200 the bases' accuracy is not verified"
)


class CliError(Exception):
    """Bad input to a command; :func:`drake_flexloop.cli.main` prints it on one line and exits with 2."""

    exit_status = 2


class SimulationFailed(CliError):
    """A computation that failed (a diverging simulation, an integrator failure); exit status 1."""

    exit_status = 1


#: The errors a command ends with on one stderr line (not a traceback): its own and the output folders'.
COMMAND_ERRORS = (CliError, OutPathError, OutWriteError)


def exit_status(err: Exception) -> int:
    """The exit status of one of :data:`COMMAND_ERRORS`: 1 for a failed computation or a write that failed
    after it, 2 for bad input (an ``--out`` that cannot be used among it)."""
    if isinstance(err, OutWriteError):
        return 1
    return getattr(err, "exit_status", 2)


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


def _add_workers_flag(p: argparse.ArgumentParser) -> None:
    """``--workers K``: the worker processes of a study's embedded cluster, 1 to MAX_WORKERS (default: one per CPU)."""
    p.add_argument("--workers", metavar="K", type=_int_in(1, MAX_WORKERS), default=max(1, os.cpu_count() or 1),
                   help="worker processes, 1 to %d (default: the number of CPUs)" % MAX_WORKERS)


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


# ---------------------------------------------------------------------------
# One line per failure
# ---------------------------------------------------------------------------


def _one_line(message: str) -> str:
    """A multi-line message (e.g. a YAML parser's, with a source excerpt and a caret) on one line."""
    parts = [line.strip() for line in message.splitlines()]
    return " ".join(p for p in parts if p and set(p) != {"^"})


def _one_line_usage_errors(parser: argparse.ArgumentParser, command: str | None) -> None:
    """Make ``parser`` report usage errors as one stderr line (still ``SystemExit(2)``)."""
    who = PROG if command is None else f"{PROG} {command}"

    def error(message: str):
        parser.exit(2, f"{who}: error: {message} (see {who} --help)\n")

    parser.error = error


def _end_progress_line() -> None:
    """On a terminal, clear a progress line left without its newline, so that a message starts a line."""
    if getattr(sys.stderr, "isatty", lambda: False)():
        sys.stderr.write("\r\033[K")
        sys.stderr.flush()


# ---------------------------------------------------------------------------
# Ctrl-C
# ---------------------------------------------------------------------------


class Terminated(KeyboardInterrupt):
    """Raised by the SIGTERM handler of :func:`drake_flexloop.cli.main`: unwinds as Ctrl-C does (every
    temporary file and folder removed), and ends the command with exit status 143."""


class _Interrupted:
    """Set by the SIGINT and SIGTERM handlers of :func:`drake_flexloop.cli.main`: an error raised while
    unwinding from Ctrl-C (or SIGTERM) is still that signal; ``signum`` says which."""

    seen = False
    signum = signal.SIGINT


@contextlib.contextmanager
def _sigint_raises() -> Iterator[None]:
    """SIGINT raises KeyboardInterrupt (as by default), SIGTERM :class:`Terminated`; either is remembered in
    :class:`_Interrupted`."""
    _Interrupted.seen = False
    _Interrupted.signum = signal.SIGINT
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        _Interrupted.seen = True
        _Interrupted.signum = signum
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    previous_term = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
        signal.signal(signal.SIGTERM, previous_term if previous_term is not None else signal.SIG_DFL)


def _interrupted(command: str, terminated: bool | None = None) -> int:
    """Report Ctrl-C (exit status 130) or SIGTERM (143) of ``command`` on one stderr line; the status.
    ``terminated`` None: the signal :class:`_Interrupted` saw."""
    if terminated is None:
        terminated = _Interrupted.seen and _Interrupted.signum == signal.SIGTERM
    _end_progress_line()
    print(f"{PROG} {command}: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
    return 143 if terminated else 130


# ---------------------------------------------------------------------------
# Progress lines on stderr
# ---------------------------------------------------------------------------


def _minutes(seconds: float) -> str:
    """A wall time as the study lines print it: seconds below 90 s, else minutes."""
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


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


# ---------------------------------------------------------------------------
# Provenance of a command line
# ---------------------------------------------------------------------------


def _json_value(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (list, tuple)):
        return [_json_value(v) for v in value]
    return value


def provenance_of(args: argparse.Namespace, *, scenario=None, scenario_file: str | None = None) -> dict[str, Any]:
    """:func:`drake_flexloop.outputs.provenance` of the command line that ``args`` parsed: the command, the
    command line, every option given on it (with its parsed value, ``--json`` and ``--help`` left out) and,
    with ``scenario``, the scenario, its file and its seed."""
    parser = getattr(args, "_parser", None)
    overrides = {}
    for action in getattr(parser, "_actions", []):
        if not action.option_strings or action.dest in ("help", "json"):
            continue
        value = getattr(args, action.dest, None)
        if value != action.default:
            overrides[max(action.option_strings, key=len)] = _json_value(value)
    return provenance(args.command, [PROG, *getattr(args, "_argv", [])], overrides, scenario=scenario,
                      scenario_file=scenario_file)
