"""Points of the passivity maps of the truth plant, the closed-loop case, and Lemma 3's nodal limit.

:func:`map_point` is one point of a map: one Drake linearisation of the
analysis diagram (:func:`drake_flexloop.analysis.analysis_diagram.linearize_analysis`)
at rest at a payload pose, reduced, with modal damping ``zeta_s`` added, and
its passivity index (:func:`drake_flexloop.analysis.positive_real.passivity_index`,
the frequency minimum confirmed by the Hamiltonian test and, unless
skipped, the KYP LMI; the LMI is skipped above 40 off-axis states). With
``zeta_s = 0`` the truth plant's index is -inf (its residues are not
Hermitian), so the maps use ``zeta_s > 0`` and also record the undamped
residue asymmetry, the direct measure of how far the modes are from nodal.
:func:`closed_loop_case` is one case of the closed-loop study of eq. (54).

The maps themselves (nu against mu, payload scale, workspace and C1) and
the closed-loop study are sweeps: ``sweeps/passivity_*.yaml`` and
``sweeps/closed_loop_study.yaml``, run by :mod:`drake_flexloop.sweeps` (one
row per point, in parallel on Dask) and drawn from their tables by
:mod:`drake_flexloop.plots.sweep_figures`; ``drake-flexloop passivity-maps``
runs them all into ``docs/passivity/``.
:func:`payload_only_coupling` builds Lemma 3's exact nodal limit for the
modal formula (29).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.linalg

from drake_flexloop.analysis.analysis_diagram import eq29_state_space, linearize_analysis
from drake_flexloop.analysis.lti import add_modal_damping, minimal_realization
from drake_flexloop.model.kinematics import SingularConfigurationError, UnreachablePoseError
from drake_flexloop.model.modal import ModalAnalysis, modal_analysis
from drake_flexloop.analysis.hermitian_part import as_modal
from drake_flexloop.analysis.positive_real import passivity_index
from drake_flexloop.analysis.residue_test import residue_test
from drake_flexloop.model.rig import PAYLOAD, Rig

__all__ = ["METHODS", "map_point", "closed_loop_case", "payload_only_coupling"]

#: How :func:`map_point` forms G(s): Drake's linearisation of the analysis diagram, or eq. (29) from the modes.
METHODS = ("linearize", "modal")


def map_point(rig: Rig, *, rho, mu: float, C1: float, zetas, lmi: bool = True, method: str = "linearize") -> dict:
    """One point of a map: residue asymmetry (zeta_s = 0) and the index for each zeta_s.

    G(s) is the truth plant's tau_hat -> rhodot_mu map of ``rig``
    (:func:`drake_flexloop.model.rig.build_rig`) at rest at the payload pose
    ``rho`` (m, m, rad), with the mu-tip output of eq. (7) and the load
    sharing C1 of eq. (28). ``method="linearize"`` (the default) takes it
    from Drake's ``Linearize`` of the analysis diagram, reduced to a minimal
    realisation (:func:`~drake_flexloop.analysis.analysis_diagram.linearize_analysis`);
    ``"modal"`` builds eq. (29) from the eigenproblem (22)
    (:func:`~drake_flexloop.model.modal.modal_analysis`,
    :func:`~drake_flexloop.analysis.analysis_diagram.eq29_state_space`), the
    same G(s) (``compare_with_modal``: 1e-12 relative at N = 2) at a tenth of
    the cost. The index is
    :func:`~drake_flexloop.analysis.positive_real.passivity_index`, confirmed
    by the KYP LMI and the Hamiltonian test (``lmi=False``: by the
    Hamiltonian test alone, a third of the cost at N = 2).

    Returns ``{"rho", "mu", "C1", "asymmetry", "min_eig", "nu": [...], "frequency_hz": [...],
    "confirmed": [...], "ok": bool, "error": str or None}``; nu (m/(N s)) is None for -inf.
    """
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not one of {', '.join(METHODS)}")
    out = {"rho": [float(v) for v in rho], "mu": float(mu), "C1": float(C1), "zetas": [float(z) for z in zetas]}
    try:
        if method == "linearize":
            minimal = linearize_analysis(rig, "truth", mu=mu, C1=C1, rho=rho).minimal
        else:
            ma = modal_analysis(rig, np.asarray(rho, dtype=float))
            minimal = minimal_realization(eq29_state_space(ma, C1=C1, mu=mu))
    except (UnreachablePoseError, SingularConfigurationError) as err:
        out.update(ok=False, error=str(err), asymmetry=None, min_eig=None, nu=[None] * len(zetas),
                   frequency_hz=[None] * len(zetas), confirmed=[None] * len(zetas))
        return out
    rt = residue_test(minimal)
    nus, freqs, conf, errors, tols, prs = [], [], [], [], [], []
    for z in zetas:
        try:
            model = add_modal_damping(minimal, z) if z > 0 else minimal
            ix = passivity_index(as_modal(model), confirm=True, lmi=lmi)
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
    f1 = min((b.frequency / (2 * np.pi) for b in minimal.blocks if b.is_pair), default=None)
    out.update(ok=True, error="; ".join(errors) or None, asymmetry=rt.worst_asymmetry_rel,
               asymmetry_frequency_hz=rt.worst_frequency_hz, min_eig=rt.worst_min_eig_rel, nu=nus, frequency_hz=freqs,
               confirmed=conf, tolerance=tols, positive_real=prs, first_frequency_hz=f1)
    return out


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


def closed_loop_case(rig: Rig, *, plant: str, zeta_s: float, sampled: bool, estimator: str, mu: float = 0.8,
                     C1: float = 0.5, rho=None) -> dict:
    """Closed-loop eigenvalues at mu and the largest stable mu for one (plant, zeta_s, sampling, estimator).

    The closed loop of eq. (54) linearised at rest at pose ``rho``
    (:func:`drake_flexloop.analysis.closed_loop.closed_loop`), continuous or
    with the 1 ms sample and hold, with the gauge estimator or the exact
    mu-tip; ``largest_stable_mu`` scans mu on a grid
    (:func:`~drake_flexloop.analysis.closed_loop.largest_stable_mu`).
    """
    from drake_flexloop.analysis.closed_loop import closed_loop, largest_stable_mu, linearize_plant

    lp = linearize_plant(rig, plant, rho=rho)
    at = closed_loop(lp, mu=mu, C1=C1, zeta_s=zeta_s, sampled=sampled, estimator=estimator)
    lsm = largest_stable_mu(lp, C1=C1, zeta_s=zeta_s, sampled=sampled, estimator=estimator)
    return {"plant": plant, "zeta_s": zeta_s, "sampled": sampled, "estimator": estimator, "mu": mu, "C1": C1,
            "at_mu": at.as_dict(n_eig=8), "largest_stable_mu": lsm["mu_max"], "monotone": lsm["monotone"],
            "grid": lsm["grid"], "grid_stable": lsm["stable"], "grid_max_real": lsm["max_real"]}
