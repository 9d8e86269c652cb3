"""Iterative learning of the flexible feedforward: the path it inverts, refined from run to run on the truth plant.

A lab repeats a manoeuvre; each run shows the payload error that the design
model's inverse (:mod:`drake_flexloop.systems.complete_reference`) left.
Iteration k runs the scenario with the flexible feedforward inverting the
design plant along ``rho_d + delta_k`` and updates

    delta_{k+1} = delta_k + gain * Q[rho_d - rho_k],

with ``rho_k`` the payload path of run k (the plant's, as a lab's external
measurement would give it) and Q a zero-phase low-pass (a 4th-order
Butterworth at ``cutoff_hz`` run forwards and backwards, ``scipy.signal.filtfilt``),
the learning filter that keeps the update out of the band where the
truth plant and its design model part. Since the loop makes the truth
payload follow the inverted path to within a few per cent (docs/tracking.md),
``rho_{k+1} - rho_d ~ (1 - gain) (rho_k - rho_d)`` plus what Q leaves out:
with gain 1 the error falls by an order of magnitude per iteration until it
reaches what Q passes and the run-to-run scatter (the 1 ms sensors' noise
and quantisation).

The correction is the cubic spline of the filtered samples (its rates are
the spline's); the error before the move and the first
:data:`START_TAPER_S` are tapered to zero so the correction starts at rest.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt

from drake_flexloop.experiments.scenario import Scenario
from drake_flexloop.experiments.simulation import build_scenario, run_scenario

__all__ = ["DEFAULT_CUTOFF_HZ", "START_TAPER_S", "PathCorrection", "LearningResult", "learn", "update",
           "report_markdown"]

#: The learning filter's cut-off, Hz: below the design model's first elastic mode (4 Hz) the truth and the
#: design model agree best; the error's content above it is mostly the vibration the settled reference removes.
DEFAULT_CUTOFF_HZ = 3.0
#: The correction is tapered from 0 at t = 0 to 1 over this time, s (a quintic blend: rest at the start).
START_TAPER_S = 0.1


@dataclass(frozen=True)
class PathCorrection:
    """delta(t) as a cubic spline through samples (held at the end value after the last sample, zero before 0)."""

    t: np.ndarray
    delta: np.ndarray  # (k, 3) m, m, rad

    def __post_init__(self):
        object.__setattr__(self, "_spline", CubicSpline(self.t, self.delta, axis=0, bc_type="clamped"))

    def __call__(self, t):
        """(delta, deltadot, deltaddot) at times t (k,), each (k, 3)."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        sp = self._spline
        return sp(t), sp(t, 1), sp(t, 2)


@dataclass
class LearningResult:
    """Per iteration: the run's summary figures; the last correction; the payload errors of the first and last runs."""

    scenario: Scenario
    rows: list = field(default_factory=list)  # dicts: iteration, rms_error_m, max_error_m, rms_error_phi_rad, ...
    correction: PathCorrection | None = None
    first_error: np.ndarray | None = None  # (k, 3) rho - rho_d of iteration 0
    last_error: np.ndarray | None = None
    t: np.ndarray | None = None
    wall_time_s: float = 0.0


def _taper(t):
    s = np.clip(np.asarray(t) / START_TAPER_S, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def update(correction: PathCorrection | None, t, error, *, gain: float, cutoff_hz: float) -> PathCorrection:
    """The next correction: ``delta + gain * Q[rho_d - rho]`` on the run's log times ``t`` (evenly spaced)."""
    t = np.asarray(t, dtype=float)
    e = -np.asarray(error, dtype=float)  # rho_d - rho
    dt = float(t[1] - t[0])
    nyquist = 0.5 / dt
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f"cutoff_hz = {cutoff_hz!r} is out of range; valid: (0, {nyquist:g}) Hz (the log's Nyquist)")
    b, a = butter(4, cutoff_hz / nyquist)
    filtered = filtfilt(b, a, e, axis=0) * _taper(t)[:, None]
    base = np.zeros_like(filtered) if correction is None else correction(t)[0]
    return PathCorrection(t, base + gain * filtered)


def learn(sc: Scenario, *, iterations: int = 4, gain: float = 1.0, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
          progress=None) -> LearningResult:
    """Run ``sc`` (its feedforward must be ``flexible``) ``iterations + 1`` times, learning the path (module docstring).

    ``progress(k, iterations, row)`` after each run. Raises ValueError for a scenario without the flexible
    feedforward, ``iterations`` < 1, ``gain`` outside (0, 2) or a cut-off outside (0, Nyquist of the log).
    """
    if sc.manoeuvre == "torque_pulse" or sc.controller.feedforward != "flexible":
        raise ValueError(f"{sc.name}: learning refines the flexible feedforward's path; valid: a closed-loop "
                         "scenario with controller.feedforward 'flexible'")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations = {iterations!r} is out of range; valid: integers >= 1")
    if not (math.isfinite(gain) and 0.0 < gain < 2.0):
        raise ValueError(f"gain = {gain!r} is out of range; valid: (0, 2) (the update's contraction 1 - gain)")
    out = LearningResult(sc)
    t0 = time.perf_counter()
    correction = None
    for k in range(iterations + 1):
        built = build_scenario(sc, path_correction=correction)
        res = run_scenario(sc, built=built)
        err = res.signals["rho"] - res.signals["rho_d"]
        s = res.summary
        row = {"iteration": k, **{m: s.get(m) for m in ("rms_error_m", "max_error_m", "rms_error_phi_rad",
                                                         "max_error_phi_rad", "residual_tip_rms_m")},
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
             f"{sc.controller.reference or 'dynamic'}: each iteration inverts the design plant along the path "
             "corrected by the filtered error of the run before (docs/tracking.md, iterative learning).", ""]
    if command:
        lines += [f"Made by `{command}` in {result.wall_time_s / 60:.1f} min.", ""]
    lines += ["| iteration | x-y RMS (mm) | x-y max (mm) | phi RMS (mrad) | residual vibration (mm) | largest correction (mm) |",
              "|---|---|---|---|---|---|"]
    for r in result.rows:
        vib = "-" if r["residual_tip_rms_m"] is None else f"{1e3 * r['residual_tip_rms_m']:.3g}"
        lines.append(f"| {r['iteration']} | {1e3 * r['rms_error_m']:.3g} | {1e3 * r['max_error_m']:.3g} | "
                     f"{1e3 * r['rms_error_phi_rad']:.3g} | {vib} | {1e3 * r['largest_correction_m']:.3g} |")
    return "\n".join(lines) + "\n"
