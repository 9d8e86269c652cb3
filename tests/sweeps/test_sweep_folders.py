"""A sweep folder holds one sweep's rows: a part of another sweep, a corrupt part or table is set aside (renamed,
one line) and its points run again; a full disk leaves no temporary; a killed run's temporaries go with the next.

The runs use a two-point cut of the smoke sweep on an in-process cluster (one thread), so each takes a second.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import pandas as pd
import pytest

from drake_flexloop.outputs import LOCK_FILE, OutWriteError
from drake_flexloop.sweeps import load_sweep_text, run_sweep
from drake_flexloop.sweeps import runner
from drake_flexloop.sweeps.spec import point_id

TINY = """name: tiny
compute: passivity
fixed: {modes_per_link: 2, zeta_s: 0.01, C1: 0.5, y: 0.75, phi: 0.0}
axes:
  mu: [0.5]
  x: [-0.4, -0.3]
"""
OTHER = TINY.replace("name: tiny", "name: other").replace("x: [-0.4, -0.3]", "x: [-0.2]")


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster, \
            Client(cluster) as c:
        yield c


@pytest.fixture
def tiny():
    return load_sweep_text(TINY)


def _run(sweep, out, client):
    return run_sweep(sweep, out, client=client, progress=False)


def _ids(sweep):
    return [point_id(p) for p in sweep.points]


def test_a_corrupt_table_is_set_aside_and_run_again(tiny, tmp_path, client, capsys):
    """Garbage bytes as results.parquet: one stderr line, the file renamed, the points run again, the table
    whole; no pyarrow traceback."""
    out = tmp_path / "tiny"
    first = _run(tiny, out, client)
    (out / "results.parquet").write_bytes(b"\x00garbage" * 10)
    capsys.readouterr()
    table = _run(tiny, out, client)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "set aside" in err[0] and "results.parquet" in err[0] and "run again" in err[0], err
    assert list(table["point_id"]) == list(first["point_id"]) == _ids(tiny)
    assert [p.name for p in out.glob("results.parquet.corrupt-*")]


def test_a_truncated_part_is_set_aside_and_its_points_run_again(tiny, tmp_path, client, capsys):
    """A part cut in half (a kill during a copy): set aside, its points in the table once."""
    out = tmp_path / "tiny"
    first = _run(tiny, out, client)
    part = out / "parts" / "part-x.parquet"
    first.iloc[:1].to_parquet(part, index=False)
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    (out / "results.parquet").unlink()
    capsys.readouterr()
    table = _run(tiny, out, client)
    err = capsys.readouterr().err
    assert "set aside" in err and "part-x.parquet" in err and "corrupt" in err, err
    assert list(table["point_id"]) == _ids(tiny)
    assert list((out / "parts").glob("part-x.parquet.corrupt-*"))


def test_a_part_of_another_sweep_is_set_aside_not_merged(tiny, tmp_path, client, capsys):
    """A valid part of another sweep in parts/ (its point ids not this sweep's): set aside, the table holds this
    sweep's points only."""
    other = load_sweep_text(OTHER)
    theirs = _run(other, tmp_path / "other", client)
    out = tmp_path / "tiny"
    mine = _run(tiny, out, client)
    (out / "results.parquet").unlink()
    mine.iloc[:1].to_parquet(out / "parts" / "part-a.parquet", index=False)
    runner._write_part(theirs, out / "parts" / "part-b.parquet", runner.fingerprint(other))
    theirs.to_parquet(out / "parts" / "part-d.parquet", index=False)  # as written before parts had fingerprints
    capsys.readouterr()
    table = _run(tiny, out, client)
    err = capsys.readouterr().err
    assert "part-b.parquet" in err and "another sweep" in err, err
    assert "part-d.parquet" in err and "points that are not this sweep's" in err, err
    assert list(table["point_id"]) == _ids(tiny)
    assert list((out / "parts").glob("part-b.parquet.foreign-*"))
    assert list((out / "parts").glob("part-d.parquet.foreign-*"))


def test_a_part_with_this_sweeps_ids_but_another_fingerprint_is_set_aside(tiny, tmp_path, client, capsys):
    """The same point ids under another sweep's fingerprint (another computation of the same settings)."""
    out = tmp_path / "tiny"
    mine = _run(tiny, out, client)
    (out / "results.parquet").unlink()
    runner._write_part(mine, out / "parts" / "part-c.parquet", "0" * 32)
    capsys.readouterr()
    table = _run(tiny, out, client)
    assert "fingerprint" in capsys.readouterr().err
    assert list(table["point_id"]) == _ids(tiny)


def test_a_full_disk_leaves_no_temporary_and_one_error(tiny, tmp_path, client, monkeypatch):
    """ENOSPC while a part is written: OutWriteError naming the file, no .tmp- file left anywhere."""
    import pyarrow.parquet as pq

    real = pq.write_table

    def full(table, where, *args, **kwargs):
        real(table, where, *args, **kwargs)  # half a file on disk, then the device is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pq, "write_table", full)
    out = tmp_path / "tiny"
    with pytest.raises(OutWriteError, match="No space left on device"):
        _run(tiny, out, client)
    left = [p.name for p in out.rglob("*") if ".tmp-" in p.name or p.name == LOCK_FILE]
    assert left == []


def test_a_full_disk_is_one_line_and_exit_1_from_the_command(tmp_path, monkeypatch, capsys):
    """The same through the command: exit 1, one line, no traceback."""
    from drake_flexloop import cli

    sweep_file = tmp_path / "tiny.yaml"
    sweep_file.write_text(TINY)

    def full(frame, path, mark):
        raise OutWriteError(f"cannot write {path}: No space left on device; the points done so far are kept")

    monkeypatch.setattr(runner, "_write_part", full)
    assert cli.main(["sweep", str(sweep_file), "--workers", "1", "--out", str(tmp_path / "out")]) == 1
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("sweep: ")]
    assert len(err) == 1 and "No space left on device" in err[0], err


def test_a_killed_runs_temporaries_are_removed_by_the_next(tiny, tmp_path, client):
    """Half-written temporaries of a dead pid in the folder and in parts/ (SIGKILL during a write): gone after
    the next run; a user's file is kept."""
    out = tmp_path / "tiny"
    _run(tiny, out, client)
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    stale = [out / f".results.parquet.tmp-{proc.pid}", out / "parts" / f".part-abc.parquet.tmp-{proc.pid}"]
    for p in stale:
        p.write_bytes(b"half")
    (out / "notes.txt").write_text("mine")
    (out / "results.parquet").unlink()
    _run(tiny, out, client)
    assert not any(p.exists() for p in stale)
    assert (out / "notes.txt").read_text() == "mine"


def test_a_rerun_gives_the_same_table(tiny, tmp_path, client):
    """Nothing that worked changes: a rerun into a finished folder returns the table as it was."""
    out = tmp_path / "tiny"
    first = _run(tiny, out, client)
    again = _run(tiny, out, client)
    pd.testing.assert_frame_equal(first, again)
    assert pd.read_parquet(out / "results.parquet").equals(first)
