"""Drake's implicit integrators on the truth plant (issue 12: implicit and explicit agree at N = 2 on S1).

Drake's implicit integrators form their Jacobian by forward differences of
the float derivatives by default, so they use the compiled kernel and never
the numpy AutoDiff path of the truth plant (benchmarks/bench_truth_cost.py).
"""

import dataclasses

import numpy as np

from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, run_scenario
from drake_flexloop.model import dynamics as dyn


def test_radau3_agrees_with_rk3_on_s1_without_autodiff(monkeypatch):
    """S1 at N = 2 (legendre): radau3 in fixed 1 ms steps is within 1e-7 m of the file's RK3 at 2 s, with no AutoDiff evaluation.

    Earlier samples agree to 3e-7 m: there the file's RK3 (1e-4) is itself up
    to 1.6e-7 m off the converged answer, radau3 at 1 ms within 1e-8 m
    (benchmarks/bench_truth_cost.py).
    """
    sc = apply_overrides(load_scenario("s1_torque_pulse"), basis="legendre", modes_per_link=2)
    rk3 = run_scenario(sc).summary["samples"]
    autodiff_calls = []
    original = dyn.forward_dynamics_lilly_orin

    def counting(rig, q, *args, **kwargs):
        if np.asarray(q).dtype == object:
            autodiff_calls.append(1)
        return original(rig, q, *args, **kwargs)

    monkeypatch.setattr(dyn, "forward_dynamics_lilly_orin", counting)
    radau = dataclasses.replace(sc, integrator=dataclasses.replace(
        sc.integrator, scheme="radau3", max_step_size=1e-3, use_error_control=False))
    res = run_scenario(radau).summary
    assert res["samples"]["t"] == rk3["t"]
    diff = np.abs(np.array(res["samples"]["rho"]) - np.array(rk3["rho"]))
    assert diff[-1, :2].max() < 1e-7, diff  # t = 2 s
    assert diff[:, :2].max() < 3e-7, diff
    assert res["num_steps"] == 2000
    assert not autodiff_calls
