"""How fast can it go: the shortest swing time at which a law completes a study's terrains.

``reactionless speed`` runs, for every law and every swing time given, the
Monte Carlo study of :func:`reactionless.study.run_study` (the same terrains:
run ``i`` of seed ``s`` is one terrain whatever the law or the time), each in
its own folder, resumable as every study is. A law's answer is the shortest
swing time whose study completes at least ``target`` runs (the issue's 49 of
50), among the times given: the times form a grid, not a search, because
completion need not fall monotonically as the swing gets faster (a faster
swing can pass where a slower one drifts into a singularity).

It writes ``DIR/speed.csv`` (one row per law and time: counts by outcome, the
completion rate, the median peaks of the grip's force), ``DIR/speed.json``
(the rows, each law's shortest time, the settings) and ``DIR/speed.png``
(completion rate against swing time, one curve per law).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from . import laws
from .config import to_dict
from .errors import ConfigError

__all__ = ["run_speed_study", "shortest_times"]

_PEAKS = ("peak_spring_tangential", "peak_spring_normal", "peak_rigid_tangential", "peak_rigid_normal")


def _check(law_names: Sequence[str], swing_times: Sequence[float], runs: int, target: int) -> None:
    if not law_names:
        raise ConfigError("speed: give at least one law (--laws)")
    for name in law_names:
        laws.get(name)  # names the unknown one, listing the built-in laws
    if not swing_times:
        raise ConfigError("speed: give at least one swing time (--swing-times)")
    for T in swing_times:
        if isinstance(T, bool) or not isinstance(T, (int, float)) or not (math.isfinite(T) and T > 0):
            raise ConfigError(f"speed: a swing time must be a number of seconds > 0, got {T!r}")
    if not (1 <= target <= runs):
        raise ConfigError(f"speed: the target must be between 1 and the runs ({runs}), got {target}")


def _row(law: str, T: float, rows: list[dict]) -> dict[str, Any]:
    outcomes = {o: sum(r["outcome"] == o for r in rows) for o in sorted({r["outcome"] for r in rows})}
    row: dict[str, Any] = {"law": law, "swing_time_s": float(T), "runs": len(rows),
                           "completed": outcomes.get("completed", 0)}
    row["completion_rate"] = row["completed"] / len(rows) if rows else 0.0
    for o in ("detached", "diverged", "target_not_reached", "infeasible"):
        row[o] = outcomes.get(o, 0)
    for key in _PEAKS:
        vals = [float(r[key]) for r in rows if key in r]
        row[f"median_{key}"] = float(np.median(vals)) if vals else float("nan")
    return row


def _nan_to_none(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_nan_to_none(v) for v in obj]
    return obj


def shortest_times(rows: Sequence[dict], target: int) -> dict[str, float | None]:
    """Each law's shortest swing time whose study completed at least ``target`` runs (None: no time did)."""
    best: dict[str, float | None] = {}
    for r in rows:
        best.setdefault(r["law"], None)
        if r["completed"] >= target:
            cur = best[r["law"]]
            best[r["law"]] = r["swing_time_s"] if cur is None else min(cur, r["swing_time_s"])
    return best


def run_speed_study(config, *, law_names: Sequence[str], swing_times: Sequence[float], runs: int, seed: int = 0,
                    target: int | None = None, out, workers: int | None = None, scheduler: str | None = None,
                    scheduler_timeout: float = 5.0, progress: bool = True, figure: bool = True) -> dict[str, Any]:
    """Run (or resume) the speed study (module docstring) into ``out``; returns what ``speed.json`` holds.

    ``config``: a walk's configuration (planar or spatial), whose law and swing time each study replaces;
    ``target``: runs to complete (default: all but one, the issue's 49 of 50).
    """
    from .study import run_study

    target = max(1, runs - 1) if target is None else target
    _check(law_names, swing_times, runs, target)
    law_names = list(dict.fromkeys(law_names))
    times = sorted(set(float(t) for t in swing_times), reverse=True)
    folders = {T: f"{T:.6g}s" for T in times}
    if len(set(folders.values())) < len(times):
        raise ConfigError("speed: swing times must differ in their first 6 digits (each names its study's folder)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for law in law_names:
        for T in times:
            cfg = config.with_control(controller=law).replace(step_time=T)
            res = run_study(cfg, runs=runs, seed=seed, out=out / f"{law}-{folders[T]}", workers=workers,
                            scheduler=scheduler, scheduler_timeout=scheduler_timeout, progress=progress)
            rows.append(_row(law, T, res.rows))
    with open(out / "speed.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    result = {"runs": runs, "seed": seed, "target": target, "shortest_swing_time_s": shortest_times(rows, target),
              "rows": rows, "settings": to_dict(config)}
    with open(out / "speed.json", "w", encoding="utf-8") as fh:  # a missing peak (NaN) as null: standard JSON
        json.dump(_nan_to_none(result), fh, indent=2, allow_nan=False)
    if figure:
        from .plotting import plot_speed

        plot_speed(rows, out / "speed.png", target=target, runs=runs)
    return result
