"""Figures drawn from a sweep's table (:func:`drake_flexloop.sweeps.runner.read_results`).

=========================================  ==============================  ============================
figure                                     function                        shipped sweep
=========================================  ==============================  ============================
nu against mu, one curve per zeta_s        :func:`nu_vs_mu_figure`         ``sweeps/passivity_mu.yaml``
nu against the payload scale (Lemma 3)     :func:`nu_vs_payload_figure`    ``passivity_payload.yaml``
nu over the x-y workspace                  :func:`workspace_figure`        ``passivity_workspace.yaml``,
                                                                           ``passivity_10k.yaml``
nu against C1                              :func:`nu_vs_C1_figure`         ``passivity_C1.yaml``
closed-loop study, eq. (54)                :func:`closed_loop_study_figure` ``closed_loop_study.yaml``
Monte Carlo: errors and nu's               :func:`monte_carlo_figure`      ``monte_carlo_l1.yaml``
=========================================  ==============================  ============================

A sweep file names its figure (``figure:``, one of
:data:`drake_flexloop.sweeps.spec.FIGURES`); :data:`SWEEP_FIGURES` maps each
name to its function, which takes the table (a pandas DataFrame, one row
per point) and only draws it. nu, the passivity index of the mu-tip output
(eqs. 7, 28, 29), is in m/(N s); a point that is positive real to rounding
is drawn as nu = 0, one whose index is -inf or that failed is left out (the
workspace map greys it).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "SWEEP_DPI",
    "SWEEP_FIGURES",
    "nu_vs_mu_figure",
    "nu_vs_payload_figure",
    "workspace_figure",
    "nu_vs_C1_figure",
    "closed_loop_study_figure",
    "monte_carlo_figure",
]


#: Resolution of the sweep figures' PNG files, dots per inch.
SWEEP_DPI = 150


def _nu(table) -> np.ndarray:
    """nu per row: NaN for a failed point or nu = -inf, 0 where positive real to rounding."""
    ok = (table["status"] == "ok").to_numpy()
    nu = np.where(ok, table["nu"].to_numpy(dtype=float), np.nan)
    nu[~np.isfinite(nu)] = np.nan
    pr = table["positive_real"].to_numpy() if "positive_real" in table else np.zeros(len(table), bool)
    return np.where(ok & (pr == True), 0.0, nu)  # noqa: E712 (a column of objects: True, False or None)


def _asymmetry(table) -> np.ndarray:
    ok = (table["status"] == "ok").to_numpy()
    return np.where(ok, table["asymmetry"].to_numpy(dtype=float), np.nan)


def _setting(table, key) -> str:
    """A setting's value for the title: the one value of the column, or 'varied'."""
    if key not in table:
        return "?"
    vals = table[key].dropna().unique()
    return f"{vals[0]:g}" if len(vals) == 1 else "varied"


def _curves(table, x: str, *, xlabel: str, logx: bool, title: str) -> Figure:
    """-nu (log) against setting ``x``, one curve per zeta_s; and the undamped residue asymmetry."""
    fig = Figure(figsize=(11, 4.2))
    a1, a2 = fig.subplots(1, 2)
    nu = _nu(table)
    for z in sorted(table["zeta_s"].unique()):
        sel = (table["zeta_s"] == z).to_numpy()
        order = np.argsort(table[x].to_numpy()[sel])
        xs, v = table[x].to_numpy()[sel][order], nu[sel][order]
        line, = a1.plot(xs, np.where(v < 0, -v, np.nan), "o-", ms=3, label=f"zeta_s = {z:g}")
        pos = v >= 0
        if np.any(pos):
            a1.plot(xs[pos], np.full(pos.sum(), np.nanmin(np.where(nu < 0, -nu, np.nan))), "v", color=line.get_color(),
                    label=f"zeta_s = {z:g}: positive real to rounding")
    a1.set_yscale("log")
    a1.set_xlabel(xlabel)
    a1.set_ylabel("-nu (m/(N s)): shortage of passivity")
    a1.legend(fontsize=8)
    a1.set_title(title, fontsize=9)
    first = (table["zeta_s"] == sorted(table["zeta_s"].unique())[0]).to_numpy()
    order = np.argsort(table[x].to_numpy()[first])
    xs, asym = table[x].to_numpy()[first][order], _asymmetry(table)[first][order]
    a2.plot(xs, np.maximum(asym, 1e-16), "s-", ms=3, color="C4", label="computed")
    a2.set_yscale("log")
    a2.set_xlabel(xlabel)
    a2.set_ylabel("worst residue asymmetry (zeta_s = 0)")
    a2.set_title("||R - R^H|| / max ||R||: zero means positive real", fontsize=9)
    for a in (a1, a2):
        if logx:
            a.set_xscale("log")
    return fig


def nu_vs_mu_figure(table) -> Figure:
    """-nu (log) against the mu-tip parameter mu, one curve per zeta_s; and the undamped residue asymmetry.

    Left: the shortage of passivity -nu (m/(N s)) of the truth plant's
    tau_hat -> rhodot_mu map (eqs. 7, 28, 29) against mu, one curve per
    modal damping ratio zeta_s. Right: the worst relative residue asymmetry
    ||R - R^H|| / max ||R|| at zeta_s = 0 (zero for a positive-real G(s)).
    """
    fig = _curves(table, "mu", xlabel="mu", logx=False, title="passivity index of the truth plant")
    fig.suptitle(f"truth plant, rho = [{_setting(table, 'x')}, {_setting(table, 'y')}, {_setting(table, 'phi')}], "
                 f"C1 = {_setting(table, 'C1')}, N = {_setting(table, 'modes_per_link')}", fontsize=10)
    fig.tight_layout()
    return fig


def nu_vs_payload_figure(table) -> Figure:
    """Lemma 3: -nu and the residue asymmetry against the payload scale eps_P (log-log).

    Left: -nu (m/(N s)) against eps_P (``payload_scale``); right: the
    undamped residue asymmetry with a 1 / eps_P reference slope through the
    heaviest payload's point (Lemma 3: a heavy payload makes every mode
    nodal, eqs. 35-37).
    """
    fig = _curves(table, "payload_scale", xlabel="payload scale eps_P", logx=True,
                  title=f"mu = {_setting(table, 'mu')}: the shortage vanishes as eps_P grows (Lemma 3)")
    a2 = fig.axes[1]
    first = (table["zeta_s"] == sorted(table["zeta_s"].unique())[0]).to_numpy()
    eps, asym = table["payload_scale"].to_numpy()[first], _asymmetry(table)[first]
    i = int(np.nanargmax(np.where(np.isfinite(asym), eps, np.nan))) if np.any(np.isfinite(asym)) else None
    if i is not None:
        e = np.sort(eps)
        a2.plot(e, asym[i] * eps[i] / e, "k--", lw=0.7, label="slope 1 / eps_P")
        a2.legend(fontsize=8)
    fig.suptitle(f"truth plant, N = {_setting(table, 'modes_per_link')}, C1 = {_setting(table, 'C1')}", fontsize=10)
    fig.tight_layout()
    return fig


def nu_vs_C1_figure(table) -> Figure:
    """-nu and the residue asymmetry against the load share C1 of arm 1 (eq. 28), one curve per zeta_s."""
    fig = _curves(table, "C1", xlabel="C1", logx=False, title=f"mu = {_setting(table, 'mu')}")
    fig.suptitle(f"truth plant, mu = {_setting(table, 'mu')}, N = {_setting(table, 'modes_per_link')}", fontsize=10)
    fig.tight_layout()
    return fig


def workspace_figure(table) -> Figure:
    """log10(-nu) and the residue asymmetry over the payload's x-y positions (m); failed points grey.

    One panel per value of mu when mu is varied (at most four: the first,
    last and two between), else the nu map and the undamped residue
    asymmetry side by side. A grey cell is a point that failed, e.g. an
    unreachable pose; its message is in the table's ``error``.
    """
    nu, asym = _nu(table), _asymmetry(table)
    mus = sorted(table["mu"].unique())
    if len(mus) > 4:
        mus = [mus[int(round(k))] for k in np.linspace(0, len(mus) - 1, 4)]
    panels = [("nu", m) for m in mus] + ([("asym", mus[0])] if len(mus) == 1 else [])
    fig = Figure(figsize=(5.6 * len(panels), 4.4))
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    z = _setting(table, "zeta_s")
    short = np.log10(np.where(nu < 0, -nu, np.nan))
    sel_all = np.isin(table["mu"].to_numpy(), mus)
    finite = short[sel_all & np.isfinite(short)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if len(finite) else (None, None)
    for ax, (kind, m) in zip(axes, panels):
        sel = (table["mu"] == m).to_numpy()
        xs, ys = np.unique(table["x"][sel]), np.unique(table["y"][sel])
        grid = np.full((len(ys), len(xs)), np.nan)
        failed = np.zeros_like(grid, dtype=bool)
        ix = np.searchsorted(xs, table["x"].to_numpy()[sel])
        iy = np.searchsorted(ys, table["y"].to_numpy()[sel])
        vals = np.log10(np.where(nu[sel] < 0, -nu[sel], np.nan)) if kind == "nu" else np.log10(asym[sel])
        grid[iy, ix] = vals
        failed[iy, ix] = (table["status"].to_numpy()[sel] != "ok")
        ax.pcolormesh(xs, ys, np.where(failed, 0.0, np.nan), shading="nearest", cmap="Greys", vmin=0, vmax=4)
        if kind == "nu":
            im = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis", vmin=vmin, vmax=vmax)
            if not np.any(np.isfinite(grid)) and not np.all(failed):
                ax.text(0.5, 0.5, "positive real at every point\n(nu >= 0 to rounding)", ha="center", va="center",
                        transform=ax.transAxes, fontsize=9)
        else:
            im = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="magma")
        fig.colorbar(im, ax=ax, label="log10(-nu), one scale for every mu" if kind == "nu"
                     else "log10(residue asymmetry)")
        ax.set_title(f"shortage, mu = {m:g}, zeta_s = {z}" if kind == "nu" else "worst residue asymmetry, zeta_s = 0",
                     fontsize=9)
        ax.set_xlabel("payload x (m)")
        ax.set_ylabel("payload y (m)")
        ax.set_aspect("equal")
    n_failed = int((table["status"] != "ok").sum())
    fig.suptitle(f"truth plant over the workspace, phi = {_setting(table, 'phi')}, C1 = {_setting(table, 'C1')}, "
                 f"N = {_setting(table, 'modes_per_link')}: {len(table)} points, {n_failed} failed (grey)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def closed_loop_study_figure(table) -> Figure:
    """The closed-loop study of eq. (54): the largest stable mu of each case, marked by its verdict at mu.

    One row per case (plant, zeta_s, continuous or 1 ms sampled,
    estimator); the bar is the largest mu of the grid up to which the
    linearised loop is stable, the marker its verdict at the study's mu
    (filled: stable, open: unstable).
    """
    labels = [f"{r.plant}, zeta_s = {r.zeta_s:g}, {'1 ms' if r.sampled else 'continuous'}, {r.estimator}"
              for r in table.itertuples()]
    lsm = table["largest_stable_mu"].to_numpy(dtype=float)
    fig = Figure(figsize=(9, 0.35 * len(table) + 1.6))
    ax = fig.subplots()
    y = np.arange(len(table))
    ax.barh(y, np.nan_to_num(lsm, nan=0.0), color=["C0" if p == "design" else "C1" for p in table["plant"]])
    mu = table["mu"].to_numpy(dtype=float)
    for yi, m, ok, st, l in zip(y, mu, table["stable"], table["status"], lsm):
        if st == "ok":
            ax.plot(m, yi, "o", color="k", mfc="k" if ok else "none", ms=6)
            if not np.isfinite(l):
                ax.text(0.01, yi, "unstable at every mu of the grid", va="center", fontsize=7, color="0.3")
            elif l == 0.0:
                ax.text(0.01, yi, "stable at mu = 0 only", va="center", fontsize=7, color="0.3")
        else:
            ax.text(0.02, yi, "failed", va="center", fontsize=8, color="C3")
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlim(0, 1.05)
    ax.invert_yaxis()
    ax.set_xlabel("largest stable mu (bar); verdict at the study's mu (filled: stable, open: unstable)")
    ax.set_title(f"closed loop of eq. (54), C1 = {_setting(table, 'C1')}, N = {_setting(table, 'modes_per_link')}",
                 fontsize=10)
    fig.tight_layout()
    return fig


def monte_carlo_figure(table) -> Figure:
    """A Monte Carlo of runs: the tracking errors' distribution, the errors against the parameter errors,
    and the passivity indices nu of the drawn plants.

    Left: histograms of each run's RMS and largest x-y error of the payload
    (mm); middle: the RMS error against the payload-mass and EI errors (%),
    where the table has them; right: the histogram of nu (1e-3 m/(N s)) when the
    sweep computed it (``nu_zeta_s``). Runs that diverged or failed are
    counted in the title, not drawn.
    """
    ok = (table["status"] == "ok").to_numpy()
    t = table[ok]
    fig = Figure(figsize=(15, 4.3))
    a1, a2, a3 = fig.subplots(1, 3)
    rms, mx = 1e3 * t["rms_error_m"].to_numpy(dtype=float), 1e3 * t["max_error_m"].to_numpy(dtype=float)
    if len(t):
        lo, hi = float(min(rms.min(), mx.min())), float(max(rms.max(), mx.max()))
        bins = np.linspace(lo - 0.02 * (hi - lo + 1e-9), hi + 0.02 * (hi - lo + 1e-9), 40)
        a1.hist(rms, bins=bins, alpha=0.7, label=f"RMS: median {np.median(rms):.3g} mm")
        a1.hist(mx, bins=bins, alpha=0.7, label=f"max: median {np.median(mx):.3g} mm")
        a1.legend(fontsize=8)
    a1.set_xlabel("payload x-y tracking error (mm)")
    a1.set_ylabel("runs")
    a1.set_title("error distribution", fontsize=9)
    drawn = False
    for col, label, mk in (("payload_scale", "payload mass", "o"), ("EI_scale", "link EI", "s")):
        if col in t:
            a2.plot(100.0 * (t[col].to_numpy(dtype=float) - 1.0), rms, mk, ms=3, mfc="none", label=label)
            drawn = True
    if drawn:
        a2.legend(fontsize=8)
    a2.set_xlabel("parameter error (%)")
    a2.set_ylabel("RMS error (mm)")
    a2.set_title("RMS error against the plant's parameter errors", fontsize=9)
    if "nu" in t and t["nu"].notna().any():
        nu = 1e3 * t["nu"].to_numpy(dtype=float)
        fin = nu[np.isfinite(nu)]
        a3.hist(fin, bins=30, color="C2", label=f"median {np.median(fin):.4g}" if len(fin) else None)
        if len(fin):
            a3.legend(fontsize=8)
        a3.set_title(f"nu of the drawn plants (start pose, zeta_s = {_setting(t, 'nu_zeta_s')})", fontsize=9)
    else:
        a3.text(0.5, 0.5, "no nu in the table (nu_zeta_s not set)", ha="center", transform=a3.transAxes)
    a3.set_xlabel("nu (1e-3 m/(N s))")
    a3.set_ylabel("runs")
    n_div = int((table["status"] == "diverged").sum())
    n_fail = int((table["status"] == "failed").sum())
    scen = _setting(table, "scenario") if table["scenario"].nunique() > 1 else table["scenario"].iloc[0]
    fig.suptitle(f"{scen}: {len(table)} runs, {ok.sum()} ok, {n_div} diverged, {n_fail} failed", fontsize=10)
    fig.tight_layout()
    return fig


#: The function of each figure name of :data:`drake_flexloop.sweeps.spec.FIGURES`.
SWEEP_FIGURES = {
    "nu_vs_mu": nu_vs_mu_figure,
    "nu_vs_payload": nu_vs_payload_figure,
    "nu_workspace": workspace_figure,
    "nu_vs_C1": nu_vs_C1_figure,
    "closed_loop_study": closed_loop_study_figure,
    "monte_carlo": monte_carlo_figure,
}
