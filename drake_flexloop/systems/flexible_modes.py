"""FlexibleModes: the elastic motion equation (46) of the design model.

``Mhat_ee qddot_e + K_ee q_e = -[C1 J_e1  C2 J_e2]^T tau_hat`` (46), written
for any joint torques as the generalised force ``-J_ie^T J_itheta^-T tau_i``
on ``q_ie`` (equal to ``-C_i J_ie^T tau_hat`` when tau follows eq. 28), with
the Jacobians at the current rigid configuration and links undeformed.
``Mhat_ee`` is eq. (40), evaluated once at a reference pose (the paper's
argument that it is constant) or at the current rigid configuration.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, ContinuousStateIndex, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.dynamics_kernel import _flex_modes_joints, _flex_modes_kernel, _modal_rates, tip_maps
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.kinematics import arm_kinematics
from drake_flexloop.model.kinematics_kernel import tip_geometry
from drake_flexloop.model.modal import modal_analysis, structural_damping, structural_damping_matrix
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.port_values import vector_value
from drake_flexloop.systems.scratch import scratch_value

__all__ = ["FlexibleModes_", "FlexibleModes", "FlexibleModesParameters", "MASS_MATRIX_OPTIONS"]

MASS_MATRIX_OPTIONS = ("reference", "current")


class FlexibleModesParameters(NamedTuple):
    """The parameters of a :class:`FlexibleModes` (its ``parameters``), set once at construction; the ones its
    kernels (``dynamics_kernel._flex_modes_joints``, ``_modal_rates``) read.

    ``mass_matrix``: "reference" or "current" (where Mhat_ee of eq. 40 is evaluated); ``reference_pose``: the
    payload pose (m, m, rad) of the reference Mhat_ee; ``damping``: the
    :class:`~drake_flexloop.model.params.StructuralDamping`; ``Mh``: Mhat_ee (N_e x N_e, kg-like modal
    units) there; ``Mh_inv``: its inverse; ``Minv_K``: Mhat_ee^-1 K_ee (1/s^2); ``Minv_D``: Mhat_ee^-1 D_ee
    (1/s); ``geometry``: (tip-frame x (5, m), stator lengths (5, m), x_P (m), L_P (m), joint 1 and joint 6
    positions (2, m)), the arms' geometry of eq. (46)'s maps (``kinematics_kernel.tip_geometry``); ``tips``: the links' tip maps
    (``dynamics_kernel.tip_maps``); ``compiled``: True when the float kernels evaluate the block (floats with
    the reference Mhat_ee). The arrays are the block's own: not to be written.
    """

    mass_matrix: str
    reference_pose: np.ndarray
    damping: object
    Mh: np.ndarray
    Mh_inv: np.ndarray
    Minv_K: np.ndarray
    Minv_D: np.ndarray
    geometry: tuple
    tips: tuple
    compiled: bool


def _mhat_and_modal_damping(rig: Rig, rho, damping):
    """Mhat_ee of eq. (40) at rho and the structural damping matrix D_ee there (a StructuralDamping)."""
    ma = modal_analysis(rig, rho)
    return ma.M_ee_hat, structural_damping_matrix(rig, damping, rho, modes=ma)


@TemplateSystem.define("FlexibleModes_", T_list=[float, AutoDiffXd])
def FlexibleModes_(T):
    """Elastic coordinates of the design plant, eq. (46)."""

    class Impl(LeafSystem_[T]):
        """Elastic dynamics of eq. (46) driven by the joint torques.

        Continuous state ``[q_e, qdot_e]`` (4N each; link order B1, B2, B4, B5).
        Inputs ``tau`` (6, N m), ``theta_rigid`` (6, rad) and
        ``theta_dot_rigid`` (6, rad/s) from the rigid loop. Outputs ``q_e``,
        ``q_e_dot``, ``state``, ``energy`` (1: the modal kinetic and elastic
        energy of eq. 46 with the reference Mhat_ee, J), and the joint angles the encoders would read,
        ``theta = theta_rigid - col{J_1theta^-1 J_1e q_1e, J_2theta^-1 J_2e q_2e}``
        (so that, under the nodal property, the payload stays where the rigid
        loop puts it), with ``theta_dot`` the same map applied to the rates
        (the products of rates and Jacobian derivatives, O(thetadot q_e), are
        neglected).

        Parameters: ``rig`` (N >= 1), ``mass_matrix`` "reference" (Mhat_ee of
        eq. 40 at ``reference_pose``, default the rig's reference pose) or
        "current" (recomputed at the current rigid configuration, float only),
        and ``damping_ratio`` >= 0 (modal damping of the (K_ee, Mhat_ee) modes;
        default 0, as in the paper) or ``damping`` (a
        :class:`~drake_flexloop.model.params.StructuralDamping`, docs/model.md
        section 11; D_ee of :func:`~drake_flexloop.model.modal.structural_damping_matrix`
        at the pose where Mhat_ee is evaluated).
        """

        def _construct(self, rig, mass_matrix="reference", reference_pose=None, damping_ratio=0.0, converter=None,
                       damping=None):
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
            ref = rig.reference_pose if reference_pose is None else np.asarray(reference_pose, dtype=float)
            damping = structural_damping(damping, damping_ratio)
            n_e = rig.n_e
            self._n_e = n_e
            Mh, D = _mhat_and_modal_damping(rig, ref, damping)
            Mh_inv = np.linalg.inv(Mh)
            geometry = tip_geometry(rig)
            #: The block's parameters (:class:`FlexibleModesParameters`), the ones its kernels read.
            self.parameters = FlexibleModesParameters(mass_matrix, ref, damping, Mh, Mh_inv, Mh_inv @ rig.K_ee,
                                                      Mh_inv @ D, geometry, tip_maps(rig),
                                                      T == float and mass_matrix == "reference")
            self._tau_port = self.DeclareVectorInputPort("tau", 6)
            self._theta_port = self.DeclareVectorInputPort("theta_rigid", 6)
            self._theta_dot_port = self.DeclareVectorInputPort("theta_dot_rigid", 6)
            n_e = rig.n_e
            self.DeclareContinuousState(n_e, n_e, 0)
            xt = {self.xc_ticket()}
            self.DeclareVectorOutputPort("q_e", n_e, self.CalcQe, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e_dot", n_e, self.CalcQeDot, prerequisites_of_calc=xt)
            # the state port is Drake's own (no Python call per evaluation); the design plant reads q_e from it
            self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
            self.DeclareVectorOutputPort("energy", 1, self.CalcEnergy, prerequisites_of_calc=xt)
            if self.parameters.compiled:
                # Floats, reference Mhat_ee: the maps, the encoder readings and the state from
                # one compiled call per evaluation, into the buffers of one cache entry.
                self._joints_cache = self.DeclareCacheEntry(
                    "G of eq. (46), [theta, theta_dot] and [q_e, qdot_e]",
                    ValueProducer(allocate=lambda: scratch_value(G=(n_e, 6), joints=12, x=2 * n_e), calc=self._CalcJoints),
                    prerequisites_of_calc={self.xc_ticket(), self._theta_port.ticket(),
                                           self._theta_dot_port.ticket()},
                )
                at = {self._joints_cache.ticket()}
                self.DeclareVectorOutputPort("theta", 6, self._CalcThetaFast, prerequisites_of_calc=at)
                self.DeclareVectorOutputPort("theta_dot", 6, self._CalcThetaDotFast, prerequisites_of_calc=at)
                return
            # The Jacobian maps of eq. (46) at the input rigid configuration,
            # computed once per change of theta_rigid (a cache entry).
            self._maps_cache = self.DeclareCacheEntry(
                "maps G, H of eq. (46) at theta_rigid",
                ValueProducer(allocate=lambda: AbstractValue.Make(()), calc=self._CalcMaps),
                prerequisites_of_calc={self._theta_port.ticket()},
            )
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
            p = other.parameters
            Impl._construct(self, other._rig, p.mass_matrix, p.reference_pose, converter=converter, damping=p.damping)

        # --- the compiled float path
        def _CalcJoints(self, context, value):
            j = value.get_mutable_value()
            j.x[:] = context.get_continuous_state_vector().get_value()
            # the unchecked kernel: every shape is fixed at construction (flexible_modes_joints checks them)
            _flex_modes_joints(vector_value(self._theta_port, context), vector_value(self._theta_dot_port, context),
                               j.x, *self.parameters.geometry, *self.parameters.tips, j.G, j.joints)

        def _CalcThetaFast(self, context, output):
            output.SetFromVector(self._joints_cache.Eval(context).joints[:6])

        def _CalcThetaDotFast(self, context, output):
            output.SetFromVector(self._joints_cache.Eval(context).joints[6:])

        # --- helpers
        def _x(self, context):
            """[q_e, qdot_e]; for floats a read-only view of the context's state (no copy)."""
            v = context.get_continuous_state_vector()
            return v.get_value() if T == float else v.CopyToVector()

        def _CalcMaps(self, context, value):
            """(G, H) at theta_rigid: G tau = force on q_e, H q_e = joint correction."""
            theta = self._theta_port.Eval(context)
            # the one kernel of (46): compiled for floats, its generic form for AutoDiffXd
            if T == float:
                fn, theta = _flex_modes_kernel, np.ascontiguousarray(theta, dtype=float)
            else:
                fn = generic(_flex_modes_kernel)
            p = self.parameters
            value.set_value(fn(theta, *p.geometry, p.tips[0], p.tips[1]))

        # --- outputs
        def CalcQe(self, context, output: BasicVector_[T]):
            output.SetFromVector(self._x(context)[: self._n_e])

        def CalcQeDot(self, context, output: BasicVector_[T]):
            output.SetFromVector(self._x(context)[self._n_e:])

        def CalcEnergy(self, context, output: BasicVector_[T]):
            """Modal energy 1/2 qdot_e^T Mhat_ee qdot_e + 1/2 q_e^T K_ee q_e of eq. (46), J."""
            x = self._x(context)
            qe, qed = x[: self._n_e], x[self._n_e:]
            output.SetFromVector(np.array([0.5 * (qed @ self.parameters.Mh @ qed) + 0.5 * (qe @ self._rig.K_ee @ qe)]))

        def CalcTheta(self, context, output: BasicVector_[T]):
            theta = self._theta_port.Eval(context)
            qe = self._x(context)[: self._n_e]
            output.SetFromVector(theta - self._maps_cache.Eval(context)[1] @ qe)

        def CalcThetaDot(self, context, output: BasicVector_[T]):
            theta_dot = self._theta_dot_port.Eval(context)
            qed = self._x(context)[self._n_e:]
            output.SetFromVector(theta_dot - self._maps_cache.Eval(context)[1] @ qed)

        def DoCalcTimeDerivatives(self, context, derivatives):
            p = self.parameters
            if p.compiled:
                j = self._joints_cache.Eval(context)
                rates = np.empty(2 * self._n_e)
                _modal_rates(j.G, vector_value(self._tau_port, context), j.x, p.Mh_inv, p.Minv_K, p.Minv_D, rates)
                derivatives.get_mutable_vector().SetFromVector(rates)
                return
            x = self._x(context)
            n_e = self._n_e
            qe, qed = x[:n_e], x[n_e:]
            tau = self._tau_port.Eval(context)
            theta = self._theta_port.Eval(context)
            # generalised force on q_ie: -J_ie^T J_itheta^-T tau_i
            f = self._maps_cache.Eval(context)[0] @ tau
            if p.mass_matrix == "current":
                rho = arm_kinematics(self._rig, np.r_[theta, np.zeros(n_e)]).rho1
                Mh, D = _mhat_and_modal_damping(self._rig, rho, p.damping)
                qedd = np.linalg.solve(Mh, f - self._rig.K_ee @ qe - D @ qed)
            else:
                qedd = p.Mh_inv @ f - p.Minv_K @ qe - p.Minv_D @ qed
            derivatives.get_mutable_vector().SetFromVector(np.concatenate([qed, qedd]))

    return Impl


FlexibleModes = FlexibleModes_[None]
