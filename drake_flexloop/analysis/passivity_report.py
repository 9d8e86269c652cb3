"""One passivity analysis at one configuration: what ``drake-flexloop passivity`` reports.

:func:`passivity_report` linearises the analysis diagram of either plant
with Drake (:mod:`drake_flexloop.analysis.analysis_diagram`), runs the four
positive-real tests (:mod:`drake_flexloop.analysis.positive_real`), compares the
linearisation with eq. (29) from :mod:`drake_flexloop.model.modal`, and checks the
closed loop of the paper's controller (:mod:`drake_flexloop.analysis.closed_loop`),
returning one JSON-ready dict; :func:`hermitian_part_sweep` adds the data of
the Hermitian-part figure. The figures of :data:`REPORT_FIGURES` are drawn by
:mod:`drake_flexloop.plots.passivity_figures`.
"""

from __future__ import annotations

import time

import numpy as np

from drake_flexloop.analysis.analysis_diagram import check_zeta_s, compare_with_modal, linearize_analysis
from drake_flexloop.analysis.closed_loop import closed_loop, linearize_plant
from drake_flexloop.analysis.frequency_test import frequency_sweep
from drake_flexloop.analysis.hermitian_part import as_modal
from drake_flexloop.analysis.positive_real import positive_real_tests
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.model.params import check_C1, check_mu
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.assembly import ESTIMATORS

__all__ = [
    "passivity_report",
    "hermitian_part_sweep",
    "passivity_table",
    "REPORT_FIGURES",
]

#: Figure files of one report (drawn by drake_flexloop.plots.passivity_figures).
REPORT_FIGURES = {
    "hermitian": "hermitian_part.png",
    "residues": "residue_asymmetry.png",
    "closed_loop": "closed_loop_eigenvalues.png",
}


def _finite(x):
    return None if x is None or not np.isfinite(x) else float(x)


def passivity_report(rig: Rig, plant: str = "truth", *, rho=None, mu: float = 0.8, C1: float = 0.5,
                     zeta_s: float = 0.0, solver: str = "clarabel", closed_loop_checks: bool = True,
                     estimator: str = "gauges", keep: bool = False) -> dict:
    """The passivity analysis at one configuration (module docstring).

    Parameters
    ----------
    rig : Rig
    plant : {"truth", "design"}
    rho : array_like (3,), optional
        Payload pose [x, y, phi] (m, m, rad); default the reference pose.
    mu, C1, zeta_s : float
        In [0, 1], (0, 1) and >= 0.
    closed_loop_checks : bool
        Also the closed-loop eigenvalues (continuous with ideal sensors,
        the 1 ms sampled loop, and the continuous loop with the exact mu-tip
        of eqs. 7 and 9 in place of the gauge estimator).
    estimator : {"gauges", "exact"}
        Whose continuous closed loop (ideal sensors) gives THE verdict,
        ``closed_loop_stable`` and ``closed_loop_max_real_eig``: the rig's
        gauge fit (``closed_loop["continuous"]``) or the exact mu-tip
        (``closed_loop["continuous_exact_mu_tip"]``). All three loops are
        reported either way; the report's ``estimator`` says which was used.
    keep : bool
        Put the Python objects (linearisation, test results) under ``"_objects"``
        for the figures (not JSON-ready).

    Returns
    -------
    dict
        Keys of ``drake-flexloop passivity --json`` (see ``docs/passivity.md``).
    """
    mu, C1, zeta_s = check_mu(mu), check_C1(C1), check_zeta_s(zeta_s)
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator = {estimator!r} is not a valid choice; valid: {', '.join(ESTIMATORS)}")
    t0 = time.perf_counter()
    lin = linearize_analysis(rig, plant, mu=mu, C1=C1, rho=rho, zeta_s=zeta_s)
    t_lin = time.perf_counter() - t0
    real = as_modal(lin.model)
    t1 = time.perf_counter()
    tests = positive_real_tests(real, solver=solver)
    t_tests = time.perf_counter() - t1
    ma = modal_analysis(rig, lin.rho)
    cmp = compare_with_modal(lin, ma)
    ix = tests.index
    worst = ix.frequency_hz if ix.frequency_hz is not None else tests.residue.worst_frequency_hz
    out = {
        "plant": plant,
        "basis": rig.basis_name,
        "modes_per_link": rig.N,
        "rho": [float(v) for v in lin.rho],
        "mu": mu,
        "C1": C1,
        "zeta_s": zeta_s,
        "estimator": estimator,
        "positive_real": bool(tests.positive_real),
        "verdicts": tests.verdicts,
        "verdicts_agree": bool(tests.agree),
        "tests": {
            "residue": tests.residue.as_dict(),
            "kyp_lmi": tests.kyp.as_dict(),
            "frequency_sweep": tests.sweep.as_dict(),
            "passivity_index": ix.as_dict(),
        },
        "passivity_index": _finite(ix.nu),
        "passivity_index_is_minus_infinity": bool(np.isneginf(ix.nu)),
        "worst_frequency_hz": _finite(worst),
        "linearize_vs_modal_max_rel_err": float(cmp["max_rel_err"]),
        "linearize_vs_modal": {k: v for k, v in cmp.items() if k != "frequencies_hz"},
        "frequencies_hz": [f for f, _ in cmp["frequencies_hz"]],
        "states": {"linearized": lin.full.n_states, "minimal": lin.minimal.n_states,
                   "removed": lin.minimal.removed.get("total", 0),
                   "removed_blocks": [[complex(c).real, complex(c).imag, k0, k1]
                                      for c, k0, k1 in lin.minimal.removed.get("blocks", [])]},
        "timing_s": {"linearize_and_reduce": t_lin, **lin.timing, "tests": t_tests, **tests.timing},
    }
    objects = {"lin": lin, "real": real, "tests": tests, "modal": ma}
    if closed_loop_checks:
        t2 = time.perf_counter()
        lp = linearize_plant(rig, plant, rho=lin.rho)
        cont = closed_loop(lp, mu=mu, C1=C1, zeta_s=zeta_s, whole_diagram=True)
        samp = closed_loop(lp, mu=mu, C1=C1, zeta_s=zeta_s, sampled=True)
        exact = closed_loop(lp, mu=mu, C1=C1, zeta_s=zeta_s, estimator="exact")
        verdict = exact if estimator == "exact" else cont
        out["closed_loop_stable"] = bool(verdict.stable)
        out["closed_loop_max_real_eig"] = float(verdict.max_real)
        out["closed_loop"] = {"continuous": cont.as_dict(), "sampled": samp.as_dict(),
                              "continuous_exact_mu_tip": exact.as_dict()}
        out["timing_s"]["closed_loop"] = time.perf_counter() - t2
        objects.update(closed_loop=cont, closed_loop_sampled=samp, closed_loop_exact=exact)
    out["timing_s"]["total"] = time.perf_counter() - t0
    if keep:
        out["_objects"] = objects
    return out


def hermitian_part_sweep(report: dict) -> dict:
    """lambda_min(G(jw) + G^H(jw)) on a frequency grid, for the figure of the Hermitian part.

    The frequency sweep of :func:`drake_flexloop.analysis.positive_real.frequency_sweep`
    (unrefined) of the report's reduced linearisation of G(s), eq. (29):
    G is positive real where the smallest eigenvalue of its Hermitian part
    is >= 0 at every frequency.

    Parameters
    ----------
    report : dict
        Output of :func:`passivity_report` with ``keep=True``.

    Returns
    -------
    dict
        ``frequency_hz`` (k,), Hz; ``min_eig`` (k,), the smallest eigenvalue
        of G(jw) + G^H(jw), m/(N s).
    """
    sw = frequency_sweep(report["_objects"]["real"], refine=False)
    return {"frequency_hz": sw.w / (2 * np.pi), "min_eig": sw.min_eig}


def passivity_table(r: dict, *, command: str) -> str:
    """Plain-text summary of a :func:`passivity_report` ``r`` (with the model file's name under ``"model"``): a
    heading starting with ``command``, the configuration and the state counts, each positive-real test's verdict
    and evidence, the passivity index nu and the worst frequency (Hz), the agreement with eq. (29) and, when the
    closed loop was checked, its verdicts (largest real part of the eigenvalues in 1/s, largest modulus of the
    1 ms sampled loop's)."""
    nu = "-inf" if r["passivity_index_is_minus_infinity"] else f"{r['passivity_index']:.6g}"
    wf = "-" if r["worst_frequency_hz"] is None else f"{r['worst_frequency_hz']:.4g} Hz"
    t = r["tests"]
    rows = [
        f"{command}: {r['model']}, {r['plant']} plant, basis {r['basis']}, {r['modes_per_link']} modes per link",
        "rho = [{:g}, {:g}, {:g}], mu = {:g}, C1 = {:g}, zeta_s = {:g}".format(*r["rho"], r["mu"], r["C1"], r["zeta_s"]),
        f"states: {r['states']['linearized']} linearised, {r['states']['minimal']} minimal; "
        f"Linearize {r['timing_s']['linearize']:.3f} s, total {r['timing_s']['total']:.2f} s",
        "",
        f"{'test':<18} {'positive real':>13}  evidence",
        f"{'residue (a)':<18} {str(r['verdicts']['residue']):>13}  worst asymmetry {t['residue']['worst_asymmetry_rel']:.3g}"
        f" at {t['residue']['worst_frequency_hz'] or 0:.4g} Hz, min eig {t['residue']['worst_min_eig_rel']:.3g}",
        f"{'KYP LMI (b)':<18} {str(r['verdicts']['kyp_lmi']):>13}  {t['kyp_lmi']['status']}, nu_max "
        f"{t['kyp_lmi']['nu_max'] if t['kyp_lmi']['nu_max'] is not None else '-'}; {t['kyp_lmi']['note']}",
        f"{'sweep (c)':<18} {str(r['verdicts']['frequency_sweep']):>13}  min eig {t['frequency_sweep']['min_eig']:.4g}"
        f" at {t['frequency_sweep']['min_frequency_hz']:.4g} Hz ({t['frequency_sweep']['n_points']} points)",
        f"{'index (d)':<18} {str(r['verdicts']['passivity_index']):>13}  nu = {nu} at {wf}",
        "",
        f"verdicts agree: {r['verdicts_agree']}; Linearize vs eq. (29): max rel. err {r['linearize_vs_modal_max_rel_err']:.2e}",
    ]
    if "closed_loop" in r:
        cl = r["closed_loop"]
        est = r.get("estimator", "gauges")
        which = "exact mu-tip" if est == "exact" else "gauge estimator"
        rows.append(
            f"closed-loop verdict (--estimator {est}, {which}, continuous, ideal sensors): "
            f"{'stable' if r['closed_loop_stable'] else 'unstable'} (max Re {r['closed_loop_max_real_eig']:.4g} 1/s)"
        )
        rows.append(
            f"closed loop (eq. 54): gauges continuous {cl['continuous']['verdict']} (max Re {cl['continuous']['max_real_eig']:.4g} 1/s); "
            f"gauges 1 ms sampled {cl['sampled']['verdict']} (max |z| {cl['sampled']['max_modulus']:.6f}); "
            f"exact mu-tip continuous {cl['continuous_exact_mu_tip']['verdict']} "
            f"(max Re {cl['continuous_exact_mu_tip']['max_real_eig']:.4g} 1/s)"
        )
    return "\n".join(rows)
