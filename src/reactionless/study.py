"""Monte Carlo studies: many walks over independent seeded terrains.

Run ``i`` of a study with ``seed`` walks the terrain
``terrain_rng(seed, i)``: it does not depend on how many runs there are or
on the order in which they finish. Runs go to a ``dask.distributed``
cluster (an in-process ``LocalCluster`` of worker processes by default, or
an existing scheduler by address), or run serially in this process.

Each finished run is written at once to ``DIR/runs/run_NNNN.json``; a study
started again with the same settings and folder loads those and runs only
the missing ones. A folder holding a study with other settings is refused.
At the end ``DIR/summary.json`` (counts by outcome, the settings) and
``DIR/runs.csv`` (one row per run) are written.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import sys
import time
from collections import Counter
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

from ._memory import WORKER_ENVIRONMENT
from .checks import check_number, check_seed
from .config import initial_joints, to_dict
from .errors import ConfigError, ReactionlessError
from .gait import WalkConfig, walk
from .robot import resolve_robot

__all__ = ["StudyResult", "check_workers", "run_study", "run_one", "shared_cluster", "study_key"]


def run_one(config: WalkConfig, seed: int, run: int) -> dict[str, Any]:
    """Walk terrain ``run`` of the study ``seed`` and return its table row.

    A :class:`~reactionless.spatial_walk.SpatialWalkConfig` walks a spatial robot over 3-D terrain.
    """
    from .spatial_walk import SpatialWalkConfig, spatial_walk

    if isinstance(config, SpatialWalkConfig):
        return spatial_walk(config, seed=seed, run=run).record()
    return walk(config, seed=seed, run=run).record()


@dataclass
class _Refused:
    """A run's own error (a :class:`~reactionless.errors.ReactionlessError`), sent back from a worker as a value."""

    error: ReactionlessError


def _run_in_worker(config: WalkConfig, seed: int, run: int):
    """:func:`run_one` as a study runs it, serially or in a Dask worker: our own errors returned, not raised.

    A worker logs a task's exception ("Compute Failed", with its traceback) on the stderr the command line
    shares. Returned, the error reaches the client as a value (a spring grip that RK4 cannot integrate, found at
    a walk's swing: ``sim.phase.check_spring_step``). The study runs the others to their end and then raises
    the first (:func:`run_study`): the cluster closes with its workers idle, and the command line prints one
    line. Anything else (a bug) is raised where it happens, in a worker with Dask's log.
    """
    try:
        return run_one(config, seed, run)
    except ReactionlessError as exc:
        return _Refused(exc)


def _check_walkable(config: WalkConfig) -> None:
    """Refuse, before anything is written, a robot the study's walk cannot take (a ConfigError)."""
    from .spatial_walk import SpatialWalkConfig, walk_robot

    if isinstance(config, SpatialWalkConfig):
        walk_robot(config)
    else:
        initial_joints(resolve_robot(config.robot), config.joints_deg)  # what gait.walk asks first


def study_key(config: WalkConfig, seed: int) -> str:
    """A digest of everything that determines a study's runs (config and seed)."""
    blob = json.dumps({"config": to_dict(config), "seed": seed}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass
class StudyResult:
    """A finished study: its rows (sorted by run), settings and wall time."""

    config: WalkConfig
    seed: int
    rows: list[dict[str, Any]]
    wall_s: float
    computed: int  # runs computed in this call (the rest were loaded)

    def outcomes(self) -> dict[str, int]:
        counts = Counter(r["outcome"] for r in self.rows)
        return {k: counts.get(k, 0) for k in ("completed", "diverged", "target_not_reached")} | {
            k: v for k, v in counts.items() if k not in ("completed", "diverged", "target_not_reached")}

    def summary(self) -> dict[str, Any]:
        return {
            "runs": len(self.rows),
            "outcomes": self.outcomes(),
            "seed": self.seed,
            "axis": self.rows[0]["axis"] if self.rows else None,
            "wall_s": self.wall_s,
            "computed_this_call": self.computed,
            "study_key": study_key(self.config, self.seed),
            "settings": to_dict(self.config),
        }


def _run_path(out: Path, i: int) -> Path:
    return out / "runs" / f"run_{i:04d}.json"


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _prepare(out: Path, key: str, config: WalkConfig, seed: int) -> None:
    (out / "runs").mkdir(parents=True, exist_ok=True)
    meta = out / "study.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            raise ConfigError(f"{meta}: unreadable study record; remove the folder or choose another --out") from None
        if old.get("study_key") != key:
            raise ConfigError(
                f"{out}: holds a study with other settings (key {old.get('study_key')} != {key}); "
                "choose another --out or remove it")
    else:
        _write_atomic(meta, json.dumps({"study_key": key, "seed": seed, "settings": to_dict(config)}, indent=2))


def _load_done(out: Path, runs: Iterable[int], key: str) -> dict[int, dict]:
    done = {}
    for i in runs:
        p = _run_path(out, i)
        if p.exists():
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, json.JSONDecodeError):
                continue  # a torn file: run it again
            if rec.get("study_key") == key and rec.get("run") == i:
                done[i] = rec["row"]
    return done


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="study", file=sys.stderr, dynamic_ncols=True)


def run_study(
    config: WalkConfig,
    *,
    runs: int,
    seed: int = 0,
    out: str | Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    scheduler_timeout: float = 5.0,
    progress: bool = True,
    on_result: Callable[[int, dict], None] | None = None,
) -> StudyResult:
    """Run (or resume) a Monte Carlo study of ``runs`` walks.

    Parameters
    ----------
    config : WalkConfig
    runs : int
        Number of terrains; run ``i`` uses ``terrain_rng(seed, i)``.
    out : path, optional
        Folder for per-run files, ``runs.csv`` and ``summary.json``; without
        it nothing is written and nothing resumes.
    workers : int, optional
        ``0``: serial, in this process. ``N >= 1``: an in-process Dask
        ``LocalCluster`` with N single-threaded worker processes (default:
        the number of CPUs).
    scheduler : str, optional
        Address of an existing Dask scheduler (overrides ``workers``).
    scheduler_timeout : float
        Seconds to wait for that scheduler to answer (default 5); then a
        :class:`~reactionless.errors.ConfigError` naming the address.
    on_result : callable, optional
        Called as ``on_result(i, row)`` for each run computed here.

    Raises
    ------
    ReactionlessError
        A run's own error (for instance a spring grip that RK4 cannot integrate at ``simulation.dt``, found at
        a walk's swing), after every other run has finished and been kept: the first such run's error, with
        how many runs were refused. A bug in a run is raised as it happens.
    """
    if not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"runs: must be a whole number >= 1, got {runs!r}")
    check_workers(workers)
    check_seed(seed, "seed")
    check_number(scheduler_timeout, "scheduler_timeout", positive=True)
    _check_walkable(config)
    key = study_key(config, seed)
    t0 = time.perf_counter()
    out_path = Path(out) if out is not None else None
    if out_path is not None:
        _prepare(out_path, key, config, seed)
        done = _load_done(out_path, range(runs), key)
    else:
        done = {}
    todo = [i for i in range(runs) if i not in done]
    bar = _progress(runs, len(done), progress)

    def finish(i: int, row: dict) -> None:
        done[i] = row
        if out_path is not None:
            _write_atomic(_run_path(out_path, i), json.dumps({"study_key": key, "run": i, "row": row}))
        if on_result is not None:
            on_result(i, row)
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(row["outcome"])

    refused: list[tuple[int, ReactionlessError]] = []

    def take(i: int, row) -> None:
        """A run's answer (:func:`_run_in_worker`): its row, kept, or its refusal, counted."""
        if not isinstance(row, _Refused):
            finish(i, row)
            return
        refused.append((i, row.error))
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str("refused")

    try:
        if todo:
            if scheduler is None and workers == 0:
                for i in todo:
                    take(i, _run_in_worker(config, seed, i))
            else:
                _run_dask(config, seed, todo, take, workers=workers, scheduler=scheduler,
                          scheduler_timeout=scheduler_timeout)
    finally:
        if bar is not None:
            bar.close()
    if refused:  # every other run has finished (and is kept): the first refusal, with how many there were
        i, error = min(refused, key=lambda r: r[0])
        if len(refused) == len(todo):
            how = f"all {len(todo)} runs refused" if len(todo) > 1 else f"run {i}"
        else:
            how = (f"run {i}: {len(refused)} of the {len(todo)} runs refused; the other {len(todo) - len(refused)} "
                   f"finished" + (f", kept in {out_path}" if out_path else ""))
        raise type(error)(f"{error} ({how})") from None
    rows = [done[i] for i in range(runs)]
    result = StudyResult(config=config, seed=seed, rows=rows, wall_s=time.perf_counter() - t0, computed=len(todo))
    if out_path is not None:
        write_table(rows, out_path / "runs.csv")
        _write_atomic(out_path / "summary.json", json.dumps(result.summary(), indent=2) + "\n")
    return result


def _connect(Client, address: str, timeout: float):
    """A client of the scheduler at ``address``, or a ConfigError naming it after ``timeout`` seconds."""
    import dask

    try:
        with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
            return Client(address)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"scheduler {address!r}: not a Dask scheduler address ({' '.join(str(exc).split())})") from None
    except (OSError, TimeoutError):
        raise ConfigError(f"scheduler {address}: no Dask scheduler answered within {timeout:g} s") from None


def check_workers(workers) -> None:
    """Refuse (a ConfigError) a ``workers`` that is neither None (one per CPU) nor a whole number >= 0."""
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ConfigError(f"workers: must be a whole number >= 0, got {workers!r}")


def _local_cluster(workers: int | None):
    """An in-process ``LocalCluster`` of ``workers`` single-threaded worker processes (default: one per CPU).

    Dask's nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which makes glibc hand freed memory
    back to the system at once: it keeps a worker's unmanaged memory low, and costs a walk about 20 % of its time
    (docs/benchmarks.md). A walk's memory is small, so the workers get :data:`reactionless._memory.WORKER_ENVIRONMENT`
    instead, which keeps freed memory for the next phase (no page faults for it); the rest of Dask's
    ``distributed.nanny.pre-spawn-environ`` (one BLAS thread per worker) stays.
    """
    import dask
    from dask.distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
               if k not in WORKER_ENVIRONMENT} | WORKER_ENVIRONMENT
    with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                            silence_logs=40)


@contextmanager
def shared_cluster(workers: int | None = None, scheduler: str | None = None):
    """The scheduler address that several studies share (``reactionless paper``): ``scheduler`` itself, None
    for serial runs (``workers == 0``), else that of a ``LocalCluster`` started once for all of them and closed
    at the end (a cluster takes seconds to start and to stop)."""
    check_workers(workers)
    if scheduler is not None or workers == 0:
        yield scheduler
        return
    cluster = _local_cluster(workers)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def _run_dask(config, seed, todo, take, *, workers, scheduler, scheduler_timeout: float) -> None:
    from dask.distributed import Client, as_completed

    if scheduler is not None:
        client = _connect(Client, scheduler, scheduler_timeout)
        cluster = None
    else:
        cluster = _local_cluster(workers)
        client = Client(cluster)
    try:
        futures = {client.submit(_run_in_worker, config, seed, i, key=f"walk-{study_key(config, seed)}-{i}",
                                 pure=False): i for i in todo}
        for fut in as_completed(futures):
            take(futures[fut], fut.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write_table(rows: list[dict], path: Path) -> None:
    """Write the per-run table as CSV (one row per run, columns of the first row)."""
    if not rows:
        return
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)
