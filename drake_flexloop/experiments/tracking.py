"""The tracking study: every feedforward and reference against plant, modes per link and sensors, on L1 and the circle.

A case is one closed-loop run of the paper's controller (eq. 54) with one
of :data:`OPTIONS`:

* ``paper`` / ``full`` feedforward (M_rhorho = M_P, C_rho = O; or eqs. 39,
  45) with the ``rigid`` reference (the paper's rho_mud = rho_d) or the
  ``static`` or ``dynamic`` complete reference of eq. (47);
* ``flexible``: the design plant's exact inverse, with its own (dynamic)
  reference (:mod:`drake_flexloop.systems.complete_reference`), or with the
  ``settled`` one (the path corrected by micrometres so that the design
  model's links are at rest 0.5 s after the move),

on a plant of :data:`PLANTS` (the design plant at 2 functions per link, the
truth plant at 2 and 10) with ideal or the 1 ms sensors (:data:`SENSORS`),
for the scenarios of :data:`SCENARIOS`. Ideal sensors at more than 2
functions per link run the continuous truth plant with Drake's L-stable
``radau3`` at accuracy :data:`STIFF_ACCURACY` (the scenario's fixed-step RK3
is unstable for the fastest modes: 13 kHz at N = 10).

Each row holds the tracking errors of the payload (x-y and phi, RMS and
largest), the residual vibration (RMS tip deflection of links 4 and 5 over
the last second, after the move) and each of them as a ratio to the paper's
option (``paper`` with the ``rigid`` reference) of the same plant, sensors
and scenario. :func:`run_cases` runs the cases in worker processes
(:func:`drake_flexloop.parallel.map_unordered`); ``drake-flexloop tracking``
writes the table, the rows and the figure.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from drake_flexloop.experiments.scenario import Scenario, load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, run_scenario

__all__ = ["OPTIONS", "PAPER_OPTION", "PLANTS", "SENSORS", "SCENARIOS", "STIFF_ACCURACY", "METRICS", "TrackingCase", "group_of", "option_of", "rows_by_case", "present_options",
           "tracking_cases", "case_scenario", "run_case", "run_cases", "with_ratios", "option_label", "path_errors",
           "report_markdown", "run_text", "path_case"]

#: (feedforward, reference) of each option, the paper's first.
OPTIONS = (("paper", "rigid"), ("paper", "static"), ("paper", "dynamic"), ("full", "rigid"), ("full", "static"),
           ("full", "dynamic"), ("flexible", "dynamic"), ("flexible", "settled"))
#: The option every ratio is taken against: the paper's experiments.
PAPER_OPTION = ("paper", "rigid")
#: (plant, modes per link) of the study.
PLANTS = (("design", 2), ("truth", 2), ("truth", 10))
#: Sensors of the study: ideal (continuous) and the rig's 1 ms sampled encoders and gauges.
SENSORS = ("ideal", "sampled")
#: The paper's line (Figs. 8-11, C1 = 0.5) and circle (Fig. 12).
SCENARIOS = ("x_translation_c050", "circle")
#: Error-control accuracy of radau3 for ideal sensors at more than 2 functions per link.
STIFF_ACCURACY = 1.0e-4
#: The figures of a row, and their ratio to the paper's option.
METRICS = ("rms_error_m", "max_error_m", "rms_error_phi_rad", "max_error_phi_rad", "residual_tip_rms_m")


@dataclass(frozen=True)
class TrackingCase:
    """One run of the study."""

    scenario: str
    plant: str
    modes_per_link: int
    sensors: str
    feedforward: str
    reference: str
    keep_path: bool = False  # keep the payload path (for the figure)


def group_of(row: dict) -> tuple:
    """A row's (scenario, plant, modes_per_link, sensors): the runs whose ratios share a paper run."""
    return (row["scenario"], row["plant"], row["modes_per_link"], row["sensors"])


def option_of(row: dict) -> tuple:
    """A row's option, (feedforward, reference)."""
    return (row["feedforward"], row["reference"])


def rows_by_case(rows: list[dict]) -> dict:
    """The rows by (scenario, plant, modes_per_link, sensors, feedforward, reference)."""
    return {(*group_of(r), *option_of(r)): r for r in rows}


def present_options(rows: list[dict]) -> list[tuple]:
    """The options of :data:`OPTIONS` that some row ran, in that order."""
    ran = {option_of(r) for r in rows}
    return [o for o in OPTIONS if o in ran]


def option_label(feedforward: str, reference: str) -> str:
    """A short name of an option: 'paper', 'paper + dynamic', 'full + static', 'flexible', 'flexible + settled'."""
    if feedforward == "flexible" and reference == "dynamic":
        return "flexible"
    return feedforward if reference == "rigid" else f"{feedforward} + {reference}"


def tracking_cases(scenarios=SCENARIOS, plants=PLANTS, sensors=SENSORS, options=OPTIONS,
                   path_of=(("truth", 2, "ideal"),)) -> list[TrackingCase]:
    """The study's cases: every scenario x plant x sensors x option; the paper's option is always included.

    ``path_of``: the (plant, N, sensors) whose runs keep their payload path for the figure.
    """
    options = tuple(options)
    if PAPER_OPTION not in options:
        options = (PAPER_OPTION,) + options
    unknown = [o for o in options if o not in OPTIONS]
    if unknown:
        raise ValueError(f"options = {unknown!r} are not valid; valid: {OPTIONS!r}")
    return [TrackingCase(s, p, n, se, ff, ref, keep_path=(p, n, se) in path_of)
            for s in scenarios for p, n in plants for se in sensors for ff, ref in options]


def case_scenario(case: TrackingCase, duration: float | None = None) -> Scenario:
    """The scenario of a case (module docstring: radau3 for ideal sensors beyond 2 functions per link)."""
    sc = apply_overrides(load_scenario(case.scenario), plant=case.plant, sensors=case.sensors,
                         modes_per_link=case.modes_per_link, feedforward=case.feedforward, reference=case.reference,
                         duration=duration)
    if case.sensors == "ideal" and case.modes_per_link > 2:
        sc = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, scheme="radau3",
                                                                    accuracy=STIFF_ACCURACY, use_error_control=True))
    return sc


def run_case(case: TrackingCase, duration: float | None = None) -> dict:
    """One row: the case's settings, its :data:`METRICS`, ``status`` (ok / diverged / failed), ``error``,
    ``wall_time_s``; with ``keep_path`` also ``path``: {t, rho, rho_d} (lists, every other logged sample)."""
    from drake_flexloop.experiments.guard import SimulationDiverged

    row = dataclasses.asdict(case)
    row.pop("keep_path")
    t0 = time.perf_counter()
    try:
        res = run_scenario(case_scenario(case, duration))
        row.update({k: res.summary.get(k) for k in METRICS})
        row["status"], row["error"] = "ok", None
        if case.keep_path:
            row["path"] = {"t": res.t[::2].tolist(), "rho": res.signals["rho"][::2].tolist(),
                           "rho_d": res.signals["rho_d"][::2].tolist()}
    except SimulationDiverged as err:
        row["status"], row["error"] = "diverged", str(err)
    except Exception as err:  # noqa: BLE001 - a failed case is recorded, the study goes on
        row["status"], row["error"] = "failed", f"{type(err).__name__}: {err}"
    row["wall_time_s"] = time.perf_counter() - t0
    return row


def run_cases(cases, *, workers: int = 1, duration: float | None = None, progress=None) -> list[dict]:
    """Every case's row (in the order of ``cases``), in ``workers`` processes, with the ratios (:func:`with_ratios`).

    ``progress``, if given, is called with a :class:`~drake_flexloop.parallel.JobProgress` as each case finishes
    (:func:`~drake_flexloop.parallel.run_jobs`; its result the case's row).
    """
    from drake_flexloop.parallel import run_jobs

    return with_ratios(run_jobs(run_case, [(c, duration) for c in cases], workers=workers, progress=progress))


def with_ratios(rows: list[dict]) -> list[dict]:
    """The rows with ``<metric>_ratio``: each metric over the paper option's in the same group (None when
    either is missing)."""
    paper = {group_of(r): r for r in rows if option_of(r) == PAPER_OPTION}
    out = []
    for r in rows:
        r = dict(r)
        base = paper.get(group_of(r))
        for m in METRICS:
            a = r.get(m)
            b = None if base is None or base.get("status") != "ok" else base.get(m)
            r[f"{m}_ratio"] = (float(a) / float(b)) if (a is not None and b not in (None, 0.0)
                                                         and r.get("status") == "ok") else None
        out.append(r)
    return out


def path_errors(row: dict) -> np.ndarray:
    """(k, 3) payload error rho - rho_d of a row that kept its path."""
    return np.asarray(row["path"]["rho"]) - np.asarray(row["path"]["rho_d"])


def _group_label(plant: str, n: int, sensors: str) -> str:
    return f"{plant} N={n} {'ideal' if sensors == 'ideal' else '1 ms'}"


def _cell(row: dict | None) -> str:
    if row is None:
        return "not run"
    if row["status"] != "ok":
        return row["status"]
    vib = row.get("residual_tip_rms_m")
    vib = "-" if vib is None else f"{1e3 * vib:.3g}"
    return f"{1e3 * row['rms_error_m']:.3g} / {1e3 * row['rms_error_phi_rad']:.3g} / {vib}"


def _ratio_cell(row: dict | None) -> str:
    if row is None or row["status"] != "ok" or row.get("rms_error_m_ratio") is None:
        return "-"
    vib = row.get("residual_tip_rms_m_ratio")
    vib = "-" if vib is None else f"{vib:.2g}"
    return f"{row['rms_error_m_ratio']:.2g} / {row['rms_error_phi_rad_ratio']:.2g} / {vib}"


def report_markdown(rows: list[dict], *, command: str | None = None, wall_time_s: float | None = None) -> str:
    """The study's tables (markdown): per scenario, each option's x-y RMS (mm) / phi RMS (mrad) / residual
    vibration (mm) per plant and sensors, then the same as ratios to the paper's option."""
    lines = ["# The tracking study", ""]
    lines.append("Every feedforward and reference option of eq. (54) (docs/tracking.md) on each plant, at 2 and 10 "
                 "shape functions per link, with ideal and the 1 ms sensors. Each cell: x-y RMS error (mm) / "
                 "phi RMS error (mrad) / residual vibration, the RMS tip deflection of links 4 and 5 over the "
                 "last second after the move (mm). Ideal sensors at N = 10 run radau3 at accuracy "
                 f"{STIFF_ACCURACY:g}; the 1 ms sensors carry the rig's noise and quantisation (seed of the "
                 "scenario file).")
    if command:
        lines += ["", f"Made by `{command}`" + (f" in {wall_time_s / 60:.1f} min." if wall_time_s else ".")]
    by_key = rows_by_case(rows)
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    groups = list(dict.fromkeys(group_of(r)[1:] for r in rows))
    options = present_options(rows)
    for s in scenarios:
        for title, fmt in (("errors", _cell), ("ratios to the paper's option", _ratio_cell)):
            lines += ["", f"## {s}: {title}", ""]
            lines.append("| option | " + " | ".join(_group_label(*g) for g in groups) + " |")
            lines.append("|---|" + "---|" * len(groups))
            for ff, ref in options:
                cells = [fmt(by_key.get((s, *g, ff, ref))) for g in groups]
                lines.append(f"| {option_label(ff, ref)} | " + " | ".join(cells) + " |")
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", "## Runs that did not finish", ""]
        for r in failed:
            lines.append(f"- {r['scenario']} {_group_label(r['plant'], r['modes_per_link'], r['sensors'])} "
                         f"{option_label(r['feedforward'], r['reference'])}: {r['status']}: {r['error']}")
    return "\n".join(lines) + "\n"


def run_text(row: dict) -> str:
    """A run's row as a progress line names it: scenario, plant, N, sensors, option (:func:`option_label`), and
    its x-y RMS error in mm, or its status when it did not end ``ok``."""
    what = f"{1e3 * row['rms_error_m']:.3g} mm" if row["status"] == "ok" else row["status"]
    return (f"{row['scenario']} {row['plant']} N = {row['modes_per_link']} {row['sensors']} "
            f"{option_label(row['feedforward'], row['reference'])}: {what}")


def path_case(plants, sensors) -> tuple:
    """The (plant, N, sensors) whose payload paths the study's figure shows, of the ``plants`` ((plant, N)
    pairs) and ``sensors`` run: the first truth plant (else the first plant), with ideal sensors when they are
    run."""
    plant = next((c for c in plants if c[0] == "truth"), plants[0])
    return (*plant, "ideal" if "ideal" in sensors else sensors[0])
