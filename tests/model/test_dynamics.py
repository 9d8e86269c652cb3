"""Tests of drake_flexloop.model.dynamics: M(q), f_non, and constrained forward dynamics (eqs. 2, 10-18)."""

import numpy as np
import pytest

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.modal_integrals import gauss_legendre
from drake_flexloop.model.modal import reference_configuration
from drake_flexloop.model.rig import FLEX_BODIES, build_rig


@pytest.fixture(scope="module", params=[0, 2, 4])
def rig(request, rig_params):
    return build_rig(rig_params, modes_per_link=request.param)


def _random_state(rig, rng, closed=False):
    q = reference_configuration(rig, [-0.3 + 0.15 * rng.uniform(-1, 1), 0.75 + 0.1 * rng.uniform(-1, 1), 0.2 * rng.uniform(-1, 1)])
    q[6:] = 0.01 * rng.standard_normal(rig.n_e)
    qdot = rng.standard_normal(rig.n)
    qdot[6:] *= 0.5
    if closed:
        # a rate that satisfies J_c qdot = 0: qdot = R zdot
        Jc = kin.constraint_jacobian(rig, q)
        qdot = dyn.null_space_basis(rig, Jc) @ rng.standard_normal(rig.n - 3)
    return q, qdot


def _mass_elements(rig, q, n_gauss=64):
    """Independent description of every mass element at q: positions and angles.

    Returns (points (k, 2), masses (k,), angles (j,), inertias (j,)): translating
    masses (rotor and stator mass centres, link Gauss points) and rotating
    centroidal inertias (rotors, stators, payload), built from the forward
    kinematics alone, not from the mass-matrix code.
    """
    cs = kin.chain_state(rig, q)
    pts, ms, angs, Js = [], [], [], []
    slot = {b: k for k, b in enumerate(FLEX_BODIES)}
    for b in range(5):
        p, R, beta = cs.p[b], cs.R[b], cs.beta[b]
        pts.append(p + R @ [rig.rotor_com[b], 0.0])
        ms.append(rig.rotor_mass[b])
        angs.append(beta)
        Js.append(rig.rotor_inertia_cm[b])
        if b in slot:
            bas = rig.bases[slot[b]]
            x, w = gauss_legendre(n_gauss, bas.length)
            v = bas.values(x) @ cs.Q[b] if rig.N else np.zeros_like(x)
            link = np.column_stack([rig.rotor_length[b] + x, v])
            pts.extend(p + link @ R.T)
            rho_l = rig.params.bodies.__getattribute__(("B1", "B2", "B4", "B5")[slot[b]]).link.mass / bas.length
            ms.extend(rho_l * w)
            vt = bas.tip_values() @ cs.Q[b] if rig.N else 0.0
            vpt = bas.tip_slopes() @ cs.Q[b] if rig.N else 0.0
            tip = np.array([rig.tip_x[b], vt])
            st = tip + rig.stator_com[b] * np.array([np.cos(vpt), np.sin(vpt)])
            pts.append(p + R @ st)
            ms.append(rig.stator_mass[b])
            angs.append(beta + vpt)
            Js.append(rig.stator_inertia_cm[b])
    return np.array(pts), np.array(ms), np.array(angs), np.array(Js)


def test_mass_matrix_symmetric_positive_definite(rig):
    """M(q) is symmetric positive definite at random deformed configurations."""
    rng = np.random.default_rng(10)
    for _ in range(5):
        q, _ = _random_state(rig, rng)
        M = dyn.mass_matrix(rig, q)
        # symmetric to round-off of the assembly (entries up to ~10 kg m^2)
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0


def test_kinetic_energy_equals_sum_over_mass_elements(rig):
    """1/2 qdot^T M qdot equals the kinetic energy of all mass elements from finite-differenced positions."""
    rng = np.random.default_rng(11)
    q, qdot = _random_state(rig, rng)
    h = 1e-6
    Pp, m, Ap, J = _mass_elements(rig, q + h * qdot)
    Pm, _, Am, _ = _mass_elements(rig, q - h * qdot)
    v = (Pp - Pm) / (2 * h)
    w = (Ap - Am) / (2 * h)
    T_elements = 0.5 * np.sum(m * np.sum(v**2, axis=1)) + 0.5 * np.sum(J * w**2)
    T_elements += 0.5 * np.sum(rig.motor_inertia * qdot[:6] ** 2)  # motors on relative rates
    T_matrix = dyn.kinetic_energy(rig, q, qdot)
    # central differences: relative error ~ h^2 ~ 1e-12 plus round-off 1e-16/h = 1e-10;
    # 64 Gauss points integrate the link exactly to ~1e-14 for these modes.
    assert T_matrix == pytest.approx(T_elements, rel=1e-8)


def test_nonlinear_forces_match_lagrangian_form(rig):
    """f_non equals -Mdot qdot + 1/2 d(qdot^T M qdot)/dq, evaluated by central differences."""
    rng = np.random.default_rng(12)
    q, qdot = _random_state(rig, rng)
    h = 1e-6
    Mdot_qdot = (dyn.mass_matrix(rig, q + h * qdot) - dyn.mass_matrix(rig, q - h * qdot)) @ qdot / (2 * h)
    dT = np.zeros(rig.n)
    for i in range(rig.n):
        e = np.zeros(rig.n)
        e[i] = h
        dT[i] = (qdot @ dyn.mass_matrix(rig, q + e) @ qdot - qdot @ dyn.mass_matrix(rig, q - e) @ qdot) / (2 * h)
    f_lagrange = -Mdot_qdot + 0.5 * dT
    f_non = dyn.nonlinear_forces(rig, q, qdot)
    scale = max(1.0, np.max(np.abs(f_lagrange)))
    # central differences of M (entries ~1) with h = 1e-6: error ~1e-9 of the scale
    np.testing.assert_allclose(f_non, f_lagrange, atol=1e-7 * scale)


def test_lilly_orin_and_null_space_agree(rig):
    """Lilly-Orin (10-12) and null-space (13-18) give the same qddot, and J_c qddot + Jdot_c qdot = 0."""
    rng = np.random.default_rng(13)
    for _ in range(3):
        q, qdot = _random_state(rig, rng, closed=True)
        tau = rng.standard_normal(6)
        a_lo = dyn.forward_dynamics_lilly_orin(rig, q, qdot, tau)
        a_ns = dyn.forward_dynamics_null_space(rig, q, qdot, tau)
        scale = np.max(np.abs(a_lo.qddot))
        # both are exact solutions of the same linear system; they differ by round-off
        # amplified by cond(M) (~1e6 with stiff elastic coordinates)
        np.testing.assert_allclose(a_ns.qddot, a_lo.qddot, atol=1e-8 * scale)
        terms = dyn.open_chain_terms(rig, q, qdot)
        np.testing.assert_allclose(terms.J_c @ a_lo.qddot + terms.Jc_dot_qdot, 0.0, atol=1e-9 * scale)
        np.testing.assert_allclose(terms.J_c @ a_ns.qddot + terms.Jc_dot_qdot, 0.0, atol=1e-9 * scale)


def test_lilly_orin_constraint_force_is_consistent(rig):
    """The Lilly-Orin lambda satisfies eq. (2): M qddot + K q = [tau; 0] + f_non + J_c^T lambda."""
    rng = np.random.default_rng(14)
    q, qdot = _random_state(rig, rng, closed=True)
    tau = rng.standard_normal(6)
    a = dyn.forward_dynamics_lilly_orin(rig, q, qdot, tau)
    terms = dyn.open_chain_terms(rig, q, qdot)
    lhs = terms.M @ a.qddot + dyn.stiffness_matrix(rig) @ q
    rhs = np.concatenate([tau, np.zeros(rig.n_e)]) + terms.f_non + terms.J_c.T @ a.lam
    np.testing.assert_allclose(lhs, rhs, atol=1e-9 * max(1.0, np.max(np.abs(rhs))))


def test_baumgarte_drives_closure_error(rig_params):
    """With Baumgarte rate a, the closure acceleration obeys gddot = -2 a gdot - a^2 g."""
    rig = build_rig(rig_params, modes_per_link=2)
    rng = np.random.default_rng(15)
    q, qdot = _random_state(rig, rng)  # not closed, rates not consistent
    a = 20.0
    out = dyn.forward_dynamics_lilly_orin(rig, q, qdot, np.zeros(6), baumgarte_rate=a)
    terms = dyn.open_chain_terms(rig, q, qdot)
    gdd = terms.J_c @ out.qddot + terms.Jc_dot_qdot
    np.testing.assert_allclose(gdd, -2 * a * out.gdot - a**2 * out.g, atol=1e-8)


def test_motor_inertia_acts_on_relative_rates(rig_params):
    """Only the motor term couples to a single relative joint rate: M[n, n] grows by I_m,n, off-diagonals do not."""
    import dataclasses

    rig = build_rig(rig_params, modes_per_link=2)
    zero = dataclasses.replace(rig_params, motors=dataclasses.replace(rig_params.motors, rotor_inertia=(0.0,) * 6))
    rig0 = build_rig(zero, modes_per_link=2)
    q = reference_configuration(rig)
    dM = dyn.mass_matrix(rig, q) - dyn.mass_matrix(rig0, q)
    np.testing.assert_allclose(dM, np.diag(np.r_[rig.motor_inertia, np.zeros(rig.n_e)]), atol=1e-15)


def test_bad_inputs_raise(rig_params):
    """A wrong-length q or tau raises ValueError naming it."""
    rig = build_rig(rig_params, modes_per_link=2)
    q = reference_configuration(rig)
    with pytest.raises(ValueError, match="q must"):
        dyn.mass_matrix(rig, q[:-1])
    with pytest.raises(ValueError, match="tau"):
        dyn.forward_dynamics_lilly_orin(rig, q, np.zeros(rig.n), np.zeros(5))
