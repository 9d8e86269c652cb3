"""Tests of SensorModel and IdealSensors (Section 6 sensors; docs/model.md section 5)."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.analysis import Simulator, Simulator_
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, Integrator, LogVectorOutput

from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.sensor_model import (
    IdealSensors,
    SensorModel,
    add_ideal_sensors,
    add_sensor_model,
    gauge_strain_matrix,
)

N_MODES = 2
# Joint angles (rad) and elastic coordinates (m) of a deflected rig; the
# angles are chosen away from encoder rounding boundaries (checked below).
THETA0 = np.array([0.3, 1.2, -0.7, 2.1, -1.4, 0.9])
Q_E0 = np.array([2e-3, -1e-3, 1.5e-3, 5e-4, -3e-3, 1e-3, 2.5e-3, -8e-4])
OMEGA = np.array([0.5, -0.3, 0.8, -1.1, 0.2, 0.6])  # rad/s, ramp rates
Q_E_RATE = np.array([1e-2, -2e-2, 5e-3, 1e-2, -1e-2, 3e-3, 2e-2, -5e-3])  # m/s


@pytest.fixture(scope="module")
def rig(rig_params):
    return build_rig(rig_params, modes_per_link=N_MODES)


@pytest.fixture(scope="module")
def sensors(rig):
    return rig.params.sensors


def expected_strain(rig, sensors, q_e):
    """h v_k''(x_g) for the gauges of links 4 and 5, computed link by link."""
    h = sensors.gauge_distance_from_neutral_axis
    N = rig.N
    out = []
    for slot, positions in ((2, sensors.gauge_positions_link4), (3, sensors.gauge_positions_link5)):
        q_k = q_e[slot * N:(slot + 1) * N]
        out.append(h * (rig.bases[slot].curvatures(np.array(positions)) @ q_k))
    return np.concatenate(out)


def quantise(theta, counts):
    delta = 2 * math.pi / counts
    return np.round(theta / delta) * delta


def fixed_input_system(rig, sensors, theta, q_e, noise=False, seed=0):
    system = SensorModel(rig, sensors, noise=noise, seed=seed)
    context = system.CreateDefaultContext()
    system.GetInputPort("theta").FixValue(context, theta)
    system.GetInputPort("q_e").FixValue(context, q_e)
    return system, context


def outputs(system, context):
    return {name: system.GetOutputPort(name).Eval(context).copy()
            for name in ("theta", "theta_dot", "strain", "strain_rate")}


def ramp_diagram(rig, sensors, noise=False, seed=0, log_period=None):
    """theta = THETA0 + OMEGA t and q_e = Q_E0 + Q_E_RATE t into a SensorModel."""
    builder = DiagramBuilder()
    th_rate = builder.AddSystem(ConstantVectorSource(OMEGA))
    th_int = builder.AddSystem(Integrator(6))
    q_rate = builder.AddSystem(ConstantVectorSource(Q_E_RATE))
    q_int = builder.AddSystem(Integrator(rig.n_e))
    builder.Connect(th_rate.get_output_port(), th_int.get_input_port())
    builder.Connect(q_rate.get_output_port(), q_int.get_input_port())
    sensor = add_sensor_model(builder, rig, sensors, seed=seed, noise=noise)
    builder.Connect(th_int.get_output_port(), sensor.GetInputPort("theta"))
    builder.Connect(q_int.get_output_port(), sensor.GetInputPort("q_e"))
    loggers = {}
    if log_period is not None:
        for name in ("theta", "strain"):
            loggers[name] = LogVectorOutput(sensor.GetOutputPort(name), builder, log_period)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    th_int.set_integral_value(th_int.GetMyContextFromRoot(context), THETA0)
    q_int.set_integral_value(q_int.GetMyContextFromRoot(context), Q_E0)
    return diagram, context, sensor, loggers


def test_quantisation_step_is_two_pi_over_counts(rig, sensors):
    """The encoder step is 2 pi / counts, and readings jump by one step at half-step boundaries."""
    counts = sensors.encoder_counts_per_rev
    delta = 2 * math.pi / counts
    system, context = fixed_input_system(rig, sensors, np.zeros(6), np.zeros(rig.n_e))
    assert system.quantisation_step == delta
    j = np.array([0, 1, -3, 100, -2047, 2048])
    for frac, step in ((0.49, 0), (0.51, 1)):
        system.GetInputPort("theta").FixValue(context, (j + frac) * delta)
        simulator = Simulator(system, context)
        simulator.AdvanceTo(1.5 * system.sample_period)
        # round-to-nearest of (j + frac) delta: j below half a step, j + 1 above;
        # tolerance: one rounding of the product (j + step) * delta.
        np.testing.assert_allclose(system.GetOutputPort("theta").Eval(context), (j + step) * delta,
                                   rtol=0, atol=1e-12)
    # A fine sweep of one input reads as a staircase of steps exactly delta apart.
    readings = []
    for x in np.linspace(0.0, 10.0 * delta, 201):
        system.GetInputPort("theta").FixValue(context, np.full(6, x))
        simulator = Simulator(system, context)
        simulator.AdvanceTo(1.5 * system.sample_period)
        readings.append(system.GetOutputPort("theta").Eval(context)[0])
    levels = np.unique(readings)
    np.testing.assert_allclose(np.diff(levels), delta, rtol=1e-12)
    assert len(levels) == 11


def test_fixed_inputs_read_quantised_angles_and_exact_strains(rig, sensors):
    """With fixed inputs and no noise, after k periods theta = round(theta/delta) delta, strain = h v''(x_g), rates 0."""
    system, context = fixed_input_system(rig, sensors, THETA0, Q_E0)
    simulator = Simulator(system, context)
    T = system.sample_period
    for k in (1, 2, 5):
        simulator.AdvanceTo((k + 0.5) * T)
        y = outputs(system, context)
        # Same formula as the sensor: bit-identical.
        np.testing.assert_array_equal(y["theta"], quantise(THETA0, sensors.encoder_counts_per_rev))
        # Link-by-link h psi''(x_g) . q_k against the sensor's one (6, 8)
        # product: the sums differ only in rounding (|strain| ~ 1e-5).
        np.testing.assert_allclose(y["strain"], expected_strain(rig, sensors, Q_E0), rtol=1e-13, atol=0)
        np.testing.assert_array_equal(y["theta_dot"], np.zeros(6))
        np.testing.assert_array_equal(y["strain_rate"], np.zeros(6))


def test_strain_is_plus_h_times_curvature(rig, sensors):
    """The gauge matrix gives eps = +h v''(x_g) (the documented sign), link 4's gauges first."""
    S = gauge_strain_matrix(rig, sensors)
    h = sensors.gauge_distance_from_neutral_axis
    N = rig.N
    q = np.zeros(rig.n_e)
    q[2 * N] = 1e-3  # first mode of link 4 only
    x4 = np.array(sensors.gauge_positions_link4)
    np.testing.assert_allclose(S @ q, np.concatenate([h * 1e-3 * rig.bases[2].curvatures(x4)[:, 0], np.zeros(3)]),
                               rtol=1e-15, atol=0)
    # Clamped-free mode 1 curves the same way along the whole link, like psi(l) > 0.
    assert np.all(S[:3, 2 * N] > 0) and rig.bases[2].tip_values()[0] > 0


def test_first_sample_is_taken_at_initialisation_with_zero_rate(rig, sensors):
    """Simulator initialisation takes sample 0 from the initial inputs and sets the rates to zero."""
    diagram, context, sensor, _ = ramp_diagram(rig, sensors)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    sc = sensor.GetMyContextFromRoot(context)
    y = outputs(sensor, sc)
    np.testing.assert_array_equal(y["theta"], quantise(THETA0, sensors.encoder_counts_per_rev))
    np.testing.assert_allclose(y["strain"], expected_strain(rig, sensors, Q_E0), rtol=1e-13, atol=0)
    np.testing.assert_array_equal(y["theta_dot"], np.zeros(6))
    np.testing.assert_array_equal(y["strain_rate"], np.zeros(6))


def test_ramp_rates_are_differences_over_one_period(rig, sensors):
    """On a ramp, sample k holds the quantised theta(kT) and S q_e(kT), and the rates are one-period differences."""
    diagram, context, sensor, _ = ramp_diagram(rig, sensors)
    simulator = Simulator(diagram, context)
    sc = sensor.GetMyContextFromRoot(context)
    T = sensor.sample_period
    counts = sensors.encoder_counts_per_rev
    delta = 2 * math.pi / counts
    for k in range(1, 8):
        simulator.AdvanceTo((k + 0.5) * T)
        theta_k = THETA0 + OMEGA * k * T
        theta_prev = THETA0 + OMEGA * (k - 1) * T
        # Precondition: no angle within 1e-6 of a step (1.5e-9 rad) of a
        # rounding boundary, so the integrator's rounding (~1e-15 rad) cannot
        # flip a reading.
        for th in (theta_k, theta_prev):
            assert np.all(np.abs(np.abs(th / delta - np.round(th / delta)) - 0.5) > 1e-6)
        y = outputs(sensor, sc)
        np.testing.assert_array_equal(y["theta"], quantise(theta_k, counts))
        np.testing.assert_allclose(y["theta_dot"], (quantise(theta_k, counts) - quantise(theta_prev, counts)) / T,
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(y["strain"], expected_strain(rig, sensors, Q_E0 + Q_E_RATE * k * T),
                                   rtol=1e-12, atol=0)
        # The strain is linear in time, so its one-period difference is exactly
        # S q_e_dot; differencing strains of size 1e-5 amplifies their rounding
        # (~1e-21) by 1/T = 1e3, far below rtol 1e-9 of |strain_rate| ~ 1e-4 /s.
        np.testing.assert_allclose(y["strain_rate"], expected_strain(rig, sensors, Q_E_RATE), rtol=1e-9, atol=0)


def test_sample_and_hold_is_piecewise_constant(rig, sensors):
    """Between sample times the outputs hold the last sample, and they change at each sample time."""
    T = sensors.sample_period
    diagram, context, sensor, loggers = ramp_diagram(rig, sensors, log_period=T / 4)
    simulator = Simulator(diagram, context)
    n_periods = 12
    simulator.AdvanceTo(n_periods * T)
    counts = sensors.encoder_counts_per_rev
    for name in ("theta", "strain"):
        log = loggers[name].FindLog(context)
        n = np.round(log.sample_times() / (T / 4)).astype(int)
        data = log.data()
        interior = n % 4 != 0  # skip log times that coincide with sample times
        by_period = {}
        for col in np.flatnonzero(interior):
            by_period.setdefault(n[col] // 4, []).append(data[:, col])
        assert sorted(by_period) == list(range(n_periods))
        held = []
        for k in range(n_periods):
            values = np.array(by_period[k])
            assert len(values) == 3
            np.testing.assert_array_equal(values, np.broadcast_to(values[0], values.shape))
            held.append(values[0])
            if name == "theta":
                np.testing.assert_array_equal(values[0], quantise(THETA0 + OMEGA * k * T, counts))
            else:
                np.testing.assert_allclose(values[0], expected_strain(rig, sensors, Q_E0 + Q_E_RATE * k * T),
                                           rtol=1e-12, atol=0)
        # The strains ramp, so every sample differs from the one before.
        if name == "strain":
            assert np.all(np.any(np.diff(np.array(held), axis=0) != 0, axis=1))


def test_same_seed_gives_identical_logs_and_a_different_seed_does_not(rig, sensors):
    """Two diagrams with the same seed log bit-identical noisy strains; another seed, set at build or in the context, logs others."""

    def run(seed, context_seed=None):
        diagram, context, sensor, loggers = ramp_diagram(rig, sensors, noise=True, seed=seed,
                                                         log_period=sensors.sample_period)
        if context_seed is not None:
            sensor.set_seed(sensor.GetMyMutableContextFromRoot(context), context_seed)
        Simulator(diagram, context).AdvanceTo(50 * sensors.sample_period)
        return loggers["strain"].FindLog(context).data().copy()

    a = run(7)
    b = run(7)
    c = run(8)
    d = run(7, context_seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.any(a[:, 1:] == c[:, 1:]), "different seeds must give different noise in every sample"
    np.testing.assert_array_equal(c, d)


def test_noise_std_matches_parameter(rig, sensors):
    """The strain noise has zero mean, the parameter's std and no correlation across samples or channels."""
    std = sensors.strain_noise_std
    system, context = fixed_input_system(rig, sensors, THETA0, Q_E0, noise=True, seed=11)
    assert system.noise_std == std
    simulator = Simulator(system, context)
    T = system.sample_period
    n = 5000
    clean = expected_strain(rig, sensors, Q_E0)
    w = np.empty((n, 6))
    for k in range(n):
        simulator.AdvanceTo((k + 1.5) * T)
        w[k] = (system.GetOutputPort("strain").Eval(context) - clean) / std
        # The encoders are not noisy.
        assert np.array_equal(system.GetOutputPort("theta").Eval(context), quantise(THETA0, sensors.encoder_counts_per_rev))
    # 6 channels x 5000 samples = 30000 unit normals: the sample std has a
    # relative standard error 1/sqrt(2 * 30000) = 0.41 %, so 2 % is about 5
    # standard errors; per channel (5000 samples, 1 %) we allow 5 %.
    assert abs(w.std() - 1.0) < 0.02
    assert np.all(np.abs(w.std(axis=0) - 1.0) < 0.05)
    # Means: standard error 1/sqrt(5000) = 0.014 per channel; allow 5 of them.
    assert np.all(np.abs(w.mean(axis=0)) < 5 / math.sqrt(n))
    # Independence: lag-1 and cross-channel correlations have standard error
    # about 1/sqrt(n) = 0.014; allow 5 of them.
    # Lag 1 across all channel pairs: catches overlapping generator streams
    # of consecutive samples (one sample's later draws reused by the next).
    lag1 = np.corrcoef(w[:-1].T, w[1:].T)[:6, 6:]
    assert np.all(np.abs(lag1) < 5 / math.sqrt(n))
    cross = np.corrcoef(w.T) - np.eye(6)
    assert np.all(np.abs(cross) < 5 / math.sqrt(n))


def test_noise_off_keeps_sampling(rig, sensors):
    """With noise off the strains are exact, and the outputs still hold between samples."""
    system, context = fixed_input_system(rig, sensors, THETA0, Q_E0, noise=False)
    assert system.noise_std == 0.0
    simulator = Simulator(system, context)
    T = system.sample_period
    simulator.AdvanceTo(2.5 * T)
    before = system.GetOutputPort("strain").Eval(context).copy()
    # A new input is not seen until the next sample time.
    system.GetInputPort("q_e").FixValue(context, 2 * Q_E0)
    simulator.AdvanceTo(2.9 * T)
    np.testing.assert_array_equal(system.GetOutputPort("strain").Eval(context), before)
    simulator.AdvanceTo(3.5 * T)
    np.testing.assert_allclose(system.GetOutputPort("strain").Eval(context), 2 * before, rtol=1e-14, atol=0)
    np.testing.assert_allclose(system.GetOutputPort("strain_rate").Eval(context), before / T, rtol=1e-12, atol=0)


def test_sensor_model_converts_to_autodiff_and_passes_gradients(rig, sensors):
    """SensorModel converts to AutoDiffXd; its samples carry the inputs' gradients through quantisation."""
    system = SensorModel(rig, sensors, noise=False).ToAutoDiffXd()
    context = system.CreateDefaultContext()
    u = InitializeAutoDiff(np.concatenate([THETA0, Q_E0])).ravel()
    system.GetInputPort("theta").FixValue(context, u[:6])
    system.GetInputPort("q_e").FixValue(context, u[6:])
    simulator = Simulator_[AutoDiffXd](system, context)
    simulator.AdvanceTo(2.5 * sensors.sample_period)
    theta = system.GetOutputPort("theta").Eval(context)
    strain = system.GetOutputPort("strain").Eval(context)
    np.testing.assert_array_equal(ExtractValue(theta).ravel(), quantise(THETA0, sensors.encoder_counts_per_rev))
    np.testing.assert_array_equal(ExtractGradient(theta), np.eye(6, 6 + rig.n_e))
    S = gauge_strain_matrix(rig, sensors)
    np.testing.assert_allclose(ExtractValue(strain).ravel(), S @ Q_E0, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(ExtractGradient(strain), np.hstack([np.zeros((6, 6)), S]))


def test_ideal_sensors_are_exact_and_convert_to_autodiff(rig, sensors):
    """IdealSensors pass theta and theta_dot through and give S q_e, S q_e_dot exactly, in float and AutoDiffXd."""
    theta_dot = OMEGA
    float_system = IdealSensors(rig, sensors)
    system = float_system.ToAutoDiffXd()
    context = system.CreateDefaultContext()
    u = InitializeAutoDiff(np.concatenate([THETA0, theta_dot, Q_E0, Q_E_RATE])).ravel()
    sizes = (6, 6, rig.n_e, rig.n_e)
    offsets = np.cumsum((0,) + sizes)
    for i, name in enumerate(("theta", "theta_dot", "q_e", "q_e_dot")):
        system.GetInputPort(name).FixValue(context, u[offsets[i]:offsets[i + 1]])
    n_u = offsets[-1]
    S = gauge_strain_matrix(rig, sensors)

    def block(col0, M):
        G = np.zeros((M.shape[0], n_u))
        G[:, col0:col0 + M.shape[1]] = M
        return G

    expected = {
        "theta": (THETA0, block(0, np.eye(6))),
        "theta_dot": (theta_dot, block(6, np.eye(6))),
        "strain": (expected_strain(rig, sensors, Q_E0), block(12, S)),
        "strain_rate": (expected_strain(rig, sensors, Q_E_RATE), block(12 + rig.n_e, S)),
    }
    for name, (value, gradient) in expected.items():
        y = system.GetOutputPort(name).Eval(context)
        np.testing.assert_allclose(ExtractValue(y).ravel(), value, rtol=1e-13, atol=0)
        np.testing.assert_array_equal(ExtractGradient(y), gradient)
    # Each output depends on its own input only.
    assert float_system.HasDirectFeedthrough(float_system.GetInputPort("q_e").get_index(),
                                             float_system.GetOutputPort("strain").get_index())
    assert not float_system.HasDirectFeedthrough(float_system.GetInputPort("q_e").get_index(),
                                                 float_system.GetOutputPort("strain_rate").get_index())
    builder = DiagramBuilder()
    assert add_ideal_sensors(builder, rig, sensors).get_name() == "sensors"


def test_sensor_model_has_no_direct_feedthrough(rig, sensors):
    """SensorModel outputs depend on its discrete state only, so it never closes an algebraic loop."""
    system = SensorModel(rig, sensors)
    assert not system.HasAnyDirectFeedthrough()


def test_bad_parameters_raise(rig, sensors):
    """Bad seeds and sensor parameters raise ValueError naming the field and its valid range."""
    with pytest.raises(ValueError, match=r"seed = -1 is out of range; valid: an integer in \[0, 2\^53\)"):
        SensorModel(rig, sensors, seed=-1)
    with pytest.raises(ValueError, match=r"seed = 1.5"):
        SensorModel(rig, sensors, seed=1.5)
    with pytest.raises(ValueError, match=r"sensors.sample_period = 0.0 is out of range"):
        SensorModel(rig, dataclasses.replace(sensors, sample_period=0.0))
    with pytest.raises(ValueError, match=r"sensors.encoder_counts_per_rev = 0 is out of range"):
        SensorModel(rig, dataclasses.replace(sensors, encoder_counts_per_rev=0))
    system, context = fixed_input_system(rig, sensors, THETA0, Q_E0)
    with pytest.raises(ValueError, match="seed"):
        system.set_seed(context, 2**53)
    system.set_seed(context, 2**53 - 1)
    assert system.get_seed(context) == 2**53 - 1


# --- one sample against its closed form (docs/model.md sections 5, 17, 18) -------------------------------


def _philox_normals(seed, k):
    """w_k of the module docstring: six standard normals of Philox(key=seed), counter word 1 = k."""
    return np.random.Generator(np.random.Philox(key=seed, counter=[0, k, 0, 0])).standard_normal(6)


@pytest.mark.parametrize("scalar", ["float", "autodiff"])
@pytest.mark.parametrize("strain_input", [False, True])
def test_one_sample_is_its_closed_form_with_every_part_on(rig_params, scalar, strain_input):
    """One periodic sample with the noise, a 12-bit ADC that clips some strains, and both 50 Hz rate filters,
    from a random state: the encoder reading is a multiple of delta within delta / 2 of theta, the strain
    reading a multiple of the ADC step within step / 2 of S q_e + std w_k (w_k from the Philox stream itself)
    or the range when beyond it, the previous samples shift, and each filter is r_k = a r_{k-1} + (1 - a)
    (p_k - p_{k-1}) / T. AutoDiffXd: the same values, and the derivatives of the closed form: identity through
    the encoder, S (or I) through an unclipped strain, zero through a clipped one, a and (1 - a) / T through
    the filters."""
    from drake_flexloop.model.rig_validation import validate_rig

    R = 2e-4
    params = validate_rig(dataclasses.replace(rig_params, sensors=dataclasses.replace(
        rig_params.sensors, adc_bits=12, adc_range=R, encoder_rate_filter_cutoff=50.0,
        strain_rate_filter_cutoff=50.0)))
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    sm = SensorModel(rig, noise=True, seed=7, strain_input=strain_input)
    system = sm if scalar == "float" else sm.ToAutoDiffXd()
    T, delta, std = sm.sample_period, sm.quantisation_step, sm.noise_std
    step = 2 * R / 2**12
    a = b = math.exp(-2 * math.pi * 50.0 * T)
    S = sm.strain_matrix
    n_in = 6 if strain_input else rig.n_e
    G = np.eye(6) if strain_input else S  # d strain / d input
    rng = np.random.default_rng(15)
    clipped = inside = 0
    for k in (1, 2, 17):
        theta = rng.normal(0, 1.0, 6)
        u = rng.normal(0, 3e-4 if strain_input else 3e-4 / np.abs(S).max(), n_in)
        x0 = np.concatenate([rng.normal(0, 1e-3, 24), rng.normal(0, 1.0, 12)])
        ctx = system.CreateDefaultContext()
        nz = 36 + 6 + n_in  # derivatives: state, theta, input
        if scalar == "float":
            ctx.SetTime(k * T)
            ctx.SetDiscreteState(x0)
            system.GetInputPort("theta").FixValue(ctx, theta)
            system.GetInputPort("strain" if strain_input else "q_e").FixValue(ctx, u)
        else:
            z = InitializeAutoDiff(np.concatenate([x0, theta, u])).ravel()
            ctx.SetTime(AutoDiffXd(k * T))
            ctx.SetDiscreteState(z[:36])
            system.GetInputPort("theta").FixValue(ctx, z[36:42])
            system.GetInputPort("strain" if strain_input else "q_e").FixValue(ctx, z[42:])
        new = system.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().CopyToVector()
        val = new if scalar == "float" else np.array([v.value() for v in new])
        # encoders: a whole number of counts, the nearest one
        counts = val[0:6] / delta
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        assert np.all(np.abs(val[0:6] - theta) <= 0.5 * delta * (1 + 1e-12))
        # strains: the ADC's nearest step of the noisy strain, or the range
        e = (u if strain_input else S @ u) + std * _philox_normals(7, k)
        over = np.abs(e) > R
        np.testing.assert_allclose(val[6:12][over], np.sign(e[over]) * R, rtol=1e-12)
        assert np.all(np.abs(val[6:12][~over] - e[~over]) <= 0.5 * step * (1 + 1e-9))
        steps = val[6:12] / step
        np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-6)
        clipped += int(over.sum())
        inside += int((~over).sum())
        # the shift and the filters
        np.testing.assert_array_equal(val[12:24], x0[0:12])
        np.testing.assert_allclose(val[24:30], a * x0[24:30] + (1 - a) * (val[0:6] - x0[0:6]) / T, rtol=1e-12)
        np.testing.assert_allclose(val[30:36], b * x0[30:36] + (1 - b) * (val[6:12] - x0[6:12]) / T, rtol=1e-12)
        if scalar == "float":
            continue
        D = np.zeros((36, nz))
        for i, v in enumerate(new):
            d = v.derivatives()
            D[i, :len(d)] = d
        want = np.zeros((36, nz))
        want[0:6, 36:42] = np.eye(6)
        want[6:12, 42:] = G * (~over)[:, None]
        want[12:24, 0:12] = np.eye(12)
        for j, (c, rows) in enumerate(((a, np.s_[24:30]), (b, np.s_[30:36]))):
            want[rows, 24 + 6 * j:30 + 6 * j] = c * np.eye(6)
            want[rows] += (1 - c) / T * (want[6 * j:6 * j + 6] - np.eye(6, nz, 6 * j))
        np.testing.assert_allclose(D, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    assert clipped and inside  # the ADC's clipping and its rounding were both exercised


def test_sampled_sensor_maps_are_the_sensors_linear_part():
    """The linear maps of one sample (no quantisation, noise or ADC): the state shifts, a filtered channel's
    response to a unit step in its sample at k = 1 is (1 - a) a^(k-1) / T at the samples (r_k of the
    filter), an unfiltered channel's rate reading 1 / T once, then 0."""
    from drake_flexloop.systems.sensor_model import sampled_sensor_maps

    T, a, b, q = 1e-3, 0.7, 0.4, 14
    As, Bs, Cs = sampled_sensor_maps(q, T, a, b)
    ns = 2 * q + 12
    assert As.shape == (ns, ns) and Bs.shape == (ns, q) and Cs.shape == (2 * q, ns)
    s = np.zeros(ns)
    for k in range(1, 8):
        s = As @ s + Bs @ np.ones(q)  # p_k = 1 for k >= 1, p_0 = 0
        y = Cs @ s
        np.testing.assert_array_equal(y[:q], np.ones(q))
        np.testing.assert_allclose(y[q:q + 6], (1 - a) * a ** (k - 1) / T, rtol=1e-13)
        np.testing.assert_allclose(y[q + 6:q + 12], (1 - b) * b ** (k - 1) / T, rtol=1e-13)
        np.testing.assert_allclose(y[q + 12:], (1.0 / T if k == 1 else 0.0), rtol=1e-13, atol=0)
    # no filters: the state is [p_k, p_{k-1}] and the rates (p_k - p_{k-1}) / T
    As, Bs, Cs = sampled_sensor_maps(q, T)
    np.testing.assert_array_equal(As, np.block([[np.zeros((q, q)), np.zeros((q, q))], [np.eye(q), np.zeros((q, q))]]))
    np.testing.assert_array_equal(Bs, np.vstack([np.eye(q), np.zeros((q, q))]))
    np.testing.assert_allclose(Cs, np.block([[np.eye(q), np.zeros((q, q))], [np.eye(q) / T, -np.eye(q) / T]]),
                               rtol=1e-15)
    with pytest.raises(ValueError, match="n_channels"):
        sampled_sensor_maps(10, T, None, b)


def test_parameters_hold_what_the_kernels_run_with(rig, sensors):
    """SensorModel.parameters: the kernel's arguments in order, the state size, S (read-only), the input, the seed."""
    sm = SensorModel(rig, sensors, noise=True, seed=11)
    p = sm.parameters
    assert p.kernel_args == sm._kernel_args and p.kernel_args[1] == sm.quantisation_step
    assert p.period == sm.sample_period and p.std == sm.noise_std and p.seed == 11 and not p.strain_input
    assert p.n_state == sm.CreateDefaultContext().get_discrete_state_vector().size()
    np.testing.assert_array_equal(p.S, sm.strain_matrix)
    with pytest.raises(ValueError):
        p.S[0, 0] = 1.0
