"""Drake's linearisation of both plants, its positive-real verdicts, eq. (29) and the closed loop."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.primitives import Linearize

from drake_flexloop.analysis.analysis_diagram import (
    build_analysis_diagram,
    compare_with_modal,
    eq29_state_space,
    linearize_analysis,
    quiet_autodiff_pow,
)
from drake_flexloop.analysis.closed_loop import closed_loop, linearize_plant
from drake_flexloop.model.kinematics import UnreachablePoseError
from drake_flexloop.analysis.lti import StateSpace, minimal_realization
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.rig_variants import scale_payload
from drake_flexloop.analysis.hermitian_part import as_modal
from drake_flexloop.analysis.positive_real import passivity_index, positive_real_tests
from drake_flexloop.analysis.residue_test import residue_test
from drake_flexloop.analysis.passivity_maps import payload_only_coupling
from drake_flexloop.model.rig import build_rig

ALL_PR = {"residue": True, "kyp_lmi": True, "frequency_sweep": True, "passivity_index": True}


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


@pytest.fixture(scope="module")
def rig10(rig_params):
    return build_rig(rig_params, modes_per_link=10)


@pytest.fixture(scope="module")
def truth10(rig10):
    """The acceptance configuration: truth plant, reference pose, mu = 0.8, C1 = 0.5, 10 modes per link."""
    return linearize_analysis(rig10, "truth", mu=0.8, C1=0.5)


@pytest.mark.parametrize("plant", ["truth", "design"])
def test_collocated_output_positive_real(rig2, rig10, plant):
    """mu = 0 (joint-only output, collocated) is positive real on both plants by (a), (b) and (c)."""
    for rig in (rig2, rig10):
        rep = positive_real_tests(linearize_analysis(rig, plant, mu=0.0, C1=0.5).model)
        assert rep.verdicts == ALL_PR, (rig.N, rep.verdicts)
        assert rep.kyp.lmi_max_eig <= rep.kyp.lmi_tolerance


@pytest.mark.parametrize("mu", [0.8, 0.95])
def test_design_plant_positive_real(rig2, mu):
    """The design plant (nodal by construction, Lemma 1) is positive real at mu = 0.8 and 0.95."""
    rep = positive_real_tests(linearize_analysis(rig2, "design", mu=mu, C1=0.5).model)
    assert rep.verdicts == ALL_PR


def test_truth_plant_not_positive_real(truth10):
    """The truth plant at mu = 0.8 is not positive real: its residues are 10 % from Hermitian."""
    rt = residue_test(truth10.model)
    assert not rt.positive_real
    assert rt.lossless and rt.all_simple
    # measured 0.104 (mode 2, 5.35 Hz); six orders above the 1e-8 Hermitian tolerance
    assert 0.05 < rt.worst_asymmetry_rel < 0.2


def test_linearize_matches_eq29_truth(truth10):
    """Drake's poles agree with eq. (22) to 1e-6 relative and its residues with eq. (29) to 1e-4 of the largest."""
    cmp = compare_with_modal(truth10)
    assert cmp["n_modes_linearized"] == cmp["n_modes_modal"] == 40
    assert cmp["n_rigid_states"] == 3
    assert cmp["pole_max_rel_err"] < 1e-6
    assert cmp["residue_max_err_rel"] < 1e-4
    assert cmp["rigid_residue_max_err_rel"] < 1e-4
    # the reduction removed the three rigid positions and the six Baumgarte states, nothing else
    assert truth10.full.n_states == 92 and truth10.minimal.n_states == 83


def test_design_plant_has_lemma1_form(rig10):
    """The design plant's residues are (1 - mu) bhat bhat^T / 2: symmetric, the form of Lemma 1's proof."""
    lin = linearize_analysis(rig10, "design", mu=0.8, C1=0.5)
    cmp = compare_with_modal(lin)
    assert cmp["n_modes_linearized"] == 40
    assert cmp["pole_max_rel_err"] < 1e-6
    assert cmp["residue_max_err_rel"] < 1e-4
    assert cmp["residue_max_asymmetry_rel"] < 1e-8


def test_minimal_realization_keeps_G(rig2):
    """The minimal realisation has Drake's linearisation's transfer function (12 s-points)."""
    lin = linearize_analysis(rig2, "truth", mu=0.8, C1=0.5)
    s = np.concatenate([1j * np.logspace(0, 3, 6), 2.0 + 1j * np.logspace(0, 3, 6)])
    G_full = lin.full.evaluate(s)
    np.testing.assert_allclose(lin.minimal.evaluate(s), G_full, rtol=1e-8, atol=1e-10 * np.abs(G_full).max())


def test_eq29_realisation_matches_modal(rig2):
    """eq29_state_space realises ModalAnalysis.transfer_function (the modal route to G)."""
    ma = modal_analysis(rig2)
    s = 1j * np.array([1.0, 30.0, 200.0]) + 0.5
    np.testing.assert_allclose(eq29_state_space(ma, C1=0.5, mu=0.8).evaluate(s), ma.transfer_function(s, C1=0.5, mu=0.8), rtol=1e-10)


def test_zeta_s_equals_plant_damping_at_reference_pose(rig2):
    """zeta_s added to the linearised model gives the poles of the truth plant built with that modal damping."""
    z = 0.02
    model = linearize_analysis(rig2, "truth", mu=0.8, C1=0.5, zeta_s=z).model
    ad = build_analysis_diagram(rig2, "truth", mu=0.8, C1=0.5, plant_damping_ratio=z)
    d = ad.diagram
    with quiet_autodiff_pow():
        lin = Linearize(d, ad.context, input_port_index=d.GetInputPort("tau_hat").get_index(),
                        output_port_index=d.GetOutputPort("rho_mu_dot").get_index())
    ref = minimal_realization(StateSpace(lin.A(), lin.B(), lin.C(), lin.D()))
    p, q = np.sort_complex(model.poles()), np.sort_complex(ref.poles())
    np.testing.assert_allclose(p, q, rtol=1e-8, atol=1e-9)
    s = 1j * np.array([20.0, 28.2, 150.0])
    np.testing.assert_allclose(model.evaluate(s), ref.evaluate(s), rtol=1e-7)


def test_boundary_truth_plant_both_sides(rig2):
    """With zeta_s = 0.01, G - (nu - 1e-6) I passes every test and G - (nu + 1e-6) I fails every test."""
    real = as_modal(linearize_analysis(rig2, "truth", mu=0.8, C1=0.5, zeta_s=0.01).model)
    ix = passivity_index(real)
    assert ix.nu == pytest.approx(-0.02095, rel=1e-3)  # measured -0.0209479, mode 1 at 4.50 Hz
    assert ix.confirmed and abs(ix.lmi_gap) < 1e-9
    from drake_flexloop.analysis.lti import ModalRealization

    def shifted(nu):
        return ModalRealization(real.blocks, real.D - nu * np.eye(3))

    assert set(positive_real_tests(shifted(ix.nu - 1e-6)).verdicts.values()) == {True}
    assert set(positive_real_tests(shifted(ix.nu + 1e-6)).verdicts.values()) == {False}


def test_lemma3_large_payload_trend(rig_params):
    """Lemma 3: the asymmetry falls like 1/eps_P and the shortage like 1/eps_P^2; at eps_P = 1e4 all tests pass."""
    asym, nus = [], []
    for eps in (100.0, 1000.0):
        rig = build_rig(scale_payload(rig_params, eps), modes_per_link=2)
        asym.append(residue_test(linearize_analysis(rig, "truth", mu=0.8, C1=0.5).model).worst_asymmetry_rel)
        nus.append(passivity_index(linearize_analysis(rig, "truth", mu=0.8, C1=0.5, zeta_s=0.01).model).nu)
    assert asym[0] / asym[1] == pytest.approx(10.0, rel=0.02)  # measured 9.94
    assert nus[0] / nus[1] == pytest.approx(100.0, rel=0.05)  # measured 99.9
    rig = build_rig(scale_payload(rig_params, 1e4), modes_per_link=2)
    big = positive_real_tests(linearize_analysis(rig, "truth", mu=0.8, C1=0.5, zeta_s=0.01).model)
    rig1 = build_rig(rig_params, modes_per_link=2)
    small = positive_real_tests(linearize_analysis(rig1, "truth", mu=0.8, C1=0.5, zeta_s=0.01).model)
    assert big.verdicts == ALL_PR  # the shortage (~ -8e-10) is below every test's rounding threshold
    assert set(small.verdicts.values()) == {False}


def test_lemma3_exact_limit_modal(rig2):
    """Only payload inertia in M_zz,rr and M_zz,re: every mode has a payload node and eq. (29) is PR at mu = 0.8."""
    ma = modal_analysis(rig2)
    lim = payload_only_coupling(ma)
    assert lim.lemma2_residual < 1e-12
    assert np.max(np.abs(lim.rho_modes)) < 1e-12 * np.max(np.abs(lim.b_modes(C1=0.5)))
    assert positive_real_tests(eq29_state_space(lim, C1=0.5, mu=0.8)).verdicts == ALL_PR
    assert not residue_test(eq29_state_space(ma, C1=0.5, mu=0.8)).positive_real


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mu": 1.2, "C1": 0.5}, "mu"),
        ({"mu": -0.1, "C1": 0.5}, "mu"),
        ({"mu": 0.8, "C1": 0.0}, "C1"),
        ({"mu": 0.8, "C1": 1.0}, "C1"),
        ({"mu": 0.8, "C1": 0.5, "zeta_s": -0.01}, "zeta_s"),
    ],
)
def test_bad_parameters_raise(rig2, kwargs, match):
    """mu outside [0, 1], C1 outside (0, 1) and zeta_s < 0 raise a ValueError that names them."""
    with pytest.raises(ValueError, match=match):
        linearize_analysis(rig2, "truth", **kwargs)


def test_pose_outside_workspace_raises(rig2):
    """A payload pose neither arm reaches raises UnreachablePoseError."""
    with pytest.raises(UnreachablePoseError, match="unreachable"):
        linearize_analysis(rig2, "truth", mu=0.8, C1=0.5, rho=[1.5, 1.5, 0.0])


@pytest.mark.parametrize("plant", ["truth", "design"])
def test_closed_loop_whole_diagram_and_composition_agree(rig2, plant):
    """Linearize of the whole closed-loop diagram equals A_p + B_p K C_y, and mu = 0 is stable."""
    lp = linearize_plant(rig2, plant)
    r = closed_loop(lp, mu=0.0, C1=0.5, whole_diagram=True)
    assert r.cross_check["max_rel_diff"] < 1e-10
    assert r.stable and r.verdict == "stable"


def test_sampled_loop_converges_to_continuous(rig_params):
    """The sampled loop's slowest eigenvalue log(z)/T tends to the continuous one at first order in T.

    Hold, compute delay and differencing delay the loop by about 2T, so at
    T = 1 ms the rigid mode (|s| = 1.2 1/s) moves by ~|s| 2T relative; halving
    T halves the shift.
    """
    errs = []
    for T in (1e-3, 5e-4):
        params = dataclasses.replace(rig_params, sensors=dataclasses.replace(rig_params.sensors, sample_period=T))
        lp = linearize_plant(build_rig(params, modes_per_link=2), "truth")
        c = closed_loop(lp, mu=0.0, C1=0.5)
        d = closed_loop(lp, mu=0.0, C1=0.5, sampled=True)
        assert d.stable and d.sample_period == T
        sc = c.eigenvalues[np.argmax(c.eigenvalues.real)]
        zd = d.eigenvalues[np.argmax(np.abs(d.eigenvalues))]
        sd = np.log(zd) / T
        sd = sd if np.sign(sd.imag) == np.sign(sc.imag) else np.conj(sd)
        errs.append(abs(sd - sc) / abs(sc))
    assert errs[0] < 2 * 2e-3 * abs(sc)  # measured 1.4e-3
    assert errs[0] / errs[1] == pytest.approx(2.0, rel=0.1)


def test_gauge_estimator_destabilises_mu08_exact_mu_tip_does_not(rig2):
    """At mu = 0.8 the gauge fit (x^2, x^3 from 3 gauges) spills the second link mode into rho_mu: unstable;
    with the exact mu-tip of eqs. (7), (9) the same loop is stable (N = 2, zeta_s = 0.01)."""
    for plant in ("truth", "design"):
        lp = linearize_plant(rig2, plant)
        assert closed_loop(lp, mu=0.8, C1=0.5, zeta_s=0.01).verdict == "unstable"
        assert closed_loop(lp, mu=0.8, C1=0.5, zeta_s=0.01, estimator="exact").verdict == "stable"
