"""The optimised closed-loop diagrams reproduce the trajectories of the diagrams before the speed work.

``data/closed_loop_reference.npz`` holds L1 (to 1.5 s) and the circle (to
2 s) at 2 and 4 modes per link, on both plants, with ideal and with the 1 ms
sampled sensors, as the package computed them before its hot paths were
compiled (``make_closed_loop_reference.py`` says how). Each case runs again
here and must agree:

* ideal sensors: every logged signal (rho, theta, q_e, tau, rho_mu) within
  1e-9 of its largest magnitude. The loop is continuous and contracting, so
  reordered floating-point sums (1e-16 relative per operation) stay at that
  level; a changed term of the dynamics or of the law moves the signals at
  the size of that term, orders of magnitude above 1e-9.
* sampled sensors: each summary figure (RMS and maximum tracking errors in
  x-y and phi, largest tip deflection) within 1 % of the reference, or
  within twice the spread that rounding alone gives the reference code,
  whichever is wider. The encoder quantisation turns a rounding difference
  into a one-count difference now and then (docs/design.md, "Sampled runs
  are reproducible only bit for bit"): the reference code itself, started
  1e-15 m away, moves the RMS x-y error by up to 9 % and the circle's
  largest error by up to 12 % (``summary_spread``, 7 runs per case with the
  reference). The new run is an eighth draw of that spread; twice the range
  of seven draws is about 5 standard deviations of it.
"""

from pathlib import Path

import numpy as np
import pytest

from make_closed_loop_reference import SIGNALS, SUMMARY, case_scenario, cases, key

from drake_flexloop.experiments.simulation import run_scenario

REFERENCE = Path(__file__).parent / "data" / "closed_loop_reference.npz"


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.slow
@pytest.mark.parametrize("case", cases(), ids=key)
def test_trajectories_match_the_reference(reference, case):
    res = run_scenario(case_scenario(*case))
    k = key(case)
    np.testing.assert_array_equal(res.t, reference[f"{k}/t"])
    if case[3] == "ideal":
        for name in SIGNALS:
            ref = reference[f"{k}/{name}"]
            scale = max(float(np.abs(ref).max()), 1e-300)
            err = float(np.abs(res[name] - ref).max())
            assert err <= 1e-9 * scale, f"{name}: differs by {err:.3g}, {err / scale:.3g} of its largest magnitude"
    else:
        got = np.array([res.summary[n] for n in SUMMARY])
        ref = reference[f"{k}/summary"]
        draws = np.vstack([reference[f"{k}/summary_spread"], ref])
        bound = np.maximum(0.01 * np.abs(ref), 2.0 * (draws.max(axis=0) - draws.min(axis=0)))
        assert np.all(np.abs(got - ref) <= bound), {n: (g, r, b) for n, g, r, b in zip(SUMMARY, got, ref, bound)}
