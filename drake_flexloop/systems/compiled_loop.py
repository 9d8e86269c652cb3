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
joints' actuation of ``model.actuation``: the torque loop's saturation and lag,
the lag's torque then being 6 more continuous states, and the joint friction;
the reference ``reference_at`` and the complete reference's ``complete_at``) and, with sampled
sensors, one discrete update per sample does the sample, the estimate, the
law and the hold (``_sensor_update``, the SensorModel's own kernel). Every
parameter is read from the public parameter records of the blocks it replaces
(``plant.parameters``, ``estimator.parameters``, ``actuators.parameters``,
``friction.parameters``; the controller's ``mu``, ``C1``, ``law_parameters``;
the sensors' through :func:`_sensor_record`), the records those blocks' own
kernels read (:func:`compiled_closed_loop`), so there is one home for each
equation and each number.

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
from drake_flexloop.model.dynamics_kernel import HAVE_NUMBA
from drake_flexloop.model.state_check import _state_check
from drake_flexloop.model.implicit_stepper import _ETA_MIN, _NEWTON_KAPPA, STATUS_OK
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.systems.actuators import TorqueActuators
from drake_flexloop.systems.assembly import actuation_systems
from drake_flexloop.systems.design_plant import DesignPlant
from drake_flexloop.systems.flexible_loop_plant import (_STATUS_TEXT, JACOBIAN_MAX_AGE, DiscreteFlexibleLoopPlant,
                                                        FlexibleLoopPlant, TruthPlantStepFailed, truth_state_at)
from drake_flexloop.systems.gauge_filter import GaugeFilter
from drake_flexloop.systems.joint_friction import JointFriction
from drake_flexloop.systems.mu_tip_estimator import MuTipEstimator
from drake_flexloop.systems.law_controller import LawController
from drake_flexloop.systems.passivity_controller import PassivityController
from drake_flexloop.systems.rigid_loop_plant import own_context
from drake_flexloop.systems.scratch import scratch_value
from drake_flexloop.systems.sensor_model import (N_GAUGES, SensorModel, _NoiseSource, _sensor_start,
                                                 gauge_strain_matrix)
from drake_flexloop.systems.trajectory_source import TrajectorySource
from drake_flexloop.systems.compiled_loop_steps import (OUTPUTS, _DESIGN_LEAVES, _N_OUT, _TRUTH_LEAVES,
                                                  _design_outputs, _design_rates, _design_sense_packed,
                                                  _digital_substeps, _law_on_sample, _leaves, _pack, _sample_update,
                                                  _signals, _substeps, _truth_energy, _truth_outputs, _truth_rates)

__all__ = ["CompiledClosedLoop", "CompiledDigitalLoop", "compiled_closed_loop", "why_not_compiled", "OUTPUTS"]

# ---------------------------------------------------------------- the blocks' parameters

def _sensor_record(sensors):
    """The :class:`SensorModel`'s public record (``sensors.parameters``, a ``SensorParameters``: the arguments of
    its kernel ``_sensor_update`` after the readings as ``kernel_args``, the strain matrix ``S``, the period,
    seed, ``strain_input`` and the state size ``n_state``), which its own kernels read."""
    return sensors.parameters


def _truth_leaves(record):
    """(floats, ints) of the truth plant's record (a FlexibleLoopPlantParameters or
    DiscreteFlexibleLoopPlantParameters) for the flat parameters of the truth loops (:data:`_TRUTH_LEAVES`):
    its kernel's arguments without N and keep, then alpha; and ``[N, n, keep (n)]``. The one place that
    knows the layout of the truth kernel's arguments (as ``compiled_loop_steps._truth_args`` unpacks them)."""
    ta = record.kernel_args
    floats = (tuple(a for k, a in enumerate(ta) if k not in (0, 18)), float(record.baumgarte_rate))
    n = record.rig.n
    ints = np.concatenate([[int(ta[0]), n], np.asarray(ta[18], dtype=np.int64)]).astype(np.int64)
    return floats, ints


# ---------------------------------------------------------------- the system

def why_not_compiled(plant, estimator, controller, sensors=None, gauge_filter=None, actuators=None,
                     friction=None) -> str | None:
    """Why these blocks cannot become one :class:`CompiledClosedLoop` (a sentence), or None when they can.

    It takes the package's own float blocks (their very classes) with nothing else in the loop, N >= 1:
    the design plant with the reference Mhat_ee, the continuous truth plant with Lilly-Orin
    (:class:`CompiledClosedLoop`), or the discrete truth plant with the sampled sensors at its time step
    (:class:`CompiledDigitalLoop`); the gauge estimator; the paper's controller with the paper's
    feedforward and reference; ideal or sampled sensors, with or without the amplifiers; the rig's actuation,
    as :func:`~drake_flexloop.systems.assembly.add_plant` puts it in front of the plant
    (:func:`~drake_flexloop.systems.assembly.actuation_systems`: ``actuators`` the :class:`TorqueActuators`
    of the torque loop's saturation and lag, ``friction`` the :class:`JointFriction`, each None when off;
    with the discrete truth plant, which integrates the lag itself, the saturation only); numba present.
    """
    if not HAVE_NUMBA:
        return "numba is not installed"
    if type(plant) not in (DesignPlant, FlexibleLoopPlant, DiscreteFlexibleLoopPlant):
        return f"the plant {type(plant).__name__}"
    rig = plant.parameters.rig
    if rig.N == 0:
        return "a rigid rig (modes_per_link 0)"
    if sensors is not None and type(sensors) is not SensorModel:
        return f"the sensors {type(sensors).__name__}"
    if type(plant) is DesignPlant:
        if not plant.parameters.flexible_modes.compiled:
            return "the design plant with mass_matrix 'current'"
    elif type(plant) is FlexibleLoopPlant:
        if plant.parameters.forward_dynamics != "lilly_orin":
            return "the truth plant's null-space forward dynamics"
    elif type(plant) is DiscreteFlexibleLoopPlant:
        if sensors is None:
            return "the discrete truth plant with ideal sensors"
        if abs(plant.time_step - sensors.sample_period) > 1e-12 * sensors.sample_period:
            return "a discrete truth plant whose time step is not the sensors' sample period"
        if _sensor_record(sensors).strain_input != (plant.parameters.gauge_filter is not None):
            return "sampled sensors that do not read the plant's amplifiers"
        gauge_filter = None  # the discrete plant integrates the amplifiers itself
    if type(estimator) is not MuTipEstimator:
        return f"the estimator {type(estimator).__name__}"
    if type(controller) not in (PassivityController, LawController):
        return "a controller that is not a law kernel (PassivityController or LawController)"
    if (sensors is not None and type(plant) is not DiscreteFlexibleLoopPlant
            and _sensor_record(sensors).strain_input != (gauge_filter is not None)):
        return "sampled sensors that do not read the amplifiers"
    if actuators is not None and type(actuators) is not TorqueActuators:
        return f"the actuators {type(actuators).__name__}"
    if friction is not None and type(friction) is not JointFriction:
        return f"the joint friction {type(friction).__name__}"
    want_act, want_fric = actuation_systems(rig, plant)
    if _record_of(actuators) != _record_of(want_act) or _record_of(friction) != _record_of(want_fric):
        return "a torque loop or joint friction other than the rig's (systems.assembly.actuation_systems)"
    return None


def _record_of(block):
    """A block's parameter record as plain values, for comparing two blocks' parameters (None for None)."""
    if block is None:
        return None
    return tuple(tuple(v.tolist()) if isinstance(v, np.ndarray) else v for v in block.parameters)


def _act_leaves(actuators, friction, time_constant=None):
    """The argument ``act`` of ``compiled_loop_steps._actuation``, (limit, T, b, F_c, v_s), from the actuation
    blocks' records: limit inf and T 0 without the torque loop, v_s 0 without friction (``time_constant``
    the lag's T when the plant integrates it, the discrete truth plant)."""
    a = actuators.parameters if actuators is not None else None
    limit = np.array(a.limit, dtype=float) if a is not None else np.full(6, np.inf)
    tc = a.time_constant if a is not None and a.time_constant is not None else time_constant
    f = friction.parameters if friction is not None else None
    zero = np.zeros(6)
    return (limit, 0.0 if tc is None else float(tc), zero if f is None else np.array(f.viscous, dtype=float),
            zero if f is None else np.array(f.coulomb, dtype=float), 0.0 if f is None else float(f.velocity_scale))


def _first_sample(t, theta, strain, w, kernel_args, sens, ctl, lawf, n_s) -> np.ndarray:
    """The sensors' state at sample 0 with its held torque (n_s + 6): the SensorModel's initialization (sample
    0 is also the previous sample, so the rates start at zero; the filtered rates at zero) and the law on it.
    ``n_s`` counts the sensors' state and the law's own (``sens[5]`` entries, starting at zero, not advanced by
    this first evaluation: the law's state steps at t_1, t_2, ...)."""
    n_z = sens[5]
    s = np.zeros(n_s + 6)
    _sensor_start(theta, strain, w, *kernel_args[:4], s[:n_s - n_z])
    s[n_s:] = _law_on_sample(float(t), s, sens, ctl, lawf, s[n_s - n_z:n_s].copy())[3:9]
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
    """The argument ``ctl`` of :func:`_control`, read from the blocks it replaces: the estimator's record,
    the controller's mu, C1 and law parameters, the source's pieces."""
    e = estimator.parameters
    if e.mu != controller.mu or e.C1 != controller.C1:
        raise ValueError(f"the estimator's mu, C1 = {e.mu}, {e.C1} differ from the "
                         f"controller's {controller.mu}, {controller.C1}; valid: the same values")
    breaks, coeffs = source.quintic_pieces
    cbreaks, ccoeffs = source.complete_pieces
    return (e.geometry, e.tip_map, float(e.mu), float(e.C1), breaks, coeffs, cbreaks, ccoeffs,
            controller.law_parameters)


class _LoopLeaf(LeafSystem):
    """The one Python system of :class:`CompiledClosedLoop`: its state, derivative, sampling and signals.

    Continuous state: the plant's (design: the cut tree's [theta, thetadot] (12) then [q_e, qdot_e]; truth:
    [q, qdot] (2n)) then the gauge amplifiers' z (0, 6 or 12), on Drake's state port ``x``. With sampled
    sensors, discrete state: the SensorModel's state then the held torque (6, N m). Outputs :data:`OUTPUTS`.
    """

    def __init__(self, plant, estimator, controller, source, sensors=None, gauge_filter=None, step=None,
                 substeps=1, tip_bound=math.inf, check_each_step=True, actuators=None, friction=None):
        LeafSystem.__init__(self)
        why = why_not_compiled(plant, estimator, controller, sensors, gauge_filter, actuators, friction)
        if why is None and type(plant) is DiscreteFlexibleLoopPlant:
            why = "the discrete truth plant (its loop is CompiledDigitalLoop)"
        if why is not None:
            raise ValueError(f"these blocks cannot be compiled into one closed loop: {why}")
        self._rig = rig = plant.parameters.rig
        self._design = isinstance(plant, DesignPlant)
        self._ctl = _control_params(estimator, controller, source)
        self._lawf = controller.law
        self._law_name = getattr(controller, "law_name", "PassivityController")
        self.complete_reference = source.complete
        # the per-update and per-output calls pass the law (a kernel) as an argument: through their entry points
        self._substeps_call = Entry(_substeps)
        self._outputs_call = Entry(_design_outputs)
        self._truth_outputs_call = Entry(_truth_outputs)
        n_e = rig.n_e
        sens = _sensor_record(sensors) if sensors is not None else None
        S = sens.S if sens is not None else gauge_strain_matrix(rig, estimator.parameters.sensors)
        if gauge_filter is not None:
            Af, Bf = gauge_filter.matrices
        else:
            Af, Bf = np.zeros((0, 0)), np.zeros((0, n_e))
        self._filt = (np.array(S, dtype=float, order="C"), np.ascontiguousarray(Af), np.ascontiguousarray(Bf))
        self._m_z = Af.shape[0]
        self._act = _act_leaves(actuators, friction)
        self._n_l = 6 if actuators is not None and actuators.parameters.time_constant is not None else 0
        if self._design:
            lc, fm = plant.parameters.loop_closure, plant.parameters.flexible_modes
            self._tree = tuple(lc.geometry)
            self._modes = (*fm.geometry, *fm.tips)
            self._alpha = float(lc.baumgarte_rate)
            self._Mh_inv, self._Minv_K, self._Minv_D = fm.Mh_inv, fm.Minv_K, fm.Minv_D
            self._Mh, self._K_ee = fm.Mh, np.ascontiguousarray(rig.K_ee)
            self._n_p = 12 + 2 * n_e
            self._packed = _pack(_leaves((self._tree, self._modes, self._alpha, self._Mh_inv, self._Minv_K,
                                          self._Minv_D, self._filt, self._ctl, self._act)), _DESIGN_LEAVES)
        else:
            record = plant.parameters
            self._targs = record.kernel_args
            self._alpha = float(record.baumgarte_rate)
            self._n = rig.n
            self._n_p = 2 * rig.n
            floats, self._ints = _truth_leaves(record)
            self._packed = _pack(_leaves((floats, self._filt, self._ctl, self._act)), _TRUTH_LEAVES)
        self._ctl_at = 23 if self._design else 28
        if self._design:
            self._ints = np.zeros(0, dtype=np.int64)
        self._sampled = sensors is not None
        self._nx = nx = self._n_p + self._m_z + self._n_l
        self._h = None if step is None else float(step)
        if self._h is None:
            self.DeclareContinuousState(nx)
        else:
            if not (math.isfinite(self._h) and self._h > 0.0):
                raise ValueError(f"step = {step!r} is out of range; valid: (0, inf) s")
            if self._sampled and abs(self._h - sens.period) > 1e-12 * sens.period:
                raise ValueError(f"step = {step!r} s with the sampled sensors; valid: their sample period "
                                 f"{sens.period!r} s")
            if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
                raise ValueError(f"substeps = {substeps!r} is out of range; valid: an integer >= 1")
            if not tip_bound > 0.0:
                raise ValueError(f"tip_bound = {tip_bound!r} is out of range; valid: (0, inf]")
            # [x_k, x_k+1, t_k+1]: the state over [t_k, t_k+1) and the one due at t_k+1, as
            # DiscreteFlexibleLoopPlant holds them: a reader at t_k+1 gets x_k+1 even when Drake orders its
            # event at t_k+1 (a logger's, a stop) one rounding error after the step's
            self._xs_index = self.DeclareDiscreteState(2 * nx + 1)
            # [c_j, c_j+K, t_j+K, tolerance], c = [x . x, k, f, t_c] (state_check._state_check, the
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
            self._kernel_args = sens.kernel_args  # std, delta, adc step, adc range, a, b, i_rate, i_srate, T
            self._period = sens.period
            a = self._kernel_args
            self._n_z = int(getattr(controller, "law_state_size", 0))
            self._sens = (self._period, a[4], a[5], a[6], a[7], self._n_z)
            # the sensors' state, then the law's own: one discrete group, with the held torque
            self._n_s = sens.n_state + self._n_z
            seed = sens.seed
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
            self._n_z = int(getattr(controller, "law_state_size", 0))
            if self._n_z:
                raise ValueError(f"the law {getattr(controller, 'law_name', '')} has a state of its own "
                                 f"({self._n_z} entries), which steps once per sample: it needs the sampled sensors")
            self._sens = (1.0, -1.0, -1.0, 0, 0, 0)
        if self._h is not None:
            K = self._K
            if self._sampled:
                a = self._kernel_args
                self._sens_args = (float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4]), float(a[5]),
                                   int(a[6]), int(a[7]), float(a[8]), self._n_z)
                self._noise_rows = np.zeros((K, N_GAUGES))
            else:
                self._sens_args = (0.0, 0.0, 0.0, 0.0, -1.0, -1.0, 0, 0, 1.0, 0)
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
                          self._Minv_D, self._filt, self._ctl, self._lawf, self._act, out)
        else:
            _truth_rates(t, x, tau, self._targs, self._alpha, self._n, self._filt, self._ctl, self._lawf, self._act,
                         out)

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
                       self._n_z, self._ctl, self._lawf, out[:m])
        out[m:] = out[:m]

    # ---------------------------------------------------------------- the start

    def initial_state(self, rho, q_e=None, q_e_dot=None) -> np.ndarray:
        """The continuous state at payload pose rho (m, m, rad) at rest, the amplifiers at zero strain, the
        torque lag at zero torque (as TorqueActuators' state)."""
        rig = self._rig
        x = np.zeros(self._nx)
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
    t_c (amplifiers included, ``state_check._state_check``), c_j+K being the one due from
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
                 substeps=1, tip_bound=math.inf, check_each_step=True, actuators=None, friction=None):
        Diagram.__init__(self)
        b = DiagramBuilder()
        leaf = b.AddNamedSystem("loop", _LoopLeaf(plant, estimator, controller, source, sensors, gauge_filter,
                                                  step, substeps, tip_bound, check_each_step, actuators, friction))
        rig = leaf.rig
        n_e, m_z = rig.n_e, leaf._m_z
        parts = [12, n_e, n_e] if leaf._design else [6, n_e, 6, n_e]
        split = b.AddNamedSystem("split", Demultiplexer(parts + ([m_z] if m_z else []) + ([6] if leaf._n_l else [])))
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
        #: The complete reference the loop plays (systems.complete_reference.CompleteReference), or None.
        self.complete_reference = leaf.complete_reference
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
                 check_each_step=True, actuators=None):
        why = why_not_compiled(plant, estimator, controller, sensors, actuators=actuators)
        if why is not None or type(plant) is not DiscreteFlexibleLoopPlant:
            raise ValueError("these blocks cannot be compiled into one digital loop: "
                             f"{why or 'not the discrete truth plant'}")
        pp = plant.parameters
        DiscreteFlexibleLoopPlant.__init__(self, pp.rig, pp.time_step, accuracy=pp.accuracy,
                                           baumgarte_rate=pp.baumgarte_rate, damping=pp.damping,
                                           max_substeps=pp.max_substeps, gauge_filter=pp.gauge_filter is not None,
                                           torque_time_constant=pp.torque_time_constant, tau_input=False,
                                           update_steps=substeps)
        p = self.parameters
        if not tip_bound > 0.0:
            raise ValueError(f"tip_bound = {tip_bound!r} is out of range; valid: (0, inf]")
        self._K = int(substeps)
        self._tip_bound = float(tip_bound)
        self._every = bool(check_each_step)
        self._ctl = _control_params(estimator, controller, source)
        self._lawf = controller.law
        self.law_name = getattr(controller, "law_name", "PassivityController")
        #: The complete reference the loop plays, or None.
        self.complete_reference = source.complete
        self._substeps_call = Entry(_digital_substeps)
        self._signals_call = Entry(_signals)
        sens = _sensor_record(sensors)
        self._S = np.array(sens.S, dtype=float, order="C")  # writable: the record's is read-only
        self._kernel_args = sens.kernel_args
        self._period = sens.period
        a = self._kernel_args
        self._n_z = int(getattr(controller, "law_state_size", 0))
        self._sens = (self._period, a[4], a[5], a[6], a[7], self._n_z)
        self._n_s = sens.n_state + self._n_z
        # one flat parameter array, as CompiledClosedLoop's truth loop (_TRUTH_LEAVES)
        rig = p.rig
        if p.gauge_filter is not None:
            Af, Bf = p.gauge_filter[0], p.gauge_filter[1]
        else:
            Af, Bf = np.zeros((0, 0)), np.zeros((0, rig.n_e))
        filt = (self._S, np.ascontiguousarray(Af), np.ascontiguousarray(Bf))
        act = _act_leaves(actuators, None, p.torque_time_constant)
        floats, self._ints = _truth_leaves(p)
        self._packed = _pack(_leaves((floats, filt, self._ctl, act)), _TRUTH_LEAVES)
        self._z_tol = self._z_atol if self._filter is not None else np.zeros(0)
        self._none = np.zeros(0)
        self._sens_args = (float(a[0]), float(a[1]), float(a[2]), float(a[3]), float(a[4]), float(a[5]), int(a[6]),
                           int(a[7]), float(a[8]), self._n_z)
        self._noise_rows = np.zeros((self._K, N_GAUGES))
        self._tips = np.ascontiguousarray(np.stack([bas.tip_values() for bas in rig.bases]))
        self._inv_lengths = 1.0 / np.array([bas.length for bas in rig.bases])
        # [c_j, c_j+K, t_j+K, tolerance] as CompiledClosedLoop's state_check
        self._check_index = self.DeclareDiscreteState(10)
        self.DeclareStateOutputPort("state_check", self._check_index)
        seed = sens.seed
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
        p = self.parameters
        v = discrete_state.get_mutable_vector
        z = v(self._z_index).get_mutable_value() if self._filter is not None else self._none
        t0 = context.get_discrete_state(self._t0_index).get_value()[0]
        status, tk = self._substeps_call(
            t, self._h, self._K, t0, self._noises(context, t), self._sens_args, *self._packed, self._ints, 28,
            self._lawf,
            p.accuracy, p.accuracy, p.max_substeps, 1e-12, _NEWTON_KAPPA, _ETA_MIN, JACOBIAN_MAX_AGE,
            self._z_tol, self._tips, self._inv_lengths, self._tip_bound, self._every,
            v(self._xs_index).get_mutable_value(),
            v(self._meta_index).get_mutable_value(), v(self._jac_index).get_mutable_value(), z,
            v(self._s_index).get_mutable_value(), v(self._check_index).get_mutable_value(),
            v(self._lag_index).get_mutable_value() if p.torque_time_constant is not None else self._none)
        if status == -1:
            raise TruthPlantStepFailed(f"the truth plant's torque input is not finite at t = {tk:.4f} s", time_s=tk)
        if status != STATUS_OK:
            why = _STATUS_TEXT[status].format(max_steps=p.max_substeps)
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
                         substeps=1, tip_bound=math.inf, check_each_step=True, actuators=None, friction=None):
    """A :class:`CompiledClosedLoop` from the blocks it replaces (none of them in a diagram).

    ``plant``: a :class:`DesignPlant` or :class:`FlexibleLoopPlant`; ``estimator`` the
    :class:`MuTipEstimator`; ``controller`` the :class:`PassivityController` (any feedforward);
    ``source`` the :class:`TrajectorySource`; ``sensors`` a :class:`SensorModel` (sampled) or None
    (ideal); ``gauge_filter`` the :class:`GaugeFilter` or None. ``step`` h (s): the loop steps itself
    with Drake's RK3 formulas, ``substeps`` steps per discrete update, its guard check ``state_check``
    reporting the first state beyond the tip fraction ``tip_bound`` among every step's
    (``check_each_step``) or the update's last; None: a continuous system. Raises
    ValueError (with :func:`why_not_compiled`'s reason) for blocks it cannot take. ``actuators``,
    ``friction``: the :class:`TorqueActuators` and :class:`JointFriction` in front of the plant
    (:func:`~drake_flexloop.systems.assembly.actuation_systems`; None when off): with the lag on, the loop's
    continuous state ends in the lag's torque (6, N m).
    """
    if not isinstance(source, TrajectorySource):
        raise ValueError(f"the reference {type(source).__name__} is not a TrajectorySource")
    if gauge_filter is not None and not isinstance(gauge_filter, GaugeFilter):
        raise ValueError(f"the amplifiers {type(gauge_filter).__name__} are not a GaugeFilter")
    return CompiledClosedLoop(plant, estimator, controller, source, sensors, gauge_filter, step, substeps, tip_bound,
                              check_each_step, actuators, friction)
