"""Output folders are owned: the lock of a folder, the files a command may replace, temporaries removed on every
exit (SIGTERM too) and those of a killed run by the next, a symlinked or immutable ``--out``, stdout on a full
device.

The bad inputs among these (a held lock, a user's file, a long name, ``/proc``) are cases of
``test_cli_bad_inputs.py``; here are those that need a run before or a process of their own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from drake_flexloop import outputs
from drake_flexloop.cli.runs import ANIMATE_MARK, _simulate_owns
from drake_flexloop.outputs import LOCK_FILE, OutLockedError, OutputSet, check_out_folder, lock_out_folder

from test_cli_bad_inputs import SIM, X, _assert_interrupted, _interrupt_after, error_lines, run_cli, tree


def _dead_pid() -> int:
    """The pid of a process that has ended."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _simulate(out: Path, cwd: Path, *extra: str) -> None:
    status, _, err = run_cli([*SIM.replace("{w}/out", str(out)).split(), *extra], cwd)
    assert status == 0, err


# ---------------------------------------------------------------------------
# The lock
# ---------------------------------------------------------------------------


def test_the_lock_names_its_holder_and_leaves_nothing_behind(tmp_path):
    """A folder made to hold the lock is removed with it; a second taker (another open file, as another process
    is) is refused naming the pid and the command; the lock file is gone after the release."""
    import fcntl

    out = tmp_path / "a" / "b"
    lock_out_folder(out, "drake-flexloop sweep")
    try:
        text = (out / LOCK_FILE).read_text()
        assert f"pid {os.getpid()}, drake-flexloop sweep, started " in text
        fd = os.open(out / LOCK_FILE, os.O_RDWR)
        try:  # the lock really is held: another open file description cannot take it
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
        lock_out_folder(out, "again")  # the same process again: one more take, not a refusal
        outputs.release_out_lock(out)
        assert (out / LOCK_FILE).exists()
    finally:
        outputs.release_out_locks()
    assert list(tmp_path.iterdir()) == []  # the lock file and both folders made for it are gone


def test_a_held_lock_refuses_with_one_line(tmp_path):
    """The holder's line of the lock file is in the refusal."""
    import fcntl

    out = tmp_path / "out"
    out.mkdir()
    (out / LOCK_FILE).write_text("pid 77, drake-flexloop simulate, started 2026-01-01T00:00:00+00:00\n")
    fd = os.open(out / LOCK_FILE, os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(OutLockedError, match=r"being written by another run \(pid 77, drake-flexloop simulate"):
            check_out_folder(out, "simulate", owns=lambda name: False)
    finally:
        os.close(fd)
        outputs.release_out_locks()
    assert (out / LOCK_FILE).exists()  # another's lock file is not touched


# ---------------------------------------------------------------------------
# Only the command's own files
# ---------------------------------------------------------------------------


def test_simulate_owns_what_its_set_records_and_animate_pages(tmp_path):
    """The files of the earlier set (its summary's outputs) and a page animate wrote are simulate's; a user's
    .npz, and an animation.html without animate's mark, are not."""
    out = tmp_path / "out"
    _simulate(out, tmp_path)
    (out / "animation.html").write_text(f"<html></html>\n{ANIMATE_MARK}\n")
    (out / "lab_measurements_2019.npz").write_bytes(b"PK")
    owns = _simulate_owns(out)
    assert owns(f"{X}.npz") and owns("summary.json") and owns("animation.html")
    assert not owns("lab_measurements_2019.npz") and not owns("other.npz")
    (out / "animation.html").write_text("<html>mine</html>\n")
    assert not _simulate_owns(out)("animation.html")
    assert not _simulate_owns(tmp_path / "nothing")(f"{X}.npz")  # no record, nothing owned


def test_simulate_refuses_a_folder_with_a_users_npz_and_keeps_it(tmp_path):
    """A folder holding a simulate set and a user's file: exit 2 naming the file, both untouched."""
    out = tmp_path / "out"
    _simulate(out, tmp_path)
    (out / "lab_measurements_2019.npz").write_bytes(b"PK data")
    before = tree(tmp_path)
    status, _, err = run_cli(SIM.replace("{w}/out", str(out)).split(), tmp_path)
    assert status == 2 and "lab_measurements_2019.npz" in err and len(error_lines(err)) == 1, err
    assert tree(tmp_path) == before


# ---------------------------------------------------------------------------
# Temporaries: removed on every exit, and those of a killed run by the next
# ---------------------------------------------------------------------------


def test_temporaries_of_a_killed_run_are_removed_by_the_next(tmp_path):
    """A temporary folder and an old set of a dead pid beside --out (what SIGKILL during the final write
    leaves), and a live process's one: the next run removes the dead one's only... and, holding the lock,
    any other pid's too."""
    out = tmp_path / "out"
    dead = _dead_pid()
    stale = [tmp_path / f".out.tmp-{dead}-abc123", tmp_path / f".out.old-{dead}-def456"]
    for p in stale:
        p.mkdir()
        (p / "summary.json").write_text("{}")
    mine = tmp_path / ".outer.tmp-1-x"  # another target's name: not this run's to remove
    mine.mkdir()
    _simulate(out, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".outer.tmp-1-x", "out"]
    assert LOCK_FILE not in os.listdir(out)


def test_stale_temporaries_need_a_dead_pid_or_the_lock(tmp_path):
    """remove_stale_temporaries keeps a live process's temporaries unless this process holds the target's lock."""
    live = tmp_path / f".out.tmp-{os.getppid()}-x"
    live.mkdir()
    assert outputs.remove_stale_temporaries(tmp_path, "out") == []
    lock_out_folder(tmp_path / "out", "simulate")
    try:
        assert outputs.remove_stale_temporaries(tmp_path, "out", lock_of=tmp_path / "out") == [live]
    finally:
        outputs.release_out_locks()


def test_sigterm_during_simulate_exits_143_and_keeps_the_previous_set(tmp_path):
    """SIGTERM during a long run: exit 143, one line, the earlier set untouched, no temporary or lock left."""
    out = tmp_path / "out"
    _simulate(out, tmp_path)
    before = tree(tmp_path)
    status, err = _interrupt_after(["simulate", X, "--plant", "truth", "--duration", "100", "--no-figures",
                                    "--out", str(out)], tmp_path, ready=" t = ", signum=signal.SIGTERM)
    assert status == 143, err
    assert "Traceback" not in err and error_lines(err)[-1] == "drake-flexloop simulate: terminated", err
    assert tree(tmp_path) == before


def test_ctrl_c_still_exits_130(tmp_path):
    """SIGINT keeps its 130 and its line beside SIGTERM's handler."""
    status, err = _interrupt_after(["simulate", X, "--plant", "truth", "--duration", "100", "--no-figures",
                                    "--out", str(tmp_path / "out")], tmp_path, ready=" t = ")
    _assert_interrupted(status, err, "simulate")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------
# --out at the edges
# ---------------------------------------------------------------------------


def test_a_symlinked_out_keeps_pointing_where_it_pointed(tmp_path):
    """simulate into a symlink: the link stays a link, its target holds the set; twice (a set replaced)."""
    target = tmp_path / "real"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    for _ in range(2):
        _simulate(link, tmp_path)
        assert link.is_symlink() and os.readlink(link) == str(target)
        assert sorted(os.listdir(target)) == sorted([f"{X}.npz", "summary.json"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]


def test_an_output_set_into_a_symlink_replaces_the_target(tmp_path):
    """OutputSet on a symlink writes the set into the folder it points to."""
    target = tmp_path / "real"
    target.mkdir()
    (target / "old.txt").write_text("old")
    link = tmp_path / "link"
    link.symlink_to(target)
    with OutputSet(link) as outset:
        outset.path("new.txt").write_text("new")
        outset.commit()
    assert link.is_symlink() and os.listdir(target) == ["new.txt"]


def test_an_immutable_out_is_refused_before_the_run(tmp_path):
    """An immutable folder (chattr +i) holding an earlier set: exit 2 naming it before anything runs."""
    out = tmp_path / "out"
    _simulate(out, tmp_path)
    if subprocess.run(["chattr", "+i", str(out)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not available here")
    try:
        status, _, err = run_cli(["simulate", X, "--no-figures", "--plant", "truth", "--duration", "100",
                                  "--out", str(out)], tmp_path)
    finally:
        subprocess.run(["chattr", "-i", str(out)], check=True)
    (line,) = error_lines(err)
    assert status == 2 and "--out" in line and "cannot write" in line, err
    assert " t = " not in err  # refused before the run


def test_stdout_on_a_full_device_is_one_line_and_exit_1(tmp_path):
    """``> /dev/full``: exit 1 and one stderr line, no traceback."""
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "drake_flexloop.cli", "modes", "--json", "--modes-per-link", "2"],
                              cwd=tmp_path, stdout=full, stderr=subprocess.PIPE, text=True, timeout=300,
                              env=dict(os.environ, MPLBACKEND="Agg"))
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert error_lines(proc.stderr) == ["drake-flexloop modes: error: cannot write to stdout: No space left on device"]


def test_summary_records_its_files(tmp_path):
    """The record simulate's ownership rests on: summary.json names the set's files."""
    out = tmp_path / "out"
    _simulate(out, tmp_path)
    summary = json.loads((out / "summary.json").read_text())
    assert {Path(p).name for p in summary["outputs"]} == {f"{X}.npz", "summary.json"}
