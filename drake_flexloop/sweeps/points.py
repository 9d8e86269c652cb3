"""What one point of a sweep computes: a flat row of its summary figures (:mod:`drake_flexloop.sweeps.spec`).

:func:`compute_point` runs one point and never raises for the point's own
failure: the row's ``status`` is ``ok``, ``failed`` (with ``error``, the
exception's message, cut to :data:`MAX_ERROR_CHARS`) or ``diverged`` (a simulation the divergence guard
stopped, with the time and quantity in ``error``); ``wall_time_s`` is the
point's own time. Every figure is a float, int, bool or string, so that the
rows make one table.
"""

from __future__ import annotations

import functools
import time

import numpy as np

from drake_flexloop.model.strict_files import cut_text

__all__ = ["compute_point", "rig_of", "OUTPUT_COLUMNS", "MAX_ERROR_CHARS"]

#: The most characters of a row's ``error`` (a longer message is cut, its length said).
MAX_ERROR_CHARS = 500

#: The figures each computation adds to its rows (besides the inputs, ``status``, ``error``, ``wall_time_s``).
OUTPUT_COLUMNS = {
    "passivity": ("nu", "nu_frequency_hz", "confirmed", "positive_real", "asymmetry", "min_eig",
                  "first_frequency_hz"),
    "simulate": ("rms_error_m", "max_error_m", "rms_error_phi_rad", "max_error_phi_rad", "final_error_m",
                 "final_error_phi_rad", "max_tip_deflection_m", "residual_tip_rms_m", "closure_error_max_m", "max_energy_j",
                 "sim_wall_time_s", "realtime_factor", "nu"),
    "closed_loop": ("stable", "verdict", "max_real", "max_modulus", "rightmost_frequency_hz", "largest_stable_mu",
                    "monotone"),
}


def _adjusted(params, point: dict):
    """``params`` with the payload scaled by ``payload_scale`` and the links' EI by ``EI_scale``
    (``model.rig_variants.scale_payload``, ``scale_EI``), where the point has them."""
    from drake_flexloop.model.rig_variants import scale_EI, scale_payload

    if point.get("payload_scale", 1.0) != 1.0:
        params = scale_payload(params, point["payload_scale"])
    if point.get("EI_scale", 1.0) != 1.0:
        params = scale_EI(params, point["EI_scale"])
    return params


@functools.lru_cache(maxsize=64)
def _params_of(model, payload_scale, EI_scale):
    from drake_flexloop.model.rig_loading import load_rig

    return _adjusted(load_rig(model), {"payload_scale": payload_scale, "EI_scale": EI_scale})


@functools.lru_cache(maxsize=64)
def _rig_of(model, payload_scale, EI_scale, modes_per_link, basis):
    from drake_flexloop.model.rig import build_rig

    return build_rig(_params_of(model, payload_scale, EI_scale), modes_per_link=modes_per_link, basis=basis)


def rig_of(point: dict):
    """The compiled rig (:func:`drake_flexloop.model.rig.build_rig`) of a passivity or closed-loop point: its
    ``model`` file (default the paper's rig) with its parameter errors (:func:`_adjusted`), at its
    ``modes_per_link`` and ``basis`` (default the model file's). Kept per process: reading the file and
    building the rig are 50 ms, more than a passivity point by eq. (29) at N = 2."""
    return _rig_of(point.get("model"), point.get("payload_scale", 1.0), point.get("EI_scale", 1.0),
                   point.get("modes_per_link"), point.get("basis"))


def _pose(point: dict, rig) -> np.ndarray:
    """The point's payload pose [x, y, phi] (m, m, rad), a component it does not give from the rig's reference
    pose."""
    ref = rig.reference_pose
    return np.array([point.get("x", ref[0]), point.get("y", ref[1]), point.get("phi", ref[2])], dtype=float)


def _passivity(point: dict) -> dict:
    from drake_flexloop.analysis.passivity_maps import map_point

    rig = rig_of(point)
    r = map_point(rig, rho=_pose(point, rig), mu=point["mu"], C1=point["C1"], zetas=(point["zeta_s"],),
                  lmi=point.get("confirm", "lmi") == "lmi", method=point.get("method", "linearize"))
    if not r["ok"]:
        raise ValueError(r["error"])
    if r["error"]:
        raise RuntimeError(r["error"])
    nu = r["nu"][0]
    return {"nu": float("-inf") if nu is None else float(nu), "nu_frequency_hz": r["frequency_hz"][0],
            "confirmed": r["confirmed"][0], "positive_real": r["positive_real"][0], "asymmetry": r["asymmetry"],
            "min_eig": r["min_eig"], "first_frequency_hz": r["first_frequency_hz"]}


def _simulate(point: dict) -> dict:
    import dataclasses

    from drake_flexloop.analysis.passivity_maps import map_point
    from drake_flexloop.experiments.scenario import load_scenario
    from drake_flexloop.experiments.simulation import (apply_overrides, build_scenario, initial_pose, run_scenario,
                                                       scenario_rig)

    over = {k: point[k] for k in ("plant", "sensors", "noise", "feedforward", "reference", "modes_per_link", "basis",
                                  "C1", "mu", "duration", "estimator", "model") if k in point}
    sc = apply_overrides(load_scenario(point["scenario"]), **over)
    if "seed" in point:
        sc = dataclasses.replace(sc, seed=int(point["seed"]))
    rig = scenario_rig(sc, lambda params: _adjusted(params, point))
    # the errors are the plant's: the controller's models keep the nominal rig
    errors = any(k in point for k in ("payload_scale", "EI_scale"))
    built = build_scenario(sc, rig=rig, compiled_loop=True, design_rig=scenario_rig(sc) if errors else None)
    s = run_scenario(sc, built=built).summary
    row = {k: s.get(k) for k in OUTPUT_COLUMNS["simulate"] if k in s}
    row["sim_wall_time_s"] = s["wall_time_s"]
    if "nu_zeta_s" in point:
        c = sc.controller
        r = map_point(rig, rho=initial_pose(sc, built), mu=c.mu, C1=c.C1, zetas=(point["nu_zeta_s"],), lmi=False)
        if not r["ok"] or r["nu"][0] is None and r["error"]:
            raise RuntimeError(f"the passivity index at the start pose: {r['error']}")
        row["nu"] = float("-inf") if r["nu"][0] is None else float(r["nu"][0])
    return row


def _closed_loop(point: dict) -> dict:
    from drake_flexloop.analysis.passivity_maps import closed_loop_case

    rig = rig_of(point)
    r = closed_loop_case(rig, plant=point["plant"], zeta_s=point["zeta_s"],
                         sampled=point["sampled"], estimator=point["estimator"], mu=point["mu"], C1=point["C1"],
                         rho=_pose(point, rig))
    at = r["at_mu"]
    re, im = at["rightmost_eigenvalues"][0]
    if at["sampled"]:  # the eigenvalue of largest |z|: its frequency is arg(z) / (2 pi T)
        f = abs(np.angle(complex(re, im))) / (2 * np.pi * at["sample_period_s"])
    else:
        f = abs(im) / (2 * np.pi)
    return {"stable": bool(at["stable"]), "verdict": at["verdict"], "max_real": float(at["max_real_eig"]),
            "max_modulus": None if at["max_modulus"] is None else float(at["max_modulus"]),
            "rightmost_frequency_hz": float(f),
            "largest_stable_mu": None if r["largest_stable_mu"] is None else float(r["largest_stable_mu"]),
            "monotone": bool(r["monotone"])}


_COMPUTE = {"passivity": _passivity, "simulate": _simulate, "closed_loop": _closed_loop}


def compute_point(compute: str, point: dict) -> dict:
    """One row: the point's settings, its figures (:data:`OUTPUT_COLUMNS`), ``status``, ``error`` and
    ``wall_time_s`` (s). A point that raises is ``failed``, one the divergence guard stops ``diverged``."""
    from drake_flexloop.experiments.guard import SimulationDiverged

    row = dict(point)
    t0 = time.perf_counter()
    try:
        row.update(_COMPUTE[compute](point))
        row["status"], row["error"] = "ok", None
    except SimulationDiverged as err:
        row["status"], row["error"] = "diverged", cut_text(str(err), MAX_ERROR_CHARS)
    except Exception as err:  # the point's failure is recorded; the sweep goes on
        row["status"], row["error"] = "failed", cut_text(f"{type(err).__name__}: {' '.join(str(err).split())}",
                                                         MAX_ERROR_CHARS)
    row["wall_time_s"] = time.perf_counter() - t0
    return row
