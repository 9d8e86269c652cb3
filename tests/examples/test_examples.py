"""Every script in examples/ runs, as a user would run it, and writes what it says it writes.

Each example is started in a fresh interpreter with ``--out`` a temporary
directory: quickly (``DRAKE_FLEXLOOP_QUICK=1``: shorter runs, fewer modes,
the same steps) in the default test run, and as published (marked slow).
No test asserts a wall time: a machine's load is not a property of the code
(the timings belong to benchmarks/).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]


EXAMPLES = sorted((REPO_ROOT / "examples").glob("*.py"))
#: The files each example writes into --out.
OUTPUTS = {
    "line_tracking.py": ["line_tracking.png"],
    "mode_shape.py": ["mode_shape_1.png"],
    "passivity_vs_mu.py": ["passivity_vs_mu.png"],
    "truth_vs_design.py": ["truth_vs_design.png"],
    "custom_rig.py": ["my_rig.yaml"],
    "own_controller.py": ["own_controller.png"],
}


def run_example(script: Path, out: Path, quick: bool, args=()):
    """Run ``script --out out *args`` in a new interpreter; return the finished process."""
    env = dict(os.environ, MPLBACKEND="Agg", DRAKE_FLEXLOOP_QUICK="1" if quick else "0")
    return subprocess.run([sys.executable, str(script), "--out", str(out), *args], cwd=out, env=env,
                          capture_output=True, text=True, timeout=600)


def check(script: Path, out: Path, quick: bool, args=()):
    proc = run_example(script, out, quick, args)
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    for name in OUTPUTS[script.name]:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, f"{script.name} did not write {name}"
        assert re.search(rf"wrote .*{re.escape(name)}", proc.stdout), proc.stdout
    return proc


def test_every_example_is_listed():
    """Each script in examples/ has its outputs listed here (so none goes untested)."""
    assert {p.name for p in EXAMPLES} == set(OUTPUTS)


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_quickly(script, tmp_path):
    """The example runs in quick mode and writes its files."""
    check(script, tmp_path, quick=True)


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs_in_full(script, tmp_path):
    """The example as published (no quick mode) runs and writes its files."""
    check(script, tmp_path, quick=False)


def test_custom_rig_copy_loads_and_differs(tmp_path):
    """The edited copy of the model file loads strictly and holds the new link length and payload."""
    from drake_flexloop.model.rig_loading import load_rig

    script = REPO_ROOT / "examples" / "custom_rig.py"
    check(script, tmp_path, quick=True)
    p = load_rig(tmp_path / "my_rig.yaml")
    ref = load_rig()
    assert p.bodies.B1.link.length == pytest.approx(0.45)
    assert p.payload.mass == pytest.approx(2 * ref.payload.mass)
    assert p.payload.com_offset == pytest.approx(ref.payload.com_offset)


def test_own_controller_runs_on_the_sampled_sensors(tmp_path):
    """own_controller.py --sensors sampled runs its whole 4 s (about 10 s of wall time) with the sampled loop's
    gains: K_d = 8, the ideal sensors' default, diverges there at 0.59 s."""
    proc = check(REPO_ROOT / "examples" / "own_controller.py", tmp_path, quick=False, args=["--sensors", "sampled"])
    assert "sampled sensors, 4 s; joint PD K_p = 300 N m/rad, K_d = 3 N m s/rad" in proc.stdout, proc.stdout


def test_own_controller_reports_a_diverged_run_in_one_line(tmp_path):
    """Gains the sampled loop cannot take end in one line on stderr and exit status 1, not a traceback."""
    proc = run_example(REPO_ROOT / "examples" / "own_controller.py", tmp_path, quick=False,
                       args=["--sensors", "sampled", "--kd", "8"])
    assert proc.returncode == 1, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "joint-space PD run on sampled sensors" in lines[0] and "diverged at t" in lines[0], lines
    assert "Traceback" not in proc.stderr and not (tmp_path / "own_controller.png").exists()


@pytest.mark.parametrize("script, args", [
    ("mode_shape.py", ["--rho", "5", "5", "0"]),
    ("mode_shape.py", ["--mode", "99"]),
    ("passivity_vs_mu.py", ["--C1", "1.5"]),
    ("custom_rig.py", ["--link-length", "-1"]),
    ("truth_vs_design.py", ["--scenario", "no_such_scenario"]),
], ids=lambda v: v if isinstance(v, str) else " ".join(v))
def test_an_example_refuses_a_bad_value_without_a_traceback(script, args, tmp_path):
    """A value the model refuses ends an example with its error on stderr (the last line) and a non-zero status."""
    proc = run_example(REPO_ROOT / "examples" / script, tmp_path, quick=True, args=args)
    assert proc.returncode in (1, 2), proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith(f"{script}: error: "), proc.stderr
