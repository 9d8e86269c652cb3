"""Tests of drake_flexloop.systems.trajectory_source: the fitted desired trajectory as a Drake system."""

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractValue

from drake_flexloop.model.rig import build_rig
from drake_flexloop.systems.trajectory_source import TrajectorySource, knot_times, quintic_hermite
from drake_flexloop.control.trajectories import manoeuvre_from_params

PORTS = ("rho_d", "rhodot_d", "rhoddot_d")


@pytest.fixture(scope="module")
def rig0(rig_params):
    return build_rig(rig_params, modes_per_link=0)


def _play(source, ts):
    ctx = source.CreateDefaultContext()
    out = np.empty((3, ts.size, 3))
    ports = [source.GetOutputPort(n) for n in PORTS]
    for k, t in enumerate(ts):
        ctx.SetTime(t)
        for j, p in enumerate(ports):
            out[j, k] = p.Eval(ctx)
    return out


@pytest.mark.parametrize("name", ["line", "circle"])
def test_source_reproduces_the_manoeuvre(rig0, rig_params, name):
    """On a 1 ms grid (and beyond both ends) the outputs equal the analytic manoeuvre to the stated error.

    Quintic Hermite at 10 ms knots: measured 1e-14 m, 4e-12 m/s, 3e-9 m/s^2
    (rad and rad/s for phi); the bounds leave a factor of 30 or more.
    """
    m = manoeuvre_from_params(rig0, rig_params.trajectories, name)
    src = TrajectorySource(m)
    assert src.num_input_ports() == 0
    assert [src.get_output_port(i).get_name() for i in range(3)] == list(PORTS)
    ts = np.arange(-0.2, m.duration + 0.2, 1e-3)
    out = _play(src, ts)
    ref = m.eval(ts)
    for j, tol in enumerate((1e-12, 1e-10, 1e-7)):
        assert np.abs(out[j] - ref[j]).max() < tol, PORTS[j]


def test_knots_include_the_phase_switches(rig0, rig_params):
    """The circle's knots include T and 4T (where the third derivative jumps) and both ends."""
    m = manoeuvre_from_params(rig0, rig_params.trajectories, "circle")
    T = rig_params.trajectories.circle.period
    k = knot_times(m, 0.013)
    for t in (0.0, T, 4 * T, 5 * T):
        assert np.min(np.abs(k - t)) < 1e-12
    assert np.diff(k).max() <= 0.013 + 1e-12


def test_quintic_hermite_matches_its_data_and_polynomials():
    """The fit interpolates values, rates and accelerations at the knots and reproduces a quintic exactly."""
    t = np.array([0.0, 0.3, 0.7, 1.0])
    c = np.array([0.2, -1.0, 0.5, 2.0, -3.0, 1.5])
    f = lambda s, d: np.polynomial.polynomial.polyval(s, np.polynomial.polynomial.polyder(c, d))  # noqa: E731
    pp = quintic_hermite(t, *(f(t, d)[:, None] for d in range(3)))
    s = np.linspace(0.0, 1.0, 57)
    for d in range(3):
        got = np.array([pp.EvalDerivative(x, d)[0, 0] for x in s])
        np.testing.assert_allclose(got, f(s, d), atol=1e-11)


def test_bad_arguments_raise(rig0, rig_params):
    """A non-manoeuvre or a non-positive knot spacing raises ValueError."""
    m = manoeuvre_from_params(rig0, rig_params.trajectories, "line")
    with pytest.raises(ValueError, match="spacing"):
        TrajectorySource(m, knot_spacing=0.0)
    with pytest.raises(ValueError, match="Manoeuvre"):
        TrajectorySource("line")


def test_source_converts_to_autodiff(rig0, rig_params):
    """The Diagram converts to AutoDiffXd (so a closed loop containing it can be linearised)."""
    m = manoeuvre_from_params(rig0, rig_params.trajectories, "line")
    ad = TrajectorySource(m).ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ctx.SetTime(1.0)
    v = ExtractValue(ad.GetOutputPort("rho_d").Eval(ctx))[:, 0]
    np.testing.assert_allclose(v, m.eval(1.0)[0], atol=1e-12)
