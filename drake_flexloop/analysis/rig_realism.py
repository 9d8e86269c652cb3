"""The rig-realism study: which high-frequency physics keeps the paper's loop stable at 2 to 10 functions per link.

The paper's experiments (L1 at C1 = 0.25, 0.5, 0.75 and the circle) on the
truth plant with the rig's gauge estimator and the 1 ms sensors, at N
shape functions per link, with pieces of the rig's physics (docs/model.md
sections 11 and 15-18) switched on and off:

* the linear verdict: the sampled closed loop (``analysis/closed_loop.py``)
  at rest at poses along the manoeuvre, its largest growth rate
  ``max log|z| / T`` (1/s) over the poses;
* the nonlinear run: the scenario on the discrete truth plant, its status
  (``ok`` or diverged at a time), the tracking errors, the tip
  deflections, and the torque chatter (RMS of the sample-to-sample change
  of the joint torques, N m).

A variant is a named set of :func:`physics_pieces` pieces; :func:`variants`
builds the study's: the paper's model, the candidate rig set
:data:`RIG_SET`, the rig set with each of its pieces off in turn, and with
each other piece added in turn. The values of the pieces and their
justification are in docs/model.md; the ones here are the estimates the
study examines.

:func:`run_cells` runs a list of cells (:func:`study_cells`, the matrix
:data:`SCENARIOS` x :data:`STUDY_N` x :func:`variants`; :func:`sensitivity_cells`,
the rig at :data:`SENSITIVITY_COUNTS` encoder counts) in worker processes
with progress; ``drake-flexloop realism`` runs it and writes the report
(:mod:`drake_flexloop.analysis.rig_realism_report` for its texts,
:func:`drake_flexloop.plots.rig_realism_figures.write_report` for the set).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from drake_flexloop.analysis.closed_loop import closed_loop, linearize_plant
from drake_flexloop.experiments.guard import SimulationFailedError
from drake_flexloop.experiments.scenario import Scenario, load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, manoeuvre_of, run_scenario
from drake_flexloop.model.params import RigParams, StructuralDamping
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.resources import data_dir, default_rig_path
from drake_flexloop.parallel import run_jobs

__all__ = ["CHECK_ACCURACY", "CHECK_GROWTH_EXPONENT", "accuracy_check_cells", "scenario_duration", "physics_pieces", "paper_params", "rig_file_params", "RIG_MODEL", "RIG_SET", "PhysicsPiece", "Variant",
           "variants", "rig_params_of", "study_poses", "linear_growth", "nonlinear_run", "torque_chatter", "StudyRow",
           "SCENARIOS", "STUDY_N", "SENSITIVITY_COUNTS", "SENSITIVITY_SCENARIOS", "SENSITIVITY_N", "StudyCell",
           "variant_named", "default_encoder_counts", "study_cells", "sensitivity_cells", "cell_cost",
           "run_cells"]

#: The paper's experiments of the study.
SCENARIOS = ("x_translation_c025", "x_translation_c050", "x_translation_c075", "circle")


@dataclass(frozen=True)
class PhysicsPiece:
    """One piece of the rig's physics: a name, what it is, and the model-file fields it sets."""

    name: str
    description: str
    sensors: dict = field(default_factory=dict)
    actuators: dict = field(default_factory=dict)
    damping: StructuralDamping | None = None
    discrete_plant: bool = True  # False: needs the continuous truth plant (a continuous system after the hold)


#: The rig file of the experiment files, the paper's rig (testbed.yaml) with the rig set of pieces on.
RIG_MODEL = "rig.yaml"
#: The pieces models/rig.yaml switches on: the study's candidate set (its question: do they keep mu = 0.8
#: stable at N = 4..10?). Their values are that file's, read by :func:`physics_pieces`.
RIG_SET = ("damping", "amplifier", "strain_rate_filter", "encoder_rate_filter")


def paper_params() -> RigParams:
    """The paper's rig, ``models/testbed.yaml``: the base the study's variants switch pieces on."""
    return load_rig(default_rig_path())


def rig_file_params() -> RigParams:
    """The experiment files' rig, ``models/rig.yaml``."""
    return load_rig(data_dir("models") / RIG_MODEL)


@functools.cache
def physics_pieces() -> dict[str, PhysicsPiece]:
    """The pieces (docs/model.md sections 11, 15-18 for the hardware and the values).

    Those of :data:`RIG_SET` carry the values of ``models/rig.yaml`` (one
    home: that file); the others the estimates of docs/model.md.
    """
    r = rig_file_params()
    s, d = r.sensors, r.flexibility.structural_damping()
    return {
        "damping": PhysicsPiece("damping", f"structural damping, {100 * d.ratio:g} % on every elastic mode",
                                damping=d),
        "amplifier": PhysicsPiece(
            "amplifier", f"strain-gauge amplifiers: order-{s.gauge_filter_order} low-pass at {s.gauge_filter_cutoff:g} Hz",
            sensors=dict(gauge_filter_cutoff=s.gauge_filter_cutoff, gauge_filter_order=s.gauge_filter_order,
                         gauge_filter_damping=s.gauge_filter_damping)),
        "strain_rate_filter": PhysicsPiece(
            "strain_rate_filter", f"{s.strain_rate_filter_cutoff:g} Hz first-order low-pass on the differenced strains",
            sensors=dict(strain_rate_filter_cutoff=s.strain_rate_filter_cutoff)),
        "encoder_rate_filter": PhysicsPiece(
            "encoder_rate_filter",
            f"{s.encoder_rate_filter_cutoff:g} Hz first-order low-pass on the differenced encoder angles",
            sensors=dict(encoder_rate_filter_cutoff=s.encoder_rate_filter_cutoff)),
        "adc": PhysicsPiece("adc", "16-bit strain ADC, full scale +-2e-3", sensors=dict(adc_bits=16, adc_range=2.0e-3)),
        "torque_lag": PhysicsPiece("torque_lag", "motor torque loop as a 1 kHz first-order lag",
                                   actuators=dict(torque_loop_bandwidth=1000.0)),
    }


@dataclass(frozen=True)
class Variant:
    """A named set of physics pieces (a subset of :func:`physics_pieces`)."""

    name: str
    pieces: tuple[str, ...]


#: The rig set's pieces that are the estimator's choice rather than the rig's hardware (docs/model.md section 18).
RATE_FILTERS = ("strain_rate_filter", "encoder_rate_filter")


def variants() -> list[Variant]:
    """The study's variants: the paper's model, the rig set, the rig set less each piece, the rig's hardware alone
    (``rig - rate filters``: the rig set less the estimator's :data:`RATE_FILTERS`), plus each other piece."""
    out = [Variant("paper", ()), Variant("rig", RIG_SET)]
    out += [Variant(f"rig - {p}", tuple(q for q in RIG_SET if q != p)) for p in RIG_SET]
    out += [Variant("rig - rate filters", tuple(q for q in RIG_SET if q not in RATE_FILTERS))]
    out += [Variant(f"rig + {p}", RIG_SET + (p,)) for p in physics_pieces() if p not in RIG_SET]
    return out


def rig_params_of(params: RigParams, pieces, *, encoder_counts: int | None = None) -> RigParams:
    """``params`` with the named pieces of :func:`physics_pieces` switched on (and, if given, the encoder resolution)."""
    sensors, actuators, flexibility = params.sensors, params.actuators, params.flexibility
    physics = physics_pieces()
    for name in pieces:
        if name not in physics:
            raise ValueError(f"physics piece {name!r} is unknown; valid: {', '.join(physics)}")
        p = physics[name]
        if p.sensors:
            sensors = dataclasses.replace(sensors, **p.sensors)
        if p.actuators:
            actuators = dataclasses.replace(actuators, **p.actuators)
        if p.damping is not None:
            flexibility = dataclasses.replace(flexibility, damping=p.damping, modal_damping_ratio=0.0)
    if encoder_counts is not None:
        sensors = dataclasses.replace(sensors, encoder_counts_per_rev=int(encoder_counts))
    return dataclasses.replace(params, sensors=sensors, actuators=actuators, flexibility=flexibility)


def study_poses(sc: Scenario, rig: Rig, count: int = 5) -> np.ndarray:
    """``count`` payload poses (m, m, rad) spread in time over the scenario's manoeuvre, (count, 3)."""
    m = manoeuvre_of(sc, rig)
    return np.array([m.eval(t)[0] for t in np.linspace(0.0, m.duration, count)])


def linear_growth(rig: Rig, poses, *, mu: float, C1: float) -> float:
    """The sampled closed loop's largest growth rate ``max log|z| / T`` (1/s) over ``poses`` (rest linearisations)."""
    worst = -math.inf
    for rho in np.atleast_2d(poses):
        res = closed_loop(linearize_plant(rig, rho=np.asarray(rho, dtype=float)), mu=mu, C1=C1, sampled=True)
        worst = max(worst, float(res.max_real))
    return worst


def torque_chatter(tau: np.ndarray) -> float:
    """RMS over joints and samples of the change of the logged joint torques between log samples, N m."""
    d = np.diff(np.asarray(tau, dtype=float), axis=0)
    return float(np.sqrt(np.mean(d * d))) if d.size else 0.0


@dataclass
class StudyRow:
    """One cell of the study: a scenario at N with a variant, its linear verdict and its nonlinear run."""

    scenario: str
    N: int
    variant: str
    pieces: tuple[str, ...]
    encoder_counts: int
    linear_growth_per_s: float | None
    status: str  # "ok", "diverged", "failed", or "not run" (a piece the discrete plant refuses)
    diverged_at_s: float | None = None
    rms_error_mm: float | None = None
    max_error_mm: float | None = None
    rms_error_phi_mrad: float | None = None
    max_tip_deflection_mm: float | None = None
    torque_chatter_nm: float | None = None
    wall_time_s: float | None = None
    message: str = ""
    accuracy: float | None = None  # the discrete truth plant's plant_stepper.accuracy the run used


#: The discrete truth plant's accuracy of the study's accuracy check (:func:`accuracy_check_cells`).
CHECK_ACCURACY = 1.0e-4
#: A linearly unstable cell whose growth over the run, exp(g T), reaches this factor and still ran to the
#: end at the file's accuracy is re-run at :data:`CHECK_ACCURACY` (exp(3) = 20).
CHECK_GROWTH_EXPONENT = 3.0


def nonlinear_run(scenario: str, N: int, variant: Variant, *, encoder_counts: int | None = None,
                  linear: bool = True, duration: float | None = None, accuracy: float | None = None) -> StudyRow:
    """Run one cell of the study (module docstring); a divergence is a result, not an error.

    ``accuracy`` replaces the scenario file's ``plant_stepper.accuracy`` (the
    local error tolerance of the discrete truth plant's stepper).
    """
    sc = apply_overrides(load_scenario(scenario), plant="truth", modes_per_link=N, duration=duration)
    if accuracy is not None:
        sc = dataclasses.replace(sc, plant_stepper=dataclasses.replace(sc.plant_stepper, accuracy=float(accuracy)))
    params = rig_params_of(paper_params(), variant.pieces, encoder_counts=encoder_counts)
    rig = build_rig(params, modes_per_link=N, basis=sc.basis)
    counts = int(params.sensors.encoder_counts_per_rev)
    growth = linear_growth(rig, study_poses(sc, rig), mu=sc.controller.mu, C1=sc.controller.C1) if linear else None
    row = StudyRow(scenario, N, variant.name, variant.pieces, counts, growth, "not run",
                   accuracy=float(sc.plant_stepper.accuracy))
    if not all(physics_pieces()[p].discrete_plant for p in variant.pieces):
        row.message = "needs the continuous truth plant (a continuous system after the torque hold)"
        return row
    t0 = time.perf_counter()
    try:
        res = run_scenario(sc, built=build_scenario(sc, rig=rig, compiled_loop=True))
    except SimulationFailedError as err:
        row.status = "diverged" if "diverged" in str(err) else "failed"
        row.diverged_at_s = float(err.time_s)
        row.wall_time_s = time.perf_counter() - t0
        row.message = str(err).splitlines()[0]
        return row
    s = res.summary
    row.status = "ok"
    row.rms_error_mm = 1e3 * s["rms_error_m"]
    row.max_error_mm = 1e3 * s["max_error_m"]
    row.rms_error_phi_mrad = 1e3 * s["rms_error_phi_rad"]
    row.max_tip_deflection_mm = 1e3 * s["max_tip_deflection_m"]
    row.torque_chatter_nm = torque_chatter(res.signals["tau"])
    row.wall_time_s = s["wall_time_s"]
    return row


# ---------------------------------------------------------------------------
# The study: many cells, in worker processes, with progress
# ---------------------------------------------------------------------------

#: Shape functions per link of the study's matrix.
STUDY_N = (2, 4, 6, 10)
#: The encoder-resolution sensitivity: counts per revolution, with the "rig" variant, on these scenarios and N.
SENSITIVITY_COUNTS = (1024, 4096, 16384, 65536)
SENSITIVITY_SCENARIOS = ("x_translation_c050", "circle")
SENSITIVITY_N = (4, 10)


@dataclass(frozen=True)
class StudyCell:
    """One cell to run: a scenario at N with a variant and (None: the rig file's) an encoder resolution."""

    scenario: str
    N: int
    variant: Variant
    encoder_counts: int | None = None
    accuracy: float | None = None  # the discrete truth plant's accuracy; None: the scenario file's


def accuracy_check_cells(rows, *, duration: float | None = None, confirm_variant: str = "rig",
                         confirm_N=(4, 10)) -> list[StudyCell]:
    """The cells the study re-runs at :data:`CHECK_ACCURACY`.

    The L-stable stepper damps the modes it does not resolve, so at a loose
    accuracy a linearly unstable loop whose unstable mode is fast can run to
    the end (docs/design.md, "The truth plant's integration"). Re-run: every
    cell that ran to the end although its linear growth over the run reaches
    ``exp(CHECK_GROWTH_EXPONENT)``; and, as a confirmation, the cells of
    ``confirm_variant`` (the experiment files' rig) at ``confirm_N``.
    """
    out = []
    for r in rows:
        T = scenario_duration(r.scenario) if duration is None else float(duration)
        g = r.linear_growth_per_s
        suspect = r.status == "ok" and g is not None and math.isfinite(g) and g * T >= CHECK_GROWTH_EXPONENT
        confirm = r.variant == confirm_variant and r.N in confirm_N and r.status in ("ok", "diverged")
        if suspect or confirm:
            out.append(StudyCell(r.scenario, r.N, variant_named(r.variant), None, CHECK_ACCURACY))
    return list(dict.fromkeys(out))


def variant_named(name: str) -> Variant:
    """The variant of :func:`variants` called ``name``; ValueError naming the valid ones if none is."""
    for v in variants():
        if v.name == name:
            return v
    raise ValueError(f"variant {name!r} is unknown; valid: {', '.join(v.name for v in variants())}")


def default_encoder_counts() -> int:
    """The encoder resolution of the study's rigs (testbed.yaml's; no piece changes it), counts per revolution."""
    return int(paper_params().sensors.encoder_counts_per_rev)


def study_cells(scenarios=SCENARIOS, Ns=STUDY_N, variant_list=None) -> list[StudyCell]:
    """The matrix: ``scenarios`` x ``Ns`` x ``variant_list`` (default :func:`variants`), the file's encoders."""
    vs = variants() if variant_list is None else list(variant_list)
    return [StudyCell(s, int(N), v) for s in scenarios for N in Ns for v in vs]


def sensitivity_cells(counts=SENSITIVITY_COUNTS, scenarios=SENSITIVITY_SCENARIOS, Ns=SENSITIVITY_N,
                      variant: str = "rig") -> list[StudyCell]:
    """The encoder-resolution sensitivity: ``variant`` at each of ``counts`` for ``scenarios`` x ``Ns``."""
    v = variant_named(variant)
    return [StudyCell(s, int(N), v, int(k)) for s in scenarios for N in Ns for k in counts]


def _as_cell(cell) -> StudyCell:
    if isinstance(cell, StudyCell):
        return cell
    scenario, N, variant, *rest = cell
    v = variant if isinstance(variant, Variant) else variant_named(variant)
    return StudyCell(scenario, int(N), v, rest[0] if rest else None, rest[1] if len(rest) > 1 else None)


@functools.cache
def scenario_duration(scenario: str) -> float:
    """The scenario's simulated time, s; 1 s for one that does not load (its cell will fail at once)."""
    try:
        return float(load_scenario(scenario).duration)
    except (OSError, ValueError):
        return 1.0


def cell_cost(cell: StudyCell, duration: float | None = None, *, linear: bool = True) -> float:
    """A relative cost of a cell for the estimate of the time left (about seconds on one 2020s core).

    The run's simulated time times a per-second cost that grows with N (the
    discrete plant's step), plus the linear loop at the study's five poses
    (an eigenproblem growing as N^2 here). A diverging run costs less than
    this, so the estimate errs long.
    """
    t = scenario_duration(cell.scenario) if duration is None else float(duration)
    cost = t * (0.4 + 0.04 * cell.N) * (3.0 if cell.accuracy is not None and cell.accuracy < 1e-3 else 1.0)
    if linear:
        cost += 0.05 * cell.N * cell.N
    return cost


def _failed_row(cell: StudyCell, counts: int, err: BaseException) -> StudyRow:
    text = str(err).splitlines()[0] if str(err) else ""
    return StudyRow(cell.scenario, cell.N, cell.variant.name, cell.variant.pieces, counts, None, "failed",
                    message=f"{type(err).__name__}: {text}")


def _run_cell(cell: StudyCell, counts: int, linear: bool, duration: float | None) -> StudyRow:
    """One cell; any error becomes a row with status "failed" (the study goes on)."""
    t0 = time.perf_counter()
    try:
        return nonlinear_run(cell.scenario, cell.N, cell.variant, encoder_counts=cell.encoder_counts,
                             linear=linear, duration=duration, accuracy=cell.accuracy)
    except Exception as err:  # noqa: BLE001 - a failed cell is a result of the study
        row = _failed_row(cell, counts, err)
        row.wall_time_s = time.perf_counter() - t0
        return row


def run_cells(cells, *, workers: int = 1, duration: float | None = None, progress=None,
              clock=time.perf_counter, linear: bool = True) -> list[StudyRow]:
    """Run the study's cells (:class:`StudyCell` or ``(scenario, N, variant, encoder_counts)`` tuples, the
    variant a :class:`Variant` or a name) and return one :class:`StudyRow` per cell, in order.

    Cells that are the same run (the same scenario, N, pieces and encoder
    resolution, e.g. a sensitivity cell at the file's 4096 counts and the
    matrix cell) run once. The encoder resolution does not enter the linear
    model (``analysis/closed_loop.py`` leaves quantisation out), so the
    linear growth is computed once per scenario, N and pieces and shared by
    the cells that differ only in their counts. A cell that raises is a row
    with status ``"failed"`` and the error as its message.

    ``workers`` > 1 runs the cells on an embedded Dask cluster of that many
    worker processes (:func:`drake_flexloop.parallel.run_jobs`). ``progress``, if given, is called with a
    :class:`~drake_flexloop.parallel.JobProgress` after each run (its time left weighed by :func:`cell_cost`,
    its result the run's :class:`StudyRow`); ``duration`` overrides every
    scenario's simulated time (s); ``linear = False`` skips the linear
    loop (the rows' growth rates are None), e.g. for the accuracy check,
    whose cells have their growth in the matrix already.
    """
    cells = [_as_cell(c) for c in cells]
    default_counts = default_encoder_counts()
    counts_of = [default_counts if c.encoder_counts is None else int(c.encoder_counts) for c in cells]
    runs: dict[tuple, int] = {}  # run key -> index into jobs
    jobs: list[tuple[StudyCell, int, bool]] = []
    linear_from: dict[tuple, int] = {}  # linear key -> the job that computes the growth
    job_of_cell = []
    for c, k in zip(cells, counts_of):
        key = (c.scenario, c.N, c.variant.pieces, k, c.accuracy)
        lkey = key[:3]
        if key not in runs:
            lin = linear and lkey not in linear_from
            if lin:
                linear_from[lkey] = len(jobs)
            runs[key] = len(jobs)
            jobs.append((c, k, lin))
        job_of_cell.append(runs[key])
    results = run_jobs(_run_cell, [(c, k, lin, duration) for c, k, lin in jobs], workers=workers,
                       costs=[cell_cost(c, duration, linear=lin) for c, _, lin in jobs], progress=progress,
                       clock=clock)
    growth = {lkey: results[j].linear_growth_per_s for lkey, j in linear_from.items()}
    out = []
    for c, k, j in zip(cells, counts_of, job_of_cell):
        row = dataclasses.replace(results[j], pieces=tuple(results[j].pieces))
        if row.linear_growth_per_s is None:  # a run without the linear loop: the shared one
            row.linear_growth_per_s = growth.get((c.scenario, c.N, c.variant.pieces))
        row.variant = c.variant.name
        out.append(row)
    return out

