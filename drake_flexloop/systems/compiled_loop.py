"""CompiledClosedLoop: the paper's closed loop as one float LeafSystem, for simulation speed.

The scenario diagram of :mod:`drake_flexloop.experiments.simulation` keeps
the loop's blocks apart (plant, sensors, gauge amplifiers, estimator,
controller, trajectory source, torque hold), as users build their own loops
from them and ``Linearize`` converts them to AutoDiffXd. Each Python block
costs about 10 us per evaluation whatever it computes (Drake's call into
Python and its port reads; docs/design.md, "The closed loop's speed"), and
the loop has five of them, so the blocks alone cap L1 near 1x real time.

This system is the same loop with one Python call per evaluation: its
derivative is one compiled function made of the blocks' own compiled
kernels (``design_plant_rates``' pieces or the truth plant's Lilly-Orin
kernel, the gauge amplifiers' ``gauge_filter_matrices``, the estimator's
``mu_tip_poses``/``mu_tip_rates`` of eqs. (8), (9), the law
``control.laws.passivity_law`` of eqs. (54), (28) with any feedforward, the
reference ``reference_at`` and the complete reference's ``complete_at``) and, with sampled
sensors, one discrete update per sample does the sample, the estimate, the
law and the hold (``_sensor_update``, the SensorModel's own kernel). Every
parameter is read from the blocks it replaces (:func:`compiled_closed_loop`),
so there is one home for each equation and each number.

Two ways to integrate it. Under the scenarios' fixed-step RK3 (Drake's
``runge_kutta3`` without error control) it steps itself: one discrete update
takes K steps of h (``_substeps``), each the sample and the hold, then
Kutta's three stages exactly as Drake's RungeKutta3Integrator forms them
(``_rk3_combine``), so K steps cost one Python call instead of 3 K
derivative evaluations. Its discrete state is then x(t_j), set by the update
at t_(j-K): every reader of a run (the loggers, the guard, the stop times)
reads it on the grid of K h, which
:func:`~drake_flexloop.experiments.simulation.build_scenario` checks before
it chooses this form and K. The guard still checks every step: the update's
``state_check`` sums up its K states (the first beyond the guard's tip
bound or not finite, else the one with the largest tip fraction, with its
time). Under any other integrator it is a continuous system whose
derivative Drake's integrator evaluates. :class:`CompiledDigitalLoop` does
the same on the discrete truth plant: K samples per update, each the law,
the sample and the plant's implicit step (``_digital_substeps``).

Timing is the separate diagram's. With sampled sensors, sample 0 is taken
by an initialization event at t_0 and the held torque starts at the law's
value from it; at ``t_k = k T`` the torque switches to the law evaluated on
the previous sample at the reference's ``t_k`` (the ZeroOrderHold samples
the controller before the sensors' update is seen: one sample of delay),
then the sensors take sample k.

Ports: outputs only, the plant interface (``theta``, ``theta_dot``, ``q_e``,
``q_e_dot``, ``rho``, ``state``, ``closure_error``, ``energy``; the plant's
state without the amplifiers' states) and the loop's signals ``theta_meas``
(the encoder readings the estimator sees), ``rho_est`` (the estimator's
``rho``), ``rho_mu``, ``rho_d``, ``tau_hat`` and ``tau`` (the torque the
plant receives). Float only; for linearisation use the separate blocks.
The reference test (tests/experiments/test_closed_loop_reference.py) holds
it to the separate blocks' recorded trajectories.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ContinuousStateIndex, Diagram, DiagramBuilder, LeafSystem, ValueProducer
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from drake_flexloop.model.kernels import Entry
from drake_flexloop.control.loop_kernels import _complete_at, _reference_at
from drake_flexloop.control.mu_tip import _mu_tip_poses, _mu_tip_rates
from drake_flexloop.model.dynamics_kernel import (HAVE_NUMBA, _energy_kernel, _flex_modes_joints, _kernel, _njit,
                                                  _pose_kernel, _state_check, _wrap)
from drake_flexloop.model.implicit_stepper import _ETA_MIN, _NEWTON_KAPPA, STATUS_OK, _integrate
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.model.rigid_tree_kernel import _design_plant_rates_from, _design_plant_readings
from drake_flexloop.systems.actuators import torque_actuators_from_params
from drake_flexloop.systems.design_plant import DesignPlant
from drake_flexloop.systems.flexible_loop_plant import (_STATUS_TEXT, JACOBIAN_MAX_AGE, DiscreteFlexibleLoopPlant,
                                                        FlexibleLoopPlant, TruthPlantStepFailed, truth_state_at)
from drake_flexloop.systems.gauge_filter import GaugeFilter
from drake_flexloop.systems.joint_friction import joint_friction_from_params
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.law_controller import LawController
from drake_flexloop.systems.passivity_controller import PassivityController
from drake_flexloop.systems.rigid_loop_plant import own_context
from drake_flexloop.systems.scratch import scratch_value
from drake_flexloop.systems.sensor_model import (N_GAUGES, SensorModel, _NoiseSource, _sensor_update,
                                                 gauge_strain_matrix)
from drake_flexloop.systems.trajectory_source import TrajectorySource

__all__ = ["CompiledClosedLoop", "CompiledDigitalLoop", "compiled_closed_loop", "why_not_compiled", "OUTPUTS"]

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
    m = Af.shape[0]
    for i in range(N_GAUGES):
        r = 0.0
        for j in range(m):
            r += Af[i, j] * z[j]
        for j in range(n_e):
            r += Bf[i, j] * q_e[j]
        strain[i] = z[i]
        strain_rate[i] = r


@_njit
def _filter_rates(q_e, z, Af, Bf, out):
    """dz/dt = A_f z + B_f q_e of the gauge amplifiers into ``out`` (nothing when they are off)."""
    m = Af.shape[0]
    n_e = q_e.shape[0]
    for i in range(m):
        r = 0.0
        for j in range(m):
            r += Af[i, j] * z[j]
        for j in range(n_e):
            r += Bf[i, j] * q_e[j]
        out[i] = r


@_njit
def _control(t, theta, theta_dot, strain, strain_rate, ctl, lawf, est, jac, ref, law):
    """Estimator (8), (9), reference and law (54), (28): est = [rho, rho_mu, rho_dot, rho_mu_dot] (12),
    ref = [rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud, tau_hat_e] (18), law = [tau_hat (3), tau (6)]."""
    g, T_tip, mu, C1, breaks, coeffs, cbreaks, ccoeffs, lp = ctl
    _mu_tip_poses(g, T_tip, mu, C1, theta, strain, est[0:6], jac)
    _mu_tip_rates(T_tip, mu, C1, jac, theta_dot, strain_rate, est[6:12])
    _reference_at(breaks, coeffs, t, ref)
    _complete_at(cbreaks, ccoeffs, t, ref)
    for i in range(9):
        law[i] = 0.0
    lawf(t, theta, theta_dot, strain, strain_rate, est, ref, lp, lp[:0], law)


@_njit
def _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, theta, theta_dot, strain, strain_rate):
    """The sampled sensors' outputs held in their state ``s`` (SensorModel's CalcTheta.. CalcStrainRate)."""
    for i in range(6):
        theta[i] = s[i]
        strain[i] = s[6 + i]
        theta_dot[i] = s[i_rate + i] if rate_a >= 0.0 else (s[i] - s[12 + i]) / period
        strain_rate[i] = s[i_srate + i] if srate_a >= 0.0 else (s[6 + i] - s[18 + i]) / period


@_njit
def _law_on_sample(t, s, sens, ctl, lawf):
    """[tau_hat, tau] (9) of the law at t on the sensors' state ``s`` (:func:`_sampled_readings`, :func:`_control`)."""
    period, rate_a, srate_a, i_rate, i_srate = sens
    tm = np.empty(6)
    tdm = np.empty(6)
    sm = np.empty(6)
    srm = np.empty(6)
    _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, tm, tdm, sm, srm)
    est = np.empty(12)
    jac = np.empty((3, 13))
    ref = np.empty(18)
    law = np.empty(9)
    _control(t, tm, tdm, sm, srm, ctl, lawf, est, jac, ref, law)
    return law


@_njit
def _design_sense(x, n_e, modes, theta, theta_dot, G, joints):
    """Encoder angles and rates of the design plant at ``x`` (theta_rigid - H q_e, eq. 46) into ``theta``..."""
    fm_body_length, s_len, xP, LP, fj1, fj6, Psi1, Psi2 = modes
    _flex_modes_joints(x[:6], x[6:12], x[12:12 + 2 * n_e], fm_body_length, s_len, xP, LP, fj1, fj6, Psi1, Psi2,
                       G, joints)
    for i in range(6):
        theta[i] = joints[i]
        theta_dot[i] = joints[6 + i]


@_njit
def _design_rates(t, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, out):
    """d/dt of [design plant (12 + 2 N_e), amplifiers] into ``out``; ``tau_held`` empty: ideal sensors and the
    law at (t, x), else the held torque."""
    n_e = Mh_inv.shape[0]
    n_p = 12 + 2 * n_e
    S, Af, Bf = filt
    M = np.empty((6, 6))
    v = np.empty(15)
    G = np.empty((n_e, 6))
    joints = np.empty(12)
    J = _design_plant_readings(x, tree, modes, M, v, G, joints)
    z = x[n_p:]
    if tau_held.shape[0] == 0:
        strain = np.empty(6)
        strain_rate = np.empty(6)
        _strains(x[12:12 + n_e], x[12 + n_e:n_p], z, S, Af, Bf, strain, strain_rate)
        est = np.empty(12)
        jac = np.empty((3, 13))
        ref = np.empty(18)
        law = np.empty(9)
        _control(t, joints[0:6], joints[6:12], strain, strain_rate, ctl, lawf, est, jac, ref, law)
        tau = law[3:9].copy()
    else:
        tau = tau_held.copy()
    _design_plant_rates_from(x, tau, M, v, J, G, alpha, Mh_inv, Minv_K, Minv_D, out)
    _filter_rates(x[12:12 + n_e], z, Af, Bf, out[n_p:])


@_njit
def _truth_rates(t, x, tau_held, targs, alpha, n, filt, ctl, lawf, out):
    """d/dt of [truth plant (2n), amplifiers] into ``out`` (Lilly-Orin, eqs. 10-12); ``tau_held`` as
    :func:`_design_rates`'."""
    S, Af, Bf = filt
    z = x[2 * n:]
    if tau_held.shape[0] == 0:
        strain = np.empty(6)
        strain_rate = np.empty(6)
        _strains(x[6:n], x[n + 6:2 * n], z, S, Af, Bf, strain, strain_rate)
        est = np.empty(12)
        jac = np.empty((3, 13))
        ref = np.empty(18)
        law = np.empty(9)
        _control(t, x[0:6], x[n:n + 6], strain, strain_rate, ctl, lawf, est, jac, ref, law)
        tau = law[3:9].copy()
    else:
        tau = tau_held.copy()
    q = x[:n].copy()
    qd = x[n:2 * n].copy()
    qdd = _kernel(*targs, q, qd, tau, alpha)[0]
    for i in range(n):
        out[i] = qd[i]
        out[n + i] = qdd[i]
    _filter_rates(x[6:n], z, Af, Bf, out[2 * n:])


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
def _design_rk3(t, h, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, out):
    """One RK3 step of h seconds of :func:`_design_rates` from (t, x) into ``out``."""
    nx = x.shape[0]
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    xs = np.empty(nx)
    _design_rates(t, x, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, k1)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 1)
    _design_rates(t + 0.5 * h, xs, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, k2)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 2)
    _design_rates(t + h, xs, tau_held, tree, modes, alpha, Mh_inv, Minv_K, Minv_D, filt, ctl, lawf, k3)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 3)


@_njit
def _truth_rk3(t, h, x, tau_held, targs, alpha, n, filt, ctl, lawf, out):
    """One RK3 step of h seconds of :func:`_truth_rates` from (t, x) into ``out``."""
    nx = x.shape[0]
    k1 = np.empty(nx)
    k2 = np.empty(nx)
    k3 = np.empty(nx)
    xs = np.empty(nx)
    _truth_rates(t, x, tau_held, targs, alpha, n, filt, ctl, lawf, k1)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 1)
    _truth_rates(t + 0.5 * h, xs, tau_held, targs, alpha, n, filt, ctl, lawf, k2)
    _rk3_combine(x, h, k1, k2, k3, xs, out, 2)
    _truth_rates(t + h, xs, tau_held, targs, alpha, n, filt, ctl, lawf, k3)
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
    else:
        period, rate_a, srate_a, i_rate, i_srate = sens
        tm = np.empty(6)
        tdm = np.empty(6)
        sm = np.empty(6)
        srm = np.empty(6)
        _sampled_readings(s, period, rate_a, srate_a, i_rate, i_srate, tm, tdm, sm, srm)
    _control(t, tm, tdm, sm, srm, ctl, lawf, est, jac, ref, law)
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
                   period, ctl, lawf, out):
    """One sample period's discrete update into ``out``: the held torque becomes the law on the previous
    sample (s) at t, then the sensors take this sample (SensorModel's kernel)."""
    n_s = s.shape[0] - 6
    law = _law_on_sample(t, s, (period, rate_a, srate_a, i_rate, i_srate), ctl, lawf)
    _sensor_update(s[:n_s], theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                   period, out[:n_s])
    for i in range(6):
        out[n_s + i] = law[3 + i]


# ---------------------------------------------------------------- one flat parameter array per loop

#: The kinds of the design loop's parameter leaves, in order (``_design_params``): 0 a float, k a k-d array.
_DESIGN_LEAVES = (1, 1, 1, 1, 1, 1, 1, 0,  # tree: j1, body lengths, masses, mass centres, inertias, rotors, j6, x_P
                  1, 1, 0, 0, 1, 1, 2, 2,  # modes: body lengths, stator lengths, x_P, L_P, j1, j6, Psi_1, Psi_2
                  0, 2, 2, 2,  # alpha, Mhat^-1, Mhat^-1 K, Mhat^-1 D
                  2, 2, 2,  # S, A_f, B_f
                  1, 2, 0, 0, 1, 3, 1, 3, 1)  # g, T_tip, mu, C1, the quintic, the complete reference, the law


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
                 1, 2, 0, 0, 1, 3, 1, 3, 1)  # ctl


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
    _truth_rk3(t, h, x, tau_held, targs, _f(P, T, 24), n, filt, _ctl_params(P, T, 28), lawf, out)


@_njit
def _sample_update_packed(t, s, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate,
                          period, P, T, i_ctl, lawf, out):
    """:func:`_sample_update` with ctl from the flat parameters (leaves from ``i_ctl``)."""
    _sample_update(t, s, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate, period,
                   _ctl_params(P, T, i_ctl), lawf, out)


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
                _ctl_params(P, T, 23), lawf, out)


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
        std, delta, adc_step, adc_full, rate_a, srate_a, i_rate, i_srate, period = ka
        _sample_update(tk, carry, theta, strain, w, std, delta, adc_step, adc_full, rate_a, srate_a, i_rate,
                       i_srate, period, ctl, lawf, new)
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
                      max_age, z_atol, tips, inv_lengths, bound, every, xs, meta, jac, z, s, check):
    """One discrete update of :class:`CompiledDigitalLoop`: K samples of H from t, in Drake's update buffers.

    Sample k at t_k = t + k H (from just after t0 on): the torque becomes the law on the previous sample
    and the sensors take this one (:func:`_sample_update`, noise row k), then the truth plant integrates
    [t_k, t_k + H] with it held (``implicit_stepper._integrate``, as DiscreteFlexibleLoopPlant's step does
    it), then the guard's check of the new state (:func:`_check_step`). The groups as the plant's: ``xs``
    [x_j, x_j+K], ``meta`` [t_j+K, h, eta, counters, age], ``jac`` [J_q, J_v, W, pivots, h_lu], ``z``
    [z_j, z_j+K] (empty without the amplifiers), ``s`` the sensors' state with the held torque after the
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
        tau = carry[n_s:n_s + 6].copy()
        if not np.all(np.isfinite(tau)):
            return -1, tk
        for i in range(n):
            piv[i] = int(jac[3 * nn + i])
        age = meta[7]
        valid = age >= 0.0 and age < max_age
        q0 = x[:n].copy()
        v0 = x[n:].copy()
        z0 = zc.copy()
        q, v, zn, h_next, eta, steps, evals, rejects, fresh, status = _integrate(
            *targs, q0, v0, tau, tau, 0.0, alpha, H, meta[1], meta[2], rtol, atol, max_steps, h_min, kappa, eta_min,
            Jq, Jv, valid, Af, Bf, z0, z_atol, W, piv, h_lu)
        if status != STATUS_OK:
            return status, tk
        for i in range(n):
            jac[3 * nn + i] = piv[i]
            x[i] = q[i]
            x[n + i] = v[i]
        for i in range(mz):
            zc[i] = zn[i]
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


# ---------------------------------------------------------------- the system

def why_not_compiled(plant, estimator, controller, sensors=None, gauge_filter=None) -> str | None:
    """Why these blocks cannot become one :class:`CompiledClosedLoop` (a sentence), or None when they can.

    It takes the package's own float blocks (their very classes) with nothing else in the loop, N >= 1:
    the design plant with the reference Mhat_ee, the continuous truth plant with Lilly-Orin
    (:class:`CompiledClosedLoop`), or the discrete truth plant with the sampled sensors at its time step
    (:class:`CompiledDigitalLoop`); the gauge estimator; the paper's controller with the paper's
    feedforward and reference; ideal or sampled sensors, with or without the amplifiers; no torque lag or joint friction;
    numba present.
    """
    if not HAVE_NUMBA:
        return "numba is not installed"
    rig = plant.rig if type(plant) is DesignPlant else getattr(plant, "_rig", None)
    if rig is None or rig.N == 0:
        return "a rigid rig (modes_per_link 0)"
    if type(plant) is DesignPlant:
        if not plant.flexible_modes._fast:
            return "the design plant with mass_matrix 'current'"
    elif type(plant) is FlexibleLoopPlant:
        if plant._fd_name != "lilly_orin":
            return "the truth plant's null-space forward dynamics"
    elif type(plant) is DiscreteFlexibleLoopPlant:
        if sensors is None:
            return "the discrete truth plant with ideal sensors"
        if abs(plant.time_step - sensors.sample_period) > 1e-12 * sensors.sample_period:
            return "a discrete truth plant whose time step is not the sensors' sample period"
        if sensors._strain_input != (plant._filter is not None):
            return "sampled sensors that do not read the plant's amplifiers"
        gauge_filter = None  # the discrete plant integrates the amplifiers itself
    else:
        return f"the plant {type(plant).__name__}"
    if type(estimator) is not MuTipEstimator:
        return f"the estimator {type(estimator).__name__}"
    if type(controller) not in (PassivityController, LawController):
        return "a controller that is not a law kernel (PassivityController or LawController)"
    if sensors is not None and type(sensors) is not SensorModel:
        return f"the sensors {type(sensors).__name__}"
    if (sensors is not None and type(plant) is not DiscreteFlexibleLoopPlant
            and sensors._strain_input != (gauge_filter is not None)):
        return "sampled sensors that do not read the amplifiers"
    acts = rig.params.actuators
    if torque_actuators_from_params(acts) is not None or joint_friction_from_params(acts) is not None:
        return "the torque loop's lag, its saturation or joint friction"
    return None


def _first_sample(t, theta, strain, w, kernel_args, sens, ctl, lawf, n_s) -> np.ndarray:
    """The sensors' state at sample 0 with its held torque (n_s + 6): the SensorModel's initialization (sample
    0 is also the previous sample, so the rates start at zero; the filtered rates at zero) and the law on it."""
    first = np.zeros(n_s)
    _sensor_update(np.zeros(n_s), theta, strain, w, *kernel_args, first)
    s = np.zeros(n_s + 6)
    s[0:12] = first[0:12]
    s[12:24] = first[0:12]
    s[n_s:] = _law_on_sample(float(t), s, sens, ctl, lawf)[3:9]
    return s


def _noise_of(cache, context, kernel_args, period, zero):
    """The strain noise w_k of the sample at the context's time (SensorModel's draw), or ``zero`` without noise."""
    if kernel_args[0] <= 0.0:
        return zero
    return cache.Eval(context).standard_normal(round(float(context.get_time()) / period))


def _noises_of(cache, context, kernel_args, period, t, h, rows):
    """The strain noise of the samples at t, t + h, .. into ``rows`` (K, 6) (SensorModel's draws, as
    :func:`_noise_of`'s), or ``rows`` as they are (zero) without noise."""
    if kernel_args[0] > 0.0:
        source = cache.Eval(context)
        for i in range(rows.shape[0]):
            rows[i] = source.standard_normal(round((t + i * h) / period))
    return rows


def _control_params(estimator, controller, source):
    """The argument ``ctl`` of :func:`_control`, read from the blocks it replaces."""
    if estimator._mu != controller._mu or estimator._C1 != controller._C1:
        raise ValueError(f"the estimator's mu, C1 = {estimator._mu}, {estimator._C1} differ from the "
                         f"controller's {controller._mu}, {controller._C1}; valid: the same values")
    breaks, coeffs = source.quintic_pieces
    cbreaks, ccoeffs = source.complete_pieces
    return (estimator._geometry, estimator._T_tip, float(estimator._mu), float(estimator._C1), breaks, coeffs,
            cbreaks, ccoeffs, controller.law_parameters)


class _LoopLeaf(LeafSystem):
    """The one Python system of :class:`CompiledClosedLoop`: its state, derivative, sampling and signals.

    Continuous state: the plant's (design: the cut tree's [theta, thetadot] (12) then [q_e, qdot_e]; truth:
    [q, qdot] (2n)) then the gauge amplifiers' z (0, 6 or 12), on Drake's state port ``x``. With sampled
    sensors, discrete state: the SensorModel's state then the held torque (6, N m). Outputs :data:`OUTPUTS`.
    """

    def __init__(self, plant, estimator, controller, source, sensors=None, gauge_filter=None, step=None,
                 substeps=1, tip_bound=math.inf, check_each_step=True):
        LeafSystem.__init__(self)
        why = why_not_compiled(plant, estimator, controller, sensors, gauge_filter)
        if why is None and type(plant) is DiscreteFlexibleLoopPlant:
            why = "the discrete truth plant (its loop is CompiledDigitalLoop)"
        if why is not None:
            raise ValueError(f"these blocks cannot be compiled into one closed loop: {why}")
        self._rig = rig = plant.rig if isinstance(plant, DesignPlant) else plant._rig
        self._design = isinstance(plant, DesignPlant)
        self._ctl = _control_params(estimator, controller, source)
        self._lawf = controller.law
        self._law_name = getattr(controller, "law_name", "PassivityController")
        # the per-update and per-output calls pass the law (a kernel) as an argument: through their entry points
        self._substeps_call = Entry(_substeps)
        self._outputs_call = Entry(_design_outputs)
        self._truth_outputs_call = Entry(_truth_outputs)
        n_e = rig.n_e
        S = sensors._S if sensors is not None else gauge_strain_matrix(rig, estimator._sensors)
        if gauge_filter is not None:
            Af, Bf = gauge_filter.matrices
        else:
            Af, Bf = np.zeros((0, 0)), np.zeros((0, n_e))
        self._filt = (np.ascontiguousarray(S), np.ascontiguousarray(Af), np.ascontiguousarray(Bf))
        self._m_z = Af.shape[0]
        if self._design:
            lc, fm = plant.rigid_loop.loop_closure, plant.flexible_modes
            self._tree = tuple(lc._geometry)
            self._modes = (*fm._geometry, fm._tips[0], fm._tips[1])
            self._alpha = float(lc._alpha)
            self._Mh_inv, self._Minv_K, self._Minv_D = fm._Mh_inv, fm._Minv_K, fm._Minv_D
            self._Mh, self._K_ee = fm._Mh, np.ascontiguousarray(rig.K_ee)
            self._n_p = 12 + 2 * n_e
            self._packed = _pack(_leaves((self._tree, self._modes, self._alpha, self._Mh_inv, self._Minv_K,
                                          self._Minv_D, self._filt, self._ctl)), _DESIGN_LEAVES)
        else:
            self._targs = plant._fast._args
            self._alpha = float(plant._fast.alpha)
            self._n = rig.n
            self._n_p = 2 * rig.n
            ta = self._targs
            floats = [a for k, a in enumerate(ta) if k not in (0, 18)]
            self._packed = _pack(_leaves((tuple(floats), self._alpha, self._filt, self._ctl)), _TRUTH_LEAVES)
            self._ints = np.concatenate([[int(ta[0]), rig.n], np.asarray(ta[18], dtype=np.int64)]).astype(np.int64)
        self._ctl_at = 23 if self._design else 28
        if self._design:
            self._ints = np.zeros(0, dtype=np.int64)
        self._sampled = sensors is not None
        self._nx = nx = self._n_p + self._m_z
        self._h = None if step is None else float(step)
        if self._h is None:
            self.DeclareContinuousState(nx)
        else:
            if not (math.isfinite(self._h) and self._h > 0.0):
                raise ValueError(f"step = {step!r} is out of range; valid: (0, inf) s")
            if self._sampled and abs(self._h - sensors._period) > 1e-12 * sensors._period:
                raise ValueError(f"step = {step!r} s with the sampled sensors; valid: their sample period "
                                 f"{sensors._period!r} s")
            if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
                raise ValueError(f"substeps = {substeps!r} is out of range; valid: an integer >= 1")
            if not tip_bound > 0.0:
                raise ValueError(f"tip_bound = {tip_bound!r} is out of range; valid: (0, inf]")
            # [x_k, x_k+1, t_k+1]: the state over [t_k, t_k+1) and the one due at t_k+1, as
            # DiscreteFlexibleLoopPlant holds them: a reader at t_k+1 gets x_k+1 even when Drake orders its
            # event at t_k+1 (a logger's, a stop) one rounding error after the step's
            self._xs_index = self.DeclareDiscreteState(2 * nx + 1)
            # [c_j, c_j+K, t_j+K, tolerance], c = [x . x, k, f, t_c] (dynamics_kernel._state_check, the
            # divergence guard's check, of the state at t_c): c_j+K sums up the update's K steps (_substeps); on
            # Drake's state port, the guard selects c as the state is selected (c_j+K from t_j+K - tolerance on)
            self._check_index = self.DeclareDiscreteState(10)
            self._K = int(substeps)
            self._tip_bound = float(tip_bound)
            self._every = bool(check_each_step)
            self._q_e_start = 12 if self._design else 6
            self._tips = np.ascontiguousarray(np.stack([bas.tip_values() for bas in rig.bases]))
            self._inv_lengths = 1.0 / np.array([bas.length for bas in rig.bases])
            self.DeclarePeriodicDiscreteUpdateEvent(self._K * self._h, 0.0, self._step)
        self._none = np.zeros(0)
        if self._sampled:
            self._kernel_args = sensors._kernel_args  # std, delta, adc step, adc range, a, b, i_rate, i_srate, T
            self._period = float(sensors._period)
            a = self._kernel_args
            self._sens = (self._period, a[4], a[5], a[6], a[7])
            self._n_s = sensors.CreateDefaultContext().get_discrete_state_vector().size()
            seed = int(sensors._default_seed)
            self._zero_noise = np.zeros(N_GAUGES)
            self._noise_cache = self.DeclareCacheEntry(
                "strain-noise generator",
                ValueProducer(allocate=lambda: AbstractValue.Make(_NoiseSource(seed)),
                              calc=lambda context, value: None),
                prerequisites_of_calc={self.nothing_ticket()},
            )
            # [s_j, s_j+K-1]: the sensors' state with the held torque after an update's first sample and after
            # its last, selected as the state is (_substeps); the same twice when Drake integrates the loop
            self._s_index = self.DeclareDiscreteState(2 * (self._n_s + 6))
            self._t0_index = self.DeclareDiscreteState(1)  # the start time (sample 0's)
            self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            if self._h is None:  # stepping itself, the loop samples inside its step
                self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._period, self._update)
        else:
            self._sens = (1.0, -1.0, -1.0, 0, 0)
        if self._h is not None:
            K = self._K
            if self._sampled:
                a = self._kernel_args
                self._sens_args = (float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4]), float(a[5]),
                                   int(a[6]), int(a[7]), float(a[8]))
                self._noise_rows = np.zeros((K, N_GAUGES))
            else:
                self._sens_args = (0.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0, 0, 1.0)
            self._no_noise = np.zeros((K, N_GAUGES))
        # Writable copies of the context's state for the compiled calls: numba's dispatcher takes the
        # read-only views Drake gives through its slow path, about 10 us per call.
        n_sd = 2 * (self._n_s + 6) if self._sampled else 0
        self._work = self.DeclareCacheEntry(
            "scratch: writable copies of the state", ValueProducer(
                allocate=lambda: scratch_value(x=nx, s=n_sd), calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        deps = {self.time_ticket(), self.xc_ticket(), self.xd_ticket()}
        self._outputs = self.DeclareCacheEntry(
            "the loop's outputs (OUTPUTS)", ValueProducer(allocate=lambda: scratch_value(y=_N_OUT),
                                                          calc=self._CalcOutputs),
            prerequisites_of_calc=deps)
        # all of OUTPUTS on one port, which CompiledClosedLoop's Demultiplexer cuts (C++): one Python call per
        # read time for all the loggers
        self.DeclareVectorOutputPort("signals", _N_OUT, lambda c, o: o.SetFromVector(self._outputs.Eval(c).y),
                                     prerequisites_of_calc={self._outputs.ticket()})
        if not self._design:  # the truth plant's energy is costly: only when asked
            self.DeclareVectorOutputPort("energy", 1, self._CalcTruthEnergy, prerequisites_of_calc=deps)
        if self._h is None:
            self.DeclareStateOutputPort("x", ContinuousStateIndex(0))
        else:
            at_t = {self.xd_ticket(), self.time_ticket()}
            self.DeclareVectorOutputPort("x", nx, lambda c, o: o.SetFromVector(self._x_now(c)),
                                         prerequisites_of_calc=at_t)
            self.DeclareStateOutputPort("state_check", self._check_index)

    @property
    def rig(self):
        """The rig of the loop's plant."""
        return self._rig

    # ---------------------------------------------------------------- dynamics

    def _x_now(self, context):
        """The plant's (and amplifiers') state, a writable copy: the continuous state, or stepping itself, the
        discrete state x(t_k) the update at t_k-1 set."""
        x = self._work.Eval(context).x
        if self._h is None:
            np.copyto(x, context.get_continuous_state_vector().get_value())
            return x
        xs = context.get_discrete_state(self._xs_index).get_value()
        nx = self._nx
        np.copyto(x, xs[nx:2 * nx] if self._due(context, xs[2 * nx]) else xs[:nx])
        return x

    def _due(self, context, t_next) -> bool:
        """Whether the context's time has reached t_k+1 (to a billionth of a step)."""
        return context.get_time() >= t_next - 1e-9 * self._h

    def _s_now(self, context):
        """The sensors' state and the held torque, a writable copy (empty with ideal sensors)."""
        if not self._sampled:
            return self._none
        s = self._work.Eval(context).s
        np.copyto(s, context.get_discrete_state(self._s_index).get_value())
        m = self._n_s + 6
        if self._h is not None and self._due(context, context.get_discrete_state(self._xs_index).get_value()[-1]):
            return s[m:]
        return s[:m]

    def _held(self, context):
        return self._s_now(context)[self._n_s:] if self._sampled else self._none

    def _step(self, context, discrete_state):
        """One update: K steps of h, each the sample and the hold (sampled sensors, from t_1 on), then Kutta's
        RK3 (:func:`_substeps`)."""
        t = float(context.get_time())
        xs = discrete_state.get_mutable_vector(self._xs_index).get_mutable_value()
        check = discrete_state.get_mutable_vector(self._check_index).get_mutable_value()
        if self._sampled:
            s = discrete_state.get_mutable_vector(self._s_index).get_mutable_value()
            noise, t0 = self._noises(context, t), self._t0(context)
        else:
            s, noise, t0 = self._none, self._no_noise, t
        self._substeps_call(self._design, t, self._h, self._K, t0, noise, self._sens_args, *self._packed,
                  self._ints, self._ctl_at, self._lawf, self._rig.n_e, self._n_p, self._m_z, self._q_e_start, self._tips, self._inv_lengths,
                  self._tip_bound, self._every, xs, s, check)

    def _t0(self, context):
        return context.get_discrete_state(self._t0_index).get_value()[0]

    def DoCalcTimeDerivatives(self, context, derivatives):
        if self._h is not None:  # stepping itself: no continuous state (and the kernel must not write)
            return
        x = self._x_now(context)
        tau = self._held(context)
        out = derivatives.get_mutable_vector().get_mutable_value()
        t = context.get_time()
        if self._design:
            _design_rates(t, x, tau, self._tree, self._modes, self._alpha, self._Mh_inv, self._Minv_K,
                          self._Minv_D, self._filt, self._ctl, self._lawf, out)
        else:
            _truth_rates(t, x, tau, self._targs, self._alpha, self._n, self._filt, self._ctl, self._lawf, out)

    def _CalcOutputs(self, context, value):
        y = value.get_mutable_value().y
        x = self._x_now(context)
        s = self._s_now(context)
        t = context.get_time()
        if self._design:
            self._outputs_call(t, x, s, self._tree, self._modes, self._Mh, self._K_ee, self._filt, self._sens,
                            self._ctl, self._lawf, y)
            return
        self._truth_outputs_call(t, x, s, *self._packed, self._ints, self._sens, self._lawf, y)  # the energy port: _CalcTruthEnergy

    def _CalcTruthEnergy(self, context, output):
        output.SetAtIndex(0, _truth_energy(self._x_now(context), *self._packed, self._ints))

    # ---------------------------------------------------------------- the sampled sensors and the hold

    def _readings(self, x):
        """(theta (6), strain (6)) the sensors sample from the continuous state ``x``."""
        n_e = self._rig.n_e
        theta = np.empty(6)
        if self._design:
            theta_dot, G, joints = np.empty(6), np.empty((n_e, 6)), np.empty(12)
            _design_sense_packed(x, n_e, *self._packed, theta, theta_dot, G, joints)
            q_e = x[12:12 + n_e]
        else:
            theta[:] = x[:6]
            q_e = x[6:self._n]
        S, Af, _ = self._filt
        strain = x[self._n_p:self._n_p + N_GAUGES].copy() if Af.shape[0] else S @ q_e
        return theta, strain

    def _noise(self, context):
        return _noise_of(self._noise_cache, context, self._kernel_args, self._period, self._zero_noise)

    def _noises(self, context, t):
        return _noises_of(self._noise_cache, context, self._kernel_args, self._period, t, self._h, self._noise_rows)

    def _initialize(self, context, discrete_state):
        theta, strain = self._readings(self._x_now(context))
        s = _first_sample(context.get_time(), theta, strain, self._noise(context), self._kernel_args, self._sens,
                          self._ctl, self._lawf, self._n_s)
        discrete_state.get_mutable_vector(self._s_index).SetFromVector(np.concatenate([s, s]))
        discrete_state.get_mutable_vector(self._t0_index).SetFromVector([float(context.get_time())])

    def _update(self, context, discrete_state):
        theta, strain = self._readings(self._x_now(context))
        s = self._s_now(context)
        out = discrete_state.get_mutable_vector(self._s_index).get_mutable_value()
        m = self._n_s + 6
        _sample_update(float(context.get_time()), s, theta, strain, self._noise(context), *self._kernel_args,
                       self._ctl, self._lawf, out[:m])
        out[m:] = out[:m]

    # ---------------------------------------------------------------- the start

    def initial_state(self, rho, q_e=None, q_e_dot=None) -> np.ndarray:
        """The continuous state at payload pose rho (m, m, rad) at rest, the amplifiers at zero strain."""
        rig = self._rig
        x = np.zeros(self._n_p + self._m_z)
        if self._design:
            x[:6] = rigid_inverse_kinematics(rig, rho)
            n_e = rig.n_e
            if q_e is not None:
                x[12:12 + n_e] = q_e
            if q_e_dot is not None:
                x[12 + n_e:12 + 2 * n_e] = q_e_dot
        else:
            x[:self._n_p] = truth_state_at(rig, rho, q_e, q_e_dot)
        return x


class CompiledClosedLoop(Diagram):
    """The paper's closed loop in one float system (module docstring); build it with :func:`compiled_closed_loop`.

    A Diagram of the one Python system (:class:`_LoopLeaf`, ``loop``) and Drake's Demultiplexer and
    Multiplexer, which cut the plant's ``q_e``, ``q_e_dot`` and ``state`` out of the state port with no
    Python call. Outputs: :data:`OUTPUTS`, ``q_e``, ``q_e_dot`` and ``state`` (the replaced plant's
    state: design [theta, thetadot of the cut tree, q_e, qdot_e], truth [q, qdot]); stepping itself,
    also ``state_check``: ``[c_j, c_j+K, t_j+K, tolerance]`` with c = [x . x, k, f, t_c] of the state at
    t_c (amplifiers included, ``dynamics_kernel._state_check``), c_j+K being the one due from
    t_j+K - tolerance on and summing up the K steps of the update that ends there (:func:`_substeps`: the
    first state that is not finite or beyond ``tip_bound``, else the one with the largest tip fraction);
    the divergence guard reads it instead of the state. No inputs.

    Stepping itself, the loop takes ``substeps`` = K steps of h per discrete update: its state, signals
    and check change every K h only, so every time a run reads them must be on that grid
    (:func:`~drake_flexloop.experiments.simulation.build_scenario` chooses K so). One Python call per K
    steps.
    """

    #: The law the loop runs, for the run's summary.
    law_name = "PassivityController"

    def __init__(self, plant, estimator, controller, source, sensors=None, gauge_filter=None, step=None,
                 substeps=1, tip_bound=math.inf, check_each_step=True):
        Diagram.__init__(self)
        b = DiagramBuilder()
        leaf = b.AddNamedSystem("loop", _LoopLeaf(plant, estimator, controller, source, sensors, gauge_filter,
                                                  step, substeps, tip_bound, check_each_step))
        rig = leaf.rig
        n_e, m_z = rig.n_e, leaf._m_z
        parts = [12, n_e, n_e] if leaf._design else [6, n_e, 6, n_e]
        split = b.AddNamedSystem("split", Demultiplexer(parts + ([m_z] if m_z else [])))
        b.Connect(leaf.GetOutputPort("x"), split.get_input_port())
        q_e, q_e_dot = (1, 2) if leaf._design else (1, 3)
        b.ExportOutput(split.get_output_port(q_e), "q_e")
        b.ExportOutput(split.get_output_port(q_e_dot), "q_e_dot")
        join = b.AddNamedSystem("plant_state", Multiplexer(parts))
        for k in range(len(parts)):
            b.Connect(split.get_output_port(k), join.get_input_port(k))
        b.ExportOutput(join.get_output_port(), "state")
        names = list(OUTPUTS)
        cut = b.AddNamedSystem("signals", Demultiplexer([j - i for i, j in OUTPUTS.values()]))
        b.Connect(leaf.GetOutputPort("signals"), cut.get_input_port())
        for k, name in enumerate(names):
            if name == "energy" and not leaf._design:
                b.ExportOutput(leaf.GetOutputPort("energy"), name)
            else:
                b.ExportOutput(cut.get_output_port(k), name)
        if leaf._h is not None:
            b.ExportOutput(leaf.GetOutputPort("state_check"), "state_check")
        b.BuildInto(self)
        self.loop = leaf
        self.law_name = leaf._law_name
        #: Where q_e starts in the ``state`` port (the replaced plant's layout).
        self.q_e_in_state = 12 if leaf._design else 6

    @property
    def rig(self):
        """The rig of the loop's plant."""
        return self.loop.rig

    def set_initial_pose(self, root_context, rho, q_e=None, q_e_dot=None):
        """Start at payload pose rho (m, m, rad) at rest, as the replaced plant's ``set_initial_pose``.

        ``root_context`` is the root diagram's context or this system's own.
        The amplifiers start at zero strain, as :class:`GaugeFilter`'s state.
        """
        ctx = self.GetMutableSubsystemContext(self.loop, own_context(self, root_context))
        x = self.loop.initial_state(rho, q_e, q_e_dot)
        if self.loop._h is None:
            ctx.SetContinuousState(x)
        else:
            leaf = self.loop
            ctx.get_mutable_discrete_state(leaf._xs_index).SetFromVector(np.concatenate([x, x, [ctx.get_time()]]))
            t = ctx.get_time()
            c = np.array([*_state_check(x, leaf._q_e_start, leaf._tips, leaf._inv_lengths), t], dtype=float)
            ctx.get_mutable_discrete_state(leaf._check_index).SetFromVector(np.concatenate([c, c, [t, 1e-9 * leaf._h]]))

    @property
    def step(self) -> float | None:
        """The loop's own step (s) when it steps itself with RK3, None when Drake's integrator does."""
        return self.loop._h

    @property
    def substeps(self) -> int:
        """Steps of h per discrete update when it steps itself (1 otherwise)."""
        return self.loop._K if self.loop._h is not None else 1


class CompiledDigitalLoop(DiscreteFlexibleLoopPlant):
    """The paper's digital loop on the discrete truth plant, in the plant's own step (module docstring).

    A :class:`DiscreteFlexibleLoopPlant` (the same model, stepper, outputs and ``set_initial_pose``) with
    no torque input: at each ``t_k`` its step takes the torque from the law on the sensors' previous sample
    at the reference's ``t_k``, then the sensors sample ``x_k`` (from ``t_1`` on; sample 0 is the
    initialization's), as the separate blocks do with the plant sampling the controller. One discrete
    update takes ``substeps`` = K samples (:func:`_digital_substeps`, one compiled call), so every time a
    run reads the loop must be on the grid of K sample periods. Three more discrete groups: the
    SensorModel's state with the step's torque, the start time, and the guard's check of the update's K
    states (``state_check``, as :class:`CompiledClosedLoop`'s, with the tip bound ``tip_bound``). More
    outputs, as :class:`CompiledClosedLoop`'s: ``theta_meas``, ``rho_est``, ``rho_mu``, ``rho_d``,
    ``tau_hat``, ``tau`` (the law's value now, as the controller's port the separate blocks log).
    """

    #: The law the loop runs, for the run's summary.
    law_name = "PassivityController"

    def __init__(self, plant, estimator, controller, source, sensors, substeps=1, tip_bound=math.inf,
                 check_each_step=True):
        why = why_not_compiled(plant, estimator, controller, sensors)
        if why is not None or type(plant) is not DiscreteFlexibleLoopPlant:
            raise ValueError("these blocks cannot be compiled into one digital loop: "
                             f"{why or 'not the discrete truth plant'}")
        DiscreteFlexibleLoopPlant.__init__(self, plant._rig, plant.time_step, accuracy=plant.accuracy,
                                           baumgarte_rate=plant._alpha, damping=plant._damping,
                                           max_substeps=plant._max_substeps, gauge_filter=plant._filter is not None,
                                           tau_input=False, update_steps=substeps)
        if not tip_bound > 0.0:
            raise ValueError(f"tip_bound = {tip_bound!r} is out of range; valid: (0, inf]")
        self._K = int(substeps)
        self._tip_bound = float(tip_bound)
        self._every = bool(check_each_step)
        self._ctl = _control_params(estimator, controller, source)
        self._lawf = controller.law
        self.law_name = getattr(controller, "law_name", "PassivityController")
        self._substeps_call = Entry(_digital_substeps)
        self._signals_call = Entry(_signals)
        self._S = np.ascontiguousarray(sensors._S)
        self._kernel_args = sensors._kernel_args
        self._period = float(sensors._period)
        a = self._kernel_args
        self._sens = (self._period, a[4], a[5], a[6], a[7])
        self._n_s = sensors.CreateDefaultContext().get_discrete_state_vector().size()
        # one flat parameter array, as CompiledClosedLoop's truth loop (_TRUTH_LEAVES)
        rig, n = self._rig, self._n
        ta = self._fast._args
        if self._filter is not None:
            Af, Bf = self._filter[0], self._filter[1]
        else:
            Af, Bf = np.zeros((0, 0)), np.zeros((0, rig.n_e))
        filt = (self._S, np.ascontiguousarray(Af), np.ascontiguousarray(Bf))
        floats = [x for k, x in enumerate(ta) if k not in (0, 18)]
        self._packed = _pack(_leaves((tuple(floats), float(self._fast.alpha), filt, self._ctl)), _TRUTH_LEAVES)
        self._ints = np.concatenate([[int(ta[0]), n], np.asarray(ta[18], dtype=np.int64)]).astype(np.int64)
        self._z_tol = self._z_atol if self._filter is not None else np.zeros(0)
        self._none = np.zeros(0)
        self._sens_args = (float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4]), float(a[5]), int(a[6]),
                           int(a[7]), float(a[8]))
        self._noise_rows = np.zeros((self._K, N_GAUGES))
        self._tips = np.ascontiguousarray(np.stack([bas.tip_values() for bas in rig.bases]))
        self._inv_lengths = 1.0 / np.array([bas.length for bas in rig.bases])
        # [c_j, c_j+K, t_j+K, tolerance] as CompiledClosedLoop's state_check
        self._check_index = self.DeclareDiscreteState(10)
        self.DeclareStateOutputPort("state_check", self._check_index)
        seed = int(sensors._default_seed)
        self._zero_noise = np.zeros(N_GAUGES)
        self._noise_cache = self.DeclareCacheEntry(
            "strain-noise generator", ValueProducer(allocate=lambda: AbstractValue.Make(_NoiseSource(seed)),
                                                    calc=lambda context, value: None),
            prerequisites_of_calc={self.nothing_ticket()})
        # [s_j, s_j+K-1] as CompiledClosedLoop's: after the update's first sample and after its last
        self._s_index = self.DeclareDiscreteState(2 * (self._n_s + 6))
        self._t0_index = self.DeclareDiscreteState(1)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize_loop)
        self._signals_cache = self.DeclareCacheEntry(
            "the loop's signals (OUTPUTS)", ValueProducer(allocate=lambda: scratch_value(y=_N_OUT),
                                                          calc=self._CalcSignals),
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        at = {self._signals_cache.ticket()}
        for name in ("theta_meas", "rho_est", "rho_mu", "rho_d", "tau_hat", "tau"):
            i, j = OUTPUTS[name]
            self.DeclareVectorOutputPort(name, j - i, lambda c, o, i=i, j=j: o.SetFromVector(
                self._signals_cache.Eval(c).y[i:j]), prerequisites_of_calc=at)

    def _readings(self, context):
        """(theta (6), strain (6)) the sensors sample: the held state and the amplifiers' output (or S q_e)."""
        x = self._x(context)
        strain = self._z(context)[:N_GAUGES].copy() if self._filter is not None else self._S @ x[6:self._n]
        return x[:6].copy(), strain

    def _noise(self, context):
        return _noise_of(self._noise_cache, context, self._kernel_args, self._period, self._zero_noise)

    def _initialize_loop(self, context, discrete_state):
        theta, strain = self._readings(context)
        s = _first_sample(context.get_time(), theta, strain, self._noise(context), self._kernel_args, self._sens,
                          self._ctl, self._lawf, self._n_s)
        discrete_state.get_mutable_vector(self._s_index).SetFromVector(np.concatenate([s, s]))
        discrete_state.get_mutable_vector(self._t0_index).SetFromVector([float(context.get_time())])

    @property
    def substeps(self) -> int:
        """Samples per discrete update."""
        return self._K

    def _noises(self, context, t):
        return _noises_of(self._noise_cache, context, self._kernel_args, self._period, t, self._h, self._noise_rows)

    def _step(self, context, discrete_state):
        """One update: K samples, each the law, the sample and the plant's step (:func:`_digital_substeps`)."""
        t = float(context.get_time())
        v = discrete_state.get_mutable_vector
        z = v(self._z_index).get_mutable_value() if self._filter is not None else self._none
        t0 = context.get_discrete_state(self._t0_index).get_value()[0]
        status, tk = self._substeps_call(
            t, self._h, self._K, t0, self._noises(context, t), self._sens_args, *self._packed, self._ints, 28,
            self._lawf,
            self._accuracy, self._accuracy, self._max_substeps, 1e-12, _NEWTON_KAPPA, _ETA_MIN, JACOBIAN_MAX_AGE,
            self._z_tol, self._tips, self._inv_lengths, self._tip_bound, self._every,
            v(self._xs_index).get_mutable_value(),
            v(self._meta_index).get_mutable_value(), v(self._jac_index).get_mutable_value(), z,
            v(self._s_index).get_mutable_value(), v(self._check_index).get_mutable_value())
        if status == -1:
            raise TruthPlantStepFailed(f"the truth plant's torque input is not finite at t = {tk:.4f} s", time_s=tk)
        if status != STATUS_OK:
            why = _STATUS_TEXT[status].format(max_steps=self._max_substeps)
            raise TruthPlantStepFailed(f"the truth plant's implicit integrator failed on the step from t = {tk:.4f} s: "
                                       f"{why}", time_s=tk)

    def set_state(self, root_context, x):
        """Set the state ``x = [q, qdot]`` (2n) at the context's time, and the guard's check of it."""
        DiscreteFlexibleLoopPlant.set_state(self, root_context, x)
        ctx = own_context(self, root_context)
        t = ctx.get_time()
        c = np.array([*_state_check(np.asarray(x, dtype=float), 6, self._tips, self._inv_lengths), t])
        ctx.get_mutable_discrete_state(self._check_index).SetFromVector(np.concatenate([c, c, [t, 1e-9 * self._h]]))

    def _s(self, context):
        """The sensors' state with the held torque at the context's time, a writable copy (selected as
        :meth:`_x` selects the plant's state)."""
        both = context.get_discrete_state(self._s_index).get_value()
        m = self._n_s + 6
        t_next = context.get_discrete_state(self._meta_index).value()[0]
        return (both[m:] if context.get_time() >= t_next - 1e-9 * self._h else both[:m]).copy()

    def _CalcSignals(self, context, value):
        y = value.get_mutable_value().y
        s = self._s(context)
        z = np.zeros(6)
        self._signals_call(float(context.get_time()), z, z, z, z, s, self._sens, self._ctl, self._lawf, False, y)


def compiled_closed_loop(plant, estimator, controller, source, sensors=None, gauge_filter=None, step=None,
                         substeps=1, tip_bound=math.inf, check_each_step=True):
    """A :class:`CompiledClosedLoop` from the blocks it replaces (none of them in a diagram).

    ``plant``: a :class:`DesignPlant` or :class:`FlexibleLoopPlant`; ``estimator`` the
    :class:`MuTipEstimator`; ``controller`` the :class:`PassivityController` (any feedforward);
    ``source`` the :class:`TrajectorySource`; ``sensors`` a :class:`SensorModel` (sampled) or None
    (ideal); ``gauge_filter`` the :class:`GaugeFilter` or None. ``step`` h (s): the loop steps itself
    with Drake's RK3 formulas, ``substeps`` steps per discrete update, its guard check ``state_check``
    reporting the first state beyond the tip fraction ``tip_bound`` among every step's
    (``check_each_step``) or the update's last; None: a continuous system. Raises
    ValueError (with :func:`why_not_compiled`'s reason) for blocks it cannot take.
    """
    if not isinstance(source, TrajectorySource):
        raise ValueError(f"the reference {type(source).__name__} is not a TrajectorySource")
    if gauge_filter is not None and not isinstance(gauge_filter, GaugeFilter):
        raise ValueError(f"the amplifiers {type(gauge_filter).__name__} are not a GaugeFilter")
    return CompiledClosedLoop(plant, estimator, controller, source, sensors, gauge_filter, step, substeps, tip_bound,
                              check_each_step)
