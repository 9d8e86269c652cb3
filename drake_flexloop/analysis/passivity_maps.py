"""Passivity maps of the truth plant: the passivity index across mu, payload, workspace and C1.

Each point is one Drake linearisation of the analysis diagram
(:func:`drake_flexloop.analysis.analysis_diagram.linearize_analysis`) at rest,
reduced, with modal damping ``zeta_s`` added, and its passivity index
(:func:`drake_flexloop.analysis.positive_real.passivity_index`, frequency minimum
confirmed by the Hamiltonian test; the LMI is skipped above 40 off-axis
states). With ``zeta_s = 0`` the truth plant's index is -inf (its residues
are not Hermitian), so the maps use ``zeta_s > 0`` and also record the
undamped residue asymmetry, the direct measure of how far the modes are
from nodal.

The sweeps (module functions returning data):

* :func:`nu_vs_mu` for several ``zeta_s``;
* :func:`nu_vs_payload` against the payload scale ``eps_P``
  (:func:`drake_flexloop.model.params.scale_payload`): Lemma 3;
* :func:`nu_over_workspace` on an x-y grid of payload positions;
* :func:`nu_vs_C1` against the load share.

They run their points in parallel processes (``workers``) and report
progress through a ``progress(done, total)`` callback. The ``*_figure``
functions plot them; :func:`write_maps` runs all four and writes JSON and
PNG files. :func:`payload_only_coupling` builds Lemma 3's exact nodal
limit for the modal formula (29).
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
import scipy.linalg

from drake_flexloop.analysis.analysis_diagram import linearize_analysis
from drake_flexloop.model.kinematics import UnreachablePoseError, SingularConfigurationError
from drake_flexloop.analysis.lti import add_modal_damping
from drake_flexloop.model.modal import ModalAnalysis
from drake_flexloop.model.params import RigParams, load_rig, scale_payload
from drake_flexloop.analysis.positive_real import as_modal, passivity_index, residue_test
from drake_flexloop.model.rig import PAYLOAD, build_rig

__all__ = [
    "MAP_ZETAS",
    "map_point",
    "run_points",
    "nu_vs_mu",
    "nu_vs_payload",
    "nu_over_workspace",
    "nu_vs_C1",
    "payload_only_coupling",
    "nu_vs_mu_figure",
    "nu_vs_payload_figure",
    "workspace_figure",
    "nu_vs_C1_figure",
    "write_maps",
    "closed_loop_case",
    "closed_loop_study",
    "MAP_FILES",
    "main",
]

#: The damping ratios of the nu-against-mu map (the issue's).
MAP_ZETAS = (0.005, 0.01, 0.02, 0.05)
#: Output files of write_maps.
MAP_FILES = {
    "mu": "nu_vs_mu", "payload": "nu_vs_payload", "workspace": "nu_workspace", "C1": "nu_vs_C1",
}


def map_point(params: RigParams, modes_per_link: int, *, rho, mu: float, C1: float, zetas) -> dict:
    """One point of a map: residue asymmetry (zeta_s = 0) and the index for each zeta_s.

    Returns ``{"rho", "mu", "C1", "asymmetry", "min_eig", "nu": [...], "frequency_hz": [...],
    "confirmed": [...], "ok": bool, "error": str or None}``; nu is None for -inf.
    """
    out = {"rho": [float(v) for v in rho], "mu": float(mu), "C1": float(C1), "zetas": [float(z) for z in zetas]}
    try:
        rig = build_rig(params, modes_per_link=modes_per_link)
        lin = linearize_analysis(rig, "truth", mu=mu, C1=C1, rho=rho)
    except (UnreachablePoseError, SingularConfigurationError) as err:
        out.update(ok=False, error=str(err), asymmetry=None, min_eig=None, nu=[None] * len(zetas),
                   frequency_hz=[None] * len(zetas), confirmed=[None] * len(zetas))
        return out
    rt = residue_test(lin.minimal)
    nus, freqs, conf, errors, tols, prs = [], [], [], [], [], []
    for z in zetas:
        try:
            model = add_modal_damping(lin.minimal, z) if z > 0 else lin.minimal
            ix = passivity_index(as_modal(model), confirm=True)
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as err:  # recorded, the map goes on
            nus.append(None)
            freqs.append(None)
            conf.append(None)
            tols.append(None)
            prs.append(None)
            errors.append(f"zeta_s = {z:g}: {err}")
            continue
        nus.append(None if not np.isfinite(ix.nu) else float(ix.nu))
        freqs.append(ix.frequency_hz)
        conf.append(ix.confirmed)
        tols.append(float(ix.tolerance))
        prs.append(ix.positive_real)
    f1 = min((b.frequency / (2 * np.pi) for b in lin.minimal.blocks if b.is_pair), default=None)
    out.update(ok=True, error="; ".join(errors) or None, asymmetry=rt.worst_asymmetry_rel,
               asymmetry_frequency_hz=rt.worst_frequency_hz, min_eig=rt.worst_min_eig_rel, nu=nus, frequency_hz=freqs,
               confirmed=conf, tolerance=tols, positive_real=prs, first_frequency_hz=f1)
    return out


def _call(kwargs):
    return map_point(**kwargs)


def run_points(tasks: list, *, workers: int = 1, progress=None) -> list:
    """Run :func:`map_point` on each task dict (in order), in ``workers`` spawned processes."""
    total = len(tasks)
    results = [None] * total
    if workers <= 1 or total <= 1:
        for i, t in enumerate(tasks):
            results[i] = map_point(**t)
            if progress:
                progress(i + 1, total)
        return results
    ctx = multiprocessing.get_context("spawn")  # fork is unsafe with pydrake's threads
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futs = {ex.submit(_call, t): i for i, t in enumerate(tasks)}
        done = 0
        for f in as_completed(futs):
            results[futs[f]] = f.result()
            done += 1
            if progress:
                progress(done, total)
    return results


def _params(params):
    return load_rig() if params is None else params


def nu_vs_mu(params=None, *, modes_per_link: int = 10, mus=None, zetas=MAP_ZETAS, rho=None, C1: float = 0.5,
             workers: int = 1, progress=None) -> dict:
    """nu against mu (one curve per zeta_s) at pose rho for the truth plant."""
    params = _params(params)
    mus = np.linspace(0.0, 1.0, 21) if mus is None else np.asarray(mus, dtype=float)
    rho = params.reference_pose if rho is None else rho
    tasks = [dict(params=params, modes_per_link=modes_per_link, rho=rho, mu=float(m), C1=C1, zetas=zetas) for m in mus]
    pts = run_points(tasks, workers=workers, progress=progress)
    return {"kind": "mu", "mus": mus.tolist(), "zetas": list(zetas), "rho": list(map(float, rho)), "C1": C1,
            "modes_per_link": modes_per_link, "points": pts}


def nu_vs_payload(params=None, *, modes_per_link: int = 10, eps=None, mu: float = 0.8, zetas=(0.01,), rho=None,
                  C1: float = 0.5, workers: int = 1, progress=None) -> dict:
    """nu against the payload scale eps_P (Lemma 3), and the undamped residue asymmetry."""
    params = _params(params)
    eps = np.logspace(-1, 4, 16) if eps is None else np.asarray(eps, dtype=float)
    rho = params.reference_pose if rho is None else rho
    tasks = [dict(params=scale_payload(params, float(e)), modes_per_link=modes_per_link, rho=rho, mu=mu, C1=C1,
                  zetas=zetas) for e in eps]
    pts = run_points(tasks, workers=workers, progress=progress)
    return {"kind": "payload", "eps_P": eps.tolist(), "mu": mu, "zetas": list(zetas), "rho": list(map(float, rho)),
            "C1": C1, "modes_per_link": modes_per_link, "points": pts}


def nu_over_workspace(params=None, *, modes_per_link: int = 10, xs=None, ys=None, phi: float = 0.0, mu: float = 0.8,
                      zetas=(0.01,), C1: float = 0.5, workers: int = 1, progress=None) -> dict:
    """nu on a grid of payload positions (x from -0.6 to 0, y from 0.5 to 0.9 by default), phi fixed."""
    params = _params(params)
    xs = np.linspace(-0.6, 0.0, 13) if xs is None else np.asarray(xs, dtype=float)
    ys = np.linspace(0.5, 0.9, 9) if ys is None else np.asarray(ys, dtype=float)
    tasks = [dict(params=params, modes_per_link=modes_per_link, rho=(float(x), float(y), phi), mu=mu, C1=C1,
                  zetas=zetas) for y in ys for x in xs]
    pts = run_points(tasks, workers=workers, progress=progress)
    return {"kind": "workspace", "xs": xs.tolist(), "ys": ys.tolist(), "phi": phi, "mu": mu, "zetas": list(zetas),
            "C1": C1, "modes_per_link": modes_per_link, "points": pts}


def nu_vs_C1(params=None, *, modes_per_link: int = 10, C1s=None, mu: float = 0.8, zetas=(0.01,), rho=None,
             workers: int = 1, progress=None) -> dict:
    """nu against the load share C1 in (0, 1)."""
    params = _params(params)
    C1s = np.linspace(0.05, 0.95, 19) if C1s is None else np.asarray(C1s, dtype=float)
    rho = params.reference_pose if rho is None else rho
    tasks = [dict(params=params, modes_per_link=modes_per_link, rho=rho, mu=mu, C1=float(c), zetas=zetas) for c in C1s]
    pts = run_points(tasks, workers=workers, progress=progress)
    return {"kind": "C1", "C1s": C1s.tolist(), "mu": mu, "zetas": list(zetas), "rho": list(map(float, rho)),
            "modes_per_link": modes_per_link, "points": pts}


# ---------------------------------------------------------------------------
# Lemma 3's exact limit for the modal formula
# ---------------------------------------------------------------------------


def payload_only_coupling(ma: ModalAnalysis) -> ModalAnalysis:
    """The modal analysis with only the payload's inertia in M_zz,rr and M_zz,re (Lemma 3's limit).

    Eq. (35) splits ``M = dM + L^T M_P L`` with ``L = [J_1theta O J_1e O]``
    and ``M_P = diag(m, m, J_cm)`` the payload's mass matrix at its mass
    centre; with ``dM_zz,rr = dM_zz,re = O`` (eqs. 36-37 exact) Lemma 2's
    condition (34) holds exactly and every mode has a payload node. The
    arms' own elastic inertia ``M_zz,ee`` is kept (without it Mhat_ee of
    eq. 40 would vanish: the links need mass to vibrate), so the
    frequencies stay finite. The eigenproblem (22) is then solved as
    :func:`drake_flexloop.model.modal.modal_analysis` does.
    """
    rig = ma.rig
    N2 = 2 * rig.N
    n = rig.n
    L = np.zeros((3, n))
    L[:, 0:3] = ma.J_1theta
    L[:, 6:6 + N2] = ma.J_1e
    M_P = np.diag([rig.rotor_mass[PAYLOAD], rig.rotor_mass[PAYLOAD], rig.rotor_inertia_cm[PAYLOAD]])
    Mp_zz = ma.R.T @ L.T @ M_P @ L @ ma.R
    M_zz = ma.M_zz.copy()
    M_zz[:3, :] = Mp_zz[:3, :]
    M_zz[:, :3] = Mp_zz[:, :3]
    M_zz = 0.5 * (M_zz + M_zz.T)
    Mrr, Mre, Mee = M_zz[:3, :3], M_zz[:3, 3:], M_zz[3:, 3:]
    X = np.linalg.solve(Mrr, Mre)
    Mh = Mee - Mre.T @ X
    Mh = 0.5 * (Mh + Mh.T)
    w2, Ze = scipy.linalg.eigh(rig.K_ee, Mh)
    z_modes = np.vstack([-X @ Ze, Ze])
    return dataclasses.replace(ma, M_zz=M_zz, M_ee_hat=Mh, omega=np.sqrt(w2), z_modes=z_modes, q_modes=ma.R @ z_modes)


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------


def _nu(pt, k=0):
    """nu of a point, NaN if -inf or failed, and 0 if positive real to rounding (|nu| below its tolerance)."""
    v = pt["nu"][k] if pt["ok"] else None
    if v is None:
        return np.nan
    if pt.get("positive_real") and pt["positive_real"][k]:
        return 0.0
    return v


def nu_vs_mu_figure(data: dict):
    """-nu (log) against mu, one curve per zeta_s; and the undamped residue asymmetry."""
    import matplotlib.pyplot as plt

    mus = np.array(data["mus"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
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


def nu_vs_payload_figure(data: dict):
    """Lemma 3: -nu and the residue asymmetry against eps_P (log-log)."""
    import matplotlib.pyplot as plt

    eps = np.array(data["eps_P"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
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


def workspace_figure(data: dict):
    """nu (zeta_s of the map) and the residue asymmetry over the x-y workspace."""
    import matplotlib.pyplot as plt

    xs, ys = np.array(data["xs"]), np.array(data["ys"])
    nu = np.array([_nu(p) for p in data["points"]]).reshape(len(ys), len(xs))
    asym = np.array([p["asymmetry"] if p["ok"] else np.nan for p in data["points"]]).reshape(len(ys), len(xs))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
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


def nu_vs_C1_figure(data: dict):
    """-nu and the residue asymmetry against C1."""
    import matplotlib.pyplot as plt

    c = np.array(data["C1s"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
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
# Closed-loop study
# ---------------------------------------------------------------------------


def closed_loop_case(params: RigParams, modes_per_link: int, *, plant: str, zeta_s: float, sampled: bool,
                     estimator: str, mu: float = 0.8, C1: float = 0.5, rho=None) -> dict:
    """Closed-loop eigenvalues at mu and the largest stable mu for one (plant, zeta_s, sampling, estimator)."""
    from drake_flexloop.analysis.closed_loop import closed_loop, largest_stable_mu, linearize_plant

    rig = build_rig(params, modes_per_link=modes_per_link)
    lp = linearize_plant(rig, plant, rho=rho)
    at = closed_loop(lp, mu=mu, C1=C1, zeta_s=zeta_s, sampled=sampled, estimator=estimator)
    lsm = largest_stable_mu(lp, C1=C1, zeta_s=zeta_s, sampled=sampled, estimator=estimator)
    return {"plant": plant, "zeta_s": zeta_s, "sampled": sampled, "estimator": estimator, "mu": mu, "C1": C1,
            "at_mu": at.as_dict(n_eig=8), "largest_stable_mu": lsm["mu_max"], "monotone": lsm["monotone"],
            "grid": lsm["grid"], "grid_stable": lsm["stable"], "grid_max_real": lsm["max_real"]}


def _call_case(kwargs):
    return closed_loop_case(**kwargs)


def closed_loop_study(params=None, *, modes_per_link: int = 10, zetas=(0.0, 0.01), mu: float = 0.8, C1: float = 0.5,
                      workers: int = 1, progress=None) -> dict:
    """:func:`closed_loop_case` for both plants, each zeta_s, continuous and 1 ms sampled, both estimators."""
    params = _params(params)
    tasks = [dict(params=params, modes_per_link=modes_per_link, plant=p, zeta_s=z, sampled=smp, estimator=e,
                  mu=mu, C1=C1)
             for p in ("design", "truth") for z in zetas for smp in (False, True) for e in ("gauges", "exact")]
    results = [None] * len(tasks)
    if workers <= 1:
        for i, t in enumerate(tasks):
            results[i] = closed_loop_case(**t)
            if progress:
                progress(i + 1, len(tasks))
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futs = {ex.submit(_call_case, t): i for i, t in enumerate(tasks)}
            for k, f in enumerate(as_completed(futs), 1):
                results[futs[f]] = f.result()
                if progress:
                    progress(k, len(tasks))
    return {"kind": "closed_loop", "modes_per_link": modes_per_link, "mu": mu, "C1": C1, "cases": results}


def write_maps(out: Path, *, params=None, modes_per_link: int = 10, workers: int = 2, progress_factory=None,
               which=("mu", "payload", "workspace", "C1")) -> dict:
    """Run the maps in ``which`` and write ``<name>.json`` and ``<name>.png`` into ``out``; returns the paths."""
    from drake_flexloop.analysis.passivity_report import save

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = {
        "mu": (nu_vs_mu, nu_vs_mu_figure),
        "payload": (nu_vs_payload, nu_vs_payload_figure),
        "workspace": (nu_over_workspace, workspace_figure),
        "C1": (nu_vs_C1, nu_vs_C1_figure),
    }
    written = {}
    for key in which:
        if key == "closed_loop":
            prog = progress_factory(key) if progress_factory else None
            t0 = time.perf_counter()
            data = closed_loop_study(params, modes_per_link=modes_per_link, workers=workers, progress=prog)
            data["wall_time_s"] = time.perf_counter() - t0
            jp = out / "closed_loop.json"
            jp.write_text(json.dumps(data, indent=1), encoding="utf-8")
            written[key] = {"json": jp, "wall_time_s": data["wall_time_s"]}
            continue
        fn, fig_fn = runs[key]
        prog = progress_factory(key) if progress_factory else None
        t0 = time.perf_counter()
        data = fn(params, modes_per_link=modes_per_link, workers=workers, progress=prog)
        data["wall_time_s"] = time.perf_counter() - t0
        jp = out / f"{MAP_FILES[key]}.json"
        jp.write_text(json.dumps(data, indent=1), encoding="utf-8")
        pp = save(fig_fn(data), out / f"{MAP_FILES[key]}.png")
        written[key] = {"json": jp, "png": pp, "wall_time_s": data["wall_time_s"]}
    return written


def main(argv=None) -> int:
    """``python -m drake_flexloop.analysis.passivity_maps [--out DIR] [--modes-per-link N] [--workers K] [--only ...]``:
    regenerate the maps (JSON and PNG) and the closed-loop study (JSON), with progress on stderr."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m drake_flexloop.analysis.passivity_maps", description=main.__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/passivity"))
    ap.add_argument("--modes-per-link", type=int, default=10)
    ap.add_argument("--workers", type=int, default=max(1, (multiprocessing.cpu_count() or 1)))
    ap.add_argument("--only", nargs="+", default=["mu", "payload", "workspace", "C1", "closed_loop"],
                    choices=["mu", "payload", "workspace", "C1", "closed_loop"])
    a = ap.parse_args(argv)

    def factory(name):
        t0 = time.perf_counter()

        def report(done, total):
            sys.stderr.write(f"\r{name}: {done}/{total} points, {time.perf_counter() - t0:6.1f} s")
            if done == total:
                sys.stderr.write("\n")
            sys.stderr.flush()

        return report

    written = write_maps(a.out, modes_per_link=a.modes_per_link, workers=a.workers, progress_factory=factory,
                         which=a.only)
    for key, w in written.items():
        print(f"{key}: {', '.join(str(v) for k, v in w.items() if k != 'wall_time_s')} ({w['wall_time_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
