"""What ``drake-flexloop simulate`` reports of one run: the summary as text, the logs as one NPZ file.

:func:`summary_text` turns a run's summary (``SimulationResult.summary`` of
:func:`drake_flexloop.experiments.simulation.run_scenario`) into a few lines;
:func:`write_logs` writes the logged signals with the summary, the scenario
and the provenance record into one ``.npz`` file. The figures of a run are
:mod:`drake_flexloop.plots.simulation_figures`.

Units are the summary's: lengths in m, angles in rad, times in s.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_flexloop.outputs import json_ready

if TYPE_CHECKING:
    from drake_flexloop.experiments.scenario import Scenario
    from drake_flexloop.experiments.simulation import SimulationResult

__all__ = ["summary_text", "write_logs"]

#: Entries of the NPZ of :func:`write_logs` besides the logged signals.
_NPZ_ENTRIES = ("t", "summary", "scenario", "provenance")


def summary_text(summary: dict[str, Any], *, command: str) -> str:
    """A few human-readable lines of a run's ``summary``: a heading starting with ``command`` (the scenario,
    plant, stepper, sensors, estimator and N), the payload's x-y (m) and phi (rad) tracking errors of a closed
    loop, the largest tip deflection and closure error (m), and the simulated and wall times (s)."""
    open_loop = summary.get("estimator") is None  # the torque pulse: no sensors, no estimator
    stepper = summary.get("plant_stepper")
    lines = [
        f"{command}: {summary['scenario']}, {summary['plant']} plant"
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


def write_logs(result: SimulationResult, sc: Scenario, path: Path, provenance: dict[str, Any]) -> None:
    """Write a run's logs to the NPZ file ``path``: ``t`` (s) and every logged signal as arrays, and the
    summary, the scenario ``sc`` and the ``provenance`` record as JSON strings. RuntimeError if a signal's name
    is one of those entries."""
    arrays = {"t": np.asarray(result.t)}
    for name, value in result.signals.items():
        if name in _NPZ_ENTRIES:
            raise RuntimeError(f"logged signal name {name!r} clashes with an NPZ entry")
        arrays[name] = np.asarray(value)
    arrays["summary"] = np.array(json.dumps(json_ready(result.summary)))
    arrays["scenario"] = np.array(json.dumps(json_ready(dataclasses.asdict(sc))))
    arrays["provenance"] = np.array(json.dumps(json_ready(provenance)))
    np.savez_compressed(path, **arrays)
