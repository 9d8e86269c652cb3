"""Iterative learning of the flexible feedforward: the path it inverts, refined from run to run on the truth plant.

A lab repeats a manoeuvre; each run shows the payload error that the design
model's inverse (:mod:`drake_flexloop.systems.complete_reference`) left.
Iteration k runs the scenario with the flexible feedforward inverting the
design plant along ``rho_d + delta_k`` and updates the accumulated correction

    delta_{k+1} = delta_k + gain * Q[rho_d - rho_k],

with ``rho_k`` the payload path of run k (the plant's, as a lab's external
measurement would give it) and Q a zero-phase low-pass (a 4th-order
Butterworth at ``cutoff_hz`` run forwards and backwards, ``scipy.signal.filtfilt``),
the learning filter that keeps the update out of the band where the truth
plant and its design model part. Each run draws fresh sensor noise (seed
``seed + k``), as a lab's repeated runs do.

Since the loop makes the truth payload follow the inverted path to within a
few per cent (docs/tracking.md), ``rho_{k+1} - rho_d ~ (1 - gain) (rho_k -
rho_d)`` for the error's content below the filter's cut-off; what the
filter stops, and the runs' scatter with the 1 ms sensors, stay. Measured
(docs/tracking.md): with ideal sensors one step of gain 1 removes most of
the error and later steps add little; gain 0.5 halves it at every step;
with the 1 ms sensors the scatter of single runs is as large as what can
be learned.

The correction is ``taper(t) U(t)``: U the cubic spline (not-a-knot) of the
accumulated filtered errors on the log's times, the taper a quintic blend
from 0 at t = 0 to 1 at :data:`START_TAPER_S`, so that the correction and
its two rates are zero at t = 0, where the plant starts at rest on the
path; after the last sample it holds its value with zero rates.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt

from drake_flexloop.experiments.guard import SimulationFailedError
from drake_flexloop.experiments.scenario import Scenario
from drake_flexloop.experiments.simulation import build_scenario, manoeuvre_end, reference_kind, run_scenario
from drake_flexloop.experiments.tracking import METRICS

__all__ = ["DEFAULT_CUTOFF_HZ", "START_TAPER_S", "PathCorrection", "LearningResult", "LearningFailed", "learn",
           "update", "check_cutoff", "report_markdown", "iteration_text", "report_document"]

#: The learning filter's cut-off, Hz: below the design model's first elastic mode (4 Hz), where the truth
#: plant's response to a change of the path is close to the identity (at 8 Hz a first step of gain 1 doubles
#: the error on L1).
DEFAULT_CUTOFF_HZ = 3.0
#: The correction is tapered from 0 at t = 0 to 1 over this time, s (a quintic blend: rest at the start).
START_TAPER_S = 0.1


class LearningFailed(RuntimeError):
    """A run after the first failed (a learned path the loop could not follow, or that left the workspace)."""


def _taper(t):
    """The quintic blend 0 -> 1 over [0, START_TAPER_S] and its two time derivatives."""
    s = np.clip(np.asarray(t, dtype=float) / START_TAPER_S, 0.0, 1.0)
    b = s**3 * (10.0 + s * (-15.0 + 6.0 * s))
    db = 30.0 * s**2 * (1.0 - s) ** 2 / START_TAPER_S
    ddb = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / START_TAPER_S**2
    return b, db, ddb


@dataclass(frozen=True)
class PathCorrection:
    """delta(t) = taper(t) U(t), U the spline through the accumulated samples ``U`` (k, 3) at times ``t``
    (module docstring); m, m, rad."""

    t: np.ndarray
    U: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "_spline", CubicSpline(self.t, self.U, axis=0))

    def __call__(self, t):
        """(delta, deltadot, deltaddot) at times t (k,), each (k, 3); held with zero rates after the last sample."""
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.t[0], self.t[-1])
        sp = self._spline
        U, dU, ddU = sp(tc), sp(tc, 1), sp(tc, 2)
        b, db, ddb = (x[:, None] for x in _taper(tc))
        delta = b * U
        rate = db * U + b * dU
        acc = ddb * U + 2.0 * db * dU + b * ddU
        after = (t > self.t[-1])[:, None]
        return delta, np.where(after, 0.0, rate), np.where(after, 0.0, acc)

    @property
    def delta(self) -> np.ndarray:
        """The correction at its own sample times, (k, 3)."""
        return self(self.t)[0]


@dataclass
class LearningResult:
    """Per iteration: the run's summary figures; the last correction; the payload errors of the first and last runs."""

    scenario: Scenario
    rows: list = field(default_factory=list)  # dicts: iteration, seed, rms_error_m, max_error_m, ...
    correction: PathCorrection | None = None
    first_error: np.ndarray | None = None  # (k, 3) rho - rho_d of iteration 0
    last_error: np.ndarray | None = None
    t: np.ndarray | None = None
    wall_time_s: float = 0.0


def check_cutoff(cutoff_hz: float, log_period: float) -> float:
    """The learning filter's cut-off checked against the log's Nyquist frequency, Hz."""
    nyquist = 0.5 / float(log_period)
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < nyquist):
        raise ValueError(f"cutoff_hz = {cutoff_hz!r} is out of range; valid: (0, {nyquist:g}) Hz (below the "
                         f"Nyquist frequency of the {1e3 * log_period:g} ms log)")
    return float(cutoff_hz)


def update(correction: PathCorrection | None, t, error, *, gain: float, cutoff_hz: float) -> PathCorrection:
    """The next correction: ``U + gain * Q[rho_d - rho]`` on the run's log times ``t`` (evenly spaced, s);
    ``error`` = rho - rho_d (k, 3)."""
    t = np.asarray(t, dtype=float)
    e = -np.asarray(error, dtype=float)  # rho_d - rho
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    if t.size < 2 or not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
        raise ValueError("the run's log times must be at least two, evenly spaced")
    check_cutoff(cutoff_hz, dt)
    b, a = butter(4, cutoff_hz / (0.5 / dt))
    # pad by about three of the filter's time constants, as far as the log allows
    padlen = min(t.size - 1, max(3 * max(len(a), len(b)), int(round(3.0 / (cutoff_hz * dt)))))
    filtered = filtfilt(b, a, e, axis=0, padlen=padlen)
    base = np.zeros_like(filtered) if correction is None else correction._spline(t)
    return PathCorrection(t, base + gain * filtered)


def learn(sc: Scenario, *, iterations: int = 4, gain: float = 1.0, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
          progress=None) -> LearningResult:
    """Run ``sc`` (its feedforward must be ``flexible``) ``iterations + 1`` times, learning the path (module docstring).

    ``progress(k, iterations, row)`` after each run. Raises ValueError before any run for a scenario without the
    flexible feedforward, one shorter than its manoeuvre, ``iterations`` < 1, ``gain`` outside (0, 2) or a
    cut-off outside (0, Nyquist of the log); the first run's errors as they are (bad input); LearningFailed for a
    later run that fails or diverges (its iteration named).
    """
    if sc.manoeuvre == "torque_pulse" or sc.controller.feedforward != "flexible":
        raise ValueError(f"{sc.name}: learning refines the flexible feedforward's path; valid: a closed-loop "
                         "scenario with controller.feedforward 'flexible'")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations = {iterations!r} is out of range; valid: integers >= 1")
    if not (math.isfinite(gain) and 0.0 < gain < 2.0):
        raise ValueError(f"gain = {gain!r} is out of range; valid: (0, 2) (the update's contraction 1 - gain)")
    check_cutoff(cutoff_hz, sc.log_period)
    end = manoeuvre_end(sc)
    if sc.duration < end - 1e-9:
        raise ValueError(f"duration = {sc.duration:g} s is out of range for learning; valid: at least the "
                         f"manoeuvre's {end:g} s (a lab repeats the whole manoeuvre)")
    out = LearningResult(sc)
    t0 = time.perf_counter()
    correction = None
    for k in range(iterations + 1):
        sck = dataclasses.replace(sc, seed=sc.seed + k)  # fresh noise for every run
        try:
            res = run_scenario(sck, built=build_scenario(sck, path_correction=correction))
        except (SimulationFailedError, ValueError) as err:
            if k == 0 and not isinstance(err, SimulationFailedError):
                raise
            raise LearningFailed(f"iteration {k} of {iterations}: {err}") from err
        err = res.signals["rho"] - res.signals["rho_d"]
        s = res.summary
        row = {"iteration": k, "seed": sck.seed,
               **{m: s.get(m) for m in METRICS},
               "largest_correction_m": 0.0 if correction is None else float(np.max(np.abs(correction.delta[:, :2])))}
        out.rows.append(row)
        if k == 0:
            out.first_error, out.t = err, res.t
        out.last_error = err
        if progress is not None:
            progress(k, iterations, row)
        if k < iterations:
            correction = update(correction, res.t, err, gain=gain, cutoff_hz=cutoff_hz)
    out.correction = correction
    out.wall_time_s = time.perf_counter() - t0
    return out


def report_markdown(result: LearningResult, *, command: str | None = None) -> str:
    """The learning's table (markdown): per iteration the x-y and phi RMS errors, the residual vibration and the
    largest correction of the path."""
    sc = result.scenario
    lines = ["# Learning the flexible feedforward's path", "",
             f"{sc.name} on the {sc.plant} plant at N = {sc.modes_per_link}, "
             f"{'ideal' if sc.sensors == 'ideal' else 'the 1 ms'} sensors, reference "
             f"{reference_kind(sc)}: each iteration inverts the design plant along the path "
             "corrected by the accumulated, filtered errors of the runs before (docs/tracking.md, iterative "
             "learning); each run draws fresh sensor noise.", ""]
    if command:
        lines += [f"Made by `{command}` in {result.wall_time_s / 60:.1f} min.", ""]
    lines += ["| iteration | x-y RMS (mm) | x-y max (mm) | phi RMS (mrad) | residual vibration (mm) | largest correction (mm) |",
              "|---|---|---|---|---|---|"]
    for r in result.rows:
        vib = "-" if r["residual_tip_rms_m"] is None else f"{1e3 * r['residual_tip_rms_m']:.3g}"
        lines.append(f"| {r['iteration']} | {1e3 * r['rms_error_m']:.3g} | {1e3 * r['max_error_m']:.3g} | "
                     f"{1e3 * r['rms_error_phi_rad']:.3g} | {vib} | {1e3 * r['largest_correction_m']:.3g} |")
    return "\n".join(lines) + "\n"


def iteration_text(k: int, iterations: int, row: dict) -> str:
    """Iteration ``k`` of ``iterations`` as a progress line names it: its x-y RMS error (mm) and phi RMS error
    (mrad)."""
    return (f"learn: iteration {k}/{iterations}: {1e3 * row['rms_error_m']:.3g} mm x-y RMS, "
            f"{1e3 * row['rms_error_phi_rad']:.3g} mrad phi RMS")


def report_document(result: LearningResult, *, iterations: int, gain: float, cutoff_hz: float,
                    provenance: dict | None = None) -> dict:
    """The learning's rows with its settings (the scenario's plant, sensors, noise, first seed, feedforward,
    reference, N and duration in s; ``iterations``, ``gain``, ``cutoff_hz`` in Hz), its wall time (s) and the
    ``provenance`` record: the document of ``learning.json``."""
    sc = result.scenario
    c = sc.controller
    settings = {"plant": sc.plant, "sensors": sc.sensors, "noise": sc.noise, "first_seed": sc.seed,
                "feedforward": c.feedforward, "reference": c.reference, "modes_per_link": sc.modes_per_link,
                "duration_s": sc.duration, "iterations": iterations, "gain": gain, "cutoff_hz": cutoff_hz}
    return {"settings": settings, "rows": result.rows, "wall_time_s": result.wall_time_s, "provenance": provenance}
