"""RigidLoopPlant: the rigid closed loop as a continuous MultibodyPlant plus loop closure.

The rigid part of eq. (2) under constraint (1). A continuous-time
``MultibodyPlant`` holds the tree cut at joint 6: B1, B2 (arm 1), the payload
B3, B4, B5 (arm 2) and a stub body B6 on the far side of joint 6, joined by
six revolute joints about z. Each of B1, B2, B4, B5 is lumped rigid (rotor +
uniform link + stator); the payload is its own body. The motor rotor
inertias of Table 2 are the actuators' reflected inertias
(``set_default_rotor_inertia`` with gear ratio 1), so they act on the
*relative* joint rates, as docs/model.md section 3 says.

A continuous MultibodyPlant refuses constraints, so :class:`LoopClosure`, a
scalar-convertible Python system, computes the closure force
``J_c^T lambda`` by Lilly-Orin (eqs. 10-12) with Baumgarte stabilisation and
feeds it to the plant's ``applied_generalized_force`` port. The constraint is
eq. (1) itself: B6's frame at joint 6 must stay at the ground pose
(position of joint 6, orientation beta_6 = 0). B6 is welded to the ground by
that constraint, so its (small) inertia never moves and does not change the
closed-loop motion; it only keeps the cut tree's mass matrix regular.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    RevoluteJoint,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_, ValueProducer
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model.dynamics import lilly_orin_multiplier
from drake_flexloop.model.dynamics_kernel import _closure_force_kernel
from drake_flexloop.model.rigid_tree_kernel import _rigid_tree_terms
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.task_space import lumped_rigid_bodies
from drake_flexloop.model.scalar_math import atan2, inv, wrap_angle
from drake_flexloop.systems.port_values import vector_value
from drake_flexloop.systems.scratch import scratch_value

__all__ = [
    "lumped_body_inertias",
    "build_rigid_multibody_plant",
    "LoopClosure_",
    "LoopClosure",
    "LoopClosureParameters",
    "RigidLoopPlant",
    "DEFAULT_BAUMGARTE_RATE",
    "own_context",
]

#: Baumgarte rate alpha (1/s): closure error obeys gddot + 2 alpha gdot + alpha^2 g = 0.
DEFAULT_BAUMGARTE_RATE = 50.0

#: Mass (kg) and centroidal inertia (kg m^2) of the stub body B6 beyond joint 6.
_B6_MASS = 0.1
_B6_INERTIA = 1e-4


def lumped_body_inertias(rig: Rig):
    """Rigid mass properties of B1..B5 lumped from rotor + link + stator (the payload as given).

    A list of five ``(mass, first_moment, second_moment)`` tuples in kg, kg m
    and kg m^2, moments about each body's inboard joint along its axis (the
    convention of Tables 1-2): :func:`drake_flexloop.model.task_space.lumped_rigid_bodies`,
    the one source of the lumped bodies, as the MultibodyPlant's bodies take them.
    """
    m, c, J = lumped_rigid_bodies(rig)
    return [(float(m[k]), float(c[k]), float(J[k])) for k in range(5)]


def build_rigid_multibody_plant(rig: Rig) -> MultibodyPlant:
    """A finalized continuous MultibodyPlant of the rigid rig cut at joint 6.

    Bodies ``B1 B2 B3 B4 B5 B6``, joints ``joint1`` ... ``joint6`` (revolute,
    axis +z) and actuators ``motor1`` ... ``motor6`` in joint order, so the
    plant's positions are theta_1..theta_6. No gravity (the rig lies on a
    table). Body frames have their origin at the inboard joint with x along
    the body axis.
    """
    plant = MultibodyPlant(time_step=0.0)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    mi = plant.AddModelInstance("rig")
    bodies = []
    for k, (m, c, J) in enumerate(lumped_body_inertias(rig)):
        x_cm = c / m
        J_cm = J - m * x_cm**2
        # planar body: only Izz matters; Ixx = Iyy = Izz keeps the 3D inertia valid
        I = RotationalInertia(J_cm, J_cm, J_cm)
        bodies.append(plant.AddRigidBody(f"B{k + 1}", mi, SpatialInertia.MakeFromCentralInertia(m, [x_cm, 0.0, 0.0], I)))
    b6 = plant.AddRigidBody(
        "B6", mi, SpatialInertia.MakeFromCentralInertia(_B6_MASS, [0.0, 0.0, 0.0], RotationalInertia(*(3 * [_B6_INERTIA])))
    )
    bodies.append(b6)
    j1 = rig.joint1_position
    parent = plant.AddFrame(FixedOffsetFrame("joint1_on_ground", plant.world_frame(), RigidTransform([j1[0], j1[1], 0.0])))
    for k in range(6):
        if k > 0:
            parent = plant.AddFrame(
                FixedOffsetFrame(
                    f"joint{k + 1}_on_B{k}", bodies[k - 1].body_frame(), RigidTransform([rig.body_length[k - 1], 0.0, 0.0])
                )
            )
        joint = plant.AddJoint(RevoluteJoint(f"joint{k + 1}", parent, bodies[k].body_frame(), [0.0, 0.0, 1.0]))
        act = plant.AddJointActuator(f"motor{k + 1}", joint)
        act.set_default_gear_ratio(1.0)
        act.set_default_rotor_inertia(float(rig.motor_inertia[k]))
    plant.Finalize()
    return plant


class LoopClosureParameters(NamedTuple):
    """The parameters of a :class:`LoopClosure` (its ``parameters``), set once at construction; the ones its
    kernels (``rigid_tree_kernel._rigid_tree_terms``, ``dynamics_kernel._closure_force_kernel``) read.

    ``geometry``: the cut rigid tree's arrays of :func:`rigid_tree_geometry` (joint 1 position, body lengths
    in m, masses in kg, mass centres in m, central inertias in kg m^2, rotor inertias in kg m^2, joint 6
    position in m, x_P in m), read from the MultibodyPlant; ``baumgarte_rate``: alpha of the closure's
    Baumgarte stabilisation, 1/s. The arrays are the block's own: not to be written.
    """

    geometry: tuple
    baumgarte_rate: float


@TemplateSystem.define("LoopClosure_", T_list=[float, AutoDiffXd])
def LoopClosure_(T):
    """Loop-closure force J_c^T lambda for the cut rigid tree (Lilly-Orin, eqs. 10-12)."""

    class Impl(LeafSystem_[T]):
        """Loop-closure generalized force of the rigid rig, by Lilly-Orin with Baumgarte.

        Inputs ``state`` (12: theta, thetadot of the cut tree) and ``tau`` (6,
        N m). Outputs ``generalized_force`` (6, N m) = J_c^T lambda with
        ``lambda = -(J_c M^-1 J_c^T)^-1 (J_c M^-1 (tau - C v) + Jdot_c v
        + 2 alpha gdot + alpha^2 g)``, where ``g`` is the pose of B6 at joint 6
        relative to the ground ([x, y, angle], eq. 1), ``closure_error`` (3:
        g in m, m, rad), ``rho`` (3: payload mass-centre pose [x, y, phi]) and
        ``kinetic_energy`` (1: 1/2 v^T M v of the rigid tree, J).
        Holds its own MultibodyPlant_[T]; the plant's context at the input
        state is a cache entry of this system's context.
        """

        def _construct(self, plant, rig, baumgarte_rate=DEFAULT_BAUMGARTE_RATE, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if baumgarte_rate < 0:
                raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
            self._plant_float = plant
            self._rig = rig
            #: The block's parameters (:class:`LoopClosureParameters`), the ones its kernels read.
            self.parameters = LoopClosureParameters(tuple(rigid_tree_geometry(plant, rig)), float(baumgarte_rate))
            self._plant = plant if T == float else plant.ToScalarType[T]()
            self._B6 = self._plant.GetBodyByName("B6").body_frame()
            self._B3 = self._plant.GetBodyByName("B3").body_frame()
            self._world = self._plant.world_frame()
            self._j6 = np.array(rig.joint6_position, dtype=float)
            self._x_P = float(rig.payload_com)
            self._state_port = self.DeclareVectorInputPort("state", 12)
            self._tau_port = self.DeclareVectorInputPort("tau", 6)
            self._float = T == float
            if self._float:
                # Floats: the tree's terms from the compiled planar chain
                # (model.rigid_tree_kernel, checked against this plant), one
                # kernel call per state into buffers held by the cache entry.
                self._terms_cache = self.DeclareCacheEntry(
                    "closure terms (M, C v, J, Jdot v, g, rho) at the input state",
                    ValueProducer(allocate=lambda: scratch_value(M=(6, 6), v=15, J=(3, 6), x=12), calc=self._CalcTreeTerms),
                    prerequisites_of_calc={self._state_port.ticket()},
                )
                at_state = {self._terms_cache.ticket()}
            else:
                # Scratch data lives in the context: a MultibodyPlant context set to
                # the input state, and the closure terms computed from it.
                self._plant_context_cache = self.DeclareCacheEntry(
                    "plant context at the input state",
                    ValueProducer(allocate=self._AllocatePlantContext, calc=self._CalcPlantContext),
                    prerequisites_of_calc={self._state_port.ticket()},
                )
                self._terms_cache = self.DeclareCacheEntry(
                    "closure terms (M, C v, J, Jdot v, g, v)",
                    ValueProducer(allocate=lambda: AbstractValue.Make(()), calc=self._CalcTerms),
                    prerequisites_of_calc={self._plant_context_cache.ticket()},
                )
                at_state = {self._plant_context_cache.ticket()}
            self.DeclareVectorOutputPort(
                "generalized_force", 6, self.CalcGeneralizedForce,
                prerequisites_of_calc={self._terms_cache.ticket(), self._tau_port.ticket()},
            )
            self.DeclareVectorOutputPort("closure_error", 3, self.CalcClosureError, prerequisites_of_calc=at_state)
            self.DeclareVectorOutputPort("rho", 3, self.CalcRho, prerequisites_of_calc=at_state)
            self.DeclareVectorOutputPort(
                "kinetic_energy", 1, self.CalcKineticEnergy, prerequisites_of_calc={self._terms_cache.ticket()}
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._plant_float, other._rig, other.parameters.baumgarte_rate, converter=converter)

        def _AllocatePlantContext(self):
            return AbstractValue.Make(_PlantScratch(self._plant.CreateDefaultContext()))

        def _CalcPlantContext(self, context, value):
            pc = value.get_mutable_value().context
            self._plant.SetPositionsAndVelocities(pc, self._state_port.Eval(context))

        def _plant_context(self, context):
            return self._plant_context_cache.Eval(context).context

        def _closure_pose(self, pc):
            X = self._plant.CalcRelativeTransform(pc, self._world, self._B6)
            p = X.translation()
            Rm = X.rotation().matrix()
            return np.array([p[0] - self._j6[0], p[1] - self._j6[1], atan2(Rm[1, 0], Rm[0, 0])])

        def _CalcTerms(self, context, value):
            pc = self._plant_context(context)
            plant = self._plant
            M = plant.CalcMassMatrix(pc)
            Cv = plant.CalcBiasTerm(pc)
            Js = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, self._B6, [0.0, 0.0, 0.0], self._world, self._world)
            J = Js[[2, 3, 4]]  # rows: omega_z, v_x, v_y
            A = plant.CalcBiasSpatialAcceleration(pc, JacobianWrtVariable.kV, self._B6, [0.0, 0.0, 0.0], self._world, self._world)
            a_rot = A.rotational()
            a_tr = A.translational()
            Jdv = np.array([a_rot[2], a_tr[0], a_tr[1]])
            g = self._closure_pose(pc)
            g = np.array([g[2], g[0], g[1]])  # same row order as J
            v = plant.GetVelocities(pc)
            value.set_value((M, Cv, J, Jdv, g, v))

        def _CalcTreeTerms(self, context, value):
            terms = value.get_mutable_value()
            terms.x[:] = vector_value(self._state_port, context)
            # the unchecked kernels: every shape is fixed at construction (rigid_tree_terms, closure_force check them)
            terms.J = _rigid_tree_terms(terms.x, *self.parameters.geometry, terms.M, terms.v)

        def CalcKineticEnergy(self, context, output: BasicVector_[T]):
            """1/2 v^T M v of the cut rigid tree (motor inertias included), J."""
            if self._float:
                t = self._terms_cache.Eval(context)
                v = t.x[6:]
                output.SetAtIndex(0, 0.5 * (v @ t.M @ v))
                return
            M, _, _, _, _, v = self._terms_cache.Eval(context)
            output.SetFromVector(np.array([0.5 * (v @ M @ v)]))

        def CalcClosureError(self, context, output: BasicVector_[T]):
            if self._float:
                g = self._terms_cache.Eval(context).v
                output.SetFromVector(g[[10, 11, 9]])  # [x, y, angle]
                return
            output.SetFromVector(self._closure_pose(self._plant_context(context)))

        def CalcRho(self, context, output: BasicVector_[T]):
            if self._float:
                output.SetFromVector(self._terms_cache.Eval(context).v[12:15])
                return
            X = self._plant.CalcRelativeTransform(self._plant_context(context), self._world, self._B3)
            Rm = X.rotation().matrix()
            p = X.translation() + Rm[:, 0] * self._x_P
            ang = atan2(Rm[1, 0], Rm[0, 0])
            output.SetFromVector(np.array([p[0], p[1], wrap_angle(ang - np.pi)]))

        def CalcGeneralizedForce(self, context, output: BasicVector_[T]):
            if self._float:
                t = self._terms_cache.Eval(context)
                output.SetFromVector(_closure_force_kernel(t.M, t.v[0:6], t.J, t.v[6:9], t.v[9:12], t.x[6:12],
                                                           vector_value(self._tau_port, context),
                                                           self.parameters.baumgarte_rate))
                return
            tau = self._tau_port.Eval(context)
            M, Cv, J, Jdv, g, v = self._terms_cache.Eval(context)
            # AutoDiffXd: the numpy reference of eqs. (10)-(12)
            Minv = inv(M)
            lam = lilly_orin_multiplier(J, Minv @ (tau - Cv), Minv @ J.T, Jdv, g, J @ v,
                                        baumgarte_rate=self.parameters.baumgarte_rate)
            output.SetFromVector(J.T @ lam)

    return Impl


def rigid_tree_geometry(plant: MultibodyPlant, rig: Rig):
    """The arrays :func:`~drake_flexloop.model.rigid_tree_kernel.rigid_tree_terms` needs, read from ``plant``.

    Masses, mass-centre offsets and central inertias of B1..B6 and the rotor
    inertias come from the MultibodyPlant itself, so the compiled terms
    describe the very tree the plant integrates.
    """
    ctx = plant.CreateDefaultContext()
    mass, com, inertia, rotor = (np.zeros(6) for _ in range(4))
    for k in range(6):
        body = plant.GetBodyByName(f"B{k + 1}")
        M = body.CalcSpatialInertiaInBodyFrame(ctx)
        mass[k] = M.get_mass()
        com[k] = M.get_com()[0]
        inertia[k] = M.CalcRotationalInertia().ShiftToCenterOfMass(mass[k], M.get_com()).get_moments()[2]
        rotor[k] = plant.get_joint_actuator(plant.GetJointActuatorByName(f"motor{k + 1}").index()).default_rotor_inertia()
    return (np.asarray(rig.joint1_position, dtype=float), np.asarray(rig.body_length[:5], dtype=float), mass, com,
            inertia, rotor, np.asarray(rig.joint6_position, dtype=float), float(rig.payload_com))


class _PlantScratch:
    """A MultibodyPlant context held in a cache entry of :class:`LoopClosure` (copied by cloning)."""

    def __init__(self, context):
        self.context = context

    def __deepcopy__(self, memo):
        return _PlantScratch(self.context.Clone())


LoopClosure = LoopClosure_[None]


def own_context(system, context):
    """``system``'s own mutable context: ``context`` itself if it is one, else found from the root ``context``.

    The plants' ``set_initial_pose`` and ``set_configuration`` accept either,
    so a caller never branches on the plant type.
    """
    try:
        system.ValidateContext(context)
        return context
    except RuntimeError:
        return system.GetMyMutableContextFromRoot(context)


class RigidLoopPlant(Diagram):
    """The rigid closed loop: continuous MultibodyPlant (tree cut at joint 6) + LoopClosure.

    Input port ``tau`` (6, N m, joint torques of motors 1..6). Output ports
    ``theta_rigid`` (6, rad), ``theta_dot_rigid`` (6, rad/s), ``rho`` (3,
    payload [x, y, phi]), ``state`` (12), ``closure_error`` (3; m, m, rad:
    pose of B6 at joint 6 minus the ground's) and ``kinetic_energy`` (1, J).

    Attributes ``plant`` (the MultibodyPlant) and ``loop_closure``.
    """

    def __init__(self, rig: Rig, *, baumgarte_rate: float = DEFAULT_BAUMGARTE_RATE):
        Diagram.__init__(self)
        builder = DiagramBuilder()
        plant = builder.AddSystem(build_rigid_multibody_plant(rig))
        plant.set_name("rigid_multibody_plant")
        closure = builder.AddSystem(LoopClosure(plant, rig, baumgarte_rate))
        closure.set_name("loop_closure")
        builder.Connect(plant.get_state_output_port(), closure.GetInputPort("state"))
        builder.Connect(closure.GetOutputPort("generalized_force"), plant.get_applied_generalized_force_input_port())
        builder.ExportInput(plant.get_actuation_input_port(), "tau")
        builder.ConnectInput("tau", closure.GetInputPort("tau"))
        sel_q = builder.AddSystem(MatrixGain(np.hstack([np.eye(6), np.zeros((6, 6))])))
        sel_v = builder.AddSystem(MatrixGain(np.hstack([np.zeros((6, 6)), np.eye(6)])))
        builder.Connect(plant.get_state_output_port(), sel_q.get_input_port())
        builder.Connect(plant.get_state_output_port(), sel_v.get_input_port())
        builder.ExportOutput(sel_q.get_output_port(), "theta_rigid")
        builder.ExportOutput(sel_v.get_output_port(), "theta_dot_rigid")
        builder.ExportOutput(closure.GetOutputPort("rho"), "rho")
        builder.ExportOutput(plant.get_state_output_port(), "state")
        builder.ExportOutput(closure.GetOutputPort("closure_error"), "closure_error")
        builder.ExportOutput(closure.GetOutputPort("kinetic_energy"), "kinetic_energy")
        builder.BuildInto(self)
        self.plant = plant
        self.loop_closure = closure
        self.rig = rig

    def set_configuration(self, root_context, theta, theta_dot=None):
        """Set the plant's joint angles (rad) and rates (rad/s), given the root context (or this plant's own)."""
        pc = self.GetMutableSubsystemContext(self.plant, own_context(self, root_context))
        self.plant.SetPositions(pc, np.asarray(theta, dtype=float))
        if theta_dot is not None:
            self.plant.SetVelocities(pc, np.asarray(theta_dot, dtype=float))
