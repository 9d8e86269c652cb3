"""One passivity analysis at one configuration: what ``drake-flexloop passivity`` reports.

:func:`passivity_report` linearises the analysis diagram of either plant
with Drake (:mod:`drake_flexloop.analysis.analysis_diagram`), runs the four
positive-real tests (:mod:`drake_flexloop.analysis.positive_real`), compares the
linearisation with eq. (29) from :mod:`drake_flexloop.model.modal`, and checks the
closed loop of the paper's controller (:mod:`drake_flexloop.analysis.closed_loop`),
returning one JSON-ready dict. The ``*_figure`` functions draw its
evidence; :func:`save` writes a figure. Data and plotting are kept apart.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_flexloop.analysis.analysis_diagram import check_zeta_s, compare_with_modal, linearize_analysis
from drake_flexloop.analysis.closed_loop import closed_loop, linearize_plant
from drake_flexloop.model.modal import modal_analysis
from drake_flexloop.analysis.positive_real import as_modal, frequency_sweep, positive_real_tests
from drake_flexloop.model.rig import Rig
from drake_flexloop.systems.analysis_systems import check_C1, check_mu

__all__ = [
    "passivity_report",
    "hermitian_part_figure",
    "residue_asymmetry_figure",
    "closed_loop_figure",
    "save",
    "REPORT_FIGURES",
]

#: Figure files of one report.
REPORT_FIGURES = {
    "hermitian": "hermitian_part.png",
    "residues": "residue_asymmetry.png",
    "closed_loop": "closed_loop_eigenvalues.png",
}


def _finite(x):
    return None if x is None or not np.isfinite(x) else float(x)


def passivity_report(rig: Rig, plant: str = "truth", *, rho=None, mu: float = 0.8, C1: float = 0.5,
                     zeta_s: float = 0.0, solver: str = "clarabel", closed_loop_checks: bool = True,
                     keep: bool = False) -> dict:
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
    keep : bool
        Put the Python objects (linearisation, test results) under ``"_objects"``
        for the figures (not JSON-ready).

    Returns
    -------
    dict
        Keys of ``drake-flexloop passivity --json`` (see ``docs/passivity.md``).
    """
    mu, C1, zeta_s = check_mu(mu), check_C1(C1), check_zeta_s(zeta_s)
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
        out["closed_loop_stable"] = bool(cont.stable)
        out["closed_loop_max_real_eig"] = float(cont.max_real)
        out["closed_loop"] = {"continuous": cont.as_dict(), "sampled": samp.as_dict(),
                              "continuous_exact_mu_tip": exact.as_dict()}
        out["timing_s"]["closed_loop"] = time.perf_counter() - t2
        objects.update(closed_loop=cont, closed_loop_sampled=samp, closed_loop_exact=exact)
    out["timing_s"]["total"] = time.perf_counter() - t0
    if keep:
        out["_objects"] = objects
    return out


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------


def hermitian_part_figure(report: dict):
    """lambda_min(G(jw) + G^H(jw)) against frequency (symlog), the poles and the index."""
    import matplotlib.pyplot as plt

    obj = report["_objects"]
    sw = frequency_sweep(obj["real"], refine=False)
    f = sw.w / (2 * np.pi)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(f, sw.min_eig, lw=1.0, label=r"$\lambda_{min}(G(j\omega) + G^H(j\omega))$")
    lin_thr = max(1e-6, float(np.percentile(np.abs(sw.min_eig[sw.min_eig != 0]), 5)) if np.any(sw.min_eig) else 1e-6)
    ax.set_yscale("symlog", linthresh=lin_thr)
    ax.set_xscale("log")
    for fh in report["frequencies_hz"][:12]:
        ax.axvline(fh, color="0.85", lw=0.6, zorder=0)
    nu = report["passivity_index"]
    if nu is not None:
        ax.axhline(2 * nu, color="C3", lw=0.8, ls="--", label=fr"$2\nu$ = {2 * nu:.3g}")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("smallest eigenvalue (m/(N s), symlog)")
    verdict = "positive real" if report["positive_real"] else "not positive real"
    nu_txt = "-inf" if report["passivity_index_is_minus_infinity"] else f"{nu:.4g}"
    ax.set_title(f"{report['plant']} plant, mu = {report['mu']:g}, C1 = {report['C1']:g}, "
                 f"zeta_s = {report['zeta_s']:g}, N = {report['modes_per_link']}: {verdict}, nu = {nu_txt}",
                 fontsize=9)
    ax.set_xlim(f[0], f[-1])
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return fig


def residue_asymmetry_figure(report: dict):
    """||R - R^H|| / Rmax of each imaginary-axis residue against its frequency, with the tolerance."""
    import matplotlib.pyplot as plt

    rt = report["_objects"]["tests"].residue
    rows = [r for r in rt.axis_poles if r[0] > 0]
    fig, ax = plt.subplots(figsize=(7, 4))
    if rows:
        f = np.array([r[0] for r in rows]) / (2 * np.pi)
        a = np.maximum(np.array([r[2] for r in rows]), 1e-18)
        ax.loglog(f, a, "o", ms=4, label=r"$\|R_\alpha - R_\alpha^H\| / \max_k \|R_k\|$")
        ax.axhline(rt.tolerances["hermitian_rtol"], color="C3", ls="--", lw=0.8, label="Hermitian tolerance")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no flexible pole on the imaginary axis (zeta_s > 0)", ha="center", transform=ax.transAxes)
    ax.set_xlabel("mode frequency (Hz)")
    ax.set_ylabel("residue asymmetry (relative)")
    ax.set_title(f"{report['plant']} plant, mu = {report['mu']:g}, C1 = {report['C1']:g}: residues of eq. (29)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def closed_loop_figure(report: dict):
    """Closed-loop eigenvalues: continuous (s-plane, rightmost part) and 1 ms sampled (z-plane)."""
    import matplotlib.pyplot as plt

    obj = report["_objects"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for key, label, mk in (("closed_loop", "gauge estimator", "o"), ("closed_loop_exact", "exact mu-tip (7), (9)", "x")):
        lam = obj[key].eigenvalues
        sel = lam.real > -60
        a1.plot(lam.real[sel], lam.imag[sel] / (2 * np.pi), mk, ms=4, mfc="none", label=label)
    a1.axvline(0, color="k", lw=0.6)
    a1.set_xlabel("Re s (1/s)")
    a1.set_ylabel("Im s / 2 pi (Hz)")
    a1.set_title("continuous, ideal sensors (Re s > -60)", fontsize=9)
    a1.legend(fontsize=8)
    z = obj["closed_loop_sampled"].eigenvalues
    th = np.linspace(0, 2 * np.pi, 400)
    a2.plot(np.cos(th), np.sin(th), "k", lw=0.6)
    a2.plot(z.real, z.imag, "o", ms=3, mfc="none")
    a2.set_aspect("equal")
    a2.set_xlabel("Re z")
    a2.set_ylabel("Im z")
    cs = report["closed_loop"]["sampled"]
    a2.set_title(f"1 ms sampled: {cs['verdict']}, max |z| = {cs['max_modulus']:.6f}", fontsize=9)
    fig.suptitle(f"{report['plant']} plant, mu = {report['mu']:g}, C1 = {report['C1']:g}, zeta_s = {report['zeta_s']:g}: "
                 f"continuous {report['closed_loop']['continuous']['verdict']}", fontsize=10)
    fig.tight_layout()
    return fig


def save(fig, path) -> Path:
    """Write ``fig`` to ``path`` (directories created) at 150 dpi and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
