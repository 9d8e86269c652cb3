"""Putting the rig's systems together: the plant choice and the feedback wiring, once.

Every diagram of the package (a scenario's simulation, the closed-loop
linearisation, the analysis diagram of eq. 29) is built from two calls:

* :func:`add_plant` adds the truth plant (:class:`FlexibleLoopPlant`, the full
  flexible loop) or the design plant (:class:`DesignPlant`, the rigid loop
  plus eq. 46), named ``plant``. Both have the ports of
  :data:`~drake_flexloop.systems.design_plant.PLANT_OUTPUTS` and the input
  ``tau``, and the same ``set_initial_pose(root_context, rho)``.
* :func:`add_feedback` adds the measurement chain and connects it to a
  controller system::

      plant --theta, theta_dot, q_e, q_e_dot--> sensors --theta, theta_dot, strain, strain_rate-->
            MuTipEstimator --rho, rho_dot, rho_mu, rho_mu_dot--> controller --tau--> [hold] --> plant

  with ``sensors`` either :func:`add_ideal_sensors` (continuous) or
  :func:`add_sensor_model` (sampled encoders and gauges; then a
  ``ZeroOrderHold`` at the sample period holds the torque: a digital
  controller with one sample of delay), and the estimator either the rig's
  gauge fit (``"gauges"``) or the exact mu-tip of eqs. (7), (9) from the
  plant's coordinates (``"exact"``, :class:`MuTipExact`).

The rig's high-frequency physics (docs/model.md sections 15-18) comes from
the rig's parameters, each piece off by default (then nothing is added and
the diagrams are today's):

* :func:`add_plant` puts the motors' torque loop (:class:`TorqueActuators`:
  saturation and first-order lag, ``actuators.torque_loop_bandwidth`` and
  ``actuators.torque_limit``) and the joint friction (:class:`JointFriction`
  from the plant's ``theta_dot``, summed by an Adder) in front of the plant's
  ``tau``::

      command --> actuators --> (+) --> plant.tau
                    joint_friction(theta_dot) --^

  The torque command then goes to :func:`tau_input` of the plant (the
  actuators' ``tau_command``, the adder's input, or the plant's ``tau`` when
  all is off); :meth:`Feedback.connect_plant` does that.
* :func:`add_feedback` puts the gauge amplifiers' low-pass
  (:class:`GaugeFilter`, ``sensors.gauge_filter_cutoff``) between the plant's
  ``q_e`` and the strains: it feeds the sampled sensors' ``strain`` input, or
  with ideal sensors gives the estimator its ``strain`` and ``strain_rate``.
  The ADC and the encoder rate filter live in :class:`SensorModel`.

The controller is any Drake system with an output port ``tau`` (6, N m).
Each of its input ports is fed by name, from the first system that offers
that name: the estimator (``rho``, ``rho_dot``, ``rho_mu``, ``rho_mu_dot``),
then the sensors (``theta``, ``theta_dot``, ``strain``, ``strain_rate``:
measured), then the references (``rho_d``, ``rhodot_d``, ``rhoddot_d``),
then the plant itself (``theta``, ``theta_dot``, ``q_e``, ``q_e_dot``, exact;
only with the exact estimator, which has no sensors). So the paper's
:class:`PassivityController` and a user's joint-space law (inputs ``theta``,
``theta_dot``, ``rho_d``, say) plug in alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ZeroOrderHold

from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.actuators import torque_actuators_from_params, torque_loop_time_constant
from drake_flexloop.systems.analysis_systems import MuTipExact
from drake_flexloop.systems.design_plant import DesignPlant
from drake_flexloop.systems.flexible_loop_plant import DiscreteFlexibleLoopPlant, FlexibleLoopPlant
from drake_flexloop.systems.gauge_filter import gauge_filter_from_params
from drake_flexloop.systems.joint_friction import joint_friction_from_params
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.sensor_model import add_ideal_sensors, add_sensor_model

__all__ = [
    "PLANTS",
    "SENSORS",
    "ESTIMATORS",
    "PLANT_SIGNALS",
    "REFERENCE_SIGNALS",
    "Feedback",
    "Actuation",
    "add_plant",
    "plant_system",
    "check_discrete_plant_physics",
    "actuation_of",
    "actuation_systems",
    "tau_input",
    "added_poles",
    "add_feedback",
]

#: The two plants: "truth" = full flexible loop, "design" = rigid loop + eq. (46).
PLANTS = ("truth", "design")
#: The two sensor models: "ideal" = the plant's states, "sampled" = encoders and gauges at the sample period.
SENSORS = ("ideal", "sampled")
#: The two estimators: "gauges" = the rig's strain-gauge fit (MuTipEstimator); "exact" = MuTipExact.
ESTIMATORS = ("gauges", "exact")
#: The plant outputs a measurement chain reads.
PLANT_SIGNALS = ("theta", "theta_dot", "q_e", "q_e_dot")
#: The reference signals of a controller (Section 6 trajectories).
REFERENCE_SIGNALS = ("rho_d", "rhodot_d", "rhoddot_d")


def _choice(name: str, value, valid) -> None:
    if value not in valid:
        raise ValueError(f"{name} = {value!r} is not a valid choice; valid: {', '.join(valid)}")


def plant_system(rig: Rig, plant: str, *, mass_matrix: str = "reference", forward_dynamics: str = "lilly_orin",
                 baumgarte_rate: float | None = None, damping_ratio: float = 0.0, damping=None,
                 time_step: float = 0.0, accuracy: float = 1.0e-4):
    """The plant system :func:`add_plant` adds (not in a builder); the same parameters."""
    _choice("plant", plant, PLANTS)
    kw = {} if baumgarte_rate is None else {"baumgarte_rate": baumgarte_rate}
    if plant == "truth" and time_step > 0:
        check_discrete_plant_physics(rig)
        if forward_dynamics != "lilly_orin":
            raise ValueError(f"forward_dynamics = {forward_dynamics!r} with the discrete truth plant (time step "
                             f"{time_step} s); valid: 'lilly_orin' (the null-space form runs on the continuous plant)")
        bw = rig.params.actuators.torque_loop_bandwidth
        system = DiscreteFlexibleLoopPlant(rig, time_step, accuracy=accuracy, damping_ratio=damping_ratio,
                                           damping=damping, gauge_filter=rig.params.sensors.gauge_filter_cutoff
                                           is not None,
                                           torque_time_constant=None if bw is None else torque_loop_time_constant(bw),
                                           **kw)
    elif plant == "truth":
        system = FlexibleLoopPlant(rig, forward_dynamics, damping_ratio=damping_ratio, damping=damping, **kw)
    else:
        system = DesignPlant(rig, mass_matrix=mass_matrix, damping_ratio=damping_ratio, damping=damping, **kw)
    return system


def add_plant(builder: DiagramBuilder, rig: Rig, plant: str, *, mass_matrix: str = "reference",
              forward_dynamics: str = "lilly_orin", baumgarte_rate: float | None = None,
              damping_ratio: float = 0.0, damping=None, time_step: float = 0.0, accuracy: float = 1.0e-4):
    """Add the truth or the design plant to ``builder``, named ``plant``; returns it.

    Parameters
    ----------
    plant : {"truth", "design"}
    mass_matrix : {"reference", "current"}
        Design plant only: where Mhat_ee of eq. (40) is evaluated.
    forward_dynamics : {"lilly_orin", "null_space"}
        Truth plant only: eqs. (10-12) or (13-18).
    baumgarte_rate : float, optional
        Loop-closure stabilisation, 1/s (default: the plants' default).
    damping_ratio : float
        Modal damping ratio of the elastic modes at the reference pose, >= 0.
    damping : StructuralDamping, optional
        The structural damping description instead (none, ratio, Rayleigh or
        per mode, docs/model.md section 11), e.g.
        ``rig.params.flexibility.structural_damping()``; then ``damping_ratio`` stays 0.
    time_step : float
        Truth plant only: 0 (the default) adds the continuous
        :class:`FlexibleLoopPlant`; > 0 the :class:`DiscreteFlexibleLoopPlant`
        stepping every ``time_step`` s with its implicit integrator at
        ``accuracy``. It samples its own torque, so the rig's torque lag and
        joint friction (continuous systems beside the plant) are refused
        with it; the gauge amplifiers' filter, if on, it integrates itself
        (outputs ``strain``, ``strain_rate``; :func:`add_feedback` with
        ``plant_strains=True``).
    """
    system = plant_system(rig, plant, mass_matrix=mass_matrix, forward_dynamics=forward_dynamics,
                          baumgarte_rate=baumgarte_rate, damping_ratio=damping_ratio, damping=damping,
                          time_step=time_step, accuracy=accuracy)
    system = builder.AddNamedSystem("plant", system)
    system._flexloop_actuation = _add_actuation(builder, rig, system)
    return system


def check_discrete_plant_physics(rig: Rig) -> None:
    """Raise ValueError if the rig has physics the discrete truth plant cannot sample.

    The joint friction is a continuous system between the controller and
    the plant, a torque of the joint rates; the discrete plant reads its
    torque once per step, so it would hold a friction torque computed from
    the held rates. (The gauge amplifiers' filter and the torque loop's lag
    it integrates itself.)
    """
    a = rig.params.actuators
    for name, value in (("actuators.viscous_friction", getattr(a, "viscous_friction", None)),
                        ("actuators.coulomb_friction", getattr(a, "coulomb_friction", None))):
        if value is not None and not (isinstance(value, (tuple, list)) and not any(value)):
            raise ValueError(
                f"{name} = {value!r} with the discrete truth plant: it samples its torque once per time step and "
                "cannot integrate a friction torque beside it; valid: zeros (no friction), or "
                "plant_stepper.time_step: 0 (the continuous truth plant, integrated by Drake)")


@dataclass
class Actuation:
    """What :func:`add_plant` put in front of the plant's ``tau`` (module docstring); None = not added.

    ``command`` is the input port the torque command drives; ``tau`` the
    output port whose value reaches the plant's ``tau`` (None when the command
    is connected to the plant directly).
    """

    actuators: object | None
    friction: object | None
    adder: object | None
    command: object
    tau: object | None


def actuation_systems(rig: Rig, plant):
    """(actuators, friction): the :class:`TorqueActuators` and the :class:`JointFriction` that :func:`add_plant`
    puts in front of ``plant`` for the rig's ``actuators`` parameters (not in a builder), each None when off.
    In front of the discrete truth plant, which integrates the torque loop's lag itself, the saturation only."""
    params = rig.params.actuators
    if isinstance(plant, DiscreteFlexibleLoopPlant):
        # the discrete truth plant integrates the torque loop's lag itself; the saturation stays in front
        params = dataclasses.replace(params, torque_loop_bandwidth=None)
    return torque_actuators_from_params(params), joint_friction_from_params(params)


def _add_actuation(builder: DiagramBuilder, rig: Rig, plant) -> Actuation:
    act, fric = actuation_systems(rig, plant)
    adder = None
    command = plant.GetInputPort("tau")
    tau = None
    if act is not None:
        act = builder.AddNamedSystem("actuators", act)
        command, tau = act.GetInputPort("tau_command"), act.GetOutputPort("tau")
    if fric is not None:
        fric = builder.AddNamedSystem("joint_friction", fric)
        adder = builder.AddNamedSystem("joint_torque", Adder(2, 6))
        builder.Connect(plant.GetOutputPort("theta_dot"), fric.GetInputPort("theta_dot"))
        builder.Connect(fric.GetOutputPort("tau"), adder.get_input_port(1))
        if act is not None:
            builder.Connect(tau, adder.get_input_port(0))
        else:
            command = adder.get_input_port(0)
        tau = adder.get_output_port()
    if tau is not None:
        builder.Connect(tau, plant.GetInputPort("tau"))
    return Actuation(act, fric, adder, command, tau)


def actuation_of(plant) -> Actuation:
    """The :class:`Actuation` :func:`add_plant` built for ``plant`` (a bare plant: nothing added)."""
    found = getattr(plant, "_flexloop_actuation", None)
    return found if found is not None else Actuation(None, None, None, plant.GetInputPort("tau"), None)


def tau_input(plant):
    """The input port a torque command (6, N m) drives: through the actuators and friction when present."""
    return actuation_of(plant).command


def added_poles(rig: Rig) -> np.ndarray:
    """The continuous poles (1/s, complex) the rig's torque lag and gauge filter add to a diagram.

    One per lag or filter (each repeats on all six channels): ``-2 pi f_bw``
    for the torque loop, the gauge filter's ``-2 pi f_c`` (order 1) or its
    pair (order 2). Empty when both are off. For step-size checks.
    """
    poles = []
    bw = rig.params.actuators.torque_loop_bandwidth
    if bw is not None:
        poles.append(complex(-2.0 * np.pi * bw))
    s = rig.params.sensors
    if s.gauge_filter_cutoff is not None:
        w = 2.0 * np.pi * s.gauge_filter_cutoff
        if s.gauge_filter_order == 1:
            poles.append(complex(-w))
        else:
            poles.extend(np.roots([1.0, 2.0 * s.gauge_filter_damping * w, w * w]).astype(complex))
    return np.array(poles, dtype=complex)


@dataclass
class Feedback:
    """The measurement chain added by :func:`add_feedback`, and what still needs connecting.

    ``plant_inputs`` maps each plant signal (:data:`PLANT_SIGNALS`) to the
    input ports that read it; ``tau`` is the output port to connect to the
    plant's ``tau`` (the hold's with sampled sensors). :func:`connect_plant`
    makes both connections.
    """

    controller: object
    estimator: object
    sensors: object | None
    hold: object | None
    tau: object
    plant_inputs: dict = field(default_factory=dict)

    def connect_plant(self, builder: DiagramBuilder, plant) -> None:
        """Connect the plant's outputs to ``plant_inputs`` and ``tau`` to the plant."""
        for name, ports in self.plant_inputs.items():
            for port in ports:
                builder.Connect(plant.GetOutputPort(name), port)
        builder.Connect(self.tau, tau_input(plant))


def _output(system, name):
    """The output port ``name`` of ``system`` (a System, or a dict of output ports), else None."""
    if system is None:
        return None
    if isinstance(system, dict):
        return system.get(name)
    return system.GetOutputPort(name) if system.HasOutputPort(name) else None


def _names(system):
    if system is None:
        return []
    if isinstance(system, dict):
        return list(system)
    return [system.get_output_port(k).get_name() for k in range(system.num_output_ports())]


def add_feedback(builder: DiagramBuilder, rig: Rig, controller, *, mu: float, C1: float,
                 sensors: str = "ideal", estimator: str = "gauges", references=None,
                 seed: int = 0, noise: bool = True, torque_hold: bool = True,
                 plant_strains: bool = False) -> Feedback:
    """Add sensors and estimator, and feed every input of ``controller`` by name (module docstring).

    Parameters
    ----------
    controller : System
        Already added to ``builder``; an output port ``tau`` (6, N m).
    mu, C1 : float
        Of the estimator (eqs. 7-9), by keyword.
    sensors : {"ideal", "sampled"}
        Sampled sensors also add the torque hold (``ZeroOrderHold`` at the
        sensor period).
    estimator : {"gauges", "exact"}
        The exact mu-tip reads the plant's coordinates (ideal sensors only).
    references : System or dict, optional
        A system with outputs ``rho_d``, ``rhodot_d``, ``rhoddot_d`` (for
        example :class:`TrajectorySource`), already added; or a dict of
        those names to output ports.
    seed, noise
        Of the sampled sensors.
    torque_hold : bool
        With sampled sensors, add the ``ZeroOrderHold`` on the torque (True);
        False when the plant samples its torque itself at the sensor period
        (:class:`DiscreteFlexibleLoopPlant`).
    plant_strains : bool
        The plant integrates the gauge amplifiers' filter itself and offers
        ``strain`` (and ``strain_rate``): no :class:`GaugeFilter` is added and
        the sampled sensors read the plant's ``strain``.

    Raises
    ------
    ValueError
        For an unknown choice, the exact estimator with sampled sensors, or a
        controller input port that nothing provides (the message lists what
        is available).
    """
    _choice("sensors", sensors, SENSORS)
    _choice("estimator", estimator, ESTIMATORS)
    if not controller.HasOutputPort("tau"):
        raise ValueError(f"the controller {controller.get_name()!r} has no output port 'tau' (6 joint torques, N m)")
    plant_inputs = {name: [] for name in PLANT_SIGNALS}
    sens = None
    measured = None
    if estimator == "gauges":
        est = builder.AddNamedSystem("estimator", MuTipEstimator(rig, mu=mu, C1=C1, sensors=rig.params.sensors))
        gauge_filter = None if plant_strains else gauge_filter_from_params(rig)
        if plant_strains:
            plant_inputs["strain"] = []
        if gauge_filter is not None:
            gauge_filter = builder.AddNamedSystem("gauge_filter", gauge_filter)
            plant_inputs["q_e"].append(gauge_filter.GetInputPort("q_e"))
        if sensors == "ideal":
            sens = add_ideal_sensors(builder, rig, rig.params.sensors)
            wired = PLANT_SIGNALS
        else:
            sens = add_sensor_model(builder, rig, rig.params.sensors, seed=seed, noise=noise,
                                    strain_input=gauge_filter is not None or plant_strains)
            wired = ("theta", "strain") if plant_strains else ("theta",) if gauge_filter is not None else ("theta", "q_e")
            if gauge_filter is not None:
                builder.Connect(gauge_filter.GetOutputPort("strain"), sens.GetInputPort("strain"))
        for name in wired:
            plant_inputs[name].append(sens.GetInputPort(name))
        measured = {name: sens.GetOutputPort(name) for name in ("theta", "theta_dot", "strain", "strain_rate")}
        if gauge_filter is not None and sensors == "ideal":
            for name in ("strain", "strain_rate"):
                measured[name] = gauge_filter.GetOutputPort(name)
        for name, port in measured.items():
            builder.Connect(port, est.GetInputPort(name))
    else:
        if sensors != "ideal":
            raise ValueError("estimator = 'exact' reads the plant's coordinates; valid only with sensors = 'ideal'")
        est = builder.AddNamedSystem("estimator", MuTipExact(rig, mu=mu, C1=C1))
        for name in PLANT_SIGNALS:
            plant_inputs[name].append(est.GetInputPort(name))
    if controller.GetOutputPort("tau").size() != 6:
        raise ValueError(f"the controller's output port 'tau' has size {controller.GetOutputPort('tau').size()}; "
                         "valid: 6 (joint torques, N m)")
    for i in range(controller.num_input_ports()):
        port = controller.get_input_port(i)
        name = port.get_name()
        source = _output(est, name) or _output(measured, name) or _output(references, name)
        if source is not None:
            if source.size() != port.size():
                raise ValueError(f"controller input port {name!r} has size {port.size()}; valid: {source.size()} "
                                 f"(the size of the signal {name!r})")
            builder.Connect(source, port)
        elif name in PLANT_SIGNALS and sens is None:
            size = 6 if name.startswith("theta") else rig.n_e
            if port.size() != size:
                raise ValueError(f"controller input port {name!r} has size {port.size()}; valid: {size}")
            plant_inputs[name].append(port)
        else:
            offered = _names(est) + _names(measured) + _names(references)
            if sens is None:
                offered += list(PLANT_SIGNALS)
            raise ValueError(f"controller input port {name!r} is not provided; available: {', '.join(offered)}")
    hold = None
    tau = controller.GetOutputPort("tau")
    if sensors == "sampled" and torque_hold:
        # A digital controller: the torque is held between sensor samples. The
        # hold samples the controller output computed from the previous sensor
        # sample: one sample period of delay, as on the rig.
        hold = builder.AddNamedSystem("torque_hold", ZeroOrderHold(rig.params.sensors.sample_period, 6))
        builder.Connect(tau, hold.get_input_port())
        tau = hold.get_output_port()
    return Feedback(controller, est, sens, hold, tau, plant_inputs)
