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
from drake_flexloop.model.params import RigParams, StructuralDamping, load_rig
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.resources import data_dir, default_rig_path

__all__ = ["physics_pieces", "paper_params", "rig_file_params", "RIG_MODEL", "RIG_SET", "PhysicsPiece", "Variant",
           "variants", "rig_params_of", "study_poses", "linear_growth", "nonlinear_run", "torque_chatter", "StudyRow",
           "SCENARIOS"]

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


def variants() -> list[Variant]:
    """The study's variants: the paper's model, the rig set, the rig set less each piece, plus each other piece."""
    out = [Variant("paper", ()), Variant("rig", RIG_SET)]
    out += [Variant(f"rig - {p}", tuple(q for q in RIG_SET if q != p)) for p in RIG_SET]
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


def nonlinear_run(scenario: str, N: int, variant: Variant, *, encoder_counts: int | None = None,
                  linear: bool = True, duration: float | None = None) -> StudyRow:
    """Run one cell of the study (module docstring); a divergence is a result, not an error."""
    sc = apply_overrides(load_scenario(scenario), plant="truth", modes_per_link=N, duration=duration)
    params = rig_params_of(paper_params(), variant.pieces, encoder_counts=encoder_counts)
    rig = build_rig(params, modes_per_link=N, basis=sc.basis)
    counts = int(params.sensors.encoder_counts_per_rev)
    growth = linear_growth(rig, study_poses(sc, rig), mu=sc.controller.mu, C1=sc.controller.C1) if linear else None
    row = StudyRow(scenario, N, variant.name, variant.pieces, counts, growth, "not run")
    if not all(physics_pieces()[p].discrete_plant for p in variant.pieces):
        row.message = "needs the continuous truth plant (a continuous system after the torque hold)"
        return row
    t0 = time.perf_counter()
    try:
        res = run_scenario(sc, built=build_scenario(sc, rig=rig))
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
