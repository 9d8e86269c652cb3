"""The rig-realism study's building blocks (analysis/rig_realism.py)."""

import numpy as np
import pytest

from drake_flexloop.analysis import rig_realism as rr
from drake_flexloop.model.params import load_rig


def test_rig_set_on_the_paper_rig_is_the_rig_file():
    """The paper's rig with the pieces of RIG_SET on is models/rig.yaml, field for field (one home: that file)."""
    assert rr.rig_params_of(rr.paper_params(), rr.RIG_SET) == rr.rig_file_params()
    assert rr.paper_params() == load_rig()


def test_pieces_set_the_model_fields_they_name():
    """Each piece sets its fields and nothing else; the encoder resolution is separate; an unknown name is refused."""
    p0 = load_rig()
    p = rr.rig_params_of(p0, ("damping", "amplifier", "strain_rate_filter"), encoder_counts=16384)
    d = p.flexibility.structural_damping()
    assert (d.model, d.ratio) == ("ratio", 0.01)
    assert (p.sensors.gauge_filter_cutoff, p.sensors.gauge_filter_order) == (200.0, 2)
    assert p.sensors.strain_rate_filter_cutoff == 50.0
    assert p.sensors.encoder_rate_filter_cutoff is None and p.actuators == p0.actuators
    assert p.sensors.encoder_counts_per_rev == 16384
    assert rr.rig_params_of(p0, ()) == p0
    with pytest.raises(ValueError, match="physics piece 'gravity' is unknown"):
        rr.rig_params_of(p0, ("gravity",))


def test_variants_switch_each_piece_off_and_on_in_turn():
    """paper, the rig set, the rig set less each of its pieces, and plus each other piece: all distinct."""
    vs = rr.variants()
    sets = {v.name: set(v.pieces) for v in vs}
    assert sets["paper"] == set() and sets["rig"] == set(rr.RIG_SET)
    for p in rr.RIG_SET:
        assert sets[f"rig - {p}"] == set(rr.RIG_SET) - {p}
    for p in set(rr.physics_pieces()) - set(rr.RIG_SET):
        assert sets[f"rig + {p}"] == set(rr.RIG_SET) | {p}
    assert len({frozenset(s) for s in sets.values()}) == len(vs)


def test_torque_chatter_closed_form():
    """RMS of the sample-to-sample change: 0 for a constant; for an alternating +-a on one of six joints, 2a / sqrt(6)."""
    assert rr.torque_chatter(np.ones((10, 6))) == 0.0
    tau = np.zeros((11, 6))
    tau[::2, 0] = 1.5
    tau[1::2, 0] = -1.5
    assert rr.torque_chatter(tau) == pytest.approx(3.0 / np.sqrt(6.0), rel=1e-14)


def test_a_cell_at_two_functions_per_link():
    """L1 (C1 = 0.5) at N = 2 with the paper's model for 0.2 s: the linear loop is stable and the run is ok;
    so is a variant with the torque lag (which the discrete plant integrates itself)."""
    row = rr.nonlinear_run("x_translation_c050", 2, rr.Variant("paper", ()), duration=0.2)
    assert row.status == "ok" and row.linear_growth_per_s < 0.0
    assert row.rms_error_mm > 0.0 and row.torque_chatter_nm > 0.0 and row.encoder_counts == 4096
    lag = rr.nonlinear_run("x_translation_c050", 2, rr.Variant("lag", ("torque_lag",)), linear=False, duration=0.2)
    assert lag.status == "ok" and lag.rms_error_mm != row.rms_error_mm
