"""The float systems' compiled paths equal their AutoDiffXd reference paths, value for value.

LoopClosure, MuTipEstimator and PassivityController compute in float with
compiled kernels (model.rigid_tree_kernel, model.kinematics_kernel,
control.loop_kernels) and in AutoDiffXd with the reference code: the
MultibodyPlant's own mass matrix, bias term, Jacobian and bias acceleration
for the loop closure; arm2_pose_from_tips, arm1_pose_rigid, mu_tip_blend,
tau_hat_of and load_sharing_torques for the estimator and the controller.
At random inputs the two agree to round-off: 1e-12 of each output's scale
(each output is a sum of a few dozen products of O(1) factors, so the two
orders of summation differ by a few 1e-16 relative). FlexibleModes' maps of eq. (46) are one kernel for both
scalar types (model.dynamics_kernel._flex_modes_kernel); each of its paths is checked against the arm Jacobians by
central differences of the cut chain's kinematics.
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


def _fd_arm_jacobians(rig, theta, h=1e-6):
    """(J_1theta, J_1e, J_2theta, J_2e) by central differences of the cut chain's F_1, F_2 (arm_kinematics) at
    (theta, q_e = 0): eq. (6) by a second, independent method."""
    q0 = np.r_[theta, np.zeros(rig.n_e)]
    cols = [(K.arm_kinematics(rig, q0 + h * e), K.arm_kinematics(rig, q0 - h * e)) for e in np.eye(rig.n)]
    J1 = np.column_stack([(p.rho1 - m.rho1) / (2 * h) for p, m in cols])
    J2 = np.column_stack([(p.rho2 - m.rho2) / (2 * h) for p, m in cols])
    sl = rig.slices()
    return J1[:, sl["theta1"]], J1[:, sl["q1e"]], J2[:, sl["theta2"]], J2[:, sl["q2e"]]


@pytest.mark.parametrize("mass_matrix, scalar", [("reference", float), ("current", float), ("reference", AutoDiffXd)])
def test_flexible_modes_maps_are_the_chain_virtual_work(rig, mass_matrix, scalar):
    """The maps of eq. (46) in each path of FlexibleModes (compiled; mass_matrix 'current'; AutoDiffXd) against the
    chain's Jacobians by central differences: the encoder correction H q_e (theta_rigid - theta) is
    col{J_itheta^-1 J_ie q_ie}, the joint motion that keeps the payload where the links' deflection would move it,
    and the force G tau = Mhat_ee qddot_e (q_e = qdot_e = 0) is -J_ie^T J_itheta^-T tau_i, the virtual work of
    tau_i over that motion."""
    from drake_flexloop.systems.flexible_modes import _mhat_and_modal_damping

    fm = FlexibleModes(rig, mass_matrix, None, 0.01)
    system = fm if scalar is float else fm.ToAutoDiffXd()
    rng = np.random.default_rng(10)
    n_e = rig.n_e
    for _ in range(2):
        # a closed rigid configuration near the reference pose (Mhat_ee of 'current' is evaluated at it)
        theta = K.rigid_inverse_kinematics(rig, rig.reference_pose + rng.normal(0, [0.03, 0.03, 0.1]))
        J1t, J1e, J2t, J2e = _fd_arm_jacobians(rig, theta)
        H_fd = np.zeros((6, n_e))
        H_fd[0:3, :n_e // 2] = np.linalg.solve(J1t, J1e)
        H_fd[3:6, n_e // 2:] = np.linalg.solve(J2t, J2e)
        G_fd = np.zeros((n_e, 6))
        G_fd[:n_e // 2, 0:3] = -np.linalg.solve(J1t, J1e).T
        G_fd[n_e // 2:, 3:6] = -np.linalg.solve(J2t, J2e).T
        Mh = fm.parameters.Mh
        if mass_matrix == "current":
            Mh = _mhat_and_modal_damping(rig, K.arm_kinematics(rig, np.r_[theta, np.zeros(n_e)]).rho1, fm.parameters.damping)[0]
        H = np.empty((6, n_e))
        G = np.empty((n_e, 6))
        for j in range(n_e):
            x = np.zeros(2 * n_e)
            x[j] = 1.0
            x[n_e + j] = -2.0
            out = _as(scalar, system, {"tau": np.zeros(6), "theta_rigid": theta, "theta_dot_rigid": np.zeros(6)}, x)
            H[:, j] = theta - out["theta"]
            np.testing.assert_allclose(out["theta_dot"], 2.0 * H[:, j], rtol=0, atol=1e-13)
        for k in range(6):
            out = _as(scalar, system, {"tau": np.eye(6)[k], "theta_rigid": theta, "theta_dot_rigid": np.zeros(6)},
                      np.zeros(2 * n_e))
            G[:, k] = Mh @ out["xdot"][n_e:]
        # central differences, h = 1e-6: truncation ~1e-12, rounding ~1e-10 in J; J_itheta^-1 (condition ~10)
        np.testing.assert_allclose(H, H_fd, rtol=0, atol=1e-8 * max(1.0, np.abs(H_fd).max()))
        np.testing.assert_allclose(G, G_fd, rtol=0, atol=1e-8 * max(1.0, np.abs(G_fd).max()))


def _as(scalar, system, inputs, state):
    """:func:`_outputs` of a float system, or of its AutoDiffXd form (values)."""
    if scalar is float:
        return _outputs(system, inputs, state)
    ctx = system.CreateDefaultContext()
    ctx.SetContinuousState(np.array([AutoDiffXd(x) for x in state]))
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(ctx, np.array([AutoDiffXd(x) for x in value]))
    out = {system.get_output_port(i).get_name(): np.array([v.value() for v in system.get_output_port(i).Eval(ctx)])
           for i in range(system.num_output_ports())}
    out["xdot"] = np.array([v.value() for v in system.EvalTimeDerivatives(ctx).CopyToVector()])
    return out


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
