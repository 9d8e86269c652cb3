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
    for name in ("rms_error_m", "max_tip_deflection_m", "max_energy_j"):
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


@pytest.mark.parametrize("change", [
    dict(estimator="exact", sensors="ideal"),
    dict(feedforward="full"),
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


def test_the_guard_checks_the_state_of_its_time():
    """The self-stepping loop's state_check, as the guard selects it after a step, is the check of the state
    the plant ports show then (not of the state a step before)."""
    from pydrake.systems.analysis import Simulator

    from drake_flexloop.experiments.guard import RunMonitor
    from drake_flexloop.model.dynamics_kernel import _state_check

    sc = _line(plant="design", sensors="ideal", duration=0.02)
    built = build_scenario(sc, compiled_loop=True, warm=False)
    loop = built.plant
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    loop.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
    sim.AdvanceTo(0.0105)  # mid-step: the state of t = 0.010 s is shown
    monitor = RunMonitor(loop, built.rig, sc.guard)
    pc = loop.GetMyContextFromRoot(ctx)
    x = loop.GetOutputPort("state").Eval(pc)
    leaf = loop.loop
    ss, k, f = _state_check(x, loop.q_e_in_state, leaf._tips, leaf._inv_lengths)
    assert f > 0.0
    monitor._check_state(ctx.get_time(), pc, closure=False)
    assert monitor.max_tip_deflection_fraction >= f  # at least this state's
    sim.AdvanceTo(0.011)  # on the grid: the guard must see the state of 0.011 s
    x = loop.GetOutputPort("state").Eval(pc)
    _, _, f1 = _state_check(x, loop.q_e_in_state, leaf._tips, leaf._inv_lengths)
    fresh = RunMonitor(loop, built.rig, sc.guard)
    fresh._check_state(ctx.get_time(), pc, closure=False)
    assert fresh.max_tip_deflection_fraction == pytest.approx(f1, rel=1e-12) and f1 != pytest.approx(f, rel=1e-6)


def test_joint_friction_keeps_the_separate_blocks():
    """The compiled loop has no torque loop and no friction: a rig with either must run on the blocks."""
    from drake_flexloop.model.rig import build_rig

    sc = _line(duration=0.01)
    rig = build_scenario(sc, warm=False).rig
    acts = dataclasses.replace(rig.params.actuators, viscous_friction=(0.01,) * 6)
    lagged = build_rig(dataclasses.replace(rig.params, actuators=acts), modes_per_link=2, basis=sc.basis)
    built = build_scenario(sc, rig=lagged, warm=False, compiled_loop=True)
    assert not built.compiled_loop and built.diagram.HasSubsystemNamed("joint_friction")
