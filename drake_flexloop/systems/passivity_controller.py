"""PassivityController: the paper's control law (54) as a stateless Drake system.

Eq. (54) combines the load sharing (28), the feedforward (48) and the
strictly passive feedback (53)::

    tau_hat = M_rhorho (rhoddot_d - Lambda rhotildedot_mu)
              + C_rho(rho, rhodot) (rhodot_d - Lambda rhotilde_mu)
              - K_d (rhotildedot_mu + Lambda rhotilde_mu)
    tau     = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat          (28)

with ``rhotilde_mu = rho_mu - rho_d`` (the paper's approximation
``rho_mu,d = rho_d``; the phi component is wrapped to (-pi, pi]) and
``rhotildedot_mu = rho_mu_dot - rhodot_d``. ``J_itheta`` are the rigid arm
Jacobians at the *measured* joint angles (zero deflection).

Three feedforwards:

* ``"paper"``: ``M_rhorho = M_P`` (constant), ``C_rho = O``, as in the
  experiments of Section 6;
* ``"full"``: ``M_rhorho(rho)`` of eq. (39) and ``C_rho(rho, rhodot)`` of
  eq. (45) of the rigid rig (arms, stators, rotors, payload and motor
  inertias), evaluated at the rigid inverse kinematics of the input ``rho``
  (:mod:`drake_flexloop.model.task_space`). On a rigid rig with ``mu``-tip equal
  to the payload this makes the tracking error dynamics exactly
  ``M_rhorho s' + (C_rho + K_d) s = 0``;
* ``"flexible"``: the ``full`` law plus ``tau_hat_e(t)``, the part of the
  design plant's exact inverse torque beyond the rigid task-space model
  (:mod:`drake_flexloop.systems.complete_reference`), read from its input
  port; it needs the complete reference.

Two references: ``"rigid"``, the paper's ``rho_mud = rho_d`` (the errors
above), and ``"complete"``: ``rhotilde_mu = rho_mu - rho_mud`` and
``rhotildedot_mu = rho_mu_dot - rhodot_mud`` with ``rho_mud``,
``rhodot_mud`` read from input ports of those names (Section 5.1, eq. 47;
:mod:`~drake_flexloop.systems.complete_reference` computes them). The
feedforward keeps ``rhoddot_d`` and ``rhodot_d``: they are the payload's.

Scalar types: float and AutoDiffXd, for both feedforwards (the task-space
model's closed form runs on AutoDiffXd; its inverse kinematics carries exact
first derivatives by a Newton step, see :mod:`drake_flexloop.model.task_space`).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.control.gains import gains_from_eq56
from drake_flexloop.control.load_sharing import load_sharing_torques
from drake_flexloop.control.laws import passivity_law, passivity_law_parameters
from drake_flexloop.model.kernels import generic
from drake_flexloop.model.kinematics_kernel import arm_geometry
from drake_flexloop.model.params import ControllerParams, check_C1, check_mu
from drake_flexloop.model.rig import Rig, build_rig
from drake_flexloop.model.task_space import task_space_model
from drake_flexloop.systems.scratch import scratch_value

__all__ = [
    "PassivityController_",
    "PassivityController",
    "FEEDFORWARDS",
    "REFERENCES",
    "passivity_controller_from_params",
]

#: Valid values of the ``feedforward`` parameter.
FEEDFORWARDS = ("paper", "full", "flexible")
#: Valid values of the ``reference`` parameter.
REFERENCES = ("rigid", "complete")

#: Input ports in declaration order, with sizes.
_INPUTS = (
    ("rho_mu", 3),  # m, m, rad: mu-tip pose of eq. (9)
    ("rho_mu_dot", 3),  # m/s, m/s, rad/s
    ("rho", 3),  # m, m, rad: payload pose (full feedforward only)
    ("rho_dot", 3),  # m/s, m/s, rad/s (full feedforward only)
    ("theta", 6),  # rad: measured joint angles
    ("rho_d", 3),  # m, m, rad
    ("rhodot_d", 3),  # m/s, m/s, rad/s
    ("rhoddot_d", 3),  # m/s^2, m/s^2, rad/s^2
)
#: Input ports of the complete reference and of the flexible feedforward, declared only when used.
_COMPLETE_INPUTS = (("rho_mud", 3), ("rhodot_mud", 3))  # m, m, rad and rates: the mu-tip reference
_FLEXIBLE_INPUTS = (("tau_hat_e", 3),)  # N, N, N m: the inverse torque beyond the rigid task-space model


def _check_spd(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a (3, 3) matrix of numbers, got {value!r}") from exc
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (3, 3) matrix, got shape {arr.shape}")
    if np.max(np.abs(arr - arr.T)) > 1e-12 * max(1.0, np.max(np.abs(arr))):
        raise ValueError(f"{name} must be symmetric (eqs. 53 and the filtered error ask {name} = {name}^T > 0)")
    if np.min(np.linalg.eigvalsh(arr)) <= 0.0:
        raise ValueError(f"{name} must be positive definite; valid: {name} = {name}^T > 0")
    return 0.5 * (arr + arr.T)


def _check_M_P(value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"M_P must be 3 positive numbers (kg, kg, kg m^2), got {value!r}") from exc
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(
            f"M_P = {value!r} is out of range; valid: 3 finite numbers > 0 (diag{{m_P, m_P, J_P}},"
            " kg, kg, kg m^2)"
        )
    return arr


def _pack_law_inputs(est, ref, rho, rho_mu, rho_dot, rho_mu_dot, rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud,
                     tau_hat_e, zero3):
    """The law signature's inputs (``control.laws``) into ``est`` = [rho, rho_mu, rho_dot, rho_mu_dot] (12) and
    ``ref`` = [rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud, tau_hat_e] (18): a missing rho or rho_dot is
    zero (unused by the paper's feedforward), a missing rho_mud, rhodot_mud is rho_d, rhodot_d (the rigid
    reference), a missing tau_hat_e zero (m, m, rad and their rates; N, N, N m)."""
    est[0:3] = zero3 if rho is None else rho
    est[3:6] = rho_mu
    est[6:9] = zero3 if rho_dot is None else rho_dot
    est[9:12] = rho_mu_dot
    ref[0:3] = rho_d
    ref[3:6] = rhodot_d
    ref[6:9] = rhoddot_d
    ref[9:12] = rho_d if rho_mud is None else rho_mud
    ref[12:15] = rhodot_d if rhodot_mud is None else rhodot_mud
    ref[15:18] = zero3 if tau_hat_e is None else tau_hat_e


@TemplateSystem.define("PassivityController_", T_list=[float, AutoDiffXd])
def PassivityController_(T):
    """The passivity-based controller of eq. (54), for scalar type T."""

    class Impl(LeafSystem_[T]):
        """Stateless controller of eq. (54) with load sharing (28).

        Input ports: ``rho_mu`` (3), ``rho_mu_dot`` (3), ``rho`` (3),
        ``rho_dot`` (3), ``theta`` (6), ``rho_d`` (3), ``rhodot_d`` (3),
        ``rhoddot_d`` (3) in m, rad and their rates; with ``reference =
        "complete"`` also ``rho_mud`` and ``rhodot_mud`` (3 each), and with the
        ``"flexible"`` feedforward ``tau_hat_e`` (3: N, N, N m). ``rho`` and
        ``rho_dot`` are read only by the ``"full"`` and ``"flexible"``
        feedforwards (with ``"paper"`` they may stay unconnected).

        Output ports: ``tau`` (6, N m, joints 1..6) and ``tau_hat`` (3: N, N,
        N m), both direct feedthrough.

        Parameters
        ----------
        rig : Rig
            The rig whose rigid arm Jacobians J_itheta(theta_i, 0) split the
            torques (28).
        C1 : float
            Load share of arm 1, in (0, 1); C2 = 1 - C1.
        mu : float
            The mu of the mu-tip (9), in [0, 1]. The controller does not use
            it (``rho_mu`` arrives as an input); stored for reporting.
        M_P : array_like (3,)
            diag{m_P, m_P, J_P}, kg, kg, kg m^2: the "paper" feedforward's
            mass matrix and the gain rule's (56).
        Lambda, K_d : array_like (3, 3), optional
            Symmetric positive-definite gains, 1/s and N s/m (N m s/rad for
            phi). Give both, or give ``Omega_c`` and ``zeta`` instead.
        Omega_c, zeta : float, optional
            Bandwidth (rad/s, > 0) and damping ratio (>= 1) for
            :func:`drake_flexloop.control.gains.gains_from_eq56`.
        feedforward : {"paper", "full", "flexible"}
            ``"paper"``: M_rhorho = M_P, C_rho = O; ``"full"``: eqs. (39), (45);
            ``"flexible"``: ``"full"`` plus ``tau_hat_e`` (module docstring).
        reference : {"rigid", "complete"}
            ``"rigid"``: rho_mud = rho_d, as in the paper's experiments;
            ``"complete"``: rho_mud, rhodot_mud from their ports. The
            ``"flexible"`` feedforward needs ``"complete"``.
        rig0 : Rig, optional
            The rigid rig (N = 0) of the ``"full"`` and ``"flexible"``
            feedforwards; default: built from ``rig.params``.
        """

        def _construct(
            self,
            rig: Rig,
            *,
            C1: float,
            mu: float,
            M_P,
            Lambda=None,
            K_d=None,
            Omega_c: float | None = None,
            zeta: float | None = None,
            feedforward: str = "paper",
            reference: str = "rigid",
            rig0: Rig | None = None,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(rig, Rig):
                raise ValueError(f"rig must be a drake_flexloop.model.rig.Rig, got {type(rig).__name__}")
            if feedforward not in FEEDFORWARDS:
                raise ValueError(
                    f"feedforward = {feedforward!r} is not a valid choice; valid: {', '.join(map(repr, FEEDFORWARDS))}"
                )
            if reference not in REFERENCES:
                raise ValueError(
                    f"reference = {reference!r} is not a valid choice; valid: {', '.join(map(repr, REFERENCES))}"
                )
            if feedforward == "flexible" and reference != "complete":
                raise ValueError("feedforward = 'flexible' needs reference = 'complete' (its rho_mud is the"
                                 " design plant's exact inverse); valid: reference = 'complete'")
            self._reference = reference
            self._C1 = check_C1(C1)
            self._mu = check_mu(mu)
            self._M_P = _check_M_P(M_P)
            by_gains = Lambda is not None or K_d is not None
            by_rule = Omega_c is not None or zeta is not None
            if by_gains == by_rule or (by_gains and (Lambda is None or K_d is None)) or (
                by_rule and (Omega_c is None or zeta is None)
            ):
                raise ValueError(
                    "give the gains either as Lambda and K_d (both) or as Omega_c and zeta (both, eq. 56)"
                )
            if by_rule:
                Lambda, K_d = gains_from_eq56(self._M_P, Omega_c, zeta)
            self._Lambda = _check_spd("Lambda", Lambda)
            self._K_d = _check_spd("K_d", K_d)
            self._Omega_c = None if Omega_c is None else float(Omega_c)
            self._zeta = None if zeta is None else float(zeta)
            self._feedforward = feedforward
            self._rig = rig
            self._rig0 = None
            if feedforward in ("full", "flexible"):
                self._rig0 = rig0 if rig0 is not None else build_rig(rig.params, modes_per_link=0)
                if not isinstance(self._rig0, Rig):
                    raise ValueError(f"rig0 must be a drake_flexloop.model.rig.Rig, got {type(self._rig0).__name__}")
            self._model0 = None if self._rig0 is None else task_space_model(self._rig0)
            self._geometry = arm_geometry(rig)
            #: The parameters of the law kernel (control.laws.passivity_law), the one source of eq. (54).
            self.law_parameters = passivity_law_parameters(
                self._geometry, feedforward=feedforward, C1=self._C1, M_P=self._M_P, Lambda=self._Lambda,
                K_d=self._K_d, rig0=self._rig0)
            self._law = passivity_law if T == float else generic(passivity_law)

            inputs = _INPUTS + (_COMPLETE_INPUTS if reference == "complete" else ()) + (
                _FLEXIBLE_INPUTS if feedforward == "flexible" else ())
            ports = {name: self.DeclareVectorInputPort(name, size) for name, size in inputs}
            self._ports = ports
            used = ["rho_mu", "rho_mu_dot", "theta", "rho_d", "rhodot_d", "rhoddot_d"]
            if feedforward in ("full", "flexible"):
                used += ["rho", "rho_dot"]
            used += [name for name, _ in inputs[len(_INPUTS):]]
            self._used = tuple(used)
            dtype = float if T == float else object
            # tau_hat does not depend on theta (direct feedthrough): the law once, on the signals without theta;
            # tau is its load sharing (28) at the measured theta
            self._tau_hat_cache = self.DeclareCacheEntry(
                "the law's tau_hat", ValueProducer(
                    allocate=lambda: scratch_value(out=9, est=12, ref=18, zeros=6, dtype=dtype),
                    calc=self._CalcLaw),
                prerequisites_of_calc={ports[n].ticket() for n in used if n != "theta"})
            self._tau_hat_port = self.DeclareVectorOutputPort(
                "tau_hat", 3, lambda c, o: o.SetFromVector(self._tau_hat_cache.Eval(c).out[0:3]),
                prerequisites_of_calc={self._tau_hat_cache.ticket()})
            self._tau_port = self.DeclareVectorOutputPort(
                "tau", 6, lambda c, o: o.SetFromVector(self.torques_of(
                    self._ports["theta"].Eval(c), self._tau_hat_cache.Eval(c).out[0:3])),
                prerequisites_of_calc={self._tau_hat_cache.ticket(), ports["theta"].ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._rig,
                C1=other._C1,
                mu=other._mu,
                M_P=other._M_P,
                Lambda=other._Lambda,
                K_d=other._K_d,
                feedforward=other._feedforward,
                reference=other._reference,
                rig0=other._rig0,
                converter=converter,
            )
            self._Omega_c = other._Omega_c
            self._zeta = other._zeta

        # ---- parameters, for reporting --------------------------------------

        @property
        def C1(self) -> float:
            """Load share of arm 1."""
            return self._C1

        @property
        def C2(self) -> float:
            """Load share of arm 2, 1 - C1."""
            return 1.0 - self._C1

        @property
        def mu(self) -> float:
            """mu of the mu-tip (9) this controller is meant for (not used in the law)."""
            return self._mu

        @property
        def M_P(self) -> np.ndarray:
            """diag{m_P, m_P, J_P}, (3,)."""
            return self._M_P.copy()

        @property
        def Lambda(self) -> np.ndarray:
            """Lambda, (3, 3), 1/s."""
            return self._Lambda.copy()

        @property
        def K_d(self) -> np.ndarray:
            """K_d, (3, 3)."""
            return self._K_d.copy()

        @property
        def feedforward(self) -> str:
            """'paper', 'full' or 'flexible'."""
            return self._feedforward

        @property
        def reference(self) -> str:
            """'rigid' (rho_mud = rho_d) or 'complete' (rho_mud, rhodot_mud from their ports)."""
            return self._reference

        # ---- the law ----------------------------------------------------------

        @property
        def law(self):
            """The law kernel, :func:`drake_flexloop.control.laws.passivity_law` (compiled): the compiled loop
            calls it with :attr:`law_parameters`."""
            return passivity_law

        def _CalcLaw(self, context, value):
            """[tau_hat, tau] (9) by the law kernel ``control.laws.passivity_law`` (compiled for floats, its
            generic form for AutoDiffXd) on the input ports."""
            v = value.get_mutable_value()
            ports = self._ports
            ev = {n: ports[n].Eval(context) for n in self._used if n != "theta"}
            est, ref, z = v.est, v.ref, v.zeros
            _pack_law_inputs(est, ref, ev.get("rho"), ev["rho_mu"], ev.get("rho_dot"), ev["rho_mu_dot"], ev["rho_d"],
                             ev["rhodot_d"], ev["rhoddot_d"], ev.get("rho_mud"), ev.get("rhodot_mud"),
                             ev.get("tau_hat_e"), z[:3])
            self._law(0.0, z, z, z, z, est, ref, self.law_parameters, z[:0], v.out)

        def tau_hat_of(self, rho_mu, rho_mu_dot, rho, rho_dot, rho_d, rhodot_d, rhoddot_d, rho_mud=None,
                       rhodot_mud=None, tau_hat_e=None, theta=None):
            """tau_hat of eq. (54) from its signals (arrays (3,) of T), by the law kernel.

            rho, rho_dot unused for 'paper'; ``rho_mud``, ``rhodot_mud`` replace
            ``rho_d``, ``rhodot_d`` in the errors with the complete reference;
            ``tau_hat_e`` is added with the flexible feedforward.
            """
            return self._law_of(rho_mu, rho_mu_dot, rho, rho_dot, rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud,
                                tau_hat_e, np.zeros(6) if theta is None else theta)[0:3]

        def _law_of(self, rho_mu, rho_mu_dot, rho, rho_dot, rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud,
                    tau_hat_e, theta):
            parts = [rho_mu, rho_mu_dot, rho, rho_dot, rho_d, rhodot_d, rhoddot_d, rho_mud, rhodot_mud, tau_hat_e,
                     theta]
            obj = any(p is not None and np.asarray(p).dtype == object for p in parts)
            dtype = object if obj else float
            est = np.empty(12, dtype=dtype)
            ref = np.empty(18, dtype=dtype)
            _pack_law_inputs(est, ref, rho, rho_mu, rho_dot, rho_mu_dot, rho_d, rhodot_d, rhoddot_d, rho_mud,
                             rhodot_mud, tau_hat_e, np.zeros(3))
            out = np.empty(9, dtype=dtype)
            law = generic(passivity_law) if obj else passivity_law
            z = np.zeros(6)
            law(0.0, np.asarray(theta, dtype=dtype), z, z, z, est, ref, self.law_parameters, z[:0], out)
            return out

        def torques_of(self, theta, tau_hat):
            """tau = [C1 J_1theta(theta_1), C2 J_2theta(theta_2)]^T tau_hat of eq. (28), (6,)."""
            return load_sharing_torques(self._rig, theta, tau_hat, C1=self._C1)

    return Impl


PassivityController = PassivityController_[None]


def passivity_controller_from_params(
    rig: Rig,
    controller: ControllerParams,
    *,
    mu: float,
    feedforward: str = "paper",
    reference: str = "rigid",
    rig0: Rig | None = None,
    C1: float | None = None,
):
    """A float :class:`PassivityController` from the model file's ``controller`` block.

    Gains by eq. (56) with ``controller.Omega_c`` and ``controller.zeta``
    (the feasible one, not ``zeta_paper``); ``C1`` defaults to
    ``controller.C1``. ``mu`` is the manoeuvre's (``controller.mu_line`` or
    ``controller.mu_circle``).
    """
    return PassivityController(
        rig,
        C1=controller.C1 if C1 is None else C1,
        mu=mu,
        M_P=controller.M_P,
        Omega_c=controller.Omega_c,
        zeta=controller.zeta,
        feedforward=feedforward,
        reference=reference,
        rig0=rig0,
    )
