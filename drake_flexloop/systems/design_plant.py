"""DesignPlant: the controller's design model, rigid loop + elastic modes of eq. (46).

A Diagram of :class:`RigidLoopPlant` (the rigid part of eq. 2 under
constraint 1, in a MultibodyPlant) and :class:`FlexibleModes` (eq. 46). It
exposes the same ports as the truth plant so a scenario swaps one for the
other with one word.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, Demultiplexer, Multiplexer

from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.flexible_modes import FlexibleModes, FlexibleModesParameters
from drake_flexloop.systems.rigid_loop_plant import (DEFAULT_BAUMGARTE_RATE, LoopClosureParameters, RigidLoopPlant,
                                                     own_context)

__all__ = ["DesignPlant", "DesignPlantParameters", "PLANT_OUTPUTS"]

#: Output ports shared by DesignPlant and FlexibleLoopPlant (the plant interface).
PLANT_OUTPUTS = ("theta", "theta_dot", "q_e", "q_e_dot", "rho", "state", "closure_error", "energy")


class DesignPlantParameters(NamedTuple):
    """The parameters of a :class:`DesignPlant` (its ``parameters``): its blocks' own records, not copies.

    ``rig``: the :class:`~drake_flexloop.model.rig.Rig`; ``loop_closure``: the rigid loop's
    :class:`~drake_flexloop.systems.rigid_loop_plant.LoopClosureParameters` (the cut tree's geometry and the
    Baumgarte rate); ``flexible_modes``: the :class:`~drake_flexloop.systems.flexible_modes.FlexibleModesParameters`
    of eq. (46), None for a rigid rig (N = 0).
    """

    rig: Rig
    loop_closure: LoopClosureParameters
    flexible_modes: FlexibleModesParameters | None


class DesignPlant(Diagram):
    """Design plant: rigid MultibodyPlant loop plus FlexibleModes (eq. 46).

    Input ``tau`` (6, N m). Outputs ``theta`` (6, rad, the encoder angles),
    ``theta_dot`` (6), ``q_e`` (4N), ``q_e_dot`` (4N), ``rho`` (3, payload
    [x, y, phi] where the rigid loop puts it), ``state`` (12 + 8N: rigid tree
    state then [q_e, qdot_e]), ``closure_error`` (3), ``energy`` (1: rigid
    kinetic energy plus the modal energy of eq. 46, J) and ``theta_rigid`` (6).
    With ``rig.N == 0`` the elastic part is absent (a rigid rig).

    Parameters
    ----------
    rig : Rig
    mass_matrix : {"reference", "current"}
        Where Mhat_ee of eq. (40) is evaluated (FlexibleModes).
    damping_ratio : float
        Optional modal damping of the elastic modes (default 0).
    damping : StructuralDamping, optional
        The structural damping description instead (none, ratio, Rayleigh,
        per mode; docs/model.md section 11); with it, ``damping_ratio`` stays 0.
    baumgarte_rate : float
        Loop-closure stabilisation rate, 1/s.
    """

    def __init__(self, rig: Rig, *, mass_matrix: str = "reference", damping_ratio: float = 0.0,
                 baumgarte_rate: float = DEFAULT_BAUMGARTE_RATE, damping=None):
        Diagram.__init__(self)
        b = DiagramBuilder()
        rl = b.AddSystem(RigidLoopPlant(rig, baumgarte_rate=baumgarte_rate))
        rl.set_name("rigid_loop")
        b.ExportInput(rl.GetInputPort("tau"), "tau")
        self.flexible_modes = None
        if rig.N > 0:
            fm = b.AddSystem(FlexibleModes(rig, mass_matrix, None, damping_ratio, damping=damping))
            fm.set_name("flexible_modes")
            b.ConnectInput("tau", fm.GetInputPort("tau"))
            b.Connect(rl.GetOutputPort("theta_rigid"), fm.GetInputPort("theta_rigid"))
            b.Connect(rl.GetOutputPort("theta_dot_rigid"), fm.GetInputPort("theta_dot_rigid"))
            for name in ("theta", "theta_dot"):
                b.ExportOutput(fm.GetOutputPort(name), name)
            # q_e and its rate split off the modes' state port by Drake's Demultiplexer: no Python call per stage
            split = b.AddNamedSystem("modal_state", Demultiplexer([rig.n_e, rig.n_e]))
            b.Connect(fm.GetOutputPort("state"), split.get_input_port())
            b.ExportOutput(split.get_output_port(0), "q_e")
            b.ExportOutput(split.get_output_port(1), "q_e_dot")
            mux = b.AddSystem(Multiplexer([12, 2 * rig.n_e]))
            b.Connect(rl.GetOutputPort("state"), mux.get_input_port(0))
            b.Connect(fm.GetOutputPort("state"), mux.get_input_port(1))
            b.ExportOutput(mux.get_output_port(0), "state")
            energy = b.AddSystem(Adder(2, 1))
            b.Connect(rl.GetOutputPort("kinetic_energy"), energy.get_input_port(0))
            b.Connect(fm.GetOutputPort("energy"), energy.get_input_port(1))
            b.ExportOutput(energy.get_output_port(), "energy")
            self.flexible_modes = fm
        else:
            b.ExportOutput(rl.GetOutputPort("theta_rigid"), "theta")
            b.ExportOutput(rl.GetOutputPort("theta_dot_rigid"), "theta_dot")
            zero = b.AddSystem(ConstantVectorSource(np.zeros(0)))
            b.ExportOutput(zero.get_output_port(), "q_e")
            zero2 = b.AddSystem(ConstantVectorSource(np.zeros(0)))
            b.ExportOutput(zero2.get_output_port(), "q_e_dot")
            b.ExportOutput(rl.GetOutputPort("state"), "state")
            b.ExportOutput(rl.GetOutputPort("kinetic_energy"), "energy")
        b.ExportOutput(rl.GetOutputPort("rho"), "rho")
        b.ExportOutput(rl.GetOutputPort("closure_error"), "closure_error")
        b.ExportOutput(rl.GetOutputPort("theta_rigid"), "theta_rigid")
        b.BuildInto(self)
        self.rigid_loop = rl
        self.rig = rig
        #: The plant's parameters (:class:`DesignPlantParameters`): the records its blocks' kernels read.
        self.parameters = DesignPlantParameters(rig, rl.loop_closure.parameters,
                                                None if self.flexible_modes is None else self.flexible_modes.parameters)

    #: Where q_e starts in the ``state`` port ([theta, thetadot of the cut tree (12), q_e, qdot_e]).
    q_e_in_state = 12

    def set_initial_pose(self, root_context, rho, q_e=None, q_e_dot=None):
        """Start at payload pose rho (m, m, rad; rigid IK, joints at rest), with optional elastic state.

        ``root_context`` is the context of the root diagram, or this plant's
        own context: the same convention as
        :meth:`FlexibleLoopPlant.set_initial_pose`.
        """
        root_context = own_context(self, root_context)
        theta = rigid_inverse_kinematics(self.rig, rho)
        self.rigid_loop.set_configuration(self.GetMutableSubsystemContext(self.rigid_loop, root_context), theta,
                                          np.zeros(6))
        if self.flexible_modes is not None:
            n_e = self.rig.n_e
            x = np.zeros(2 * n_e)
            if q_e is not None:
                x[:n_e] = q_e
            if q_e_dot is not None:
                x[n_e:] = q_e_dot
            fc = self.GetMutableSubsystemContext(self.flexible_modes, root_context)
            fc.SetContinuousState(x)
