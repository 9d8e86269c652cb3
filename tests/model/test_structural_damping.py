"""Structural damping D_ee (docs/model.md section 11): the description in the model file and its matrix.

Every model is checked in the mass-normalised modes Phi of (K_ee, Mhat_ee) at the reference pose
(Phi^T Mhat Phi = 1, Phi^T K_ee Phi = diag(omega^2)): Phi^T D Phi must be diag(2 zeta_alpha omega_alpha)
with the zeta_alpha the description prescribes, in closed form.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from drake_flexloop.model.modal import (
    modal_analysis,
    modal_damping_matrix,
    modal_damping_ratios,
    structural_damping,
    structural_damping_matrix,
)
from drake_flexloop.model.params import StructuralDamping
from drake_flexloop.model.rig import build_rig
from drake_flexloop.model.rig_loading import DEFAULT_RIG_PATH, load_rig_from_string
from drake_flexloop.model.rig_validation import validate_rig

ALPHA = 3.0  # 1/s, mass-proportional Rayleigh coefficient
BETA = 4.0e-5  # s, stiffness-proportional Rayleigh coefficient
RATIOS = (0.005, 0.01, 0.02)  # per-mode ratios, lowest mode first


def _modal(rig, D):
    """(Phi^T D Phi, omega) in the mass-normalised elastic modes at the reference pose."""
    ma = modal_analysis(rig)
    Phi = ma.z_modes[3:]
    return Phi.T @ D @ Phi, ma.omega


def _assert_diagonal_with(P, expected_diag):
    scale = np.abs(expected_diag).max()
    np.testing.assert_allclose(np.diag(P), expected_diag, rtol=1e-9, atol=1e-12 * scale)
    off = P - np.diag(np.diag(P))
    assert np.abs(off).max() < 1e-9 * scale, np.abs(off).max()


@pytest.mark.parametrize("N", [2, 4])
def test_rayleigh_gives_each_mode_its_closed_form_ratio(rig_params, N):
    """D = alpha Mhat_ee + beta K_ee gives mode alpha zeta = (alpha/omega + beta omega)/2 and no coupling."""
    rig = build_rig(rig_params, modes_per_link=N)
    d = StructuralDamping(model="rayleigh", rayleigh_alpha=ALPHA, rayleigh_beta=BETA)
    D = structural_damping_matrix(rig, d)
    P, omega = _modal(rig, D)
    zeta = 0.5 * (ALPHA / omega + BETA * omega)  # closed form
    _assert_diagonal_with(P, 2.0 * zeta * omega)
    np.testing.assert_allclose(modal_damping_ratios(d, omega), zeta, rtol=1e-14)
    # the two terms separately: alpha only damps the low modes most, beta only the high ones
    np.testing.assert_allclose(np.diag(_modal(rig, structural_damping_matrix(
        rig, StructuralDamping(model="rayleigh", rayleigh_beta=BETA)))[0]), BETA * omega**2, rtol=1e-9)
    np.testing.assert_allclose(D, D.T, atol=1e-13 * np.abs(D).max())


@pytest.mark.parametrize("N", [1, 2, 4])
def test_per_mode_list_gives_exactly_the_listed_ratios(rig_params, N):
    """Mode k (lowest first) gets RATIOS[k]; the modes beyond the list take its last entry."""
    rig = build_rig(rig_params, modes_per_link=N)
    D = structural_damping_matrix(rig, StructuralDamping(model="per_mode", ratios=RATIOS))
    P, omega = _modal(rig, D)
    n = omega.size
    zeta = np.array([RATIOS[min(k, len(RATIOS) - 1)] for k in range(n)])
    _assert_diagonal_with(P, 2.0 * zeta * omega)
    np.testing.assert_allclose(np.diag(P) / (2 * omega), zeta, rtol=1e-9)


def test_constant_ratio_is_todays_matrix_bit_for_bit(rig_params):
    """model 'ratio' (and a float) gives exactly modal_damping_matrix, the older home; 'none' exact zeros."""
    rig = build_rig(rig_params, modes_per_link=3)
    old = modal_damping_matrix(rig, 0.02)
    assert np.array_equal(structural_damping_matrix(rig, StructuralDamping(model="ratio", ratio=0.02)), old)
    assert np.array_equal(structural_damping_matrix(rig, 0.02), old)
    P, omega = _modal(rig, old)
    _assert_diagonal_with(P, 2.0 * 0.02 * omega)
    for d in (StructuralDamping(), StructuralDamping(model="ratio", ratio=0.0), 0.0, None):
        D = structural_damping_matrix(rig, d)
        assert D.shape == (rig.n_e, rig.n_e) and not np.any(D)
    # per_mode with one entry is the constant ratio
    np.testing.assert_allclose(structural_damping_matrix(rig, StructuralDamping(model="per_mode", ratios=(0.02,))),
                               old, rtol=1e-12, atol=1e-15 * np.abs(old).max())
    # a rigid rig has no elastic coordinates
    rig0 = build_rig(rig_params, modes_per_link=0)
    assert structural_damping_matrix(rig0, StructuralDamping(model="rayleigh", rayleigh_alpha=1.0)).shape == (0, 0)


def test_default_rig_has_no_damping(rig_params):
    """models/testbed.yaml: damping.model none, modal_damping_ratio 0: D = 0 (the paper's model)."""
    assert rig_params.flexibility.damping == StructuralDamping()
    assert rig_params.flexibility.structural_damping().model == "none"
    rig = build_rig(rig_params, modes_per_link=2)
    assert not np.any(structural_damping_matrix(rig))


def _flex_yaml(block: str) -> str:
    """The model file with its flexibility section replaced by ``block`` (indented YAML lines)."""
    text = Path(DEFAULT_RIG_PATH).read_text(encoding="utf-8")
    start = text.index("flexibility:\n")
    end = text.index("\n\n", start)
    return text[:start] + "flexibility:\n" + block + text[end:]


_BASE = "  basis: clamped_free\n  modes_per_link: 2\n  analysis_modes_per_link: 10\n"


def test_model_file_loads_each_damping_model(rig_params):
    """Each model loads from YAML; an older file without `damping` still loads; modal_damping_ratio is 'ratio'."""
    p = load_rig_from_string(_flex_yaml(_BASE + "  damping: {model: rayleigh, rayleigh_alpha: 3.0, rayleigh_beta: 4.0e-5}\n"))
    assert p.flexibility.structural_damping() == StructuralDamping("rayleigh", rayleigh_alpha=3.0, rayleigh_beta=4.0e-5)
    p = load_rig_from_string(_flex_yaml(_BASE + "  damping: {model: per_mode, ratios: [0.005, 0.01]}\n"))
    assert p.flexibility.structural_damping().ratios == (0.005, 0.01)
    p = load_rig_from_string(_flex_yaml(_BASE + "  damping: {model: ratio, ratio: 0.01}\n"))
    assert p.flexibility.structural_damping() == StructuralDamping("ratio", ratio=0.01)
    old = load_rig_from_string(_flex_yaml(_BASE + "  modal_damping_ratio: 0.01\n"))
    assert old.flexibility.damping.model == "none"
    assert old.flexibility.structural_damping() == StructuralDamping("ratio", ratio=0.01)
    assert load_rig_from_string(_flex_yaml(_BASE)).flexibility.structural_damping().model == "none"
    # a copy made in code re-validates
    q = dataclasses.replace(rig_params, flexibility=dataclasses.replace(
        rig_params.flexibility, damping=StructuralDamping("per_mode", ratios=(0.01,))))
    assert validate_rig(q).flexibility.damping.ratios == (0.01,)


@pytest.mark.parametrize("damping, field", [
    ("{model: viscous}", "flexibility.damping.model"),
    ("{model: ratio, ratio: -0.01}", "flexibility.damping.ratio"),
    ("{model: rayleigh, rayleigh_alpha: -1.0}", "flexibility.damping.rayleigh_alpha"),
    ("{model: rayleigh, rayleigh_beta: '1e-5'}", "flexibility.damping.rayleigh_beta"),
    ("{model: per_mode, ratios: [0.01, -0.02]}", "flexibility.damping.ratios[1]"),
    ("{model: per_mode, ratios: []}", "flexibility.damping.ratios"),
    ("{model: per_mode}", "flexibility.damping.ratios"),
    ("{model: ratio, ratio: 0.01, rayleigh_beta: 1.0e-5}", "flexibility.damping.rayleigh_beta"),
    ("{model: none, ratio: 0.01}", "flexibility.damping.ratio"),
    ("{model: rayleigh, ratios: [0.01]}", "flexibility.damping.ratios"),
    ("{model: ratio, zeta: 0.01}", "flexibility.damping.zeta"),
])
def test_bad_damping_raises_naming_the_field(damping, field):
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        load_rig_from_string(_flex_yaml(_BASE + f"  damping: {damping}\n"))


def test_two_damping_settings_conflict():
    """modal_damping_ratio > 0 together with a damping model: refused, naming both fields."""
    with pytest.raises(ValueError, match="flexibility.modal_damping_ratio.*flexibility.damping.model"):
        load_rig_from_string(_flex_yaml(_BASE + "  modal_damping_ratio: 0.01\n  damping: {model: ratio, ratio: 0.02}\n"))


def test_plant_arguments_resolve_and_conflict():
    """structural_damping(damping, damping_ratio): the plants' two arguments, one at a time."""
    assert structural_damping(None, 0.0) == StructuralDamping()
    assert structural_damping(None, 0.03) == StructuralDamping("ratio", ratio=0.03)
    d = StructuralDamping("rayleigh", rayleigh_alpha=1.0)
    assert structural_damping(d) is d
    with pytest.raises(ValueError, match="damping_ratio"):
        structural_damping(d, 0.01)
    with pytest.raises(ValueError, match="damping_ratio"):
        structural_damping(None, -0.01)
    with pytest.raises(ValueError, match=r"damping.ratios\[0\]"):
        structural_damping(StructuralDamping("per_mode", ratios=(float("nan"),)))
    with pytest.raises(ValueError, match="damping.model"):
        structural_damping(StructuralDamping("modal"))
