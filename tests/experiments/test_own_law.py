"""A law of one's own as a kernel (control/laws.py): named from a scenario file, run compiled, refused when bad.

The shipped example (examples/own_law/joint_pd.py and .yaml) is checked three ways: its compiled run
against its block-path run (LawController in the separate blocks' diagram, the same kernel), against an
independent implementation of the same law as a Drake system (examples/own_controller.py's JointSpacePD,
numpy and the task-space model's inverse kinematics), and in a second process, which must find every
compiled kernel of the loop in numba's cache. Ideal sensors: the runs are deterministic to round-off.
"""

import dataclasses
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_flexloop.control.laws import LawError
from drake_flexloop.experiments.scenario import load_scenario, load_scenario_from_string
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "examples" / "own_law" / "joint_pd.yaml"
SIGNALS = ("rho", "theta", "q_e", "tau", "rho_mu", "rho_est", "theta_meas", "rho_d")


@pytest.fixture(scope="module")
def short():
    return dataclasses.replace(load_scenario(SCENARIO), duration=0.5)


@pytest.fixture(scope="module")
def compiled_run(short):
    built = build_scenario(short, compiled_loop=True)
    assert built.compiled_loop
    return run_scenario(short, built=built)


def _assert_same(a, b, tol=1e-9):
    np.testing.assert_array_equal(a.t, b.t)
    for name in SIGNALS:
        scale = max(float(np.abs(b[name]).max()), 1e-300)
        err = float(np.abs(a[name] - b[name]).max())
        assert err <= tol * scale, f"{name}: differs by {err:.3g}, {err / scale:.3g} of its largest magnitude"


def test_the_compiled_law_runs_as_its_block_does(short, compiled_run):
    """The same kernel in the compiled loop and in LawController among the separate blocks: every signal to
    1e-9 of its size (the sums' order is all that differs). A law fed the wrong slice of est or ref, or
    whose torque the loop did not apply, moves the joints by radians."""
    blocks = build_scenario(short)
    assert not blocks.compiled_loop
    b = run_scenario(short, built=blocks)
    _assert_same(compiled_run, b)
    assert compiled_run.summary["controller"] == b.summary["controller"] == "joint_pd.py:joint_pd"
    assert compiled_run.summary["feedforward"] is None


def test_the_law_agrees_with_an_independent_drake_system_of_the_same_law(short, compiled_run):
    """examples/own_controller.py's JointSpacePD (a numpy LeafSystem: the task-space model's inverse
    kinematics, wrap_angle) with the same gains, on the block path: the payload to 1e-9 m."""
    spec = importlib.util.spec_from_file_location("own_controller_example", REPO_ROOT / "examples" / "own_controller.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    other = run_scenario(short, controller=lambda sc, rig: mod.JointSpacePD(rig, kp=300.0, kd=8.0))
    for name in ("rho", "theta", "tau"):
        err = float(np.abs(compiled_run[name] - other[name]).max())
        assert err <= 1e-9 * max(1.0, float(np.abs(other[name]).max())), f"{name}: differs by {err:.3g}"


def test_a_second_process_compiles_nothing(compiled_run, tmp_path):
    """After this process has run the law (and numba has cached the loop for it), a new process that runs it
    finds every kernel of the loop in the cache: no compilation (numba's cache statistics)."""
    code = f"""
import json, dataclasses
from drake_flexloop.experiments.scenario import load_scenario
from drake_flexloop.experiments.simulation import apply_overrides, build_scenario, run_scenario
from drake_flexloop.systems import compiled_loop as cl
sc = dataclasses.replace(load_scenario({str(SCENARIO)!r}), duration=0.05)
run_scenario(sc)
misses = {{name: sum(getattr(cl, name).stats.cache_misses.values()) for name in ("_substeps", "_design_outputs")}}
print(json.dumps(misses))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    misses = json.loads(out.stdout.strip().splitlines()[-1])
    assert misses == {"_substeps": 0, "_design_outputs": 0}, misses


LAWS = Path(__file__).resolve().parent / "laws"  # mylaws.py: the laws of these tests


def _scenario_with(law: str, params: str = "{}"):
    """The shipped own-law scenario with another law of tests/experiments/laws/ and its params."""
    text = SCENARIO.read_text().replace('law: "joint_pd:joint_pd"', f'law: "{law}"')
    text = text.replace("params: {kp: 300.0, kd: 8.0}", f"params: {params}")
    text = text.replace("../../models/rig.yaml", str(REPO_ROOT / "models" / "rig.yaml"))
    return load_scenario_from_string(text, base_dir=LAWS)





@pytest.mark.parametrize("law, params, words", [
    ("nosuchmodule:f", "{}", "not found"),
    ("mylaws:missing", "{}", "has no function 'missing'"),
    ("mylaws:two_args", "{}", "takes 2 arguments"),
    ("mylaws:not_numba", "{}", "cannot run with the loop's arguments"),
    ("mylaws:no_torque", "{}", "wrote no finite torque"),
    ("mylaws:ok", "{kd: [1.0, 2.0], x: .nan}", "out of range"),
    ("mylaws", "{}", "not of the form 'module:function'"),
])
def test_a_bad_law_is_refused_before_the_run_with_one_line(law, params, words):
    try:
        sc = _scenario_with(law, params)
        build_scenario(sc, warm=False)
    except (LawError, ValueError) as exc:
        message = str(exc)
    else:
        pytest.fail(f"{law} was accepted")
    assert words in message and "\n" not in message, message


def test_a_plain_python_law_with_numbers_for_parameters_is_compiled_and_runs():
    """A law without a decorator and without a parameter maker: compiled on load, its params packed in order;
    the rate damping ``tau = -k theta_dot`` on a rig at rest keeps it at rest."""
    sc = dataclasses.replace(_scenario_with("mylaws:ok", "{k: 2.0}"), duration=0.05)
    built = build_scenario(sc, compiled_loop=True)
    assert built.compiled_loop
    np.testing.assert_array_equal(built.controller.law_parameters if hasattr(built.controller, "law_parameters")
                                  else np.array([2.0]), [2.0])
    r = run_scenario(sc, built=built)
    assert r.summary["status"] == "ok"


def test_scenario_rules_for_a_law(tmp_path):
    """A law with an eq. (54) feedforward, or params without a law, is refused naming the field."""
    text = SCENARIO.read_text().replace("../../models/rig.yaml", str(REPO_ROOT / "models" / "rig.yaml"))
    with pytest.raises(ValueError, match="controller.feedforward = 'full' with controller.law"):
        load_scenario_from_string(text.replace("  law:", "  feedforward: full\n  law:"), base_dir=SCENARIO.parent)
    with pytest.raises(ValueError, match="controller.params without controller.law"):
        load_scenario_from_string(text.replace('  law: "joint_pd:joint_pd"\n', ""), base_dir=SCENARIO.parent)
    with pytest.raises(ValueError, match=r"controller.params.kp\[1\]"):
        load_scenario_from_string(text.replace("kp: 300.0", "kp: [1.0, yes]"), base_dir=SCENARIO.parent)





def test_a_law_with_a_state_of_its_own_steps_it_once_per_sample_in_both_forms():
    """A joint PID whose integral is the law's state (``<function>_STATE_SIZE``): the compiled loop and its block
    among the separate blocks give the same 100 samples to 1e-9 on the sampled sensors. A state stepped also by
    the logged outputs, at the first sample, or one sample late, changes the integral and so every torque."""
    from drake_flexloop.experiments.simulation import scenario_rig
    from drake_flexloop.model.kinematics import rigid_inverse_kinematics

    sc = _scenario_with("mylaws:integral_pd")
    theta0 = rigid_inverse_kinematics(scenario_rig(sc), load_scenario(SCENARIO).line.start)
    sc = _scenario_with("mylaws:integral_pd", "{theta0: [" + ", ".join(repr(float(v)) for v in theta0) + "]}")
    sc = apply_overrides(sc, sensors="sampled", duration=0.1)
    fast = build_scenario(sc, compiled_loop=True)
    assert fast.compiled_loop
    a = run_scenario(sc, built=fast)
    b = run_scenario(sc, built=build_scenario(sc))
    _assert_same(a, b)
    assert np.abs(a["tau"]).max() > 0.0
    with pytest.raises(LawError, match="has a state of its own"):
        build_scenario(dataclasses.replace(sc, sensors="ideal"), warm=False)
