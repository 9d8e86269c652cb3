"""The complete reference of Section 5.1 (eq. 47) and the flexible feedforward (systems/complete_reference.py)."""

import dataclasses

import numpy as np
import pytest

from drake_flexloop.experiments.scenario import load_scenario, validate_scenario
from drake_flexloop.experiments.simulation import (
    apply_overrides,
    manoeuvre_of,
    reference_source,
    run_scenario,
    scenario_rig,
)
from drake_flexloop.model.kinematics import arm_jacobians, rigid_forward_kinematics
from drake_flexloop.model.kinematics_kernel import arm_geometry
from drake_flexloop.model.task_space import task_space_model
from drake_flexloop.systems.complete_reference import complete_reference, foh_propagator
from drake_flexloop.systems.passivity_controller import PassivityController


@pytest.fixture(scope="module")
def line():
    return load_scenario("x_translation_c050")


@pytest.fixture(scope="module")
def line_rig(line):
    return scenario_rig(line)


def test_the_first_order_hold_propagator_is_exact_for_a_ramp():
    """x'' + w^2 x = u with u = a + b t from rest: x(h) = a (1 - cos w h) / w^2 + b (h - sin(w h) / w) / w^2."""
    w, h, a, b = 7.0, 0.3, 2.0, -5.0
    A = np.array([[0.0, 1.0], [-w * w, 0.0]])
    B = np.array([[0.0], [1.0]])
    Phi, G0, G1 = foh_propagator(A, B, h)
    x = G0 @ [a] + G1 @ [b * h]
    exact = a * (1 - np.cos(w * h)) / w**2 + b * (h - np.sin(w * h) / w) / w**2
    exact_rate = a * np.sin(w * h) / w + b * (1 - np.cos(w * h)) / w**2
    assert x == pytest.approx([exact, exact_rate], abs=1e-14)
    assert Phi == pytest.approx(np.array([[np.cos(w * h), np.sin(w * h) / w], [-w * np.sin(w * h), np.cos(w * h)]]),
                                abs=1e-14)


def test_the_batch_rigid_kinematics_equal_the_chain_kinematics(line_rig):
    """TaskSpaceModel.rigid_arm_poses (the arm kernels along a path) against the cut chain's forward kinematics
    and Jacobians at zero deflection (model.kinematics.rigid_forward_kinematics, arm_jacobians: an independent
    form of eq. 6), to round-off, and the same values for AutoDiffXd angles."""
    from pydrake.autodiffutils import AutoDiffXd

    rng = np.random.default_rng(3)
    theta = rng.uniform(-np.pi, np.pi, (20, 6))
    F, J = task_space_model(line_rig).rigid_arm_poses(theta)
    for k, th in enumerate(theta):
        q = np.zeros(line_rig.n)
        q[:6] = th
        Jc = arm_jacobians(line_rig, q)
        assert J[k, 0] == pytest.approx(Jc["J_1theta"], abs=1e-13)
        assert J[k, 1] == pytest.approx(Jc["J_2theta"], abs=1e-13)
        r1, r2 = rigid_forward_kinematics(line_rig, th)
        assert F[k, 0] == pytest.approx(r1, abs=1e-13)
        assert F[k, 1] == pytest.approx(r2, abs=1e-13)
    th_ad = np.array([AutoDiffXd(v) for v in theta[0]], dtype=object)
    F_ad, J_ad = task_space_model(line_rig).rigid_arm_poses(th_ad)
    value = np.vectorize(lambda v: v.value() if isinstance(v, AutoDiffXd) else float(v), otypes=[float])
    assert value(F_ad) == pytest.approx(F[0], abs=1e-15)
    assert value(J_ad) == pytest.approx(J[0], abs=1e-15)


@pytest.mark.parametrize("kind", ["static", "dynamic"])
def test_at_mu_one_the_complete_reference_is_the_payload_path(line, line_rig, kind):
    """mu = 1: eq. (9) on the desired motion is rho_d itself, and its rate (8) rhodot_d, whatever q_ed is."""
    ref = complete_reference(line_rig, manoeuvre_of(line, line_rig), C1=0.5, mu=1.0, feedforward="full", kind=kind,
                             duration=2.5)
    assert np.max(np.abs(ref.q_e)) > 1e-4  # the links do deflect
    assert np.max(np.abs(ref.rho_mud - ref.rho_d)) < 1e-13
    assert np.max(np.abs(ref.rhodot_mud - ref.rhodot_d)) < 1e-13


def test_below_mu_one_the_reference_is_the_papers_to_first_order(line, line_rig):
    """rho_mud - rho_d = -(1 - mu) [C1 J_1e q_1ed + C2 J_2e q_2ed] + O(q_e^2) (the paper's rate, integrated).

    Bound of the rest by Taylor's theorem: the encoder angles are theta_r - delta with delta = H q_ed, and the
    second derivatives of a rigid arm's position in its joint angles are at most its reach R_i (each joint
    turns the chain beyond it), so |F_i(theta_r - delta, 0) - F_i(theta_r, 0) + J_itheta delta| <=
    R_i (sum_j |delta_j|)^2 / 2 in x-y; phi is linear in the angles (no rest)."""
    from drake_flexloop.model.dynamics_kernel import flexible_modes_maps, rest_arm_jacobians

    mu, C1 = 0.8, 0.5
    m = manoeuvre_of(line, line_rig)
    ref = complete_reference(line_rig, m, C1=C1, mu=mu, feedforward="full", kind="dynamic", duration=2.0,
                             step=2e-3)
    theta_r = m.theta_d(ref.t)
    n = line_rig.n_e // 2
    g = arm_geometry(line_rig)
    reach = (g[7] + g[8] + g[9], g[0] + g[2] + g[1] + g[3] + g[4])
    first = np.empty_like(ref.rho_d)
    bound = np.empty(len(ref.t))
    for k, (th, q) in enumerate(zip(theta_r, ref.q_e)):
        _, J1e, _, J2e = rest_arm_jacobians(line_rig, th)
        first[k] = -(1 - mu) * (C1 * J1e @ q[:n] + (1 - C1) * J2e @ q[n:])
        delta = np.abs(flexible_modes_maps(line_rig, th)[1] @ q)
        bound[k] = (1 - mu) * (C1 * reach[0] * delta[:3].sum() ** 2 + (1 - C1) * reach[1] * delta[3:].sum() ** 2) / 2
    rest = ref.rho_mud - ref.rho_d - first
    assert np.max(np.abs(first[:, :2])) > 5e-3  # the elastic term is there: centimetres of deflection at mu = 0.8
    assert np.all(np.hypot(rest[:, 0], rest[:, 1]) <= bound + 1e-15)
    assert np.max(np.abs(rest[:, 2])) < 1e-12


@pytest.fixture(scope="module")
def design_runs(line):
    """L1 on the design plant, ideal sensors, 3.5 s: the flexible feedforward with its dynamic and settled references."""
    runs = {}
    for ref in ("dynamic", "settled"):
        sc = apply_overrides(line, plant="design", sensors="ideal", feedforward="flexible", reference=ref,
                             duration=3.5)
        rig = scenario_rig(sc)
        runs[ref] = (run_scenario(sc), reference_source(sc, rig).complete)
    return runs


@pytest.mark.parametrize("ref", ["dynamic", "settled"])
def test_the_flexible_feedforward_tracks_the_design_plant_it_inverts(design_runs, ref):
    """The design plant, ideal sensors, L1: flexible follows its path (rho_d, plus the settled correction) to 1e-6 m
    and 1e-6 rad.

    The loop's only approximations are the first-order hold of the elastic force over the reference's 1 ms
    grid and the spline that plays it (5 h^4 max|f^(4)| / 384, about 1e-9 m), and the integrator; the full
    feedforward with the same dynamic reference misses by millimetres (the deflected load sharing, W)."""
    res, plan = design_runs[ref]
    path = res.signals["rho_d"] + np.array([np.interp(res.t, plan.t, plan.path_correction[:, c]) for c in range(3)]).T
    err = res.signals["rho"] - path
    assert res.summary["reference"] == ref
    assert np.max(np.hypot(err[:, 0], err[:, 1])) < 1e-6
    assert np.max(np.abs(err[:, 2])) < 1e-6
    assert np.max(np.abs(res.signals["tip_deflection"])) > 1e-3  # the links deflect as they should


def test_the_settled_reference_brings_the_links_to_rest(design_runs):
    """Settled: the design plant's links ring down 100 times less over the last second, for a path correction
    far below the tracking errors at stake (under 0.1 mm, 1 mrad).

    The correction zeroes the modes below 30 Hz to SETTLE_TOL = 1e-3; the factor 1e-2 leaves room for the two
    modes above the cut-off, which it does not treat. Without it, the design model rings at about 0.6 mm
    (1 % damping, the lowest mode at 4 Hz)."""
    dyn, settled = design_runs["dynamic"][0], design_runs["settled"][0]
    assert dyn.summary["residual_tip_rms_m"] > 1e-4
    assert settled.summary["residual_tip_rms_m"] < 1e-2 * dyn.summary["residual_tip_rms_m"]
    corr = design_runs["settled"][1].path_correction
    assert 0.0 < np.max(np.abs(corr[:, :2])) < 1e-4 and np.max(np.abs(corr[:, 2])) < 1e-3
    assert not np.any(design_runs["dynamic"][1].path_correction)


def test_with_rigid_links_flexible_is_full(line):
    """modes_per_link 0: tau_hat_e vanishes and rho_mud = rho_d, so the two runs agree to 1e-12 (m; relative
    for the torques, whose own round-off is 1e-16 of a few N m, summed over the run's 1000 steps)."""
    runs = {}
    for ff in ("full", "flexible"):
        sc = apply_overrides(line, plant="design", sensors="ideal", feedforward=ff, modes_per_link=0, duration=1.0)
        runs[ff] = run_scenario(sc)
    assert np.max(np.abs(runs["flexible"].signals["rho"] - runs["full"].signals["rho"])) < 1e-12
    tau = runs["full"].signals["tau"]
    assert np.max(np.abs(runs["flexible"].signals["tau"] - tau)) < 1e-12 * np.max(np.abs(tau))
    assert runs["full"].summary["max_error_m"] < 1e-6  # and both track: eqs. (39), (45) are the rigid rig's


def test_the_flexible_feedforward_needs_the_complete_reference(line, line_rig):
    with pytest.raises(ValueError, match="reference = 'complete'"):
        PassivityController(line_rig, C1=0.5, mu=0.8, M_P=[15.7, 15.7, 0.537], Omega_c=2.3, zeta=1.0,
                            feedforward="flexible")
    sc = dataclasses.replace(line, controller=dataclasses.replace(line.controller, feedforward="flexible",
                                                                  reference="static"))
    with pytest.raises(ValueError, match=r"controller\.reference = 'static'"):
        validate_scenario(sc)
    sc = dataclasses.replace(line, controller=dataclasses.replace(line.controller, feedforward="full",
                                                                  reference="settled"))
    with pytest.raises(ValueError, match=r"controller\.reference = 'settled'"):
        validate_scenario(sc)
    with pytest.raises(ValueError, match="too short to settle"):
        complete_reference(line_rig, manoeuvre_of(line, line_rig), C1=0.5, mu=0.8, feedforward="flexible",
                           duration=2.2, settle=True)


def test_the_complete_reference_converts_to_autodiff(line, line_rig):
    """The source with the complete reference and the controller reading it convert to AutoDiffXd (linearisable)."""
    sc = apply_overrides(line, feedforward="full", reference="static", duration=0.5)
    src = reference_source(sc, line_rig)
    ad = src.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ctx.SetTime(0.3)
    value = np.array([x.value() for x in ad.GetOutputPort("rho_mud").Eval(ctx)])
    assert value == pytest.approx(src.GetOutputPort("rho_mud").Eval(_at(src, 0.3)), abs=1e-15)
    ctl = PassivityController(line_rig, C1=0.5, mu=0.8, M_P=[15.7, 15.7, 0.537], Omega_c=2.3, zeta=1.0,
                              feedforward="flexible", reference="complete")
    assert ctl.ToAutoDiffXd().HasInputPort("tau_hat_e")


def _at(system, t):
    ctx = system.CreateDefaultContext()
    ctx.SetTime(t)
    return ctx


def test_the_dynamic_elastic_motion_agrees_with_an_adaptive_integrator(line, line_rig):
    """Eq. (47) with the paper's feedforward, integrated independently by scipy's RK45 at rtol 1e-10 with the
    force evaluated exactly in time (the rigid path, eq. 46's map G, the load sharing at the deflected angles):
    q_ed on the 2 ms grid agrees to 1e-4 of its size (the grid's first-order hold is O(h^2) of the force's
    curvature over the lowest period)."""
    from scipy.integrate import solve_ivp

    from drake_flexloop.control.load_sharing import load_sharing_torques
    from drake_flexloop.model.dynamics_kernel import flexible_modes_maps
    from drake_flexloop.model.modal import modal_analysis, structural_damping_matrix

    m = manoeuvre_of(line, line_rig)
    M_P = np.asarray(line_rig.params.controller.M_P)
    ref = complete_reference(line_rig, m, C1=0.5, mu=0.8, feedforward="paper", kind="dynamic", duration=1.2,
                             step=2e-3)
    ma = modal_analysis(line_rig, line_rig.reference_pose)
    D = structural_damping_matrix(line_rig, line_rig.params.flexibility.structural_damping(),
                                  line_rig.reference_pose, modes=ma)
    Minv = np.linalg.inv(ma.M_ee_hat)
    n = line_rig.n_e

    def rhs(t, x):
        theta_r = m.theta_d(t)
        G, H = flexible_modes_maps(line_rig, theta_r)
        tau = load_sharing_torques(line_rig, theta_r - H @ x[:n], M_P * m.eval(t)[2], C1=0.5)
        return np.concatenate([x[n:], Minv @ (G @ tau - D @ x[n:] - line_rig.K_ee @ x[:n])])

    sol = solve_ivp(rhs, (0.0, 1.2), np.zeros(2 * n), t_eval=ref.t, rtol=1e-10, atol=1e-14)
    assert np.max(np.abs(sol.y[:n].T - ref.q_e)) < 1e-4 * np.max(np.abs(ref.q_e))


def test_a_rigid_rig_settles_to_nothing_and_an_odd_duration_gets_an_even_grid(line):
    rig0 = scenario_rig(apply_overrides(line, modes_per_link=0))
    ref = complete_reference(rig0, manoeuvre_of(line, rig0), C1=0.5, mu=0.8, feedforward="flexible",
                             duration=2.6, settle=True)
    assert not np.any(ref.path_correction) and ref.q_e.shape == (ref.t.size, 0)
    ref = complete_reference(rig0, manoeuvre_of(line, rig0), C1=0.5, mu=0.8, feedforward="full", kind="static",
                             duration=1.0004)
    assert ref.t[-1] == 1.0004 and np.allclose(np.diff(ref.t), np.diff(ref.t)[0], rtol=1e-12)


def test_the_flexible_feedforward_refuses_the_exact_estimator(line):
    sc = dataclasses.replace(line, sensors="ideal", estimator="exact",
                             controller=dataclasses.replace(line.controller, feedforward="flexible"))
    with pytest.raises(ValueError, match="estimator = 'exact'"):
        validate_scenario(sc)


def test_a_controller_keeps_the_nominal_rig_when_the_plant_has_errors(line):
    """build_scenario(design_rig=...): the complete reference is the nominal rig's, not the erroneous plant's."""
    from drake_flexloop.experiments.simulation import build_scenario
    from drake_flexloop.model.rig_variants import scale_EI

    sc = apply_overrides(line, plant="design", sensors="ideal", feedforward="full", reference="static", duration=0.5)
    nominal = scenario_rig(sc)
    stiffer = scenario_rig(sc, lambda p: scale_EI(p, 2.0))
    built = build_scenario(sc, rig=stiffer, design_rig=nominal, warm=False)
    plan = built.source.complete
    assert np.array_equal(plan.q_e, reference_source(sc, nominal).complete.q_e)
    assert not np.allclose(plan.q_e, reference_source(sc, stiffer).complete.q_e)
    # and the full feedforward's rigid model is the nominal payload's, not a heavier plant's
    from drake_flexloop.model.rig_variants import scale_payload

    heavier = scenario_rig(sc, lambda p: scale_payload(p, 1.2))
    built = build_scenario(sc, rig=heavier, design_rig=nominal, warm=False)
    rho = nominal.reference_pose
    M = built.controller._model0.mass_matrix(rho)
    assert np.allclose(M, paper_model_mass(sc, nominal, rho)) and not np.allclose(M, paper_model_mass(sc, heavier, rho))


def paper_model_mass(sc, rig, rho):
    from drake_flexloop.experiments.simulation import paper_controller

    return paper_controller(sc, rig)._model0.mass_matrix(rho)


def test_the_design_plant_follows_a_given_path_correction(line):
    """path_correction: the flexible feedforward inverts rho_d + delta, a 1 mm x bump centred at 1 s; the design
    plant follows it to 1e-6 m as it follows rho_d (the hook of the iterative learning)."""
    def bump(t):
        u = (np.asarray(t) - 1.0) / 0.3
        inside = np.abs(u) < 1
        v = np.where(inside, 1 - u * u, 0.0)
        d = np.zeros((u.size, 3))
        r = np.zeros((u.size, 3))
        a = np.zeros((u.size, 3))
        d[:, 0] = 1e-3 * v**3
        r[:, 0] = 1e-3 * np.where(inside, -6 * u * v * v, 0.0) / 0.3
        a[:, 0] = 1e-3 * np.where(inside, -6 * v * v + 24 * u * u * v, 0.0) / 0.09
        return d, r, a

    from drake_flexloop.experiments.simulation import build_scenario

    sc = apply_overrides(line, plant="design", sensors="ideal", feedforward="flexible", duration=2.0)
    res = run_scenario(sc, built=build_scenario(sc, path_correction=bump))
    err = res.signals["rho"] - res.signals["rho_d"] - bump(res.t)[0]
    assert np.max(np.abs(bump(res.t)[0])) == pytest.approx(1e-3)
    assert np.max(np.hypot(err[:, 0], err[:, 1])) < 1e-6 and np.max(np.abs(err[:, 2])) < 1e-6
