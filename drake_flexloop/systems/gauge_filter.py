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
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.params import Sensors
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.sensor_model import N_GAUGES, gauge_strain_matrix

__all__ = ["GaugeFilter_", "GaugeFilter", "gauge_filter_from_params", "gauge_filter_matrices"]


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


@TemplateSystem.define("GaugeFilter_", T_list=[float, AutoDiffXd])
def GaugeFilter_(T):
    """First- or second-order low-pass on the six gauge strains (module docstring)."""

    class Impl(LeafSystem_[T]):
        """Input ``q_e`` (4N), outputs ``strain`` (6) and ``strain_rate`` (6, 1/s).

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

        def _construct(self, strain_matrix, cutoff, order=2, damping=1.0 / math.sqrt(2.0), converter=None):
            LeafSystem_[T].__init__(self, converter)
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
            self._q_e = self.DeclareVectorInputPort("q_e", self._S.shape[1])
            self.DeclareContinuousState(N_GAUGES * self._order)
            xc = {self.xc_ticket()}
            self.DeclareVectorOutputPort("strain", N_GAUGES, self._calc_strain, prerequisites_of_calc=xc)
            rate_deps = xc if self._order == 2 else {self.xc_ticket(), self._q_e.ticket()}
            self.DeclareVectorOutputPort("strain_rate", N_GAUGES, self._calc_rate, prerequisites_of_calc=rate_deps)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._S, other._cutoff, other._order, other._zeta, converter=converter)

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

        def _x(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def _calc_strain(self, context, output):
            output.SetFromVector(self._x(context)[:N_GAUGES])

        def _calc_rate(self, context, output):
            x = self._x(context)
            if self._order == 2:
                output.SetFromVector(x[N_GAUGES:])
            else:
                output.SetFromVector(self._w * (self._S @ self._q_e.Eval(context) - x))

        def DoCalcTimeDerivatives(self, context, derivatives):
            derivatives.get_mutable_vector().SetFromVector(self._Af @ self._x(context) + self._Bf @ self._q_e.Eval(context))

    return Impl


GaugeFilter = GaugeFilter_[None]


def gauge_filter_from_params(rig: Rig, sensors: Sensors | None = None):
    """The :class:`GaugeFilter` of ``sensors`` (default the rig's), or None when ``gauge_filter_cutoff`` is null."""
    sensors = rig.params.sensors if sensors is None else sensors
    if sensors.gauge_filter_cutoff is None:
        return None
    return GaugeFilter(gauge_strain_matrix(rig, sensors), sensors.gauge_filter_cutoff,
                       sensors.gauge_filter_order, sensors.gauge_filter_damping)
