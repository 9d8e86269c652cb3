"""GaugeFilter: the strain-gauge amplifier's analog low-pass, continuous states on the strains (docs/model.md section 17).

The strain-gauge amplifiers filter the bridge signal before the ADC samples
it (an anti-alias filter below the 500 Hz Nyquist frequency of the 1 kHz
sampling). Per gauge, with ``omega = 2 pi f_c`` and the gauge strain
``eps = S q_e`` (:func:`~drake_flexloop.systems.sensor_model.gauge_strain_matrix`):

* order 1: ``dy/dt = omega (eps - y)``; step response ``1 - exp(-omega t)``,
  pole ``-omega``;
* order 2: ``d2y/dt2 + 2 zeta omega dy/dt + omega^2 y = omega^2 eps``;
  step response (zeta < 1) ``1 - exp(-zeta omega t) (cos(omega_d t) +
  zeta / sqrt(1 - zeta^2) sin(omega_d t))``, ``omega_d = omega sqrt(1 - zeta^2)``;
  poles ``omega (-zeta +- i sqrt(1 - zeta^2))`` (zeta = 1/sqrt(2): Butterworth).

Outputs ``strain`` (y, the amplifier output the ADC samples) and
``strain_rate`` (dy/dt, exact: the state derivative, for the continuous
ideal-sensor chain). The state starts at zero strain.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LinearSystem, PassThrough

from drake_flexloop.model.params import Sensors
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.sensor_model import N_GAUGES, gauge_strain_matrix

__all__ = ["GaugeFilter", "gauge_filter_from_params", "gauge_filter_matrices"]


def gauge_filter_matrices(strain_matrix, cutoff: float, order: int, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_f, B_f) of the amplifiers (module docstring): dz/dt = A_f z + B_f q_e, the one home of their equations.

    Order 1: z = y (6), dy/dt = omega (S q_e - y). Order 2: z = [y, dy/dt]
    (12), d2y/dt2 = omega^2 (S q_e - y) - 2 zeta omega dy/dt. ``cutoff`` in
    Hz; ``strain_matrix`` S (6, 4N).
    """
    S = np.asarray(strain_matrix, dtype=float)
    w = 2.0 * math.pi * float(cutoff)
    if order == 1:
        return -w * np.eye(N_GAUGES), w * S
    Af = np.zeros((2 * N_GAUGES, 2 * N_GAUGES))
    Af[:N_GAUGES, N_GAUGES:] = np.eye(N_GAUGES)
    Af[N_GAUGES:, :N_GAUGES] = -w * w * np.eye(N_GAUGES)
    Af[N_GAUGES:, N_GAUGES:] = -2.0 * float(damping) * w * np.eye(N_GAUGES)
    Bf = np.zeros((2 * N_GAUGES, S.shape[1]))
    Bf[N_GAUGES:] = w * w * S
    return Af, Bf


class GaugeFilter(Diagram):
    """First- or second-order low-pass on the six gauge strains (module docstring).

    Input ``q_e`` (4N), outputs ``strain`` (6) and ``strain_rate`` (6, 1/s).
    The equations are :func:`gauge_filter_matrices`'; Drake's compiled
    ``LinearSystem`` integrates them (states z, starting at zero strain) with
    the outputs ``[strain; strain_rate] = C z + D q_e``: for order 2 ``z``
    itself, for order 1 ``[y; omega (S q_e - y)]``. A diagram of Drake's
    primitives, so it converts to AutoDiffXd like one, and costs no Python
    call per integrator stage.

    Parameters
    ----------
    strain_matrix : array (6, 4N)
        S, strains S q_e.
    cutoff : float
        f_c, Hz, > 0.
    order : {1, 2}
    damping : float
        zeta of the second-order filter, > 0 (ignored for order 1).
    """

    def __init__(self, strain_matrix, cutoff, order=2, damping=1.0 / math.sqrt(2.0)):
        Diagram.__init__(self)
        f = float(cutoff)
        if not (math.isfinite(f) and f > 0.0):
            raise ValueError(f"sensors.gauge_filter_cutoff = {cutoff!r} is out of range; valid: (0, inf) Hz")
        if order not in (1, 2):
            raise ValueError(f"sensors.gauge_filter_order = {order!r} is out of range; valid: 1 or 2")
        z = float(damping)
        if not (math.isfinite(z) and z > 0.0):
            raise ValueError(f"sensors.gauge_filter_damping = {damping!r} is out of range; valid: (0, inf)")
        self._S = np.asarray(strain_matrix, dtype=float)
        self._cutoff, self._order, self._zeta = f, int(order), z
        self._w = 2.0 * math.pi * f
        self._Af, self._Bf = gauge_filter_matrices(self._S, f, self._order, z)
        n_q = self._S.shape[1]
        if self._order == 2:
            C, D = np.eye(2 * N_GAUGES), np.zeros((2 * N_GAUGES, n_q))
        else:
            C = np.vstack([np.eye(N_GAUGES), -self._w * np.eye(N_GAUGES)])
            D = np.vstack([np.zeros((N_GAUGES, n_q)), self._w * self._S])
        b = DiagramBuilder()
        lin = b.AddNamedSystem("amplifiers", LinearSystem(self._Af, self._Bf, C, D))
        split = b.AddNamedSystem("split", Demultiplexer([N_GAUGES, N_GAUGES]))
        b.Connect(lin.get_output_port(), split.get_input_port())
        if n_q:
            b.ExportInput(lin.get_input_port(), "q_e")
        else:  # a rigid rig: no elastic coordinates, strains stay zero; the port stays, of size 0
            b.ExportInput(b.AddNamedSystem("no_q_e", PassThrough(0)).get_input_port(), "q_e")
        b.ExportOutput(split.get_output_port(0), "strain")
        b.ExportOutput(split.get_output_port(1), "strain_rate")
        b.BuildInto(self)

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_f, B_f) of :func:`gauge_filter_matrices`: dz/dt = A_f z + B_f q_e (copies)."""
        return self._Af.copy(), self._Bf.copy()

    @property
    def poles(self) -> np.ndarray:
        """The filter's poles per gauge, 1/s (complex, ``order`` of them)."""
        w, z = self._w, self._zeta
        if self._order == 1:
            return np.array([-w + 0j])
        return np.roots([1.0, 2.0 * z * w, w * w]).astype(complex)


def gauge_filter_from_params(rig: Rig, sensors: Sensors | None = None):
    """The :class:`GaugeFilter` of ``sensors`` (default the rig's), or None when ``gauge_filter_cutoff`` is null."""
    sensors = rig.params.sensors if sensors is None else sensors
    if sensors.gauge_filter_cutoff is None:
        return None
    return GaugeFilter(gauge_strain_matrix(rig, sensors), sensors.gauge_filter_cutoff,
                       sensors.gauge_filter_order, sensors.gauge_filter_damping)
