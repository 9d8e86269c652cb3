"""FlexibleLoopPlant: the truth model, the full nonlinear flexible closed loop.

Eq. (2) of the cut chain under constraint (1) (in the form of eq. 14), as one
continuous-time system whose state is ``[theta, q_e, thetadot, qdot_e]``.
Accelerations by Lilly-Orin (10-12) with Baumgarte stabilisation (the
default), or by the null-space form (13-18). Float evaluations use the
compiled kernel of :mod:`drake_flexloop.model.dynamics_kernel`; AutoDiffXd (for
``Linearize``) uses the numpy reference of :mod:`drake_flexloop.model.dynamics`.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model.dynamics_kernel import FastDynamics, payload_poses
from drake_flexloop.model.kinematics import arm_kinematics, close_loop, closure_residual, rigid_inverse_kinematics
from drake_flexloop.model.modal import modal_damping_matrix, structural_damping, structural_damping_matrix
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.systems.rigid_loop_plant import DEFAULT_BAUMGARTE_RATE, own_context

__all__ = ["FlexibleLoopPlant_", "FlexibleLoopPlant", "FORWARD_DYNAMICS"]

FORWARD_DYNAMICS = ("lilly_orin", "null_space")


@TemplateSystem.define("FlexibleLoopPlant_", T_list=[float, AutoDiffXd])
def FlexibleLoopPlant_(T):
    """The full flexible closed loop, eq. (2) with (1)."""

    class Impl(LeafSystem_[T]):
        """Truth plant: full flexible closed-loop dynamics (eqs. 2, 10-12 or 13-18).

        Continuous state ``x = [q, qdot]`` with ``q = [theta_1..theta_6, q_e]``
        (n = 6 + 4N). Input ``tau`` (6, N m). Outputs ``theta`` (6, rad),
        ``theta_dot``, ``q_e`` (4N), ``q_e_dot``, ``rho`` (3: payload mass-centre
        pose F_1(theta_1, q_1e)), ``state`` (2n), ``closure_error`` (3: F_1 - F_2,
        m, m, rad) and ``energy`` (1: kinetic + elastic, J).

        Parameters: ``rig``; ``forward_dynamics`` "lilly_orin" or "null_space";
        ``baumgarte_rate`` (1/s, Lilly-Orin only); ``damping_ratio`` (modal
        damping of the elastic modes at the reference pose, default 0) or
        ``damping`` (a :class:`~drake_flexloop.model.params.StructuralDamping`:
        none, ratio, Rayleigh or per mode; docs/model.md section 11). Either
        gives the constant matrix D_ee of
        :func:`~drake_flexloop.model.modal.structural_damping_matrix` on qdot_e.
        """

        def _construct(self, rig, forward_dynamics="lilly_orin", baumgarte_rate=DEFAULT_BAUMGARTE_RATE,
                       damping_ratio=0.0, converter=None, damping=None):
            LeafSystem_[T].__init__(self, converter)
            if forward_dynamics not in FORWARD_DYNAMICS:
                raise ValueError(f"forward_dynamics must be one of {FORWARD_DYNAMICS}, got {forward_dynamics!r}")
            if baumgarte_rate < 0:
                raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
            self._rig = rig
            self._fd_name = forward_dynamics
            self._alpha = float(baumgarte_rate)
            self._damping = structural_damping(damping, damping_ratio)
            self._zeta = float(damping_ratio)
            self._D = structural_damping_matrix(rig, self._damping)
            self._fast = FastDynamics(rig, baumgarte_rate=baumgarte_rate, damping=self._D) if T == float else None
            n = rig.n
            self._n = n
            self._tau_port = self.DeclareVectorInputPort("tau", 6)
            self.DeclareContinuousState(n, n, 0)
            xt = {self.xc_ticket()}
            ne = rig.n_e
            self.DeclareVectorOutputPort("theta", 6, lambda c, o: o.SetFromVector(self._x(c)[:6]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("theta_dot", 6, lambda c, o: o.SetFromVector(self._x(c)[n:n + 6]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e", ne, lambda c, o: o.SetFromVector(self._x(c)[6:n]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e_dot", ne, lambda c, o: o.SetFromVector(self._x(c)[n + 6:]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("rho", 3, self.CalcRho, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("state", 2 * n, lambda c, o: o.SetFromVector(self._x(c)), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("closure_error", 3, self.CalcClosureError, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("energy", 1, self.CalcEnergy, prerequisites_of_calc=xt)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, other._fd_name, other._alpha, converter=converter, damping=other._damping)

        def _x(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def CalcRho(self, context, output: BasicVector_[T]):
            q = self._x(context)[: self._n]
            if T == float:
                output.SetFromVector(payload_poses(self._rig, q)[0])
            else:
                output.SetFromVector(arm_kinematics(self._rig, q).rho1)

        def CalcClosureError(self, context, output: BasicVector_[T]):
            q = self._x(context)[: self._n]
            if T == float:
                r1, r2 = payload_poses(self._rig, q)
                g = r1 - r2
                g[2] = wrap_angle(g[2])
                output.SetFromVector(g)
            else:
                output.SetFromVector(closure_residual(self._rig, q))

        def CalcEnergy(self, context, output: BasicVector_[T]):
            x = self._x(context)
            q, qd = x[: self._n], x[self._n:]
            output.SetFromVector(np.array([dyn.kinetic_energy(self._rig, q, qd) + dyn.potential_energy(self._rig, q)]))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self._x(context)
            n = self._n
            q, qd = x[:n], x[n:]
            tau = self._tau_port.Eval(context)
            if self._fd_name == "null_space":
                qdd = dyn.forward_dynamics_null_space(self._rig, q, qd, tau, damping=self._D).qddot
            elif self._fast is not None:
                qdd = self._fast.accel(q, qd, tau)[0]
            else:
                qdd = dyn.forward_dynamics_lilly_orin(
                    self._rig, q, qd, tau, baumgarte_rate=self._alpha, damping=self._D
                ).qddot
            derivatives.get_mutable_vector().SetFromVector(np.concatenate([qd, qdd]))

        # --- convenience
        def set_initial_pose(self, root_context, rho, q_e=None, q_e_dot=None):
            """Set the state at payload pose rho (m, m, rad): rigid IK, then close the loop for q_e.

            ``root_context`` is the context of the root diagram, or this
            plant's own context, as for :meth:`DesignPlant.set_initial_pose`.

            ``theta_1`` comes from the rigid IK of rho; with deformed links, arm 2's
            joints are re-solved so that F_1 = F_2 (and the rates so that
            J_c qdot = 0), see :func:`drake_flexloop.model.kinematics.close_loop`.
            """
            rig = self._rig
            q = np.zeros(rig.n)
            q[:6] = rigid_inverse_kinematics(rig, rho)
            qd = np.zeros(rig.n)
            if q_e is not None:
                q[6:] = q_e
            if q_e_dot is not None:
                qd[6:] = q_e_dot
            q, qd = close_loop(rig, q, qd)
            own_context(self, root_context).SetContinuousState(np.concatenate([q, qd]))

    return Impl


FlexibleLoopPlant = FlexibleLoopPlant_[None]
