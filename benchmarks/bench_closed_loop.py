"""Benchmark C1 (benchmarks/README.md): the closed-loop diagram's speed against its targets.

Three measurements, each a median of 5 on this machine:

1. Per derivative evaluation, design plant, ideal sensors (L1 at N = 2, at
   its start pose): the whole closed-loop diagram (``CalcTimeDerivatives``
   of the root diagram after its state is set, so every cache recomputes),
   as run (the compiled loop, systems/compiled_loop.py: its discrete update
   of K RK3 steps, 3 K evaluations, divided by 3 K; and the same loop as a
   continuous system) and as separate blocks, against the compiled
   plant kernel alone: the design plant's
   whole derivative in one compiled call (``design_plant_rates``), and its
   pieces called one by one (the rigid tree, the loop-closure force, the
   elastic maps and rates of eq. 46), and the MultibodyPlant's own forward
   dynamics (C++), timed in the same run, interleaved. Target: the run's
   diagram <= 3x the plant kernel.
2. Real-time factors of L1 (4 s) and the circle (12 s) at N = 2 on both
   plants, with ideal and with the 1 ms sampled sensors (wall_time_s of the
   run's summary: the simulation only; building and compiling are reported
   apart), as ``run_scenario`` runs them (the compiled loop), and the
   speed-up over the separate blocks: the median of paired ratios, the two
   forms run alternately. Targets: >= 10 (ideal), >= 5 (sampled).
3. The floor a Python system sets: an RK3 run at 1 ms of a trivial
   continuous system with k Python pass-through LeafSystems in its loop, and
   the same with Drake's C++ PassThrough, per derivative evaluation; the
   difference per system is what each Python block of a diagram costs per
   evaluation, whatever it computes.

Also writes the top of a cProfile of L1 (design plant, ideal sensors), by
cumulative time, to build/bench/closed_loop_profile.txt.

Run: .venv/bin/python benchmarks/bench_closed_loop.py [--quick]  (or make bench)
Writes build/bench/closed_loop.json.
"""

import argparse
import cProfile
import dataclasses
import io
import json
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import PassThrough

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.model.dynamics_kernel import closure_force, flexible_modes_joints, modal_rates
from drake_flexloop.model.rigid_tree_kernel import design_plant_rates, rigid_tree_terms

from bench_l1_line import timed_runs  # benchmarks/ is this script's directory, so on sys.path

TARGET_RTF = {"ideal": 10.0, "sampled": 5.0}
TARGET_EVAL_RATIO = 3.0
OUT = Path("build/bench")


def _per_call_us(f, n):
    f()
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return 1e6 * (time.perf_counter() - t0) / n


def evaluation_costs(repeats=5, n=2000):
    """us per derivative evaluation, medians of ``repeats`` interleaved rounds: the compiled loop's diagram, the
    blocks' diagram, the plant's kernels one by one, the MultibodyPlant, the plant in one compiled call."""
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="design", sensors="ideal")
    built = build_scenario(sc)
    # the compiled loop as the runs take it: its own RK3 step, three evaluations per discrete update
    fast = build_scenario(sc, compiled_loop=True)
    fctx = fast.diagram.CreateDefaultContext()
    fast.plant.set_initial_pose(fctx, np.asarray(sc.line.start, dtype=float))
    fx0 = fctx.get_discrete_state(0).CopyToVector()  # group 0: the loop's state
    evals_per_update = 3 * fast.plant.substeps  # K RK3 steps per update

    def compiled_step():
        fctx.get_mutable_discrete_state(0).SetFromVector(fx0)  # invalidates the cached update
        fast.diagram.EvalUniquePeriodicDiscreteUpdate(fctx)

    # and as a continuous system (under any integrator but the fixed-step RK3)
    rk5 = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, scheme="runge_kutta5"))
    cont = build_scenario(rk5, compiled_loop=True)
    cctx = cont.diagram.CreateDefaultContext()
    cont.plant.set_initial_pose(cctx, np.asarray(sc.line.start, dtype=float))
    cx0 = cctx.get_continuous_state_vector().CopyToVector()
    cout = cont.diagram.AllocateTimeDerivatives()

    def compiled_loop():
        cctx.SetContinuousState(cx0)
        cont.diagram.CalcTimeDerivatives(cctx, cout)

    d = built.diagram
    ctx = d.CreateDefaultContext()
    built.plant.set_initial_pose(ctx, np.asarray(sc.line.start, dtype=float))
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    out = d.AllocateTimeDerivatives()

    def diagram():
        ctx.SetContinuousState(x0)  # invalidates every cache entry that depends on the state
        d.CalcTimeDerivatives(ctx, out)

    # The plant's compiled math of one evaluation, on the same state.
    lc = built.plant.rigid_loop.loop_closure
    fm = built.plant.flexible_modes
    fm_ctx = fm.GetMyContextFromRoot(ctx)
    x_rigid = built.plant.rigid_loop.plant.GetPositionsAndVelocities(
        built.plant.rigid_loop.plant.GetMyContextFromRoot(ctx))
    x_modal = fm_ctx.get_continuous_state_vector().CopyToVector()
    geom, alpha = lc.parameters.geometry, lc.parameters.baumgarte_rate
    fmp = fm.parameters
    tau = np.ones(6)
    M, v = np.empty((6, 6)), np.empty(15)
    G, joints, rates = np.empty((fm._n_e, 6)), np.empty(12), np.empty(2 * fm._n_e)

    def kernel():
        _, Cv, J, Jdv, g, _ = rigid_tree_terms(x_rigid, geom, M, v)
        closure_force(M, Cv, J, Jdv, g, x_rigid[6:], tau, alpha)
        flexible_modes_joints(fmp.geometry, fmp.tips, x_rigid[:6], x_rigid[6:], x_modal, G, joints)
        modal_rates(G, tau, x_modal, fmp.Mh_inv, fmp.Minv_K, fmp.Minv_D, rates)

    mbp = built.plant.rigid_loop.plant
    mctx = mbp.CreateDefaultContext()
    mbp.SetPositionsAndVelocities(mctx, x_rigid)
    mbp.get_actuation_input_port().FixValue(mctx, tau)
    mbp.get_applied_generalized_force_input_port().FixValue(mctx, np.zeros(6))
    mderiv = mbp.AllocateTimeDerivatives()

    def multibody():
        mctx.SetContinuousState(x_rigid)
        mbp.CalcTimeDerivatives(mctx, mderiv)

    x_plant = np.concatenate([x_rigid, x_modal])
    plant_rates = np.empty_like(x_plant)

    def fused():
        design_plant_rates(x_plant, tau, geom, alpha, fmp.geometry, fmp.tips, fmp.Mh_inv, fmp.Minv_K, fmp.Minv_D,
                           plant_rates)

    rows = {"compiled_step_per_evaluation": [], "compiled_loop": [], "diagram": [], "kernel": [], "multibody": [],
            "fused_plant": []}
    for _ in range(repeats):
        rows["compiled_step_per_evaluation"].append(_per_call_us(compiled_step, n) / evals_per_update)
        rows["compiled_loop"].append(_per_call_us(compiled_loop, 10 * n))
        rows["diagram"].append(_per_call_us(diagram, n))
        rows["kernel"].append(_per_call_us(kernel, 20 * n))
        rows["multibody"].append(_per_call_us(multibody, 5 * n))
        rows["fused_plant"].append(_per_call_us(fused, 20 * n))
    return {k: statistics.median(v) for k, v in rows.items()}


def realtime_factors(repeats=5, names=("x_translation_c050", "circle")):
    """Rows: scenario, plant, sensors, median wall time (s), real-time factor, evaluations, compile time, and the
    speed-up over the separate blocks (median of paired ratios, the two run alternately)."""
    rows = []
    for name in names:
        base = load_scenario(name)
        for plant in ("design", "truth"):
            for sensors in ("ideal", "sampled"):
                sc = apply_overrides(base, plant=plant, sensors=sensors, modes_per_link=2)
                print(f"{name}: {plant} plant, {sensors} sensors ...", file=sys.stderr, flush=True)
                walls, block_walls, compiles = [], [], []
                for _ in range(repeats):
                    res, w, _, c = timed_runs(sc, 1)
                    walls += w
                    compiles += c
                    block_walls += timed_runs(sc, 1, compiled_loop=False)[1]
                wall = statistics.median(walls)
                rtf = sc.duration / wall
                rows.append({"scenario": name, "plant": plant, "sensors": sensors, "duration_s": sc.duration,
                             "wall_time_s_median": wall, "wall_times_s": walls, "realtime_factor": rtf,
                             "target_realtime_factor": TARGET_RTF[sensors],
                             "target_met": rtf >= TARGET_RTF[sensors],
                             "blocks_wall_times_s": block_walls,
                             "speedup_over_blocks": statistics.median(b / w for b, w in zip(block_walls, walls)),
                             "derivative_evaluations": res.summary["num_derivative_evaluations"],
                             "steps": res.summary["num_steps"], "compile_time_s_median": statistics.median(compiles),
                             "rms_error_mm": 1e3 * res.summary["rms_error_m"]})
    return rows


class _PyPass(LeafSystem):
    def __init__(self, n):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", n)
        self.DeclareVectorOutputPort("y", n, lambda c, o: o.SetFromVector(self._u.Eval(c)))


class _PyPlant(LeafSystem):
    def __init__(self, n):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", n)
        self.DeclareContinuousState(n)
        self.DeclareVectorOutputPort("x", n, lambda c, o: o.SetFromVector(c.get_continuous_state_vector().get_value()),
                                     prerequisites_of_calc={self.xc_ticket()})

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(-self._u.Eval(context))


def _chain_us_per_eval(k, python: bool):
    b = DiagramBuilder()
    plant = b.AddSystem(_PyPlant(6))
    prev = plant.get_output_port()
    for _ in range(k):
        s = b.AddSystem(_PyPass(6) if python else PassThrough(6))
        b.Connect(prev, s.get_input_port())
        prev = s.get_output_port()
    b.Connect(prev, plant.get_input_port())
    d = b.Build()
    sim = Simulator(d)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=1e-3,
                                         use_error_control=False), sim)
    sim.get_mutable_context().SetContinuousState(np.ones(6))
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(2.0)
    wall = time.perf_counter() - t0
    return 1e6 * wall / sim.get_integrator().get_num_derivative_evaluations()


def python_system_floor(repeats=5, k=8):
    """us per derivative evaluation per Python pass-through system, against Drake's C++ PassThrough (medians)."""
    per = []
    for _ in range(repeats):
        py, cxx = _chain_us_per_eval(k, True), _chain_us_per_eval(k, False)
        per.append((py - cxx) / k)
    return statistics.median(per)


def profile_top(n=10):
    sc = apply_overrides(load_scenario("x_translation_c050"), plant="design", sensors="ideal")
    built = build_scenario(sc, compiled_loop=True)
    pr = cProfile.Profile()
    pr.enable()
    run_scenario(sc, built=built)
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).sort_stats("cumulative").print_stats(n)
    return buf.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="L1 only, 3 repeats (a smoke run, not the benchmark)")
    args = ap.parse_args(argv)
    repeats = 3 if args.quick else 5
    OUT.mkdir(parents=True, exist_ok=True)
    costs = evaluation_costs(repeats)
    floor = python_system_floor(repeats)
    rows = realtime_factors(repeats, ("x_translation_c050",) if args.quick else ("x_translation_c050", "circle"))
    (OUT / "closed_loop_profile.txt").write_text(profile_top(10))
    ratio = costs["compiled_step_per_evaluation"] / costs["fused_plant"]
    print(f"per derivative evaluation (design plant, ideal sensors, L1 N = 2; medians of {repeats}):")
    print(f"  the run's diagram (the compiled loop's RK3 step / 3) {costs['compiled_step_per_evaluation']:.1f} us; "
          f"the plant kernel in one call (design_plant_rates) {costs['fused_plant']:.1f} us; ratio {ratio:.2f} "
          f"(target <= {TARGET_EVAL_RATIO:g}: {'met' if ratio <= TARGET_EVAL_RATIO else 'MISSED'})")
    print(f"  the compiled loop as a continuous system (under Drake's integrators): {costs['compiled_loop']:.1f} us "
          f"per evaluation, {costs['compiled_loop'] / costs['fused_plant']:.2f} times the plant kernel")
    print(f"  the separate blocks' diagram {costs['diagram']:.1f} us; the plant's kernels one by one "
          f"{costs['kernel']:.1f} us; MultibodyPlant forward dynamics {costs['multibody']:.1f} us")
    print(f"  one Python LeafSystem in the loop costs {floor:.1f} us per evaluation (pass-through, against C++)")
    print(f"{'scenario':20s}{'plant':8s}{'sensors':9s}{'wall s':>8s}{'RTF':>7s}{'target':>9s}{'x blocks':>9s}"
          f"{'evals':>8s}{'compile s':>10s}")
    for r in rows:
        target = ('met ' if r['target_met'] else 'MISS ') + format(r['target_realtime_factor'], 'g')
        print(f"{r['scenario']:20s}{r['plant']:8s}{r['sensors']:9s}{r['wall_time_s_median']:8.2f}"
              f"{r['realtime_factor']:7.2f}{target:>9s}{r['speedup_over_blocks']:9.2f}"
              f"{r['derivative_evaluations']:8d}{r['compile_time_s_median']:10.2f}")
    (OUT / "closed_loop.json").write_text(json.dumps({
        "repeats": repeats, "per_evaluation_us": costs, "compiled_loop_over_plant_kernel": ratio,
        "target_diagram_over_kernel": TARGET_EVAL_RATIO, "python_system_us_per_evaluation": floor,
        "realtime": rows}, indent=2))
    print(f"wrote {OUT / 'closed_loop.json'} and {OUT / 'closed_loop_profile.txt'}")


if __name__ == "__main__":
    main()
