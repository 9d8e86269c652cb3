"""JointFriction: viscous and smoothed Coulomb friction at the six joints (docs/model.md section 16).

Per joint n, the friction torque added to the joint torque is::

    tau_f,n = -b_n thetadot_n - F_c,n tanh(thetadot_n / v_s)

with ``b`` the viscous coefficient (N m s/rad), ``F_c`` the Coulomb level
(N m) and ``v_s`` the smoothing velocity scale (rad/s): above a few v_s the
Coulomb part is the constant -F_c sign(thetadot); below, it is smooth (slope
F_c / v_s at rest), so the system is differentiable and linearises. The
input is the plant's ``theta_dot`` (relative joint rates, the motors' shaft
rates), which has no feedthrough from ``tau``: adding ``tau_f`` to the
plant's torque input with an Adder makes no algebraic loop. The power it
takes out of the plant, ``tau_f^T thetadot``, is never positive.

The equation is the kernel
:func:`~drake_flexloop.model.actuation.friction_torque_into` (compiled for
floats, its generic form for AutoDiffXd, ``np.tanh`` being AutoDiffXd's own);
the block's parameters are its record :attr:`JointFriction.parameters`
(:class:`JointFrictionParameters`), which the compiled closed loop reads too.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.actuation import friction_torque_into
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.params import Actuators

__all__ = ["JointFriction_", "JointFriction", "JointFrictionParameters", "friction_active",
           "joint_friction_from_params", "friction_torque"]


class JointFrictionParameters(NamedTuple):
    """The parameters of a :class:`JointFriction` (its ``parameters``), checked once at construction.

    ``viscous``: b per joint (6,), N m s/rad, >= 0; ``coulomb``: F_c per joint (6,), N m, >= 0;
    ``velocity_scale``: v_s, rad/s, > 0. The arrays are the block's own: not to be written.
    """

    viscous: np.ndarray
    coulomb: np.ndarray
    velocity_scale: float


def friction_torque(theta_dot, viscous, coulomb, velocity_scale):
    """tau_f = -b thetadot - F_c tanh(thetadot / v_s) (N m, per joint; docs/model.md section 16), float or
    AutoDiffXd entries: the kernel ``friction_torque_into`` (its generic form for other than floats)."""
    theta_dot = np.asarray(theta_dot)
    if theta_dot.dtype == object:
        out = np.empty(theta_dot.shape[0], dtype=object)
        generic(friction_torque_into)(theta_dot, viscous, coulomb, float(velocity_scale), out)
    else:
        out = np.empty(theta_dot.shape[0])
        friction_torque_into(np.ascontiguousarray(theta_dot, dtype=float), np.ascontiguousarray(viscous, dtype=float),
                             np.ascontiguousarray(coulomb, dtype=float), float(velocity_scale), out)
    return out


def friction_active(actuators: Actuators) -> bool:
    """True if any joint has viscous or Coulomb friction."""
    return any(actuators.viscous_friction) or any(actuators.coulomb_friction)


@TemplateSystem.define("JointFriction_", T_list=[float, AutoDiffXd])
def JointFriction_(T):
    """Friction torque from the joint rates (module docstring); no state."""

    class Impl(LeafSystem_[T]):
        """Input ``theta_dot`` (6, rad/s), output ``tau`` (6, N m), the friction torque.

        Parameters
        ----------
        viscous : array_like (6,)
            b, N m s/rad, >= 0.
        coulomb : array_like (6,)
            F_c, N m, >= 0.
        velocity_scale : float
            v_s, rad/s, > 0.
        """

        def _construct(self, viscous, coulomb, velocity_scale, converter=None):
            LeafSystem_[T].__init__(self, converter)
            b = np.asarray(viscous, dtype=float).reshape(-1)
            fc = np.asarray(coulomb, dtype=float).reshape(-1)
            for name, v in (("viscous", b), ("coulomb", fc)):
                if v.shape != (6,) or not np.all(np.isfinite(v) & (v >= 0.0)):
                    raise ValueError(f"{name} = {v.tolist()!r} is out of range; valid: 6 numbers in [0, inf)")
            vs = float(velocity_scale)
            if not (math.isfinite(vs) and vs > 0.0):
                raise ValueError(f"velocity_scale = {velocity_scale!r} is out of range; valid: (0, inf) rad/s")
            b, fc = b.copy(), fc.copy()
            #: The block's parameters (:class:`JointFrictionParameters`), the ones its kernel reads.
            self.parameters = JointFrictionParameters(b, fc, vs)
            self._friction = friction_torque_into if T is float else generic(friction_torque_into)
            self._thd = self.DeclareVectorInputPort("theta_dot", 6)
            self.DeclareVectorOutputPort("tau", 6, self._calc, prerequisites_of_calc={self._thd.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other.parameters, converter=converter)

        def _calc(self, context, output):
            p = self.parameters
            out = np.empty(6) if T is float else np.empty(6, dtype=object)
            self._friction(self._thd.Eval(context), p.viscous, p.coulomb, p.velocity_scale, out)
            output.SetFromVector(out)

    return Impl


JointFriction = JointFriction_[None]


def joint_friction_from_params(actuators: Actuators):
    """The :class:`JointFriction` of the model file's ``actuators`` block, or None with no friction."""
    if not friction_active(actuators):
        return None
    return JointFriction(actuators.viscous_friction, actuators.coulomb_friction, actuators.coulomb_velocity_scale)
