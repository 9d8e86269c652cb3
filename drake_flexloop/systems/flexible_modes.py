"""FlexibleModes: the elastic motion equation (46) of the design model.

``Mhat_ee qddot_e + K_ee q_e = -[C1 J_e1  C2 J_e2]^T tau_hat`` (46), written
for any joint torques as the generalised force ``-J_ie^T J_itheta^-T tau_i``
on ``q_ie`` (equal to ``-C_i J_ie^T tau_hat`` when tau follows eq. 28), with
the Jacobians at the current rigid configuration and links undeformed.
``Mhat_ee`` is eq. (40), evaluated once at a reference pose (the paper's
argument that it is constant) or at the current rigid configuration.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import inv as drake_inv
from pydrake.systems.framework import BasicVector_, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.dynamics_kernel import flexible_modes_maps
from drake_flexloop.model.kinematics import arm_kinematics
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig import Rig

__all__ = ["FlexibleModes_", "FlexibleModes", "MASS_MATRIX_OPTIONS"]

MASS_MATRIX_OPTIONS = ("reference", "current")


def _solve(A, b):
    if A.dtype == object or np.asarray(b).dtype == object:
        return drake_inv(A) @ b
    return np.linalg.solve(A, b)


def _mhat_and_modal_damping(rig: Rig, rho, zeta):
    ma = modal_analysis(rig, rho)
    Mh = ma.M_ee_hat
    # Modal damping 2 zeta omega in the modes of (K_ee, Mhat_ee): D = Mh Phi diag(2 zeta w) Phi^T Mh
    Phi = ma.z_modes[3:]
    D = Mh @ Phi @ np.diag(2.0 * zeta * ma.omega) @ Phi.T @ Mh
    return Mh, D


@TemplateSystem.define("FlexibleModes_", T_list=[float, AutoDiffXd])
def FlexibleModes_(T):
    """Elastic coordinates of the design plant, eq. (46)."""

    class Impl(LeafSystem_[T]):
        """Elastic dynamics of eq. (46) driven by the joint torques.

        Continuous state ``[q_e, qdot_e]`` (4N each; link order B1, B2, B4, B5).
        Inputs ``tau`` (6, N m), ``theta_rigid`` (6, rad) and
        ``theta_dot_rigid`` (6, rad/s) from the rigid loop. Outputs ``q_e``,
        ``q_e_dot``, ``state``, and the joint angles the encoders would read,
        ``theta = theta_rigid - col{J_1theta^-1 J_1e q_1e, J_2theta^-1 J_2e q_2e}``
        (so that, under the nodal property, the payload stays where the rigid
        loop puts it), with ``theta_dot`` the same map applied to the rates
        (the products of rates and Jacobian derivatives, O(thetadot q_e), are
        neglected).

        Parameters: ``rig`` (N >= 1), ``mass_matrix`` "reference" (Mhat_ee of
        eq. 40 at ``reference_pose``, default the rig's reference pose) or
        "current" (recomputed at the current rigid configuration, float only),
        and ``damping_ratio`` >= 0 (modal damping of the (K_ee, Mhat_ee) modes;
        default 0, as in the paper).
        """

        def _construct(self, rig, mass_matrix="reference", reference_pose=None, damping_ratio=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if mass_matrix not in MASS_MATRIX_OPTIONS:
                raise ValueError(f"mass_matrix must be one of {MASS_MATRIX_OPTIONS}, got {mass_matrix!r}")
            if damping_ratio < 0:
                raise ValueError(f"damping_ratio must be >= 0, got {damping_ratio}")
            if rig.N < 1:
                raise ValueError(f"FlexibleModes needs modes_per_link >= 1, got {rig.N}")
            if mass_matrix == "current" and T != float:
                raise ValueError("FlexibleModes with mass_matrix='current' supports float only; use 'reference' to linearise")
            self._rig = rig
            self._mass_matrix = mass_matrix
            self._ref = rig.reference_pose if reference_pose is None else np.asarray(reference_pose, dtype=float)
            self._zeta = float(damping_ratio)
            n_e = rig.n_e
            self._n_e = n_e
            Mh, D = _mhat_and_modal_damping(rig, self._ref, self._zeta)
            self._Mh_inv = np.linalg.inv(Mh)
            self._Minv_K = self._Mh_inv @ rig.K_ee
            self._Minv_D = self._Mh_inv @ D
            self._memo = None  # (theta bytes, (G, H)): a pure-function cache of the last configuration
            self._tau_port = self.DeclareVectorInputPort("tau", 6)
            self._theta_port = self.DeclareVectorInputPort("theta_rigid", 6)
            self._theta_dot_port = self.DeclareVectorInputPort("theta_dot_rigid", 6)
            self.DeclareContinuousState(n_e, n_e, 0)
            xt = {self.xc_ticket()}
            self.DeclareVectorOutputPort("q_e", n_e, self.CalcQe, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e_dot", n_e, self.CalcQeDot, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("state", 2 * n_e, self.CalcState, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort(
                "theta", 6, self.CalcTheta, prerequisites_of_calc={self.xc_ticket(), self._theta_port.ticket()}
            )
            self.DeclareVectorOutputPort(
                "theta_dot",
                6,
                self.CalcThetaDot,
                prerequisites_of_calc={self.xc_ticket(), self._theta_port.ticket(), self._theta_dot_port.ticket()},
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self, other._rig, other._mass_matrix, other._ref, other._zeta, converter=converter
            )

        # --- helpers
        def _x(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def _maps(self, theta):
            """(G, H) at theta: G tau = force on q_e, H q_e = joint correction (float, memoised)."""
            key = theta.tobytes()
            if self._memo is not None and self._memo[0] == key:
                return self._memo[1]
            maps = flexible_modes_maps(self._rig, theta)
            self._memo = (key, maps)
            return maps

        def _jacobians(self, theta):
            rig = self._rig
            q = np.zeros(rig.n, dtype=theta.dtype)
            q[:6] = theta
            ak = arm_kinematics(rig, q)
            J1 = ak.J1[:, rig.keep]
            J2 = ak.J2[:, rig.keep]
            sl = rig.slices()
            return J1[:, sl["theta1"]], J1[:, sl["q1e"]], J2[:, sl["theta2"]], J2[:, sl["q2e"]]

        def _joint_correction(self, theta, qe):
            if T == float:
                return self._maps(theta)[1] @ qe
            J1t, J1e, J2t, J2e = self._jacobians(theta)
            N2 = 2 * self._rig.N
            return np.concatenate([_solve(J1t, J1e @ qe[:N2]), _solve(J2t, J2e @ qe[N2:])])

        # --- outputs
        def CalcQe(self, context, output: BasicVector_[T]):
            output.SetFromVector(self._x(context)[: self._n_e])

        def CalcQeDot(self, context, output: BasicVector_[T]):
            output.SetFromVector(self._x(context)[self._n_e:])

        def CalcState(self, context, output: BasicVector_[T]):
            output.SetFromVector(self._x(context))

        def CalcTheta(self, context, output: BasicVector_[T]):
            theta = self._theta_port.Eval(context)
            qe = self._x(context)[: self._n_e]
            output.SetFromVector(theta - self._joint_correction(theta, qe))

        def CalcThetaDot(self, context, output: BasicVector_[T]):
            theta = self._theta_port.Eval(context)
            theta_dot = self._theta_dot_port.Eval(context)
            qed = self._x(context)[self._n_e:]
            output.SetFromVector(theta_dot - self._joint_correction(theta, qed))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self._x(context)
            n_e, N2 = self._n_e, 2 * self._rig.N
            qe, qed = x[:n_e], x[n_e:]
            tau = self._tau_port.Eval(context)
            theta = self._theta_port.Eval(context)
            # generalised force on q_ie: -J_ie^T J_itheta^-T tau_i
            if T == float:
                f = self._maps(theta)[0] @ tau
            else:
                J1t, J1e, J2t, J2e = self._jacobians(theta)
                f = -np.concatenate([J1e.T @ _solve(J1t.T, tau[:3]), J2e.T @ _solve(J2t.T, tau[3:])])
            if self._mass_matrix == "current":
                rho = arm_kinematics(self._rig, np.r_[theta, np.zeros(n_e)]).rho1
                Mh, D = _mhat_and_modal_damping(self._rig, rho, self._zeta)
                qedd = np.linalg.solve(Mh, f - self._rig.K_ee @ qe - D @ qed)
            else:
                qedd = self._Mh_inv @ f - self._Minv_K @ qe - self._Minv_D @ qed
            derivatives.get_mutable_vector().SetFromVector(np.concatenate([qed, qedd]))

    return Impl


FlexibleModes = FlexibleModes_[None]
