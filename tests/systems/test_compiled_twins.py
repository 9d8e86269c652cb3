"""The float systems' compiled paths equal their AutoDiffXd reference paths, value for value.

LoopClosure, FlexibleModes, MuTipEstimator and PassivityController compute in float with
compiled kernels (model.rigid_tree_kernel, model.kinematics_kernel,
control.loop_kernels, the design plant's maps in model.dynamics_kernel) and in AutoDiffXd with the reference code: the
MultibodyPlant's own mass matrix, bias term, Jacobian and bias acceleration
for the loop closure; arm2_pose_from_tips, arm1_pose_rigid, mu_tip_blend,
tau_hat_of and load_sharing_torques for the estimator and the controller.
At random inputs the two agree to round-off: 1e-12 of each output's scale
(each output is a sum of a few dozen products of O(1) factors, so the two
orders of summation differ by a few 1e-16 relative).
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.flexible_modes import FlexibleModes
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.passivity_controller import PassivityController
from drake_flexloop.systems.rigid_loop_plant import LoopClosure, build_rigid_multibody_plant

import drake_flexloop.model.kinematics as K

TOL = 1e-12


@pytest.fixture(scope="module")
def rig(rig_params):
    return build_rig(rig_params, modes_per_link=2, basis="legendre")


def _outputs(system, inputs, state=None):
    """Every output of ``system`` (float values) with its inputs fixed to ``inputs`` (name -> float array).

    With ``state``, the continuous state is set to it and its time derivatives are returned too (``"xdot"``).
    """
    ctx = system.CreateDefaultContext()
    ad = not isinstance(system, (LoopClosure, MuTipEstimator, PassivityController, FlexibleModes))
    if state is not None:
        ctx.SetContinuousState(np.array([AutoDiffXd(x) for x in state]) if ad else state)
    for name, value in inputs.items():
        v = np.array([AutoDiffXd(x) for x in value]) if ad else value
        system.GetInputPort(name).FixValue(ctx, v)
    out = {}
    for i in range(system.num_output_ports()):
        port = system.get_output_port(i)
        y = port.Eval(ctx)
        out[port.get_name()] = np.array([v.value() for v in y]) if ad else np.array(y)
    if state is not None:
        xdot = system.EvalTimeDerivatives(ctx).CopyToVector()
        out["xdot"] = np.array([v.value() for v in xdot]) if ad else xdot
    return out


def _agree(system, inputs, state=None):
    f, a = _outputs(system, inputs, state), _outputs(system.ToAutoDiffXd(), inputs, state)
    assert f.keys() == a.keys()
    for name in f:
        scale = max(1.0, float(np.abs(a[name]).max()))
        assert np.abs(f[name] - a[name]).max() <= TOL * scale, (name, f[name], a[name])


def test_flexible_modes_compiled_path_equals_the_reference(rig):
    """Encoder readings theta, theta_dot and the rates of eq. (46), with 1 % damping."""
    fm = FlexibleModes(rig, "reference", None, 0.01)
    rng = np.random.default_rng(10)
    theta0 = K.rigid_inverse_kinematics(rig, rig.reference_pose)
    for _ in range(5):
        x = np.concatenate([rng.normal(0, 1e-3, rig.n_e), rng.normal(0, 0.1, rig.n_e)])
        _agree(fm, {"tau": rng.normal(0, 5.0, 6), "theta_rigid": theta0 + rng.normal(0, 0.2, 6),
                    "theta_dot_rigid": rng.normal(0, 1.0, 6)}, x)


def test_loop_closure_compiled_tree_equals_the_multibody_plant(rig):
    """Generalized force, closure error, rho and kinetic energy: compiled planar chain vs the MultibodyPlant."""
    lc = LoopClosure(build_rigid_multibody_plant(rig), rig)
    rng = np.random.default_rng(11)
    theta0 = K.rigid_inverse_kinematics(rig, rig.reference_pose)
    for _ in range(5):
        x = np.concatenate([theta0 + rng.normal(0, 0.3, 6), rng.normal(0, 2.0, 6)])
        _agree(lc, {"state": x, "tau": rng.normal(0, 5.0, 6)})


@pytest.mark.parametrize("mu, C1", [(0.8, 0.5), (0.3, 0.75)])
def test_estimator_compiled_path_equals_the_reference(rig, mu, C1):
    est = MuTipEstimator(rig, mu=mu, C1=C1)
    rng = np.random.default_rng(12)
    theta0 = K.rigid_inverse_kinematics(rig, rig.reference_pose)
    for _ in range(5):
        _agree(est, {"theta": theta0 + rng.normal(0, 0.2, 6), "theta_dot": rng.normal(0, 1.0, 6),
                     "strain": rng.normal(0, 3e-4, 6), "strain_rate": rng.normal(0, 3e-2, 6)})


def test_controller_compiled_path_equals_the_reference(rig):
    ctl = PassivityController(rig, C1=0.6, mu=0.8, M_P=[7.0, 7.0, 0.5], Omega_c=2.3, zeta=1.0)
    rng = np.random.default_rng(13)
    theta0 = K.rigid_inverse_kinematics(rig, rig.reference_pose)
    for _ in range(5):
        rho = rig.reference_pose + rng.normal(0, 0.05, 3)
        inputs = {"rho_mu": rho + [0.0, 0.0, 2 * np.pi * rng.integers(-1, 2)], "rho_mu_dot": rng.normal(0, 0.3, 3),
                  "rho": rho, "rho_dot": rng.normal(0, 0.3, 3), "theta": theta0 + rng.normal(0, 0.2, 6),
                  "rho_d": rig.reference_pose + rng.normal(0, 0.05, 3), "rhodot_d": rng.normal(0, 0.3, 3),
                  "rhoddot_d": rng.normal(0, 1.0, 3)}
        _agree(ctl, inputs)


def test_design_plant_rates_in_one_call_equal_the_design_plant_diagram(rig):
    """design_plant_rates (tree, closure force, Cholesky solve, eq. 46) = the DesignPlant diagram's derivatives.

    The diagram solves for thetaddot with the MultibodyPlant's articulated-body algorithm, the kernel
    with a Cholesky factor of the compiled M: the two differ by about cond(M) eps relative; the bound is
    100 cond(M) eps of the derivative's scale.
    """
    from pydrake.systems.framework import DiagramBuilder

    from drake_flexloop.model.rigid_tree_kernel import design_plant_rates, rigid_tree_terms
    from drake_flexloop.systems.assembly import add_plant

    b = DiagramBuilder()
    plant = add_plant(b, rig, "design", damping_ratio=0.01)
    b.ExportInput(plant.GetInputPort("tau"), "tau")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    lc, fm = plant.parameters.loop_closure, plant.parameters.flexible_modes
    rng = np.random.default_rng(14)
    for _ in range(5):
        plant.set_initial_pose(ctx, rig.reference_pose + rng.normal(0, 0.05, 3))
        x = ctx.get_continuous_state_vector().CopyToVector()
        x[6:12] += rng.normal(0, 1.0, 6)
        x[12:] += rng.normal(0, 1e-3, x.size - 12)
        ctx.SetContinuousState(x)
        tau = rng.normal(0, 3.0, 6)
        d.GetInputPort("tau").FixValue(ctx, tau)
        ref = d.EvalTimeDerivatives(ctx).CopyToVector()
        got = design_plant_rates(x, tau, lc.geometry, lc.baumgarte_rate, fm.geometry, fm.tips, fm.Mh_inv,
                                 fm.Minv_K, fm.Minv_D, np.empty_like(x))
        M = rigid_tree_terms(x[:12], lc.geometry)[0]
        bound = 100 * np.linalg.cond(M) * np.finfo(float).eps * np.abs(ref).max()
        assert np.abs(got - ref).max() <= bound, (np.abs(got - ref).max(), bound)


@pytest.mark.parametrize("scenario", ["x_translation_c050", "circle"])
def test_reference_at_equals_the_trajectory_source(scenario):
    """reference_at (Horner on the quintic pieces) = the TrajectorySource's three outputs, at knots, between
    them, before the start and after the end (value held, derivatives zero). The two evaluate the same
    polynomials in a different order: 1e-12 of each signal's scale (values O(1) m, accelerations O(10))."""
    from drake_flexloop.control.loop_kernels import reference_at
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import scenario_rig, manoeuvre_of
    from drake_flexloop.systems.trajectory_source import TrajectorySource

    sc = load_scenario(scenario)
    src = TrajectorySource(manoeuvre_of(sc, scenario_rig(sc)))
    breaks, coeffs = src.quintic_pieces
    ctx = src.CreateDefaultContext()
    rng = np.random.default_rng(16)
    times = np.concatenate([breaks[:: max(1, len(breaks) // 40)], rng.uniform(-0.5, breaks[-1] + 0.5, 60),
                            [breaks[0] - 1.0, breaks[-1], breaks[-1] + 1.0]])
    out = np.empty(9)
    for t in times:
        ctx.SetTime(float(t))
        ref = np.concatenate([src.GetOutputPort(n).Eval(ctx) for n in ("rho_d", "rhodot_d", "rhoddot_d")])
        got = reference_at(breaks, coeffs, t, out)
        for part in range(3):
            sl = slice(3 * part, 3 * part + 3)
            scale = max(1.0, float(np.abs(ref[sl]).max()))
            assert np.abs(got[sl] - ref[sl]).max() <= 1e-12 * scale, (t, part, got[sl], ref[sl])


def test_reference_at_holds_the_end_values_with_zero_rates():
    """On a quintic fit with nonzero end rates, reference_at = Drake's TrajectorySource with
    zero_derivatives_beyond_limits: outside [first, last break] the end value and zero derivatives."""
    from pydrake.systems.primitives import TrajectorySource as DrakeTrajectorySource

    from drake_flexloop.control.loop_kernels import reference_at
    from drake_flexloop.systems.trajectory_source import quintic_hermite, quintic_hermite_coefficients

    rng = np.random.default_rng(17)
    breaks = np.array([0.0, 0.4, 1.0, 1.7])
    p, v, a = (rng.normal(0, 1, (4, 3)) for _ in range(3))
    src = DrakeTrajectorySource(quintic_hermite(breaks, p, v, a), output_derivative_order=2,
                                zero_derivatives_beyond_limits=True)
    coeffs = np.ascontiguousarray(quintic_hermite_coefficients(breaks, p, v, a))
    ctx = src.CreateDefaultContext()
    out = np.empty(9)
    for t in (-0.3, 0.0, 0.2, 0.4, 0.9, 1.7, 2.5):
        ctx.SetTime(t)
        ref = src.get_output_port().Eval(ctx)
        scale = max(1.0, float(np.abs(ref).max()))  # the accelerations of this fit reach tens
        np.testing.assert_allclose(reference_at(breaks, coeffs, t, out), ref, rtol=0, atol=1e-12 * scale)


def test_complete_at_equals_the_trajectory_sources_complete_reference():
    """complete_at (Horner on the pieces complete_pieces takes from Drake's cubic spline) = the
    TrajectorySource's rho_mud, rhodot_mud and tau_hat_e, at and between the grid's times and beyond its ends
    (held): 1e-12 of each signal's scale. A piece taken at the wrong segment, or the third derivative's sixth
    missed, is off by the signal's change over a step; without a complete reference it is the rigid one."""
    from drake_flexloop.control.loop_kernels import complete_at
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import apply_overrides, reference_source, scenario_rig

    sc = apply_overrides(load_scenario("x_translation_c050"), feedforward="flexible", reference="dynamic",
                         duration=0.5)
    src = reference_source(sc, scenario_rig(sc))
    breaks, coeffs = src.complete_pieces
    ctx = src.CreateDefaultContext()
    rng = np.random.default_rng(18)
    times = np.concatenate([breaks[::37], rng.uniform(-0.2, breaks[-1] + 0.2, 80), [breaks[-1] + 1.0]])
    ref = np.zeros(18)
    for t in times:
        ctx.SetTime(float(t))
        want = np.concatenate([src.GetOutputPort(n).Eval(ctx) for n in ("rho_mud", "rhodot_mud", "tau_hat_e")])
        got = complete_at(breaks, coeffs, t, ref)[9:18]
        for part in range(3):
            sl = slice(3 * part, 3 * part + 3)
            scale = max(1e-3, float(np.abs(want[sl]).max()))
            assert np.abs(got[sl] - want[sl]).max() <= 1e-12 * scale, (t, part, got[sl], want[sl])
    rigid = np.arange(18.0)
    complete_at(np.zeros(0), np.zeros((0, 9, 4)), 0.3, rigid)
    np.testing.assert_array_equal(rigid[9:15], np.arange(6.0))
    np.testing.assert_array_equal(rigid[15:18], 0.0)
