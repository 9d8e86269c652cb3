"""Control laws as kernels: the paper's law (54) with every feedforward, and the signature a law of one's own keeps.

A *law* is a kernel (:mod:`drake_flexloop.model.kernels`) with the signature

    law(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out)

* ``t``: time, s;
* ``theta``, ``theta_dot`` (6): the encoder angles and rates the controller
  reads, rad, rad/s; ``strain``, ``strain_rate`` (6): the gauges' readings;
* ``est`` (12): the estimator's ``[rho, rho_mu, rho_dot, rho_mu_dot]``
  (eqs. 8, 9; m, rad and rates), :data:`EST`;
* ``ref`` (18): ``[rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud,
  tau_hat_e]`` (:data:`REF`): the desired payload motion, the mu-tip
  reference (``rho_mud = rho_d`` with the paper's rigid reference) and the
  flexible feedforward's torque beyond the rigid model (zero without it);
* ``params`` (1-d float array): the law's own parameters;
* ``state`` (1-d float array): the law's own state, ``<function>_STATE_SIZE``
  entries (module attribute; default none), starting at zero. It needs the
  sampled sensors: at each sample after the first the law, called on the
  readings held since the last one, may change it in place; every other call
  (the logged signals, the first sample's torque) gets a copy;
* ``out`` (9): the law writes ``[tau_hat (3: N, N, N m), tau (6: N m)]``;
  a law without a task-space force leaves ``tau_hat`` at zero.

The compiled loop calls the law compiled, at the loop's speed; the Drake
block (:class:`~drake_flexloop.systems.law_controller.LawController`, and
:class:`~drake_flexloop.systems.passivity_controller.PassivityController`
for this module's :func:`passivity_law`) calls the same function, compiled
for floats and as its generic form for AutoDiffXd.

:func:`passivity_law` is eq. (54) with the load sharing (28)::

    tau_hat = M_rhorho (rhoddot_d - Lambda rhotildedot_mu)
              + C_rho (rhodot_d - Lambda rhotilde_mu)
              - K_d (rhotildedot_mu + Lambda rhotilde_mu) [+ tau_hat_e]
    tau     = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat

with ``rhotilde_mu = rho_mu - rho_mud`` (phi wrapped), ``rhotildedot_mu =
rho_mu_dot - rhodot_mud``, and three feedforwards: ``paper`` (M_rhorho = M_P,
C_rho = O), ``full`` (eqs. 39, 45 at the rigid inverse kinematics of the
estimated rho, with its rate) and ``flexible`` (``full`` plus tau_hat_e).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import sys
from pathlib import Path

import numpy as np

from drake_flexloop.control.load_sharing import load_sharing_into
from drake_flexloop.model.kernels import is_kernel, kernel, stable_identity
from drake_flexloop.model.kinematics_kernel import _arm1_pose_rigid_into, _arm2_pose_from_tips_into
from drake_flexloop.model.kinematics_kernel import IK_OK, rigid_ik_beta
from drake_flexloop.model.task_space import _TP_SIZE, mass_and_coriolis_into, task_space_parameters
from drake_flexloop.model.dynamics_kernel import _wrap

__all__ = ["EST", "REF", "OUT", "FEEDFORWARD_CODES", "tau_hat_54", "passivity_law", "passivity_law_parameters",
           "LAW_ARGUMENTS", "LawError", "load_law", "law_parameters", "law_state_size", "check_law"]

#: The estimator's signals in ``est`` (name: slice).
EST = {"rho": slice(0, 3), "rho_mu": slice(3, 6), "rho_dot": slice(6, 9), "rho_mu_dot": slice(9, 12)}
#: The reference's signals in ``ref``.
REF = {"rho_d": slice(0, 3), "rhodot_d": slice(3, 6), "rhoddot_d": slice(6, 9), "rho_mud": slice(9, 12),
       "rhodot_mud": slice(12, 15), "tau_hat_e": slice(15, 18)}
#: What a law writes into ``out``.
OUT = {"tau_hat": slice(0, 3), "tau": slice(3, 9)}
#: The law's arguments, in order (module docstring).
LAW_ARGUMENTS = ("t", "theta", "theta_dot", "strain", "strain_rate", "est", "ref", "params", "state", "out")
#: The feedforwards of eq. (54) as :func:`passivity_law` reads them from its parameters.
FEEDFORWARD_CODES = {"paper": 0.0, "full": 1.0, "flexible": 2.0}

# Slots of passivity_law_parameters: feedforward code, C1, arm geometry (12), M_P (3), Lambda (9), K_d (9),
# the task-space parameters
_P_FF, _P_C1, _P_G, _P_MP, _P_LAM, _P_KD, _P_TP = 0, 1, 2, 14, 17, 26, 35
_P_SIZE = _P_TP + _TP_SIZE


@kernel
def tau_hat_54(M, C, Lam, K_d, rho_mu, rho_mu_dot, rho_mud, rhodot_mud, rhodot_d, rhoddot_d, out):
    """tau_hat (3: N, N, N m) of eq. (54) into ``out``, without tau_hat_e: ``M (rhoddot_d - Lambda e_dot) +
    C (rhodot_d - Lambda e) - K_d (e_dot + Lambda e)`` with ``e = rho_mu - rho_mud`` (phi wrapped to (-pi, pi])
    and ``e_dot = rho_mu_dot - rhodot_mud``. ``M``, ``C``, ``Lam``, ``K_d`` (3, 3). Any scalar type."""
    e = np.empty(3)
    ed = np.empty(3)
    for i in range(3):
        e[i] = rho_mu[i] - rho_mud[i]
        ed[i] = rho_mu_dot[i] - rhodot_mud[i]
    e[2] = _wrap(e[2])
    a = np.empty(3)  # rhoddot_d - Lambda e_dot
    b = np.empty(3)  # rhodot_d - Lambda e
    s = np.empty(3)  # e_dot + Lambda e
    for i in range(3):
        le = 0.0
        led = 0.0
        for j in range(3):
            le = le + Lam[i, j] * e[j]
            led = led + Lam[i, j] * ed[j]
        a[i] = rhoddot_d[i] - led
        b[i] = rhodot_d[i] - le
        s[i] = ed[i] + le
    for i in range(3):
        ff = 0.0
        fb = 0.0
        for j in range(3):
            ff = ff + M[i, j] * a[j] + C[i, j] * b[j]
            fb = fb + K_d[i, j] * s[j]
        out[i] = ff - fb


@kernel
def passivity_law(t, theta, theta_dot, strain, strain_rate, est, ref, params, state, out):
    """Eq. (54) with the load sharing (28), as a law (module docstring): ``out = [tau_hat, tau]`` (9).

    ``params`` is :func:`passivity_law_parameters`. The full and flexible
    feedforwards evaluate M_rhorho (39) and C_rho (45) at the rigid inverse
    kinematics of the estimated payload pose and rate; at a pose no rigid arm
    reaches the law writes NaN (the divergence guard stops such a run). Any
    scalar type.
    """
    p = params
    M = np.zeros((3, 3))
    C = np.zeros((3, 3))
    code = p[_P_FF]
    if code < 0.5:
        for i in range(3):
            M[i, i] = p[_P_MP + i]
    else:
        tp = p[_P_TP:_P_TP + _TP_SIZE]
        beta = np.empty((2, 3))
        if rigid_ik_beta(tp, est[0:3], beta) != IK_OK:
            # the estimated pose is out of the rigid arms' reach (or singular): no M_rhorho there. NaN torques,
            # which the divergence guard stops, naming the time (the loop also evaluates its signals on the
            # sensors' state before their first sample, where nothing is reachable yet)
            for i in range(9):
                out[i] = np.nan
            return
        dM = np.empty((3, 3, 3))
        mass_and_coriolis_into(tp, beta, est[6:9], M, dM, C)
    Lam = p[_P_LAM:_P_LAM + 9].reshape((3, 3))
    K_d = p[_P_KD:_P_KD + 9].reshape((3, 3))
    tau_hat = np.empty(3)
    tau_hat_54(M, C, Lam, K_d, est[3:6], est[9:12], ref[9:12], ref[12:15], ref[3:6], ref[6:9], tau_hat)
    if code > 1.5:
        for i in range(3):
            tau_hat[i] = tau_hat[i] + ref[15 + i]
    g = p[_P_G:_P_G + 12]
    rho = np.empty(3)
    J1 = np.empty((3, 3))
    J2 = np.empty((3, 3))
    J2tip = np.empty((3, 4))
    _arm1_pose_rigid_into(g, theta[0], theta[1], theta[2], rho, J1)
    _arm2_pose_from_tips_into(g, theta[3], theta[4], theta[5], 0.0, 0.0, 0.0, 0.0, rho, J2, J2tip)
    tau = np.empty(6)
    load_sharing_into(p[_P_C1], J1, J2, tau_hat, tau)
    for i in range(3):
        out[i] = tau_hat[i]
    for i in range(6):
        out[3 + i] = tau[i]


def passivity_law_parameters(geometry, *, feedforward: str, C1: float, M_P, Lambda, K_d, rig0=None) -> np.ndarray:
    """The parameters (flat float array) of :func:`passivity_law`.

    ``geometry``: :func:`~drake_flexloop.model.kinematics_kernel.arm_geometry` of the rig whose rigid
    Jacobians split the torques (28); ``feedforward`` one of :data:`FEEDFORWARD_CODES`; ``C1`` the load share;
    ``M_P`` (3,) diag{m_P, m_P, J_P} (kg, kg, kg m^2); ``Lambda``, ``K_d`` (3, 3); ``rig0`` the rigid rig
    of the full and flexible feedforwards' task-space model (eqs. 39, 45).
    """
    if feedforward not in FEEDFORWARD_CODES:
        raise ValueError(f"feedforward = {feedforward!r} is not a valid choice; valid: "
                         f"{', '.join(map(repr, FEEDFORWARD_CODES))}")
    tp = np.zeros(_TP_SIZE) if rig0 is None else task_space_parameters(rig0)
    if feedforward != "paper" and rig0 is None:
        raise ValueError(f"feedforward = {feedforward!r} needs rig0, the rigid rig of eqs. (39), (45)")
    p = np.concatenate([[FEEDFORWARD_CODES[feedforward], float(C1)], np.asarray(geometry, dtype=float).ravel(),
                        np.asarray(M_P, dtype=float).ravel(), np.asarray(Lambda, dtype=float).ravel(),
                        np.asarray(K_d, dtype=float).ravel(), tp])
    if p.size != _P_SIZE:
        raise ValueError(f"passivity law parameters of size {p.size}; valid: {_P_SIZE} (geometry (12), M_P (3), "
                         "Lambda and K_d (3, 3))")
    return np.ascontiguousarray(p)


class LawError(ValueError):
    """A law named by a scenario that cannot run: not found, not compilable, a wrong signature or parameters,
    torques of the wrong size."""


def load_law(spec: str, base_dir=None):
    """The law ``spec`` = ``"module:function"`` names: (the kernel, its module).

    ``module`` is first looked for as a file ``module.py`` in ``base_dir`` (a scenario file's folder), then
    imported as a module; it may also be a path to a ``.py`` file. A plain Python function is compiled with
    :func:`~drake_flexloop.model.kernels.kernel` (cached on disk beside its file). Raises :class:`LawError`.
    """
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise LawError(f"controller.law = {spec!r} is not of the form 'module:function'")
    mod_name, fn_name = spec.split(":")
    module = None
    candidates = []
    if mod_name.endswith(".py"):
        candidates.append(Path(mod_name) if base_dir is None else Path(base_dir) / mod_name)
    elif base_dir is not None:
        candidates.append(Path(base_dir) / f"{mod_name.replace('.', '/')}.py")
    for path in candidates:
        if path.is_file():
            module = _module_from_file(path.resolve())
            break
    if module is None:
        if mod_name.endswith(".py"):
            raise LawError(f"controller.law = {spec!r}: no file {candidates[0]}")
        try:
            module = importlib.import_module(mod_name)
        except ImportError as exc:
            raise LawError(f"controller.law = {spec!r}: module {mod_name!r} not found ({exc})") from None
    fn = getattr(module, fn_name, None)
    if fn is None:
        raise LawError(f"controller.law = {spec!r}: module {mod_name!r} has no function {fn_name!r}")
    if not is_kernel(fn):
        if not inspect.isfunction(fn):
            raise LawError(f"controller.law = {spec!r} is a {type(fn).__name__}, not a function")
        fn = kernel(fn)
        setattr(module, fn_name, fn)  # compiled once per process
    stable_identity(fn)  # a law decorated with numba.njit itself: the loop's cache finds it in the next process
    sig_of = inspect.signature(fn.py_func if hasattr(fn, "py_func") else fn)
    if len(sig_of.parameters) != len(LAW_ARGUMENTS):
        raise LawError(f"controller.law = {spec!r} takes {len(sig_of.parameters)} arguments; valid: "
                       f"{len(LAW_ARGUMENTS)}, ({', '.join(LAW_ARGUMENTS)})")
    return fn, module


def _module_from_file(path: Path):
    """Import the file ``path`` once per process, under a name of its own (so that numba's cache finds it)."""
    name = f"drake_flexloop_law_{path.stem}_{hashlib.sha1(str(path).encode()).hexdigest()[:8]}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise LawError(f"{path}: failed to import: {type(exc).__name__}: {exc}") from None
    return module


def law_parameters(module, fn_name: str, rig, params) -> np.ndarray:
    """The flat parameter array of a law from a scenario's ``controller.params`` (a mapping, or None).

    When the law's module defines ``<function>_parameters(rig, **params)``, that makes the array (it may use
    the rig, for example its inverse kinematics' parameters); else every value is a number or a list of
    numbers, flattened in the mapping's order. Raises :class:`LawError`.
    """
    params = dict(params or {})
    maker = getattr(module, f"{fn_name}_parameters", None)
    if maker is not None:
        try:
            p = maker(rig, **params)
        except TypeError as exc:
            raise LawError(f"controller.params = {params!r}: {fn_name}_parameters refused them: {exc}") from None
    else:
        parts = []
        for key, value in params.items():
            a = np.asarray(value, dtype=float)
            if a.ndim > 1:
                raise LawError(f"controller.params.{key} = {value!r}; valid: a number or a list of numbers")
            parts.append(a.ravel())
        p = np.concatenate(parts) if parts else np.zeros(0)
    p = np.ascontiguousarray(p, dtype=float).ravel()
    if not np.all(np.isfinite(p)):
        raise LawError(f"controller.params = {params!r} gives parameters that are not finite")
    return p


def law_state_size(module, fn_name: str) -> int:
    """Entries of a law's own state: the module's ``<function>_STATE_SIZE`` (an int, 0 to 10,000), else 0.
    Raises :class:`LawError` for another value."""
    n = getattr(module, f"{fn_name}_STATE_SIZE", 0)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 0 <= n <= 10_000:
        raise LawError(f"{fn_name}_STATE_SIZE = {n!r} is out of range; valid: an integer from 0 to 10000")
    return int(n)


def check_law(law, params, name: str, state_size: int = 0) -> None:
    """Compile ``law`` for the loop's argument types and call it once on a zero state: :class:`LawError` with
    one line when it does not compile, fails, or writes no finite torque into ``out[3:9]``."""
    z = np.zeros(6)
    out = np.full(9, np.nan)
    out[0:3] = 0.0
    try:
        law(0.0, z, z, z, z, np.zeros(12), np.zeros(18), np.ascontiguousarray(params, dtype=float),
            np.zeros(state_size), out)
    except Exception as exc:  # numba's typing errors are many lines: keep the first
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise LawError(f"controller.law = {name!r} cannot run with the loop's arguments "
                       f"({', '.join(LAW_ARGUMENTS)}): {type(exc).__name__}: {first}") from None
    if not np.all(np.isfinite(out[3:9])):
        raise LawError(f"controller.law = {name!r} wrote no finite torque into out[3:9] (six joint torques, N m) "
                       "at the zero state")
