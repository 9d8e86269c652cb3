"""The compiled closed loop (systems/compiled_loop.py) is the separate blocks' loop, and is used only where it may be.

Each case builds one scenario twice, ``compiled_loop=True`` (the one-system
loop) and ``compiled_loop=False`` (the plant, sensors, amplifiers,
estimator, controller, source and hold as separate Drake systems), and runs
both under the same fixed-step RK3:

* ideal sensors: every logged signal within 1e-9 of its largest magnitude
  over 0.5 s of L1. The two integrate the same equations; they differ only
  in the order of floating-point sums (1e-16 relative per operation), which
  the contracting loop keeps at that level, while a wrong term moves the
  signals at the size of the term.
* sampled sensors: the first 0.1 s (100 samples) to the same 1e-9. Until a
  reading lands within round-off of an encoder or ADC step (a chance of
  about 1e-16 / 1e-3 per reading), both take the same counts, so a wrong
  sample time, hold or noise index shows as a difference of a whole torque
  step. (Over seconds the quantised loop amplifies round-off into counts:
  the reference test bounds those runs by their spread.)
"""

import dataclasses

import numpy as np
import pytest

from drake_flexloop.experiments.scenario import load_scenario, with_model
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

SIGNALS = ("rho", "theta", "q_e", "tau", "tau_hat", "rho_mu", "rho_est", "theta_meas", "rho_d")


def _both(sc, own_step=True):
    fast = build_scenario(sc, compiled_loop=True)
    blocks = build_scenario(sc)
    assert fast.compiled_loop and not blocks.compiled_loop
    if hasattr(fast.plant, "step"):  # CompiledClosedLoop: its own RK3 steps, or Drake's integrator
        assert (fast.plant.step is not None) == own_step
    return run_scenario(sc, built=fast), run_scenario(sc, built=blocks)


def _assert_same(a, b, tol=1e-9):
    np.testing.assert_array_equal(a.t, b.t)
    for name in SIGNALS:
        scale = max(float(np.abs(b[name]).max()), 1e-300)
        err = float(np.abs(a[name] - b[name]).max())
        assert err <= tol * scale, f"{name}: differs by {err:.3g}, {err / scale:.3g} of its largest magnitude"


def _line(**kw):
    return apply_overrides(load_scenario("x_translation_c050"), modes_per_link=2, **kw)


def _drakes_integrator(sc):
    """The scenario under Drake's fixed-step RK5: the compiled loop is then a continuous system Drake integrates."""
    return dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, scheme="runge_kutta5"))


@pytest.mark.parametrize("plant", ["design", "truth"])
@pytest.mark.parametrize("model", ["rig.yaml", "testbed.yaml"])  # with and without the gauge amplifiers
def test_ideal_sensors_match_the_separate_blocks(plant, model):
    sc = _line(plant=plant, sensors="ideal", duration=0.5)
    sc = with_model(sc, model)  # a shipped rig file by name
    a, b = _both(sc)
    _assert_same(a, b)
    for name in ("rms_error_m", "max_tip_deflection_m", "max_energy_j", "closure_error_max_m"):
        assert a.summary[name] == pytest.approx(b.summary[name], rel=1e-9), name
    assert a.summary["controller"] == "PassivityController" and a.summary["feedforward"] == "paper"


@pytest.mark.parametrize("plant", ["design", "truth"])
def test_sampled_sensors_match_the_separate_blocks_sample_for_sample(plant):
    # the truth plant runs its discrete form here (plant_stepper.time_step = the sample period)
    a, b = _both(_line(plant=plant, sensors="sampled", duration=0.1))
    _assert_same(a, b)


@pytest.mark.parametrize("plant, sensors", [("design", "ideal"), ("truth", "ideal"), ("design", "sampled")])
def test_under_drakes_integrator_too(plant, sensors):
    """Not the fixed-step RK3 it can take itself: the loop is continuous, Drake's RK5 integrates it."""
    sc = _drakes_integrator(_line(plant=plant, sensors=sensors, duration=0.5 if sensors == "ideal" else 0.1))
    a, b = _both(sc, own_step=False)
    _assert_same(a, b)


@pytest.mark.parametrize("plant, feedforward, reference", [
    (p, f, r) for p in ("design", "truth")
    for f, r in (("full", "rigid"), ("full", "dynamic"), ("paper", "static"), ("flexible", "dynamic"))
] + [("design", "flexible", "settled")])
def test_every_feedforward_and_reference_runs_compiled_as_the_blocks_run_it(plant, feedforward, reference):
    """Each option of eq. (54) (the full model of eqs. 39, 45 at the estimated pose, the complete reference's
    spline, the flexible torque tau_hat_e) gives the blocks' signals to 1e-9 with ideal sensors: a term of
    the law or a reference signal missing or misplaced moves tau_hat by its own size."""
    sc = _line(plant=plant, sensors="ideal", feedforward=feedforward, reference=reference)
    if reference != "settled":  # the settled reference needs the run to last the manoeuvre and 0.5 s
        sc = dataclasses.replace(sc, duration=0.5)
    a, b = _both(sc)
    _assert_same(a, b)
    assert a.summary["feedforward"] == feedforward


@pytest.mark.parametrize("change", [
    dict(estimator="exact", sensors="ideal"),
    dict(modes_per_link=0),
    dict(modes_per_link=0, plant="truth", sensors="ideal"),
])
def test_other_loops_keep_the_separate_blocks(change):
    sc = apply_overrides(load_scenario("x_translation_c050"), duration=0.01, **change)
    assert not build_scenario(sc, warm=False, compiled_loop=True).compiled_loop


def test_log_times_a_rounding_error_off_the_step_grid():
    """A log period of 10 steps of 0.3 ms: Drake orders some log events a rounding error after the loop's
    step at the same time; the logs must still show the state due then (not the next one, 0.3 ms early)."""
    sc = dataclasses.replace(_line(plant="design", sensors="ideal", duration=0.03), log_period=3e-3,
                             sample_times=None)
    sc = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, max_step_size=3e-4))
    a, b = _both(sc)
    _assert_same(a, b)


def test_a_users_controller_keeps_the_separate_blocks():
    from drake_flexloop.experiments.simulation import paper_controller

    sc = _line(duration=0.01)
    built = build_scenario(sc, controller=paper_controller, warm=False, compiled_loop=True)
    assert not built.compiled_loop
    assert build_scenario(sc, warm=False, compiled_loop=True).compiled_loop
    assert not build_scenario(sc, warm=False).compiled_loop  # the default: blocks


def test_packed_parameters_refuse_a_changed_layout():
    """The flat parameter array checks each leaf's dimensions against the layout its kernel unpacks."""
    from drake_flexloop.systems.compiled_loop import _pack

    P, T = _pack([np.arange(3.0), 2.5, np.ones((2, 2))], (1, 0, 2))
    np.testing.assert_array_equal(P, [0.0, 1.0, 2.0, 2.5, 1.0, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(T[:, :3], [[0, 1, 3], [3, 0, 1], [4, 2, 2]])
    with pytest.raises(ValueError, match="2 dimensions where 1"):
        _pack([np.ones((2, 2))], (1,))
    with pytest.raises(ValueError, match="1 parameters, 2 expected"):
        _pack([1.0], (0, 0))


def _tip_fractions(built, sc, times):
    """The largest tip fraction f of the plant's state at each of ``times`` (on the loop's update grid)."""
    from pydrake.systems.analysis import Simulator

    from drake_flexloop.model.state_check import _state_check

    loop = built.plant
    leaf = getattr(loop, "loop", loop)  # CompiledClosedLoop's leaf, or the CompiledDigitalLoop
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    loop.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
    pc = loop.GetMyContextFromRoot(ctx)
    out = []
    for t in times:
        sim.AdvanceTo(t)
        x = loop.GetOutputPort("state").Eval(pc)
        out.append(_state_check(x, loop.q_e_in_state, leaf._tips, leaf._inv_lengths)[2])
    return np.array(out), sim, pc


@pytest.mark.parametrize("plant, sensors, start", [("design", "ideal", 0.485), ("truth", "sampled", 0.020)])
def test_the_guard_checks_every_step_of_an_update(plant, sensors, start):
    """With K = 5 steps (or samples, on the discrete truth plant) per update the loop's state_check, as the
    guard selects it at the update's end, is the largest tip fraction of the five states of those steps
    (each one-step loop's), at its own time; and with a tip bound, the first state beyond it. The update
    ending 5 ms after ``start`` holds a peak (L1: 0.487 s on the design plant, 0.022 s on the truth plant
    with the 1 ms sensors): its largest state is neither its first nor its last, and a bound halfway
    between its smallest and largest is first passed a step before the peak."""
    from drake_flexloop.experiments.guard import RunMonitor

    sc = _line(plant=plant, sensors=sensors, duration=0.5)
    five = build_scenario(sc, compiled_loop=True, warm=False)
    one = build_scenario(dataclasses.replace(sc, log_period=1e-3), compiled_loop=True, warm=False)
    assert five.plant.substeps == 5 and one.plant.substeps == 1
    times = [round(start + 1e-3 * i, 6) for i in range(6)]
    f_one, _, _ = _tip_fractions(one, sc, times)
    steps = f_one[1:]
    peak = int(np.argmax(steps))
    assert 0 < peak < 4  # the window does hold a peak (else the test cannot tell the largest from the last)
    f_five, sim, pc = _tip_fractions(five, sc, [times[0], times[5]])
    np.testing.assert_allclose(f_five, f_one[[0, 5]], rtol=1e-12)  # the same states at the updates' ends
    fresh = RunMonitor(five.plant, five.rig, sc.guard)
    fresh._check_state(sim.get_context().get_time(), pc, closure=False)
    assert fresh.max_tip_deflection_fraction == pytest.approx(steps[peak], rel=1e-12)
    c = five.plant.GetOutputPort("state_check").Eval(pc)
    assert c[7] == pytest.approx(times[1 + peak], abs=1e-12)  # at its time
    # a tip bound: the check names the first state beyond it, not the peak
    bound = 0.5 * (steps.min() + steps.max())
    first = 1 + int(np.argmax(steps > bound))
    assert first != 1 + peak
    getattr(five.plant, "loop", five.plant)._tip_bound = bound  # as if built with it (build_scenario: the guard's)
    _, sim, pc = _tip_fractions(five, sc, [times[5]])
    c = five.plant.GetOutputPort("state_check").Eval(pc)
    assert c[7] == pytest.approx(times[first], abs=1e-12) and c[6] == pytest.approx(f_one[first], rel=1e-12)


@pytest.mark.parametrize("sensors", ["ideal", "sampled"])  # the self-stepping loop, the digital loop
def test_a_diverging_run_trips_at_the_same_time_whatever_the_steps_per_update(sensors):
    """The clamped-free truth plant diverges (test_guard): the guard stops it at the first 1 ms state beyond
    the tip bound, whether the loop takes 1 or 5 steps (or samples) per update."""
    from drake_flexloop.experiments.guard import SimulationDiverged

    sc = _line(plant="truth", sensors=sensors, basis="clamped_free")
    trips = []
    for log in (1e-3, 5e-3):
        run = dataclasses.replace(sc, log_period=log)
        assert build_scenario(run, compiled_loop=True, warm=False).plant.substeps == round(log / 1e-3)
        with pytest.raises(SimulationDiverged) as info:
            run_scenario(run)
        trips.append(info.value)
    assert trips[0].time_s == pytest.approx(trips[1].time_s, abs=1e-12)
    assert all(trip.value > trip.bound for trip in trips)
    if sensors == "ideal":
        # the step times differ by round-off (t + k h against Drake's), which the diverging state amplifies;
        # the quantised loop amplifies it into whole counts, so with sampled sensors only the time is the same
        assert trips[0].value == pytest.approx(trips[1].value, rel=1e-9)


def _actuated(sc, friction=True):
    """The scenario's rig with the torque loop (a 300 Hz lag behind a 0.6 N m saturation, which the L1 law's
    command exceeds) and, with ``friction``, viscous and Coulomb joint friction."""
    from drake_flexloop.model.rig import build_rig

    rig = build_scenario(sc, warm=False).rig
    acts = dataclasses.replace(rig.params.actuators, torque_loop_bandwidth=300.0, torque_limit=(0.6,) * 6,
                               viscous_friction=(0.02 if friction else 0.0,) * 6,
                               coulomb_friction=(0.01 if friction else 0.0,) * 6)
    return build_rig(dataclasses.replace(rig.params, actuators=acts), modes_per_link=2, basis=sc.basis)


@pytest.mark.parametrize("plant, sensors", [("design", "ideal"), ("truth", "ideal"), ("design", "sampled"),
                                            ("truth", "sampled")])
def test_the_torque_loop_and_friction_run_compiled_as_the_blocks_run_them(plant, sensors):
    """Lag, saturation and friction on (the discrete truth plant of the sampled case: lag and saturation, as it
    takes no friction): the compiled loop, the lag's torque in its state, is the blocks' loop with the
    TorqueActuators, the JointFriction and their Adder, to the tolerances of the cases above."""
    sc = _line(plant=plant, sensors=sensors, duration=0.5 if sensors == "ideal" else 0.1)
    rig = _actuated(sc, friction=(plant, sensors) != ("truth", "sampled"))
    fast = build_scenario(sc, rig=rig, compiled_loop=True)
    blocks = build_scenario(sc, rig=rig)
    assert fast.compiled_loop and blocks.diagram.HasSubsystemNamed("actuators")
    a, b = run_scenario(sc, built=fast), run_scenario(sc, built=blocks)
    _assert_same(a, b)
    assert np.abs(b["tau"]).max() > 2 * 0.6  # the command is clipped: the saturation is exercised


def test_a_loop_without_the_rigs_torque_loop_is_refused():
    """The compiled loop takes the actuation the rig's parameters put in front of the plant, no other."""
    from drake_flexloop.systems.assembly import actuation_systems
    from drake_flexloop.systems.compiled_loop import why_not_compiled

    sc = _line(duration=0.01)
    rig = _actuated(sc)
    built = build_scenario(sc, rig=rig, warm=False)
    plant, estimator, controller = built.plant, built.estimator, built.controller
    actuators, friction = actuation_systems(rig, plant)
    assert actuators is not None and friction is not None
    assert why_not_compiled(plant, estimator, controller, actuators=actuators, friction=friction) is None
    assert "other than the rig's" in why_not_compiled(plant, estimator, controller, friction=friction)
    assert "other than the rig's" in why_not_compiled(plant, estimator, controller, actuators=actuators)


def _fine_steps(sc, h, log):
    return dataclasses.replace(sc, log_period=log, sample_times=None,
                               integrator=dataclasses.replace(sc.integrator, max_step_size=h))


def test_steps_finer_than_the_guards_check_period_are_checked_as_the_blocks_check_them():
    """With h = 0.5 ms the guard checks every other step (check_period_s = 1 ms), and its closure and energy
    checks at 10 ms and 0.1 s: the loop takes K = 2 steps per update, checks the update's last state, and the
    summary's maxima are the blocks' (their energy at 0.1 s and 0.2 s, not at 0.1005 s)."""
    sc = _fine_steps(_line(plant="design", sensors="ideal", duration=0.25), 5e-4, 5e-3)
    fast = build_scenario(sc, compiled_loop=True)
    assert fast.plant.substeps == 2 and not fast.plant.loop._every
    a, b = run_scenario(sc, built=fast), run_scenario(sc, built=build_scenario(sc))
    _assert_same(a, b)
    for name in ("max_tip_deflection_m", "max_energy_j", "closure_error_max_m"):
        assert a.summary[name] == pytest.approx(b.summary[name], rel=1e-9), name


def test_a_diverging_run_on_fine_steps_trips_when_the_blocks_do():
    """The clamped-free truth plant at h = 0.5 ms: the guard checks every other state (1 ms), so the compiled
    loop takes K = 2 steps per update and checks each update's last state: it trips at the blocks' time with
    the blocks' value (checking every state, it would trip half a millisecond earlier)."""
    from drake_flexloop.experiments.guard import SimulationDiverged

    sc = _fine_steps(_line(plant="truth", sensors="ideal", basis="clamped_free"), 5e-4, 5e-3)
    trips = []
    for compiled in (True, False):
        built = build_scenario(sc, compiled_loop=compiled)
        with pytest.raises(SimulationDiverged) as info:
            run_scenario(sc, built=built)
        trips.append(info.value)
    assert trips[0].time_s == pytest.approx(trips[1].time_s, abs=1e-12)
    assert trips[0].value == pytest.approx(trips[1].value, rel=1e-9)


@pytest.mark.parametrize("plant", ["design", "truth"])  # the self-stepping loop, the digital loop
def test_a_reader_just_after_an_update_of_several_samples_sees_its_first(plant):
    """Drake may order a log event a rounding error after the loop's update at the same time (0.3 ms periods
    do): that reader must see what a one-sample loop shows after its update then, the update's first sample
    and the state due, not the update's last sample. Both loops are advanced to t = 20 ms (an update of
    either), their pending update applied with the time kept, and their signals compared."""
    from pydrake.systems.analysis import Simulator

    sc = _line(plant=plant, sensors="sampled", duration=0.1)
    seen = []
    for log in (1e-3, 5e-3):
        built = build_scenario(dataclasses.replace(sc, log_period=log), compiled_loop=True, warm=False)
        assert built.plant.substeps == round(log / 1e-3)
        sim = Simulator(built.diagram)
        ctx = sim.get_mutable_context()
        built.plant.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
        sim.Initialize()
        sim.AdvanceTo(0.02)
        update = built.diagram.EvalUniquePeriodicDiscreteUpdate(ctx)  # the update due at 20 ms, not yet applied
        ctx.SetDiscreteState(update)
        pc = built.plant.GetMyContextFromRoot(ctx)
        seen.append({name: built.plant.GetOutputPort(name).Eval(pc).copy()
                     for name in ("theta", "theta_meas", "rho_est", "rho_mu", "tau_hat", "tau")})
    for name in seen[0]:
        np.testing.assert_allclose(seen[1][name], seen[0][name], rtol=1e-12, atol=1e-15, err_msg=name)


def test_a_failing_step_inside_an_update_is_reported_at_its_own_time(monkeypatch):
    """A stepper failure at the fourth sample of an update (injected into the digital loop's compiled step:
    a diverging run's failure time depends on round-off) is reported at that sample's time, 13 ms, not at
    the update's start."""
    from drake_flexloop.experiments.simulation import SimulationFailedError
    from drake_flexloop.model.implicit_stepper import STATUS_STEP_TOO_SMALL
    from drake_flexloop.systems import compiled_loop

    real = compiled_loop._digital_substeps

    def failing(t, H, *rest):
        if t >= 0.01 - 1e-9:
            return STATUS_STEP_TOO_SMALL, t + 3 * H
        return real(t, H, *rest)

    monkeypatch.setattr(compiled_loop, "_digital_substeps", failing)
    sc = _line(plant="truth", sensors="sampled", duration=0.05)
    built = build_scenario(sc, compiled_loop=True, warm=False)
    assert built.plant.substeps == 5
    with pytest.raises(SimulationFailedError, match="t = 0.0130 s") as info:
        run_scenario(sc, built=built)
    assert info.value.time_s == pytest.approx(0.013, abs=1e-12)


def test_the_plant_of_one_step_per_update_refuses_several():
    """DiscreteFlexibleLoopPlant's own step integrates one step: asked for several per update it refuses
    (it would integrate h of every K h), and only a subclass that replaces the step may take them."""
    from drake_flexloop.systems.flexible_loop_plant import DiscreteFlexibleLoopPlant

    rig = build_scenario(_line(duration=0.01), warm=False).rig
    with pytest.raises(ValueError, match="update_steps = 5"):
        DiscreteFlexibleLoopPlant(rig, 1e-3, update_steps=5)


def test_a_design_rig_of_its_own_is_the_controllers_in_both_forms():
    """With a design rig other than the plant's (a sweep's plant errors leave the controller's models nominal),
    the compiled loop builds the complete reference from the design rig as the blocks do: a reference built
    from the plant's rig instead moves the flexible feedforward's torque by the rigs' difference."""
    from drake_flexloop.experiments.simulation import scenario_rig
    from drake_flexloop.model.rig_variants import scale_payload

    sc = _line(plant="design", sensors="ideal", duration=0.3, feedforward="flexible", reference="dynamic")
    design = scenario_rig(sc)
    plant_rig = scenario_rig(sc, adjust=lambda p: scale_payload(p, 1.05))
    a = run_scenario(sc, built=build_scenario(sc, rig=plant_rig, design_rig=design, compiled_loop=True))
    b = run_scenario(sc, built=build_scenario(sc, rig=plant_rig, design_rig=design))
    _assert_same(a, b)


def test_the_complete_reference_is_built_once_for_the_same_settings():
    """reference_source reuses the plan of an equal rig, manoeuvre and settings (the runs of a Monte Carlo over
    seeds), and builds another for another mu."""
    from drake_flexloop.experiments.simulation import reference_source, scenario_rig

    sc = _line(plant="design", sensors="ideal", duration=0.3, feedforward="flexible", reference="dynamic")
    first = reference_source(sc, scenario_rig(sc)).complete
    assert reference_source(sc, scenario_rig(sc)).complete is first
    other = apply_overrides(sc, mu=0.5)
    assert reference_source(other, scenario_rig(other)).complete is not first
