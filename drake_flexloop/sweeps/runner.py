"""Running a sweep on Dask: an embedded LocalCluster by default, or a cluster by its scheduler's address.

:func:`run_sweep` cuts the sweep's points into batches (tasks of several
points, so that scheduling costs little against the work), submits them to a
``dask.distributed`` Client, and writes each finished batch at once as a
part of the table (``DIR/parts/part-<first point>.parquet``, written beside
and renamed into place). When every point is done it writes the one table,
``DIR/results.parquet`` (pandas, pyarrow): one row per point in the sweep's
order, with its settings, its figures, ``status`` (``ok``, ``failed``,
``diverged``), ``error`` and ``wall_time_s``, and its ``point_id``.

Resuming: the folder keeps the sweep it belongs to (``DIR/sweep.yaml`` and
``DIR/manifest.json`` with the points' ids); a rerun into it skips every
point of its parts and table, so a sweep killed halfway finishes with each
point once. A folder of another sweep is refused, and so is an edited sweep
file whose points or computation differ from the folder's. A part is taken
only if its point ids are the manifest's and its fingerprint (the
computation and the point ids of the sweep, :func:`fingerprint`, in the
part's Parquet metadata; parts without one, from before it was written, by
their ids alone) is the sweep's; a part of another sweep, or a part or
table that cannot be read (truncated, garbage), is set aside, renamed
``<name>.foreign-<time>`` or ``<name>.corrupt-<time>`` with one line on
stderr, and its points run again.

One writer: the run holds the folder's lock
(:func:`drake_flexloop.outputs.out_locked`), so a second sweep into it is
refused (:class:`~drake_flexloop.outputs.OutLockedError`) instead of mixing
its rows in. Its temporary files (``.<name>.tmp-<pid>``) are removed on
every exit the process sees, and those a killed run left by the next run.
A write that fails (disk full) is one
:class:`~drake_flexloop.outputs.OutWriteError`; the parts written before it
are kept. A batch whose worker dies
is retried (``retries``, as is one that raises, which only an error outside
the points can do); a point that raises is a ``failed`` row and the others
go on.

The workers need nothing but the package: the points' settings go to them,
their rows come back, and only this process writes files.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path

from drake_flexloop.outputs import (LOCK_FILE, OutWriteError, display_path, out_locked,
                                    remove_stale_temporaries)
from drake_flexloop.sweeps.points import compute_point
from drake_flexloop.sweeps.spec import Sweep, load_sweep, point_id

__all__ = ["run_sweep", "SweepOutError", "batches_of", "point_cost_s", "RESULTS", "read_results", "fingerprint"]

#: The table's file name inside the output folder.
RESULTS = "results.parquet"
#: The key of a part's Parquet metadata that holds the :func:`fingerprint` of its sweep.
FINGERPRINT_KEY = b"drake_flexloop.sweep_fingerprint"
#: Points per task when the sweep says ``batch_size: auto``: at most this many seconds of work per task (the
#: scheduler's cost per task is a few milliseconds, the client writes one part file per task), and smaller
#: tasks as the sweep nears its end, each about 1 / AUTO_TASKS_PER_WORKER of what is left per worker, down to
#: one point, so that the workers finish together (guided self-scheduling).
AUTO_TASK_S = 1.0
AUTO_TASKS_PER_WORKER = 4
#: What one point costs, roughly (s), for ``batch_size: auto``: the cheapest kind of each computation (a
#: passivity point by eq. 29 at N = 2; :func:`point_cost_s` scales it with the point's settings).
POINT_COST_S = {"passivity": 0.03, "closed_loop": 0.5, "simulate": 1.0}


def point_cost_s(compute: str, point: dict) -> float:
    """A rough cost (s, on one core of the 2-core machine) of one point, for the batch sizes: a passivity
    point by linearisation grows like N^2 (0.06 s at N = 2, 0.3 s at N = 10) and its KYP LMI adds 0.07 s
    where it runs (40 off-axis states at most, N <= 4); a closed-loop case grows like N^2 too (about 10 s at
    N = 10)."""
    N = int(point.get("modes_per_link") or 2)
    if compute == "passivity":
        base = POINT_COST_S["passivity"] if point.get("method") == "modal" else 0.05 + 0.0025 * N * N
        return base + (0.07 if point.get("confirm", "lmi") == "lmi" and N <= 4 else 0.0)
    if compute == "closed_loop":
        return POINT_COST_S["closed_loop"] + 0.1 * N * N
    return POINT_COST_S[compute]


class SweepOutError(ValueError):
    """An output folder that cannot hold this sweep (it holds another sweep's results, or is not a folder)."""


def _run_batch(compute: str, points: list) -> list:
    """The rows of a batch of points (on a worker): :func:`~drake_flexloop.sweeps.points.compute_point` each."""
    rows = []
    for p in points:
        row = compute_point(compute, p)
        row["point_id"] = point_id(p)
        rows.append(row)
    return rows


def batches_of(sweep: Sweep, todo: list, workers: int) -> list:
    """The points ``todo`` cut into batches, in order: the sweep's ``batch_size``, or (auto) batches of at most
    :data:`AUTO_TASK_S` of work (:func:`point_cost_s` of the first, middle and last point, the dearest) that
    shrink towards the end (:data:`AUTO_TASKS_PER_WORKER`)."""
    if not todo:
        return []
    if sweep.batch_size is not None:
        size = sweep.batch_size
        return [todo[i:i + size] for i in range(0, len(todo), size)]
    cost = max(point_cost_s(sweep.compute, p) for p in (todo[0], todo[len(todo) // 2], todo[-1]))
    cap = max(1, math.ceil(AUTO_TASK_S / cost))
    out, i, n = [], 0, len(todo)
    while i < n:
        size = max(1, min(cap, math.ceil((n - i) / (AUTO_TASKS_PER_WORKER * max(workers, 1)))))
        out.append(todo[i:i + size])
        i += size
    return out


def _manifest(sweep: Sweep) -> dict:
    ids = [point_id(p) for p in sweep.points]
    return {"name": sweep.name, "compute": sweep.compute, "points": len(ids), "point_ids": ids}


def fingerprint(sweep: Sweep) -> str:
    """What a part must carry to be taken as one of ``sweep``'s: a digest of its computation and its points'
    ids (the folder's manifest)."""
    m = _manifest(sweep)
    text = json.dumps({"compute": m["compute"], "point_ids": m["point_ids"]}, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _check_out(sweep: Sweep, out: Path) -> bool:
    """Whether ``out`` is already this sweep's folder (False: a new or empty one); SweepOutError if it is a
    file, holds another sweep's results, or holds other files. Creates nothing."""
    if out.exists() and not out.is_dir():
        raise SweepOutError(f"--out {out}: is a file; valid: a new folder or this sweep's")
    mpath = out / "manifest.json"
    if mpath.exists():
        try:
            old = json.loads(mpath.read_text())
        except (OSError, ValueError):
            raise SweepOutError(f"--out {out}: its manifest.json cannot be read; valid: this sweep's folder "
                                "or a new one") from None
        manifest = _manifest(sweep)
        if old.get("point_ids") != manifest["point_ids"] or old.get("compute") != manifest["compute"]:
            edited = " (or this sweep's file edited since)" if old.get("name") == sweep.name else ""
            raise SweepOutError(f"--out {out}: holds the results of another sweep{edited} ({old.get('name')!r}, "
                                f"{old.get('points')} points, {old.get('compute')!r}; this one has "
                                f"{manifest['points']} points, {manifest['compute']!r}); valid: this sweep's folder "
                                "or a new one")
        return True
    if out.exists() and any(e.name != LOCK_FILE and not _temporary(e.name) for e in out.iterdir()):
        raise SweepOutError(f"--out {out}: not empty and not a sweep's folder; valid: a new or empty folder")
    return False


def _prepare(sweep: Sweep, out: Path, known: bool) -> None:
    """Make ``out`` this sweep's folder, ``known`` being :func:`_check_out`'s answer: the manifest first, so that
    a folder with anything of the sweep in it is known as its own, then the sweep file and ``parts/``."""
    if not known:
        out.mkdir(parents=True, exist_ok=True)
        _write_atomic(out / "manifest.json", json.dumps(_manifest(sweep)).encode())
    if not (out / "sweep.yaml").exists():
        _write_atomic(out / "sweep.yaml", sweep.text.encode())
    (out / "parts").mkdir(exist_ok=True)


def _temporary(name: str) -> bool:
    """Whether ``name`` is a temporary file's (``.<name>.tmp-<pid>``)."""
    return name.startswith(".") and ".tmp-" in name


def _replaced_from_temporary(path: Path, write) -> None:
    """``write(tmp)`` of a temporary beside ``path`` (``.<name>.tmp-<pid>``), renamed over ``path``; the
    temporary is removed on any exit without the rename (an error, a full disk, Ctrl-C, SIGTERM)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        try:
            tmp.unlink()
        except OSError:
            pass
        if isinstance(err, OSError):  # a full disk, a folder removed meanwhile: one line, exit 1
            raise OutWriteError(f"cannot write {display_path(path)}: {err.strerror or err}; the points done so far "
                                "are kept for a rerun") from None
        raise


def _write_atomic(path: Path, data: bytes) -> None:
    _replaced_from_temporary(path, lambda tmp: tmp.write_bytes(data))


def _write_table(frame, path: Path) -> None:
    _replaced_from_temporary(path, lambda tmp: frame.to_parquet(tmp, index=False))


def _write_part(frame, path: Path, mark: str) -> None:
    """A part: ``frame`` as Parquet with the sweep's :func:`fingerprint` ``mark`` in its metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), FINGERPRINT_KEY: mark.encode()})
    _replaced_from_temporary(path, lambda tmp: pq.write_table(table, tmp))


def _set_aside(path: Path, kind: str, why: str, stream=None) -> None:
    """Rename ``path`` to ``<name>.<kind>-<time>`` beside it and say so on one stderr line."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S%fZ")
    aside = path.with_name(f"{path.name}.{kind}-{stamp}")
    os.replace(path, aside)
    why = " ".join(why.split())
    why = why if len(why) <= 120 else why[:120] + "..."
    print(f"sweep: set aside {display_path(path)} ({why}) as {aside.name}; its points run again",
          file=sys.stderr if stream is None else stream, flush=True)


def _read_checked(path: Path, ids: set | None, mark: str | None, *, part: bool):
    """The rows of the table or part ``path``, or None after setting it aside (:func:`_set_aside`): a file that
    is not a readable table with point ids, rows of points not in ``ids`` (None: any), or (a part) another
    sweep's fingerprint than ``mark``."""
    import pandas as pd
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
        frame = pd.read_parquet(path)
        if "point_id" not in frame.columns:
            raise ValueError("no point_id column")
    except (OSError, ValueError, TypeError, KeyError, MemoryError) as err:
        _set_aside(path, "corrupt", f"not a readable table: {type(err).__name__}: {err}")
        return None
    found = meta.get(FINGERPRINT_KEY)
    if part and mark is not None and found is not None and found.decode(errors="replace") != mark:
        _set_aside(path, "foreign", "a part of another sweep: its fingerprint is not this sweep's")
        return None
    if ids is not None and not set(frame["point_id"]) <= ids:
        _set_aside(path, "foreign", "rows of points that are not this sweep's")
        return None
    return frame


def _frame(rows: list):
    import pandas as pd

    return pd.DataFrame.from_records(rows)


def read_results(out, sweep: Sweep | None = None) -> "pandas.DataFrame":
    """Every row written so far into the sweep folder ``out``: its table, or its parts (one row per point).

    With ``sweep`` (the folder's), a part or table is taken only if its rows are the sweep's points and a
    part's fingerprint is the sweep's; without it, only if readable. A file that is not taken is set aside
    (renamed ``<name>.corrupt-<time>`` or ``<name>.foreign-<time>``, one line on stderr)."""
    import pandas as pd

    out = Path(out)
    ids = None if sweep is None else {point_id(p) for p in sweep.points}
    mark = None if sweep is None else fingerprint(sweep)
    candidates = [(out / RESULTS, False)] if (out / RESULTS).exists() else []
    parts = out / "parts"
    if parts.is_dir():
        candidates += [(p, True) for p in sorted(parts.glob("part-*.parquet"))]
    frames = [f for f in (_read_checked(p, ids, mark, part=part) for p, part in candidates) if f is not None]
    if not frames:
        return pd.DataFrame()
    table = pd.concat(frames, ignore_index=True)
    return table.drop_duplicates("point_id", keep="first").reset_index(drop=True)


class _Progress:
    """A progress line on stderr: points done of the total, the rate and the time left."""

    def __init__(self, total: int, done: int, stream=sys.stderr):
        self.total, self.done0, self.done = total, done, done
        self.t0 = time.perf_counter()
        self.stream = stream
        self.last = 0.0

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if now - self.last < 0.5 and self.done < self.total:
            return
        self.last = now
        ran = self.done - self.done0
        rate = ran / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        eta = f"{left:.0f} s left" if math.isfinite(left) else "time left unknown"
        end = "\n" if self.done >= self.total else ""
        cr = "\r" if self.stream.isatty() else ""
        self.stream.write(f"{cr}sweep: {self.done}/{self.total} points, {rate:.3g} points/s, {eta}"
                          f"{end if cr else chr(10)}")
        self.stream.flush()


def run_sweep(sweep, out, *, scheduler: str | None = None, workers: int | None = None, progress: bool = True,
              retries: int = 2, client=None):
    """Run the sweep (a :class:`~drake_flexloop.sweeps.spec.Sweep` or a sweep file) into the folder ``out``
    and return its table (pandas DataFrame, one row per point in the sweep's order).

    ``scheduler``: a Dask scheduler's address (``tcp://host:8786``) to run on; None: an embedded
    LocalCluster of ``workers`` processes (default: one per core). ``client``: an existing
    ``distributed.Client`` instead of either. Points already in ``out`` are not run again.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SweepOutError(f"--out {out}: is a file; valid: a new folder or this sweep's")
    with out_locked(out, "sweep"):  # one writer: a second sweep into the folder is refused, not mixed in
        return _run_locked(sweep, out, scheduler=scheduler, workers=workers, progress=progress,
                           retries=retries, client=client)


def _run_locked(sweep: Sweep, out: Path, *, scheduler, workers, progress, retries, client):
    """:func:`run_sweep` once the folder's lock is held."""
    known = _check_out(sweep, out)  # before connecting: a folder that cannot be this sweep's is refused at once
    for folder in (out, out / "parts"):  # what a killed run left half-written
        remove_stale_temporaries(folder, None, lock_of=out)
    done = read_results(out, sweep if known else None)
    done_ids = set(done["point_id"]) if len(done) else set()
    todo = [p for p in sweep.points if point_id(p) not in done_ids]
    new_rows = []  # this run's rows, kept: the table is the rows found at the start and these
    if todo:
        from drake_flexloop.parallel import dask_session, map_unordered

        with dask_session(scheduler, workers, client) as (c, n_workers):
            _prepare(sweep, out, known)  # after connecting: a scheduler that does not answer leaves no folder
            bar = _Progress(len(sweep.points), len(sweep.points) - len(todo)) if progress else None
            tasks = [(sweep.compute, b) for b in batches_of(sweep, todo, n_workers)]
            mark = fingerprint(sweep)
            for _, rows in map_unordered(_run_batch, tasks, client=c, retries=retries):
                _write_part(_frame(rows), out / "parts" / f"part-{rows[0]['point_id']}.parquet", mark)
                new_rows += rows
                if bar:
                    bar.update(len(rows))
    import pandas as pd

    frames = [f for f in (done, _frame(new_rows)) if len(f)]
    table = pd.concat(frames, ignore_index=True) if frames else _frame([])
    order = {point_id(p): i for i, p in enumerate(sweep.points)}
    table = table.assign(_order=table["point_id"].map(order)).sort_values("_order").drop(columns="_order")
    table = table.reset_index(drop=True)
    _write_table(table, out / RESULTS)
    for p in (out / "parts").glob("part-*.parquet"):
        p.unlink()
    return table
