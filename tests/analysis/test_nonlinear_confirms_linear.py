"""A nonlinear simulation of the closed loop confirms the linearised closed-loop verdict, both ways.

The case of docs/design.md: 2 clamped-free modes per link, ideal sensors, the truth plant, mu = 0.8,
C1 = 0.5. The strain-gauge mu-tip estimator misreads the second mode (measurement spillover) and the
linear analysis calls the loop unstable; the exact mu-tip (from the plant's own q_e) is stable. Each
verdict is checked by simulating the nonlinear diagram (float, the compiled truth-plant kernel, not
the AutoDiff path that Linearize uses) from rest plus a small multiple of one eigenvector, and
measuring the growth rate of that mode's amplitude.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import InputPortSelection, OutputPortSelection
from pydrake.systems.primitives import Linearize

from drake_flexloop.analysis.analysis_diagram import quiet_autodiff_pow
from drake_flexloop.analysis.closed_loop import build_closed_loop_diagram, closed_loop, linearize_plant
from drake_flexloop.model.rig import build_rig

MU, C1 = 0.8, 0.5
T_RUN = 0.2  # s; the unstable mode grows by e^(17.8 T) ~ 35 in that time
AMPLITUDE = 1e-6  # m, largest modal coordinate of the initial perturbation


@pytest.fixture(scope="module")
def case(rig_params):
    rig = build_rig(rig_params, modes_per_link=2, basis="clamped_free")
    return rig, linearize_plant(rig, "truth")


@pytest.fixture(scope="module")
def gauge_mode(case):
    return _whole_loop_mode(case[0], "gauges")


def _whole_loop_mode(rig, estimator, near=None):
    """The nonlinear closed loop at rest and one eigenpair of its linearisation (rightmost, or nearest ``near``)."""
    d, ctx, _ = build_closed_loop_diagram(rig, "truth", mu=MU, C1=C1, estimator=estimator)
    with quiet_autodiff_pow():
        lin = Linearize(d, ctx, input_port_index=InputPortSelection.kNoInput,
                        output_port_index=OutputPortSelection.kNoOutput, equilibrium_check_tolerance=1e-8)
    lam, V = np.linalg.eig(lin.A())
    k = int(np.argmax(lam.real)) if near is None else int(np.argmin(np.abs(lam - near)))
    w = np.linalg.inv(V)[k]  # left eigenvector: w^H x extracts the mode's amplitude
    return d, ctx, lam[k], V[:, k], w


def _measured_rate(rig, d, ctx, v, w):
    """Simulate from rest + eps Re(v) and fit log|w (x - xbar)| against t: the mode's growth rate (1/s)."""
    xbar = ctx.get_continuous_state_vector().CopyToVector()
    eps = AMPLITUDE / np.abs(v[6:rig.n]).max()
    sim = Simulator(d, ctx)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-8, max_step_size=1e-3), sim)
    ctx.SetTime(0.0)
    ctx.SetContinuousState(xbar + eps * np.real(v))
    ts = np.linspace(0.0, T_RUN, 7)
    amp = []
    for t in ts:
        sim.AdvanceTo(t)
        amp.append(abs(w @ (ctx.get_continuous_state_vector().CopyToVector() - xbar)))
    # Re(v) = (v + conj v) / 2 excites this mode and its conjugate only, so |w (x - xbar)| = eps/2 e^(Re lam t)
    # exactly for the linear system: no oscillation to average out.
    return float(np.polyfit(ts, np.log(amp), 1)[0]), amp


def test_gauge_estimator_loop_grows_as_the_linear_analysis_predicts(case, gauge_mode):
    """With the gauge estimator at mu = 0.8 the linear verdict is unstable, and the nonlinear run grows at its rate."""
    rig, lp = case
    res = closed_loop(lp, mu=MU, C1=C1, estimator="gauges")
    assert res.verdict == "unstable" and res.max_real > 1.0, (res.verdict, res.max_real)
    d, ctx, lam, v, w = gauge_mode
    # the whole-diagram linearisation has the same rightmost eigenvalue as A_p + B_p K C_y
    np.testing.assert_allclose(lam.real, res.max_real, rtol=1e-6)
    rate, amp = _measured_rate(rig, d, ctx, v, w)
    assert amp[-1] > 10 * amp[0]  # it diverges
    # nonlinear terms are O(amplitude) <= 1e-3 relative over the run and the integrator's error
    # is 1e-8: the fitted rate must be the linear one to 1 %
    assert abs(rate - lam.real) < 0.01 * abs(lam.real), (rate, lam)


def test_exact_mu_tip_loop_stays_bounded_as_the_linear_analysis_predicts(case, gauge_mode):
    """With the exact mu-tip at mu = 0.8 the linear verdict is stable, and the spillover mode decays nonlinearly too."""
    rig, lp = case
    res = closed_loop(lp, mu=MU, C1=C1, estimator="exact")
    assert res.verdict == "stable" and res.max_real < 0, (res.verdict, res.max_real)
    lam_g = gauge_mode[2]
    d, ctx, lam, v, w = _whole_loop_mode(rig, "exact", near=lam_g)
    assert abs(lam.imag - lam_g.imag) < 0.05 * abs(lam_g.imag)  # the same mode, near 29 Hz
    assert np.min(np.abs(res.eigenvalues - lam)) < 1e-6 * abs(lam)
    rate, amp = _measured_rate(rig, d, ctx, v, w)
    assert amp[-1] < amp[0]  # bounded: it decays
    assert abs(rate - lam.real) < 0.01 * abs(lam.real), (rate, lam)
