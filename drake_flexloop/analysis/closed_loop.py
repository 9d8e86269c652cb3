"""Closed-loop stability of the linearised rig under the paper's controller (Section 5, eq. 54).

The closed loop of the experiments (plant, sensors, mu-tip estimator,
controller) held at a rest pose, the trajectory constant (``rho_d = rho``,
``rhodot_d = rhoddot_d = 0``), linearised with Drake:

* **continuous** (``sensors: ideal``): :func:`build_closed_loop_diagram` wires
  plant -> :class:`IdealSensors` -> :class:`MuTipEstimator` ->
  :class:`PassivityController` -> plant, and ``Linearize`` of the whole
  diagram (no input, no output) gives ``A_cl``. The sensors, estimator and
  controller are stateless, so the closed-loop state is the plant's.
* **discrete** (the 1 ms sampled sensors of Section 6): a sampled sensor adds
  discrete state, which ``Linearize`` cannot mix with continuous state. So
  the plant alone is linearised (``tau`` in, the ideal sensor signals out),
  and the estimator-controller map ``K`` (measurements -> tau) is linearised
  as a stateless diagram; the plant is discretised with a zero-order hold
  (the torque is held over a period, as the scenario's ``ZeroOrderHold``
  does) and the loop closed in discrete time with what the digital loop of
  :mod:`drake_flexloop.experiments.simulation` does: rates by differencing the last two
  samples, and one period of delay (the hold samples the controller output
  computed from the previous sensor sample)::

      x_{k+1} = Ad x_k + Bd u_k,   u_k = K_pos p_{k-1} + K_rate (p_{k-1} - p_{k-2}) / T,
      p_k = C_pos x_k            (p = [theta, strain], the sampled signals)

  (quantisation and noise are not linear and are left out.) The sensors' rows
  are not written here: ``p_k`` moves into the sensors' state and the rates
  are read from it by :class:`~drake_flexloop.systems.sensor_model.SensorModel`'s
  own kernels, whose linear maps :func:`~drake_flexloop.systems.sensor_model.sampled_sensor_maps`
  gives (their derivatives).

The same split also gives the continuous loop as ``A_p + B_p K C_y``, a
check of the whole-diagram linearisation. Modal damping ``zeta_s`` is added
to the plant's flexible modes in the linearised plant
(:func:`drake_flexloop.analysis.lti.add_modal_damping`, in the plant's own
coordinates), as in the passivity analysis.

The rig's signal-conditioning physics (docs/model.md sections 15-18), each
part of the linear model when its parameter is on (with all of them off the
results are those above, bit for bit):

* the torque loop's lag (``actuators.torque_loop_bandwidth``) and the viscous
  joint friction are in front of the plant's ``tau`` in the diagram
  :func:`linearize_plant` linearises, so ``A_p`` has the 6 lag states and the
  friction. The Coulomb friction is not linear: it is left out of the linear
  model (its smoothed ``tanh`` would linearise to the viscous-like slope
  ``F_c / v_s``, valid only for joint rates far below ``v_s``);
  :attr:`LinearisedPlant.coulomb_omitted` says when it was dropped.
* the strain-gauge low-pass (``sensors.gauge_filter_cutoff``): continuous,
  the measurement chain (gauge filter, ideal sensors, estimator,
  controller) linearised by Drake is the state-space ``(A_f, B_f, C_f,
  D_f)`` from the plant signals to ``tau`` (:func:`feedback_chain`), and
  ``A_cl = [[A_p + B_p D_f C_y, B_p C_f], [B_f C_y, A_f]]`` gains the filter's
  poles. Sampled, the ADC samples the filter's output: the plant and the
  filter (``dx_g/dt = A_g x_g + B_g q_e``, strain ``C_g x_g``, Drake's
  Linearize of :class:`~drake_flexloop.systems.gauge_filter.GaugeFilter`) are
  discretised together by the zero-order hold, the samples are
  ``p = [theta, C_g x_g]`` and the gain acts on the measured signals,
  ``tau = K_m [theta, theta_dot, strain, strain_rate]`` (:func:`measurement_gain`).
* the encoder rate filter (``sensors.encoder_rate_filter_cutoff``, sampled
  only) adds six states ``r_{k-1}``: ``r_k = a r_{k-1} + (1 - a) (theta_k -
  theta_{k-1}) / T``, ``a = exp(-2 pi f_r T)``, and ``theta_dot`` in ``u_k``
  is ``r_{k-1}``. As in SensorModel the stored ``theta_{k-2}`` is then read
  by nothing: six eigenvalues at ``z = 0``. The strain-rate filter
  (``sensors.strain_rate_filter_cutoff``, gauge estimator) adds six more on
  the strain channels, the same way.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from pydrake.systems.framework import DiagramBuilder, InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, Linearize, Multiplexer

from drake_flexloop.analysis.analysis_diagram import check_pose, check_zeta_s, quiet_autodiff_pow
from drake_flexloop.analysis.lti import StateSpace, add_modal_damping, modal_decomposition
from drake_flexloop.model.params import ControllerParams, check_C1, check_mu
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.assembly import ESTIMATORS, add_feedback, add_plant, tau_input
from drake_flexloop.systems.gauge_filter import gauge_filter_from_params
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.passivity_controller import passivity_controller_from_params
from drake_flexloop.systems.sensor_model import (N_GAUGES, gauge_strain_matrix, rate_filter_coefficient,
                                                sampled_sensor_maps)

__all__ = [
    "ClosedLoopResult",
    "LinearisedPlant",
    "build_closed_loop_diagram",
    "linearize_plant",
    "controller_gain",
    "feedback_chain",
    "measurement_gain",
    "gauge_filter_ss",
    "closed_loop",
    "sampled_loop_matrix",
    "largest_stable_mu",
    "STABILITY_RTOL",
    "ESTIMATORS",
]

_PLANT_SIGNALS = ("theta", "theta_dot", "q_e", "q_e_dot")


def _meas(rig: Rig):
    """(name, size) of the plant signals y, and the rows of the sampled ones (theta, q_e) and of their rates."""
    n_e = rig.n_e
    sizes = (("theta", 6), ("theta_dot", 6), ("q_e", n_e), ("q_e_dot", n_e))
    pos = np.r_[0:6, 12:12 + n_e]
    rate = np.r_[6:12, 12 + n_e:12 + 2 * n_e]
    return sizes, pos, rate
#: Safety factor on the first-order rounding bound of each eigenvalue (see _eig_with_bounds).
STABILITY_RTOL = 100.0


def _eig_with_bounds(A, discrete: bool = False):
    """Eigenvalues of A, grouped in clusters, with each cluster's distance inside the stability boundary
    (``-Re`` or ``1 - |z|``, its worst eigenvalue) and a rounding bound for it.

    ``A`` is balanced (an exact diagonal similarity) and block-diagonalised by
    clusters (:func:`drake_flexloop.analysis.lti.modal_decomposition`, which keeps
    defective clusters such as the critically damped Baumgarte poles
    together). A cluster's mean eigenvalue is within about ``n eps ||A||
    ||P_k||`` of the exact one (``P_k`` its spectral projector, ``||F_k||``
    for the orthonormal block basis), and its eigenvalues are within the
    cluster's spread of the mean; the bound is STABILITY_RTOL times the
    first plus the second. The rig's kHz flexible modes have closed-loop real
    parts of ~1e-4 1/s (damping ratios ~1e-8): a bound relative to ||A||
    alone (~1e9 in [q, qdot] coordinates) would not tell them from zero.
    """
    Ab, _ = scipy.linalg.matrix_balance(A, permute=False)
    n = A.shape[0]
    real = modal_decomposition(StateSpace(Ab, np.zeros((n, 1)), np.zeros((1, n)), np.zeros((1, 1))))
    nA = np.linalg.norm(Ab, "fro")
    lam_all, margins, bounds = [], [], []
    for blk in real.blocks:
        lam = blk.poles
        lam_all.append(lam)
        dist = (1.0 - np.abs(lam)) if discrete else -lam.real
        proj = np.linalg.norm(blk.F, 2)
        folded = np.where(lam.imag < 0, np.conj(lam), lam)  # a pair counts once
        spread = float(np.max(np.abs(folded - np.mean(folded)))) if len(lam) > 1 else 0.0
        margins.append(float(np.min(dist)))
        bounds.append(STABILITY_RTOL * n * np.finfo(float).eps * nA * proj + spread)
    return np.concatenate(lam_all), np.array(margins), np.array(bounds)


def _verdict(margin, bound) -> str:
    """'stable' if every margin (distance inside the stability boundary) exceeds its bound,
    'unstable' if some is beyond -bound, else 'marginal'."""
    if np.all(margin > bound):
        return "stable"
    if np.any(margin < -bound):
        return "unstable"
    return "marginal"


def _add_feedback(b: DiagramBuilder, rig: Rig, *, mu: float, C1: float, rho, controller: ControllerParams,
                  estimator: str):
    """Ideal sensors, estimator and the paper's controller with constant references at ``rho``.

    Returns the :class:`~drake_flexloop.systems.assembly.Feedback`; its
    ``plant_inputs`` map each plant signal name to the input ports that take it.
    """
    ctl = b.AddNamedSystem("controller", passivity_controller_from_params(rig, controller, mu=mu, C1=C1))
    references = {}
    for name, value in (("rho_d", rho), ("rhodot_d", np.zeros(3)), ("rhoddot_d", np.zeros(3))):
        src = b.AddNamedSystem(f"{name}_const", ConstantVectorSource(np.asarray(value, dtype=float)))
        references[name] = src.get_output_port()
    return add_feedback(b, rig, ctl, mu=mu, C1=C1, sensors="ideal", estimator=estimator, references=references)


def build_closed_loop_diagram(rig: Rig, plant: str = "truth", *, mu: float, C1: float, rho=None,
                              controller: ControllerParams | None = None, estimator: str = "gauges"):
    """The continuous closed loop (ideal sensors) at rest at ``rho``: (diagram, context, plant system).

    Gains: the model file's ``controller`` block by eq. (56) (``Omega_c``,
    the feasible ``zeta``; docs/model.md section 6) with the "paper" feedforward
    (``M_rhorho = M_P``, ``C_rho = O``). ``estimator``: see ``ESTIMATORS``.
    """
    mu, C1 = check_mu(mu), check_C1(C1)
    rho = check_pose(rig, rho)
    controller = rig.params.controller if controller is None else controller
    b = DiagramBuilder()
    p = add_plant(b, rig, plant)
    _add_feedback(b, rig, mu=mu, C1=C1, rho=rho, controller=controller, estimator=estimator).connect_plant(b, p)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    p.set_initial_pose(ctx, rho)
    return d, ctx, p


@dataclass
class LinearisedPlant:
    """The plant linearised at rest: tau (6) -> y = [theta, theta_dot, q_e, q_e_dot]."""

    rig: Rig
    plant: str
    rho: np.ndarray
    ss: StateSpace  # A (n, n), B (n, 6), C_y (24, n), D = 0
    theta_bar: np.ndarray  # joint angles at rest
    linearize_time_s: float
    coulomb_omitted: bool = False  # the rig's Coulomb friction was left out (module docstring); rig is then the copy without it

    def damped_A(self, zeta_s: float) -> np.ndarray:
        """A with modal damping 2 zeta_s omega etadot on each flexible mode (plant coordinates)."""
        zeta_s = check_zeta_s(zeta_s)
        if zeta_s == 0.0:
            return self.ss.A
        return add_modal_damping(modal_decomposition(self.ss), zeta_s, full=self.ss)


def linearize_plant(rig: Rig, plant: str = "truth", *, rho=None) -> LinearisedPlant:
    """Drake's Linearize of the plant at rest: input tau, output y = [theta, theta_dot, q_e, q_e_dot].

    The rig's structural damping (``flexibility.damping``, docs/model.md
    section 11), the torque lag and the viscous friction the rig's
    ``actuators`` switch on are part of it (the command is the actuators' input); the Coulomb friction
    is not linear and is left out: the plant linearised, and the result's
    ``rig``, is then a copy of ``rig`` with ``coulomb_friction`` zero
    (``coulomb_omitted``).
    """
    rho = check_pose(rig, rho)
    coulomb_omitted = bool(any(rig.params.actuators.coulomb_friction))
    if coulomb_omitted:
        act = dataclasses.replace(rig.params.actuators, coulomb_friction=(0.0,) * 6)
        rig = dataclasses.replace(rig, params=dataclasses.replace(rig.params, actuators=act))
    sizes, _, _ = _meas(rig)
    b = DiagramBuilder()
    p = add_plant(b, rig, plant, damping=rig.params.flexibility.structural_damping())
    mux = b.AddSystem(Multiplexer([k for _, k in sizes]))
    for i, (name, _) in enumerate(sizes):
        b.Connect(p.GetOutputPort(name), mux.get_input_port(i))
    b.ExportInput(tau_input(p), "tau")
    b.ExportOutput(mux.get_output_port(0), "y")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    p.set_initial_pose(ctx, rho)
    d.GetInputPort("tau").FixValue(ctx, np.zeros(6))
    t0 = time.perf_counter()
    with quiet_autodiff_pow():
        lin = Linearize(d, ctx, input_port_index=d.GetInputPort("tau").get_index(),
                        output_port_index=d.GetOutputPort("y").get_index(), equilibrium_check_tolerance=1e-8)
    t = time.perf_counter() - t0
    y0 = d.GetOutputPort("y").Eval(ctx)
    return LinearisedPlant(rig, plant, rho, StateSpace(lin.A(), lin.B(), lin.C(), lin.D()), np.asarray(y0[:6]), t,
                           coulomb_omitted)


def controller_gain(rig: Rig, theta_bar, *, mu: float, C1: float, rho, controller: ControllerParams | None = None,
                    estimator: str = "gauges"):
    """K (6, 12 + 2 N_e): tau = K [theta, theta_dot, q_e, q_e_dot] (deviations from rest).

    Drake's Linearize of the stateless sensors + estimator + controller at
    the rest signals (the gauges read ``S q_e``, linear, so differencing the
    samples of q_e or of the strains is the same).
    """
    d, ctx = _feedback_diagram(rig, theta_bar, mu=mu, C1=C1, rho=rho, controller=controller, estimator=estimator)
    if d.num_continuous_states() > 0:
        raise ValueError(
            f"sensors.gauge_filter_cutoff = {rig.params.sensors.gauge_filter_cutoff!r} Hz: the gauge filter has "
            "states, so the measurement chain is no static gain K; valid here: null. Use feedback_chain (its "
            "state space) or measurement_gain (K on the measured signals); closed_loop does (docs/model.md section 17)"
        )
    lin = Linearize(d, ctx, input_port_index=d.GetInputPort("y").get_index(),
                    output_port_index=d.GetOutputPort("tau").get_index())
    return np.asarray(lin.D())


def _feedback_diagram(rig: Rig, theta_bar, *, mu, C1, rho, controller, estimator):
    """The measurement chain (gauge filter if on, ideal sensors, estimator, controller): input y, output tau."""
    controller = rig.params.controller if controller is None else controller
    sizes, _, _ = _meas(rig)
    b = DiagramBuilder()
    fb = _add_feedback(b, rig, mu=mu, C1=C1, rho=rho, controller=controller, estimator=estimator)
    demux = b.AddSystem(Demultiplexer([k for _, k in sizes]))
    for i, (name, _) in enumerate(sizes):
        for port in fb.plant_inputs[name]:
            b.Connect(demux.get_output_port(i), port)
    b.ExportInput(demux.get_input_port(0), "y")
    b.ExportOutput(fb.tau, "tau")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    y0 = np.zeros(sum(k for _, k in sizes))
    y0[:6] = theta_bar
    d.GetInputPort("y").FixValue(ctx, y0)
    return d, ctx


def feedback_chain(rig: Rig, theta_bar, *, mu: float, C1: float, rho, controller: ControllerParams | None = None,
                   estimator: str = "gauges") -> StateSpace:
    """The measurement chain from y = [theta, theta_dot, q_e, q_e_dot] to tau as a state space (Drake's Linearize).

    Its states are the gauge filter's (``sensors.gauge_filter_cutoff``, with
    the gauge estimator; none otherwise, and then ``D`` is
    :func:`controller_gain`'s K). The filter starts, and rests, at zero strain
    (the rest pose has ``q_e = 0``).
    """
    d, ctx = _feedback_diagram(rig, theta_bar, mu=mu, C1=C1, rho=rho, controller=controller, estimator=estimator)
    lin = Linearize(d, ctx, input_port_index=d.GetInputPort("y").get_index(),
                    output_port_index=d.GetOutputPort("tau").get_index())
    return StateSpace(lin.A(), lin.B(), lin.C(), lin.D())


#: The measured signals the gauge estimator and the controller read, in the order of measurement_gain's columns.
_MEASURED = (("theta", 6), ("theta_dot", 6), ("strain", N_GAUGES), ("strain_rate", N_GAUGES))


def measurement_gain(rig: Rig, theta_bar, *, mu: float, C1: float, rho,
                     controller: ControllerParams | None = None) -> np.ndarray:
    """K_m (6, 24): tau = K_m [theta, theta_dot, strain, strain_rate] (deviations; gauge estimator).

    Drake's Linearize of the stateless :class:`MuTipEstimator` and controller
    fed by the measured signals themselves (what the sampled sensors hand
    over), wired as :func:`~drake_flexloop.systems.assembly.add_feedback`
    does: each controller input from the estimator, else the measured
    signals, else the constant references. Without a gauge filter
    ``K_m blockdiag(I, I, S, S)`` is :func:`controller_gain`'s K.
    """
    controller = rig.params.controller if controller is None else controller
    mu, C1 = check_mu(mu), check_C1(C1)
    b = DiagramBuilder()
    ctl = b.AddNamedSystem("controller", passivity_controller_from_params(rig, controller, mu=mu, C1=C1))
    est = b.AddNamedSystem("estimator", MuTipEstimator(rig, mu=mu, C1=C1, sensors=rig.params.sensors))
    demux = b.AddSystem(Demultiplexer([k for _, k in _MEASURED]))
    measured = {name: demux.get_output_port(i) for i, (name, _) in enumerate(_MEASURED)}
    for name, port in measured.items():
        b.Connect(port, est.GetInputPort(name))
    references = {}
    for name, value in (("rho_d", rho), ("rhodot_d", np.zeros(3)), ("rhoddot_d", np.zeros(3))):
        src = b.AddNamedSystem(f"{name}_const", ConstantVectorSource(np.asarray(value, dtype=float)))
        references[name] = src.get_output_port()
    for i in range(ctl.num_input_ports()):
        port = ctl.get_input_port(i)
        name = port.get_name()
        if est.HasOutputPort(name):
            b.Connect(est.GetOutputPort(name), port)
        elif name in measured:
            b.Connect(measured[name], port)
        else:
            b.Connect(references[name], port)
    b.ExportInput(demux.get_input_port(0), "m")
    b.ExportOutput(ctl.GetOutputPort("tau"), "tau")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    m0 = np.zeros(sum(k for _, k in _MEASURED))
    m0[:6] = theta_bar
    d.GetInputPort("m").FixValue(ctx, m0)
    lin = Linearize(d, ctx, input_port_index=d.GetInputPort("m").get_index(),
                    output_port_index=d.GetOutputPort("tau").get_index())
    return np.asarray(lin.D())


def gauge_filter_ss(rig: Rig) -> StateSpace | None:
    """The rig's gauge filter linearised by Drake (exact, it is linear): q_e -> strain; None when it is off.

    ``A_g`` has the filter's poles (docs/model.md section 17) six times;
    ``C_g x_g`` is the amplifier output the ADC samples.
    """
    gf = gauge_filter_from_params(rig)
    if gf is None:
        return None
    ctx = gf.CreateDefaultContext()
    gf.GetInputPort("q_e").FixValue(ctx, np.zeros(rig.n_e))
    lin = Linearize(gf, ctx, input_port_index=gf.GetInputPort("q_e").get_index(),
                    output_port_index=gf.GetOutputPort("strain").get_index())
    return StateSpace(lin.A(), lin.B(), lin.C(), lin.D())


def _zoh(A, B, T):
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * T)
    return E[:n, :n], E[:n, n:]


@dataclass
class ClosedLoopResult:
    """Eigenvalues of one linearised closed loop and the verdict."""

    plant: str
    mu: float
    C1: float
    zeta_s: float
    sampled: bool
    sample_period: float | None
    eigenvalues: np.ndarray  # continuous: s; sampled: z
    max_real: float  # continuous: max Re s; sampled: max log|z| / T (the equivalent)
    max_modulus: float | None  # sampled: max |z|
    stable: bool  # every eigenvalue inside the stability boundary by more than its rounding bound
    tolerance: float  # rounding bound of the eigenvalue cluster closest to the boundary
    n_states: int
    cross_check: dict | None = None  # whole-diagram Linearize vs A_p + B_p K C_y
    estimator: str = "gauges"
    verdict: str = ""  # "stable", "marginal" (an eigenvalue within rounding of the boundary), "unstable"

    def as_dict(self, n_eig: int = 12) -> dict:
        """The result as a JSON-ready dict, with the n_eig rightmost eigenvalues (by real part, or |z| when sampled)."""
        lam = self.eigenvalues
        with np.errstate(divide="ignore"):  # |z| = 0 (the delay states) -> -inf, sorted last
            key = (np.log(np.abs(lam)) / self.sample_period) if self.sampled else lam.real
        order = np.argsort(-key)
        return {
            "plant": self.plant, "mu": self.mu, "C1": self.C1, "zeta_s": self.zeta_s,
            "sampled": self.sampled, "sample_period_s": self.sample_period, "estimator": self.estimator,
            "stable": self.stable, "verdict": self.verdict, "max_real_eig": self.max_real,
            "max_modulus": self.max_modulus, "rounding_bound_nearest_boundary": self.tolerance, "n_states": self.n_states,
            "rightmost_eigenvalues": [[float(lam[i].real), float(lam[i].imag)] for i in order[:n_eig]],
            "cross_check": self.cross_check,
        }


def sampled_loop_matrix(lp: LinearisedPlant, *, mu: float, C1: float, zeta_s: float = 0.0,
                        controller: ControllerParams | None = None, estimator: str = "gauges"):
    """(Phi, T): the sampled closed loop's transition matrix (module docstring) and the sample period.

    State ``[x_k, p_{k-1}, p_{k-2}, r_{k-1}]``: ``x`` the continuous states
    before the sampler at ``t_k = k T`` (the plant's, then the gauge filter's
    if on), ``p`` the samples (``[theta, q_e]``; ``[theta, strain]`` with the
    gauge filter or the strain-rate filter), ``r`` the filtered encoder rates
    (only with ``sensors.encoder_rate_filter_cutoff``), then the filtered
    strain rates (only with ``sensors.strain_rate_filter_cutoff``, gauge
    estimator). These are the plant's and the filter's states and
    :class:`SensorModel`'s discrete state before its update at ``t_k``; the
    sensors' rows and the readings the law sees are those of SensorModel's
    own kernels (:func:`~drake_flexloop.systems.sensor_model.sampled_sensor_maps`).
    """
    mu, C1 = check_mu(mu), check_C1(C1)
    zeta_s = check_zeta_s(zeta_s)
    rig = lp.rig
    sensors = rig.params.sensors
    gauge_filter = estimator == "gauges" and sensors.gauge_filter_cutoff is not None
    strain_filter = estimator == "gauges" and getattr(sensors, "strain_rate_filter_cutoff", None) is not None
    A = lp.damped_A(zeta_s)
    B, Cy = lp.ss.B, lp.ss.C
    n = A.shape[0]
    T = float(sensors.sample_period)
    _, pos, rate = _meas(rig)
    qe = np.r_[12:12 + rig.n_e]
    if gauge_filter:
        # plant (+ torque lag) and gauge filter before the sampler, discretised together; p = [theta, strain]
        g = gauge_filter_ss(rig)
        ng = g.A.shape[0]
        Ac = np.block([[A, np.zeros((n, ng))], [g.B @ Cy[qe], g.A]])
        Bc = np.vstack([B, np.zeros((ng, B.shape[1]))])
        Ad, Bd = _zoh(Ac, Bc, T)
        Cp = np.block([[Cy[0:6], np.zeros((6, ng))], [np.zeros((N_GAUGES, n)), g.C]])
    elif strain_filter:
        # p = [theta, strain = S q_e]: the filtered strain rates are states on the strain channels
        Ad, Bd = _zoh(A, B, T)
        Cp = np.vstack([Cy[0:6], gauge_strain_matrix(rig, sensors) @ Cy[qe]])
    if gauge_filter or strain_filter:
        Km = measurement_gain(rig, lp.theta_bar, mu=mu, C1=C1, rho=lp.rho, controller=controller)
        Kp, Kr = Km[:, np.r_[0:6, 12:18]], Km[:, np.r_[6:12, 18:24]]
    else:
        K = controller_gain(rig, lp.theta_bar, mu=mu, C1=C1, rho=lp.rho, controller=controller, estimator=estimator)
        Ad, Bd = _zoh(A, B, T)
        Cp = Cy[pos]
        Kp, Kr = K[:, pos], K[:, rate]
    n = Ad.shape[0]
    q = Cp.shape[0]
    # The sensors' sample (SensorModel's kernels, their linear part): s_k = A_s s_{k-1} + B_s p_k with
    # p_k = C_p x_k, the readings [p_{k-1}; rates_{k-1}] = C_s s_{k-1} (the rate filters on the encoder
    # channels and, with strain_rate_filter_cutoff, on the strain channels); u_k = [K_p K_r] C_s s_{k-1}.
    a_enc = rate_filter_coefficient(sensors.encoder_rate_filter_cutoff, T)
    a_str = rate_filter_coefficient(sensors.strain_rate_filter_cutoff, T) if strain_filter else None
    As, Bs, Cs = sampled_sensor_maps(q, T, a_enc, a_str)
    ns = As.shape[0]
    Phi = np.zeros((n + ns, n + ns))
    Phi[:n, :n] = Ad
    Phi[:n, n:] = Bd @ (np.hstack([Kp, Kr]) @ Cs)
    Phi[n:, :n] = Bs @ Cp
    Phi[n:, n:] = As
    return Phi, T


def closed_loop(lp: LinearisedPlant, *, mu: float, C1: float, zeta_s: float = 0.0, sampled: bool = False,
                controller: ControllerParams | None = None, whole_diagram: bool = False,
                estimator: str = "gauges") -> ClosedLoopResult:
    """Closed-loop eigenvalues at the rest pose of ``lp`` (module docstring).

    Parameters
    ----------
    lp : LinearisedPlant
        From :func:`linearize_plant` (independent of mu and C1).
    mu, C1 : float
        Of the estimator and controller.
    zeta_s : float
        Modal damping added to the plant's flexible modes.
    sampled : bool
        False: ideal sensors, continuous time. True: the sensors' sample
        period, discrete time.
    whole_diagram : bool
        Continuous only: also linearise the whole closed-loop diagram with
        Drake and report its agreement with ``A_p + B_p K C_y`` (for
        zeta_s = 0 exactly; with zeta_s the same damping is added to both).
    """
    mu, C1 = check_mu(mu), check_C1(C1)
    zeta_s = check_zeta_s(zeta_s)
    rig = lp.rig
    gauge_filter = estimator == "gauges" and rig.params.sensors.gauge_filter_cutoff is not None
    A = lp.damped_A(zeta_s)
    B, Cy = lp.ss.B, lp.ss.C
    n = A.shape[0]
    cross = None
    if not sampled:
        if not gauge_filter:
            K = controller_gain(rig, lp.theta_bar, mu=mu, C1=C1, rho=lp.rho, controller=controller,
                                estimator=estimator)
            Acl = A + B @ K @ Cy
        else:
            f = feedback_chain(rig, lp.theta_bar, mu=mu, C1=C1, rho=lp.rho, controller=controller,
                               estimator=estimator)
            Acl = np.block([[A + B @ f.D @ Cy, B @ f.C], [f.B @ Cy, f.A]])
        if whole_diagram:
            d, ctx, _ = build_closed_loop_diagram(rig, lp.plant, mu=mu, C1=C1, rho=lp.rho, controller=controller,
                                                  estimator=estimator)
            t0 = time.perf_counter()
            with quiet_autodiff_pow():
                lin = Linearize(d, ctx, input_port_index=InputPortSelection.kNoInput,
                                output_port_index=OutputPortSelection.kNoOutput, equilibrium_check_tolerance=1e-8)
            t_lin = time.perf_counter() - t0
            if not gauge_filter:
                Ad = lin.A() + (A - lp.ss.A)
            else:  # the diagram's states: the plant's (and the actuators') first, then the filter's
                Ad = lin.A().copy()
                Ad[:n, :n] += A - lp.ss.A
            err = float(np.max(np.abs(Ad - Acl)) / np.max(np.abs(Acl)))
            lam_d = np.linalg.eigvals(Ad)
            cross = {"max_rel_diff": err, "linearize_time_s": t_lin,
                     "max_real_eig_whole_diagram": float(np.max(lam_d.real))}
        lam, margin, bound = _eig_with_bounds(Acl)
        verdict = _verdict(margin, bound)
        i = int(np.argmin(margin))
        return ClosedLoopResult(lp.plant, mu, C1, zeta_s, False, None, lam, float(np.max(lam.real)), None,
                                verdict == "stable", float(bound[i]), Acl.shape[0], cross, estimator, verdict)
    Phi, T = sampled_loop_matrix(lp, mu=mu, C1=C1, zeta_s=zeta_s, controller=controller, estimator=estimator)
    z, margin, bound = _eig_with_bounds(Phi, discrete=True)
    verdict = _verdict(margin, bound)
    i = int(np.argmin(margin))
    mod = float(np.max(np.abs(z)))
    mr = float(np.log(mod) / T) if mod > 0 else -np.inf
    return ClosedLoopResult(lp.plant, mu, C1, zeta_s, True, T, z, mr, mod, verdict == "stable", float(bound[i]),
                            Phi.shape[0], None, estimator, verdict)


def largest_stable_mu(lp: LinearisedPlant, *, C1: float, zeta_s: float = 0.0, sampled: bool = False,
                      controller: ControllerParams | None = None, grid: int = 21, tol: float = 1e-3,
                      estimator: str = "gauges") -> dict:
    """The largest mu in [0, 1] below which the closed loop is stable, on a grid then by bisection.

    Returns ``{"mu_max": float or None (unstable at mu = 0), "stable_at": [mu...], "max_real": [...],
    "grid": [...], "monotone": bool}`` (``monotone``: the grid shows one stable interval [0, mu_max]).
    """
    mus = np.linspace(0.0, 1.0, grid)
    kw = dict(C1=C1, zeta_s=zeta_s, sampled=sampled, controller=controller, estimator=estimator)
    res = [closed_loop(lp, mu=m, **kw) for m in mus]
    stable = [r.stable for r in res]
    if not stable[0]:
        mu_max = None
    elif all(stable):
        mu_max = 1.0
    else:
        k = stable.index(False)
        lo, hi = mus[k - 1], mus[k]
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            if closed_loop(lp, mu=mid, **kw).stable:
                lo = mid
            else:
                hi = mid
        mu_max = float(lo)
    first_bad = stable.index(False) if False in stable else len(stable)
    monotone = all(stable[:first_bad]) and not any(stable[first_bad:])
    return {"mu_max": mu_max, "grid": mus.tolist(), "stable": stable, "max_real": [r.max_real for r in res],
            "monotone": bool(monotone), "zeta_s": zeta_s, "sampled": sampled, "plant": lp.plant, "C1": C1,
            "estimator": estimator}
