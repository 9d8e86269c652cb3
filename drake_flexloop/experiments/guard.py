"""The divergence guard and the progress line of a simulation.

A run that leaves what the rig can do is stopped at once, with the time, the
quantity, its value and its bound (:class:`SimulationDiverged`), instead of
ending with a success-looking summary of impossible numbers. The guard is a
Simulator monitor (called after every integrator step) that checks:

* the state is finite, and every link's tip deflection |v(l)| stays below
  ``max_tip_deflection_fraction`` of the link's length (the linear elastic
  kinematics of the model, docs/model.md section 4, mean nothing beyond a
  small fraction): after every step, or every ``check_period_s`` (1 ms) of
  simulated time when the steps are shorter, against divergence rates of a
  few per second;
* the loop-closure error stays below ``max_closure_error_m`` (every
  ``closure_check_period_s``, 10 ms: a drifting closure is a late symptom);
* the energy E (kinetic + elastic, the plant's ``energy`` port) stays below
  ``energy_factor`` times what it started with plus what the torques can
  have put in, ``E(0) + int max(tau^T thetadot, 0) dt``, plus 1 J (checked
  every ``energy_check_period_s``, 0.1 s, the work integrated at the same
  instants).

A plant that steps itself several steps per discrete update (the compiled
loops of :mod:`drake_flexloop.systems.compiled_loop`) gives the check of
each update's steps on a ``state_check`` port; the guard reads that, and
reports the time of the state it names.

The bounds are scenario parameters (``guard:`` in a scenario file) with
defaults that a correct run never reaches: the paper's experiments stay
below 15 % of link length in tip deflection and 1e-9 m in closure error.
The same monitor keeps the maxima over those checks that the summary reports, so a
coarse ``log_period`` cannot hide them, and prints the progress line, about
once a second of wall time with an estimate of the time left.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import EventStatus

from drake_flexloop.model.state_check import _largest_tip_fraction, _state_check

__all__ = ["GuardConfig", "SimulationFailedError", "SimulationDiverged", "RunMonitor", "Progress"]

#: Energy slack in J added to the energy bound (a rig at rest has E = 0).
ENERGY_SLACK_J = 1.0


@dataclass
class GuardConfig:
    """Bounds of the divergence guard (:mod:`drake_flexloop.experiments.guard`)."""

    enabled: bool = True  # off: no checks and no per-step maxima (the summary then comes from the logs alone)
    max_tip_deflection_fraction: float = 0.25  # |v(l)| / link length
    max_closure_error_m: float = 1.0e-3  # m, largest |x|, |y| closure error (rad for the angle)
    energy_factor: float = 10.0  # E(t) <= factor (E(0) + work of the torques) + 1 J
    check_period_s: float = 1.0e-3  # s of simulated time between state and tip checks (at most one per step)
    closure_check_period_s: float = 0.01  # s of simulated time between closure-error checks
    energy_check_period_s: float = 0.1  # s of simulated time between energy checks


class SimulationFailedError(RuntimeError):
    """A simulation that could not go on (an integrator failure, a non-finite state), at ``time_s``."""

    def __init__(self, message: str, *, time_s: float):
        super().__init__(message)
        self.time_s = float(time_s)


class SimulationDiverged(SimulationFailedError):
    """The divergence guard stopped the run: ``quantity`` reached ``value`` beyond ``bound`` at ``time_s``."""

    def __init__(self, *, time_s: float, quantity: str, value: float, bound: float, unit: str = "",
                 field: str = ""):
        u = f" {unit}" if unit else ""
        why = f" ({field})" if field else ""
        super().__init__(
            f"diverged at t = {time_s:.4f} s: {quantity} = {value:.4g}{u} exceeds the bound {bound:.4g}{u}{why}",
            time_s=time_s,
        )
        self.quantity = quantity
        self.value = float(value)
        self.bound = float(bound)


class Progress:
    """The progress line on stderr: about once a second of wall time, with the time left.

    On a terminal the line is rewritten in place (``\\r``); otherwise each
    update is a line of its own, so a log file gets a few readable lines.
    """

    def __init__(self, duration: float, label: str, stream=None, *, every_s: float = 1.0):
        self.duration = float(duration)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s
        self.t0 = time.perf_counter()
        self.next_wall = self.t0 + every_s
        self.started = False

    def _line(self, t: float, now: float) -> str:
        frac = min(1.0, max(0.0, t / self.duration)) if self.duration > 0 else 1.0
        wall = now - self.t0
        left = wall * (1.0 - frac) / frac if frac > 0 else math.inf
        left_text = "?" if not math.isfinite(left) else f"{left:.0f} s"
        return (f"{self.label}: t = {t:.3f} / {self.duration:g} s [{100 * frac:5.1f} %], "
                f"wall {wall:.1f} s, about {left_text} left")

    def update(self, t: float, force: bool = False) -> None:
        """Print the line if a second of wall time has passed (or ``force``)."""
        now = time.perf_counter()
        if not force and now < self.next_wall:
            return
        self.next_wall = now + self.every_s
        self.started = True
        if self.tty:
            self.stream.write("\r" + self._line(t, now))
        else:
            self.stream.write(self._line(t, now) + "\n")
        self.stream.flush()

    def done(self, t: float) -> None:
        """The final line, always (a short run prints only this one)."""
        self.update(t, force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _elapsed(t: float, since: float, period: float, scale: float | None = None) -> bool:
    """Whether ``period`` s have passed from ``since`` to ``t``, to a billionth of the period (``scale`` when
    given): a check every 0.1 s on a 1 ms step grid falls on the 100th step, whatever the rounding of the
    step times."""
    return t - since >= period - 1e-9 * (period if scale is None else scale)


class RunMonitor:
    """The Simulator monitor of a run: divergence guard, per-step maxima and progress.

    Parameters
    ----------
    plant : System
        The plant (ports ``q_e``, ``closure_error``, ``energy``, ``theta_dot``
        and input ``tau``), inside ``root``.
    rig : Rig
    config : GuardConfig
    progress : Progress or None
    """

    def __init__(self, plant, rig, config: GuardConfig, progress: Progress | None = None):
        self.plant = plant
        self.config = config
        self.progress = progress
        self._tips = np.ascontiguousarray(np.stack([bas.tip_values() for bas in rig.bases])) if rig.N else np.zeros((4, 0))
        self._N = rig.N
        self._lengths = np.array([bas.length for bas in rig.bases]) if rig.N else np.ones(4)
        self._inv_lengths = 1.0 / self._lengths
        self._q_e = plant.GetOutputPort("q_e")
        self._closure = plant.GetOutputPort("closure_error")
        self._energy = plant.GetOutputPort("energy")
        self._theta_dot = plant.GetOutputPort("theta_dot")
        self._state = plant.GetOutputPort("state")
        # where q_e sits in the plant's state, if the plant says: then one port read per check, not two
        self._q_e_start = getattr(plant, "q_e_in_state", None)
        # or the check itself if the plant computes it with each state (the compiled loop's [c_j, c_j+K,
        # t_j+K, tolerance], c = [x . x, k, f, t_c] of the state at t_c, c_j+K summing up the K steps of
        # its update: the first beyond the tip bound, else the largest; c_j+K from t_j+K - tolerance on)
        self._check_port = plant.GetOutputPort("state_check") if plant.HasOutputPort("state_check") else None
        # the torque the plant receives: its input, or an output where the plant closes its own loop
        self._tau = plant.GetInputPort("tau") if plant.HasInputPort("tau") else plant.GetOutputPort("tau")
        self.max_tip_deflection_m = 0.0
        self.max_tip_deflection_fraction = 0.0
        self.max_closure_error_m = 0.0
        self.max_energy_j = 0.0
        self.energy0 = None
        self.work_in = 0.0
        self._last_energy_t = None
        self._next_check_t = -math.inf
        self._last_closure_t = -math.inf
        self.tripped: SimulationDiverged | None = None
        self.steps = 0

    def _trip(self, t, quantity, value, bound, unit="", field=""):
        self.tripped = SimulationDiverged(time_s=t, quantity=quantity, value=value, bound=bound, unit=unit,
                                          field=field)
        return EventStatus.ReachedTermination(self.plant, str(self.tripped))

    def start(self, root_context) -> None:
        """Record the initial energy and maxima (call after the initial state is set)."""
        pc = self.plant.GetMyContextFromRoot(root_context)
        self.energy0 = float(self._energy.Eval(pc)[0])
        self.max_energy_j = self.energy0
        self._last_energy_t = root_context.get_time()
        self._check_state(root_context.get_time(), pc)

    def _check_state(self, t, pc, closure: bool = True):
        """Finite state and tip deflections; the closure error too if ``closure``."""
        cfg = self.config
        t_c = t  # the time of the state checked
        if self._check_port is not None:
            c = self._check_port.Eval(pc)
            i = 4 if t >= c[8] - c[9] else 0
            ss, k, f, t_c = float(c[i]), int(c[i + 1]), float(c[i + 2]), float(c[i + 3])
        elif self._q_e_start is not None and self._N:
            x = self._state.Eval(pc)
            ss, k, f = _state_check(x, self._q_e_start, self._tips, self._inv_lengths)
        else:
            x = self._state.Eval(pc)
            ss = float(x @ x)
            k, f = _largest_tip_fraction(self._q_e.Eval(pc), self._tips, self._inv_lengths) if self._N else (0, 0.0)
        if not math.isfinite(ss):  # NaN or inf anywhere (or an overflowing state)
            return self._trip(t_c, "a plant state", float("nan"), 0.0, field="the state must stay finite")
        if self._N:
            if f > self.max_tip_deflection_fraction:
                self.max_tip_deflection_fraction = f
            v = f * float(self._lengths[k])
            if v > self.max_tip_deflection_m:
                self.max_tip_deflection_m = v
            if f > cfg.max_tip_deflection_fraction:
                name = ("B1", "B2", "B4", "B5")[k]
                return self._trip(t_c, f"the tip deflection of link {name}", v,
                                  cfg.max_tip_deflection_fraction * self._lengths[k], "m",
                                  f"guard.max_tip_deflection_fraction = {cfg.max_tip_deflection_fraction:g} "
                                  f"of its length {self._lengths[k]:g} m")
        if not closure:
            return None
        g = self._closure.Eval(pc)
        e = max(abs(float(g[0])), abs(float(g[1])))
        if e > self.max_closure_error_m:
            self.max_closure_error_m = e
        if not math.isfinite(e) or e > cfg.max_closure_error_m:
            return self._trip(t, "the loop-closure error", e, cfg.max_closure_error_m, "m",
                              "guard.max_closure_error_m")
        return None

    def _check_energy(self, t, pc):
        cfg = self.config
        dt = t - self._last_energy_t
        self._last_energy_t = t
        power = float(self._tau.Eval(pc) @ self._theta_dot.Eval(pc))
        self.work_in += max(power, 0.0) * dt
        E = float(self._energy.Eval(pc)[0])
        self.max_energy_j = max(self.max_energy_j, E)
        bound = cfg.energy_factor * (self.energy0 + self.work_in) + ENERGY_SLACK_J
        if cfg.enabled and (not math.isfinite(E) or E > bound):
            return self._trip(t, "the plant's energy", E, bound, "J",
                              f"guard.energy_factor = {cfg.energy_factor:g} times the initial energy plus the "
                              "torques' work, plus 1 J")
        return None

    def __call__(self, root_context):
        self.steps += 1
        t = root_context.get_time()
        status = None
        cfg = self.config
        if cfg.enabled and _elapsed(t, self._next_check_t, 0.0, cfg.check_period_s):
            self._next_check_t = t + cfg.check_period_s
            pc = self.plant.GetMyContextFromRoot(root_context)
            closure = _elapsed(t, self._last_closure_t, cfg.closure_check_period_s)
            if closure:
                self._last_closure_t = t
            status = self._check_state(t, pc, closure)
            if status is None and _elapsed(t, self._last_energy_t, cfg.energy_check_period_s):
                status = self._check_energy(t, pc)
        if self.progress is not None:
            self.progress.update(t)
        return status if status is not None else EventStatus.Succeeded()
