"""The rig's high-frequency physics (docs/model.md sections 15-18): torque loop, friction, gauge filter, ADC, rate filter.

Each filter and lag against its closed-form step response, the saturation and friction formulas,
Drake's Linearize with the new poles added to the plant's, the power balance with friction and the
torque lag on, and the defaults-off diagrams and runs unchanged.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Integrator, Linearize

from drake_flexloop.analysis.closed_loop import linearize_plant
from drake_flexloop.model.params import Actuators
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig_from_string
from drake_flexloop.model.rig_validation import validate_rig
from drake_flexloop.resources import default_rig_path
from drake_flexloop.systems.actuators import TorqueActuators, torque_loop_time_constant
from drake_flexloop.systems.assembly import actuation_of, add_plant, tau_input
from drake_flexloop.systems.gauge_filter import GaugeFilter
from drake_flexloop.systems.joint_friction import JointFriction
from drake_flexloop.systems.rigid_loop_plant import DEFAULT_BAUMGARTE_RATE
from drake_flexloop.systems.sensor_model import SensorModel, gauge_strain_matrix

TIGHT = SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10, max_step_size=1e-4)


def _with(params, actuators=None, **sensors):
    """A validated copy with an actuators block and sensor fields changed."""
    out = dataclasses.replace(params, sensors=dataclasses.replace(params.sensors, **sensors))
    if actuators is not None:
        out = dataclasses.replace(out, actuators=actuators)
    return validate_rig(out)


def _simulate(system, u, times, input_name):
    """Outputs of ``system`` (its first output) at ``times`` with the input held at ``u``."""
    b = DiagramBuilder()
    s = b.AddSystem(system)
    src = b.AddSystem(ConstantVectorSource(np.asarray(u, float)))
    b.Connect(src.get_output_port(), s.GetInputPort(input_name))
    d = b.Build()
    sim = Simulator(d)
    ApplySimulatorConfig(TIGHT, sim)
    ctx = sim.get_mutable_context()
    sc = s.GetMyContextFromRoot(ctx)
    out = []
    for t in times:
        sim.AdvanceTo(t)
        out.append(np.array(s.get_output_port(0).Eval(sc)))
    return np.array(out)


# --- torque loop -----------------------------------------------------------


def test_torque_lag_step_response_is_first_order():
    """tau(t) = u (1 - exp(-t/T)) for a step command u, T = 1/(2 pi f)."""
    T = torque_loop_time_constant(50.0)
    assert T == pytest.approx(1.0 / (2.0 * math.pi * 50.0), rel=1e-15)
    u = np.array([1.0, -2.0, 0.5, 3.0, -0.25, 0.0])
    times = np.array([0.1, 0.5, 1.0, 2.0, 5.0]) * T
    y = _simulate(TorqueActuators(time_constant=T), u, times, "tau_command")
    expected = np.outer(1.0 - np.exp(-times / T), u)
    np.testing.assert_allclose(y, expected, atol=1e-8)


def test_saturation_clips_at_the_bound():
    """The command is clipped per joint: directly without the lag, and as the lag's steady state with it."""
    limit = np.array([1.0, 2.0, 0.5, 0.5, 3.0, 1.0])
    u = np.array([5.0, -5.0, 0.2, -0.2, 3.5, -1.0])
    expected = np.array([1.0, -2.0, 0.2, -0.2, 3.0, -1.0])
    direct = TorqueActuators(torque_limit=limit)
    ctx = direct.CreateDefaultContext()
    direct.GetInputPort("tau_command").FixValue(ctx, u)
    np.testing.assert_array_equal(direct.GetOutputPort("tau").Eval(ctx), expected)
    T = 1e-3
    y = _simulate(TorqueActuators(time_constant=T, torque_limit=limit), u, [1e-3, 30e-3], "tau_command")
    assert np.all(np.abs(y) <= limit + 1e-12)
    np.testing.assert_allclose(y[0], expected * (1.0 - math.exp(-1.0)), atol=1e-8)
    np.testing.assert_allclose(y[1], expected, atol=1e-9)


# --- friction --------------------------------------------------------------


def test_friction_torque_formula():
    """tau_f = -b thetadot - F_c tanh(thetadot / v_s), per joint."""
    b = np.array([0.1, 0.2, 0.0, 0.05, 0.3, 0.0])
    fc = np.array([0.5, 0.0, 0.2, 0.1, 0.4, 0.0])
    vs = 0.02
    thd = np.array([0.3, -1.0, 0.01, -0.005, 0.0, 2.0])
    f = JointFriction(b, fc, vs)
    ctx = f.CreateDefaultContext()
    f.GetInputPort("theta_dot").FixValue(ctx, thd)
    got = f.GetOutputPort("tau").Eval(ctx)
    expected = [-b[i] * thd[i] - fc[i] * math.tanh(thd[i] / vs) for i in range(6)]
    np.testing.assert_allclose(got, expected, rtol=1e-15, atol=1e-17)
    # far above v_s the Coulomb part is -F_c sign(thetadot); it never adds energy
    assert got[0] == pytest.approx(-0.03 - 0.5, rel=1e-9)
    assert np.all(got * thd <= 0.0)


def test_actuation_gradients_on_autodiff():
    """AutoDiffXd blocks (the kernels' generic form): a clipped entry is the constant bound (zero gradient), an
    unclipped one passes its gradient; the lag's rate has d/du = 1/T and d/dtau = -1/T; the friction's
    d tau_f / d thetadot = -b - F_c sech^2(thetadot / v_s) / v_s."""
    from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff, ExtractGradient

    limit = np.array([1.0, 2.0, 0.5, 0.5, 3.0, 1.0])
    u = np.array([5.0, -5.0, 0.2, -0.2, 3.5, -0.9])
    sat = TorqueActuators(torque_limit=limit).ToAutoDiffXd()
    ctx = sat.CreateDefaultContext()
    sat.GetInputPort("tau_command").FixValue(ctx, InitializeAutoDiff(u).ravel())
    y = sat.GetOutputPort("tau").Eval(ctx)
    np.testing.assert_array_equal([v.value() for v in y], np.clip(u, -limit, limit))
    np.testing.assert_array_equal(ExtractGradient(y), np.diag([0.0, 0.0, 1.0, 1.0, 0.0, 1.0]))
    T = 2e-3
    lag = TorqueActuators(time_constant=T).ToAutoDiffXd()
    ctx = lag.CreateDefaultContext()
    x = np.array([0.1, 0.2, -0.3, 0.0, 0.5, 1.0])
    both = InitializeAutoDiff(np.concatenate([u, x])).ravel()
    lag.GetInputPort("tau_command").FixValue(ctx, both[:6])
    ctx.SetContinuousState(both[6:])
    d = lag.EvalTimeDerivatives(ctx).CopyToVector()
    np.testing.assert_allclose([v.value() for v in d], (u - x) / T, rtol=1e-15)
    np.testing.assert_allclose(ExtractGradient(d), np.hstack([np.eye(6), -np.eye(6)]) / T, rtol=1e-15)
    b = np.array([0.1, 0.2, 0.0, 0.05, 0.3, 0.0])
    fc = np.array([0.5, 0.0, 0.2, 0.1, 0.4, 0.0])
    vs = 0.02
    thd = np.array([0.3, -1.0, 0.01, -0.005, 0.0, 2.0])
    f = JointFriction(b, fc, vs).ToAutoDiffXd()
    ctx = f.CreateDefaultContext()
    f.GetInputPort("theta_dot").FixValue(ctx, InitializeAutoDiff(thd).ravel())
    g = f.GetOutputPort("tau").Eval(ctx)
    expected = -b - fc / np.cosh(thd / vs) ** 2 / vs
    np.testing.assert_allclose(ExtractGradient(g), np.diag(expected), rtol=1e-12, atol=1e-15)


# --- gauge filter ----------------------------------------------------------


def _gauge_step(order, fc, times, zeta=1.0 / math.sqrt(2.0)):
    S = np.eye(6, 8)  # strains = the first six coordinates
    q = np.array([1.0, -2.0, 0.5, 3.0, -1.0, 2.0, 7.0, 7.0])
    return _simulate(GaugeFilter(S, fc, order, zeta), q, times, "q_e"), q[:6]


def test_gauge_filter_first_order_step_response():
    fc = 200.0
    w = 2.0 * math.pi * fc
    times = np.array([0.2, 1.0, 3.0]) / w
    y, eps = _gauge_step(1, fc, times)
    np.testing.assert_allclose(y, np.outer(1.0 - np.exp(-w * times), eps), atol=1e-8)


@pytest.mark.parametrize("zeta", [1.0 / math.sqrt(2.0), 0.3])
def test_gauge_filter_second_order_step_response(zeta):
    """1 - exp(-zeta w t) (cos(w_d t) + zeta / sqrt(1 - zeta^2) sin(w_d t)), w_d = w sqrt(1 - zeta^2)."""
    fc = 200.0
    w = 2.0 * math.pi * fc
    wd = w * math.sqrt(1.0 - zeta**2)
    times = np.array([0.3, 1.0, 2.5, 6.0]) / w
    y, eps = _gauge_step(2, fc, times, zeta)
    s = 1.0 - np.exp(-zeta * w * times) * (np.cos(wd * times) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * times))
    np.testing.assert_allclose(y, np.outer(s, eps), atol=1e-7)


# --- sampled sensors: ADC and encoder rate filter --------------------------


class _Ramp(LeafSystem):
    def __init__(self, slope, size):
        super().__init__()
        self._slope = np.asarray(slope, float)
        self.DeclareVectorOutputPort("y", size, lambda c, o: o.SetFromVector(self._slope * c.get_time()))


def _sampled_sensors(rig, theta_source, q_e_source):
    """A noise-free SensorModel fed by two sources, initialised: (simulator, sensors, their context)."""
    b = DiagramBuilder()
    sm = b.AddSystem(SensorModel(rig, noise=False))
    b.Connect(b.AddSystem(theta_source).get_output_port(), sm.GetInputPort("theta"))
    b.Connect(b.AddSystem(q_e_source).get_output_port(), sm.GetInputPort("q_e"))
    sim = Simulator(b.Build())
    sim.Initialize()
    return sim, sm, sm.GetMyContextFromRoot(sim.get_context())


def test_adc_quantises_and_clips_the_strains(rig_params):
    """Sample = round(clip(eps, -R, R) / step) step, step = 2 R / 2^bits."""
    params = _with(rig_params, adc_bits=4, adc_range=1e-3)
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    b = DiagramBuilder()
    sm = b.AddSystem(SensorModel(rig, noise=False, strain_input=True))
    eps = np.array([0.1e-3, -0.26e-3, 0.9e-3, 5e-3, -5e-3, 0.0])
    for name, value in (("theta", np.zeros(6)), ("strain", eps)):
        src = b.AddSystem(ConstantVectorSource(value))
        b.Connect(src.get_output_port(), sm.GetInputPort(name))
    sim = Simulator(b.Build())
    sim.Initialize()  # sample 0
    ctx = sm.GetMyContextFromRoot(sim.get_context())
    step = 2e-3 / 16
    np.testing.assert_allclose(sm.GetOutputPort("strain").Eval(ctx),
                               [1 * step, -2 * step, 7 * step, 8 * step, -8 * step, 0.0], rtol=1e-14)


def test_encoder_rate_filter_step_response_at_the_samples(rig_params):
    """A ramp of one count per sample differences to a step; filtered: w (1 - exp(-2 pi f_r k T))."""
    fr = 40.0
    params = _with(rig_params, encoder_rate_filter_cutoff=fr)
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    T = params.sensors.sample_period
    counts = params.sensors.encoder_counts_per_rev
    slope = np.arange(1, 7) * (2.0 * math.pi / counts) / T  # k counts per sample, joint k
    sim, sm, sc = _sampled_sensors(rig, _Ramp(slope, 6), ConstantVectorSource(np.zeros(rig.n_e)))
    for k in (1, 3, 10, 40):
        sim.AdvanceTo(k * T + 0.5 * T)
        got = sm.GetOutputPort("theta_dot").Eval(sc)
        np.testing.assert_allclose(got, slope * (1.0 - math.exp(-2.0 * math.pi * fr * k * T)), rtol=1e-9)


def test_strain_rate_filter_step_response_at_the_samples(rig_params):
    """A strain ramp differences to a step of rate w; filtered: w (1 - exp(-2 pi f_s k T)), with the encoder
    filter on too (each filter reads its own channels; the encoder rate of a constant angle stays 0)."""
    fs, fr = 50.0, 40.0
    params = _with(rig_params, strain_rate_filter_cutoff=fs, encoder_rate_filter_cutoff=fr)
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    T = params.sensors.sample_period
    S = gauge_strain_matrix(rig)
    qdot = np.linalg.pinv(S) @ (1e-4 * np.arange(1, 7))  # elastic rates whose strain rates are 1e-4 * (1..6) 1/s
    w = S @ qdot
    sim, sm, sc = _sampled_sensors(rig, ConstantVectorSource(np.full(6, 0.1)), _Ramp(qdot, rig.n_e))
    for k in (1, 3, 10, 40):
        sim.AdvanceTo(k * T + 0.5 * T)
        np.testing.assert_allclose(sm.GetOutputPort("strain_rate").Eval(sc),
                                   w * (1.0 - math.exp(-2.0 * math.pi * fs * k * T)), rtol=1e-9)
        np.testing.assert_array_equal(sm.GetOutputPort("theta_dot").Eval(sc), np.zeros(6))


# --- Linearize: the new poles join the plant's ------------------------------


def _match(eigs, targets, tol):
    """Remove from ``eigs`` the nearest eigenvalue to each target (within tol relative); returns the rest."""
    rest = list(eigs)
    for p in targets:
        i = int(np.argmin([abs(e - p) for e in rest]))
        assert abs(rest[i] - p) <= tol * max(1.0, abs(p)), (p, rest[i])
        rest.pop(i)
    return np.array(rest)


def _plant_eigs(rig):
    return np.linalg.eigvals(linearize_plant(rig).ss.A)


def test_linearize_adds_the_torque_lag_poles(rig_params):
    """linearize_plant with the lag on has the plant's eigenvalues plus -2 pi f_bw six times."""
    f = 80.0
    base = build_rig(rig_params, modes_per_link=2, basis="legendre")
    lagged = build_rig(_with(rig_params, actuators=Actuators(torque_loop_bandwidth=f)), modes_per_link=2,
                       basis="legendre")
    e0, e1 = _plant_eigs(base), _plant_eigs(lagged)
    assert len(e1) == len(e0) + 6
    rest = _match(e1, [-2.0 * math.pi * f] * 6, 1e-8)
    big = e0[np.abs(e0) > 1e-3]  # the elastic modes (the rigid ones are at 0)
    _match(rest, big, 1e-7)


@pytest.mark.parametrize("order", [1, 2])
def test_linearize_adds_the_gauge_filter_poles(rig_params, order):
    """Plant -> gauge filter: the plant's eigenvalues plus the filter's (-w; or w(-zeta +- i sqrt(1 - zeta^2)))."""
    fc = 150.0
    params = _with(rig_params, gauge_filter_cutoff=fc, gauge_filter_order=order)
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    b = DiagramBuilder()
    p = add_plant(b, rig, "truth")
    from drake_flexloop.systems.gauge_filter import gauge_filter_from_params

    gf = b.AddSystem(gauge_filter_from_params(rig))
    b.Connect(p.GetOutputPort("q_e"), gf.GetInputPort("q_e"))
    b.ExportInput(tau_input(p), "tau")
    b.ExportOutput(gf.GetOutputPort("strain"), "strain")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    p.set_initial_pose(ctx, rig.reference_pose)
    d.GetInputPort("tau").FixValue(ctx, np.zeros(6))
    lin = Linearize(d, ctx, equilibrium_check_tolerance=1e-8)
    e = np.linalg.eigvals(lin.A())
    w, z = 2.0 * math.pi * fc, params.sensors.gauge_filter_damping
    poles = [-w] if order == 1 else [w * complex(-z, math.sqrt(1 - z * z)), w * complex(-z, -math.sqrt(1 - z * z))]
    rest = _match(e, poles * 6, 1e-6)
    e0 = _plant_eigs(build_rig(rig_params, modes_per_link=2, basis="legendre"))
    big = e0[np.abs(e0) > 1e-3]
    # The loop closure's Baumgarte pole -alpha is a defective double eigenvalue: a perturbation
    # delta of A (round-off, delta ~ n eps |A|) splits it by about sqrt(delta alpha), not by delta.
    alpha = DEFAULT_BAUMGARTE_RATE
    baumgarte = np.abs(big + alpha) < 1e-2 * alpha
    A = lin.A()
    split = math.sqrt(A.shape[0] * np.finfo(float).eps * np.linalg.norm(A) * alpha) / alpha
    rest = _match(rest, big[baumgarte], split)
    _match(rest, big[~baumgarte], 1e-7)


# --- power balance with friction and the torque lag --------------------------


class _Supply(LeafSystem):
    """p = tau_plant^T thetadot (W) from the torque reaching the plant and its state."""

    def __init__(self, n):
        super().__init__()
        self._n = n
        self.DeclareVectorInputPort("tau", 6)
        self.DeclareVectorInputPort("state", 2 * n)
        self.DeclareVectorOutputPort("power", 1, self._calc)

    def _calc(self, context, out: BasicVector):
        tau = self.get_input_port(0).Eval(context)
        x = self.get_input_port(1).Eval(context)
        out.SetFromVector([tau @ x[self._n:self._n + 6]])


def test_power_balance_with_friction_and_torque_lag(rig_params):
    """E(T) - E(0) = int tau_plant^T thetadot dt, tau_plant = lagged command + friction (no modal damping)."""
    act = Actuators(torque_loop_bandwidth=20.0, viscous_friction=(0.05, 0.08, 0.02, 0.02, 0.1, 0.05),
                    coulomb_friction=(0.1, 0.05, 0.02, 0.02, 0.1, 0.1), coulomb_velocity_scale=0.05)
    rig = build_rig(_with(rig_params, actuators=act), modes_per_link=2, basis="legendre")
    b = DiagramBuilder()
    plant = add_plant(b, rig, "truth")
    a = actuation_of(plant)
    assert a.actuators is not None and a.friction is not None and a.adder is not None
    src = b.AddSystem(ConstantVectorSource(np.array([0.6, -0.4, 0.25, 0.15, -0.5, 0.35])))
    b.Connect(src.get_output_port(), tau_input(plant))
    sup = b.AddSystem(_Supply(rig.n))
    b.Connect(a.tau, sup.get_input_port(0))
    b.Connect(plant.GetOutputPort("state"), sup.get_input_port(1))
    work = b.AddSystem(Integrator(1))
    b.Connect(sup.get_output_port(0), work.get_input_port(0))
    fsup = b.AddSystem(_Supply(rig.n))  # the friction's share
    b.Connect(a.friction.GetOutputPort("tau"), fsup.get_input_port(0))
    b.Connect(plant.GetOutputPort("state"), fsup.get_input_port(1))
    fwork = b.AddSystem(Integrator(1))
    b.Connect(fsup.get_output_port(0), fwork.get_input_port(0))
    d = b.Build()
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    qed0 = np.zeros(rig.n_e)
    qed0[2] = 0.05
    plant.set_initial_pose(ctx, rig.reference_pose, q_e_dot=qed0)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=1e-3), sim)
    pc = plant.GetMyContextFromRoot(ctx)
    E0 = plant.GetOutputPort("energy").Eval(pc)[0]
    sim.AdvanceTo(0.3)
    E1 = plant.GetOutputPort("energy").Eval(pc)[0]
    W = work.get_output_port(0).Eval(work.GetMyContextFromRoot(ctx))[0]
    Wf = fwork.get_output_port(0).Eval(fwork.GetMyContextFromRoot(ctx))[0]
    dE = E1 - E0
    scale = max(E0, abs(dE), abs(W))
    # the friction's work is real and negative, and large against the tolerance
    assert Wf < -1e-2 * scale
    assert abs(dE) > 1e-2 * scale
    assert abs(dE - W) < 1e-5 * scale, (dE, W, Wf)


# --- defaults off ------------------------------------------------------------


def _old_model_text():
    """models/testbed.yaml without the new keys: the model file as it was before them."""
    keep, in_block = [], False
    for line in default_rig_path().read_text(encoding="utf-8").splitlines():
        if line.startswith("actuators:"):
            in_block = True
            continue
        if in_block and line.startswith(" "):
            continue
        in_block = False
        if line.strip().split(":")[0] in ("gauge_filter_cutoff", "gauge_filter_order", "gauge_filter_damping",
                                          "adc_bits", "adc_range", "encoder_rate_filter_cutoff",
                                          "strain_rate_filter_cutoff"):
            continue
        keep.append(line)
    text = "\n".join(keep) + "\n"
    for key in ("actuators:", "gauge_filter", "adc_", "rate_filter"):
        assert all(line.lstrip().startswith("#") for line in text.splitlines() if key in line), key
    return text


def test_defaults_are_off_and_add_nothing(rig_params):
    """The model file's defaults equal the schema's (all off) and add no system to any diagram."""
    old = load_rig_from_string(_old_model_text())
    assert old == rig_params
    assert rig_params.actuators == Actuators()
    s = rig_params.sensors
    assert s.gauge_filter_cutoff is None and s.adc_bits is None and s.encoder_rate_filter_cutoff is None
    rig = build_rig(rig_params, modes_per_link=2, basis="legendre")
    b = DiagramBuilder()
    p = add_plant(b, rig, "truth")
    assert tau_input(p) is not None and tau_input(p).get_name() == "tau"
    assert b.GetSystems() == [p]


def test_defaults_off_leave_a_short_line_run_bit_identical(rig_params):
    """L1 (sampled sensors, noise) for 0.05 s: the default model and the model file without the new keys agree bit for bit."""
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

    from drake_flexloop.experiments.scenario import PlantStepperConfig

    # the continuous truth plant behind the torque hold (the file's discrete plant is checked apart)
    sc = dataclasses.replace(apply_overrides(load_scenario("x_translation_c050"), duration=0.05, plant="truth"),
                    plant_stepper=PlantStepperConfig(time_step=0.0))
    runs = []
    for params in (rig_params, load_rig_from_string(_old_model_text())):
        rig = build_rig(params, modes_per_link=sc.modes_per_link, basis=sc.basis)
        built = build_scenario(sc, rig=rig)
        names = sorted(s.get_name() for s in built.diagram.GetSystems())
        assert not {"actuators", "joint_friction", "joint_torque", "gauge_filter"} & set(names)
        # today's states: the plant's continuous ones, the sensors' 24 samples and the torque hold's 6
        ctx = built.diagram.CreateDefaultContext()
        assert ctx.num_continuous_states() == 2 * rig.n
        assert built.sensors.CreateDefaultContext().get_discrete_state_vector().size() == 24
        runs.append(run_scenario(sc, built=built))
    a, b = runs
    np.testing.assert_array_equal(a.t, b.t)
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert np.abs(a["tau"]).max() > 0.0


# --- validation and the fixed-step check --------------------------------------


@pytest.mark.parametrize("block, field, value, match", [
    ("actuators", "torque_loop_bandwidth", -1.0, r"actuators.torque_loop_bandwidth = -1.0 is out of range"),
    ("actuators", "torque_limit", [1.0, 1.0, 0.0, 1.0, 1.0, 1.0], r"actuators.torque_limit\[2\] = 0.0 is out of range"),
    ("actuators", "viscous_friction", [0.0, -0.1, 0.0, 0.0, 0.0, 0.0], r"actuators.viscous_friction\[1\]"),
    ("actuators", "coulomb_velocity_scale", 0.0, r"actuators.coulomb_velocity_scale = 0.0"),
    ("sensors", "gauge_filter_order", 3, r"sensors.gauge_filter_order = 3"),
    ("sensors", "gauge_filter_cutoff", "200", r"sensors.gauge_filter_cutoff = '200' \(str\) has the wrong type"),
    ("sensors", "adc_bits", 12, r"sensors.adc_bits = 12 and sensors.adc_range = None"),
    ("sensors", "encoder_rate_filter_cutoff", 0.0, r"sensors.encoder_rate_filter_cutoff = 0.0"),
    ("sensors", "strain_rate_filter_cutoff", -5.0, r"sensors.strain_rate_filter_cutoff = -5.0"),
])
def test_model_file_fields_are_validated_by_name(block, field, value, match):
    text = default_rig_path().read_text(encoding="utf-8")
    lines = text.splitlines()
    start = lines.index(f"{block}:")
    for i in range(start + 1, len(lines)):
        if lines[i].strip().startswith(f"{field}:"):
            lines[i] = f"  {field}: {value!r}".replace("'", '"') if isinstance(value, str) else f"  {field}: {value}"
            break
    else:
        raise AssertionError(field)
    with pytest.raises(ValueError, match=match):
        load_rig_from_string("\n".join(lines) + "\n")


def test_fixed_step_refuses_a_torque_lag_it_cannot_integrate(rig_params):
    """RK3 at the 1 ms sensor step is unstable for a 1 kHz lag (|R(-2 pi 1000 h)| > 1); 100 Hz is fine."""
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import apply_overrides, check_fixed_step_filters

    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth")
    assert not sc.integrator.use_error_control and sc.integrator.max_step_size == 1e-3
    fast = build_rig(_with(rig_params, actuators=Actuators(torque_loop_bandwidth=1000.0)), modes_per_link=2)
    with pytest.raises(ValueError, match=r"integrator.max_step_size = 0.001 s is unstable.*torque_loop_bandwidth"):
        check_fixed_step_filters(sc, fast)
    check_fixed_step_filters(sc, build_rig(_with(rig_params, actuators=Actuators(torque_loop_bandwidth=100.0)),
                                           modes_per_link=2))
    check_fixed_step_filters(sc, build_rig(_with(rig_params, gauge_filter_cutoff=200.0), modes_per_link=2))


def test_closed_loop_models_the_torque_lag(rig_params):
    """The linear closed loop: the torque lag is in the linearised plant (its 6 states), and Drake's whole diagram agrees.

    (The gauge and rate filters are in the linear loop too: tests/analysis/test_closed_loop_filters.py.)
    """
    from drake_flexloop.analysis.closed_loop import closed_loop

    lagged = build_rig(_with(rig_params, actuators=Actuators(torque_loop_bandwidth=300.0)), modes_per_link=2,
                       basis="legendre")
    lp = linearize_plant(lagged)
    res = closed_loop(lp, mu=0.8, C1=0.5, whole_diagram=True)
    assert res.n_states == 2 * lagged.n + 6
    assert res.cross_check["max_rel_diff"] < 1e-8  # Drake's whole diagram with the lag = A_p + B_p K C_y
