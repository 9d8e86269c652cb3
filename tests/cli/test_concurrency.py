"""Two commands into one ``--out`` at once: one is refused (exit 2, one line naming the holder), the other's
results are whole and its own.

Two sweeps (the shipped smoke sweep and a three-point one) started together into one folder, and two
``simulate`` runs into one folder, the second started while the first runs (then ended by SIGTERM: 143).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from drake_flexloop.outputs import LOCK_FILE
from drake_flexloop.sweeps import load_sweep
from drake_flexloop.sweeps.spec import point_id

from test_cli_bad_inputs import X, error_lines

SMALL = """name: small
compute: passivity
fixed: {modes_per_link: 2, zeta_s: 0.01, C1: 0.5, y: 0.75, phi: 0.0}
axes:
  mu: [0.6]
  x: [-0.4, -0.3, -0.2]
"""


def _start(argv, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "drake_flexloop.cli", *argv], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def test_two_sweeps_at_once_into_one_folder(tmp_path):
    """smoke and another sweep started together into X: exactly one refused with one line, the other's table
    holds its own points, each once, under its own manifest."""
    (tmp_path / "small.yaml").write_text(SMALL)
    out = tmp_path / "X"
    procs = {name: _start(["sweep", sweep, "--workers", "1", "--out", str(out)], tmp_path)
             for name, sweep in (("smoke", "smoke"), ("small", str(tmp_path / "small.yaml")))}
    results = {name: (p.wait(timeout=300), p.communicate()[1]) for name, p in procs.items()}
    statuses = sorted(status for status, _ in results.values())
    assert statuses == [0, 2], results
    (winner,) = [n for n, (s, _) in results.items() if s == 0]
    (loser,) = [n for n, (s, _) in results.items() if s == 2]
    lines = [ln for ln in error_lines(results[loser][1]) if not ln.startswith("sweep: ")]
    assert len(lines) == 1 and "--out" in lines[0], results[loser][1]
    assert "being written by another run" in lines[0] or "another sweep" in lines[0], lines
    sweep = load_sweep("smoke") if winner == "smoke" else load_sweep(tmp_path / "small.yaml")
    ids = [point_id(p) for p in sweep.points]
    table = pd.read_parquet(out / "results.parquet")
    assert list(table["point_id"]) == ids  # its points only, each once, in order
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["name"] == winner and manifest["point_ids"] == ids
    assert not (out / LOCK_FILE).exists() and not [p for p in out.rglob(".*tmp-*")]


def test_two_simulate_runs_into_one_folder(tmp_path):
    """A second simulate into the folder a first is writing: exit 2 naming the first's pid; the first, ended by
    SIGTERM, exits 143 with one line and leaves neither a set, a temporary nor its lock."""
    out = tmp_path / "out"
    first = _start(["simulate", X, "--plant", "truth", "--duration", "100", "--no-figures", "--out", str(out)],
                   tmp_path)
    try:
        deadline = time.monotonic() + 120
        seen = []
        for line in first.stderr:
            seen.append(line)
            if " t = " in line:
                break
            assert time.monotonic() < deadline, "".join(seen)
        second = _start(["simulate", X, "--no-figures", "--duration", "0.05", "--out", str(out)], tmp_path)
        _, err = second.communicate(timeout=120)
        assert second.returncode == 2, err
        (line,) = error_lines(err)
        assert "being written by another run" in line and f"pid {first.pid}" in line, line
        first.send_signal(signal.SIGTERM)
        _, rest = first.communicate(timeout=60)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 143, rest
    assert error_lines("".join(seen) + rest)[-1] == "drake-flexloop simulate: terminated"
    assert list(tmp_path.iterdir()) == []  # the folder made for the lock is gone with it
