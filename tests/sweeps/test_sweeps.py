"""Sweeps (drake_flexloop.sweeps): strict sweep files, the Dask runner, its one table, resuming, failed points.

The runs use the shipped smoke sweep (24 passivity points at N = 2) on two
worker processes: embedded (a LocalCluster of the runner's own) and on a
scheduler given by its address, with the same table; a sweep killed after
its first batch and rerun into the same folder holds each point once, the
first run's rows untouched.
"""

import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from drake_flexloop import cli
from drake_flexloop.sweeps import load_sweep, load_sweep_text, read_results, run_sweep
from drake_flexloop.sweeps.runner import SweepOutError, batches_of
from drake_flexloop.sweeps.spec import SweepFileError, point_id

FIGURES = ["nu", "nu_frequency_hz", "asymmetry", "first_frequency_hz"]


@pytest.fixture(scope="module")
def smoke():
    return load_sweep("smoke")


@pytest.fixture(scope="module")
def embedded(smoke, tmp_path_factory):
    """The smoke sweep's table from the embedded cluster of two workers."""
    return run_sweep(smoke, tmp_path_factory.mktemp("embedded") / "smoke", workers=2, progress=False)


def test_smoke_sweep_is_a_grid_of_at_least_20_points(smoke):
    assert smoke.compute == "passivity" and len(smoke.points) >= 20
    assert len({point_id(p) for p in smoke.points}) == len(smoke.points)
    mus = sorted({p["mu"] for p in smoke.points})
    np.testing.assert_allclose(mus, np.linspace(0.5, 1.0, 6))  # the range's num values, ends included
    assert all(p["modes_per_link"] == 2 for p in smoke.points)


def test_embedded_cluster_gives_one_row_per_point_in_order(smoke, embedded):
    assert len(embedded) == len(smoke.points)
    assert list(embedded["point_id"]) == [point_id(p) for p in smoke.points]
    assert (embedded["status"] == "ok").all()
    np.testing.assert_allclose(embedded["mu"], [p["mu"] for p in smoke.points])
    # nu < 0 for mu < 1 at zeta_s = 0.01 is not asserted here (that is the passivity tests'); the rows are finite
    assert np.isfinite(embedded["nu"]).all() and (embedded["wall_time_s"] > 0).all()


def test_a_scheduler_by_address_gives_the_same_table(smoke, embedded, tmp_path):
    """A scheduler and two worker processes started here, reached by the runner through the address alone."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                      scheduler_port=0) as cluster:
        table = run_sweep(smoke, tmp_path / "smoke", scheduler=cluster.scheduler_address, progress=False)
    assert list(table["point_id"]) == list(embedded["point_id"])
    for col in FIGURES:  # the same computation on another process: the same floats
        np.testing.assert_array_equal(table[col].to_numpy(), embedded[col].to_numpy())


def _command_after_its_first_part(out, *, workers: int, stderr):
    """``drake-flexloop sweep smoke --out out`` started in a session of its own (so a signal to its group reaches
    its workers too), returned once it has written a part; killed (the group) if it ends before or writes none
    in 240 s."""
    proc = subprocess.Popen([sys.executable, "-m", "drake_flexloop.cli", "sweep", "smoke", "--out", str(out),
                             "--workers", str(workers)], stdout=subprocess.DEVNULL, stderr=stderr, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not list((out / "parts").glob("part-*.parquet")) if (out / "parts").is_dir() else True:
            assert proc.poll() is None, "the sweep ended before its first part was seen"
            assert time.monotonic() < deadline, "no batch written in 240 s"
            time.sleep(0.2)
    except BaseException:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return proc


def test_a_sweep_killed_after_a_batch_resumes_with_each_point_once(smoke, tmp_path):
    """The command killed (SIGKILL, its workers too) once it has written a part; the rerun keeps that part's
    rows as they were (their wall times, which a rerun would change) and runs the rest."""
    out = tmp_path / "smoke"
    proc = _command_after_its_first_part(out, workers=1, stderr=subprocess.DEVNULL)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first = read_results(out)
    assert 0 < len(first) < len(smoke.points) and not (out / "results.parquet").exists()
    table = run_sweep(smoke, out, workers=2, progress=False)
    assert len(table) == len(smoke.points) and table["point_id"].is_unique
    kept = table.set_index("point_id").loc[first["point_id"], "wall_time_s"]
    np.testing.assert_array_equal(kept.to_numpy(), first["wall_time_s"].to_numpy())
    assert not list((out / "parts").glob("part-*.parquet"))  # one table, no parts left beside it


def test_ctrl_c_exits_130_with_one_line_and_no_worker_traceback(tmp_path):
    """SIGINT to the command's whole process group (a terminal's Ctrl-C reaches the workers too) once a part is
    written: exit 130, the one line of the command, no traceback from a worker or the scheduler, the parts
    kept for a rerun."""
    out = tmp_path / "smoke"
    proc = _command_after_its_first_part(out, workers=2, stderr=subprocess.PIPE)
    try:
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("sweep: ")]
    assert proc.returncode == 130, err
    assert lines == ["drake-flexloop sweep: interrupted"], err
    assert list((out / "parts").glob("part-*.parquet"))


_LOGS_ON_A_WORKER_AND_THE_SCHEDULER = """
import logging
from drake_flexloop.parallel import dask_session
with dask_session(workers=1) as (client, _):
    client.run(lambda: logging.getLogger("distributed.worker").error("heartbeat failed (worker)"))
    logging.getLogger("distributed.scheduler").error("gather failed (scheduler)")
print("done")
"""


def test_the_embedded_cluster_logs_nothing_below_critical():
    """An ERROR record on a worker's and on the scheduler's Dask logger, as Dask's shutdown writes when a
    worker's heartbeat races the closing scheduler, reaches no terminal: the commands' one line stays alone
    on a Ctrl-C (the test above meets that race only now and then)."""
    proc = subprocess.run([sys.executable, "-c", _LOGS_ON_A_WORKER_AND_THE_SCHEDULER], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.split() == ["done"], proc.stderr
    assert "failed" not in proc.stderr, proc.stderr


def test_a_point_that_raises_is_recorded_and_the_others_finish(tmp_path):
    sweep = load_sweep_text("""
compute: passivity
fixed: {modes_per_link: 2, y: 0.75}
axes:
  x: [-0.3, 5.0, -0.2]   # 5 m: beyond the arms' reach
""", source="reach.yaml")
    table = run_sweep(sweep, tmp_path / "reach", workers=2, progress=False)
    assert list(table["status"]) == ["ok", "failed", "ok"]
    assert "reach" in table["error"][1] and table["error"].isna()[[0, 2]].all()
    assert np.isfinite(table["nu"][[0, 2]]).all()


def test_a_folder_of_another_sweep_is_refused(tmp_path):
    """A folder holds one sweep's results: another sweep (or a folder of other files) is refused, not mixed in."""
    one = load_sweep_text("compute: passivity\nfixed: {modes_per_link: 1}\naxes:\n  mu: [0.7]\n", source="one.yaml")
    two = load_sweep_text("compute: passivity\nfixed: {modes_per_link: 1}\naxes:\n  mu: [0.8]\n", source="two.yaml")
    out = tmp_path / "sweep"
    run_sweep(one, out, workers=1, progress=False)
    with pytest.raises(SweepOutError, match="holds the results of another sweep"):
        run_sweep(two, out, workers=1, progress=False)
    assert len(pd.read_parquet(out / "results.parquet")) == 1
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(SweepOutError, match="not empty"):
        run_sweep(two, mine, workers=1, progress=False)


def test_batches_cover_every_point_once(smoke):
    for workers in (1, 2, 7):
        batches = batches_of(smoke, list(smoke.points), workers)
        flat = [point_id(p) for b in batches for p in b]
        assert flat == [point_id(p) for p in smoke.points]
        assert len(batches) >= min(len(smoke.points), 2 * workers)  # every worker gets work


def test_batches_shrink_towards_the_end_so_the_workers_finish_together():
    """Guided sizes on 10,000 points: capped at the task length, never growing, and ending in single points,
    so the last tasks are short (the tail a worker waits for is one point, not a full batch)."""
    from drake_flexloop.sweeps.runner import AUTO_TASK_S, POINT_COST_S

    big = load_sweep("passivity_10k")
    sizes = [len(b) for b in batches_of(big, list(big.points), 2)]
    assert sum(sizes) == 10_000 and sizes[0] == int(np.ceil(AUTO_TASK_S / POINT_COST_S["passivity"]))
    assert all(a >= b for a, b in zip(sizes, sizes[1:])) and sizes[-1] == 1


def test_log_ranges_figures_and_fixed_settings_load_as_written():
    """spacing: log is a geometric range (ends included); a figure is kept; with_fixed re-loads the file with
    a setting added, checked as strictly (an out-of-range value names its field)."""
    from drake_flexloop.sweeps.spec import with_fixed

    sw = load_sweep_text("compute: passivity\naxes:\n  payload_scale: {start: 0.1, stop: 1000, num: 5, "
                         "spacing: log}\nfigure: nu_vs_payload\n")
    np.testing.assert_allclose([p["payload_scale"] for p in sw.points], [0.1, 1.0, 10.0, 100.0, 1000.0], rtol=1e-12)
    assert sw.figure == "nu_vs_payload"
    n5 = with_fixed(sw, modes_per_link=5, model=None)
    assert {p["modes_per_link"] for p in n5.points} == {5} and n5.figure == "nu_vs_payload"
    with pytest.raises(SweepFileError, match="fixed.mu: 2.0 is out of range"):
        with_fixed(sw, mu=2.0)


@pytest.mark.parametrize("text, field", [
    ("compute: passivity\naxes:\n  muu: [0.5]\n", "axes.muu: unknown override"),
    ("compute: passivity\naxes:\n  mu: []\n", "axes.mu: the list is empty"),
    ("compute: passivity\naxes:\n  mu: {start: 0.5, stop: 1.0, num: 0}\n", "axes.mu.num: 0 is out of range"),
    ("compute: passivity\nfixed:\n  plant: truth\naxes:\n  mu: [0.5]\n", "fixed.plant: unknown override"),
    ("compute: passivity\naxis:\n  mu: [0.5]\n", "axis: unknown field"),
    ("compute: passivity\naxes:\n  mu: [1.5]\n", "axes.mu: 1.5 is out of range; valid: [0, 1]"),
    ("compute: simulate\naxes:\n  plant: [truth, rigid]\n", "axes.plant: 'rigid' is not one of design, truth"),
    ("compute: simulate\naxes:\n  reference: [exact]\n",
     "axes.reference: 'exact' is not one of rigid, static, dynamic, settled"),
    ("compute: passivity\nsampling: random\naxes:\n  mu: {uniform: [0.9, 0.5]}\nsamples: 3\n",
     "axes.mu.uniform: [0.9, 0.5] is empty"),
    ("compute: stepping\naxes:\n  mu: [0.5]\n", "compute: 'stepping' is not one of"),
    ("compute: passivity\naxes:\n  payload_scale: {start: 0, stop: 10, num: 3, spacing: log}\n",
     "axes.payload_scale: a log range from 0 to 10; valid: start > 0"),
    ("compute: passivity\naxes:\n  mu: {start: 0.1, stop: 1, num: 3, spacing: cubic}\n",
     "axes.mu.spacing: 'cubic' is not linear or log"),
    ("compute: passivity\naxes:\n  mu: [0.5]\nfigure: bode\n", "figure: 'bode' is not one of"),
    ("compute: passivity\naxes:\n  method: [bode]\n", "axes.method: 'bode' is not one of linearize, modal"),
    ("compute: passivity\naxes:\n  mu: [0.5, 0.6, 0.5]\n", "axes: 1 point repeats another (e.g. {'mu': 0.5})"),
    ("compute: passivity\nsampling: random\nsamples: 10\naxes:\n  mu: [0.5, 0.6]\n", "axes: 8 points repeat"),
    ("compute: passivity\naxes:\n  mu: [0.5]\nfigure: monte_carlo\n",
     "figure: monte_carlo draws simulate points, not passivity"),
    ("compute: passivity\naxes:\n  mu: [0.5]\nfigure: nu_workspace\n", "figure: nu_workspace needs the setting x"),
    ("compute: passivity\nfixed:\n  modes_per_link: .nan\naxes:\n  mu: [0.5]\n",
     "fixed.modes_per_link: nan is not an integer"),
    ("compute: simulate\naxes:\n  seed: {start: 1, stop: 1000000, num: 3}\n",
     "axes.seed: the range 1 to 1e+06 in 3 is not integers"),
    ("compute: passivity\naxes:\n  zeta_s: [1e-3]\n", "axes.zeta_s[0]: '1e-3' is not a number (YAML reads"),
])
def test_bad_sweep_files_exit_2_naming_the_field(tmp_path, capsys, text, field):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(SweepFileError, match=re.escape(field)):
        load_sweep(path)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and field in err[0] and not (tmp_path / "out").exists()


def test_bad_out_and_scheduler_exit_2_with_one_line_and_no_folder(tmp_path, capsys):
    """An --out that is a file or under one, and a scheduler address that is malformed or does not answer:
    exit 2, one line naming the flag, and no sweep folder left behind."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    cases = [(["--out", str(afile)], "--out"), (["--out", str(afile / "sub")], "--out"),
             (["--out", str(tmp_path / "s1"), "--scheduler", "nonsense"], "--scheduler nonsense"),
             (["--out", str(tmp_path / "s2"), "--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1")]
    for flags, named in cases:
        assert cli.main(["sweep", "smoke", *flags]) == 2, flags
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and named in err[0], err
    assert not (tmp_path / "s1").exists() and not (tmp_path / "s2").exists()


def test_a_folder_named_like_a_shipped_sweep_does_not_hide_it(tmp_path, monkeypatch):
    """'sweep smoke --out smoke' run from the folder holding ./smoke resumes the shipped sweep, not the folder."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "smoke").mkdir()
    assert load_sweep("smoke").name == "smoke" and len(load_sweep("smoke").points) == 24


def test_a_sweep_whose_points_all_fail_writes_its_table_and_no_figure(tmp_path, capsys):
    """Every point unreachable: the table holds them as failed, the command exits 0 and says why there is no
    figure (nothing to draw), instead of a traceback."""
    path = tmp_path / "far.yaml"
    path.write_text("name: far\ncompute: passivity\nfixed:\n  x: 5.0\n  y: 5.0\naxes:\n  mu: [0.5, 0.6]\n"
                    "figure: nu_vs_mu\n")
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "far"), "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 points (0 ok, 2 failed" in out and "no point ok, so no nu_vs_mu.png" in out
    assert not (tmp_path / "far" / "nu_vs_mu.png").exists()
    assert (read_results(tmp_path / "far")["status"] == "failed").all()


def test_random_samples_are_the_seeds(tmp_path):
    text = """
compute: simulate
sampling: random
samples: 50
seed: 7
axes:
  payload_scale: {uniform: [0.95, 1.05]}
  seed: [1, 2, 3]
"""
    a, b = load_sweep_text(text), load_sweep_text(text)
    assert [point_id(p) for p in a.points] == [point_id(p) for p in b.points]
    scales = np.array([p["payload_scale"] for p in a.points])
    assert scales.min() >= 0.95 and scales.max() <= 1.05 and scales.std() > 0.01
    c = load_sweep_text(text.replace("seed: 7", "seed: 8"))
    assert [p["payload_scale"] for p in c.points] != list(scales)


def test_every_shipped_sweep_loads_and_the_help_and_errors_name_them(capsys):
    """Each file of sweeps/ loads strictly (the shipped maps, the 10k map, the Monte Carlo); `sweep --help` and
    the error for an unknown name list every one of them."""
    from drake_flexloop.sweeps.spec import shipped_sweeps

    names = shipped_sweeps()
    assert {"smoke", "passivity_10k", "monte_carlo_l1", "closed_loop_study"} <= set(names)
    assert len(load_sweep("passivity_10k").points) == 10_000 and len(load_sweep("monte_carlo_l1").points) == 200
    for name in names:
        load_sweep(name)
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert all(name in helptext for name in names), [n for n in names if n not in helptext]
    assert cli.main(["sweep", "no_such_sweep"]) == 2
    err = capsys.readouterr().err
    assert all(name in err for name in names)
