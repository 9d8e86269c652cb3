"""FlexibleLoopPlant: the truth model, the full nonlinear flexible closed loop.

Eq. (2) of the cut chain under constraint (1) (in the form of eq. 14), as one
continuous-time system whose state is ``[theta, q_e, thetadot, qdot_e]``.
Accelerations by Lilly-Orin (10-12) with Baumgarte stabilisation (the
default), or by the null-space form (13-18). Both scalar types evaluate the
one kernel of eq. (2), :func:`drake_flexloop.model.dynamics_kernel._assemble`:
float compiled (:class:`~drake_flexloop.model.dynamics_kernel.FastDynamics`),
AutoDiffXd (for ``Linearize``) as its generic form, through
:func:`drake_flexloop.model.dynamics.forward_dynamics_lilly_orin`.

:class:`DiscreteFlexibleLoopPlant` is the same model as a discrete-time
system (MultibodyPlant's ``time_step`` is the precedent): every
``time_step`` seconds it samples its torque input and integrates the
equations over the step with the compiled L-stable implicit integrator of
:mod:`drake_flexloop.model.implicit_stepper`, so its cost does not grow with
the fastest elastic mode (docs/design.md, "The truth plant's integration").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.model import dynamics as dyn
from drake_flexloop.model import implicit_stepper
from drake_flexloop.model.dynamics_kernel import FastDynamics, payload_poses
from drake_flexloop.model.kinematics import arm_kinematics, close_loop, closure_residual, rigid_inverse_kinematics
from drake_flexloop.model.modal import modal_damping_matrix, structural_damping, structural_damping_matrix
from drake_flexloop.model.rig import Rig
from drake_flexloop.model.scalar_math import wrap_angle
from drake_flexloop.systems.gauge_filter import gauge_filter_from_params
from drake_flexloop.systems.rigid_loop_plant import DEFAULT_BAUMGARTE_RATE, own_context

__all__ = ["FlexibleLoopPlant_", "FlexibleLoopPlant", "DiscreteFlexibleLoopPlant", "FORWARD_DYNAMICS",
           "FlexibleLoopPlantParameters", "DiscreteFlexibleLoopPlantParameters", "TruthPlantStepFailed",
           "truth_state_at"]

FORWARD_DYNAMICS = ("lilly_orin", "null_space")


class FlexibleLoopPlantParameters(NamedTuple):
    """The parameters of a :class:`FlexibleLoopPlant` (its ``parameters``), set once at construction; the ones
    its evaluations read.

    ``rig``: the :class:`~drake_flexloop.model.rig.Rig`; ``forward_dynamics``: "lilly_orin" (eqs. 10-12) or
    "null_space" (13-18); ``baumgarte_rate``: alpha, 1/s (Lilly-Orin); ``damping``: the
    :class:`~drake_flexloop.model.params.StructuralDamping`; ``damping_matrix``: D_ee (n_e x n_e, N m s per
    modal unit) on qdot_e; ``dynamics``: the compiled
    :class:`~drake_flexloop.model.dynamics_kernel.FastDynamics` of the rig (floats), None for AutoDiffXd.
    """

    rig: Rig
    forward_dynamics: str
    baumgarte_rate: float
    damping: object
    damping_matrix: np.ndarray
    dynamics: FastDynamics | None

    @property
    def kernel_args(self) -> tuple:
        """The compiled truth kernel's parameter arguments (``dynamics_kernel._kernel``'s, before q, qdot, tau,
        alpha): :func:`kernel_args_of` of ``dynamics``."""
        return kernel_args_of(self.dynamics)


def kernel_args_of(dynamics: FastDynamics) -> tuple:
    """The parameter arguments of the compiled truth kernel (``dynamics_kernel._kernel``'s, before q, qdot, tau,
    alpha) that ``dynamics`` (a :class:`~drake_flexloop.model.dynamics_kernel.FastDynamics`) holds: the one
    place outside ``dynamics_kernel`` that reads them (the compiled closed loop's truth loop packs them)."""
    return dynamics.args


def truth_state_at(rig: Rig, rho, q_e=None, q_e_dot=None) -> np.ndarray:
    """The truth plant's state ``[q, qdot]`` (2n) at payload pose rho (m, m, rad), consistent with the loop.

    ``theta`` from the rigid IK of rho, the given elastic coordinates and
    rates (default zero), then arm 2's joints re-solved so that F_1 = F_2 and
    the rates so that J_c qdot = 0 (:func:`drake_flexloop.model.kinematics.close_loop`).
    """
    q = np.zeros(rig.n)
    q[:6] = rigid_inverse_kinematics(rig, rho)
    qd = np.zeros(rig.n)
    if q_e is not None:
        q[6:] = q_e
    if q_e_dot is not None:
        qd[6:] = q_e_dot
    q, qd = close_loop(rig, q, qd)
    return np.concatenate([q, qd])


def _closure_error(rig: Rig, q) -> np.ndarray:
    """F_1 - F_2 (m, m, rad; angle wrapped) of float coordinates q, compiled."""
    r1, r2 = payload_poses(rig, q)
    g = r1 - r2
    g[2] = wrap_angle(g[2])
    return g


def _energy(rig: Rig, q, qd) -> np.ndarray:
    """Kinetic plus elastic energy (J), as a 1-vector."""
    return np.array([dyn.kinetic_energy(rig, q, qd) + dyn.potential_energy(rig, q)])



@TemplateSystem.define("FlexibleLoopPlant_", T_list=[float, AutoDiffXd])
def FlexibleLoopPlant_(T):
    """The full flexible closed loop, eq. (2) with (1)."""

    class Impl(LeafSystem_[T]):
        """Truth plant: full flexible closed-loop dynamics (eqs. 2, 10-12 or 13-18).

        Continuous state ``x = [q, qdot]`` with ``q = [theta_1..theta_6, q_e]``
        (n = 6 + 4N). Input ``tau`` (6, N m). Outputs ``theta`` (6, rad),
        ``theta_dot``, ``q_e`` (4N), ``q_e_dot``, ``rho`` (3: payload mass-centre
        pose F_1(theta_1, q_1e)), ``state`` (2n), ``closure_error`` (3: F_1 - F_2,
        m, m, rad) and ``energy`` (1: kinetic + elastic, J).

        Parameters: ``rig``; ``forward_dynamics`` "lilly_orin" or "null_space";
        ``baumgarte_rate`` (1/s, Lilly-Orin only); ``damping_ratio`` (modal
        damping of the elastic modes at the reference pose, default 0) or
        ``damping`` (a :class:`~drake_flexloop.model.params.StructuralDamping`:
        none, ratio, Rayleigh or per mode; docs/model.md section 11). Either
        gives the constant matrix D_ee of
        :func:`~drake_flexloop.model.modal.structural_damping_matrix` on qdot_e.
        """

        def _construct(self, rig, forward_dynamics="lilly_orin", baumgarte_rate=DEFAULT_BAUMGARTE_RATE,
                       damping_ratio=0.0, converter=None, damping=None):
            LeafSystem_[T].__init__(self, converter)
            if forward_dynamics not in FORWARD_DYNAMICS:
                raise ValueError(f"forward_dynamics must be one of {FORWARD_DYNAMICS}, got {forward_dynamics!r}")
            if baumgarte_rate < 0:
                raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
            self._rig = rig
            damping = structural_damping(damping, damping_ratio)
            D = structural_damping_matrix(rig, damping)
            #: The plant's parameters (:class:`FlexibleLoopPlantParameters`), the ones its evaluations read.
            self.parameters = FlexibleLoopPlantParameters(
                rig, forward_dynamics, float(baumgarte_rate), damping, D,
                FastDynamics(rig, baumgarte_rate=baumgarte_rate, damping=D) if T == float else None)
            n = rig.n
            self._n = n
            self._tau_port = self.DeclareVectorInputPort("tau", 6)
            self.DeclareContinuousState(n, n, 0)
            xt = {self.xc_ticket()}
            ne = rig.n_e
            self.DeclareVectorOutputPort("theta", 6, lambda c, o: o.SetFromVector(self._x(c)[:6]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("theta_dot", 6, lambda c, o: o.SetFromVector(self._x(c)[n:n + 6]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e", ne, lambda c, o: o.SetFromVector(self._x(c)[6:n]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("q_e_dot", ne, lambda c, o: o.SetFromVector(self._x(c)[n + 6:]), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("rho", 3, self.CalcRho, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("state", 2 * n, lambda c, o: o.SetFromVector(self._x(c)), prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("closure_error", 3, self.CalcClosureError, prerequisites_of_calc=xt)
            self.DeclareVectorOutputPort("energy", 1, self.CalcEnergy, prerequisites_of_calc=xt)

        def _construct_copy(self, other, converter=None):
            p = other.parameters
            Impl._construct(self, other._rig, p.forward_dynamics, p.baumgarte_rate, converter=converter, damping=p.damping)

        def _x(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def CalcRho(self, context, output: BasicVector_[T]):
            q = self._x(context)[: self._n]
            if T == float:
                output.SetFromVector(payload_poses(self._rig, q)[0])
            else:
                output.SetFromVector(arm_kinematics(self._rig, q).rho1)

        def CalcClosureError(self, context, output: BasicVector_[T]):
            q = self._x(context)[: self._n]
            if T == float:
                output.SetFromVector(_closure_error(self._rig, q))
            else:
                output.SetFromVector(closure_residual(self._rig, q))

        def CalcEnergy(self, context, output: BasicVector_[T]):
            x = self._x(context)
            output.SetFromVector(_energy(self._rig, x[: self._n], x[self._n:]))

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self._x(context)
            n = self._n
            q, qd = x[:n], x[n:]
            tau = self._tau_port.Eval(context)
            p = self.parameters
            if p.forward_dynamics == "null_space":
                qdd = dyn.forward_dynamics_null_space(self._rig, q, qd, tau, damping=p.damping_matrix).qddot
            elif p.dynamics is not None:
                qdd = p.dynamics.accel(q, qd, tau)[0]
            else:
                qdd = dyn.forward_dynamics_lilly_orin(
                    self._rig, q, qd, tau, baumgarte_rate=p.baumgarte_rate, damping=p.damping_matrix
                ).qddot
            derivatives.get_mutable_vector().SetFromVector(np.concatenate([qd, qdd]))

        #: Where q_e starts in the ``state`` port ([q = (theta, q_e), qdot]).
        q_e_in_state = 6

        # --- convenience
        def set_initial_pose(self, root_context, rho, q_e=None, q_e_dot=None):
            """Set the state at payload pose rho (m, m, rad): rigid IK, then close the loop for q_e.

            ``root_context`` is the context of the root diagram, or this
            plant's own context, as for :meth:`DesignPlant.set_initial_pose`.

            ``theta_1`` comes from the rigid IK of rho; with deformed links, arm 2's
            joints are re-solved so that F_1 = F_2 (and the rates so that
            J_c qdot = 0), see :func:`drake_flexloop.model.kinematics.close_loop`.
            """
            own_context(self, root_context).SetContinuousState(truth_state_at(self._rig, rho, q_e, q_e_dot))

    return Impl


FlexibleLoopPlant = FlexibleLoopPlant_[None]


class TruthPlantStepFailed(RuntimeError):
    """The discrete truth plant's implicit integrator could not complete a step (its message says why and when;
    ``time_s`` the step's start, s)."""

    def __init__(self, message: str, *, time_s: float | None = None):
        super().__init__(message)
        self.time_s = time_s


_STATUS_TEXT = {
    implicit_stepper.STATUS_TOO_MANY_STEPS: "more than {max_steps} substeps in one time step",
    implicit_stepper.STATUS_STEP_TOO_SMALL: "the substep fell below 1e-12 s (Newton iterations do not converge)",
    implicit_stepper.STATUS_NOT_FINITE: "a non-finite state",
}


#: Time steps one approximate Jacobian of the discrete truth plant serves (docs/design.md).
JACOBIAN_MAX_AGE = 10
#: Strain (dimensionless) against which the gauge amplifiers' integration error is measured: the
#: order of the largest strains of the experiments (tip deflections of 20 mm on the 0.4 m links).
GAUGE_STRAIN_SCALE = 1.0e-3


def _gauge_filter_matrices(rig):
    """(A_f, B_f, z_scale) of the strain-gauge amplifiers, dz/dt = A_f z + B_f q_e (docs/model.md section 17); None if off.

    A_f, B_f are those of the rig's :class:`~drake_flexloop.systems.gauge_filter.GaugeFilter`
    (:func:`~drake_flexloop.systems.gauge_filter.gauge_filter_matrices`: z = y, or [y, dy/dt]
    at order 2; the ADC reads y). ``z_scale`` (per state) is what the integration error of z is measured
    against: :data:`GAUGE_STRAIN_SCALE` for y, and ``omega`` times that
    for dy/dt (strain/s), the rate that changes y by the scale in the
    filter's time constant 1/omega. (One scale for both would hold the
    rate state, which the kHz content of the strains drives, a thousand
    times tighter than y, and set every substep.)
    """
    gf = gauge_filter_from_params(rig)
    if gf is None:
        return None
    Af, Bf = gf.matrices
    scale = np.full(Af.shape[0], GAUGE_STRAIN_SCALE)
    scale[6:] *= 2.0 * math.pi * float(rig.params.sensors.gauge_filter_cutoff)  # order 2: dy/dt
    return Af, Bf, scale


class DiscreteFlexibleLoopPlantParameters(NamedTuple):
    """The parameters of a :class:`DiscreteFlexibleLoopPlant` (its ``parameters``), set once at construction;
    the ones its step reads.

    ``rig``; ``time_step``: the sample period, s; ``accuracy``: the integrator's local error tolerance
    (relative and absolute); ``baumgarte_rate``: alpha, 1/s; ``damping``: the
    :class:`~drake_flexloop.model.params.StructuralDamping`; ``damping_matrix``: D_ee on qdot_e;
    ``max_substeps``: per time step; ``dynamics``: the compiled
    :class:`~drake_flexloop.model.dynamics_kernel.FastDynamics`; ``gauge_filter``: ``(A_f, B_f, z_scale)`` of
    the strain-gauge amplifiers it integrates (``_gauge_filter_matrices``), or None; ``torque_time_constant``:
    T of the torque loop's lag it integrates, s, or None.
    """

    rig: Rig
    time_step: float
    accuracy: float
    baumgarte_rate: float
    damping: object
    damping_matrix: np.ndarray
    max_substeps: int
    dynamics: FastDynamics
    gauge_filter: tuple | None
    torque_time_constant: float | None

    @property
    def kernel_args(self) -> tuple:
        """The compiled truth kernel's parameter arguments: :func:`kernel_args_of` of ``dynamics``."""
        return kernel_args_of(self.dynamics)


class DiscreteFlexibleLoopPlant(LeafSystem):
    """Truth plant (eqs. 2, 10-12) as a discrete-time system stepping every ``time_step`` s.

    The same inputs, outputs and model as :class:`FlexibleLoopPlant` (input
    ``tau`` (6, N m); outputs ``theta``, ``theta_dot``, ``q_e``, ``q_e_dot``,
    ``rho``, ``state``, ``closure_error``, ``energy``) with the Lilly-Orin
    accelerations and Baumgarte stabilisation. A periodic discrete update at
    ``t_k = k time_step`` samples ``tau`` and integrates the equations over
    ``[t_k, t_k+1]`` with the torque held, by the compiled three-stage L-stable
    SDIRK method of order 3 of :func:`~drake_flexloop.model.implicit_stepper.integrate_interval`
    with error control (local error below ``accuracy``, relative and
    absolute, in the max norm over q and qdot, in as many substeps as that
    takes). The outputs are the sample-and-hold of the trajectory: the state
    at ``t_k`` on ``[t_k, t_k+1)``, and at ``t_k+1`` itself the new state,
    so whatever samples the plant at ``t_k+1`` (the sensors, the loggers)
    reads ``x(t_k+1)``.

    Sampling its own torque, the plant replaces the zero-order hold of a
    digital controller at the same period: with the 1 ms sensors the loop is
    the one of :class:`FlexibleLoopPlant` behind a ``ZeroOrderHold``, up to
    the integration error. Float only (``Linearize`` uses the continuous plant).

    Discrete state: group 0 ``[x_k, x_k+1]`` (2 x 2n), group 1 ``[t_k+1,
    h, eta, substeps, evaluations, rejected, jacobians, age]`` (the next
    sample time, the integrator's next substep (s) and Newton contraction
    estimate, its counters since the start, and the age in steps of the
    Jacobian in group 2, ``[J_q, J_v, carry]`` (2 n^2 and the
    :class:`~drake_flexloop.model.implicit_stepper.StepperCarry`: the
    iteration matrix's factors), which
    serves :data:`JACOBIAN_MAX_AGE` steps unless the iterations fail); with
    the gauge filter, group 3 its states ``[z_k, z_k+1]``.

    Parameters: ``rig``; ``time_step`` (s, > 0); ``accuracy`` (in (0, 0.1));
    ``baumgarte_rate`` (1/s); ``damping_ratio`` or ``damping`` as for
    :class:`FlexibleLoopPlant`; ``max_substeps`` per time step;
    ``gauge_filter``: integrate the strain-gauge amplifiers' filter of
    ``rig.params.sensors`` (outputs ``strain``, ``strain_rate``);
    ``torque_time_constant`` (s): the motors' torque loop as the
    first-order lag of the sampled command (docs/model.md section 15),
    integrated exactly inside the step (discrete state group ``[tau_m(t_k),
    tau_m(t_k+1)]``, from zero as :class:`TorqueActuators`'s state); None:
    the command is the joint torque. ``tau_input=False`` declares no input:
    a subclass then gives each step's torque by overriding
    ``_step_torque(context, discrete_state)``, which may also write its own
    discrete state groups, or replaces ``_step`` with one that takes
    ``update_steps`` steps per discrete update (the groups then hold
    ``[x_j, x_j+K]`` and ``t_j+K``: :class:`~drake_flexloop.systems.compiled_loop.CompiledDigitalLoop`).
    """

    def __init__(self, rig, time_step: float, *, accuracy: float = 1.0e-4, baumgarte_rate=DEFAULT_BAUMGARTE_RATE,
                 damping_ratio=0.0, damping=None, max_substeps: int = 100_000, gauge_filter: bool = False,
                 torque_time_constant: float | None = None, tau_input: bool = True, update_steps: int = 1):
        LeafSystem.__init__(self)
        if not (isinstance(time_step, (int, float)) and math.isfinite(time_step) and time_step > 0):
            raise ValueError(f"time_step = {time_step!r} is out of range; valid: (0, inf) s")
        if not (isinstance(accuracy, (int, float)) and 0 < accuracy < 0.1):
            raise ValueError(f"accuracy = {accuracy!r} is out of range; valid: (0, 0.1)")
        if baumgarte_rate < 0:
            raise ValueError(f"baumgarte_rate must be >= 0 (1/s), got {baumgarte_rate}")
        if torque_time_constant is not None and not (math.isfinite(torque_time_constant) and torque_time_constant > 0):
            raise ValueError(f"torque_time_constant = {torque_time_constant!r} is out of range; valid: (0, inf) s")
        self._rig = rig
        self._h = float(time_step)
        damping = structural_damping(damping, damping_ratio)
        D = structural_damping_matrix(rig, damping)
        if gauge_filter and gauge_filter_from_params(rig) is None:
            raise ValueError("gauge_filter = True but sensors.gauge_filter_cutoff is null; valid: a cutoff in Hz")
        #: The plant's parameters (:class:`DiscreteFlexibleLoopPlantParameters`), the ones its step reads.
        self.parameters = p = DiscreteFlexibleLoopPlantParameters(
            rig, self._h, float(accuracy), float(baumgarte_rate), damping, D, int(max_substeps),
            FastDynamics(rig, baumgarte_rate=baumgarte_rate, damping=D),
            _gauge_filter_matrices(rig) if gauge_filter else None,
            None if torque_time_constant is None else float(torque_time_constant))
        self._filter = p.gauge_filter
        n = rig.n
        self._n = n
        q_rest = np.zeros(n)
        q_rest[:6] = rigid_inverse_kinematics(rig, rig.reference_pose)
        implicit_stepper.warm_up(p.dynamics, q_rest)
        # without the input a subclass supplies each step's torque (_step_torque): a loop closed inside
        self._tau_port = self.DeclareVectorInputPort("tau", 6) if tau_input else None
        self._xs_index = self.DeclareDiscreteState(4 * n)
        self._meta_index = self.DeclareDiscreteState(np.array([0.0, self._h / 4.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0]))
        self._jac_index = self.DeclareDiscreteState(2 * n * n + implicit_stepper.StepperCarry.size(n))
        if self._filter is not None:
            self._mz = self._filter[0].shape[0]
            self._z_atol = np.ascontiguousarray(p.accuracy * self._filter[2], dtype=float)
            self._z_index = self.DeclareDiscreteState(2 * self._mz)
        if p.torque_time_constant is not None:
            # the torque loop's lagged torque [tau_m(t_k), tau_m(t_k+1)], from rest as TorqueActuators' state
            self._lag_index = self.DeclareDiscreteState(12)
        if isinstance(update_steps, bool) or not isinstance(update_steps, (int, np.integer)) or update_steps < 1:
            raise ValueError(f"update_steps = {update_steps!r} is out of range; valid: an integer >= 1")
        if update_steps != 1 and type(self)._step is DiscreteFlexibleLoopPlant._step:
            raise ValueError(f"update_steps = {update_steps!r}: this plant's step takes one step per update; valid: 1 "
                             "(or a subclass whose _step takes several)")
        self.DeclarePeriodicDiscreteUpdateEvent(update_steps * self._h, 0.0, self._step)
        deps = {self.xd_ticket(), self.time_ticket()}
        ne = rig.n_e
        self.DeclareVectorOutputPort("theta", 6, lambda c, o: o.SetFromVector(self._x(c)[:6]), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("theta_dot", 6, lambda c, o: o.SetFromVector(self._x(c)[n:n + 6]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("q_e", ne, lambda c, o: o.SetFromVector(self._x(c)[6:n]), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("q_e_dot", ne, lambda c, o: o.SetFromVector(self._x(c)[n + 6:]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("rho", 3, lambda c, o: o.SetFromVector(payload_poses(rig, self._x(c)[:n])[0]),
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("state", 2 * n, lambda c, o: o.SetFromVector(self._x(c)), prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("closure_error", 3, self._calc_closure_error, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("energy", 1, self._calc_energy, prerequisites_of_calc=deps)
        if self._filter is not None:
            self.DeclareVectorOutputPort("strain", 6, lambda c, o: o.SetFromVector(self._z(c)[:6]),
                                         prerequisites_of_calc=deps)
            self.DeclareVectorOutputPort("strain_rate", 6, self._calc_strain_rate, prerequisites_of_calc=deps)

    #: Where q_e starts in the ``state`` port ([q = (theta, q_e), qdot]).
    q_e_in_state = 6

    @property
    def time_step(self) -> float:
        """The sample period of the plant, s."""
        return self._h

    @property
    def accuracy(self) -> float:
        """The integrator's local error tolerance (relative and absolute)."""
        return self.parameters.accuracy

    def _x(self, context):
        """The held state: x_k+1 at (or after) its time t_k+1, else x_k."""
        xs = context.get_discrete_state(self._xs_index).value()
        t_next = context.get_discrete_state(self._meta_index).value()[0]
        m = 2 * self._n
        if context.get_time() >= t_next - 1e-9 * self._h:
            return xs[m:]
        return xs[:m]

    def _z(self, context):
        """The held gauge-amplifier state, selected as :meth:`_x` selects the plant state."""
        zs = context.get_discrete_state(self._z_index).value()
        t_next = context.get_discrete_state(self._meta_index).value()[0]
        if context.get_time() >= t_next - 1e-9 * self._h:
            return zs[self._mz:]
        return zs[: self._mz]

    def _calc_strain_rate(self, context, output):
        Af, Bf = self._filter[0], self._filter[1]
        output.SetFromVector((Af @ self._z(context) + Bf @ self._x(context)[6: self._n])[:6])

    def _calc_closure_error(self, context, output):
        output.SetFromVector(_closure_error(self._rig, self._x(context)[: self._n]))

    def _calc_energy(self, context, output):
        x = self._x(context)
        output.SetAtIndex(0, self.parameters.dynamics.energy(x[: self._n], x[self._n:]))  # compiled: float only

    def _step_torque(self, context, discrete_state):
        """The torque (6, N m) held over the step from the context's time: the ``tau`` input."""
        return self._tau_port.Eval(context)

    def _step(self, context, discrete_state):
        # The groups are written through the update's own buffers, which Drake fills with the current values
        # before the handler runs: the stepper updates the Jacobian and its factors there in place.
        n, m = self._n, 2 * self._n
        xs = context.get_discrete_state(self._xs_index).get_value()
        meta = context.get_discrete_state(self._meta_index).get_value()
        jac = discrete_state.get_mutable_vector(self._jac_index).get_mutable_value()
        nn = n * n
        Jq, Jv = jac[:nn].reshape(n, n), jac[nn:2 * nn].reshape(n, n)
        piv = jac[3 * nn:3 * nn + n].astype(np.int64)
        carry = implicit_stepper.StepperCarry(jac[2 * nn:3 * nn].reshape(n, n), piv, jac[3 * nn + n:3 * nn + n + 1])
        age = meta[7]
        x0 = xs[m:].copy()  # writable: numba's dispatcher takes Drake's read-only views by a slow path
        tau = self._step_torque(context, discrete_state)
        t = context.get_time()
        if not np.all(np.isfinite(tau)):
            raise TruthPlantStepFailed(f"the truth plant's torque input is not finite at t = {t:.4f} s: {tau}", time_s=t)
        p = self.parameters
        kw = dict(rtol=p.accuracy, atol=p.accuracy, eta=float(meta[2]), max_steps=p.max_substeps,
                  jacobian=(Jq, Jv, 0 <= age < JACOBIAN_MAX_AGE, carry))
        if p.torque_time_constant is not None:
            tau_m0 = context.get_discrete_state(self._lag_index).get_value()[6:].copy()
            kw["torque_lag"] = (tau_m0, p.torque_time_constant)
        if self._filter is not None:
            z0 = context.get_discrete_state(self._z_index).get_value()[self._mz:].copy()
            kw["output_filter"] = (self._filter[0], self._filter[1], z0, self._z_atol)
        out = implicit_stepper.integrate_interval(p.dynamics, x0[:n], x0[n:], tau, self._h, float(meta[1]), **kw)
        if self._filter is not None:
            z, *out = out
        q, v, h_next, eta, steps, evals, rejects, fresh, status = out
        if status != implicit_stepper.STATUS_OK:
            why = _STATUS_TEXT[status].format(max_steps=p.max_substeps)
            raise TruthPlantStepFailed(f"the truth plant's implicit integrator failed on the step from t = {t:.4f} s: "
                                       f"{why}", time_s=t)
        jac[3 * nn:3 * nn + n] = piv
        new_xs = discrete_state.get_mutable_vector(self._xs_index).get_mutable_value()
        new_xs[:m] = x0
        new_xs[m:n + m] = q
        new_xs[n + m:] = v
        new_meta = discrete_state.get_mutable_vector(self._meta_index).get_mutable_value()
        new_meta[:] = (t + self._h, min(h_next, self._h), eta, meta[3] + steps, meta[4] + evals, meta[5] + rejects,
                       meta[6] + fresh, 0.0 if fresh else age + 1.0)
        if self._filter is not None:
            new_z = discrete_state.get_mutable_vector(self._z_index).get_mutable_value()
            new_z[:self._mz] = z0
            new_z[self._mz:] = z
        if p.torque_time_constant is not None:
            discrete_state.get_mutable_vector(self._lag_index).SetFromVector(
                np.concatenate([tau_m0, implicit_stepper.lagged_torque(tau, tau_m0, p.torque_time_constant, self._h)]))

    def stepper_counts(self, context) -> dict:
        """The integrator's counters since the start: substeps, acceleration evaluations, rejected substeps."""
        meta = own_context(self, context).get_discrete_state(self._meta_index).value()
        return {"substeps": int(meta[3]), "evaluations": int(meta[4]), "rejected": int(meta[5]),
                "jacobians": int(meta[6])}

    def set_initial_pose(self, root_context, rho, q_e=None, q_e_dot=None):
        """Set the state at payload pose rho (m, m, rad), as :meth:`FlexibleLoopPlant.set_initial_pose` does.

        The state at the context's time is both the held and the next state.
        """
        self.set_state(root_context, truth_state_at(self._rig, rho, q_e, q_e_dot))

    def set_state(self, root_context, x):
        """Set the state ``x = [q, qdot]`` (2n) at the context's time."""
        ctx = own_context(self, root_context)
        x = np.asarray(x, dtype=float)
        ctx.get_mutable_discrete_state(self._xs_index).SetFromVector(np.concatenate([x, x]))
        meta = ctx.get_discrete_state(self._meta_index).value().copy()
        meta[0] = ctx.get_time()
        meta[7] = -1.0  # no Jacobian yet
        ctx.get_mutable_discrete_state(self._meta_index).SetFromVector(meta)
        jac = ctx.get_discrete_state(self._jac_index).value().copy()
        jac[2 * self._n * self._n:] = 0.0  # and no factors
        ctx.get_mutable_discrete_state(self._jac_index).SetFromVector(jac)
