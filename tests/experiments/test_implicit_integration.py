"""Implicit and explicit integration of the truth plant agree (issue 12: at N = 2 on S1 to 1e-7 m, and on L1).

* Drake's implicit integrators on the continuous plant: they form their
  Jacobian by forward differences of the float derivatives by default, so
  they use the compiled kernel and never the numpy AutoDiff path.
* The discrete truth plant (its compiled L-stable SDIRK stepper,
  docs/design.md "The truth plant's integration") against an accurate
  explicit integration of the continuous plant: on S1 (open loop) and on the
  sampled L1 loop made deterministic (noise off, 2^40-count encoders), where
  the discrete plant must reproduce the continuous plant behind the torque
  hold.
"""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_flexloop.experiments.scenario import PlantStepperConfig, load_scenario, resolve_model_path
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model.params import Actuators
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import load_rig
from drake_flexloop.systems.flexible_loop_plant import DiscreteFlexibleLoopPlant, FlexibleLoopPlant


def _continuous(sc, **integrator):
    return dataclasses.replace(sc, plant_stepper=PlantStepperConfig(time_step=0.0),
                               integrator=dataclasses.replace(sc.integrator, **integrator))


@pytest.fixture(scope="module")
def s1():
    return apply_overrides(load_scenario("s1_torque_pulse"), basis="legendre", modes_per_link=2)


@pytest.fixture(scope="module")
def s1_rk5(s1):
    """The continuous plant, runge_kutta5 at 1e-9: within 1e-9 m of the converged answer (benchmarks/bench_truth_cost.py)."""
    return run_scenario(_continuous(s1, scheme="runge_kutta5", accuracy=1e-9))


def test_radau3_agrees_with_rk3_on_s1_without_autodiff(s1, monkeypatch):
    """S1 at N = 2 (continuous plant): radau3 in fixed 1 ms steps is within 1e-7 m of RK3 (1e-4) at 2 s, with no AutoDiff evaluation.

    Earlier samples agree to 3e-7 m: there RK3 at 1e-4 is itself up to
    1.6e-7 m off the converged answer, radau3 at 1 ms within 1e-8 m.
    """
    rk3 = run_scenario(_continuous(s1)).summary["samples"]
    autodiff_calls = []
    original = dyn.forward_dynamics_lilly_orin

    def counting(rig, q, *args, **kwargs):
        if np.asarray(q).dtype == object:
            autodiff_calls.append(1)
        return original(rig, q, *args, **kwargs)

    monkeypatch.setattr(dyn, "forward_dynamics_lilly_orin", counting)
    res = run_scenario(_continuous(s1, scheme="radau3", max_step_size=1e-3, use_error_control=False)).summary
    assert res["samples"]["t"] == rk3["t"]
    diff = np.abs(np.array(res["samples"]["rho"]) - np.array(rk3["rho"]))
    assert diff[-1, :2].max() < 1e-7, diff  # t = 2 s
    assert diff[:, :2].max() < 3e-7, diff
    assert res["num_steps"] == 2000
    assert not autodiff_calls


def test_discrete_plant_agrees_with_rk5_on_s1(s1, s1_rk5):
    """S1 at N = 2: the discrete truth plant (5 ms steps, accuracy 1e-5) is within 1e-7 m and 1e-6 rad of RK5 at 1e-9.

    At the sample times (0.5 ... 2 s) and at every logged sample (5 ms). The
    bound is the issue's; the stepper's local error at 1e-5 is ~1e-10 m per
    substep over ~2000 substeps. A wrong Butcher coefficient (order 1),
    the torque sampled one step late (a 5 ms, 1 N m impulse error) or the
    held state off by one step each move the pose by far more.
    """
    sc = dataclasses.replace(s1, plant_stepper=PlantStepperConfig(time_step=0.005, accuracy=1e-5))
    res = run_scenario(sc)
    assert res.summary["plant_stepper"]["time_step_s"] == 0.005
    assert res.summary["samples"]["t"] == s1_rk5.summary["samples"]["t"]
    d = np.abs(np.array(res.summary["samples"]["rho"]) - np.array(s1_rk5.summary["samples"]["rho"]))
    assert d[:, :2].max() < 1e-7, d
    assert d[:, 2].max() < 1e-6, d
    assert res.t.shape == s1_rk5.t.shape and np.allclose(res.t, s1_rk5.t, atol=1e-12)
    dl = np.abs(res.signals["rho"] - s1_rk5.signals["rho"])
    assert dl[:, :2].max() < 1e-7, dl.max(axis=0)


def test_substeps_do_not_follow_the_fastest_mode(s1):
    """S1 from its file at N = 6 takes at most twice the substeps of N = 2 (the fastest mode: 78 Hz -> 2751 Hz).

    With the stiffness in the Newton iteration matrix the substep is set by
    the accuracy on the slow motion, whatever N. Without it the iterations
    diverge once (h gamma omega_max)^2 > 1, so the substeps must fall below
    1 / (gamma omega_max) = 1.3e-4 s at N = 6: more than 15000 of them in
    2 s, against about 1200 at N = 2.
    """
    counts = {N: run_scenario(apply_overrides(s1, modes_per_link=N)).summary["plant_stepper"] for N in (2, 6)}
    assert counts[6]["substeps"] <= 2 * counts[2]["substeps"], counts


def test_file_settings_stay_near_rk5_on_s1(s1, s1_rk5):
    """The S1 file's own stepper settings (5 ms, 5e-5) are within 1e-6 m of RK5 (the issue's target for the file at any N)."""
    res = run_scenario(s1)
    assert res.summary["plant_stepper"] is not None  # the file runs the discrete plant
    d = np.abs(np.array(res.summary["samples"]["rho"]) - np.array(s1_rk5.summary["samples"]["rho"]))
    assert d[:, :2].max() < 1e-6, d


@pytest.fixture(scope="module")
def fine_l1():
    """L1 on the truth plant, 1 s, sensors sampled at 1 ms but deterministic: noise off, 2^40 encoder counts."""
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", modes_per_link=2, noise=False,
                         duration=1.0)
    p = load_rig(resolve_model_path(sc))
    p = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, encoder_counts_per_rev=2**40))
    return sc, build_rig(p, modes_per_link=2, basis=sc.basis)


def test_discrete_plant_reproduces_the_held_continuous_loop(fine_l1):
    """Sampled L1 (deterministic): the discrete plant (accuracy 1e-5) and the continuous plant behind the torque hold agree to 1e-7 m.

    Both integrate the same sampled-data loop (the torque held over each
    1 ms sample, computed from the previous sample): the continuous plant by
    RK3 at 1e-9 with steps of at most 1 ms, the discrete one by its own
    stepper. The loop is stable, so local errors of 1e-5 (scaled) per
    substep do not grow. A discrete plant that read its torque one sample
    late (behind a second hold) differs by 5e-6 m at 0.1 s and 1.6e-4 m at 1 s.
    """
    sc, rig = fine_l1
    cont = _continuous(sc, scheme="runge_kutta3", accuracy=1e-9, use_error_control=True, max_step_size=1e-3)
    ref = run_scenario(cont, built=build_scenario(cont, rig=rig))
    disc = dataclasses.replace(sc, plant_stepper=PlantStepperConfig(time_step=1e-3, accuracy=1e-5))
    built = build_scenario(disc, rig=rig)
    assert built.hold is None  # the plant samples its own torque
    res = run_scenario(disc, built=built)
    d = np.abs(res.signals["rho"] - ref.signals["rho"])
    assert d[:, :2].max() < 1e-7, d.max(axis=0)
    assert np.abs(res.signals["q_e"] - ref.signals["q_e"]).max() < 1e-7


def test_discrete_plant_outputs_are_the_sample_and_hold():
    """Between updates the outputs hold x(t_k); at t_k+1 (before its update) they read the new state x(t_k+1)."""
    rig = build_rig(modes_per_link=2, basis="legendre")
    h = 0.005

    def sim_to(t_end):
        b = DiagramBuilder()
        plant = b.AddSystem(DiscreteFlexibleLoopPlant(rig, h, accuracy=1e-6))
        src = b.AddSystem(ConstantVectorSource(np.array([1.0, 0, 0, 0, 0, 0])))
        b.Connect(src.get_output_port(), plant.GetInputPort("tau"))
        d = b.Build()
        sim = Simulator(d)
        plant.set_initial_pose(sim.get_mutable_context(), rig.reference_pose)
        sim.AdvanceTo(t_end)
        pc = plant.GetMyContextFromRoot(sim.get_context())
        return plant.GetOutputPort("state").Eval(pc).copy()

    x_at_2h = sim_to(2 * h)
    x_mid = sim_to(2.5 * h)
    x_at_3h = sim_to(3 * h)
    np.testing.assert_array_equal(x_mid, x_at_2h)
    assert np.abs(x_at_3h - x_at_2h).max() > 1e-6


def test_discrete_plant_refuses_what_it_cannot_sample(s1, fine_l1):
    """Joint friction beside the plant, a time step other than the sample period, an off-grid pulse end."""
    p = load_rig(resolve_model_path(s1))
    rubbing = build_rig(dataclasses.replace(p, actuators=Actuators(viscous_friction=(0.1,) * 6)), modes_per_link=2,
                        basis="legendre")
    with pytest.raises(ValueError, match=r"actuators.viscous_friction = \(0.1, .* with the discrete truth plant"):
        build_scenario(s1, rig=rubbing)
    sc, rig = fine_l1
    with pytest.raises(ValueError, match=r"plant_stepper.time_step = 0.002 s with sampled sensors"):
        build_scenario(dataclasses.replace(sc, plant_stepper=PlantStepperConfig(time_step=0.002)), rig=rig)
    off = dataclasses.replace(s1, torque_pulse=dataclasses.replace(s1.torque_pulse, t_off=0.5012))
    with pytest.raises(ValueError, match=r"torque_pulse.t_off = 0.5012 s is off the discrete truth plant's time grid"):
        build_scenario(off)


def test_continuous_and_discrete_plants_share_the_outputs():
    """Both truth plants offer the same output ports (the plant interface of systems/assembly.py)."""
    rig = build_rig(modes_per_link=2, basis="legendre")
    a, b = FlexibleLoopPlant(rig), DiscreteFlexibleLoopPlant(rig, 0.001)
    names = lambda s: [s.get_output_port(i).get_name() for i in range(s.num_output_ports())]  # noqa: E731
    assert names(a) == names(b)
    assert [a.get_output_port(i).size() for i in range(a.num_output_ports())] == \
        [b.get_output_port(i).size() for i in range(b.num_output_ports())]


def _held_and_discrete(sc, rig, *, accuracy):
    """The sampled loop of ``sc`` on ``rig`` twice: the continuous plant behind the torque hold (RK3 at 1e-9,
    steps of at most 1 ms) and the discrete plant at ``accuracy``: ``((built, result), (built, result), disc)``."""
    cont = _continuous(sc, scheme="runge_kutta3", accuracy=1e-9, use_error_control=True, max_step_size=1e-3)
    built_c = build_scenario(cont, rig=rig)
    disc = dataclasses.replace(sc, plant_stepper=PlantStepperConfig(time_step=1e-3, accuracy=accuracy))
    built = build_scenario(disc, rig=rig)
    return (built_c, run_scenario(cont, built=built_c)), (built, run_scenario(disc, built=built)), disc


def test_discrete_plant_integrates_the_gauge_amplifiers(fine_l1):
    """With the gauge filter on (2nd order, 200 Hz) the discrete plant's own amplifier states reproduce GaugeFilter.

    The continuous plant behind the torque hold feeds :class:`GaugeFilter`
    (RK3 at 1e-9); the discrete plant integrates the same filter in its
    stepper (accuracy 1e-5) and the sensors read its ``strain``. Both are the
    same sampled-data loop, so the paths agree to 1e-7 m as without the
    filter; reading the unfiltered strains instead moves them by 1e-4 m.
    """
    sc, rig = fine_l1
    sc = apply_overrides(sc, duration=0.5)
    p = dataclasses.replace(rig.params, sensors=dataclasses.replace(rig.params.sensors, gauge_filter_cutoff=200.0,
                                                                    gauge_filter_order=2))
    rig_f = build_rig(p, modes_per_link=2, basis="legendre")
    (built_c, ref), (built, res), _ = _held_and_discrete(sc, rig_f, accuracy=1e-5)
    assert built_c.diagram.HasSubsystemNamed("gauge_filter")
    assert not built.diagram.HasSubsystemNamed("gauge_filter") and built.plant.HasOutputPort("strain")
    d = np.abs(res.signals["rho"] - ref.signals["rho"])
    assert d[:, :2].max() < 1e-7, d.max(axis=0)


def test_gauge_amplifiers_do_not_set_the_substep():
    """Noisy L1 at N = 4 (0.5 s, accuracy 1e-2): the 200 Hz amplifier states add at most 1.5x the substeps.

    The amplifier is a linear, non-stiff filter (omega h = 1.26 at 1 ms);
    with its rate state dy/dt measured against omega times the strain
    scale, its local error is of the order of the mechanical states' and
    the substep stays the motion's (one per sample here). Measured against
    the strain scale itself, the rate state, which the kHz content of the
    strains drives, is held a thousand times tighter and sets every
    substep: over four times as many.
    """
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", modes_per_link=4, duration=0.5)
    sc = dataclasses.replace(sc, plant_stepper=PlantStepperConfig(time_step=1e-3, accuracy=1e-2))
    p = load_rig(resolve_model_path(sc))
    counts = {}
    for cutoff in (None, 200.0):
        pp = dataclasses.replace(p, sensors=dataclasses.replace(p.sensors, gauge_filter_cutoff=cutoff))
        rig = build_rig(pp, modes_per_link=4, basis="legendre")
        counts[cutoff] = run_scenario(sc, built=build_scenario(sc, rig=rig)).summary["plant_stepper"]
    assert counts[200.0]["substeps"] + counts[200.0]["rejected"] <= 1.5 * counts[None]["substeps"], counts


def test_discrete_plant_integrates_the_torque_lag(fine_l1):
    """With a 300 Hz torque loop (and a 30 N m saturation) the discrete plant's own lag reproduces TorqueActuators.

    The continuous plant behind the torque hold is driven through
    :class:`TorqueActuators` (a continuous first-order lag, RK3 at 1e-9);
    the discrete plant applies the lag's exact solution for the held
    command at each stage time, at accuracy 1e-7: the lag's transient
    (T = 0.53 ms) is fast on the 1 ms sample, and its substeps are set by
    the error control (at 1e-5 the local errors it admits add up to 3e-6 m
    over the run). Both are the same sampled-data loop, so the paths agree
    to 1e-7 m; the unlagged torque moves them by far more, which the last
    assertion checks, and so would a wrong sign or time origin of the
    exponential.
    """
    sc, rig = fine_l1
    sc = apply_overrides(sc, duration=0.3)
    lag = dataclasses.replace(rig.params, actuators=dataclasses.replace(rig.params.actuators, torque_loop_bandwidth=300.0,
                                                                          torque_limit=(30.0,) * 6))
    rig_l = build_rig(lag, modes_per_link=2, basis="legendre")
    (built_c, ref), (built, res), disc = _held_and_discrete(sc, rig_l, accuracy=1e-7)
    assert built_c.diagram.HasSubsystemNamed("actuators")
    assert built.diagram.HasSubsystemNamed("actuators")  # the saturation stays in front of the plant
    d = np.abs(res.signals["rho"] - ref.signals["rho"])
    assert d[:, :2].max() < 1e-7, d.max(axis=0)
    plain = run_scenario(disc, built=build_scenario(disc, rig=rig))
    assert np.abs(plain.signals["rho"] - ref.signals["rho"])[:, :2].max() > 1e-6


def test_radau3_agrees_with_rk3_on_l1_with_ideal_sensors():
    """L1 with ideal sensors (a continuous loop: controller, estimator and the gauge amplifiers), N = 2, 0.3 s:
    Drake's implicit radau3 at 1e-6 and the explicit RK3 at 1e-8 give payload paths within 1e-7 m.

    The two integrate the same continuous closed loop with independent
    methods (implicit, Jacobian by differences; explicit); both are far
    inside the bound (radau3 is 5e-10 m off RK5 at 1e-10). A system of the
    loop that is not a function of its context (hidden state kept on the
    system between evaluations, which the two integrators call in different
    patterns) exceeds it: a controller averaging its last output on itself
    gives 2.4e-6 m.
    """
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="truth", modes_per_link=2, sensors="ideal",
                         duration=0.3)
    rk3 = run_scenario(_continuous(sc, scheme="runge_kutta3", accuracy=1e-8, max_step_size=1e-3, use_error_control=True))
    radau = run_scenario(_continuous(sc, scheme="radau3", accuracy=1e-6, max_step_size=1e-3, use_error_control=True))
    d = np.abs(radau.signals["rho"] - rk3.signals["rho"])
    assert d[:, :2].max() < 1e-7, d.max(axis=0)
    assert np.abs(rk3.signals["rho"][-1] - rk3.signals["rho"][0])[:2].max() > 1e-3  # the payload moved
