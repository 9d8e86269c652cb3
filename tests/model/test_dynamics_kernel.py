"""Tests of drake_flexloop.model.dynamics_kernel: the one source of eq. (2), checked by identities and by
methods that share none of its code.

The kernel ``_assemble`` gives M, f, J_c, Jdot_c qdot, g and gdot compiled (floats) and as its generic form
(AutoDiffXd). Each test relates two quantities the kernel computes by separate formulas (the residual g from
positions, J_c from point Jacobians, f from their biases), or the kernel to Drake's MultibodyPlant, or exact
AutoDiffXd derivatives of the generic form to finite differences of the compiled form.
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.dynamics_kernel import FastDynamics, _assemble, _energy_kernel, kernel_arguments
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.modal import reference_configuration
from drake_flexloop.model.rig import build_rig


def _state(rig, rng, *, off=True):
    """A deformed, moving state; ``off``: joint angles off the constraint manifold (Baumgarte acts)."""
    q = reference_configuration(rig, [-0.3 + 0.1 * rng.uniform(-1, 1), 0.75, 0.1 * rng.uniform(-1, 1)])
    if off:
        q[:6] += 0.01 * rng.standard_normal(6)
    q[6:] = 0.01 * rng.standard_normal(rig.n_e)
    return q, rng.standard_normal(rig.n)


def _generic_terms(args, q, qdot, tau):
    """The generic form of _assemble with (q, qdot) seeded as AutoDiffXd: its values and d/d(q, qdot)."""
    n = q.shape[0]
    x = InitializeAutoDiff(np.concatenate([q, qdot]))[:, 0]
    out = generic(_assemble)(*args, x[:n], x[n:], tau)
    vals, grads = [], []
    for a in out:
        flat = np.asarray(a).ravel()
        ad = np.array([v if isinstance(v, AutoDiffXd) else AutoDiffXd(float(v), np.zeros(2 * n)) for v in flat])
        vals.append(ExtractValue(ad)[:, 0].reshape(np.shape(a)))
        g = ExtractGradient(ad) if flat.size else np.zeros((0, 2 * n))
        grads.append(g.reshape(np.shape(a) + (2 * n,)))
    return vals, grads


@pytest.mark.parametrize("N", [0, 1, 3])
def test_generic_derivatives_equal_finite_differences_of_the_compiled_kernel(rig_params, N):
    """AutoDiffXd derivatives of the generic form equal central differences of the compiled form, for every
    output (M, f, J_c, Jdot_c qdot, g, gdot), and the values are the compiled ones bit for bit; one state is
    the rest pose with theta_1 = 0 and q_e = 0, where many entries are zero with nonzero derivatives."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(30 + N)
    args = kernel_arguments(rig, np.diag(rng.uniform(0, 0.1, rig.n_e)))
    rest = reference_configuration(rig)
    rest[0] = 0.0
    states = [_state(rig, rng), (rest, np.r_[1.0, np.zeros(rig.n - 1)])]
    h = 1e-6
    for q, qdot in states:
        tau = rng.standard_normal(6)
        ref = _assemble(*args, q, qdot, tau)
        vals, grads = _generic_terms(args, q, qdot, tau)
        for v, r in zip(vals, ref):
            assert np.array_equal(v, r)  # the same arithmetic on both scalar types
        x = np.concatenate([q, qdot])
        n = rig.n
        for k in range(2 * n):
            e = np.zeros(2 * n)
            e[k] = h
            up = _assemble(*args, (x + e)[:n].copy(), (x + e)[n:].copy(), tau)
            dn = _assemble(*args, (x - e)[:n].copy(), (x - e)[n:].copy(), tau)
            for name, a, b, r, g in zip(("M", "f", "J_c", "Jdot_c qdot", "g", "gdot"), up, dn, ref, grads):
                fd = (a - b) / (2 * h)
                if name == "g":  # the angle is wrapped: differences across the wrap do not occur here
                    assert np.max(np.abs(r)) < 1.0
                scale = max(1.0, np.max(np.abs(r)) if r.size else 1.0)
                # central differences: error ~ h^2 |x'''| + eps |x| / h, ~1e-9 of the scale
                np.testing.assert_allclose(g[..., k], fd, atol=1e-7 * scale, err_msg=f"d {name} / d x_{k}")


@pytest.mark.parametrize("N", [0, 1, 3])
def test_velocity_forces_are_the_lagrangian_of_the_mass_matrix_exactly(rig_params, N):
    """f_non = -Mdot qdot + 1/2 d(qdot^T M qdot)/dq with dM/dq exact (AutoDiffXd of the generic form) and
    f_non from the compiled form's point biases: the Lagrangian identity to round-off."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(50 + N)
    args = kernel_arguments(rig, elastic_forces=False)
    n = rig.n
    for _ in range(2):
        q, qdot = _state(rig, rng)
        f_non = _assemble(*args, q, qdot, np.zeros(6))[1]
        _, grads = _generic_terms(args, q, qdot, np.zeros(6))
        dM = grads[0][..., :n]  # dM[i, j, k] = d M_ij / d q_k
        Mdot = dM @ qdot
        half_grad = 0.5 * np.einsum("i,ijk,j->k", qdot, dM, qdot)
        f_lagrange = -Mdot @ qdot + half_grad
        np.testing.assert_allclose(f_non, f_lagrange, atol=1e-12 * max(1.0, np.max(np.abs(f_lagrange))))


@pytest.mark.parametrize("N", [0, 2])
def test_closure_jacobian_and_bias_are_the_derivatives_of_the_residual(rig_params, N):
    """J_c = dg/dq (g from the arms' positions, J_c from point Jacobians), gdot = J_c qdot and
    Jdot_c qdot = (d J_c / dq qdot) qdot (exact derivatives of the generic form)."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(60 + N)
    args = kernel_arguments(rig)
    n = rig.n
    q, qdot = _state(rig, rng)
    M, f, J_c, Jdqd, g, gdot = _assemble(*args, q, qdot, np.zeros(6))
    _, grads = _generic_terms(args, q, qdot, np.zeros(6))
    np.testing.assert_allclose(grads[4][:, :n], J_c, atol=1e-13)
    np.testing.assert_allclose(gdot, J_c @ qdot, atol=1e-14)
    np.testing.assert_allclose(Jdqd, (grads[2][:, :, :n] @ qdot) @ qdot, atol=1e-12 * max(1.0, np.max(np.abs(Jdqd))))


@pytest.mark.parametrize("N", [0, 2])
def test_closure_residual_vanishes_on_closed_poses(rig_params, N):
    """g = F_1 - F_2 of the kernel is zero where model.kinematics closes the loop (Newton on its own arm
    kinematics), and nonzero off it."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(70 + N)
    args = kernel_arguments(rig)
    for _ in range(3):
        q, _ = _state(rig, rng)
        q[6:] *= 0.2  # a deformation arm 2 can close on
        g_open = _assemble(*args, q, np.zeros(rig.n), np.zeros(6))[4]
        assert np.max(np.abs(g_open)) > 1e-4
        qc, _ = kin.close_loop(rig, q)
        g = _assemble(*args, qc, np.zeros(rig.n), np.zeros(6))[4]
        np.testing.assert_allclose(g, 0.0, atol=1e-12)


def test_rigid_mass_matrix_and_bias_equal_the_multibody_plant(rig_params):
    """At N = 0, M and f_non of the kernel equal Drake's MultibodyPlant of the rigid rig cut at joint 6
    (lumped bodies, reflected rotor inertias), less that plant's stub body B6 at joint 6."""
    from drake_flexloop.systems.rigid_loop_plant import _B6_INERTIA, _B6_MASS, build_rigid_multibody_plant

    rig = build_rig(rig_params, modes_per_link=0)
    plant = build_rigid_multibody_plant(rig)
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(80)
    for _ in range(3):
        q, qdot = _state(rig, rng)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, qdot)
        # joint 6 through the rigid chain (B6's mass centre), in closed form from the numpy position walk:
        # p_6 = j_1 + sum_b D_b with D_b = R(beta_b) (L_b, 0), so J_6 = sum_b S D_b A_b, Jdot_6 qdot = -sum_b D_b
        # betadot_b^2
        cs = kin.chain_state(rig, q)
        D = np.diff(cs.p, axis=0)
        bdot = rig.A @ rig.pad(qdot)
        J6 = sum(np.outer([-D[b, 1], D[b, 0]], rig.A[b]) for b in range(5))[:, rig.keep]
        a6 = -sum(D[b] * bdot[b] ** 2 for b in range(5))
        ones = np.ones((1, 6))  # B6's angle beta_5 + theta_6 = sum of the joint angles
        M_stub = _B6_MASS * J6.T @ J6 + _B6_INERTIA * ones.T @ ones
        Cv_stub = _B6_MASS * J6.T @ a6
        terms = dyn.open_chain_terms(rig, q, qdot)
        np.testing.assert_allclose(terms.M, plant.CalcMassMatrix(ctx) - M_stub, atol=1e-13)
        np.testing.assert_allclose(terms.f_non, -(plant.CalcBiasTerm(ctx) - Cv_stub), atol=1e-12)


@pytest.mark.parametrize("N", [1, 3])
def test_energy_rate_is_the_power_of_torque_and_damping(rig_params, N):
    """Along the accelerations of FastDynamics (alpha = 0) at a state with J_c qdot = 0, the energy of the
    energy kernel changes at dE/dt = tau . thetadot - qdot_e^T D_ee qdot_e (the constraint force does no work):
    dE/dq and dE/dqdot by AutoDiffXd of the generic energy kernel."""
    rig = build_rig(rig_params, modes_per_link=N)
    rng = np.random.default_rng(40 + N)
    D = np.diag(rng.uniform(0, 0.1, rig.n_e))
    fd = FastDynamics(rig, damping=D)
    args = kernel_arguments(rig, D)
    n = rig.n
    for _ in range(2):
        q, _ = _state(rig, rng, off=False)
        q[6:] *= 0.2  # a deformation arm 2 can close on
        q, _ = kin.close_loop(rig, q)
        Jc = kin.constraint_jacobian(rig, q)
        qdot = dyn.null_space_basis(rig, Jc) @ rng.standard_normal(n - 3)
        tau = rng.standard_normal(6)
        qdd = fd.accel(q, qdot, tau)[0]
        x = InitializeAutoDiff(np.concatenate([q, qdot]))[:, 0]
        E = generic(_energy_kernel)(*args, x[:n], x[n:])
        assert E.value() == pytest.approx(fd.energy(q, qdot), rel=1e-15)
        dE = E.derivatives()
        assert dyn.potential_energy(rig, q) > 1e-6 * E.value()  # the elastic term counts
        rate = dE[:n] @ qdot + dE[n:] @ qdd
        power = tau @ qdot[:6] - qdot[6:] @ D @ qdot[6:]
        assert rate == pytest.approx(power, abs=1e-8 * max(1.0, abs(dE[n:]) @ np.abs(qdd)))


def test_autodiff_forward_dynamics_derivatives_equal_finite_differences(rig_params):
    """forward_dynamics_lilly_orin on AutoDiffXd (the path of Linearize: the generic assembly and Drake's
    inverse) has the compiled path's values and, as derivatives, its central differences."""
    rig = build_rig(rig_params, modes_per_link=2)
    rng = np.random.default_rng(90)
    D = np.diag(rng.uniform(0, 0.1, rig.n_e))
    fast = FastDynamics(rig, baumgarte_rate=30.0, damping=D)
    n = rig.n
    q, qdot = _state(rig, rng)
    tau = rng.standard_normal(6)
    x = np.concatenate([q, qdot, tau])
    xa = InitializeAutoDiff(x)[:, 0]
    out = dyn.forward_dynamics_lilly_orin(rig, xa[:n], xa[n:2 * n], xa[2 * n:], baumgarte_rate=30.0, damping=D)
    qdd = fast.accel(q, qdot, tau)[0]
    scale = np.max(np.abs(qdd))
    np.testing.assert_allclose(ExtractValue(out.qddot)[:, 0], qdd, atol=1e-9 * scale)  # two solves, cond(M)
    G = ExtractGradient(out.qddot)
    h = 1e-6
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = h
        up = fast.accel((x + e)[:n], (x + e)[n:2 * n], (x + e)[2 * n:])[0]
        dn = fast.accel((x - e)[:n], (x - e)[n:2 * n], (x - e)[2 * n:])[0]
        np.testing.assert_allclose(G[:, k], (up - dn) / (2 * h), atol=1e-6 * max(scale, np.max(np.abs(G[:, k]))),
                                   err_msg=f"d qddot / d x_{k}")


def test_negative_baumgarte_rate_raises(rig_params):
    """A negative Baumgarte rate is rejected with a message naming it."""
    with pytest.raises(ValueError, match="baumgarte_rate"):
        FastDynamics(build_rig(rig_params, modes_per_link=1), baumgarte_rate=-1.0)


def test_wrong_damping_shape_raises(rig_params):
    """A damping matrix of the wrong size is rejected (the compiled kernel does not bound-check)."""
    rig = build_rig(rig_params, modes_per_link=2)
    with pytest.raises(ValueError, match="damping"):
        FastDynamics(rig, damping=np.eye(rig.n_e + 1))
