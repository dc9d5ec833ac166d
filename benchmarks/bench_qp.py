"""The qp law's QPs, solved by DAQP and by ProxSuite's ProxQP: `python benchmarks/bench_qp.py [--steps N]`.

The QPs are the real ones: every control step of the first swing of the
`planar-6dof` walk on seed 0 (spring-damper grip, tangential limit 0.015 N,
pull-out limit 0.02 N, the qp law on the reference loop), recorded as the law
builds them. Each solver then solves every recorded QP, side by side in one
process; the figures are the median time per QP (including the Python call),
the largest difference between the two answers, the largest constraint
violation of each, and how many steps call the solver at all (the others keep
the nominal acceleration). The result goes to docs/grip-limits.md.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from reactionless import qp as qpmod
from reactionless.config import from_mapping
from reactionless.gait import WalkConfig, walk


def record(steps: int) -> list:
    """The QPs of the first ``steps`` control steps of the walk."""
    problems: list = []
    original = qpmod.GripQP.problem

    def recording(self, inp, out_nom, a_nom):
        p = original(self, inp, out_nom, a_nom)
        if len(problems) < steps:
            problems.append(p)
        return p

    cfg = from_mapping(WalkConfig, {"cycles": 1, "grip": {"tangential_limit": 0.015, "pull_out_limit": 0.02},
                                    "control": {"controller": "qp"}, "simulation": {"engine": "reference"}},
                       "bench")
    qpmod.GripQP.problem = recording
    try:
        walk(cfg, seed=0)
    finally:
        qpmod.GripQP.problem = original
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="QPs to record (default 3000)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    problems = record(args.steps)
    out = {"qps": len(problems), "variables": int(problems[0].P.shape[0]),
           "inequalities": int(problems[0].A.shape[0])}
    answers = {}
    for solver in qpmod.SOLVERS:
        times, xs, worst = [], [], 0.0
        for p in problems:
            t0 = time.perf_counter()
            x, why = p.solve(solver)
            times.append(time.perf_counter() - t0)
            if x is None:
                raise SystemExit(f"{solver}: {why}")
            xs.append(x)
            worst = max(worst, p.violation(x))
        answers[solver] = np.array(xs)
        out[solver] = {"median_us": 1e6 * float(np.median(times)), "max_violation": worst}
    a, b = answers["daqp"], answers["proxqp"]
    out["max_difference_rel"] = float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))
    active = [int(np.sum((np.abs(p.A @ x - p.hi) < 1e-9) | (np.abs(p.A @ x - p.lo) < 1e-9)))
              for p, x in zip(problems, answers["daqp"])]
    out["steps_with_an_active_limit"] = int(np.sum(np.array(active) > 0))
    # the law calls the solver only where the nominal acceleration (the objective's centre) breaks a constraint
    out["steps_that_call_the_solver"] = int(sum(not p.feasible(np.linalg.solve(p.P, -p.q)) for p in problems))
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
