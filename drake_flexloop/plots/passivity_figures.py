"""Figures of the passivity analysis: the maps of the truth plant and one configuration's report.

=========================================  ==========================================
figure                                     data
=========================================  ==========================================
nu against mu                              :func:`nu_vs_mu_figure`
                                           (:func:`~drake_flexloop.analysis.passivity_maps.nu_vs_mu`)
nu against payload size (Lemma 3)          :func:`nu_vs_payload_figure`
                                           (:func:`~drake_flexloop.analysis.passivity_maps.nu_vs_payload`)
nu over the workspace                      :func:`workspace_figure`
                                           (:func:`~drake_flexloop.analysis.passivity_maps.nu_over_workspace`)
nu against C1                              :func:`nu_vs_C1_figure`
                                           (:func:`~drake_flexloop.analysis.passivity_maps.nu_vs_C1`)
Hermitian part of G(jw), eq. (29)          :func:`hermitian_part_figure`
residue asymmetry, eq. (29)                :func:`residue_asymmetry_figure`
closed-loop eigenvalues, eq. (54)          :func:`closed_loop_figure`
                                           (the last three:
                                           :func:`~drake_flexloop.analysis.passivity_report.passivity_report`)
=========================================  ==========================================

:data:`MAP_FIGURES` and :data:`REPORT_FIGURE_FUNCTIONS` name the figure of
each map and of each report file. Figures are built without pyplot;
:func:`drake_flexloop.plots.save` writes them at :data:`PASSIVITY_DPI`.
nu, the passivity index, is in m/(N s) (the units of G(s)).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from drake_flexloop.analysis.passivity_report import hermitian_part_sweep

__all__ = [
    "PASSIVITY_DPI",
    "MAP_FIGURES",
    "REPORT_FIGURE_FUNCTIONS",
    "nu_vs_mu_figure",
    "nu_vs_payload_figure",
    "workspace_figure",
    "nu_vs_C1_figure",
    "hermitian_part_figure",
    "residue_asymmetry_figure",
    "closed_loop_figure",
]

#: Resolution of the passivity figures' PNG files, dots per inch.
PASSIVITY_DPI = 150


# ---------------------------------------------------------------------------
# Maps (drake_flexloop.analysis.passivity_maps)
# ---------------------------------------------------------------------------


def _nu(pt: dict, k: int = 0) -> float:
    """nu of a point, NaN if -inf or failed, and 0 if positive real to rounding (|nu| below its tolerance)."""
    v = pt["nu"][k] if pt["ok"] else None
    if v is None:
        return np.nan
    if pt.get("positive_real") and pt["positive_real"][k]:
        return 0.0
    return v


def nu_vs_mu_figure(data: dict) -> Figure:
    """-nu (log) against mu, one curve per zeta_s; and the undamped residue asymmetry.

    Left: the shortage of passivity -nu (m/(N s)) of the truth plant's
    tau_hat -> rhodot_mu map (eqs. 7, 28, 29) against the mu-tip parameter
    mu, one curve per modal damping ratio zeta_s. Right: the worst relative
    residue asymmetry ||R - R^H|| / max ||R|| at zeta_s = 0 (zero for a
    positive-real G(s)).

    Parameters
    ----------
    data : dict
        Output of :func:`drake_flexloop.analysis.passivity_maps.nu_vs_mu`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    mus = np.array(data["mus"])
    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    for k, z in enumerate(data["zetas"]):
        nu = np.array([_nu(p, k) for p in data["points"]])
        a1.semilogy(mus, np.where(nu < 0, -nu, np.nan), "o-", ms=3, label=f"zeta_s = {z:g}")
    a1.set_xlabel("mu")
    a1.set_ylabel("-nu (m/(N s)): shortage of passivity")
    a1.set_title("passivity index of the truth plant", fontsize=9)
    a1.legend(fontsize=8)
    asym = np.array([p["asymmetry"] if p["ok"] else np.nan for p in data["points"]])
    a2.semilogy(mus, np.maximum(asym, 1e-16), "s-", ms=3, color="C4")
    a2.set_xlabel("mu")
    a2.set_ylabel("worst residue asymmetry (zeta_s = 0)")
    a2.set_title("||R - R^H|| / max ||R||: zero means positive real", fontsize=9)
    rho = data["rho"]
    fig.suptitle(f"truth plant, rho = [{rho[0]:g}, {rho[1]:g}, {rho[2]:g}], C1 = {data['C1']:g}, "
                 f"N = {data['modes_per_link']}", fontsize=10)
    fig.tight_layout()
    return fig


def nu_vs_payload_figure(data: dict) -> Figure:
    """Lemma 3: -nu and the residue asymmetry against eps_P (log-log).

    Left: -nu (m/(N s)) against the payload scale eps_P, with the points
    that are positive real to rounding marked; right: the undamped residue
    asymmetry with a 1 / eps_P reference slope (Lemma 3: a heavy payload
    makes every mode nodal, eqs. 35-37).

    Parameters
    ----------
    data : dict
        Output of :func:`drake_flexloop.analysis.passivity_maps.nu_vs_payload`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    eps = np.array(data["eps_P"])
    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    for k, z in enumerate(data["zetas"]):
        nu = np.array([_nu(p, k) for p in data["points"]])
        a1.loglog(eps, np.where(nu < 0, -nu, np.nan), "o-", ms=3, label=f"zeta_s = {z:g}")
        pos = nu >= 0
        if np.any(pos):
            a1.plot(eps[pos], np.full(pos.sum(), np.nanmin(np.where(nu < 0, -nu, np.nan))), "v", color="C2",
                    label="nu >= 0 to rounding (positive real)")
    a1.set_xlabel("payload scale eps_P")
    a1.set_ylabel("-nu (m/(N s))")
    a1.set_title(f"mu = {data['mu']:g}: the shortage vanishes as eps_P grows (Lemma 3)", fontsize=9)
    a1.legend(fontsize=8)
    asym = np.array([p["asymmetry"] if p["ok"] else np.nan for p in data["points"]])
    a2.loglog(eps, asym, "s-", ms=3, color="C4", label="computed")
    ref = asym[-1] * eps[-1] / eps
    a2.loglog(eps, ref, "k--", lw=0.7, label="slope 1 / eps_P")
    a2.set_xlabel("payload scale eps_P")
    a2.set_ylabel("worst residue asymmetry (zeta_s = 0)")
    a2.legend(fontsize=8)
    fig.suptitle(f"truth plant, N = {data['modes_per_link']}, C1 = {data['C1']:g}", fontsize=10)
    fig.tight_layout()
    return fig


def workspace_figure(data: dict) -> Figure:
    """nu (zeta_s of the map) and the residue asymmetry over the x-y workspace.

    Left: log10(-nu) (nu in m/(N s)) at the map's first zeta_s over the grid
    of payload positions x, y (m); right: log10 of the undamped residue
    asymmetry.

    Parameters
    ----------
    data : dict
        Output of :func:`drake_flexloop.analysis.passivity_maps.nu_over_workspace`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    xs, ys = np.array(data["xs"]), np.array(data["ys"])
    nu = np.array([_nu(p) for p in data["points"]]).reshape(len(ys), len(xs))
    asym = np.array([p["asymmetry"] if p["ok"] else np.nan for p in data["points"]]).reshape(len(ys), len(xs))
    fig = Figure(figsize=(12, 4.2))
    a1, a2 = fig.subplots(1, 2)
    im = a1.pcolormesh(xs, ys, np.log10(np.where(nu < 0, -nu, np.nan)), shading="nearest")
    fig.colorbar(im, ax=a1, label="log10(-nu)")
    a1.set_title(f"passivity shortage, mu = {data['mu']:g}, zeta_s = {data['zetas'][0]:g}", fontsize=9)
    im2 = a2.pcolormesh(xs, ys, np.log10(asym), shading="nearest", cmap="magma")
    fig.colorbar(im2, ax=a2, label="log10(residue asymmetry)")
    a2.set_title("worst residue asymmetry, zeta_s = 0", fontsize=9)
    for a in (a1, a2):
        a.set_xlabel("payload x (m)")
        a.set_ylabel("payload y (m)")
        a.set_aspect("equal")
    fig.suptitle(f"truth plant over the workspace, phi = {data['phi']:g}, C1 = {data['C1']:g}, "
                 f"N = {data['modes_per_link']}", fontsize=10)
    fig.tight_layout()
    return fig


def nu_vs_C1_figure(data: dict) -> Figure:
    """-nu and the residue asymmetry against C1.

    Left: -nu (m/(N s)) against the load share C1 of arm 1 (eq. 28), one
    curve per zeta_s; right: the undamped residue asymmetry.

    Parameters
    ----------
    data : dict
        Output of :func:`drake_flexloop.analysis.passivity_maps.nu_vs_C1`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    c = np.array(data["C1s"])
    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    for k, z in enumerate(data["zetas"]):
        nu = np.array([_nu(p, k) for p in data["points"]])
        a1.semilogy(c, np.where(nu < 0, -nu, np.nan), "o-", ms=3, label=f"zeta_s = {z:g}")
    a1.set_xlabel("C1")
    a1.set_ylabel("-nu (m/(N s))")
    a1.legend(fontsize=8)
    asym = np.array([p["asymmetry"] if p["ok"] else np.nan for p in data["points"]])
    a2.semilogy(c, asym, "s-", ms=3, color="C4")
    a2.set_xlabel("C1")
    a2.set_ylabel("worst residue asymmetry (zeta_s = 0)")
    fig.suptitle(f"truth plant, mu = {data['mu']:g}, N = {data['modes_per_link']}", fontsize=10)
    fig.tight_layout()
    return fig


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


#: The figure of each map of :data:`drake_flexloop.analysis.passivity_maps.MAP_FILES`.
MAP_FIGURES = {
    "mu": nu_vs_mu_figure,
    "payload": nu_vs_payload_figure,
    "workspace": workspace_figure,
    "C1": nu_vs_C1_figure,
}

#: The figure of each file of :data:`drake_flexloop.analysis.passivity_report.REPORT_FIGURES`.
REPORT_FIGURE_FUNCTIONS = {
    "hermitian": hermitian_part_figure,
    "residues": residue_asymmetry_figure,
    "closed_loop": closed_loop_figure,
}
