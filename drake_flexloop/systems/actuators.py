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

The equations are the kernels of :mod:`drake_flexloop.model.actuation`
(:func:`~drake_flexloop.model.actuation.torque_saturation`,
:func:`~drake_flexloop.model.actuation.torque_lag_rate`), compiled for floats
and their generic form for AutoDiffXd; the block's parameters are its record
:attr:`TorqueActuators.parameters` (:class:`TorqueActuatorsParameters`),
which the compiled closed loop reads too.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.actuation import torque_lag_rate, torque_saturation
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.params import Actuators

__all__ = ["TorqueActuators_", "TorqueActuators", "TorqueActuatorsParameters", "torque_loop_time_constant",
           "actuators_active", "torque_actuators_from_params"]


class TorqueActuatorsParameters(NamedTuple):
    """The parameters of a :class:`TorqueActuators` (its ``parameters``), checked once at construction.

    ``time_constant``: T of the lag, s (> 0), or None (no lag: no state, feedthrough).
    ``limit``: the saturation per joint (6,), N m (> 0); ``inf`` entries where there is none (all of them
    when ``saturated`` is False), the form the kernel ``torque_saturation`` takes.
    ``saturated``: whether a limit was given. The array is the block's own: not to be written.
    """

    time_constant: float | None
    limit: np.ndarray
    saturated: bool


def torque_loop_time_constant(bandwidth_hz: float) -> float:
    """T = 1 / (2 pi f) s of a first-order lag with bandwidth (-3 dB) ``bandwidth_hz`` Hz."""
    f = float(bandwidth_hz)
    if not (math.isfinite(f) and f > 0.0):
        raise ValueError(f"actuators.torque_loop_bandwidth = {bandwidth_hz!r} is out of range; valid: (0, inf) Hz")
    return 1.0 / (2.0 * math.pi * f)


def actuators_active(actuators: Actuators) -> bool:
    """True if the torque lag or the saturation is on."""
    return actuators.torque_loop_bandwidth is not None or actuators.torque_limit is not None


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
                lim = np.array(torque_limit, dtype=float).reshape(-1)
                if lim.shape != (6,) or not np.all(np.isfinite(lim) & (lim > 0.0)):
                    raise ValueError(f"torque_limit = {torque_limit!r} is out of range; valid: 6 numbers in (0, inf) N m")
                torque_limit = lim
            limit = np.full(6, np.inf) if torque_limit is None else torque_limit
            #: The block's parameters (:class:`TorqueActuatorsParameters`), the ones its kernels read.
            self.parameters = TorqueActuatorsParameters(time_constant, limit, torque_limit is not None)
            self._saturate = torque_saturation if T is float else generic(torque_saturation)
            self._lag_rate = torque_lag_rate if T is float else generic(torque_lag_rate)
            self._u = self.DeclareVectorInputPort("tau_command", 6)
            if time_constant is None:
                self.DeclareVectorOutputPort("tau", 6, self._calc_direct,
                                             prerequisites_of_calc={self._u.ticket()})
            else:
                self.DeclareContinuousState(6)
                self.DeclareVectorOutputPort("tau", 6, self._calc_state,
                                             prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            p = other.parameters
            Impl._construct(self, p.time_constant, p.limit if p.saturated else None, converter=converter)

        @property
        def time_constant(self):
            """T of the lag, s (None: no lag)."""
            return self.parameters.time_constant

        @property
        def torque_limit(self):
            """Saturation per joint, N m (None: none; a copy)."""
            p = self.parameters
            return p.limit.copy() if p.saturated else None

        def _command(self, context):
            """The saturated command u (6, N m): ``torque_saturation`` of the input."""
            u = self._u.Eval(context)
            if not self.parameters.saturated:
                return u
            out = np.empty(6) if T is float else np.empty(6, dtype=object)
            self._saturate(u, self.parameters.limit, out)
            return out

        def _calc_direct(self, context, output):
            output.SetFromVector(self._command(context))

        def _calc_state(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            out = np.empty(6) if T is float else np.empty(6, dtype=object)
            self._lag_rate(self._command(context), x, self.parameters.time_constant, out)
            derivatives.get_mutable_vector().SetFromVector(out)

    return Impl


TorqueActuators = TorqueActuators_[None]


def torque_actuators_from_params(actuators: Actuators):
    """The :class:`TorqueActuators` of the model file's ``actuators`` block, or None when both are off."""
    if not actuators_active(actuators):
        return None
    tc = None if actuators.torque_loop_bandwidth is None else torque_loop_time_constant(actuators.torque_loop_bandwidth)
    return TorqueActuators(time_constant=tc, torque_limit=actuators.torque_limit)
