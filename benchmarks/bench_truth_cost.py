"""Benchmark S2 (benchmarks/README.md): the truth plant's cost against the number of shape functions per link.

The truth plant (legendre basis) at N = 2, 4, 6, 8, 10 functions per link,
the discrete truth plant with its compiled L-stable stepper (the scenario
files' setting, docs/design.md "The truth plant's integration") beside the
continuous plant under Drake's integrators (the files' former setting, and
Drake's implicit radau3):

* S1 (``diagrams/s1_torque_pulse.yaml``, open loop, 2 s): wall time
  (median of ``--repeats`` runs, the variants alternating in this one
  process; a variant whose run exceeds ``--long-run-s`` is timed once),
  steps, acceleration evaluations, and the payload pose error at the sample
  times (0.5, 1, 1.5, 2 s) against a reference: the continuous plant with
  runge_kutta5 at 1e-10, whose own convergence is the difference from
  runge_kutta5 at 5e-11 (halving). The references are kept in
  ``build/bench/truth_cost_reference.json`` and reused while the manoeuvre
  and the physics fingerprint (the accelerations at a fixed state, 10
  digits) are unchanged (``--fresh-reference`` recomputes them: about 5
  minutes for N = 2..10). The S1 cost ratio N = 10 / N = 2 comes from
  alternating pairs of runs.
* L1 (``diagrams/x_translation_c050.yaml``, closed loop, 4 s) on the truth
  plant with the 1 ms sensors (the file's discrete plant; the continuous
  plant with the former fixed 1 ms RK3, refused at N >= 4 by
  ``check_fixed_step``; radau3 at 1e-3; RK3 at 1e-4, the accurate explicit
  run that tells a divergence of the loop from one of the integrator) and
  with ideal sensors (continuous plant only). Status (ok, refused, or
  diverged at t), wall time and real-time factor.
* The circle (``diagrams/circle.yaml``, 12 s, 1 ms sensors) at
  ``--circle-N``.
* The cost of one derivative evaluation of the continuous plant: the
  compiled kernel alone (``FastDynamics.accel``) and the whole S1 diagram.

``--profile`` prints the cProfile top 10 of the cheapest S1 option that
meets the pose target at the largest N, and of the cheapest L1 option that
runs with the 1 ms sensors there.

Run: .venv/bin/python benchmarks/bench_truth_cost.py [--N 2 4 6 8 10] [--repeats 3] [--skip-l1] [--profile]
     (or make bench). Writes build/bench/truth_cost.json and build/bench/truth_cost.png.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import hashlib
import io
import json
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from drake_flexloop.experiments.guard import SimulationDiverged, SimulationFailedError
from drake_flexloop.experiments.scenario import find_scenario_file, load_scenario, resolve_model_path
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.model.dynamics_kernel import FastDynamics
from drake_flexloop.model.kinematics import rigid_inverse_kinematics
from drake_flexloop.model.modal import modal_analysis

REPO = Path(__file__).resolve().parent.parent
OUT = Path("build/bench")
BASIS = "legendre"

#: The issue's targets: S1 at N = 10 costs at most 3x N = 2, payload pose within 1e-6 m at 2 s;
#: L1 and the circle at N = 10 with the 1 ms sensors at least at real time.
TARGET_COST_RATIO = 3.0
TARGET_POSE_ERR_M = 1e-6
TARGET_RTF = 1.0

#: S1 integrators: name -> IntegratorConfig fields of the continuous plant; None: the scenario file's
#: own settings (the discrete truth plant and its implicit stepper).
S1_VARIANTS = {
    "discrete 5 ms, 5e-5 (file)": None,
    "rk3 1e-4 (continuous)": dict(scheme="runge_kutta3", accuracy=1e-4, max_step_size=0.01, use_error_control=True),
    "radau3 1e-4 (continuous)": dict(scheme="radau3", accuracy=1e-4, max_step_size=0.01, use_error_control=True),
}
#: The S1 reference and its halving.
REFERENCE = dict(scheme="runge_kutta5", accuracy=1e-10, max_step_size=0.01, use_error_control=True)
REFERENCE_HALF = dict(REFERENCE, accuracy=5e-11)

#: Closed-loop integrators (L1, circle): name -> fields of the continuous plant; None: the file's settings
#: (with the 1 ms sensors the discrete truth plant; with ideal sensors the continuous plant, the file's RK3).
LOOP_VARIANTS = {
    "file (discrete, 1 ms, 1e-2)": None,
    "rk3 fixed 1 ms (continuous)": dict(scheme="runge_kutta3", max_step_size=1e-3, use_error_control=False),
    "radau3 1e-3 (continuous)": dict(scheme="radau3", accuracy=1e-3, max_step_size=1e-3, use_error_control=True),
    # accurate explicit integration, the arbiter of whether a divergence is the loop's or the integrator's;
    # with the 1 ms sensors only (with ideal sensors it steps at the fastest mode's period, minutes at N = 10)
    "rk3 1e-4 (continuous)": dict(scheme="runge_kutta3", accuracy=1e-4, max_step_size=1e-3, use_error_control=True),
}
#: Variants run with the sampled sensors only (with ideal sensors the file's variant is the continuous RK3).
SAMPLED_ONLY = ("rk3 1e-4 (continuous)", "file (discrete, 1 ms, 1e-2)")
CIRCLE_VARIANTS = ("file (discrete, 1 ms, 1e-2)", "rk3 fixed 1 ms (continuous)")


def _log(msg):
    print(msg, file=sys.stderr, flush=True)


def _continuous(sc):
    """The scenario on the continuous truth plant (its integrator), not the discrete one."""
    return dataclasses.replace(sc, plant_stepper=dataclasses.replace(sc.plant_stepper, time_step=0.0))


def _with_integrator(sc, fields):
    """The scenario on the continuous plant with these integrator fields; None keeps the file's settings."""
    if fields is None:
        return sc
    return dataclasses.replace(_continuous(sc), integrator=dataclasses.replace(sc.integrator, **fields))


def _run(sc):
    """One run: (status dict, result or None). Build apart; failures keep the time they reached."""
    try:
        built = build_scenario(sc)
    except ValueError as err:
        return {"status": "refused", "message": str(err).splitlines()[0]}, None
    t0 = time.perf_counter()
    try:
        res = run_scenario(sc, built=built)
    except SimulationFailedError as err:
        wall = time.perf_counter() - t0
        status = "diverged" if isinstance(err, SimulationDiverged) else "failed"
        return {"status": status, "message": str(err).splitlines()[0], "sim_time_s": err.time_s,
                "wall_time_s": wall, "realtime_factor": err.time_s / wall, "build_time_s": built.build_time_s}, None
    s = res.summary
    ps = s.get("plant_stepper")
    steps = ps["substeps"] if ps else s["num_steps"]
    evals = ps["evaluations"] if ps else s["num_derivative_evaluations"]
    return {"status": "ok", "wall_time_s": s["wall_time_s"], "sim_time_s": sc.duration,
            "realtime_factor": s["realtime_factor"], "build_time_s": built.build_time_s,
            "num_steps": steps, "num_derivative_evaluations": evals, "plant_stepper": ps}, res


def _samples(res):
    return np.asarray(res.summary["samples"]["rho"], dtype=float)


# ---------------------------------------------------------------------------
# S1 references (cached)
# ---------------------------------------------------------------------------


def physics_fingerprint(sc) -> str:
    """The truth plant's accelerations at a fixed state, to 10 significant digits: what a reference depends on.

    Two versions of the code whose compiled kernels agree to round-off give
    the same fingerprint (so a reference survives a faster kernel); a change
    of the physics (or of the rig, the basis, N, the damping) changes it.
    """
    rig = build_scenario(_continuous(sc), warm=False).rig
    fd = FastDynamics(rig, baumgarte_rate=sc.baumgarte_rate)
    rng = np.random.default_rng(12345)
    q = np.zeros(rig.n)
    q[:6] = rigid_inverse_kinematics(rig, np.asarray(sc.initial_pose, dtype=float))
    q[6:] = 1e-3 * rng.standard_normal(rig.n_e)
    qd = 0.1 * rng.standard_normal(rig.n)
    tau = rng.standard_normal(6)
    qdd = fd.accel(q, qd, tau)[0]
    return " ".join(f"{x:.9e}" for x in qdd)


def _reference_key(sc) -> str:
    """A digest of what the reference depends on: the manoeuvre, the physics fingerprint, the settings."""
    h = hashlib.sha256()
    what = [dataclasses.asdict(sc.torque_pulse), list(sc.initial_pose), sc.duration, list(sc.sample_times),
            sc.baumgarte_rate, sc.forward_dynamics]
    h.update(json.dumps(what, sort_keys=True).encode())
    h.update(physics_fingerprint(sc).encode())
    h.update(json.dumps([sc.modes_per_link, sc.basis, REFERENCE, REFERENCE_HALF], sort_keys=True).encode())
    return h.hexdigest()[:16]


def s1_reference(sc, cache: dict, fresh: bool) -> dict:
    key = _reference_key(sc)
    entry = cache.get(str(sc.modes_per_link))
    if entry is not None and entry.get("key") == key and not fresh:
        return entry
    out = {"key": key}
    for name, fields in (("reference", REFERENCE), ("half", REFERENCE_HALF)):
        _log(f"S1 N = {sc.modes_per_link}: reference {fields['scheme']} {fields['accuracy']:g} ...")
        status, res = _run(_with_integrator(sc, fields))
        if res is None:
            raise RuntimeError(f"S1 reference at N = {sc.modes_per_link}: {status}")
        out[name] = {"integrator": fields, "rho": _samples(res).tolist(), "t": res.summary["samples"]["t"],
                     "wall_time_s": status["wall_time_s"], "num_steps": status["num_steps"]}
    rho, half = np.array(out["reference"]["rho"]), np.array(out["half"]["rho"])
    out["halving_difference_m"] = float(np.abs(rho - half)[:, :2].max())
    out["halving_difference_rad"] = float(np.abs(rho - half)[:, 2].max())
    out["halving_difference_2s_m"] = float(np.abs(rho - half)[-1, :2].max())
    cache[str(sc.modes_per_link)] = out
    return out


# ---------------------------------------------------------------------------
# S1
# ---------------------------------------------------------------------------


def bench_s1(Ns, repeats, long_run_s, fresh_reference):
    base = apply_overrides(load_scenario("s1_torque_pulse"), basis=BASIS)
    ref_path = OUT / "truth_cost_reference.json"
    cache = json.loads(ref_path.read_text()) if ref_path.exists() else {}
    rows = []
    # warm-up: the compiled kernel and Drake's integrators, once
    for fields in S1_VARIANTS.values():
        _run(_with_integrator(apply_overrides(base, modes_per_link=2, duration=0.02), fields))
    for N in Ns:
        sc = apply_overrides(base, modes_per_link=N)
        ref = s1_reference(sc, cache, fresh_reference)
        ref_path.parent.mkdir(parents=True, exist_ok=True)
        ref_path.write_text(json.dumps(cache, indent=1))
        rho_ref = np.array(ref["reference"]["rho"])
        names = list(S1_VARIANTS)
        walls = {k: [] for k in names}
        first = {}
        for r in range(repeats):
            order = names[r % len(names):] + names[: r % len(names)]  # rotate, so drifts hit all alike
            for name in order:
                if r > 0 and first[name][0]["wall_time_s"] > long_run_s:
                    continue
                status, res = _run(_with_integrator(sc, S1_VARIANTS[name]))
                if res is None:
                    raise RuntimeError(f"S1 N = {N} {name}: {status}")
                walls[name].append(status["wall_time_s"])
                first.setdefault(name, (status, res))
                _log(f"S1 N = {N} {name:<22} run {r + 1}: {status['wall_time_s']:8.3f} s")
        for name in names:
            status, res = first[name]
            rho = _samples(res)
            err = np.abs(rho - rho_ref)
            rows.append({
                "N": N, "n_state": 2 * (6 + 4 * N), "variant": name, "integrator": S1_VARIANTS[name],
                "wall_time_s_median": statistics.median(walls[name]), "wall_time_s_runs": walls[name],
                "num_steps": status["num_steps"], "num_derivative_evaluations": status["num_derivative_evaluations"],
                "pose_error_2s_m": float(err[-1, :2].max()), "pose_error_2s_rad": float(err[-1, 2]),
                "pose_error_max_m": float(err[:, :2].max()), "pose_error_max_rad": float(err[:, 2].max()),
                "reference_halving_2s_m": ref["halving_difference_2s_m"],
                "reference_halving_max_m": ref["halving_difference_m"],
                "reference_halving_max_rad": ref["halving_difference_rad"],
                "reference_wall_time_s": ref["reference"]["wall_time_s"],
            })
    return rows


#: The S1 options whose cost ratio between the smallest and largest N is timed in alternating pairs.
RATIO_VARIANTS = ("discrete 5 ms, 5e-5 (file)", "radau3 1e-4 (continuous)")


def bench_s1_ratio(lo, hi, pairs):
    """Wall(N = hi) / wall(N = lo) for the implicit S1 options: runs alternating lo, hi (then hi, lo), median of pairs."""
    base = apply_overrides(load_scenario("s1_torque_pulse"), basis=BASIS)
    rows = []
    for v in RATIO_VARIANTS:
        scs = {N: _with_integrator(apply_overrides(base, modes_per_link=N), S1_VARIANTS[v]) for N in (lo, hi)}
        walls = {lo: [], hi: []}
        ratios = []
        for k in range(pairs):
            w = {}
            for N in ((lo, hi) if k % 2 == 0 else (hi, lo)):
                w[N] = _run(scs[N])[0]["wall_time_s"]
                walls[N].append(w[N])
            ratios.append(w[hi] / w[lo])
            _log(f"S1 ratio {v:<20} pair {k + 1}: N = {lo} {w[lo]:.3f} s, N = {hi} {w[hi]:.3f} s, ratio {ratios[-1]:.2f}")
        rows.append({"variant": v, "N_low": lo, "N_high": hi, "pairs": pairs,
                     "wall_low_s_median": statistics.median(walls[lo]), "wall_high_s_median": statistics.median(walls[hi]),
                     "ratio_median_of_pairs": statistics.median(ratios), "ratios": ratios})
    return rows


# ---------------------------------------------------------------------------
# Closed loop: L1 and the circle
# ---------------------------------------------------------------------------


def bench_loop(name, Ns, sensors_list, variants_all, repeats):
    base = apply_overrides(load_scenario(name), plant="truth", basis=BASIS)
    rows = []
    for N in Ns:
        for sensors in sensors_list:
            sc = apply_overrides(base, modes_per_link=N, sensors=sensors)
            variants = [v for v in variants_all if sensors == "sampled" or v not in SAMPLED_ONLY]
            if not variants:
                continue
            runs = {v: [] for v in variants}
            for r in range(repeats):
                order = variants[r % len(variants):] + variants[: r % len(variants)]
                for v in order:
                    if r > 0 and runs[v][0]["status"] != "ok":
                        continue  # refused or diverged: once is enough
                    status, _ = _run(_with_integrator(sc, LOOP_VARIANTS[v]))
                    runs[v].append(status)
                    _log(f"{name} N = {N} {sensors:<7} {v:<26} {status['status']:<8} "
                         + (f"wall {status['wall_time_s']:7.2f} s, RTF {status['realtime_factor']:.3f}"
                            if "wall_time_s" in status else status.get("message", "")))
            for v in variants:
                st = dict(runs[v][0])
                if st["status"] == "ok":
                    walls = [s["wall_time_s"] for s in runs[v]]
                    st["wall_time_s"] = statistics.median(walls)
                    st["wall_time_s_runs"] = walls
                    st["realtime_factor"] = sc.duration / st["wall_time_s"]
                rows.append({"scenario": name, "N": N, "sensors": sensors, "variant": v,
                             "integrator": dataclasses.asdict(_with_integrator(sc, LOOP_VARIANTS[v]).integrator), **st})
    return rows


# ---------------------------------------------------------------------------
# One derivative evaluation
# ---------------------------------------------------------------------------


def _median_call_us(f, calls=1000, rounds=5):
    f()
    ts = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            f()
        ts.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(ts)


def bench_eval_cost(Ns):
    base = apply_overrides(load_scenario("s1_torque_pulse"), basis=BASIS)
    rows = []
    for N in Ns:
        sc = _continuous(apply_overrides(base, modes_per_link=N))
        built = build_scenario(sc)
        rig = built.rig
        ctx = built.diagram.CreateDefaultContext()
        built.plant.set_initial_pose(ctx, np.asarray(sc.initial_pose))
        x = ctx.get_continuous_state_vector().CopyToVector()
        n = rig.n
        fast = FastDynamics(rig, baumgarte_rate=sc.baumgarte_rate)
        q, qd, tau = x[:n].copy(), x[n:].copy() + 0.01, np.array([1.0, 0, 0, 0, 0, 0])
        kernel_us = _median_call_us(lambda: fast.accel(q, qd, tau))
        deriv = built.diagram.AllocateTimeDerivatives()
        state = ctx.get_mutable_continuous_state_vector()
        xs = [x + 1e-9 * k for k in range(2)]  # a new state each call, so that no cache answers it
        k = [0]

        def diagram_eval():
            k[0] ^= 1
            state.SetFromVector(xs[k[0]])
            built.diagram.CalcTimeDerivatives(ctx, deriv)

        diagram_us = _median_call_us(diagram_eval)
        rows.append({"N": N, "n_state": 2 * n, "kernel_us": kernel_us, "diagram_eval_us": diagram_us,
                     "f_max_hz": float(modal_analysis(rig).omega.max() / (2 * np.pi))})
        _log(f"eval cost N = {N}: kernel {kernel_us:.1f} us, diagram {diagram_us:.1f} us")
    return rows


def profile_top10(sc) -> str:
    built = build_scenario(sc)
    pr = cProfile.Profile()
    pr.enable()
    try:
        run_scenario(sc, built=built)
    except SimulationFailedError as err:
        print(f"(profiled run stopped: {err})")
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).sort_stats("tottime").print_stats(10)
    text = buf.getvalue()
    return text[text.index("   ncalls"):] if "   ncalls" in text else text


# ---------------------------------------------------------------------------
# Report
# ---------------------------------------------------------------------------


def figure(s1_rows, loop_rows, path):
    from matplotlib.figure import Figure

    from drake_flexloop.plots import save

    fig = Figure(figsize=(13.0, 4.4), layout="constrained")
    axes = fig.subplots(1, 3)
    ax = axes[0]
    for v in S1_VARIANTS:
        rr = [r for r in s1_rows if r["variant"] == v]
        ax.plot([r["N"] for r in rr], [r["wall_time_s_median"] for r in rr], "o-", label=v)
        bad = [r for r in rr if r["pose_error_2s_m"] > TARGET_POSE_ERR_M]
        ax.plot([r["N"] for r in bad], [r["wall_time_s_median"] for r in bad], "kx", ms=9)
    ax.set_title(f"S1 (2 s), truth plant, {BASIS}\n(x: pose error at 2 s > {TARGET_POSE_ERR_M:g} m)", fontsize=9)
    for ax, sensors in zip(axes[1:], ("ideal", "sampled")):
        for i, v in enumerate(LOOP_VARIANTS):
            rr = [r for r in loop_rows if r["scenario"] == "x_translation_c050" and r["sensors"] == sensors
                  and r["variant"] == v]
            if not rr:
                continue  # not run with these sensors
            ok = [r for r in rr if r["status"] == "ok"]
            label = v
            for status in ("refused", "diverged", "failed"):
                bad = [str(r["N"]) for r in rr if r["status"] == status]
                if bad:
                    label += f"; {status} at N = {', '.join(bad)}"
            ax.plot([r["N"] for r in ok], [r["wall_time_s"] for r in ok], "o-", color=f"C{i}", label=label)
        ax.axhline(4.0, color="0.5", lw=0.8, ls="--")
        ax.text(2, 4.0, " real time", va="bottom", fontsize=8, color="0.4")
        ax.set_title(f"L1 (4 s), truth plant, {sensors} sensors\n(runs that were refused or diverged: "
                     "in the legend)", fontsize=9)
    for ax in axes:
        ax.set_yscale("log")
        ax.set_xlabel("shape functions per link N")
        ax.set_ylabel("wall time (s)")
        ax.set_xticks(sorted({r["N"] for r in s1_rows}))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return save(fig, path)


def print_tables(s1_rows, loop_rows, evals):
    if evals:
        print(f"\n{'N':>3} {'states':>6} {'f_max (Hz)':>10} {'kernel (us)':>11} {'diagram eval (us)':>17}")
        for e in evals:
            print(f"{e['N']:3d} {e['n_state']:6d} {e['f_max_hz']:10.0f} {e['kernel_us']:11.1f} {e['diagram_eval_us']:17.1f}")
    if s1_rows:
        Ns = sorted({r["N"] for r in s1_rows})
        print(f"\nS1, truth plant, {BASIS}: wall time (median), steps, derivative evaluations, payload pose error at 2 s "
              "against runge_kutta5 1e-10 (its halving difference in the last column)")
        print(f"{'variant':<27} {'N':>3} {'wall (s)':>9} {'/N=2':>6} {'steps':>7} {'evals':>8} {'err 2s (m)':>11} "
              f"{'err 2s (rad)':>12} {'ref halving (m)':>15}")
        for v in S1_VARIANTS:
            rr = {r["N"]: r for r in s1_rows if r["variant"] == v}
            for N in Ns:
                r = rr[N]
                ratio = r["wall_time_s_median"] / rr[Ns[0]]["wall_time_s_median"]
                print(f"{v:<27} {N:3d} {r['wall_time_s_median']:9.3f} {ratio:6.2f} {r['num_steps']:7d} "
                      f"{r['num_derivative_evaluations']:8d} {r['pose_error_2s_m']:11.1e} {r['pose_error_2s_rad']:12.1e} "
                      f"{r['reference_halving_2s_m']:15.1e}")
    for name in ("x_translation_c050", "circle"):
        rr = [r for r in loop_rows if r["scenario"] == name]
        if not rr:
            continue
        print(f"\n{name}, truth plant, {BASIS}: status, wall time, real-time factor")
        print(f"{'variant':<28} {'N':>3} {'sensors':<8} {'status':<9} {'wall (s)':>9} {'RTF':>7} {'steps':>7} {'evals':>8}")
        for r in rr:
            if r["status"] == "refused":
                print(f"{r['variant']:<28} {r['N']:3d} {r['sensors']:<8} refused   ({r['message'][:70]}...)")
                continue
            extra = (f"{r['num_steps']:7d} {r['num_derivative_evaluations']:8d}" if r["status"] == "ok"
                     else f"  {r['message'][:60]}")
            print(f"{r['variant']:<28} {r['N']:3d} {r['sensors']:<8} {r['status']:<9} {r['wall_time_s']:9.2f} "
                  f"{r['realtime_factor']:7.3f} {extra}")


def verdict(s1_rows, loop_rows, ratio_rows=()):
    out = {}
    paired = {r["variant"]: r["ratio_median_of_pairs"] for r in ratio_rows}
    Ns = sorted({r["N"] for r in s1_rows})
    if s1_rows and len(Ns) > 1:
        lo, hi = Ns[0], Ns[-1]
        for v in S1_VARIANTS:
            a = next(r for r in s1_rows if r["variant"] == v and r["N"] == lo)
            b = next(r for r in s1_rows if r["variant"] == v and r["N"] == hi)
            ratio = paired.get(v, b["wall_time_s_median"] / a["wall_time_s_median"])
            out[f"S1 {v}"] = {"cost_ratio": ratio, "cost_ratio_from": "paired runs" if v in paired else "medians", "pose_error_2s_m": b["pose_error_2s_m"], "N_low": lo, "N_high": hi,
                              "meets": ratio <= TARGET_COST_RATIO and b["pose_error_2s_m"] <= TARGET_POSE_ERR_M}
    for name in ("x_translation_c050", "circle"):
        rr = [r for r in loop_rows if r["scenario"] == name and r["sensors"] == "sampled"]
        if not rr:
            continue
        hi = max(r["N"] for r in rr)
        for r in rr:
            if r["N"] == hi:
                out[f"{name} N = {hi} sampled {r['variant']}"] = {
                    "status": r["status"], "realtime_factor": r.get("realtime_factor"),
                    "meets": r["status"] == "ok" and r["realtime_factor"] >= TARGET_RTF}
    if ratio_rows:
        print("\nS1 cost ratio N_high / N_low, runs alternating in pairs (median of the pairs' ratios):")
        for r in ratio_rows:
            print(f"  {r['variant']:<20} N = {r['N_low']}: {r['wall_low_s_median']:.3f} s, N = {r['N_high']}: "
                  f"{r['wall_high_s_median']:.3f} s, ratio {r['ratio_median_of_pairs']:.2f} "
                  f"(pairs: {', '.join(f'{x:.2f}' for x in r['ratios'])})")
    print("\ntargets (S1: N_high/N_low cost <= 3 and pose error <= 1e-6 m at 2 s; loops: ok and RTF >= 1):")
    for k, v in out.items():
        desc = (f"ratio {v['cost_ratio']:.2f} ({v['cost_ratio_from']}), error {v['pose_error_2s_m']:.1e} m" if "cost_ratio" in v
                else f"{v['status']}, RTF {v['realtime_factor'] if v['realtime_factor'] is None else round(v['realtime_factor'], 3)}")
        print(f"  {k:<60} {desc:<36} {'meets' if v['meets'] else 'misses'}")
    return out


def _code_version():
    """The git commit of the code measured (with "+dirty" for uncommitted changes), or None outside git."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "drake_flexloop", "models", "diagrams"], cwd=REPO,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--N", type=int, nargs="+", default=[2, 4, 6, 8, 10], help="functions per link (default 2 4 6 8 10)")
    p.add_argument("--repeats", type=int, default=3, help="S1 runs per variant (default 3)")
    p.add_argument("--long-run-s", type=float, default=30.0, help="an S1 run longer than this is timed once (default 30)")
    p.add_argument("--pairs", type=int, default=5, help="alternating N_low/N_high pairs for the S1 cost ratio (default 5)")
    p.add_argument("--l1-repeats", type=int, default=1, help="closed-loop runs per variant (default 1)")
    p.add_argument("--circle-N", type=int, nargs="*", default=[2, 10], help="circle runs (default 2 10; none: skip)")
    p.add_argument("--loop-variants", nargs="+", choices=list(LOOP_VARIANTS), default=list(LOOP_VARIANTS),
                   metavar="NAME", help="closed-loop variants to run (default: all of %s)" % ", ".join(LOOP_VARIANTS))
    p.add_argument("--skip-s1", action="store_true")
    p.add_argument("--skip-l1", action="store_true")
    p.add_argument("--fresh-reference", action="store_true", help="recompute the cached S1 references")
    p.add_argument("--profile", action="store_true", help="cProfile top 10 of the best options at the largest N")
    p.add_argument("--out", default=str(OUT / "truth_cost.json"))
    p.add_argument("--code-version", default=None, help="recorded in the JSON (default: git HEAD of the repository)")
    p.add_argument("--replot", action="store_true", help="only redraw the figure from the JSON at --out")
    a = p.parse_args(argv)
    if a.replot:
        d = json.loads(Path(a.out).read_text())
        print(f"wrote {figure(d['s1'], d['loops'], Path(a.out).with_suffix('.png'))}")
        return 0
    t_start = time.perf_counter()
    evals = bench_eval_cost(a.N)
    s1_rows = [] if a.skip_s1 else bench_s1(a.N, a.repeats, a.long_run_s, a.fresh_reference)
    ratio_rows = [] if a.skip_s1 or len(a.N) < 2 or a.pairs < 1 else bench_s1_ratio(min(a.N), max(a.N), a.pairs)
    loop_rows = []
    if not a.skip_l1:
        loop_rows += bench_loop("x_translation_c050", a.N, ("ideal", "sampled"), a.loop_variants, a.l1_repeats)
        if a.circle_N:
            loop_rows += bench_loop("circle", a.circle_N, ("sampled",), [v for v in CIRCLE_VARIANTS if v in a.loop_variants],
                                    a.l1_repeats)
    print_tables(s1_rows, loop_rows, evals)
    targets = verdict(s1_rows, loop_rows, ratio_rows)
    profiles = {}
    if a.profile:
        hi = max(a.N)
        s1_ok = [r for r in s1_rows if r["N"] == hi and r["pose_error_2s_m"] <= TARGET_POSE_ERR_M]
        if s1_ok:
            best = min(s1_ok, key=lambda r: r["wall_time_s_median"])
            sc = _with_integrator(apply_overrides(load_scenario("s1_torque_pulse"), basis=BASIS, modes_per_link=hi),
                                  S1_VARIANTS[best["variant"]])
            profiles[f"S1 N = {hi} {best['variant']}"] = profile_top10(sc)
        l1_ok = [r for r in loop_rows if r["scenario"] == "x_translation_c050" and r["N"] == hi
                 and r["sensors"] == "sampled" and r["status"] == "ok"]
        if l1_ok:
            best = min(l1_ok, key=lambda r: r["wall_time_s"])
            sc = _with_integrator(apply_overrides(load_scenario("x_translation_c050"), plant="truth", basis=BASIS,
                                                  modes_per_link=hi, sensors="sampled"), LOOP_VARIANTS[best["variant"]])
            profiles[f"L1 N = {hi} sampled {best['variant']}"] = profile_top10(sc)
        for k, v in profiles.items():
            print(f"\ncProfile, {k} (top 10 by own time):\n{v}")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"code_version": a.code_version or _code_version(), "basis": BASIS, "eval_cost": evals, "s1": s1_rows, "s1_cost_ratio": ratio_rows, "loops": loop_rows,
                               "targets": targets, "profiles": profiles,
                               "bench_wall_time_s": time.perf_counter() - t_start}, indent=2))
    print(f"wrote {out}")
    if s1_rows and loop_rows:
        print(f"wrote {figure(s1_rows, loop_rows, out.with_suffix('.png'))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
