"""Cross-check of the passivity verdict and index (analysis.positive_real) against python-control.

python-control (a test-only dependency, with its SDP solver cvxopt) solves the KYP LMI of the
input-feedforward passivity index, a method independent of ours (axis residues, a frequency
sweep of lambda_min(G + G^H), our own LMI with Drake's solvers). Both are run on the *same*
system: the rig's Drake linearisation tau_hat -> rhodot_mu (minimal realisation, N = 2, modal
damping zeta_s = 0.02) shifted to G(s + eps) + delta 1:

* eps = 0.05 1/s moves the three rigid integrators (poles at s = 0) into Re s < 0, since an
  interior-point SDP solver needs the LMI strictly feasible, and the undamped axis poles would
  make it marginal;
* delta shifts the index by exactly delta (nu(G + delta 1) = nu(G) + delta), which sets
  a verdict on either side of the boundary.

python-control's IFP index is the largest nu with V' <= u^T y - nu u^T u, for LTI systems
nu = (1/2) min_w lambda_min(G(jw) + G^H(jw)): the same quantity as ours.
"""

import numpy as np
import pytest

control = pytest.importorskip("control")
pytest.importorskip("cvxopt", reason="python-control's passivity functions need cvxopt")

from drake_flexloop.analysis.analysis_diagram import linearize_analysis  # noqa: E402
from drake_flexloop.analysis.lti import StateSpace  # noqa: E402
from drake_flexloop.analysis.positive_real import passivity_index  # noqa: E402
from drake_flexloop.model.rig import build_rig  # noqa: E402

EPS = 0.05  # 1/s
ZETA_S = 0.02


def _shifted(rig, plant, mu, delta=0.0):
    ss = linearize_analysis(rig, plant, mu=mu, C1=0.5, zeta_s=ZETA_S).state_space
    n = ss.A.shape[0]
    return ss.A - EPS * np.eye(n), ss.B, ss.C, ss.D + delta * np.eye(ss.D.shape[0])


def _ours(A, B, C, D):
    return passivity_index(StateSpace(A, B, C, D))


def _theirs(A, B, C, D):
    sys = control.ss(A, B, C, D)
    return float(control.get_input_ff_index(sys)), bool(control.ispassive(sys))


@pytest.fixture(scope="module")
def rig2(rig_params):
    return build_rig(rig_params, modes_per_link=2)


def test_mu0_is_passive_for_both(rig2):
    """At mu = 0 (c_alpha = b_alpha, symmetric residues) both call G passive and give the same index."""
    sys = _shifted(rig2, "truth", 0.0)
    ix = _ours(*sys)
    nu_c, passive_c = _theirs(*sys)
    assert ix.positive_real and passive_c
    # cvxopt stops at a relative gap of ~1e-7 of the LMI's size (~1 here): 1e-6 absolute
    assert abs(ix.nu - nu_c) < 1e-6, (ix.nu, nu_c)


def test_truth_plant_at_mu08_shortage_agrees_and_sets_the_verdict(rig2):
    """At mu = 0.8 both find the same negative index, and delta just below / above -nu flips both verdicts together."""
    sys = _shifted(rig2, "truth", 0.8)
    ix = _ours(*sys)
    nu_c, passive_c = _theirs(*sys)
    assert ix.nu < 0 and not ix.positive_real and not passive_c
    assert abs(ix.nu - nu_c) < 1e-6 + 1e-4 * abs(ix.nu), (ix.nu, nu_c)
    short = -ix.nu
    for factor, passive in ((0.8, False), (1.2, True)):
        sys_d = _shifted(rig2, "truth", 0.8, delta=factor * short)
        ours = _ours(*sys_d)
        nu_d, passive_d = _theirs(*sys_d)
        assert ours.positive_real is passive and passive_d is passive, (factor, ours.nu, nu_d)
        # the index moves by exactly delta
        assert abs(ours.nu - (ix.nu + factor * short)) < 1e-9 + 1e-6 * short
        assert abs(nu_d - ours.nu) < 1e-6 + 1e-4 * short, (nu_d, ours.nu)


def test_design_plant_is_passive_at_mu08_for_both(rig2):
    """The design plant's residues are symmetric for every mu < 1 (Lemma 1): both call it passive at mu = 0.8."""
    sys = _shifted(rig2, "design", 0.8)
    ix = _ours(*sys)
    nu_c, passive_c = _theirs(*sys)
    assert ix.positive_real and passive_c
    assert abs(ix.nu - nu_c) < 1e-6, (ix.nu, nu_c)
