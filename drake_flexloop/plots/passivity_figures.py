"""Figures of the passivity analysis of one configuration (:mod:`drake_flexloop.analysis.passivity_report`).

=========================================  ==========================================
figure                                     function
=========================================  ==========================================
Hermitian part of G(jw), eq. (29)          :func:`hermitian_part_figure`
residue asymmetry, eq. (29)                :func:`residue_asymmetry_figure`
closed-loop eigenvalues, eq. (54)          :func:`closed_loop_figure`
=========================================  ==========================================

The maps across mu, payload, workspace and C1 are sweeps, drawn from their
tables by :mod:`drake_flexloop.plots.sweep_figures`.
:data:`REPORT_FIGURE_FUNCTIONS` names the figure of each report file.
Figures are built without pyplot; :func:`drake_flexloop.plots.save` writes
them at :data:`PASSIVITY_DPI`. nu, the passivity index, is in m/(N s) (the
units of G(s)).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from drake_flexloop.analysis.passivity_report import hermitian_part_sweep

__all__ = [
    "PASSIVITY_DPI",
    "REPORT_FIGURE_FUNCTIONS",
    "hermitian_part_figure",
    "residue_asymmetry_figure",
    "closed_loop_figure",
]

#: Resolution of the passivity figures' PNG files, dots per inch.
PASSIVITY_DPI = 150


# ---------------------------------------------------------------------------
# One configuration (drake_flexloop.analysis.passivity_report)
# ---------------------------------------------------------------------------


def hermitian_part_figure(report: dict) -> Figure:
    """lambda_min(G(jw) + G^H(jw)) against frequency (symlog), the poles and the index.

    The smallest eigenvalue of the Hermitian part of G(jw) of eq. (29)
    (m/(N s)) on the sweep of
    :func:`drake_flexloop.analysis.passivity_report.hermitian_part_sweep`
    against frequency (Hz), the modal frequencies as grey lines and 2 nu as
    a dashed line when the index is finite.

    Parameters
    ----------
    report : dict
        Output of :func:`drake_flexloop.analysis.passivity_report.passivity_report`
        with ``keep=True``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    sw = hermitian_part_sweep(report)
    f, min_eig = sw["frequency_hz"], sw["min_eig"]
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    ax.plot(f, min_eig, lw=1.0, label=r"$\lambda_{min}(G(j\omega) + G^H(j\omega))$")
    lin_thr = max(1e-6, float(np.percentile(np.abs(min_eig[min_eig != 0]), 5)) if np.any(min_eig) else 1e-6)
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


def residue_asymmetry_figure(report: dict) -> Figure:
    """||R - R^H|| / Rmax of each imaginary-axis residue against its frequency, with the tolerance.

    The residues are those of G(s), eq. (29), at its undamped poles (Hz on
    the x axis); the dashed line is the residue test's Hermitian tolerance.

    Parameters
    ----------
    report : dict
        Output of :func:`drake_flexloop.analysis.passivity_report.passivity_report`
        with ``keep=True``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    rt = report["_objects"]["tests"].residue
    rows = [r for r in rt.axis_poles if r[0] > 0]
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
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


def closed_loop_figure(report: dict) -> Figure:
    """Closed-loop eigenvalues: continuous (s-plane, rightmost part) and 1 ms sampled (z-plane).

    Left: the eigenvalues of the continuous closed loop of eq. (54) with
    Re s > -60 1/s (imaginary part in Hz), with the gauge estimator and with
    the exact mu-tip of eqs. (7) and (9); right: those of the 1 ms sampled
    loop with the unit circle.

    Parameters
    ----------
    report : dict
        Output of :func:`drake_flexloop.analysis.passivity_report.passivity_report`
        with ``keep=True`` and ``closed_loop_checks=True``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    obj = report["_objects"]
    fig = Figure(figsize=(11, 4.5))
    a1, a2 = fig.subplots(1, 2)
    estimators = (("closed_loop", "gauge estimator", "o"), ("closed_loop_exact", "exact mu-tip (7), (9)", "x"))
    for key, label, mk in estimators:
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
    fig.suptitle(f"{report['plant']} plant, mu = {report['mu']:g}, C1 = {report['C1']:g}, "
                 f"zeta_s = {report['zeta_s']:g}: "
                 f"continuous {report['closed_loop']['continuous']['verdict']}", fontsize=10)
    fig.tight_layout()
    return fig


#: The figure of each file of :data:`drake_flexloop.analysis.passivity_report.REPORT_FIGURES`.
REPORT_FIGURE_FUNCTIONS = {
    "hermitian": hermitian_part_figure,
    "residues": residue_asymmetry_figure,
    "closed_loop": closed_loop_figure,
}
