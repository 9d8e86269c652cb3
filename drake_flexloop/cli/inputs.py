"""The commands' inputs: the model file, the scenario, the basis and the pose, read and checked, each failure a
:class:`~drake_flexloop.cli.common.CliError` naming its source; and the error contract of a simulation step
(:func:`_run`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from drake_flexloop.cli.common import CliError, SimulationFailed, _end_progress_line, _one_line
from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.params import RigParams
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH, load_rig
from drake_flexloop.model.strict_files import StrictFileError
from drake_flexloop.outputs import display_path


def _not_text(err: UnicodeDecodeError) -> str:
    return f"it is not a text file (byte 0x{err.object[err.start]:02x} at offset {err.start} is not UTF-8)"


def _load_params(args: argparse.Namespace) -> tuple[RigParams, str]:
    """The model of ``--model`` (or the default) and its name for messages."""
    path = DEFAULT_RIG_PATH if args.model is None else args.model
    shown = display_path(path)
    where = f"--model {shown}" if args.model is not None else f"model file {shown}"
    if Path(path).is_dir():
        raise CliError(f"{where}: cannot read model file: it is a directory; valid: a rig YAML file")
    try:
        params = load_rig(path)
    except StrictFileError as err:  # the file itself: missing, not a regular file, too large, not UTF-8
        raise CliError(f"{where}: cannot read model file: {err.reason}; valid: {err.valid}") from None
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
    """:func:`~drake_flexloop.model.rig.build_rig`, a bad N or an ill-conditioned basis a CliError."""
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
    except StrictFileError as err:  # the file itself: not a regular file, too large, not UTF-8, unreadable
        raise CliError(f"{scenario}: cannot read scenario file: {err.reason}; valid: {err.valid}") from None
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
        _check_basis(params.flexibility.basis, f"{display_path(path)}: flexibility.basis")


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


def _initial_pose_field(sc) -> str | None:
    """``initial_pose = [...]`` of a scenario that sets one (to name it when it is unreachable), else None."""
    return None if sc.initial_pose is None else "initial_pose = [{:g}, {:g}, {:g}]".format(*sc.initial_pose)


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
