"""Tests of drake_flexloop.control.trajectories: the line and circle manoeuvres and the static deflections (47)."""

import math

import numpy as np
import pytest

from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.rig import build_rig
from drake_flexloop.control.trajectories import (
    circle_angle,
    circle_trajectory,
    line_trajectory,
    manoeuvre_from_params,
    quintic_blend,
    static_desired_deflections,
)


@pytest.fixture(scope="module")
def rig0(rig_params):
    return build_rig(rig_params, modes_per_link=0)


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


@pytest.fixture(scope="module")
def line(rig0, rig_params):
    return manoeuvre_from_params(rig0, rig_params.trajectories, "line")


@pytest.fixture(scope="module")
def circle(rig0, rig_params):
    return manoeuvre_from_params(rig0, rig_params.trajectories, "circle")


def _central_difference(f, t, h):
    return (f(t + h) - f(t - h)) / (2 * h)


# ---- line ---------------------------------------------------------------------


def test_line_endpoints_and_rest(line, rig_params):
    """The line starts and ends at the given poses at rest (zero rate and acceleration) and holds after T."""
    p = rig_params.trajectories.line
    T = p.duration
    for t, pose in ((0.0, p.start), (T, p.end), (-1.0, p.start), (T + 1.0, p.end)):
        rho, rd, rdd = line.eval(t)
        # IK then FK: round-off only.
        np.testing.assert_allclose(rho, pose, atol=1e-12)
        np.testing.assert_array_equal(rd, 0.0)
        np.testing.assert_array_equal(rdd, 0.0)
    assert line.duration == T


def test_line_rates_are_derivatives_of_the_path(line):
    """rhodot_d and rhoddot_d equal central differences of rho_d and rhodot_d."""
    t = np.linspace(0.05, line.duration - 0.05, 37)
    h = 1e-5
    _, rd, rdd = line.eval(t)
    fd_v = _central_difference(lambda s: line.eval(s)[0], t, h)
    fd_a = _central_difference(lambda s: line.eval(s)[1], t, h)
    # Truncation h^2/6 |rho'''| with |rho'''| < 10 m/s^3: < 2e-10; round-off 1e-16/h = 1e-11.
    np.testing.assert_allclose(rd, fd_v, atol=1e-8)
    np.testing.assert_allclose(rdd, fd_a, atol=1e-8)


def test_line_is_arm1_forward_kinematics_of_quintics(line, rig0):
    """rho_d = F_1(theta_1d, 0) with quintic joint angles, and rhodot_d = J_1theta thetadot_1d."""
    t = np.linspace(0.0, line.duration, 11)
    th1, thd1, _ = line.theta1(t)
    rho, rd, _ = line.eval(t)
    for k in range(t.size):
        q = np.zeros(6)
        q[:3] = th1[k]
        r1, _ = kin.rigid_forward_kinematics(rig0, q)
        np.testing.assert_allclose(rho[k], r1, atol=1e-13)
        J = kin.arm_jacobians(rig0, q)["J_1theta"]
        np.testing.assert_allclose(rd[k], J @ thd1[k], atol=1e-13)
    # quintic: values, and zero rate and acceleration at the ends
    b, db, ddb = quintic_blend(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(b, [0.0, 0.5, 1.0], atol=1e-15)
    np.testing.assert_allclose(db[[0, 2]], 0.0, atol=1e-15)
    np.testing.assert_allclose(ddb[[0, 2]], 0.0, atol=1e-15)


def test_line_theta_d_is_both_arms_rigid_ik(line, rig0):
    """theta_d holds arm 1's quintic and arm 2's rigid IK; the loop closes along the path."""
    t = np.linspace(0.0, line.duration, 21)
    theta = line.theta_d(t)
    rho, _, _ = line.eval(t)
    for k in range(t.size):
        r1, r2 = kin.rigid_forward_kinematics(rig0, theta[k])
        np.testing.assert_allclose(r1, rho[k], atol=1e-12)
        np.testing.assert_allclose(r2, rho[k], atol=1e-12)
        # arm 1's IK branch is the quintic's (the path never changes elbow)
        ik = kin.rigid_inverse_kinematics(rig0, rho[k])
        np.testing.assert_allclose(kin.wrap_angle(ik[:3] - theta[k, :3]), 0.0, atol=1e-10)
    assert line.theta_d(0.3).shape == (6,)


def test_line_path_bows_but_keeps_orientation(line):
    """The joint-space quintic path is not straight (y deviates by centimetres) and phi stays 0."""
    rho, _, _ = line.eval(np.linspace(0.0, line.duration, 201))
    dev = np.abs(rho[:, 1] - 0.8).max()
    assert 0.01 < dev < 0.1  # measured 54 mm
    np.testing.assert_allclose(rho[:, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize("which", ["start", "end"])
def test_unreachable_line_endpoint_raises(rig0, which):
    """An unreachable line endpoint raises UnreachablePoseError naming that endpoint."""
    poses = {"start": [-0.6, 0.8, 0.0], "end": [0.0, 0.8, 0.0]}
    poses[which] = [-0.3, 1.6, 0.0]
    with pytest.raises(kin.UnreachablePoseError, match=f"line_trajectory {which}"):
        line_trajectory(rig0, poses["start"], poses["end"], 2.0)


def test_bad_line_arguments_raise(rig0):
    """A non-positive duration or a malformed pose raises ValueError naming the parameter."""
    with pytest.raises(ValueError, match="duration"):
        line_trajectory(rig0, [-0.6, 0.8, 0.0], [0.0, 0.8, 0.0], 0.0)
    with pytest.raises(ValueError, match="start"):
        line_trajectory(rig0, [-0.6, 0.8], [0.0, 0.8, 0.0], 2.0)


# ---- circle -------------------------------------------------------------------


@pytest.mark.parametrize("T", [2.0, 3.7])
def test_circle_angle_is_continuous_to_second_order(T):
    """psi, psidot and psiddot are continuous at T and 4T (and at 0 and 5T where the motion rests)."""
    eps = 1e-9
    for tc in (0.0, T, 4 * T, 5 * T):
        lo = circle_angle(tc - eps, T)
        hi = circle_angle(tc + eps, T)
        # Over 2 eps the changes are bounded by the next derivative times 2 eps (< 1e-7).
        for a, b in zip(lo, hi):
            assert abs(float(a) - float(b)) < 1e-7
    # the phase values of docs/model.md section 7
    psi, psid, psidd = circle_angle(np.array([0.0, T, 4 * T, 5 * T]), T)
    np.testing.assert_allclose(psi, [math.pi / 2, 1.5 * math.pi, 7.5 * math.pi, 8.5 * math.pi], atol=1e-12)
    np.testing.assert_allclose(psid, [0.0, 2 * math.pi / T, 2 * math.pi / T, 0.0], atol=1e-12)
    np.testing.assert_allclose(psidd, 0.0, atol=1e-12)


def test_circle_angle_derivatives_and_symmetry():
    """psidot and psiddot are derivatives of psi, and psi(5T - t) = 9 pi - psi(t) on [0, T]."""
    T = 2.0
    t = np.concatenate([np.linspace(0.01, T - 0.01, 20), np.linspace(T + 0.01, 4 * T - 0.01, 20), np.linspace(4 * T + 0.01, 5 * T - 0.01, 20)])
    psi, psid, psidd = circle_angle(t, T)
    h = 1e-5
    # truncation h^2/6 |psi'''| ~ 1e-10 * (pi/T)^3 plus round-off 1e-15/h
    np.testing.assert_allclose(psid, _central_difference(lambda s: circle_angle(s, T)[0], t, h), atol=1e-8)
    np.testing.assert_allclose(psidd, _central_difference(lambda s: circle_angle(s, T)[1], t, h), atol=1e-8)
    s = np.linspace(0.0, T, 9)
    np.testing.assert_allclose(circle_angle(5 * T - s, T)[0], 9 * math.pi - circle_angle(s, T)[0], atol=1e-12)
    # psi is non-decreasing: the payload goes round one way
    assert np.all(np.diff(circle_angle(np.linspace(0, 5 * T, 1001), T)[0]) >= 0)


def test_circle_geometry_and_rates(circle, rig_params):
    """Every pose lies on the circle with phi = 0; speed r psidot; constant speed 2 pi r / T in the middle."""
    p = rig_params.trajectories.circle
    T, r, c = p.period, p.radius, np.array(p.center)
    assert circle.duration == 5 * T
    t = np.linspace(-0.5, 5 * T + 0.5, 1201)
    rho, rd, rdd = circle.eval(t)
    np.testing.assert_allclose(np.hypot(*(rho[:, :2] - c).T), r, atol=1e-14)
    np.testing.assert_array_equal(rho[:, 2], 0.0)
    _, psid, _ = circle_angle(t, T)
    np.testing.assert_allclose(np.hypot(rd[:, 0], rd[:, 1]), r * psid, atol=1e-14)
    mid = (t > T) & (t < 4 * T)
    np.testing.assert_allclose(np.hypot(rd[mid, 0], rd[mid, 1]), 2 * math.pi * r / T, rtol=1e-14)
    # centripetal acceleration r psidot^2 at constant rate
    np.testing.assert_allclose(np.hypot(rdd[mid, 0], rdd[mid, 1]), r * (2 * math.pi / T) ** 2, rtol=1e-12)
    # starts and ends at 12 o'clock, at rest
    for tt in (0.0, 5 * T):
        rho0, rd0, rdd0 = circle.eval(tt)
        np.testing.assert_allclose(rho0, [c[0], c[1] + r, 0.0], atol=1e-14)
        np.testing.assert_allclose(rd0, 0.0, atol=1e-14)
        np.testing.assert_allclose(rdd0, 0.0, atol=1e-14)
    # derivatives by central differences, away from the phase switches
    ts = np.linspace(0.1, 5 * T - 0.1, 40)
    h = 1e-5
    np.testing.assert_allclose(circle.eval(ts)[1], _central_difference(lambda s: circle.eval(s)[0], ts, h), atol=1e-9)
    np.testing.assert_allclose(circle.eval(ts)[2], _central_difference(lambda s: circle.eval(s)[1], ts, h), atol=1e-8)


def test_circle_theta_d_is_continuous_rigid_ik(circle, rig0):
    """theta_d along the circle closes the loop at rho_d and is continuous (unwrapped) in time."""
    t = np.linspace(0.0, circle.duration, 501)
    theta = circle.theta_d(t)
    rho, _, _ = circle.eval(t)
    for k in range(0, t.size, 50):
        r1, r2 = kin.rigid_forward_kinematics(rig0, theta[k])
        np.testing.assert_allclose(r1, rho[k], atol=1e-12)
        np.testing.assert_allclose(r2, rho[k], atol=1e-12)
    assert np.abs(np.diff(theta, axis=0)).max() < 0.2  # rad per 20 ms step: no 2 pi jumps


def test_unreachable_circle_raises(rig0):
    """A circle that leaves the workspace raises UnreachablePoseError naming centre and radius."""
    with pytest.raises(kin.UnreachablePoseError, match="radius"):
        circle_trajectory(rig0, [-0.3, 0.75], 0.6, 2.0)
    with pytest.raises(ValueError, match="period"):
        circle_trajectory(rig0, [-0.3, 0.75], 0.15, -1.0)
    with pytest.raises(ValueError, match="radius"):
        circle_trajectory(rig0, [-0.3, 0.75], 0.0, 2.0)


def test_unknown_manoeuvre_name_raises(rig0, rig_params):
    """manoeuvre_from_params accepts only 'line' and 'circle'."""
    with pytest.raises(ValueError, match="line"):
        manoeuvre_from_params(rig0, rig_params.trajectories, "square")


# ---- static deflections (47) --------------------------------------------------------


def test_static_deflections_solve_eq47(rig2, line):
    """q_ed solves K_ee q_ed = -[C1 J_1e, C2 J_2e]^T tau_hat at each pose; the tips are psi(l) . q_e."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, line.duration, 7)
    rho, _, _ = line.eval(t)
    tau_hat = rng.standard_normal((t.size, 3)) * [10.0, 10.0, 1.0]
    C1 = 0.25
    out = static_desired_deflections(rig2, rho, tau_hat, C1=C1)
    N = rig2.N
    for k in range(t.size):
        q = np.zeros(rig2.n)
        q[:6] = kin.rigid_inverse_kinematics(rig2, rho[k])
        J = kin.arm_jacobians(rig2, q)
        rhs = -np.concatenate([C1 * J["J_1e"].T @ tau_hat[k], (1 - C1) * J["J_2e"].T @ tau_hat[k]])
        np.testing.assert_allclose(rig2.K_ee @ out.q_ed[k], rhs, atol=1e-10 * np.abs(rhs).max())
        np.testing.assert_allclose(out.tip_link4[k], rig2.psi_tip[3] @ out.q_ed[k, 2 * N:3 * N], rtol=1e-14)
        np.testing.assert_allclose(out.tip_link5[k], rig2.psi_tip[4] @ out.q_ed[k, 3 * N:], rtol=1e-14)
    # linear in tau_hat; zero load gives zero deflection
    half = static_desired_deflections(rig2, rho, 0.5 * tau_hat, C1=C1)
    np.testing.assert_allclose(half.q_ed, 0.5 * out.q_ed, rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(static_desired_deflections(rig2, rho, 0 * tau_hat, C1=C1).q_ed, 0.0)


def test_static_deflections_are_a_held_payload_equilibrium(rig2):
    """With the payload held by both arms, torques (28) and q_ed balance the cut chain's generalized forces.

    Linear statics of eq. (2): [tau; -K_ee q_e] + J_1^T a + J_2^T b = 0 for some
    payload reactions a, b on arm 1 and arm 2 (J_i = dF_i/dq, 3 x n). Eq. (47)
    with Mhat_ee = O is that balance with a = -C1 tau_hat, b = -C2 tau_hat; here
    (a, b) come from a least-squares fit of all n equations, whose residual
    must vanish.
    """
    rho = rig2.reference_pose
    tau_hat = np.array([3.0, -2.0, 0.5])
    C1 = 0.3
    out = static_desired_deflections(rig2, rho, tau_hat, C1=C1)
    q = np.zeros(rig2.n)
    q[:6] = kin.rigid_inverse_kinematics(rig2, rho)
    ak = kin.arm_kinematics(rig2, q)
    J1, J2 = ak.J1[:, rig2.keep], ak.J2[:, rig2.keep]
    Jt = kin.arm_jacobians(rig2, q)
    tau = np.concatenate([C1 * Jt["J_1theta"].T @ tau_hat, (1 - C1) * Jt["J_2theta"].T @ tau_hat])
    Q = np.concatenate([tau, -rig2.K_ee @ out.q_ed[0]])
    A = np.hstack([J1.T, J2.T])  # (n, 6)
    ab, *_ = np.linalg.lstsq(A, -Q, rcond=None)
    # Round-off of a linear solve with cond(K_ee) ~ 1e4: residual ~1e-12 of |Q|.
    np.testing.assert_allclose(A @ ab, -Q, atol=1e-10 * np.abs(Q).max())
    np.testing.assert_allclose(ab[:3], -C1 * tau_hat, rtol=1e-9)
    np.testing.assert_allclose(ab[3:], -(1 - C1) * tau_hat, rtol=1e-9)


def test_static_deflections_bad_arguments(rig0, rig2):
    """A rigid rig, C1 outside (0, 1) or mismatched shapes raise ValueError."""
    rho = rig2.reference_pose
    with pytest.raises(ValueError, match="modes_per_link"):
        static_desired_deflections(rig0, rho, np.zeros(3), C1=0.5)
    with pytest.raises(ValueError, match="C1"):
        static_desired_deflections(rig2, rho, np.zeros(3), C1=1.0)
    with pytest.raises(ValueError, match="tau_hat"):
        static_desired_deflections(rig2, rho, np.zeros((2, 3)), C1=0.5)
