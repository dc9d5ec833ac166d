"""Command line: ``reactionless experiment|robot ...``.

Bad input (a wrong robot or configuration file, an infeasible trajectory, a
bad flag) prints one line naming the problem and exits with status 2; no
traceback. A run that ends diverged is not an error of the command: it is
reported in ``summary.json`` (exit status 0), unless ``--strict`` is given.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .engines import ENGINES
from .errors import ReactionlessError
from .laws import NAMES as LAW_NAMES

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3


def _is_spatial(spec: str | None) -> bool:
    if spec is None:
        return False
    from .model import load_tree

    return not load_tree(spec).planar


def _spatial_experiment(args: argparse.Namespace) -> int:
    from .spatial_experiment import load_spatial_experiment_config, run_spatial_experiment

    cfg = load_spatial_experiment_config(args.config).replace(robot=args.robot)
    if args.no_rns:
        cfg = cfg.with_control(controller="no-rns")
    elif args.controller:
        cfg = cfg.with_control(controller=args.controller)
    if args.axis is not None:
        cfg = cfg.with_control(axis=args.axis)
    t0 = time.perf_counter()
    result = run_spatial_experiment(cfg)
    out = result.write(args.out, figures=not args.no_figures)
    s = result.summary()
    pk = s["peak_reaction"]
    print(
        f"experiment {s['robot']} ({'RNS' if s['reactionless'] else 'no RNS'}, axis {cfg.control.axis}): {s['outcome']}"
        f"{' (' + s['reason'] + ')' if s['reason'] else ''} in {time.perf_counter() - t0:.1f} s wall "
        f"({s['engine']} engine)\n"
        f"  peak rigid-grip reaction: force (t1, t2, n) {pk['t1']:.3e}, {pk['t2']:.3e}, {pk['n']:.3e} N; "
        f"moment {max(pk['m1'], pk['m2'], pk['mn']):.3e} N m; along the axis {s['peak_reaction_axis']:.3e}\n"
        f"  final tip error {1000 * s['final_tip_error_m']:.3f} mm, rotation error {s['final_rotation_error_deg']:.3f} deg\n"
        f"  wrote {out}/summary.json, timeseries.parquet{'' if args.no_figures else ' and figures'}"
    )
    if args.strict and s["outcome"] != "completed":
        return EXIT_RUN_FAILED
    return 0


def _experiment(args: argparse.Namespace) -> int:
    from .experiment import load_experiment_config, run_experiment

    if _is_spatial(args.robot):
        return _spatial_experiment(args)
    cfg = load_experiment_config(args.config)
    if args.axis is not None:
        cfg = cfg.with_control(axis=args.axis)
    if args.no_rns and args.controller not in (None, "no-rns"):
        raise ReactionlessError(f"--no-rns contradicts --controller {args.controller}")
    if args.no_rns:
        cfg = cfg.with_control(controller="no-rns")
    elif args.controller:
        cfg = cfg.with_control(controller=args.controller)
    if args.robot:
        cfg = cfg.replace(robot=args.robot)
    if args.engine:
        cfg = cfg.with_engine(args.engine)
    t0 = time.perf_counter()
    result = run_experiment(cfg)
    out = result.write(args.out, figures=not args.no_figures)
    s = result.summary()
    pk = s["peak_reaction"]
    print(
        f"experiment ({'RNS' if s['reactionless'] else 'no RNS'}, axis {cfg.control.axis}): {s['outcome']}"
        f"{' (' + s['reason'] + ')' if s['reason'] else ''} in {time.perf_counter() - t0:.1f} s wall\n"
        f"  peak rigid-grip reaction: tangential {pk['tangential']:.3e} N, normal {pk['normal']:.3e} N, "
        f"moment {pk['moment']:.3e} N m\n"
        f"  final tip error {1000 * s['final_tip_error_m']:.3f} mm, posture error {s['final_posture_error_deg']:.3f} deg\n"
        f"  wrote {out}/summary.json, timeseries.csv{'' if args.no_figures else ' and figures'}"
    )
    if args.strict and s["outcome"] != "completed":
        return EXIT_RUN_FAILED
    return 0


def _walk_config(args: argparse.Namespace, *, spatial: bool = False):
    """The walk's configuration (planar, or spatial over 3-D terrain) from the file and the flags."""
    from .control import axis_rows

    if spatial:
        from .spatial_walk import load_spatial_walk_config as load
    else:
        from .gait import load_walk_config as load
    cfg = load(args.config)
    if args.robot:
        cfg = cfg.replace(robot=args.robot)
    changes = {}
    if args.axis is not None:
        changes["axis"] = args.axis
    if args.controller is not None:
        changes["controller"] = args.controller
    if changes:
        cfg = cfg.with_control(**changes)
    if args.engine:
        cfg = cfg.with_engine(args.engine)
    if args.cycles is not None:
        if args.cycles < 1:
            raise ReactionlessError(f"--cycles: must be >= 1, got {args.cycles}")
        cfg = cfg.replace(cycles=args.cycles)
    axis_rows(cfg.control.axis, 6 if spatial else 3)  # a bad axis: one line before anything runs
    return cfg


def _walk(args: argparse.Namespace) -> int:
    from .gait import walk

    if _is_spatial(args.robot):
        from .spatial_walk import spatial_walk

        cfg = _walk_config(args, spatial=True)
        t0 = time.perf_counter()
        result = spatial_walk(cfg, seed=args.seed)
        out = result.write(args.out, figures=not args.no_figures, animation=not args.no_figures)
        rec = result.record()
        print(f"walk {rec['robot']} (axis {rec['axis']}, seed {args.seed}): {rec['outcome']}"
              f"{' (' + rec['reason'] + ')' if rec['reason'] else ''}; {rec['steps_completed']} of "
              f"{rec['steps_planned']} steps in {time.perf_counter() - t0:.1f} s wall ({rec['engine']} engine)\n"
              f"  min w {rec['min_w']:.3g}; peak reaction along the axis {rec['peak_reaction_axis']:.3g}\n"
              f"  wrote {out}/summary.json, timeseries.parquet{'' if args.no_figures else ', figures and walk.gif'}")
        return EXIT_RUN_FAILED if args.strict and rec["outcome"] != "completed" else 0
    cfg = _walk_config(args)
    t0 = time.perf_counter()
    result = walk(cfg, seed=args.seed)
    out = result.write(args.out, figures=not args.no_figures, animation=not args.no_figures)
    rec = result.record()
    print(
        f"walk (axis {rec['axis']}, seed {args.seed}): {rec['outcome']}"
        f"{' (' + rec['reason'] + ')' if rec['reason'] else ''}; {rec['steps_completed']} of "
        f"{rec['steps_planned']} steps in {time.perf_counter() - t0:.1f} s wall\n"
        f"  min w {rec['min_w']:.3g}; peak spring reaction: tangential {rec['peak_spring_tangential']:.3g} N, "
        f"normal {rec['peak_spring_normal']:.3g} N\n"
        f"  wrote {out}/summary.json, timeseries.csv{'' if args.no_figures else ', figures and walk.gif'}"
    )
    if args.strict and rec["outcome"] != "completed":
        return EXIT_RUN_FAILED
    return 0


def _montecarlo(args: argparse.Namespace) -> int:
    from .study import run_study

    cfg = _walk_config(args, spatial=True) if _is_spatial(args.robot) else _walk_config(args)
    if args.runs < 1:
        raise ReactionlessError(f"--runs: must be >= 1, got {args.runs}")
    if args.workers is not None and args.workers < 0:
        raise ReactionlessError(f"--workers: must be >= 0, got {args.workers}")
    out = Path(args.out or f"out/montecarlo-{cfg.control.axis}")
    result = run_study(cfg, runs=args.runs, seed=args.seed, out=out, workers=args.workers,
                       scheduler=args.scheduler, progress=not args.no_progress)
    counts = ", ".join(f"{k} {v}" for k, v in result.outcomes().items())
    print(f"montecarlo (axis {cfg.control.axis}, {args.runs} runs, seed {args.seed}): {counts}; "
          f"{result.computed} computed, {args.runs - result.computed} resumed, {result.wall_s:.1f} s wall\n"
          f"  wrote {out}/summary.json and runs.csv")
    return 0


def _add_walk_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="NAME|FILE", help="planar-6dof (default) or a spatial robot (its walk over "
                   "3-D terrain)")
    p.add_argument("--axis", metavar="AXIS", help="reactionless axis: planar tangential|normal|moment (default: "
                   "tangential); spatial e.g. normal (default), force, t1,t2")
    p.add_argument("--controller", choices=LAW_NAMES, help="control law (default: paper, eq. 13)")
    p.add_argument("--seed", type=int, default=0, help="terrain seed (default: %(default)s)")
    p.add_argument("--cycles", type=int, help="motion cycles, one step of each arm (default: 8)")
    p.add_argument("--config", metavar="FILE", help="TOML configuration overriding the defaults")
    p.add_argument("--engine", choices=ENGINES, help="compiled (fast, default) or Python reference loop")


def _paper(args: argparse.Namespace) -> int:
    from .paper import run_paper

    if args.runs < 1:
        raise ReactionlessError(f"--runs: must be >= 1, got {args.runs}")
    t0 = time.perf_counter()
    run_paper(args.out, runs=args.runs, cycles=args.cycles, workers=args.workers, scheduler=args.scheduler,
              progress=not args.no_progress)
    print(f"paper: wrote {args.out}/index.md in {time.perf_counter() - t0:.1f} s wall")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import run_bench, write_json

    if args.repeats < 1 or args.runs < 1:
        raise ReactionlessError("--repeats and --runs must be >= 1")
    if args.robot is not None:
        from .model import load_tree

        load_tree(args.robot)  # a bad name or file: one line, exit 2
    result = run_bench(repeats=args.repeats, runs=args.runs, studies=not args.no_studies, workers=args.workers,
                       robot=args.robot)
    if args.json:
        write_json(result, args.json)
        print(f"bench: wrote {args.json}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from .compare import run_compare

    if args.runs < 1:
        raise ReactionlessError(f"--runs: must be >= 1, got {args.runs}")
    run_compare(args.out, runs=args.runs, cycles=args.cycles, workers=args.workers, progress=not args.no_progress)
    print(f"compare: wrote {args.out}/controllers.md")
    return 0


def _robot(args: argparse.Namespace) -> int:
    from .model import describe_tree, load_tree
    from .robot import Robot, preset_names, resolve_robot, robot_to_dict

    if args.list:
        for name in preset_names():
            tree = load_tree(name)
            kind = "planar" if tree.planar else "spatial"
            print(f"{name:20s} {kind:8s} {tree.n_joints:2d} joints, grippers {', '.join(tree.gripper_names)}")
        return 0
    if not args.spec:
        raise ReactionlessError("robot: give a preset name or a TOML file (or --list)")
    tree = load_tree(args.spec)
    if tree.source == "planar robot":  # the planar TOML format: print it in that format
        robot = resolve_robot(args.spec)
        assert isinstance(robot, Robot)
        print(json.dumps(robot_to_dict(robot), indent=2))
    else:
        print(json.dumps(describe_tree(tree), indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reactionless",
        description="Reactionless gaits for ground-gripping robots: simulate, control, study.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"reactionless {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("experiment", help="the paper's air-floating single-step experiment (section 4)")
    p.add_argument("--no-rns", action="store_true", help="run without reactionless control (the baseline)")
    p.add_argument("--controller", choices=LAW_NAMES, help="control law (default: paper, eq. 13)")
    p.add_argument("--config", metavar="FILE", help="TOML configuration overriding the defaults")
    p.add_argument("--robot", metavar="NAME|FILE", help="robot preset or TOML file, planar or spatial "
                   "(default: air-floating; `reactionless robot --list`)")
    p.add_argument("--axis", metavar="AXIS", help="reactionless components: planar tangential|normal|moment; "
                   "spatial e.g. force, normal, t1,t2, moment, all (default: tangential / force)")
    p.add_argument("--engine", choices=ENGINES, help="compiled (fast, default) or Python reference loop")
    p.add_argument("--out", metavar="DIR", default="out/experiment", help="output folder (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--strict", action="store_true", help="exit 3 unless the run completed")
    p.set_defaults(func=_experiment)

    p = sub.add_parser("walk", help="walk the 6-DOF robot over one random terrain (section 5)")
    _add_walk_args(p)
    p.add_argument("--out", metavar="DIR", default="out/walk", help="output folder (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the animation")
    p.add_argument("--strict", action="store_true", help="exit 3 unless the walk completed")
    p.set_defaults(func=_walk)

    p = sub.add_parser("montecarlo", help="Monte Carlo study over independent random terrains")
    _add_walk_args(p)
    p.add_argument("--runs", type=int, default=50, help="number of terrains (default: %(default)s)")
    p.add_argument("--workers", type=int, help="worker processes of the local Dask cluster; 0 = serial "
                                               "(default: one per CPU)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="send the runs to this existing Dask scheduler")
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/montecarlo-AXIS)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_montecarlo)

    p = sub.add_parser("paper", help="regenerate every result of the paper into one folder with an index")
    p.add_argument("--out", metavar="DIR", default="out/paper", help="output folder (default: %(default)s)")
    p.add_argument("--runs", type=int, default=50, help="terrains per study (default: %(default)s)")
    p.add_argument("--cycles", type=int, default=8, help="motion cycles per walk (default: %(default)s)")
    p.add_argument("--workers", type=int, help="Dask worker processes (default: one per CPU; 0 = serial)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_paper)

    p = sub.add_parser("bench", help="engine cost per step (reference, fast, floor) and study wall times")
    p.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    p.add_argument("--repeats", type=int, default=5, help="timings per figure; medians reported (default: %(default)s)")
    p.add_argument("--runs", type=int, default=50, help="terrains per study (default: %(default)s)")
    p.add_argument("--no-studies", action="store_true", help="skip the two 50-terrain studies")
    p.add_argument("--workers", type=int, help="Dask worker processes for the studies (default: one per CPU)")
    p.add_argument("--robot", metavar="NAME|FILE", help="any other preset than planar-6dof: its experiment swing on "
                   "the general core's engines (no studies)")
    p.set_defaults(func=_bench)

    p = sub.add_parser("compare", help="every controller, both axes, the same terrains (singularity study)")
    p.add_argument("--out", metavar="DIR", default="out/compare", help="output folder (default: %(default)s)")
    p.add_argument("--runs", type=int, default=50, help="terrains per study (default: %(default)s)")
    p.add_argument("--cycles", type=int, default=8, help="motion cycles per walk (default: %(default)s)")
    p.add_argument("--workers", type=int, help="Dask worker processes (default: one per CPU; 0 = serial)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_compare)

    p = sub.add_parser("robot", help="validate and print a robot description")
    p.add_argument("spec", nargs="?", metavar="NAME|FILE")
    p.add_argument("--list", action="store_true", help="list the shipped presets (planar and spatial)")
    p.set_defaults(func=_robot)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ReactionlessError as exc:
        print(f"reactionless: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("reactionless: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
