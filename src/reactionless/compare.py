"""``reactionless compare``: every controller, both axes, the same 50 terrains.

For issue "passing algorithmic singularities": runs the Monte Carlo study for
each built-in controller (and the no-RNS baseline, whose reaction along the
axis is the yardstick) on both reactionless axes, resumably, and writes
``DIR/controllers.md`` (the table), ``DIR/controllers.json`` and figures of w
and of the reactions over one hard terrain.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import laws
from .checks import check_seed
from .gait import WalkConfig, walk
from .study import run_study

__all__ = ["run_compare", "LAWS"]

LAWS = tuple(name for name, law in laws.LAWS.items() if law.singularity_study)  # the registry's order: the table's rows
AXES = ("tangential", "normal")


def _axis_columns(axis: str) -> tuple[str, str]:
    return ("peak_spring_tangential", "peak_spring_normal") if axis == "tangential" else (
        "peak_spring_normal", "peak_spring_tangential")


def summarize(rows_by: dict, runs: int) -> list[dict[str, Any]]:
    """One table row per (controller, axis)."""
    table = []
    for axis in AXES:
        base = {r["run"]: r for r in rows_by[("no-rns", axis)]}
        along_col, across_col = _axis_columns(axis)
        for law in LAWS:
            rows = rows_by[(law, axis)]
            outcomes: dict[str, int] = {}
            for r in rows:
                outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
            ratio = [r["peak_axis_reaction"] / base[r["run"]]["peak_axis_reaction"] for r in rows
                     if base[r["run"]]["peak_axis_reaction"] > 0]
            done = [r for r in rows if r["outcome"] == "completed"]
            table.append({
                "controller": law, "axis": axis, "runs": len(rows), "outcomes": outcomes,
                "completed": outcomes.get("completed", 0),
                "median_peak_axis_rigid_N": float(np.median([r["peak_axis_reaction"] for r in rows])),
                "max_axis_ratio_to_no_rns": float(np.max(ratio)) if ratio else float("nan"),
                "median_peak_along_spring_N": float(np.median([r[along_col] for r in rows])),
                "median_peak_across_spring_N": float(np.median([r[across_col] for r in rows])),
                "median_max_tracking_error_mm": 1e3 * float(np.median([r["max_tracking_error_m"] for r in rows])),
                "max_final_tip_error_mm_completed": 1e3 * float(max((r["max_final_tip_error_m"] for r in done),
                                                                    default=float("nan"))),
                "median_min_w": float(np.median([r["min_w"] for r in rows])),
            })
    return table


def markdown(table: list[dict], runs: int) -> str:
    lines = [
        f"| controller | axis | completed / {runs} | other outcomes | peak axis reaction (rigid, median) | "
        "max ratio to no-RNS | peak spring along / across (median) | tracking error (median of max) | "
        "final tip error (max, completed) | min w (median) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        other = ", ".join(f"{k} {v}" for k, v in r["outcomes"].items() if k != "completed") or "-"
        lines.append(
            f"| {r['controller']} | {r['axis']} | {r['completed']} | {other} | {r['median_peak_axis_rigid_N']:.2e} N | "
            f"{r['max_axis_ratio_to_no_rns']:.1e} | {r['median_peak_along_spring_N']:.2e} / "
            f"{r['median_peak_across_spring_N']:.2e} N | {r['median_max_tracking_error_mm']:.2f} mm | "
            f"{r['max_final_tip_error_mm_completed']:.2f} mm | {r['median_min_w']:.2e} |")
    return "\n".join(lines) + "\n"


def run_compare(out: str | Path = "out/compare", *, runs: int = 50, seed: int = 0, cycles: int = 8,
                workers: int | None = None, hard_run: int | None = None, progress: bool = True,
                log=print) -> dict[str, Any]:
    check_seed(seed, "seed")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows_by = {}
    walls = {}
    for axis in AXES:
        for law in LAWS:
            cfg = WalkConfig(cycles=cycles).with_control(axis=axis, controller=law)
            t0 = time.perf_counter()
            res = run_study(cfg, runs=runs, seed=seed, out=out / f"{law}-{axis}", workers=workers, progress=progress)
            walls[f"{law}-{axis}"] = time.perf_counter() - t0
            rows_by[(law, axis)] = res.rows
            log(f"{law:>10} {axis:>10}: {res.outcomes()}  ({walls[f'{law}-{axis}']:.0f} s)")
    table = summarize(rows_by, runs)
    (out / "controllers.md").write_text(markdown(table, runs), encoding="utf-8")
    # a hard terrain: the first on which the paper's law fails with the normal axis
    if hard_run is None:
        failed = [r["run"] for r in rows_by[("paper", "normal")] if r["outcome"] != "completed"]
        hard_run = failed[0] if failed else 0
    from . import plotting

    walks = {law: walk(WalkConfig(cycles=cycles).with_control(axis="normal", controller=law), seed=seed, run=hard_run)
             for law in LAWS}
    plotting.controller_comparison(walks, out / "hard-terrain.png", title=f"terrain {hard_run}, axis normal")
    data = {"table": table, "walls_s": walls, "hard_run": hard_run, "runs": runs, "seed": seed,
            "hard_walks": {k: v.record() for k, v in walks.items()}}
    (out / "controllers.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data
