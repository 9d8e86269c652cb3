"""TorqueActuators: the motors' torque loop, a saturation and a first-order lag (docs/model.md section 15).

The rig's motors are driven by servo amplifiers whose high-gain PI current
loop makes the motor torque follow the commanded torque with a bandwidth of
the order of 1 kHz. Its model here, per joint n::

    u_n = clip(tau_command_n, -limit_n, limit_n)          (saturation, optional)
    T dtau_n/dt = u_n - tau_n,   T = 1 / (2 pi f_bw)        (lag, optional)

so ``tau`` is the torque that reaches the joint: the step response of the
lag is ``1 - exp(-t/T)`` and its pole is ``-1/T = -2 pi f_bw``. The
saturation acts on the command (the amplifier's current limit), so the lag's
output stays within the limit too. With the lag off the output is the
clipped command (direct feedthrough, no state); with both off this system is
not added at all (:func:`drake_flexloop.systems.assembly.add_plant`).

The lag's state starts at zero torque. AutoDiffXd: a clipped entry is the
constant bound (zero gradient), an unclipped one passes its gradient.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.params import Actuators

__all__ = ["TorqueActuators_", "TorqueActuators", "torque_loop_time_constant", "actuators_active",
           "torque_actuators_from_params"]


def torque_loop_time_constant(bandwidth_hz: float) -> float:
    """T = 1 / (2 pi f) s of a first-order lag with bandwidth (-3 dB) ``bandwidth_hz`` Hz."""
    f = float(bandwidth_hz)
    if not (math.isfinite(f) and f > 0.0):
        raise ValueError(f"actuators.torque_loop_bandwidth = {bandwidth_hz!r} is out of range; valid: (0, inf) Hz")
    return 1.0 / (2.0 * math.pi * f)


def actuators_active(actuators: Actuators) -> bool:
    """True if the torque lag or the saturation is on."""
    return actuators.torque_loop_bandwidth is not None or actuators.torque_limit is not None


def _clip(values, limit, is_float):
    if limit is None:
        return values
    if is_float:
        return np.clip(values, -limit, limit)
    out = np.array(values, dtype=object)
    for i, v in enumerate(values):
        if v.value() > limit[i]:
            out[i] = AutoDiffXd(float(limit[i]))
        elif v.value() < -limit[i]:
            out[i] = AutoDiffXd(-float(limit[i]))
    return out


@TemplateSystem.define("TorqueActuators_", T_list=[float, AutoDiffXd])
def TorqueActuators_(T):
    """Torque saturation and first-order torque lag on each of the six joints."""

    class Impl(LeafSystem_[T]):
        """Input ``tau_command`` (6, N m), output ``tau`` (6, N m) reaching the joints.

        Parameters
        ----------
        time_constant : float or None
            T of the lag, s (> 0); None: no lag (no state, feedthrough).
        torque_limit : array_like (6,) or None
            N m per joint (> 0); None: no saturation.
        """

        def _construct(self, time_constant=None, torque_limit=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if time_constant is not None:
                tc = float(time_constant)
                if not (math.isfinite(tc) and tc > 0.0):
                    raise ValueError(f"time_constant = {time_constant!r} is out of range; valid: (0, inf) s")
                time_constant = tc
            if torque_limit is not None:
                lim = np.asarray(torque_limit, dtype=float).reshape(-1)
                if lim.shape != (6,) or not np.all(np.isfinite(lim) & (lim > 0.0)):
                    raise ValueError(f"torque_limit = {torque_limit!r} is out of range; valid: 6 numbers in (0, inf) N m")
                torque_limit = lim
            self._tc = time_constant
            self._limit = torque_limit
            self._float = T is float
            self._u = self.DeclareVectorInputPort("tau_command", 6)
            if self._tc is None:
                self.DeclareVectorOutputPort("tau", 6, self._calc_direct,
                                             prerequisites_of_calc={self._u.ticket()})
            else:
                self.DeclareContinuousState(6)
                self.DeclareVectorOutputPort("tau", 6, self._calc_state,
                                             prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._tc, other._limit, converter=converter)

        @property
        def time_constant(self):
            """T of the lag, s (None: no lag)."""
            return self._tc

        @property
        def torque_limit(self):
            """Saturation per joint, N m (None: none; a copy)."""
            return None if self._limit is None else self._limit.copy()

        def _command(self, context):
            return _clip(self._u.Eval(context), self._limit, self._float)

        def _calc_direct(self, context, output):
            output.SetFromVector(self._command(context))

        def _calc_state(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            derivatives.get_mutable_vector().SetFromVector((self._command(context) - x) / self._tc)

    return Impl


TorqueActuators = TorqueActuators_[None]


def torque_actuators_from_params(actuators: Actuators):
    """The :class:`TorqueActuators` of the model file's ``actuators`` block, or None when both are off."""
    if not actuators_active(actuators):
        return None
    tc = None if actuators.torque_loop_bandwidth is None else torque_loop_time_constant(actuators.torque_loop_bandwidth)
    return TorqueActuators(time_constant=tc, torque_limit=actuators.torque_limit)
