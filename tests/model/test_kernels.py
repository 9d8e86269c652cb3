"""One source, two scalar types (model/kernels.py): the generic form of a kernel is the same equation.

The law (54) with the full feedforward (control.laws.passivity_law) exercises every piece of the
mechanism at once: kernels calling kernels (the inverse kinematics, the task-space model, the arm
Jacobians, the load sharing), scratch arrays made inside them, wrapping with np.ceil, a raise.
"""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from drake_flexloop.control.laws import passivity_law, passivity_law_parameters
from drake_flexloop.control.gains import gains_from_eq56
from drake_flexloop.model import kinematics as kin
from drake_flexloop.model.kernels import Entry, generic
from drake_flexloop.model.kinematics_kernel import arm_geometry
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.kinematics_kernel import IK_OK, IK_UNREACHABLE, rigid_ik_beta, theta_from_beta_into
from drake_flexloop.model.task_space import TaskSpaceModel, task_space_parameters


@pytest.fixture(scope="module")
def rig0(rig_params):
    return build_rig(rig_params, modes_per_link=0)


def _law_args(rig0, rng):
    M_P = rig0.params.controller.M_P
    Lam, K_d = gains_from_eq56(np.asarray(M_P, dtype=float), 2.3, 1.0)
    p = passivity_law_parameters(arm_geometry(rig0), feedforward="full", C1=0.4, M_P=M_P, Lambda=Lam, K_d=K_d,
                                 rig0=rig0)
    rho = np.asarray(rig0.reference_pose, dtype=float)
    theta = kin.rigid_inverse_kinematics(rig0, rho)
    est = np.concatenate([rho, rho + [2e-3, -1e-3, 5e-3], rng.standard_normal(3) * 0.1,
                          rng.standard_normal(3) * 0.1])
    ref = np.concatenate([rho + [1e-3, 2e-3, 0.0], rng.standard_normal(15) * 0.1])
    return theta, est, ref, p


def _compiled(theta, est, ref, p):
    out = np.empty(9)
    z = np.zeros(6)
    passivity_law(0.0, theta, z, z, z, est, ref, p, p[:0], out)
    return out


def test_the_generic_law_gives_the_compiled_values_and_exact_derivatives(rig0):
    """Values equal to round-off, and the AutoDiffXd derivatives d tau / d est equal central differences of
    the compiled law: a generic form that called another formula (or dropped a term's derivative, as a
    float-only scratch array would) differs at the size of that term. Central differences with h = 1e-6 have
    truncation h^2 |f'''| / 6 and rounding eps |f| / h, both below 1e-7 of the largest derivative here."""
    rng = np.random.default_rng(3)
    theta, est, ref, p = _law_args(rig0, rng)
    f = _compiled(theta, est, ref, p)
    est_ad = np.array([AutoDiffXd(v, np.eye(12)[i]) for i, v in enumerate(est)], dtype=object)
    out = np.empty(9, dtype=object)
    z = np.zeros(6)
    generic(passivity_law)(0.0, theta, z, z, z, est_ad, ref, p, p[:0], out)
    values = np.array([o.value() for o in out])
    np.testing.assert_allclose(values, f, rtol=0, atol=1e-12 * np.abs(f).max())
    J_ad = np.array([o.derivatives() for o in out])
    h = 1e-6
    J_fd = np.empty((9, 12))
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        J_fd[:, k] = (_compiled(theta, est + e, ref, p) - _compiled(theta, est - e, ref, p)) / (2 * h)
    np.testing.assert_allclose(J_ad, J_fd, rtol=0, atol=1e-7 * np.abs(J_fd).max())
    # the full feedforward depends on the estimated pose rho (its M_rhorho, C_rho): not a zero column
    assert np.abs(J_ad[:, 0:3]).max() > 1e-3 * np.abs(J_ad).max()


def test_the_inverse_kinematics_kernel_inverts_the_chain_kinematics(rig0):
    """rigid_ik_beta then theta_from_beta_into, followed by the cut chain's forward kinematics through either arm
    (model.kinematics.arm_kinematics, an independent form of eq. 6), returns the pose; the loop closes. An elbow
    on the wrong side or arm 2 walked the wrong way misses by centimetres. A pose beyond reach is refused."""
    rng = np.random.default_rng(5)
    tp = task_space_parameters(rig0)
    for _ in range(20):
        rho = np.array([rng.uniform(-0.5, -0.1), rng.uniform(0.6, 0.9), rng.uniform(-0.3, 0.3)])
        beta = np.empty((2, 3))
        assert rigid_ik_beta(tp, rho, beta) == IK_OK
        theta = np.empty(6)
        theta_from_beta_into(beta, theta)
        r1, r2 = kin.rigid_forward_kinematics(rig0, theta)
        np.testing.assert_allclose(r1, rho, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r2, rho, rtol=0, atol=1e-12)
    assert rigid_ik_beta(tp, np.array([5.0, 5.0, 0.0]), np.empty((2, 3))) == IK_UNREACHABLE


def test_an_entry_point_call_equals_the_dispatched_call(rig0):
    """Entry (the resolved entry point) computes what the dispatcher computes, on its second call too."""
    theta, est, ref, p = _law_args(rig0, np.random.default_rng(1))
    want = _compiled(theta, est, ref, p)
    call = Entry(passivity_law)
    z = np.zeros(6)
    for _ in range(2):
        out = np.empty(9)
        call(0.0, theta, z, z, z, est, ref, p, p[:0], out)
        np.testing.assert_array_equal(out, want)


_CALLER = '''
from drake_flexloop.model.kernels import kernel
@kernel
def apply(f, x):
    return f(x)
'''
_RUN = '''
import sys
sys.path.insert(0, {folder!r})
import caller, law
print(caller.apply(law.law, 2.0), sum(caller.apply.stats.cache_misses.values()))
'''


def test_a_kernel_compiled_for_a_law_is_found_in_the_cache_and_compiled_again_when_the_law_changes(tmp_path):
    """numba caches a function compiled for a kernel argument under that argument's identity: a new process
    must find it (no compilation), and after an edit of the law's file it must not run the old law inlined
    (numba checks only the caller's file): the identity holds a digest of the law's file."""
    import subprocess
    import sys

    (tmp_path / "caller.py").write_text(_CALLER)
    law = tmp_path / "law.py"
    law.write_text("from drake_flexloop.model.kernels import kernel\n@kernel\ndef law(x):\n    return 3.0 * x\n")
    run = [sys.executable, "-c", _RUN.format(folder=str(tmp_path))]

    def result():
        out = subprocess.run(run, capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-2000:]
        value, misses = out.stdout.split()
        return float(value), int(misses)

    assert result() == (6.0, 1)  # compiled
    assert result() == (6.0, 0)  # from the cache
    law.write_text("from drake_flexloop.model.kernels import kernel\n@kernel\ndef law(x):\n    return 5.0 * x\n")
    assert result() == (10.0, 1)  # the edited law, compiled again


_TWO_FILES = '''
import sys
sys.path.insert(0, {folder!r})
from drake_flexloop.model import kernels
kernels._PACKAGE_ROOT = {folder!r}  # the folder stands for the package: its kernels get the package's locator
kernels.package_digest.cache_clear()
import outer
print(outer.twice_inner(2.0), sum(outer.twice_inner.stats.cache_misses.values()))
'''


def test_a_kernel_is_compiled_again_when_a_kernel_it_calls_from_another_module_changes(tmp_path):
    """A loop kernel inlines the kernels of other modules it calls (the law, the estimator, the dynamics);
    numba's cache checks only the caller's own file, so after an edit of the callee's module the next process
    would run the old callee from the cache. The package's kernels are cached under a digest of all its
    modules (kernels.package_digest): an edit anywhere compiles them again, an unchanged package nothing."""
    import subprocess
    import sys

    (tmp_path / "outer.py").write_text("from drake_flexloop.model.kernels import kernel\nfrom inner import inner\n"
                                       "@kernel\ndef twice_inner(x):\n    return 2.0 * inner(x)\n")
    inner = tmp_path / "inner.py"
    inner.write_text("from drake_flexloop.model.kernels import kernel\n@kernel\ndef inner(x):\n    return x + 1.0\n")
    run = [sys.executable, "-c", _TWO_FILES.format(folder=str(tmp_path))]

    def result():
        out = subprocess.run(run, capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert out.returncode == 0, out.stderr[-2000:]
        value, misses = out.stdout.split()
        return float(value), int(misses)

    assert result() == (6.0, 1)  # compiled
    assert result() == (6.0, 0)  # from the cache
    inner.write_text("from drake_flexloop.model.kernels import kernel\n@kernel\ndef inner(x):\n    return x + 4.0\n")
    assert result() == (12.0, 1)  # the edited callee, compiled again into its caller


def test_an_explicit_generic_form_is_used_on_its_own_and_inside_its_callers():
    """kernel(f, generic=g): the compiled kernel rounds floats; generic() of it, and of a kernel calling it
    (the encoder's sample), is g: on AutoDiffXd the reading is the rounded value, shifted by a constant, so
    its derivative is 1 (round() on its own has derivative 0 almost everywhere)."""
    from drake_flexloop.model.kernels import is_kernel
    from drake_flexloop.systems.sensor_model import _round_to_step, _round_to_step_generic, _sensor_sample

    assert generic(_round_to_step) is _round_to_step_generic
    step = 0.25
    assert _round_to_step(0.3, step) == 0.25 and _round_to_step(0.375, step) == 0.5  # half to even: 1.5 -> 2
    a = generic(_round_to_step)(AutoDiffXd(0.3, np.array([2.0, -1.0])), step)
    assert a.value() == pytest.approx(0.25, abs=1e-16)
    np.testing.assert_array_equal(a.derivatives(), [2.0, -1.0])
    theta = np.array([AutoDiffXd(0.3 + i, np.eye(6)[i]) for i in range(6)], dtype=object)
    p = np.full(12, 0.0, dtype=object)
    generic(_sensor_sample)(theta, np.zeros(6), np.zeros(6), 0.0, step, 0.0, 0.0, p)
    assert [v.value() for v in p[:6]] == pytest.approx(np.round((0.3 + np.arange(6)) / step) * step, abs=1e-15)
    np.testing.assert_array_equal(np.array([v.derivatives() for v in p[:6]]), np.eye(6))
    if is_kernel(_sensor_sample):  # the compiled sample rounds the same angles
        f = np.empty(12)
        _sensor_sample(0.3 + np.arange(6.0), np.zeros(6), np.zeros(6), 0.0, step, 0.0, 0.0, f)
        np.testing.assert_array_equal(f[:6], np.round((0.3 + np.arange(6)) / step) * step)
