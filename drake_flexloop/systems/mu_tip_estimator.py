"""MuTipEstimator: payload pose and mu-tip output from encoders and gauges.

Section 6 of the paper: the three strain gauges on each of links 4 and 5
fit the deflection profile ``v(x) = q1 x^2 + q2 x^3`` by least squares;
arm 2's forward kinematics with those deflections gives the payload pose
``rho = F_2(theta_2, q_2e)``; the controller's output is the mu-tip pose of
eq. (9),

    rho_mu = mu rho + (1 - mu) [C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0)],

with its rate from eq. (8) under the paper's approximation
``J_itheta(theta_i, q_ie) ~ J_itheta(theta_i, 0)``,

    rho_mu_dot = mu rho_dot
                 + (1 - mu) [C1 J_1theta(theta_1, 0) theta_1_dot
                             + C2 J_2theta(theta_2, 0) theta_2_dot],

where ``rho_dot = J_2theta(theta_2, tips) theta_2_dot + (d rho / d tips)
tips_dot`` is the exact rate of the fitted ``rho``. Since the F_i(theta_i,
0) are rigid maps, ``rho_mu_dot`` is the exact time derivative of
``rho_mu`` along the measured signals.

Gauge fit: with ``h`` the gauge distance from the neutral axis and the
strain convention ``eps = h v''`` of :mod:`~drake_flexloop.systems.sensor_model`,
``v''(x_g) = 2 q1 + 6 q2 x_g = eps_g / h`` for the three gauges of a link,
solved by least squares; then ``v(l) = q1 l^2 + q2 l^3`` and ``v'(l) = 2 q1
l + 3 q2 l^2`` at the link length l. All of it is one constant matrix
(:func:`tip_deflection_map`), applied alike to strains and strain rates.
"""

from __future__ import annotations

from typing import NamedTuple

import math


import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.control.mu_tip import _mu_tip_poses, _mu_tip_rates
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.kinematics_kernel import arm_geometry
from drake_flexloop.model.params import Sensors, check_C1, check_mu
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.port_values import vector_value
from drake_flexloop.systems.scratch import scratch_value
from drake_flexloop.systems.sensor_model import N_GAUGES

__all__ = [
    "tip_deflection_map",
    "MuTipEstimatorParameters",
    "MuTipEstimator_",
    "MuTipEstimator",
]


class MuTipEstimatorParameters(NamedTuple):
    """The parameters of a :class:`MuTipEstimator` (its ``parameters``), set once at construction; the ones its
    kernels (``control.mu_tip``) read.

    ``mu``: mu of eq. (9) (dimensionless, [0, 1]); ``C1``: the load share of arm 1 (dimensionless, (0, 1));
    ``geometry``: the arms' geometry of ``control.mu_tip.arm_geometry`` (lengths in m); ``tip_map``: T (4, 6),
    [v_4(l), v_5(l), v_4'(l), v_5'(l)] (m, rad) = T strain (:func:`tip_deflection_map`); ``sensors``: the
    :class:`~drake_flexloop.model.params.Sensors` whose gauges it reads. The arrays are the block's own: not
    to be written.
    """

    mu: float
    C1: float
    geometry: np.ndarray
    tip_map: np.ndarray
    sensors: Sensors


def tip_deflection_map(rig: Rig, sensors: Sensors | None = None) -> np.ndarray:
    """The matrix T (4, 6) with [v_4(l), v_5(l), v_4'(l), v_5'(l)] = T eps.

    ``eps`` = the six gauge strains (link 4 then link 5). Per link, the
    least-squares fit of ``v''(x_g) = 2 q1 + 6 q2 x_g = eps_g / h`` gives
    ``(q1, q2) = A^+ eps / h`` with ``A = [2, 6 x_g]`` (3, 2); the tip rows
    are ``[l^2, l^3] A^+ / h`` (m) and ``[2 l, 3 l^2] A^+ / h`` (rad).

    Raises
    ------
    ValueError
        If a link's gauges cannot determine both coefficients (fewer than
        two distinct positions), or ``h`` is not positive.
    """
    sensors = rig.params.sensors if sensors is None else sensors
    h = float(sensors.gauge_distance_from_neutral_axis)
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"sensors.gauge_distance_from_neutral_axis = {h!r} is out of range; valid: (0, inf)")
    T = np.zeros((4, N_GAUGES))
    for k, (name, slot) in enumerate((("gauge_positions_link4", 2), ("gauge_positions_link5", 3))):
        x = np.asarray(getattr(sensors, name), dtype=float)
        A = np.column_stack([np.full(x.shape, 2.0), 6.0 * x])
        if x.shape != (3,) or np.linalg.matrix_rank(A) < 2:
            raise ValueError(
                f"sensors.{name} = {x.tolist()!r} cannot fit v = q1 x^2 + q2 x^3;"
                " valid: three positions, at least two distinct"
            )
        l = rig.bases[slot].length
        A_pinv = np.linalg.pinv(A) / h  # (2, 3): (q1, q2) from strains
        T[k, 3 * k:3 * k + 3] = np.array([l**2, l**3]) @ A_pinv
        T[2 + k, 3 * k:3 * k + 3] = np.array([2.0 * l, 3.0 * l**2]) @ A_pinv
    return T


@TemplateSystem.define("MuTipEstimator_", T_list=[float, AutoDiffXd])
def MuTipEstimator_(T):
    """Payload pose and mu-tip output of eqs. (8)-(9) from the sensors."""

    class Impl(LeafSystem_[T]):
        """rho, rho_dot, rho_mu and rho_mu_dot from encoders and gauges (no state).

        Inputs ``theta`` (6, rad), ``theta_dot`` (6, rad/s), ``strain`` (6)
        and ``strain_rate`` (6, 1/s), as :class:`SensorModel` or
        :class:`IdealSensors` output them. Outputs ``rho`` (3: payload
        [x, y, phi], m, m, rad), ``rho_dot`` (3), ``rho_mu`` (3) and
        ``rho_mu_dot`` (3), see the module docstring. ``rho`` and ``rho_mu``
        depend on ``theta`` and ``strain`` only; the rates on all four
        inputs. The poses and Jacobians are computed once per input change
        in a cache entry shared by the four outputs.

        Parameters
        ----------
        rig : Rig
            Geometry (body lengths, link lengths, joint positions).
        mu : float
            Weight of the payload pose in eq. (9), in [0, 1].
        C1 : float
            Load share of arm 1, in (0, 1); C2 = 1 - C1.
        sensors : Sensors, optional
            Gauge positions and h; default ``rig.params.sensors``.

        Raises
        ------
        ValueError
            If ``mu`` or ``C1`` is outside its range (the message names it).
        """

        def _construct(self, rig: Rig, *, mu: float, C1: float, sensors: Sensors | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            sensors = rig.params.sensors if sensors is None else sensors
            self._rig = rig
            #: The estimator's parameters (:class:`MuTipEstimatorParameters`), the ones its kernels read.
            self.parameters = MuTipEstimatorParameters(check_mu(mu), check_C1(C1), arm_geometry(rig),
                                                       tip_deflection_map(rig, sensors), sensors)

            self._theta_port = self.DeclareVectorInputPort("theta", 6)
            self._theta_dot_port = self.DeclareVectorInputPort("theta_dot", 6)
            self._strain_port = self.DeclareVectorInputPort("strain", N_GAUGES)
            self._strain_rate_port = self.DeclareVectorInputPort("strain_rate", N_GAUGES)

            # Two cache entries, each filled by one call of the estimator's kernels (control.mu_tip, eqs. 6, 8,
            # 9): compiled for floats, their generic form (the same source) for AutoDiffXd.
            dtype = float if T == float else object
            self._poses_kernel = _mu_tip_poses if T == float else generic(_mu_tip_poses)
            self._rates_kernel = _mu_tip_rates if T == float else generic(_mu_tip_rates)
            self._pose_cache = self.DeclareCacheEntry(
                "rho, rho_mu and the Jacobians",
                ValueProducer(allocate=lambda: scratch_value(out=6, jac=(3, 13), dtype=dtype), calc=self._CalcPoses),
                prerequisites_of_calc={self._theta_port.ticket(), self._strain_port.ticket()},
            )
            self._rate_cache = self.DeclareCacheEntry(
                "rho_dot, rho_mu_dot",
                ValueProducer(allocate=lambda: scratch_value(out=6, dtype=dtype), calc=self._CalcRates),
                prerequisites_of_calc={self._pose_cache.ticket(), self._theta_dot_port.ticket(),
                                       self._strain_rate_port.ticket()},
            )
            for name, cache, k in (("rho", self._pose_cache, 0), ("rho_dot", self._rate_cache, 0),
                                   ("rho_mu", self._pose_cache, 3), ("rho_mu_dot", self._rate_cache, 3)):
                self.DeclareVectorOutputPort(name, 3, self._slice_output(cache, k),
                                             prerequisites_of_calc={cache.ticket()})

        def _construct_copy(self, other, converter=None):
            p = other.parameters
            Impl._construct(self, other._rig, mu=p.mu, C1=p.C1, sensors=p.sensors, converter=converter)

        @property
        def mu(self) -> float:
            """mu of eq. (9)."""
            return self.parameters.mu

        @property
        def C1(self) -> float:
            """Load share C1 of arm 1 (C2 = 1 - C1)."""
            return self.parameters.C1

        @property
        def tip_map(self) -> np.ndarray:
            """T (4, 6): [v_4(l), v_5(l), v_4'(l), v_5'(l)] = T strain (a copy)."""
            return self.parameters.tip_map.copy()

        # -- cache entries --------------------------------------------------

        def _CalcPoses(self, context, value):
            """[rho, rho_mu] and the Jacobians by the estimator's kernel (eqs. 6, 9)."""
            v = value.get_mutable_value()
            # the unchecked kernels: every shape is fixed at construction (mu_tip_poses/rates check them)
            p = self.parameters
            self._poses_kernel(p.geometry, p.tip_map, p.mu, p.C1, self._read(self._theta_port, context),
                               self._read(self._strain_port, context), v.out, v.jac)

        def _CalcRates(self, context, value):
            """[rho_dot, rho_mu_dot] by the estimator's kernel (eq. 8)."""
            p = self.parameters
            self._rates_kernel(p.tip_map, p.mu, p.C1, self._pose_cache.Eval(context).jac,
                               self._read(self._theta_dot_port, context),
                               self._read(self._strain_rate_port, context), value.get_mutable_value().out)

        def _read(self, port, context):
            return vector_value(port, context) if self._poses_kernel is _mu_tip_poses else port.Eval(context)

        @staticmethod
        def _slice_output(cache, k):
            def calc(context, output):
                output.SetFromVector(cache.Eval(context).out[k:k + 3])
            return calc

    return Impl


MuTipEstimator = MuTipEstimator_[None]
