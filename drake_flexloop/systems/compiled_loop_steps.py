"""The compiled closed loop's kernels: its derivative, Kutta's RK3 steps, the sensors' samples, the K steps of
one discrete update and the loop's outputs, over one flat parameter array per loop.

:mod:`drake_flexloop.systems.compiled_loop` holds the Drake systems that call them (its docstring says how the
loop is stepped, sampled and read). Every kernel here that reaches the law takes it as the argument ``lawf``
(a kernel with the signature of :mod:`drake_flexloop.control.laws`) with its parameters in ``ctl``; numba
compiles the loop once per law.

The joints' actuation in front of the plant (the torque loop's saturation and lag, the joint friction) is
``_actuation``, of the kernels of :mod:`drake_flexloop.model.actuation`, with its parameters ``act`` =
(limit (6, N m; inf: none), T (s), b (6), F_c (6), v_s (rad/s; 0: no friction)); with the lag on, the loop's
continuous state ends in the lag's torque (6, N m), after the amplifiers'.
"""

from __future__ import annotations

import numpy as np

from drake_flexloop.control.loop_kernels import _complete_at, _reference_at
from drake_flexloop.control.mu_tip import _mu_tip_poses, _mu_tip_rates
from drake_flexloop.model.actuation import friction_torque_into, lagged_torque_into, torque_lag_rate, torque_saturation
from drake_flexloop.model.dynamics_kernel import _energy_kernel, _flex_modes_joints, _kernel, _njit, _pose_kernel, _wrap
from drake_flexloop.model.state_check import _state_check
from drake_flexloop.model.implicit_stepper import STATUS_OK, _integrate
from drake_flexloop.model.rigid_tree_kernel import _design_plant_rates_from, _design_plant_readings
from drake_flexloop.systems.sensor_model import N_GAUGES, _sensor_rates, _sensor_update

__all__ = ["OUTPUTS"]

#: Output ports and their slices of the outputs vector (module docstring).
OUTPUTS = {"theta": (0, 6), "theta_dot": (6, 12), "rho": (12, 15), "closure_error": (15, 18), "energy": (18, 19),
           "theta_meas": (19, 25), "rho_est": (25, 28), "rho_mu": (28, 31), "rho_d": (31, 34), "tau_hat": (34, 37),
           "tau": (37, 43)}
_N_OUT = 43


# ---------------------------------------------------------------- the compiled pieces

@_njit
def _strains(q_e, qd_e, z, S, Af, Bf, strain, strain_rate):
    """The ideal strain readings: ``S q_e``, ``S qdot_e``; with the amplifiers (``Af`` not empty) their
    output y = z[:6] and its rate (A_f z + B_f q_e)[:6] (gauge_filter_matrices)."""
    n_e = q_e.shape[0]
    if Af.shape[0] == 0:
        for i in range(N_GAUGES):
            a = 0.0
            b = 0.0
            for j in range(n_e):
                a += S[i, j] * q_e[j]
                b += S[i, j] * qd_e[j]
            strain[i] = a
            strain_rate[i] = b
        return
    for i in range(N_GAUGES):
        strain[i] = z[i]
        strain_rate[i] = _filter_rate(i, q_e, z, Af, Bf)


@_njit
def _filter_rate(i, q_e, z, Af, Bf):
    """Row i of the gauge amplifiers' dz/dt = A_f z + B_f q_e (gauge_filter_matrices)."""
    r = 0.0
    for j in range(Af.shape[0]):
        r += Af[i, j] * z[j]
    for j in range(q_e.shape[0]):
        r += Bf[i, j] * q_e[j]
    return r


@_njit
def _filter_rates(q_e, z, Af, Bf, out):
    """dz/dt = A_f z + B_f q_e of the gauge amplifiers into ``out`` (nothing when they are off)."""
    for i in range(Af.shape[0]):
        out[i] = _filter_rate(i, q_e, z, Af, Bf)


@_njit
def _actuation(tau_command, lag, theta_dot, act, tau, lag_rate):
    """The torque reaching the joints (``tau``, 6, N m) from the controller's command, as the blocks in front of
    the plant form it (systems.assembly.add_plant): the saturation u = clip(command, -limit, limit), then with
    the lag on (``lag`` its state, 6; empty: off) the lag's torque, its rate (u - lag) / T into ``lag_rate``,
    else u; plus the joint friction of ``theta_dot`` (the plant's joint rates) when v_s > 0 (the Adder's
    sum). ``act`` = (limit, T, b, F_c, v_s) (module docstring)."""
    limit, tc, viscous, coulomb, vs = act
    u = np.empty(6)
    torque_saturation(tau_command, limit, u)
    if lag.shape[0] > 0:
        for i in range(6):
            tau[i] = lag[i]
        torque_lag_rate(u, lag, tc, lag_rate)
    else:
        for i in range(6):
            tau[i] = u[i]
    if vs > 0.0:
        f = np.empty(6)
        friction_torque_into(theta_dot, viscous, coulomb, vs, f)
        for i in range(6):
            tau[i] = tau[i] + f[i]


@_njit
def _control(t, theta, theta_dot, strain, strain_rate, ctl, lawf, state, est, jac, ref, law):
    """Estimator (8), (9), reference and the law (``lawf``, its parameters in ``ctl``, its own ``state``):
    est = [rho, rho_mu, rho_dot, rho_mu_dot] (12), ref = [rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud,
    tau_hat_e] (18), law = [tau_hat (3), tau (6)]."""
    g, T_tip, mu, C1, breaks, coeffs, cbreaks, ccoeffs, lp = ctl
    _mu_tip_poses(g, T_tip, mu, C1, theta, strain, est[0:6], jac)
    _mu_tip_rates(T_tip, mu, C1, jac, theta_dot, strain_rate, est[6:12])
    _reference_at(breaks, coeffs, t, ref)
    _complete_at(cbreaks, ccoeffs, t, ref)
    for i in range(9):
        law[i] = 0.0
    lawf(t, theta, theta_dot, strain, strain_rate, est, ref, lp, state, law)


@_njit
def _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, theta, theta_dot, strain, strain_rate):
    """The sampled sensors' outputs held in their state ``s`` (SensorModel's CalcTheta.. CalcStrainRate, the
    rates by its kernel)."""
    for i in range(6):
        theta[i] = s[i]
        strain[i] = s[6 + i]
    _sensor_rates(s, 2 * N_GAUGES, rate_a, srate_a, i_rate, i_srate, period, 0, theta_dot)
    _sensor_rates(s, 2 * N_GAUGES, rate_a, srate_a, i_rate, i_srate, period, 6, strain_rate)


@_njit
def _law_on_sample(t, s, sens, ctl, lawf, state):
    """[tau_hat, tau] (9) of the law at t on the sensors' state ``s`` (:func:`_sampled_readings`, :func:`_control`),
    the law's own ``state`` updated in place."""
    period, rate_a, srate_a, i_rate, i_srate, n_z = sens
    tm = np.empty(6)
    tdm = np.empty(6)
    sm = np.empty(6)
    srm = np.empty(6)
    _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, tm, tdm, sm, srm)
    est = np.empty(12)
    jac = np.empty((3, 13))
    ref = np.empty(18)
    law = np.empty(9)
    _control(t, tm, tdm, sm, srm, ctl, lawf, state, est, jac, ref, law)
    return law


@_njit
def _design_sense(x, n_e, modes, theta, theta_dot, G, joints):
    """Encoder angles and rates of the design plant at ``x`` (theta_rigid - H q_e, eq. 46) into ``theta``..."""
    fm_tip_x, s_len, xP, LP, fj1, fj6, Psi1, Psi2 = modes
    _flex_modes_joints(x[:6], x[6:12], x[12:12 + 2 * n_e], fm_tip_x, s_len, xP, LP, fj1, fj6, Psi1, Psi2,
                       G, joints)
    for i in range(6):
        theta[i] = joints[i]
        theta_dot[i] = joints[6 + i]


@_njit
def _design_rates(t, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, act, out):
    """d/dt of [design plant (12 + 2 N_e), amplifiers, the torque lag (6 or 0)] into ``out``; ``tau_held``
    empty: ideal sensors and the law at (t, x), else the held torque; in front of the plant the actuation
    (:func:`_actuation`) with the encoder rates theta_dot of eq. (46)."""
    n_e = Mh_inv.shape[0]
    n_p = 12 + 2 * n_e
    S, Af, Bf = filt
    m_z = Af.shape[0]
    M = np.empty((6, 6))
    v = np.empty(15)
    G = np.empty((n_e, 6))
    joints = np.empty(12)
    J = _design_plant_readings(x, tree, modes, M, v, G, joints)
    z = x[n_p:n_p + m_z]
    if tau_held.shape[0] == 0:
        strain = np.empty(6)
        strain_rate = np.empty(6)
        _strains(x[12:12 + n_e], x[12 + n_e:n_p], z, S, Af, Bf, strain, strain_rate)
        est = np.empty(12)
        jac = np.empty((3, 13))
        ref = np.empty(18)
        law = np.empty(9)
        _control(t, joints[0:6], joints[6:12], strain, strain_rate, ctl, lawf, np.empty(0), est, jac, ref, law)
        command = law[3:9].copy()
    else:
        command = tau_held.copy()
    tau = np.empty(6)
    _actuation(command, x[n_p + m_z:], joints[6:12], act, tau, out[n_p + m_z:])
    _design_plant_rates_from(x, tau, M, v, J, G, alpha, Mh_inv, Minv_K, Minv_D, out)
    _filter_rates(x[12:12 + n_e], z, Af, Bf, out[n_p:n_p + m_z])


@_njit
def _truth_rates(t, x, tau_held, targs, alpha, n, filt, ctl, lawf, act, out):
    """d/dt of [truth plant (2n), amplifiers, the torque lag (6 or 0)] into ``out`` (Lilly-Orin, eqs. 10-12);
    ``tau_held`` and the actuation as :func:`_design_rates`', with the joint rates thetadot."""
    S, Af, Bf = filt
    m_z = Af.shape[0]
    z = x[2 * n:2 * n + m_z]
    if tau_held.shape[0] == 0:
        strain = np.empty(6)
        strain_rate = np.empty(6)
        _strains(x[6:n], x[n + 6:2 * n], z, S, Af, Bf, strain, strain_rate)
        est = np.empty(12)
        jac = np.empty((3, 13))
        ref = np.empty(18)
        law = np.empty(9)
        _control(t, x[0:6], x[n:n + 6], strain, strain_rate, ctl, lawf, np.empty(0), est, jac, ref, law)
        command = law[3:9].copy()
    else:
        command = tau_held.copy()
    tau = np.empty(6)
    _actuation(command, x[2 * n + m_z:], x[n:n + 6], act, tau, out[2 * n + m_z:])
    q = x[:n].copy()
    qd = x[n:2 * n].copy()
    qdd = _kernel(*targs, q, qd, tau, alpha)[0]
    for i in range(n):
        out[i] = qd[i]
        out[n + i] = qdd[i]
    _filter_rates(x[6:n], z, Af, Bf, out[2 * n:2 * n + m_z])


@_njit
def _rk3_combine(x, h, k1, k2, k3, stage, out, which):
    """Kutta's third-order stages as Drake's RungeKutta3Integrator forms them: ``which`` 1: x + h/2 k1;
    2: x - h k1 + 2 h k2; 3: the step, x + h/6 k1 + 4 h/6 k2 + h/6 k3."""
    nx = x.shape[0]
    if which == 1:
        for i in range(nx):
            stage[i] = x[i] + 0.5 * h * k1[i]
    elif which == 2:
        for i in range(nx):
            stage[i] = x[i] + (-h * k1[i] + 2.0 * h * k2[i])
    else:
        h6 = h / 6.0
        for i in range(nx):
            out[i] = x[i] + (h6 * k1[i] + 4.0 * h6 * k2[i] + h6 * k3[i])


@_njit
def _design_rk3(t, h, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, act, out):
    """One RK3 step of h seconds of :func:`_design_rates` from (t, x) into ``out``."""
    nx = x.shape[0]
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    xs = np.empty(nx)
    _design_rates(t, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, act, k1)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 1)
    _design_rates(t + 0.5 * h, xs, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, act, k2)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 2)
    _design_rates(t + h, xs, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, act, k3)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 3)


@_njit
def _truth_rk3(t, h, x, tau_held, targs, alpha, n, filt, ctl, lawf, act, out):
    """One RK3 step of h seconds of :func:`_truth_rates` from (t, x) into ``out``."""
    nx = x.shape[0]
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    xs = np.empty(nx)
    _truth_rates(t, x, tau_held, targs, alpha, n, filt, ctl, lawf, act, k1)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 1)
    _truth_rates(t + 0.5 * h, xs, tau_held, targs, alpha, n, filt, ctl, lawf, act, k2)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 2)
    _truth_rates(t + h, xs, tau_held, targs, alpha, n, filt, ctl, lawf, act, k3)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 3)


@_njit
def _signals(t, theta, theta_dot, strain, strain_rate, s, sens, ctl, lawf, held, y):
    """The loop's signals into y (theta_meas .. tau, OUTPUTS): from the plant's readings with ideal sensors
    (``s`` empty), else from the sensors' state ``s``; ``tau`` the torque held in ``s`` if ``held``, else the
    law's value now."""
    est = np.empty(12)
    jac = np.empty((3, 13))
    ref = np.empty(18)
    law = np.empty(9)
    if s.shape[0] == 0:
        tm, tdm, sm, srm = theta, theta_dot, strain, strain_rate
        z = np.empty(0)
    else:
        period, rate_a, srate_a, i_rate, i_srate, n_z = sens
        n_all = s.shape[0]
        z = s[n_all - 6 - n_z:n_all - 6].copy()  # read, not advanced: the outputs do not step the law
        tm = np.empty(6)
        tdm = np.empty(6)
        sm = np.empty(6)
        srm = np.empty(6)
        _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, tm, tdm, sm, srm)
    _control(t, tm, tdm, sm, srm, ctl, lawf, z, est, jac, ref, law)
    for i in range(6):
        y[19 + i] = tm[i]
    for i in range(3):
        y[25 + i] = est[i]
        y[28 + i] = est[3 + i]
        y[31 + i] = ref[i]
        y[34 + i] = law[i]
    n_s = s.shape[0]
    for i in range(6):
        y[37 + i] = s[n_s - 6 + i] if held else law[3 + i]


@_njit
def _design_outputs(t, x, s, tree, modes, Mh, K_ee, filt, sens, ctl, lawf, y):
    """Every output of the design-plant loop into ``y`` (OUTPUTS)."""
    n_e = Mh.shape[0]
    n_p = 12 + 2 * n_e
    S, Af, Bf = filt
    M = np.empty((6, 6))
    v = np.empty(15)
    G = np.empty((n_e, 6))
    joints = np.empty(12)
    _design_plant_readings(x, tree, modes, M, v, G, joints)
    strain = np.empty(6)
    strain_rate = np.empty(6)
    _strains(x[12:12 + n_e], x[12 + n_e:n_p], x[n_p:], S, Af, Bf, strain, strain_rate)
    for i in range(12):
        y[i] = joints[i]
    for i in range(3):
        y[12 + i] = v[12 + i]
    y[15] = v[10]  # closure error [x, y, angle], as RigidLoopPlant's
    y[16] = v[11]
    y[17] = v[9]
    e = 0.0
    for i in range(6):
        for j in range(6):
            e += x[6 + i] * M[i, j] * x[6 + j]
    for i in range(n_e):
        for j in range(n_e):
            e += x[12 + n_e + i] * Mh[i, j] * x[12 + n_e + j] + x[12 + i] * K_ee[i, j] * x[12 + j]
    y[18] = 0.5 * e
    _signals(t, joints[0:6], joints[6:12], strain, strain_rate, s, sens, ctl, lawf, s.shape[0] > 0, y)


@_njit
def _sample_update(t, s, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                   period, n_z, ctl, lawf, out):
    """One sample period's discrete update into ``out``: the held torque becomes the law on the previous
    sample (s) at t, its own state (``n_z`` entries) advancing, then the sensors take this sample
    (SensorModel's kernel). ``s``, ``out`` = [sensors' state, the law's state (n_z), held torque (6)]."""
    m = s.shape[0]
    n_s = m - 6 - n_z
    for i in range(n_z):
        out[n_s + i] = s[n_s + i]
    law = _law_on_sample(t, s, (period, rate_a, srate_a, i_rate, i_srate, n_z), ctl, lawf, out[n_s:n_s + n_z])
    _sensor_update(s[:n_s], theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                   period, out[:n_s])
    for i in range(6):
        out[m - 6 + i] = law[3 + i]


# ---------------------------------------------------------------- one flat parameter array per loop

#: The kinds of the design loop's parameter leaves, in order (``_design_params``): 0 a float, k a k-d array.
_DESIGN_LEAVES = (1, 1, 1, 1, 1, 1, 1, 0,  # tree: j1, body lengths, masses, mass centres, inertias, rotors, j6, x_P
                  1, 1, 0, 0, 1, 1, 2, 2,  # modes: tip-frame x, stator lengths, x_P, L_P, j1, j6, Psi_1, Psi_2
                  0, 2, 2, 2,  # alpha, Mhat^-1, Mhat^-1 K, Mhat^-1 D
                  2, 2, 2,  # S, A_f, B_f
                  1, 2, 0, 0, 1, 3, 1, 3, 1,  # g, T_tip, mu, C1, the quintic, the complete reference, the law
                  1, 0, 1, 1, 0)  # act: the torque limit, the lag's T, b, F_c, v_s (_actuation)


def _pack(leaves, kinds):
    """(P, T): the float leaves (floats and float arrays) in one array P, and T (k, 5) int rows
    [offset, ndim, d0, d1, d2] to find them; ``kinds`` the expected ndim of each (0 for a float). One array
    instead of a tuple of some thirty: numba unboxes each array argument of a call from Python (about 0.5 us
    each), and the loop calls once per step."""
    if len(leaves) != len(kinds):
        raise ValueError(f"{len(leaves)} parameters, {len(kinds)} expected")
    parts, rows, offset = [], [], 0
    for leaf, kind in zip(leaves, kinds):
        a = np.asarray(leaf, dtype=float)
        if a.ndim != kind:
            raise ValueError(f"a parameter of {a.ndim} dimensions where {kind} are expected")
        dims = list(a.shape) + [1] * (3 - a.ndim)
        rows.append([offset, a.ndim, *dims])
        parts.append(a.ravel())
        offset += a.size
    return np.concatenate(parts), np.array(rows, dtype=np.int64)


def _leaves(tree):
    out = []
    for item in tree:
        if isinstance(item, tuple):
            out.extend(_leaves(item))
        else:
            out.append(item)
    return out


@_njit
def _f(P, T, i):
    return P[T[i, 0]]


@_njit
def _a1(P, T, i):
    return P[T[i, 0]:T[i, 0] + T[i, 2]]


@_njit
def _a2(P, T, i):
    return P[T[i, 0]:T[i, 0] + T[i, 2] * T[i, 3]].reshape((T[i, 2], T[i, 3]))


@_njit
def _a3(P, T, i):
    return P[T[i, 0]:T[i, 0] + T[i, 2] * T[i, 3] * T[i, 4]].reshape((T[i, 2], T[i, 3], T[i, 4]))


@_njit
def _ctl_params(P, T, i):
    """The ``ctl`` tuple of :func:`_control` from the leaves at i.. of :func:`_pack`."""
    return (_a1(P, T, i), _a2(P, T, i + 1), _f(P, T, i + 2), _f(P, T, i + 3), _a1(P, T, i + 4), _a3(P, T, i + 5),
            _a1(P, T, i + 6), _a3(P, T, i + 7), _a1(P, T, i + 8))


#: The truth loop's float leaves (``_truth_rk3_packed``): FastDynamics' arguments without N and keep (ints,
#: held apart), then alpha, the amplifiers (S, A_f, B_f) and ctl.
_TRUTH_LEAVES = (1, 1, 1, 1, 1, 1, 1, 1,  # tip_x, s_len, rotor com/mass/inertia, stator mass/com/inertia
                 2, 2, 3, 2, 2, 2, 2, 2, 2,  # link quadrature (u0, ux, upsi, w), psi_tip, dpsi_tip, A, A_tip, A_back
                 2, 2, 1, 1, 1, 0, 0,  # K_ee, D_ee, motor inertias, j1, j6, x_P, L_P
                 0, 2, 2, 2,  # alpha, S, A_f, B_f
                 1, 2, 0, 0, 1, 3, 1, 3, 1,  # ctl
                 1, 0, 1, 1, 0)  # act (_actuation)


@_njit
def _act_params(P, T, i):
    """The ``act`` tuple of :func:`_actuation` from the leaves at i.. of :func:`_pack`."""
    return (_a1(P, T, i), _f(P, T, i + 1), _a1(P, T, i + 2), _a1(P, T, i + 3), _f(P, T, i + 4))


#: Where ``act`` starts among the leaves of the design loop and of the truth loop.
DESIGN_ACT_AT = 32
TRUTH_ACT_AT = 37


@_njit
def _truth_args(P, T, I):
    """FastDynamics' arguments (the truth kernel's) from the flat parameters (:data:`_TRUTH_LEAVES`) and the
    ints ``I = [N, n, keep (n)]``."""
    n = I[1]
    return (I[0], _a1(P, T, 0), _a1(P, T, 1), _a1(P, T, 2), _a1(P, T, 3), _a1(P, T, 4), _a1(P, T, 5), _a1(P, T, 6),
            _a1(P, T, 7), _a2(P, T, 8), _a2(P, T, 9), _a3(P, T, 10), _a2(P, T, 11), _a2(P, T, 12), _a2(P, T, 13),
            _a2(P, T, 14), _a2(P, T, 15), _a2(P, T, 16), I[2:2 + n], _a2(P, T, 17), _a2(P, T, 18), _a1(P, T, 19),
            _a1(P, T, 20), _a1(P, T, 21), _f(P, T, 22), _f(P, T, 23))


@_njit
def _truth_rk3_packed(t, h, x, tau_held, P, T, I, lawf, out):
    """:func:`_truth_rk3` with its parameters from one flat array (:data:`_TRUTH_LEAVES`) and the ints
    ``I = [N, n, keep (n)]``."""
    n = I[1]
    targs = _truth_args(P, T, I)
    filt = (_a2(P, T, 25), _a2(P, T, 26), _a2(P, T, 27))
    _truth_rk3(t, h, x, tau_held, targs, _f(P, T, 24), n, filt, _ctl_params(P, T, 28), lawf,
               _act_params(P, T, TRUTH_ACT_AT), out)


@_njit
def _sample_update_packed(t, s, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                          period, n_z, P, T, i_ctl, lawf, out):
    """:func:`_sample_update` with ctl from the flat parameters (leaves from ``i_ctl``)."""
    _sample_update(t, s, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate, period,
                   n_z, _ctl_params(P, T, i_ctl), lawf, out)


@_njit
def _design_sense_packed(x, n_e, P, T, theta, theta_dot, G, joints):
    """:func:`_design_sense` with the modes' geometry from the flat parameters (leaves 8-15)."""
    modes = (_a1(P, T, 8), _a1(P, T, 9), _f(P, T, 10), _f(P, T, 11), _a1(P, T, 12), _a1(P, T, 13), _a2(P, T, 14),
             _a2(P, T, 15))
    _design_sense(x, n_e, modes, theta, theta_dot, G, joints)


@_njit
def _design_rk3_packed(t, h, x, tau_held, P, T, lawf, out):
    """:func:`_design_rk3` with its parameters from one flat array (:data:`_DESIGN_LEAVES`)."""
    tree = (_a1(P, T, 0), _a1(P, T, 1), _a1(P, T, 2), _a1(P, T, 3), _a1(P, T, 4), _a1(P, T, 5), _a1(P, T, 6),
            _f(P, T, 7))
    modes = (_a1(P, T, 8), _a1(P, T, 9), _f(P, T, 10), _f(P, T, 11), _a1(P, T, 12), _a1(P, T, 13), _a2(P, T, 14),
             _a2(P, T, 15))
    filt = (_a2(P, T, 20), _a2(P, T, 21), _a2(P, T, 22))
    _design_rk3(t, h, x, tau_held, tree, modes, _f(P, T, 16), _a2(P, T, 17), _a2(P, T, 18), _a2(P, T, 19), filt,
                _ctl_params(P, T, 23), lawf, _act_params(P, T, DESIGN_ACT_AT), out)


@_njit
def _loop_readings(design, x, n_e, n_p, m_z, P, T, S_at, theta, strain):
    """(theta, strain) the sampled sensors read from the loop's state ``x``: the encoder angles (the design
    plant's theta_rigid - H q_e of eq. 46, or the truth plant's theta) and the gauges' signal (the amplifiers'
    outputs, or S q_e without them)."""
    if design:
        theta_dot = np.empty(6)
        G = np.empty((n_e, 6))
        joints = np.empty(12)
        _design_sense_packed(x, n_e, P, T, theta, theta_dot, G, joints)
        q0 = 12
    else:
        for i in range(6):
            theta[i] = x[i]
        q0 = 6
    if m_z > 0:
        for i in range(6):
            strain[i] = x[n_p + i]
    else:
        S = _a2(P, T, S_at)
        for i in range(6):
            acc = 0.0
            for j in range(n_e):
                acc += S[i, j] * x[q0 + j]
            strain[i] = acc


@_njit
def _grid_time(t, k, h, tol):
    """The time of step k of an update at t: (t / h + k) h on Drake's grid when t is on it, else t + k h."""
    j = round(t / h)
    return (j + k) * h if abs(t - j * h) <= tol else t + k * h


@_njit
def _roll_check(t, check):
    """At an update's time the check due then (c_j+K of the last update) becomes c_j (``check`` of
    :func:`_substeps`)."""
    if t >= check[8] - check[9]:
        for i in range(4):
            check[i] = check[4 + i]


@_njit
def _sample_step(tk, t0, tol, carry, new, theta, strain, w, ka, ctl, lawf):
    """The sensors' sample at tk into ``carry`` (the held torque becomes the law on the previous sample,
    :func:`_sample_update`), except at t0, whose sample the initialization took."""
    if tk > t0 + tol:
        std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate, period, n_z = ka
        _sample_update(tk, carry, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate,
                       i_srate, period, n_z, ctl, lawf, new)
        for i in range(carry.shape[0]):
            carry[i] = new[i]


@_njit
def _substeps(design, t, h, K, t0, noise, ka, P, T, I, ctl_at, lawf, n_e, n_p, m_z, q_e_start, tips, inv_lengths,
              bound, every, xs, s, check):
    """One discrete update of the self-stepping loop: K steps of h from t, in Drake's update buffers.

    ``xs`` = [x_j, x_j+K, t_j+K] (2 nx + 1); ``s`` = [s_j, s_j+K-1] (2 (n_s + 6), empty with ideal sensors):
    the sensors' state with the held torque after the update's first sample (what a reader sees from t_j
    on) and after its last (seen from t_j+K - tolerance on, and carried to the next update); ``check`` =
    [c_j, c_j+K, t_j+K, tolerance] with c = [x . x, k, f, t_c] (10). Each holds the values at the update's
    time on entry (Drake fills the buffers so) and the new ones on return. Step i at t_i = (t / h + i) h
    (Drake's grid): with sampled sensors (from just after t0 on) the sample and the hold
    (:func:`_sample_update`, noise row i), then Kutta's RK3 (:func:`_design_rk3_packed` or
    :func:`_truth_rk3_packed`), then the guard's check of the new state (:func:`_check_step`): of every
    step's if ``every``, else of the last (the guard then checks less often than every step, and at the
    updates' ends). c_j+K is the check of the first new state that is not finite or whose tip fraction
    exceeds ``bound`` (the steps stop there: the guard ends the run at t_j+K), else of the one with the
    largest tip fraction; t_c its time.
    """
    nx = (xs.shape[0] - 1) // 2
    tol = 1e-9 * h
    x = np.empty(nx)
    xs_t_next = xs[2 * nx]
    if t >= xs_t_next - tol:
        for i in range(nx):
            x[i] = xs[nx + i]
    else:
        for i in range(nx):
            x[i] = xs[i]
    _roll_check(t, check)
    for i in range(nx):
        xs[i] = x[i]
    sampled = s.shape[0] > 0
    m = s.shape[0] // 2
    n_s = m - 6
    carry = np.empty(m)
    new = np.empty(m)
    for i in range(m):
        carry[i] = s[m + i] if sampled and t >= xs_t_next - tol else s[i]
    tau = np.empty(6 if sampled else 0)
    theta = np.empty(6)
    strain = np.empty(6)
    xn = np.empty(nx)
    ctl = _ctl_params(P, T, ctl_at)
    state = np.zeros(2)  # [locked, largest tip fraction so far] (_check_step)
    state[1] = -1.0
    for k in range(K):
        tk = _grid_time(t, k, h, tol)
        if sampled:
            _loop_readings(design, x, n_e, n_p, m_z, P, T, 20 if design else 25, theta, strain)
            _sample_step(tk, t0, tol, carry, new, theta, strain, noise[k], ka, ctl, lawf)
            if k == 0:
                for i in range(m):
                    s[i] = carry[i]
            for i in range(6):
                tau[i] = carry[n_s + i]
        if design:
            _design_rk3_packed(tk, h, x, tau, P, T, lawf, xn)
        else:
            _truth_rk3_packed(tk, h, x, tau, P, T, I, lawf, xn)
        for i in range(nx):
            x[i] = xn[i]
        if every or k == K - 1:
            _check_step(x, tk + h, q_e_start, tips, inv_lengths, bound, check, state)
            if state[0] != 0.0:
                break
    for i in range(nx):
        xs[nx + i] = x[i]
    xs[2 * nx] = t + K * h
    for i in range(m):
        s[m + i] = carry[i]
    check[8] = t + K * h
    check[9] = tol


@_njit
def _check_step(x, tk, q_e_start, tips, inv_lengths, bound, check, state):
    """The guard's check of a step's new state x at tk into ``check[4:8]`` (:func:`_substeps`' rule);
    ``state`` = [locked, largest f so far] carried across the update's steps."""
    if state[0] != 0.0:
        return
    ss, kk, f = _state_check(x, q_e_start, tips, inv_lengths)
    if not np.isfinite(ss) or f > bound or f > state[1]:
        state[1] = f
        check[4] = ss
        check[5] = kk
        check[6] = f
        check[7] = tk
        if not np.isfinite(ss) or f > bound:
            state[0] = 1.0


@_njit
def _digital_substeps(t, H, K, t0, noise, ka, P, T, I, ctl_at, lawf, rtol, atol, max_steps, h_min, kappa, eta_min,
                      max_age, z_atol, tips, inv_lengths, bound, every, xs, meta, jac, z, s, check, lag):
    """One discrete update of :class:`CompiledDigitalLoop`: K samples of H from t, in Drake's update buffers.

    Sample k at t_k = t + k H (from just after t0 on): the torque becomes the law on the previous sample
    and the sensors take this one (:func:`_sample_update`, noise row k), then the truth plant integrates
    [t_k, t_k + H] with it held (``implicit_stepper._integrate``, as DiscreteFlexibleLoopPlant's step does
    it: the command saturated by ``act``'s limit, and with the plant's torque lag the lag's exact solution
    ``lagged_torque_into`` over the step, T being ``act``'s), then the guard's check of the new state
    (:func:`_check_step`). The groups as the plant's: ``xs``
    [x_j, x_j+K], ``meta`` [t_j+K, h, eta, counters, age], ``jac`` [J_q, J_v, W, pivots, h_lu], ``z``
    [z_j, z_j+K] (empty without the amplifiers), ``lag`` [tau_m(t_j), tau_m(t_j+K)] (empty without the
    lag), ``s`` the sensors' state with the held torque after the
    first and the last sample, and ``check``, as :func:`_substeps`' (``every``, ``bound`` and the stop at a
    state beyond it likewise). Returns (status, t_k): ``implicit_stepper.STATUS_OK`` or the failed sample's
    status and time (the buffers then hold the samples before it).
    """
    n = I[1]
    m = 2 * n
    nn = n * n
    mz = z.shape[0] // 2
    tol = 1e-9 * H
    due = t >= meta[0] - tol
    x = np.empty(m)
    zc = np.empty(mz)
    for i in range(m):
        x[i] = xs[m + i] if due else xs[i]
    for i in range(mz):
        zc[i] = z[mz + i] if due else z[i]
    _roll_check(t, check)
    for i in range(m):
        xs[i] = x[i]
    for i in range(mz):
        z[i] = zc[i]
    targs = _truth_args(P, T, I)
    alpha = _f(P, T, 24)
    Af = _a2(P, T, 26)
    Bf = _a2(P, T, 27)
    ctl = _ctl_params(P, T, ctl_at)
    act = _act_params(P, T, TRUTH_ACT_AT)
    limit = act[0]
    lagged = lag.shape[0] > 0
    inv_tc = 1.0 / act[1] if lagged else 0.0
    tau_m = np.empty(6)
    for i in range(6):
        tau_m[i] = (lag[6 + i] if due else lag[i]) if lagged else 0.0
    if lagged:
        for i in range(6):
            lag[i] = tau_m[i]
    ms = s.shape[0] // 2
    n_s = ms - 6
    carry = np.empty(ms)
    for i in range(ms):
        carry[i] = s[ms + i] if due else s[i]
    new = np.empty(ms)
    theta = np.empty(6)
    strain = np.empty(6)
    Jq = jac[0:nn].reshape((n, n))
    Jv = jac[nn:2 * nn].reshape((n, n))
    W = jac[2 * nn:3 * nn].reshape((n, n))
    piv = np.empty(n, dtype=np.int64)
    h_lu = jac[3 * nn + n:3 * nn + n + 1]
    state = np.zeros(2)
    state[1] = -1.0
    for k in range(K):
        tk = _grid_time(t, k, H, tol)
        # the readings as the self-stepping truth loop's (_loop_readings), the amplifiers' output from z
        _loop_readings(False, x, n - 6, 0, 0, P, T, 25, theta, strain)
        for i in range(min(mz, 6)):
            strain[i] = zc[i]
        _sample_step(tk, t0, tol, carry, new, theta, strain, noise[k], ka, ctl, lawf)
        if k == 0:
            for i in range(ms):
                s[i] = carry[i]
        tau = np.empty(6)
        torque_saturation(carry[n_s:n_s + 6].copy(), limit, tau)
        if not np.all(np.isfinite(tau)):
            return -1, tk
        tau_m0 = tau_m.copy() if lagged else tau
        for i in range(n):
            piv[i] = int(jac[3 * nn + i])
        age = meta[7]
        valid = age >= 0.0 and age < max_age
        q0 = x[:n].copy()
        v0 = x[n:].copy()
        z0 = zc.copy()
        q, v, zn, h_next, eta, steps, evals, rejects, fresh, status = _integrate(
            *targs, q0, v0, tau, tau_m0, inv_tc, alpha, H, meta[1], meta[2], rtol, atol, max_steps, h_min, kappa, eta_min,
            Jq, Jv, valid, Af, Bf, z0, z_atol, W, piv, h_lu)
        if status != STATUS_OK:
            return status, tk
        for i in range(n):
            jac[3 * nn + i] = piv[i]
            x[i] = q[i]
            x[n + i] = v[i]
        for i in range(mz):
            zc[i] = zn[i]
        if lagged:
            lagged_torque_into(tau_m, tau, tau_m0, inv_tc, H)
        meta[1] = min(h_next, H)
        meta[2] = eta
        meta[3] += steps
        meta[4] += evals
        meta[5] += rejects
        meta[6] += fresh
        meta[7] = 0.0 if fresh else age + 1.0
        if every or k == K - 1:
            _check_step(x, tk + H, 6, tips, inv_lengths, bound, check, state)
            if state[0] != 0.0:
                break
    for i in range(m):
        xs[m + i] = x[i]
    for i in range(mz):
        z[mz + i] = zc[i]
    if lagged:
        for i in range(6):
            lag[6 + i] = tau_m[i]
    for i in range(ms):
        s[ms + i] = carry[i]
    meta[0] = t + K * H
    check[8] = t + K * H
    check[9] = tol
    return STATUS_OK, t


@_njit
def _truth_outputs(t, x, s, P, T, I, sens, lawf, y):
    """The truth loop's outputs into y (OUTPUTS, the energy aside: :func:`_truth_energy`): theta, its rate,
    the payload pose through arm 1 (rho) and the closure error F_1 - F_2 (angle wrapped), of
    ``dynamics_kernel._pose_kernel``, and the signals (:func:`_signals`)."""
    n = I[1]
    ta = _truth_args(P, T, I)
    N, tip_x, s_len, psi_tip, dpsi_tip = ta[0], ta[1], ta[2], ta[13], ta[14]
    j1, j6, xP, LP = ta[22], ta[23], ta[24], ta[25]
    q = x[:n].copy()
    rho1, rho2 = _pose_kernel(q, N, tip_x, s_len, psi_tip, dpsi_tip, xP, LP, j1, j6)
    theta = np.empty(6)
    theta_dot = np.empty(6)
    for i in range(6):
        theta[i] = x[i]
        theta_dot[i] = x[n + i]
        y[i] = x[i]
        y[6 + i] = x[n + i]
    for i in range(3):
        y[12 + i] = rho1[i]
        y[15 + i] = rho1[i] - rho2[i]
    y[17] = _wrap(y[17])
    y[18] = 0.0
    strain = np.empty(6)
    strain_rate = np.empty(6)
    _strains(x[6:n], x[n + 6:2 * n], x[2 * n:], _a2(P, T, 25), _a2(P, T, 26), _a2(P, T, 27), strain, strain_rate)
    _signals(t, theta, theta_dot, strain, strain_rate, s, sens, _ctl_params(P, T, 28), lawf, s.shape[0] > 0, y)


@_njit
def _truth_energy(x, P, T, I):
    """The truth plant's energy (J) at its state x (``dynamics_kernel._energy_kernel``)."""
    n = I[1]
    return _energy_kernel(*_truth_args(P, T, I), x[:n].copy(), x[n:2 * n].copy())
