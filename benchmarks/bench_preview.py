"""What the swing preview costs: `python benchmarks/bench_preview.py [--repeats N] [--cycles C]`.

Side by side in one process, on the terrain of seed 0, run 0, normal axis, the
paper's law (docs/step-planning.md):

* one preview of the walk's first swing (8 s swing, 2 s settle time) at each
  preview step, median of ``--repeats``;
* the walk of ``--cycles`` cycles on the compiled engine, with the paper's step
  planning and with ``trajectory.preview``, median of ``--repeats``.

The figures go to docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np

from reactionless import dynamics as dyn
from reactionless import gait
from reactionless.config import TrajectoryConfig, build_runtime, initial_joints
from reactionless.plan.preview import preview_swing
from reactionless.robot import resolve_robot
from reactionless.surface import generate_terrain


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--cycles", type=int, default=2)
    args = ap.parse_args()

    cfg = gait.WalkConfig(cycles=args.cycles).with_control(axis="normal")
    robot = resolve_robot(cfg.robot)
    terrain = generate_terrain(cfg.terrain, gait.terrain_rng(0, 0))
    chain = dyn.build_chain(robot, root="a")
    q = gait.place_robot(robot, terrain, start_x=cfg.start_x, phi0=initial_joints(robot, None))
    start = np.round(dyn.tip_pose(chain, chain.create_data(), q), 9)
    traj, _ = gait.plan_step(cfg, terrain, start, 0.0)
    rt = build_runtime(cfg)
    out: dict = {"preview_s": {}}
    for dt in (0.005, 0.02, 0.05):
        out["preview_s"][str(dt)] = _median_time(lambda: preview_swing(
            chain, rt.controller, q, traj, axis="normal", tangent_angle=float(terrain.slope_angle(q[0])),
            swing_time=cfg.step_time, settle_time=cfg.settle_time, w_min=1e-3, max_rate=2 * math.pi,
            pos_tol=cfg.pos_tol, ang_tol=math.radians(cfg.ang_tol_deg), dt=dt), args.repeats)
    with_preview = cfg.replace(trajectory=TrajectoryConfig(preview=True))
    out["walk_s"] = {
        "paper rule": _median_time(lambda: gait.walk(cfg, seed=0, run=0), args.repeats),
        "preview": _median_time(lambda: gait.walk(with_preview, seed=0, run=0), args.repeats),
    }
    out["walk_ratio"] = out["walk_s"]["preview"] / out["walk_s"]["paper rule"]
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
