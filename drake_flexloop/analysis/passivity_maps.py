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
progress through a ``progress(done, total)`` callback.
:func:`closed_loop_study` runs the closed loop of eq. (54) on both plants;
:func:`run_map` runs one of these studies by name, as
``drake-flexloop passivity-maps`` does to regenerate ``docs/passivity/``.
The figures are drawn by :mod:`drake_flexloop.plots.passivity_figures`.
:func:`payload_only_coupling` builds Lemma 3's exact nodal limit for the
modal formula (29).
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import signal
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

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
    "closed_loop_case",
    "closed_loop_study",
    "STUDIES",
    "MAP_FILES",
    "run_map",
]

#: The damping ratios of the nu-against-mu map (the issue's).
MAP_ZETAS = (0.005, 0.01, 0.02, 0.05)
#: Output file of each study of :func:`run_map`, without its suffix (``.json``; a map also ``.png``).
MAP_FILES = {
    "mu": "nu_vs_mu", "payload": "nu_vs_payload", "workspace": "nu_workspace", "C1": "nu_vs_C1",
    "closed_loop": "closed_loop",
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


def _ignore_sigint() -> None:
    """Worker initialiser: SIGINT ignored, so an interrupt prints nothing from the workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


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
    # Workers ignore Ctrl-C: the parent gets it, cancels the pool and reports once.
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint) as ex:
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
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_ignore_sigint) as ex:
            futs = {ex.submit(_call_case, t): i for i, t in enumerate(tasks)}
            for k, f in enumerate(as_completed(futs), 1):
                results[futs[f]] = f.result()
                if progress:
                    progress(k, len(tasks))
    return {"kind": "closed_loop", "modes_per_link": modes_per_link, "mu": mu, "C1": C1, "cases": results}


#: The studies of :func:`run_map`: the four maps, then the closed-loop study.
STUDIES = ("mu", "payload", "workspace", "C1", "closed_loop")


def run_map(name: str, params=None, *, modes_per_link: int = 10, workers: int = 1, progress=None) -> dict:
    """One study of :data:`STUDIES` on its default grid, with its wall time.

    ``"mu"``, ``"payload"``, ``"workspace"`` and ``"C1"`` are
    :func:`nu_vs_mu`, :func:`nu_vs_payload`, :func:`nu_over_workspace` and
    :func:`nu_vs_C1`; ``"closed_loop"`` is :func:`closed_loop_study`. This
    is what ``drake-flexloop passivity-maps`` runs for each ``--only`` name
    and writes to ``<MAP_FILES[name]>.json`` (and, for a map, the figure of
    :data:`drake_flexloop.plots.passivity_figures.MAP_FIGURES` to ``.png``).

    Returns
    -------
    dict
        The study's data, JSON-ready, with ``wall_time_s`` (s) added.
    """
    runs = {"mu": nu_vs_mu, "payload": nu_vs_payload, "workspace": nu_over_workspace, "C1": nu_vs_C1,
            "closed_loop": closed_loop_study}
    if name not in runs:
        raise ValueError(f"unknown study {name!r}; valid: {', '.join(STUDIES)}")
    t0 = time.perf_counter()
    data = runs[name](params, modes_per_link=modes_per_link, workers=workers, progress=progress)
    data["wall_time_s"] = time.perf_counter() - t0
    return data
