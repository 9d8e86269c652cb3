"""One point of a sweep (drake_flexloop.sweeps.points): the two routes to G(s) agree, closed-loop rows agree
with their verdicts, a Monte Carlo row's errors are the plant's alone, and its figure draws from the rows."""

import numpy as np
import pandas as pd
import pytest

from drake_flexloop.sweeps.points import compute_point


@pytest.mark.parametrize("pose, mu, C1", [((-0.3, 0.8, 0.0), 0.8, 0.5), ((-0.5, 0.6, 0.1), 0.3, 0.25)])
def test_modal_and_linearised_G_give_the_same_index(pose, mu, C1):
    """Two independent routes to G(s) of eq. (29): Drake's Linearize of the analysis diagram (reduced) and the
    modal formula from the eigenproblem (22). Their passivity indices, frequencies and residue asymmetries
    agree. Bound: the linearisation matches eq. (29) to ~1e-10 relative in poles and residues
    (docs/passivity.md); nu is a smooth function of them near a simple minimum, so 1e-7 relative holds with
    a margin of a thousand."""
    base = dict(modes_per_link=2, x=pose[0], y=pose[1], phi=pose[2], mu=mu, C1=C1, zeta_s=0.01,
                confirm="hamiltonian")
    lin = compute_point("passivity", dict(base, method="linearize"))
    mod = compute_point("passivity", dict(base, method="modal"))
    assert lin["status"] == mod["status"] == "ok"
    np.testing.assert_allclose(mod["nu"], lin["nu"], rtol=1e-7)
    np.testing.assert_allclose(mod["nu_frequency_hz"], lin["nu_frequency_hz"], rtol=1e-7)
    np.testing.assert_allclose(mod["asymmetry"], lin["asymmetry"], rtol=1e-6)
    np.testing.assert_allclose(mod["first_frequency_hz"], lin["first_frequency_hz"], rtol=1e-9)


def test_closed_loop_rows_hold_their_verdicts():
    """The undamped truth plant with the gauge fit at mu = 0.8, N = 2, is unstable (tests/analysis/
    test_passivity_maps.py), continuous and sampled; the row's verdict, stability and growth say the same, and
    the sampled row's max |z| exceeds 1."""
    base = dict(modes_per_link=2, plant="truth", zeta_s=0.0, estimator="gauges", mu=0.8, C1=0.5)
    cont = compute_point("closed_loop", dict(base, sampled=False))
    samp = compute_point("closed_loop", dict(base, sampled=True))
    assert cont["status"] == samp["status"] == "ok"
    assert cont["verdict"] == "unstable" and not cont["stable"] and cont["max_real"] > 0
    assert samp["verdict"] == "unstable" and samp["max_modulus"] > 1.0
    assert 0.0 <= cont["largest_stable_mu"] < 0.8 and cont["rightmost_frequency_hz"] > 0


def test_parameter_errors_are_the_plants_alone():
    """payload_scale and EI_scale change the plant's rig, not the controller's M_P (the gains of eq. 56 and
    the feedforward keep the nominal payload): a Monte Carlo of parameter errors is one of model errors."""
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import scenario_rig
    from drake_flexloop.sweeps.points import _adjusted

    sc = load_scenario("x_translation_c050")
    nominal = scenario_rig(sc)
    drawn = scenario_rig(sc, lambda p: _adjusted(p, {"payload_scale": 1.05, "EI_scale": 0.95}))
    assert drawn.params.payload.mass == pytest.approx(1.05 * nominal.params.payload.mass, rel=1e-15)
    np.testing.assert_array_equal(drawn.params.controller.M_P, nominal.params.controller.M_P)
    # the links' stiffness is EI times the shape functions' curvature integrals: 0.95 of the nominal
    np.testing.assert_allclose(drawn.K_ee, 0.95 * nominal.K_ee, rtol=1e-12, atol=1e-12 * abs(nominal.K_ee).max())


def test_a_monte_carlo_row_and_its_figure():
    """Two short runs of L1 with parameter errors and nu: rows with the run's errors and a finite nu, and the
    Monte Carlo figure draws from them."""
    from drake_flexloop.plots.sweep_figures import monte_carlo_figure

    rows = [compute_point("simulate", dict(scenario="x_translation_c050", plant="truth", duration=0.05, seed=s,
                                           payload_scale=f, EI_scale=2.0 - f, nu_zeta_s=0.01))
            for s, f in ((1, 0.96), (2, 1.04))]
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["rms_error_m"] >= 0 and np.isfinite(r["nu"]) and r["nu"] < 0
    assert rows[0]["nu"] != rows[1]["nu"]  # the drawn plants differ
    assert monte_carlo_figure(pd.DataFrame.from_records(rows)).axes


def test_a_pose_component_not_given_is_the_reference_poses():
    """A closed-loop point with y alone is at [x_ref, y, phi_ref]: different y, different loop (the payload's
    position moves the modes); no y at all is the reference pose [-0.3, 0.8, 0] of Table 3."""
    base = dict(modes_per_link=1, plant="truth", zeta_s=0.01, sampled=False, estimator="exact", mu=0.8, C1=0.5)
    low, high = (compute_point("closed_loop", dict(base, y=y)) for y in (0.6, 0.85))
    ref, ref_explicit = compute_point("closed_loop", base), compute_point("closed_loop", dict(base, x=-0.3, y=0.8,
                                                                                             phi=0.0))
    assert low["status"] == high["status"] == "ok" and low["max_real"] != high["max_real"]
    assert ref["max_real"] == ref_explicit["max_real"]


def test_a_simulate_point_passes_its_reference_on():
    """reference reaches the scenario: settled with the paper's feedforward is refused (a failed row naming
    controller.reference); the static reference with full runs, its row reports no residual vibration for a
    0.1 s run (the move has not ended)."""
    from drake_flexloop.sweeps.points import compute_point

    base = {"scenario": "x_translation_c050", "plant": "design", "sensors": "ideal", "duration": 0.1}
    bad = compute_point("simulate", dict(base, feedforward="paper", reference="settled"))
    assert bad["status"] == "failed" and "controller.reference" in bad["error"]
    row = compute_point("simulate", dict(base, feedforward="full", reference="static"))
    assert row["status"] == "ok" and row["residual_tip_rms_m"] is None and row["rms_error_m"] >= 0.0
