"""Benchmark S1 (``diagrams/s1_torque_pulse.yaml``) on the experiment files' basis (issue 12 item 6).

The convergence evidence (2 clamped-free modes: phi at 0.5 s off the converged answer by 3.4e-4 rad;
2 legendre functions: within 5e-6 rad at 2 s) is in the file's comment; it needs runs at 10 and
more functions per link and is not repeated here.
"""

import dataclasses

import numpy as np

from drake_flexloop.experiments.scenario import IntegratorConfig, load_scenario
from drake_flexloop.experiments.simulation import run_scenario


def test_s1_uses_the_basis_of_the_experiment_files():
    """S1 runs on the basis the paper's experiment files use (docs/basis_convergence.md), not the model file's."""
    s1 = load_scenario("s1_torque_pulse")
    assert s1.basis == "legendre"
    for name in ("x_translation_c025", "x_translation_c050", "x_translation_c075", "circle"):
        assert load_scenario(name).basis == s1.basis, name


def test_s1_file_integrator_is_within_its_stated_error():
    """The file's RK3 at 1e-4 keeps the payload pose within 2e-7 m and 1e-6 rad of RK5 at 1e-12 (its comment)."""
    s1 = load_scenario("s1_torque_pulse")
    ref = dataclasses.replace(s1, integrator=IntegratorConfig(scheme="runge_kutta5", accuracy=1e-12, max_step_size=0.01))
    a = np.array(run_scenario(s1).summary["samples"]["rho"])
    b = np.array(run_scenario(ref).summary["samples"]["rho"])
    assert np.abs(a - b)[:, :2].max() < 2e-7
    assert np.abs(a - b)[:, 2].max() < 1e-6
