"""LawController: a law kernel (control.laws) as a Drake system, for a law of one's own.

The same function the compiled loop calls (:mod:`drake_flexloop.control.laws`,
the signature ``law(t, theta, theta_dot, strain, strain_rate, est, ref,
params, state, out)``) evaluated on the diagram's signals: compiled for
floats, its generic form (:func:`drake_flexloop.model.kernels.generic`) for
AutoDiffXd, so a diagram with it can be linearised when the law keeps to the
kernel rules. ``build_scenario`` builds it for a scenario whose
``controller.law`` names a law; ``run_scenario`` then runs the compiled loop
with the same kernel.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_flexloop.control.laws import EST, REF
from drake_flexloop.model.kernels import generic, is_kernel
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.systems.scratch import scratch_value

__all__ = ["LawController_", "LawController"]

#: Input ports: the sensors' readings, the estimator's signals, the reference (m, rad, their rates; strain).
_READINGS = (("theta", 6), ("theta_dot", 6), ("strain", 6), ("strain_rate", 6))
_COMPLETE = ("rho_mud", "rhodot_mud", "tau_hat_e")


@TemplateSystem.define("LawController_", T_list=[float, AutoDiffXd])
def LawController_(T):
    """A law kernel as a controller, for scalar type T."""

    class Impl(LeafSystem_[T]):
        """Joint torques from a law kernel (module docstring).

        Input ports: ``theta``, ``theta_dot``, ``strain``, ``strain_rate`` (6 each: rad, rad/s, strain and
        its rate), ``rho``, ``rho_mu``, ``rho_dot``, ``rho_mu_dot`` (3 each, the estimator's), ``rho_d``,
        ``rhodot_d``, ``rhoddot_d`` (3 each), and with ``complete`` also ``rho_mud``, ``rhodot_mud`` and
        ``tau_hat_e`` (3 each; without, the law sees rho_mud = rho_d, rhodot_mud = rhodot_d, tau_hat_e = 0).
        Output ports: ``tau`` (6, N m) and ``tau_hat`` (3, N, N, N m; zero for a law without one).

        Parameters
        ----------
        law : kernel
            A numba-compiled function with the signature of :mod:`drake_flexloop.control.laws`.
        params : array_like, 1-d
            The law's parameters (floats).
        mu, C1 : float
            The mu-tip's and the load share the estimator uses (for reporting and the compiled loop's check).
        name : str
            The law's name in a run's summary (``module:function``).
        complete : bool
            Whether the complete reference's ports are declared.
        state_size : int
            Entries of the law's own state (``state``), 0 for none. It starts at zero and steps once per sample,
            at t_1, t_2, ... (a periodic discrete update of ``sample_period`` s): the law called then on the
            signals held since the last sample may change it in place. Every other call (the outputs) passes a
            copy.
        sample_period : float
            The sensors' sample period, s; needed with a state.
        """

        def _construct(self, law, params, *, mu: float, C1: float, name: str = "", complete: bool = False,
                       state_size: int = 0, sample_period: float | None = None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not is_kernel(law):
                raise ValueError(f"law {name or law!r} is not a compiled kernel (drake_flexloop.model.kernels.kernel "
                                 "or numba.njit)")
            self.law = law
            self.law_name = name or getattr(law, "__name__", "law")
            self.law_parameters = np.ascontiguousarray(params, dtype=float).ravel()
            self._mu = check_mu(mu)
            self._C1 = check_C1(C1)
            self._complete = bool(complete)
            if isinstance(state_size, bool) or not isinstance(state_size, (int, np.integer)) or state_size < 0:
                raise ValueError(f"state_size = {state_size!r} is out of range; valid: an integer >= 0")
            self.law_state_size = int(state_size)
            self._period = None if sample_period is None else float(sample_period)
            if self.law_state_size and not (self._period is not None and self._period > 0.0):
                raise ValueError(f"the law {self.law_name} has a state of its own ({self.law_state_size} entries), "
                                 "which steps once per sample: it needs the sampled sensors' sample_period > 0 s")
            self._kernel = law if T == float else generic(law)
            sizes = dict(_READINGS)
            sizes.update({name: 3 for name in EST})
            sizes.update({name: 3 for name in REF if self._complete or name not in _COMPLETE})
            self._ports = {name: self.DeclareVectorInputPort(name, n) for name, n in sizes.items()}
            dtype = float if T == float else object
            n_z = self.law_state_size
            self._z_index = self.DeclareDiscreteState(n_z) if n_z else None
            if n_z:
                self.DeclarePeriodicDiscreteUpdateEvent(self._period, self._period, self._StepState)
            self._cache = self.DeclareCacheEntry(
                "the law's [tau_hat, tau]",
                ValueProducer(allocate=lambda: scratch_value(out=9, est=12, ref=18, state=n_z, dtype=dtype),
                              calc=self._CalcLaw),
                prerequisites_of_calc={p.ticket() for p in self._ports.values()} | {self.time_ticket(),
                                                                                    self.xd_ticket()})
            at = {self._cache.ticket()}
            self.DeclareVectorOutputPort("tau", 6, lambda c, o: o.SetFromVector(self._cache.Eval(c).out[3:9]),
                                         prerequisites_of_calc=at)
            self.DeclareVectorOutputPort("tau_hat", 3, lambda c, o: o.SetFromVector(self._cache.Eval(c).out[0:3]),
                                         prerequisites_of_calc=at)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.law, other.law_parameters, mu=other._mu, C1=other._C1, name=other.law_name,
                            complete=other._complete, state_size=other.law_state_size, sample_period=other._period,
                            converter=converter)

        def _CalcLaw(self, context, value):
            v = value.get_mutable_value()
            if self._z_index is not None:  # a copy: the outputs do not step the law's state
                v.state[:] = context.get_discrete_state(self._z_index).get_value()
            self._evaluate(context, v)

        def _StepState(self, context, discrete_state):
            """At each sample after the first: the law on the signals held since the last one, its state advancing."""
            dtype = float if T == float else object
            scratch = SimpleNamespace(out=np.full(9, 0.0, dtype=dtype), est=np.full(12, 0.0, dtype=dtype),
                                      ref=np.full(18, 0.0, dtype=dtype),
                                      state=np.array(context.get_discrete_state(self._z_index).get_value(),
                                                     dtype=dtype))
            self._evaluate(context, scratch)
            discrete_state.get_mutable_vector(self._z_index).SetFromVector(scratch.state)

        def _evaluate(self, context, v):
            p = self._ports
            ev = {name: port.Eval(context) for name, port in p.items()}
            for name, sl in EST.items():
                v.est[sl] = ev[name]
            for name, sl in REF.items():
                if name in ev:
                    v.ref[sl] = ev[name]
            if not self._complete:
                v.ref[REF["rho_mud"]] = ev["rho_d"]
                v.ref[REF["rhodot_mud"]] = ev["rhodot_d"]
                v.ref[REF["tau_hat_e"]] = 0.0
            v.out[:] = 0.0
            self._kernel(float(context.get_time()), ev["theta"], ev["theta_dot"], ev["strain"], ev["strain_rate"],
                         v.est, v.ref, self.law_parameters, v.state, v.out)

        @property
        def mu(self) -> float:
            """mu of the mu-tip (9) the estimator uses."""
            return self._mu

        @property
        def C1(self) -> float:
            """The load share C1."""
            return self._C1

    return Impl


LawController = LawController_[None]
