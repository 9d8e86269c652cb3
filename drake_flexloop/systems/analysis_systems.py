"""MuTipRate and LoadSharing: the two maps that turn a plant into G(s) of eq. (29).

The passivity analysis of Section 3 looks at the plant from the control
input ``tau_hat`` (3) of the load-sharing law (28) to the mu-tip rate
``rho_mu_dot`` (3) of eq. (7). These two stateless, scalar-convertible
systems sit on either side of a plant (the truth plant or the design plant,
both with ports ``theta``, ``theta_dot``, ``q_e``, ``q_e_dot`` and ``tau``):

* :class:`LoadSharing`: ``tau = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat``
  (28), with the rigid arm Jacobians at the plant's joint angles;
* :class:`MuTipRate`: ``rho_mu_dot = C1 [J_1theta theta_1_dot + mu J_1e q_1e_dot]
  + C2 [J_2theta theta_2_dot + mu J_2e q_2e_dot]`` (7), with the Jacobians of
  eq. (6) at the plant's current ``q = [theta, q_e]``.

Unlike :class:`~drake_flexloop.systems.mu_tip_estimator.MuTipEstimator`
(which reconstructs the deflections from six strain gauges, as the rig
does), :class:`MuTipRate` reads the plant's exact elastic coordinates: it
is the output of the paper's analysis, not of the rig's sensors.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.control.load_sharing import load_sharing_torques
from drake_flexloop.control.mu_tip import mu_tip_blend, mu_tip_rate
from drake_flexloop.model.kinematics import arm_kinematics
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.rig import Rig

__all__ = ["MuTipRate_", "MuTipRate", "MuTipExact_", "MuTipExact", "LoadSharing_", "LoadSharing"]


@TemplateSystem.define("MuTipRate_", T_list=[float, AutoDiffXd])
def MuTipRate_(T):
    """The mu-tip rate of eq. (7) from the plant's coordinates and rates."""

    class Impl(LeafSystem_[T]):
        """rho_mu_dot of eq. (7), stateless.

        Inputs ``theta`` (6, rad), ``theta_dot`` (6, rad/s), ``q_e`` (4N) and
        ``q_e_dot`` (4N, link order B1, B2, B4, B5). Output ``rho_mu_dot``
        (3: m/s, m/s, rad/s), direct feedthrough from all four inputs.

        Parameters
        ----------
        rig : Rig
        mu : float
            In [0, 1]: 0 gives the joint-only output ``C1 J_1theta theta_1_dot +
            C2 J_2theta theta_2_dot``, 1 the payload rate ``rho_dot``.
        C1 : float
            Load share of arm 1, in (0, 1); C2 = 1 - C1.
        """

        def _construct(self, rig: Rig, *, mu: float, C1: float, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._rig = rig
            self._mu = check_mu(mu)
            self._C1 = check_C1(C1)
            n_e = rig.n_e
            self._theta_port = self.DeclareVectorInputPort("theta", 6)
            self._theta_dot_port = self.DeclareVectorInputPort("theta_dot", 6)
            self._q_e_port = self.DeclareVectorInputPort("q_e", n_e)
            self._q_e_dot_port = self.DeclareVectorInputPort("q_e_dot", n_e)
            deps = {p.ticket() for p in (self._theta_port, self._theta_dot_port, self._q_e_port, self._q_e_dot_port)}
            self._out = self.DeclareVectorOutputPort("rho_mu_dot", 3, self.CalcRhoMuDot, prerequisites_of_calc=deps)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, mu=other._mu, C1=other._C1, converter=converter)

        @property
        def mu(self) -> float:
            """mu of eq. (7)."""
            return self._mu

        @property
        def C1(self) -> float:
            """Load share of arm 1."""
            return self._C1

        def rho_mu_dot_of(self, theta, theta_dot, q_e, q_e_dot):
            """Eq. (7) for arrays of T: (3,)."""
            return mu_tip_rate(self._rig, np.concatenate([theta, q_e]), np.concatenate([theta_dot, q_e_dot]),
                               mu=self._mu, C1=self._C1)

        def CalcRhoMuDot(self, context, output: BasicVector_[T]):
            output.SetFromVector(
                self.rho_mu_dot_of(
                    self._theta_port.Eval(context),
                    self._theta_dot_port.Eval(context),
                    self._q_e_port.Eval(context),
                    self._q_e_dot_port.Eval(context),
                )
            )

    return Impl


MuTipRate = MuTipRate_[None]


@TemplateSystem.define("LoadSharing_", T_list=[float, AutoDiffXd])
def LoadSharing_(T):
    """The load-sharing input map of eq. (28)."""

    class Impl(LeafSystem_[T]):
        """tau = [C1 J_1theta(theta_1)  C2 J_2theta(theta_2)]^T tau_hat (28), stateless.

        Inputs ``tau_hat`` (3: N, N, N m) and ``theta`` (6, rad: the plant's
        joint angles; the Jacobians are the rigid ones, links undeformed, as
        in the controller of eq. 54). Output ``tau`` (6, N m), direct
        feedthrough from both inputs.

        Parameters
        ----------
        rig : Rig
        C1 : float
            Load share of arm 1, in (0, 1); C2 = 1 - C1.
        """

        def _construct(self, rig: Rig, *, C1: float, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._rig = rig
            self._C1 = check_C1(C1)
            self._tau_hat_port = self.DeclareVectorInputPort("tau_hat", 3)
            self._theta_port = self.DeclareVectorInputPort("theta", 6)
            deps = {self._tau_hat_port.ticket(), self._theta_port.ticket()}
            self._tau_port = self.DeclareVectorOutputPort("tau", 6, self.CalcTorque, prerequisites_of_calc=deps)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, C1=other._C1, converter=converter)

        @property
        def C1(self) -> float:
            """Load share of arm 1."""
            return self._C1

        def torques_of(self, theta, tau_hat):
            """Eq. (28) for arrays of T: (6,)."""
            return load_sharing_torques(self._rig, theta, tau_hat, C1=self._C1)

        def CalcTorque(self, context, output: BasicVector_[T]):
            output.SetFromVector(self.torques_of(self._theta_port.Eval(context), self._tau_hat_port.Eval(context)))

    return Impl


LoadSharing = LoadSharing_[None]


@TemplateSystem.define("MuTipExact_", T_list=[float, AutoDiffXd])
def MuTipExact_(T):
    """The controller's signals from the plant's exact coordinates (no gauges)."""

    class Impl(LeafSystem_[T]):
        """rho, rho_dot, rho_mu (9) and rho_mu_dot (7) from the plant's exact coordinates, stateless.

        A drop-in replacement for IdealSensors + MuTipEstimator that removes
        the gauge fit: ``rho = F_1(theta_1, q_1e)`` and ``rho_dot = J_1theta
        theta_1_dot + J_1e q_1e_dot`` (eq. 6), ``rho_mu = mu rho + (1 - mu)
        [C1 F_1(theta_1, 0) + C2 F_2(theta_2, 0)]`` (9) and ``rho_mu_dot`` of
        eq. (7). Inputs ``theta``, ``theta_dot``, ``q_e``, ``q_e_dot``; outputs
        ``rho``, ``rho_dot``, ``rho_mu``, ``rho_mu_dot`` (3 each), direct
        feedthrough. Used to tell the plant's passivity from the estimator's
        effect in the closed-loop analysis.
        """

        def _construct(self, rig: Rig, *, mu: float, C1: float, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._rig = rig
            self._mu = check_mu(mu)
            self._C1 = check_C1(C1)
            n_e = rig.n_e
            ports = [self.DeclareVectorInputPort(name, k)
                     for name, k in (("theta", 6), ("theta_dot", 6), ("q_e", n_e), ("q_e_dot", n_e))]
            self._ports = ports
            # one cache entry computes the four signals once per input change
            self._cache = self.DeclareCacheEntry(
                "mu-tip signals",
                ValueProducer(allocate=lambda: AbstractValue.Make(()), calc=self._CalcSignals),
                prerequisites_of_calc={p.ticket() for p in ports},
            )
            deps = {self._cache.ticket()}
            for i, name in enumerate(("rho", "rho_dot", "rho_mu", "rho_mu_dot")):
                self.DeclareVectorOutputPort(
                    name, 3, lambda c, o, i=i: o.SetFromVector(self._cache.Eval(c)[i]), prerequisites_of_calc=deps
                )

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._rig, mu=other._mu, C1=other._C1, converter=converter)

        def _CalcSignals(self, context, value):
            value.set_value(self._signals(context))

        def _signals(self, context):
            rig = self._rig
            theta, theta_dot, q_e, q_e_dot = (p.Eval(context) for p in self._ports)
            q = np.concatenate([theta, q_e])
            ak = arm_kinematics(rig, q)
            rho = ak.rho1
            qd = np.concatenate([theta_dot, q_e_dot])
            rho_dot = ak.J1[:, rig.keep] @ qd
            q0 = np.concatenate([theta, np.zeros(rig.n_e, dtype=q.dtype)])
            ak0 = arm_kinematics(rig, q0)
            C1, mu = self._C1, self._mu
            rho_mu = mu_tip_blend(rho, ak0.rho1, ak0.rho2, mu=mu, C1=C1)  # eq. (9)
            return rho, rho_dot, rho_mu, mu_tip_rate(rig, q, qd, mu=mu, C1=C1, kinematics=ak)  # eq. (7)

    return Impl


MuTipExact = MuTipExact_[None]
