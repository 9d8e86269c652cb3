"""The linearised closed loop with the rig's signal conditioning on (docs/model.md sections 15-18).

Gauge filter (continuous and sampled), encoder rate filter (sampled), torque lag and viscous
friction: the filters' own poles, the limit of a very fast filter (the unfiltered eigenvalues), the
defaults bit-identical, and two independent constructions of each loop (Drake's whole-diagram
Linearize; the K_m-and-filter composition; a simulation of the sampled Drake diagram).
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_flexloop.analysis.closed_loop import (
    closed_loop,
    controller_gain,
    feedback_chain,
    gauge_filter_ss,
    linearize_plant,
    measurement_gain,
    sampled_loop_matrix,
)
from drake_flexloop.model.params import Actuators
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_validation import validate_rig
from drake_flexloop.systems.assembly import add_feedback, add_plant
from drake_flexloop.systems.passivity_controller import passivity_controller_from_params
from drake_flexloop.systems.sensor_model import gauge_strain_matrix

MU, C1 = 0.8, 0.5


def _with(params, actuators=None, **sensors):
    out = dataclasses.replace(params, sensors=dataclasses.replace(params.sensors, **sensors))
    if actuators is not None:
        out = dataclasses.replace(out, actuators=actuators)
    return validate_rig(out)


def _lp(params):
    return linearize_plant(build_rig(params, modes_per_link=2, basis="legendre"))


def _matched(a, b):
    """Pairs a[i], b[j] of two eigenvalue sets of equal size, by least total distance."""
    i, j = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    return a[i], b[j]


@pytest.fixture(scope="module")
def plain(rig_params):
    return _lp(rig_params)


# --- (1) gauge filter, continuous -------------------------------------------------


@pytest.mark.parametrize("order", [1, 2])
def test_gauge_filter_block_has_the_filter_poles(rig_params, order):
    """The measurement chain's states are the filter's: poles -2 pi f_c, or w(-zeta +- i sqrt(1 - zeta^2)), six each."""
    fc = 150.0
    lp = _lp(_with(rig_params, gauge_filter_cutoff=fc, gauge_filter_order=order))
    w, z = 2.0 * math.pi * fc, lp.rig.params.sensors.gauge_filter_damping
    for A in (feedback_chain(lp.rig, lp.theta_bar, mu=MU, C1=C1, rho=lp.rho).A, gauge_filter_ss(lp.rig).A):
        assert A.shape == (6 * order, 6 * order)
        e = np.sort_complex(np.linalg.eigvals(A))
        if order == 1:
            np.testing.assert_allclose(e, -w, rtol=1e-14)
        else:
            want = np.sort_complex(np.array([w * complex(-z, s * math.sqrt(1 - z * z)) for s in (1, -1)] * 6))
            np.testing.assert_allclose(e, want, rtol=1e-12)


def test_fast_gauge_filter_recovers_the_unfiltered_loop(rig_params, plain):
    """f_c = 1e5 Hz (order 1): 6 eigenvalues near -w, the rest within a first-order bound of the unfiltered ones.

    The filter multiplies the strain and strain-rate channels by F(s) = w / (s + w): an eigenvalue
    lambda of the filtered loop solves det(lambda - A_cl - (F(lambda) - 1) B K_g C_g) = 0, with
    K_g C_g = K_qe C_qe + K_qed C_qed the unfiltered loop's gauge part. So, to first order,
    |delta lambda_i| <= kappa_i |F(lambda_i) - 1| ||B K_g C_g||_2, kappa_i = ||x_i|| ||y_i|| / |y_i^H x_i|
    the eigenvalue's condition number and |F - 1| = |lambda| / |lambda + w|; checked with a factor 10.
    """
    fc = 1e5
    w = 2.0 * math.pi * fc
    lp = _lp(_with(rig_params, gauge_filter_cutoff=fc, gauge_filter_order=1))
    res = closed_loop(lp, mu=MU, C1=C1)
    base = closed_loop(plain, mu=MU, C1=C1)
    assert res.n_states == base.n_states + 6
    lam = res.eigenvalues
    own = np.abs(lam + w) < 0.05 * w
    assert own.sum() == 6
    K = controller_gain(plain.rig, plain.theta_bar, mu=MU, C1=C1, rho=plain.rho)
    n_e = plain.rig.n_e
    g = np.r_[12:12 + 2 * n_e]
    E = plain.ss.B @ K[:, g] @ plain.ss.C[g]
    Acl = plain.ss.A + plain.ss.B @ K @ plain.ss.C
    mu0, yl, xr = scipy.linalg.eig(Acl, left=True, right=True)
    kappa = np.linalg.norm(yl, axis=0) * np.linalg.norm(xr, axis=0) / np.abs(np.sum(np.conj(yl) * xr, axis=0))
    bound = 10.0 * kappa * np.abs(mu0) / np.abs(mu0 + w) * np.linalg.norm(E, 2)
    rest = lam[~own]
    i, j = linear_sum_assignment(np.abs(mu0[:, None] - rest[None, :]))
    gap = np.abs(mu0[i] - rest[j])
    assert np.all(gap <= bound[i] + 1e-9 * np.abs(mu0[i])), np.max(gap - bound[i])
    i = int(np.argmax(mu0.real))
    assert abs(res.max_real - base.max_real) <= bound[i] + 1e-12
    # the bound is loose there (kappa ||B K_g C_g|| is large in [q, qdot] units); the shift itself is
    # of the order of the filter's delay |lambda| / w ~ 3e-6 times lambda
    assert abs(res.max_real - base.max_real) < 1e-4 * abs(base.max_real)


def test_filters_off_is_bit_identical_and_the_continuous_composition_agrees(rig_params, plain):
    """Continuous loop with a gauge filter (order 1), torque lag and viscous friction:
    feedback_chain's A_cl vs Drake's Linearize of the whole diagram, and vs K_m composed with the filter."""
    params = _with(rig_params, Actuators(torque_loop_bandwidth=300.0, viscous_friction=(0.05,) * 6),
                   gauge_filter_cutoff=100.0, gauge_filter_order=1)
    lp = _lp(params)
    res = closed_loop(lp, mu=MU, C1=C1, zeta_s=0.01, whole_diagram=True)
    assert res.n_states == 2 * lp.rig.n + 6 + 6
    assert res.cross_check["max_rel_diff"] < 1e-10
    # independent composition: the measured-signal gain K_m and the filter's own state space
    rig = lp.rig
    Km = measurement_gain(rig, lp.theta_bar, mu=MU, C1=C1, rho=lp.rho)
    g = gauge_filter_ss(rig)
    A, B, Cy = lp.damped_A(0.01), lp.ss.B, lp.ss.C
    n, n_e = A.shape[0], rig.n_e
    Cqe = Cy[12:12 + n_e]
    ng = g.A.shape[0]
    # tau = K_th theta + K_thd theta_dot + K_s y + K_sr ydot, ydot = A_g x_g + B_g q_e, y = C_g x_g
    top = A + B @ (Km[:, 0:6] @ Cy[0:6] + Km[:, 6:12] @ Cy[6:12] + Km[:, 18:24] @ g.C @ g.B @ Cqe)
    right = B @ (Km[:, 12:18] @ g.C + Km[:, 18:24] @ g.C @ g.A)
    Acl = np.block([[top, right], [g.B @ Cqe, g.A]])
    a, b = _matched(np.linalg.eigvals(Acl), res.eigenvalues)
    assert np.max(np.abs(a - b) / np.maximum(1.0, np.abs(a))) < 1e-6
    # without the filter, K_m on the measured signals is K on the plant signals
    S = gauge_strain_matrix(plain.rig)
    K0 = controller_gain(plain.rig, plain.theta_bar, mu=MU, C1=C1, rho=plain.rho)
    Km0 = measurement_gain(plain.rig, plain.theta_bar, mu=MU, C1=C1, rho=plain.rho)
    M = scipy.linalg.block_diag(np.eye(6), np.eye(6), S, S)
    np.testing.assert_allclose(Km0 @ M, K0, rtol=0, atol=1e-9 * np.max(np.abs(K0)))


# --- (2) encoder rate filter, sampled ------------------------------------------------


def test_rate_filter_block_closed_form(plain):
    """The rate-filter block alone (loop gains zero): r_k = a r_{k-1} + (1 - a) d_k, eigenvalue a six times,
    and its step response at the samples 1 - a^k through Phi's own recursion."""
    fr = 100.0
    T = float(plain.rig.params.sensors.sample_period)
    a = math.exp(-2.0 * math.pi * fr * T)
    rig = plain.rig
    rig_r = dataclasses.replace(rig, params=_with(rig.params, encoder_rate_filter_cutoff=fr))
    lp = dataclasses.replace(plain, rig=rig_r)
    Phi, _ = sampled_loop_matrix(lp, mu=MU, C1=C1)
    n, q = plain.ss.A.shape[0], 6 + rig.n_e
    r = np.s_[n + 2 * q:]
    np.testing.assert_allclose(np.linalg.eigvals(Phi[r, r]), a, rtol=1e-14)
    # theta steps by 1 at sample 0 and stays: d_1 = 1 / T, then 0; r_k = (1 - a) a^(k-1) / T.
    # Drive the filter rows of Phi with p_{k-1}, x held (theta_k = theta_{k-1} + 1 at k = 1 only).
    Cth = Phi[r, :n] * T / (1.0 - a)  # = C_theta
    assert np.allclose(Cth, plain.ss.C[0:6])
    zr = np.zeros(6)
    theta_prev, theta_now = np.zeros(6), np.ones(6)
    for k in range(1, 6):
        zr = Phi[r, r] @ zr + Phi[r, n:n + 6] @ theta_prev + (1.0 - a) / T * theta_now
        np.testing.assert_allclose(zr, (1.0 - a) * a ** (k - 1) / T, rtol=1e-13)
        theta_prev = theta_now
    # the rate filter replaces the theta_dot of u_k by r_{k-1}: Phi's r columns are B_d K_thd
    K = controller_gain(rig, plain.theta_bar, mu=MU, C1=C1, rho=plain.rho)
    from drake_flexloop.analysis.closed_loop import _zoh

    _, Bd = _zoh(plain.ss.A, plain.ss.B, T)
    np.testing.assert_allclose(Phi[:n, r], Bd @ K[:, 6:12], rtol=1e-12, atol=1e-14 * np.max(np.abs(Bd @ K[:, 6:12])))


def test_fast_rate_filter_recovers_the_unfiltered_sampled_loop(rig_params, plain):
    """f_r = 1e6 Hz gives a = 0: the sampled eigenvalues are the unfiltered ones plus six at z = 0
    (the stored theta_{k-2} that nothing reads)."""
    lp = _lp(_with(rig_params, encoder_rate_filter_cutoff=1e6))
    res = closed_loop(lp, mu=MU, C1=C1, zeta_s=0.01, sampled=True)
    base = closed_loop(plain, mu=MU, C1=C1, zeta_s=0.01, sampled=True)
    assert res.n_states == base.n_states + 6
    big_r, big_b = res.eigenvalues[np.abs(res.eigenvalues) > 1e-3], base.eigenvalues[np.abs(base.eigenvalues) > 1e-3]
    assert len(big_r) == len(big_b)
    a, b = _matched(big_r, big_b)
    assert np.max(np.abs(a - b)) < 1e-6  # defective (Baumgarte) clusters round to ~sqrt(eps)
    assert res.max_modulus == pytest.approx(base.max_modulus, rel=1e-12)
    assert res.verdict == base.verdict


def test_defaults_off_are_bit_identical(rig_params, plain):
    """With the filters null a filtered rig's closed-loop path gives the same numbers as before; here: explicit nulls."""
    lp = _lp(_with(rig_params, gauge_filter_cutoff=None, encoder_rate_filter_cutoff=None))
    for sampled in (False, True):
        a = closed_loop(plain, mu=MU, C1=C1, zeta_s=0.01, sampled=sampled)
        b = closed_loop(lp, mu=MU, C1=C1, zeta_s=0.01, sampled=sampled)
        assert np.array_equal(a.eigenvalues, b.eigenvalues) and a.max_real == b.max_real


# --- (3) the sampled loop against a simulation of the sampled Drake diagram ----------


@pytest.mark.parametrize("filters", [
    dict(gauge_filter_cutoff=100.0, gauge_filter_order=1, encoder_rate_filter_cutoff=100.0),
    dict(gauge_filter_cutoff=100.0, gauge_filter_order=1, encoder_rate_filter_cutoff=100.0,
         strain_rate_filter_cutoff=50.0),
    dict(strain_rate_filter_cutoff=50.0),
], ids=["gauge+encoder", "gauge+encoder+strain-rate", "strain-rate"])
def test_sampled_loop_matches_a_simulation_of_the_diagram(rig_params, filters):
    """Gauge filter (100 Hz, order 1), encoder rate filter (100 Hz), strain-rate filter (50 Hz) on, noise off,
    2^50 counts: the truth plant, gauge filter, SensorModel and torque hold simulated from rest + 1e-6 in
    q_e, and Phi^M applied to the state read at sample k0, agree at sample k0 + M to 1e-3 (an off-by-one
    period gives ~0.1)."""
    params = _with(rig_params, encoder_counts_per_rev=2**50, **filters)
    rig = build_rig(params, modes_per_link=2, basis="legendre")
    lp = linearize_plant(rig)
    Phi, T = sampled_loop_matrix(lp, mu=MU, C1=C1)
    b = DiagramBuilder()
    p = add_plant(b, rig, "truth")
    ctl = b.AddNamedSystem("controller", passivity_controller_from_params(rig, rig.params.controller, mu=MU, C1=C1))
    refs = {name: b.AddSystem(ConstantVectorSource(np.asarray(v, float))).get_output_port()
            for name, v in (("rho_d", lp.rho), ("rhodot_d", np.zeros(3)), ("rhoddot_d", np.zeros(3)))}
    fb = add_feedback(b, rig, ctl, mu=MU, C1=C1, sensors="sampled", noise=False, references=refs)
    fb.connect_plant(b, p)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    p.set_initial_pose(ctx, lp.rho)
    xbar = ctx.get_continuous_state_vector().CopyToVector()  # plant, then the gauge filter (zero)
    x0 = xbar.copy()
    x0[6:rig.n] += 1e-6 * np.random.default_rng(1).standard_normal(rig.n - 6)
    ctx.SetContinuousState(x0)
    sim = Simulator(d, ctx)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10, max_step_size=1e-4), sim)
    sim.Initialize()
    sc = fb.sensors.GetMyContextFromRoot(ctx)
    pbar = np.r_[lp.theta_bar, np.zeros(6)]

    def state():  # [x_k, p_{k-1}, p_{k-2}, r_{k-1}]: SensorModel's state before its update at t_k
        xs = sc.get_discrete_state_vector().value()
        return np.r_[ctx.get_continuous_state_vector().CopyToVector() - xbar, xs[0:12] - pbar, xs[12:24] - pbar,
                     xs[24:]]

    k0, M = 3, 30
    sim.AdvanceTo(k0 * T)
    z0 = state()
    sim.AdvanceTo((k0 + M) * T)
    z1 = state()
    pred = np.linalg.matrix_power(Phi, M) @ z0
    nc = len(xbar)
    for sl in (np.s_[:nc], np.s_[nc:nc + 12], np.s_[nc + 12:nc + 24], np.s_[nc + 24:]):
        assert np.linalg.norm(z1[sl] - pred[sl]) <= 1e-3 * np.linalg.norm(pred[sl])


def test_coulomb_friction_is_left_out(rig_params):
    """Coulomb friction is not linear: the linearised plant is the one without it (viscous kept)."""
    with_c = _lp(_with(rig_params, Actuators(viscous_friction=(0.05,) * 6, coulomb_friction=(0.2,) * 6)))
    without = _lp(_with(rig_params, Actuators(viscous_friction=(0.05,) * 6)))
    assert with_c.coulomb_omitted and not without.coulomb_omitted
    assert not any(with_c.rig.params.actuators.coulomb_friction)
    np.testing.assert_array_equal(with_c.ss.A, without.ss.A)


def test_linearised_plant_carries_the_rigs_structural_damping():
    """A rig with flexibility.damping ratio 2 % linearises to the undamped rig with zeta_s = 0.02 added.

    Two routes to the same modal damping at the reference pose: the plant's
    D_ee (docs/model.md section 11) inside ``linearize_plant``, and
    ``closed_loop``'s own ``zeta_s`` on the undamped plant. They agree to
    1e-6 relative (the modal problems are the same up to round-off); a
    linearisation that dropped the rig's damping differs by the whole
    damping (|d lambda| ~ 2 % of the largest |lambda|).
    """
    from drake_flexloop.model.params import StructuralDamping
    from drake_flexloop.model.rig_loading import load_rig

    p = load_rig()
    undamped = build_rig(p, modes_per_link=2, basis="legendre")
    damped = build_rig(dataclasses.replace(p, flexibility=dataclasses.replace(
        p.flexibility, damping=StructuralDamping(model="ratio", ratio=0.02))), modes_per_link=2, basis="legendre")
    a = np.sort_complex(closed_loop(linearize_plant(undamped), mu=0.8, C1=0.5, zeta_s=0.02).eigenvalues)
    b = np.sort_complex(closed_loop(linearize_plant(damped), mu=0.8, C1=0.5).eigenvalues)
    assert np.abs(a - b).max() < 1e-6 * np.abs(a).max()
