"""Tests of drake_flexloop.systems.passivity_controller: the control law (54) with (28), (48), (53)."""

import numpy as np
import pytest
import scipy.integrate
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.dynamics import forward_dynamics_null_space
from drake_flexloop.control.gains import gains_from_eq56
from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.passivity_controller import (
    PassivityController,
    PassivityController_,
    passivity_controller_from_params,
)
from drake_flexloop.model.kinematics import rigid_arm_jacobians
from drake_flexloop.model.task_space import task_space_coriolis, task_space_mass_matrix, task_space_model
from drake_flexloop.control.trajectories import manoeuvre_from_params

M_P = np.array([15.7, 15.7, 0.537])
INPUTS = ("rho_mu", "rho_mu_dot", "rho", "rho_dot", "theta", "rho_d", "rhodot_d", "rhoddot_d")


@pytest.fixture(scope="module")
def rig0(rig_params):
    return build_rig(rig_params, modes_per_link=0)


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


def _controller(rig, rig0, feedforward="paper", C1=0.5, zeta=1.0, **kw):
    return PassivityController(rig, C1=C1, mu=0.8, M_P=M_P, Omega_c=2.3, zeta=zeta, feedforward=feedforward, rig0=rig0, **kw)


def _signals(rig, rng, errors=True):
    """Input values near the reference pose: theta is the rigid IK of rho (the loop closed)."""
    rho_d = rig.reference_pose + rng.uniform(-1, 1, 3) * [0.1, 0.1, 0.2]
    rho = rho_d + (rng.standard_normal(3) * [0.01, 0.01, 0.03] if errors else 0.0)
    s = {
        "rho_d": rho_d,
        "rhodot_d": rng.standard_normal(3) * [0.2, 0.2, 0.5],
        "rhoddot_d": rng.standard_normal(3) * [1.0, 1.0, 2.0],
        "rho": rho,
        "rho_dot": rng.standard_normal(3) * [0.2, 0.2, 0.5],
        "theta": kin.rigid_inverse_kinematics(rig, rho),
    }
    if errors:
        s["rho_mu"] = rho + rng.standard_normal(3) * [0.005, 0.005, 0.01]
        s["rho_mu_dot"] = s["rho_dot"] + rng.standard_normal(3) * 0.05
    else:
        s["rho_mu"] = s["rho_d"].copy()
        s["rho_mu_dot"] = s["rhodot_d"].copy()
    return s


def _eval(controller, signals, context=None):
    context = context or controller.CreateDefaultContext()
    for name in INPUTS:
        controller.GetInputPort(name).FixValue(context, signals[name])
    tau = controller.GetOutputPort("tau").Eval(context).copy()
    tau_hat = controller.GetOutputPort("tau_hat").Eval(context).copy()
    return tau, tau_hat


def test_ports(rig2, rig0):
    """The controller has the eight input ports and two output ports of the design, with their sizes."""
    c = _controller(rig2, rig0)
    sizes = {c.get_input_port(i).get_name(): c.get_input_port(i).size() for i in range(c.num_input_ports())}
    assert sizes == {"rho_mu": 3, "rho_mu_dot": 3, "rho": 3, "rho_dot": 3, "theta": 6, "rho_d": 3, "rhodot_d": 3, "rhoddot_d": 3}
    outs = {c.get_output_port(i).get_name(): c.get_output_port(i).size() for i in range(c.num_output_ports())}
    assert outs == {"tau": 6, "tau_hat": 3}
    assert c.num_continuous_states() == 0 and c.num_discrete_state_groups() == 0


def test_zero_error_paper_feedforward_is_M_P_rhoddot_d(rig2, rig0):
    """With zero errors and the paper's feedforward, tau_hat = M_P rhoddot_d."""
    rng = np.random.default_rng(0)
    c = _controller(rig2, rig0, "paper")
    for _ in range(5):
        s = _signals(rig2, rng, errors=False)
        _, tau_hat = _eval(c, s)
        np.testing.assert_allclose(tau_hat, M_P * s["rhoddot_d"], rtol=1e-14, atol=1e-14)


def test_zero_error_full_feedforward_is_task_space_inverse_dynamics(rig2, rig0):
    """With zero errors and the full feedforward, tau_hat = M_rhorho(rho) rhoddot_d + C_rho(rho, rhodot) rhodot_d."""
    rng = np.random.default_rng(1)
    c = _controller(rig2, rig0, "full")
    for _ in range(5):
        s = _signals(rig2, rng, errors=False)
        _, tau_hat = _eval(c, s)
        ref = task_space_mass_matrix(rig0, s["rho"]) @ s["rhoddot_d"] + task_space_coriolis(rig0, s["rho"], s["rho_dot"]) @ s["rhodot_d"]
        np.testing.assert_allclose(tau_hat, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_feedback_is_eq54(rig2, rig0):
    """With errors, tau_hat = M (rhoddot_d - Lambda edot) + C (rhodot_d - Lambda e) - K_d (edot + Lambda e)."""
    rng = np.random.default_rng(2)
    Lambda, K_d = gains_from_eq56(M_P, 2.3, 1.3)
    for ff in ("paper", "full"):
        c = PassivityController(rig2, C1=0.5, mu=0.8, M_P=M_P, Lambda=Lambda, K_d=K_d, feedforward=ff, rig0=rig0)
        s = _signals(rig2, rng)
        _, tau_hat = _eval(c, s)
        e = s["rho_mu"] - s["rho_d"]
        ed = s["rho_mu_dot"] - s["rhodot_d"]
        if ff == "paper":
            M, C = np.diag(M_P), np.zeros((3, 3))
        else:
            M, C = task_space_mass_matrix(rig0, s["rho"]), task_space_coriolis(rig0, s["rho"], s["rho_dot"])
        ref = M @ (s["rhoddot_d"] - Lambda @ ed) + C @ (s["rhodot_d"] - Lambda @ e) - K_d @ (ed + Lambda @ e)
        np.testing.assert_allclose(tau_hat, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())


def test_phi_error_is_wrapped(rig2, rig0):
    """An orientation error across +-pi counts as the short way round (-0.02 rad, not 2 pi - 0.02)."""
    c = _controller(rig2, rig0, "paper")
    s = _signals(rig2, np.random.default_rng(3), errors=False)
    s["rhoddot_d"] = np.zeros(3)
    s["rho_d"] = np.array([-0.3, 0.8, -np.pi + 0.01])
    s["rho_mu"] = np.array([-0.3, 0.8, np.pi - 0.01])
    _, tau_hat = _eval(c, s)
    Lambda, K_d = gains_from_eq56(M_P, 2.3, 1.0)
    np.testing.assert_allclose(tau_hat[2], -K_d[2, 2] * Lambda[2, 2] * (-0.02), rtol=1e-9)


@pytest.mark.parametrize("C1", [0.25, 0.5, 0.75, 0.01])
def test_torques_share_the_load_as_C1_to_C2(rig2, rig0, C1):
    """Each arm's task-space wrench J_itheta^-T tau_i is C_i tau_hat, so the two add up to tau_hat (28)."""
    rng = np.random.default_rng(4)
    c = _controller(rig2, rig0, "paper", C1=C1)
    s = _signals(rig2, rng)
    # measured angles slightly off the rigid IK: the Jacobians follow the measured theta
    s["theta"] = s["theta"] + rng.standard_normal(6) * 0.01
    tau, tau_hat = _eval(c, s)
    J = kin.arm_jacobians(rig2, np.concatenate([s["theta"], np.zeros(rig2.n_e)]))
    w1 = np.linalg.solve(J["J_1theta"].T, tau[:3])
    w2 = np.linalg.solve(J["J_2theta"].T, tau[3:])
    # cond(J_itheta) ~ 10: round-off ~1e-15 relative.
    np.testing.assert_allclose(w1, C1 * tau_hat, rtol=1e-12, atol=1e-13 * np.abs(tau_hat).max())
    np.testing.assert_allclose(w2, (1 - C1) * tau_hat, rtol=1e-12, atol=1e-13 * np.abs(tau_hat).max())
    np.testing.assert_allclose(w1 + w2, tau_hat, rtol=1e-12)


def test_paper_law_does_not_depend_on_the_gain_branch(rig2, rig0):
    """With M_rhorho = M_P and C_rho = 0 only K_d + M_P Lambda and K_d Lambda enter, which (56) fixes."""
    s = _signals(rig2, np.random.default_rng(5))
    out = []
    for branch in ("small_lambda", "large_lambda"):
        Lambda, K_d = gains_from_eq56(M_P, 2.3, 1.7, branch=branch)
        c = PassivityController(rig2, C1=0.5, mu=0.8, M_P=M_P, Lambda=Lambda, K_d=K_d, rig0=rig0)
        out.append(_eval(c, s)[1])
    np.testing.assert_allclose(out[0], out[1], rtol=1e-13)


def test_direct_feedthrough(rig2, rig0):
    """Outputs depend on inputs without delay; tau_hat ignores theta, and the paper law ignores rho, rho_dot."""
    for ff in ("paper", "full"):
        c = _controller(rig2, rig0, ff)
        ti = {n: c.GetInputPort(n).get_index() for n in INPUTS}
        tau = c.GetOutputPort("tau").get_index()
        tau_hat = c.GetOutputPort("tau_hat").get_index()
        for n in ("rho_mu", "rho_mu_dot", "rho_d", "rhodot_d", "rhoddot_d"):
            assert c.HasDirectFeedthrough(ti[n], tau) and c.HasDirectFeedthrough(ti[n], tau_hat)
        assert c.HasDirectFeedthrough(ti["theta"], tau)
        assert not c.HasDirectFeedthrough(ti["theta"], tau_hat)
        for n in ("rho", "rho_dot"):
            assert c.HasDirectFeedthrough(ti[n], tau_hat) == (ff == "full")


def test_paper_law_runs_with_rho_unconnected(rig2, rig0):
    """With the paper's feedforward the rho and rho_dot ports may stay unconnected."""
    c = _controller(rig2, rig0, "paper")
    ctx = c.CreateDefaultContext()
    s = _signals(rig2, np.random.default_rng(6))
    for n in INPUTS:
        if n not in ("rho", "rho_dot"):
            c.GetInputPort(n).FixValue(ctx, s[n])
    assert np.all(np.isfinite(c.GetOutputPort("tau").Eval(ctx)))


@pytest.mark.parametrize("feedforward", ["paper", "full"])
def test_autodiff_conversion_and_gradient(rig2, rig0, feedforward):
    """ToAutoDiffXd works and the gradient of tau with respect to all 27 inputs matches central differences."""
    c = _controller(rig2, rig0, feedforward, C1=0.3, zeta=1.4)
    ad = c.ToAutoDiffXd()
    assert isinstance(ad, PassivityController_[AutoDiffXd])
    assert ad.C1 == c.C1 and ad.feedforward == feedforward
    s = _signals(rig2, np.random.default_rng(7))
    x = np.concatenate([s[n] for n in INPUTS])
    sizes = [len(s[n]) for n in INPUTS]
    X = InitializeAutoDiff(x)[:, 0]
    ctx = ad.CreateDefaultContext()
    k = 0
    for n, m in zip(INPUTS, sizes):
        ad.GetInputPort(n).FixValue(ctx, X[k:k + m])
        k += m
    out = np.concatenate([ad.GetOutputPort("tau").Eval(ctx), ad.GetOutputPort("tau_hat").Eval(ctx)])
    G = ExtractGradient(out)

    fctx = c.CreateDefaultContext()

    def f(xv):
        parts = np.split(xv, np.cumsum(sizes)[:-1])
        return np.concatenate(_eval(c, dict(zip(INPUTS, parts)), fctx))

    np.testing.assert_allclose(ExtractValue(out)[:, 0], f(x), rtol=1e-13, atol=1e-12)
    h = 1e-6
    G_fd = np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)]).T
    # Central differences: truncation h^2 |f'''| and round-off 1e-16 |f| / h ~ 1e-9 for |f| ~ 10.
    np.testing.assert_allclose(G, G_fd, atol=1e-7 * np.abs(G).max())


@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(C1=0.0), "C1"),
        (dict(C1=1.0), "C1"),
        (dict(C1=1.5), "C1"),
        (dict(mu=-0.1), "mu"),
        (dict(mu=1.01), "mu"),
        (dict(zeta=0.4), "zeta >= 1"),
        (dict(feedforward="exact"), "feedforward"),
        (dict(M_P=[15.7, 15.7]), "M_P"),
        (dict(M_P=[15.7, 15.7, -0.5]), "M_P"),
        (dict(Omega_c=None, zeta=None), "Lambda and K_d"),
        (dict(Lambda=np.eye(3), K_d=np.eye(3)), "either"),
        (dict(Omega_c=None, zeta=None, Lambda=np.eye(3)), "both"),
        (dict(Omega_c=None, zeta=None, Lambda=np.eye(3), K_d=-np.eye(3)), "K_d"),
        (dict(Omega_c=None, zeta=None, Lambda=np.triu(np.ones((3, 3))), K_d=np.eye(3)), "Lambda"),
        (dict(Omega_c=-1.0), "Omega_c"),
    ],
)
def test_bad_parameters_raise(rig2, rig0, kwargs, word):
    """Out-of-range parameters raise ValueError naming the parameter and its valid range."""
    args = dict(C1=0.5, mu=0.8, M_P=M_P, Omega_c=2.3, zeta=1.0, feedforward="paper", rig0=rig0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        PassivityController(rig2, **args)


def test_from_params_uses_the_feasible_gains(rig2, rig_params):
    """The model file's controller block gives eq. (56) gains at zeta (not zeta_paper) and its C1."""
    c = passivity_controller_from_params(rig2, rig_params.controller, mu=rig_params.controller.mu_line)
    Lambda, K_d = gains_from_eq56(rig_params.controller.M_P, rig_params.controller.Omega_c, rig_params.controller.zeta)
    np.testing.assert_array_equal(c.Lambda, Lambda)
    np.testing.assert_array_equal(c.K_d, K_d)
    assert c.C1 == rig_params.controller.C1 and c.mu == rig_params.controller.mu_line and c.feedforward == "paper"


def _track_on_rigid_rig(rig0, controller, manoeuvre, t_end):
    """Closed loop of the rigid rig (null-space dynamics) and the controller, with rho_mu = rho.

    State z = (theta_1, thetadot_1); arm 2 follows by rigid IK (the loop stays
    closed exactly). Returns the times and the tracking error rho - rho_d.
    """
    model = task_space_model(rig0)
    ctx = controller.CreateDefaultContext()

    def state(z):
        th1, thd1 = z[:3], z[3:]
        rho, rd, _ = model.arm_motion(1, th1, thd1, np.zeros(3))
        theta = np.concatenate([th1, kin.rigid_inverse_kinematics(rig0, rho)[3:]])
        J = rigid_arm_jacobians(rig0, theta)
        qdot = np.concatenate([thd1, np.linalg.solve(J[1], rd)])
        return rho, rd, theta, qdot

    def rhs(t, z):
        rho, rd, theta, qdot = state(z)
        rho_d, rd_d, rdd_d = manoeuvre.eval(t)
        sig = dict(rho_mu=rho, rho_mu_dot=rd, rho=rho, rho_dot=rd, theta=theta, rho_d=rho_d, rhodot_d=rd_d, rhoddot_d=rdd_d)
        for n in INPUTS:
            controller.GetInputPort(n).FixValue(ctx, sig[n])
        tau = controller.GetOutputPort("tau").Eval(ctx)
        qdd = forward_dynamics_null_space(rig0, theta, qdot, tau).qddot
        return np.concatenate([qdot[:3], qdd[:3]])

    z0 = np.concatenate([kin.rigid_inverse_kinematics(rig0, manoeuvre.eval(0.0)[0])[:3], np.zeros(3)])
    t_eval = np.linspace(0.0, t_end, 81)
    sol = scipy.integrate.solve_ivp(rhs, (0.0, t_end), z0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t_eval)
    assert sol.success
    err = np.array([state(z)[0] - manoeuvre.eval(t)[0] for t, z in zip(sol.t, sol.y.T)])
    err[:, 2] = kin.wrap_angle(err[:, 2])
    return sol.t, err


def test_full_feedforward_tracks_exactly_on_the_rigid_rig(rig0, rig_params):
    """On the rigid rig with rho_mu = rho, the full feedforward (39, 45) tracks the line with zero error.

    Starting on the trajectory, s = rhotildedot + Lambda rhotilde obeys
    M s' + (C + K_d) s = 0 with s(0) = 0, so the error stays at the level of
    the integrator's tolerance (rtol 1e-11): below 1e-8 m and 1e-8 rad. The
    paper's feedforward M_P, which omits the arms and motors, leaves errors of
    millimetres to centimetres on the same manoeuvre (docs/model.md section 6).
    """
    line = manoeuvre_from_params(rig0, rig_params.trajectories, "line")
    full = passivity_controller_from_params(rig0, rig_params.controller, mu=1.0, feedforward="full", rig0=rig0)
    _, err = _track_on_rigid_rig(rig0, full, line, 3.0)
    assert np.abs(err).max() < 1e-8
    paper = passivity_controller_from_params(rig0, rig_params.controller, mu=1.0, feedforward="paper")
    _, err_p = _track_on_rigid_rig(rig0, paper, line, 3.0)
    assert np.abs(err_p[:, :2]).max() > 1e-3  # measured about 2 cm in x-y
