"""Command line: ``reactionless experiment|robot ...``.

No traceback, ever: every error is one line on stderr, and the exit status says which kind it was:

* ``0``: done. A run that ends diverged is not an error of the command: it is
  reported in ``summary.json`` (exit status 0), unless ``--strict`` is given.
* ``1``: an internal error (a bug): one line naming the command and the
  exception, with the hint to run again with ``--debug`` for the traceback.
* ``2``: bad input: a wrong robot or configuration file, an infeasible
  trajectory, a bad flag or value (argparse's own errors included), an output
  folder that cannot be made, a file that cannot be read or written, an
  unreachable ``--scheduler``. The line names the file, field or flag.
* ``3``: a failed run under ``--strict`` (the run did not complete).
* ``130``: interrupted (Ctrl-C).
* ``141`` (128 + SIGPIPE, what a shell reports for a tool killed by a closed
  pipe): stdout was closed early (``reactionless robot X | head``); nothing is
  printed.

``--debug`` (before or after the command) lets any error propagate with its traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

from ._memory import keep_freed_memory
from .checks import check_gravity, check_seed, check_whole
from .engines import ENGINES
from .errors import ReactionlessError
from .laws import NAMES as LAW_NAMES

EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 3
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE

DEBUG_HINT = "run again with --debug to see the traceback"


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the usage is one ``--help`` away); still exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n")


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in str(text).splitlines() if part.strip())


def _whole_arg(check, what: str):
    """An argparse ``type``: a whole number that ``check`` accepts (its error: ``expected WHAT, got 'TEXT'``)."""

    def parse(text: str) -> int:
        try:
            return check(int(text))
        except (ValueError, ReactionlessError):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None

    return parse


_seed_arg = _whole_arg(check_seed, "a whole number >= 0")
_log_every_arg = _whole_arg(lambda n: check_whole(n, "--log-every", minimum=1), "a whole number >= 1")


def _seconds_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return value


def _check_out_dir(path, flag: str = "--out") -> None:
    """Refuse, before anything runs and without creating anything, an output folder that cannot be made."""
    p = Path(path)
    for folder in (p, *p.parents):
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                raise ReactionlessError(f"{flag} {path}: cannot create this folder: {folder} is not a folder")
            if not os.access(folder, os.W_OK | os.X_OK):
                raise ReactionlessError(f"{flag} {path}: cannot create this folder: no permission to write in {folder}")
            return


def _is_spatial(spec: str | None) -> bool:
    if spec is None:
        return False
    from .model import load_tree

    return not load_tree(spec).planar


def _spatial_experiment(args: argparse.Namespace) -> int:
    from .spatial_experiment import load_spatial_experiment_config, run_spatial_experiment

    cfg = _with_flexible(load_spatial_experiment_config(args.config).replace(robot=args.robot), args)
    if args.engine:
        cfg = cfg.with_engine(args.engine)
    if args.no_rns:
        cfg = cfg.with_control(controller="no-rns")
    elif args.controller:
        cfg = cfg.with_control(controller=args.controller)
    if args.axis is not None:
        cfg = cfg.with_control(axis=args.axis)
    t0 = time.perf_counter()
    result = run_spatial_experiment(cfg)
    out = result.write(args.out, figures=not args.no_figures, log_every=args.log_every)
    if not args.no_figures:
        from .viewer import write_animation

        write_animation(result, out / "animation.html")
    s = result.summary()
    pk = s["peak_reaction"]
    print(
        f"experiment {s['robot']} ({'RNS' if s['reactionless'] else 'no RNS'}, axis {cfg.control.axis}"
        f"{', flexible joints' if cfg.flexible.enabled else ''}): {s['outcome']}"
        f"{' (' + s['reason'] + ')' if s['reason'] else ''} in {time.perf_counter() - t0:.1f} s wall "
        f"({s['engine']} engine)\n"
        f"  peak rigid-grip reaction: force (t1, t2, n) {pk['t1']:.3e}, {pk['t2']:.3e}, {pk['n']:.3e} N; "
        f"moment {max(pk['m1'], pk['m2'], pk['mn']):.3e} N m; along the axis {s['peak_reaction_axis']:.3e}\n"
        f"  final tip error {1000 * s['final_tip_error_m']:.3f} mm, rotation error {s['final_rotation_error_deg']:.3f} deg\n"
        f"  wrote {out}/summary.json, timeseries.parquet{'' if args.no_figures else ', figures and animation.html'}"
    )
    if args.strict and s["outcome"] != "completed":
        return EXIT_RUN_FAILED
    return 0


def _with_flexible(cfg, args: argparse.Namespace):
    """``--flexible``: the configuration's ``[flexible]`` joints, turned on."""
    if not args.flexible:
        return cfg
    import dataclasses

    return cfg.replace(flexible=dataclasses.replace(cfg.flexible, enabled=True))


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
    cfg = _with_flexible(cfg, args)
    t0 = time.perf_counter()
    result = run_experiment(cfg)
    out = result.write(args.out, figures=not args.no_figures, log_every=args.log_every)
    if not args.no_figures:
        from .viewer import write_animation

        write_animation(result, out / "animation.html")
    s = result.summary()
    pk = s["peak_reaction"]
    print(
        f"experiment ({'RNS' if s['reactionless'] else 'no RNS'}, axis {cfg.control.axis}"
        f"{', flexible joints' if cfg.flexible.enabled else ''}): {s['outcome']}"
        f"{' (' + s['reason'] + ')' if s['reason'] else ''} in {time.perf_counter() - t0:.1f} s wall\n"
        f"  peak rigid-grip reaction: tangential {pk['tangential']:.3e} N, normal {pk['normal']:.3e} N, "
        f"moment {pk['moment']:.3e} N m\n"
        f"  final tip error {1000 * s['final_tip_error_m']:.3f} mm, posture error {s['final_posture_error_deg']:.3f} deg\n"
        f"  wrote {out}/summary.json, timeseries.csv{'' if args.no_figures else ', figures and animation.html'}"
    )
    if args.strict and s["outcome"] != "completed":
        return EXIT_RUN_FAILED
    return 0


def _engine_and_cycles(cfg, args: argparse.Namespace):
    """``cfg`` with a walk's ``--engine`` and ``--cycles`` applied (checked)."""
    if args.engine:
        cfg = cfg.with_engine(args.engine)
    if args.cycles is not None:
        if args.cycles < 1:
            raise ReactionlessError(f"--cycles: must be >= 1, got {args.cycles}")
        cfg = cfg.replace(cycles=args.cycles)
    return cfg


def _walk_config(args: argparse.Namespace, *, spatial: bool = False):
    """The walk's configuration (planar, or spatial over 3-D terrain) from the file and the flags."""
    import dataclasses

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
    cfg = _engine_and_cycles(cfg, args)
    if args.preview:
        cfg = cfg.replace(trajectory=dataclasses.replace(cfg.trajectory, preview=True))
    axis_rows(cfg.control.axis, 6 if spatial else 3)  # a bad axis: one line before anything runs
    return cfg


WALK_PAGES = ", figures, walk.gif, animation.html and report.html"


def _walk_pages(result, out: Path) -> None:
    """A walk's pages beside its figures: the interactive animation, then the report (which links it)."""
    from .report import write_walk_report
    from .viewer import write_animation

    write_animation(result, out / "animation.html")
    write_walk_report(out)


def _grip_lines(peaks: dict[str, dict[str, float]], model: str) -> str:
    """One line per gripper: its peak force while it held (the summary's ``grippers``)."""
    what = "spring force" if model == "spring" else "rigid-grip reaction"
    return "".join(f"  gripper {g} held with peak {what}: tangential {p['tangential']:.3g} N, pull-out "
                   f"{p['pull_out']:.3g} N, moment {p['moment']:.3g} N m\n" for g, p in peaks.items())


def _is_crawl(spec: str | None) -> bool:
    """Whether ``spec`` names a robot with more than two grippers (it walks by crawling)."""
    if spec is None:
        return False
    from .model import load_tree

    return len(load_tree(spec).grippers) > 2


def _crawl(args: argparse.Namespace) -> int:
    """``walk`` for a robot with more than two grippers: the crawl (:mod:`reactionless.crawl`)."""
    from tqdm import tqdm

    from .crawl import crawl, load_crawl_config

    if args.axis is not None:
        raise ReactionlessError("--axis: a crawl holds no reactionless axis (its grips share the reaction; "
                                "--controller qp keeps each within its holding limits)")
    if args.preview:
        raise ReactionlessError("--preview: the swing preview is for planar walks only")
    cfg = load_crawl_config(args.config).replace(robot=args.robot)
    if args.controller is not None:
        cfg = cfg.with_control(controller=args.controller)
    cfg = _engine_and_cycles(cfg, args)
    t0 = time.perf_counter()
    with tqdm(total=1, desc="crawl", unit="swing", disable=None) as bar:
        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        result = crawl(cfg, seed=args.seed, progress=progress)
    out = result.write(args.out, figures=not args.no_figures, log_every=args.log_every)
    rec = result.record()
    print(f"crawl {rec['robot']} ({rec['controller']}, order {' '.join(rec['order'])}, seed {args.seed}): "
          f"{rec['outcome']}{' (' + rec['reason'] + ')' if rec['reason'] else ''}; {rec['steps_completed']} of "
          f"{rec['steps_planned']} swings in {time.perf_counter() - t0:.1f} s wall ({rec['engine']} engine)\n"
          f"{_grip_lines(result.gripper_peaks(), cfg.grip.model)}"
          f"  wrote {out}/summary.json, timeseries.parquet{'' if args.no_figures else ', grip_forces.png'}")
    return EXIT_RUN_FAILED if args.strict and rec["outcome"] != "completed" else 0


def _walk(args: argparse.Namespace) -> int:
    from .gait import walk

    if _is_crawl(args.robot):
        return _crawl(args)
    if _is_spatial(args.robot):
        from .spatial_walk import spatial_walk

        cfg = _walk_config(args, spatial=True)
        t0 = time.perf_counter()
        result = spatial_walk(cfg, seed=args.seed)
        out = result.write(args.out, figures=not args.no_figures, animation=not args.no_figures,
                           log_every=args.log_every)
        if not args.no_figures:
            _walk_pages(result, out)
        rec = result.record()
        print(f"walk {rec['robot']} (axis {rec['axis']}, seed {args.seed}): {rec['outcome']}"
              f"{' (' + rec['reason'] + ')' if rec['reason'] else ''}; {rec['steps_completed']} of "
              f"{rec['steps_planned']} steps in {time.perf_counter() - t0:.1f} s wall ({rec['engine']} engine)\n"
              f"  min w {rec['min_w']:.3g}; peak reaction along the axis {rec['peak_reaction_axis']:.3g}\n"
              f"{_grip_lines(result.gripper_peaks(), cfg.grip.model)}"
              f"  wrote {out}/summary.json, timeseries.parquet{'' if args.no_figures else WALK_PAGES}")
        return EXIT_RUN_FAILED if args.strict and rec["outcome"] != "completed" else 0
    cfg = _walk_config(args)
    t0 = time.perf_counter()
    result = walk(cfg, seed=args.seed)
    out = result.write(args.out, figures=not args.no_figures, animation=not args.no_figures,
                       log_every=args.log_every)
    if not args.no_figures:
        _walk_pages(result, out)
    rec = result.record()
    print(
        f"walk (axis {rec['axis']}, seed {args.seed}): {rec['outcome']}"
        f"{' (' + rec['reason'] + ')' if rec['reason'] else ''}; {rec['steps_completed']} of "
        f"{rec['steps_planned']} steps in {time.perf_counter() - t0:.1f} s wall\n"
        f"  min w {rec['min_w']:.3g}; peak spring reaction: tangential {rec['peak_spring_tangential']:.3g} N, "
        f"normal {rec['peak_spring_normal']:.3g} N\n"
        f"{_grip_lines(result.gripper_peaks(), cfg.grip.model)}"
        f"  wrote {out}/summary.json, timeseries.csv{'' if args.no_figures else WALK_PAGES}"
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
    _check_out_dir(out)
    result = run_study(cfg, runs=args.runs, seed=args.seed, out=out, workers=args.workers,
                       scheduler=args.scheduler, scheduler_timeout=args.scheduler_timeout,
                       progress=not args.no_progress)
    from .report import write_study_report

    write_study_report(out, result.summary(), result.rows)
    counts = ", ".join(f"{k} {v}" for k, v in result.outcomes().items())
    print(f"montecarlo (axis {cfg.control.axis}, {args.runs} runs, seed {args.seed}): {counts}; "
          f"{result.computed} computed, {args.runs - result.computed} resumed, {result.wall_s:.1f} s wall\n"
          f"  wrote {out}/summary.json, runs.csv and report.html")
    return 0


def _times_arg(text: str) -> list[float]:
    """``--swing-times 8,6,4``: seconds, each > 0."""
    out = []
    for part in text.split(","):
        out.append(_seconds_arg(part.strip()))
    return out


def _laws_arg(text: str) -> list[str]:
    names = [part.strip() for part in text.split(",") if part.strip()]
    unknown = [n for n in names if n not in LAW_NAMES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"expected law names joined by commas from {', '.join(LAW_NAMES)}, "
                                         f"got {text!r}")
    return names


def _speed(args: argparse.Namespace) -> int:
    from .speed import run_speed_study

    if args.controller is not None:
        raise ReactionlessError("--controller: the speed study compares the laws of --laws (e.g. --laws qp,no-rns)")
    cfg = _walk_config(args, spatial=True) if _is_spatial(args.robot) else _walk_config(args)
    if args.runs < 1:
        raise ReactionlessError(f"--runs: must be >= 1, got {args.runs}")
    if args.workers is not None and args.workers < 0:
        raise ReactionlessError(f"--workers: must be >= 0, got {args.workers}")
    target = args.target if args.target is not None else max(1, args.runs - 1)
    if not 1 <= target <= args.runs:
        raise ReactionlessError(f"--target: must be between 1 and --runs ({args.runs}), got {target}")
    out = Path(args.out)
    _check_out_dir(out)
    res = run_speed_study(cfg, law_names=args.laws, swing_times=args.swing_times, runs=args.runs, seed=args.seed,
                          target=target, out=out, workers=args.workers, scheduler=args.scheduler,
                          scheduler_timeout=args.scheduler_timeout, progress=not args.no_progress)
    lines = [f"speed ({args.runs} runs, seed {args.seed}, target {target}):"]
    for law, best in res["shortest_swing_time_s"].items():
        rates = ", ".join(f"{r['swing_time_s']:g} s {r['completed']}" for r in res["rows"] if r["law"] == law)
        lines.append(f"  {law}: shortest swing {'none of the times' if best is None else f'{best:g} s'} "
                     f"(completed: {rates})")
    lines.append(f"  wrote {out}/speed.csv, speed.json, speed.png")
    print("\n".join(lines))
    return 0


def _add_walk_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="NAME|FILE", help="planar-6dof (default) or a spatial robot (its walk over "
                   "3-D terrain)")
    p.add_argument("--axis", metavar="AXIS", help="reactionless axis: planar tangential|normal|moment (default: "
                   "tangential); spatial e.g. normal (default), force, t1,t2")
    p.add_argument("--controller", choices=LAW_NAMES, help="control law (default: paper, eq. 13)")
    p.add_argument("--seed", type=_seed_arg, default=0, help="terrain seed, a whole number >= 0 (default: %(default)s)")
    p.add_argument("--cycles", type=int, help="motion cycles, one step of each arm (default: 8)")
    p.add_argument("--config", metavar="FILE", help="TOML configuration overriding the defaults")
    p.add_argument("--engine", choices=ENGINES, help="compiled (fast, default) or Python reference loop")
    p.add_argument("--preview", action="store_true", help="plan each step's hold by previewing its swing under "
                   "the law (trajectory.preview; planar walks)")


def _paper(args: argparse.Namespace) -> int:
    from .paper import run_paper

    if args.runs < 1:
        raise ReactionlessError(f"--runs: must be >= 1, got {args.runs}")
    t0 = time.perf_counter()
    run_paper(args.out, runs=args.runs, cycles=args.cycles, workers=args.workers, scheduler=args.scheduler,
              scheduler_timeout=args.scheduler_timeout, log_every=args.log_every, progress=not args.no_progress)
    print(f"paper: wrote {args.out}/index.md and report.html in {time.perf_counter() - t0:.1f} s wall")
    return 0


def _stiffness_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas [N m/rad], got {text!r}") from None
    if not values or any(not (v > 0 and math.isfinite(v)) for v in values):
        raise argparse.ArgumentTypeError(f"expected numbers > 0 separated by commas [N m/rad], got {text!r}")
    return values


def _flexible(args: argparse.Namespace) -> int:
    from .experiment import load_experiment_config
    from .flexible_study import DEFAULT_STIFFNESSES, sweep, write

    base = load_experiment_config(args.config)
    if args.engine:
        base = base.with_engine(args.engine)
    t0 = time.perf_counter()

    def progress(row, i, total):
        joints = "rigid joints" if row.stiffness is None else f"k = {row.stiffness:g} N m/rad"
        print(f"  [{i}/{total}] {joints:22s} {'RNS   ' if row.reactionless else 'no RNS'}: {row.outcome:9s} "
              f"peak F_y {row.peak_tangential:.3e} N, normal {row.peak_normal:.3e} N", flush=True)

    rows, results = sweep(args.stiffness or DEFAULT_STIFFNESSES, base=base, rotor_inertia=args.rotor_inertia,
                          sensing=args.sensing, engine=base.simulation.engine, progress=progress)
    out = write(rows, results, args.out, base=base, figures=not args.no_figures)
    print(f"flexible: {len(rows)} runs in {time.perf_counter() - t0:.1f} s wall; wrote {out}/sweep.csv, sweep.json"
          f"{'' if args.no_figures else ', flexible-sweep.png, flexible-reactions.png'}")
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


def _stand(args: argparse.Namespace) -> int:
    import numpy as np

    from . import support
    from .model import load_tree

    tree = load_tree(args.robot)
    gravity = check_gravity(args.gravity, "--gravity")
    grippers = None if args.grippers is None else [g.strip() for g in args.grippers.split(",") if g.strip()]
    stance = support.hold_posture(tree, grippers=grippers, gravity=gravity, contact=args.contact)
    rec = stance.record()
    if args.json:
        Path(args.json).write_text(json.dumps({"robot": tree.name, **rec}, indent=2) + "\n")
    print(f"stand {tree.name} ({stance.contact} contacts, gravity {_vector(stance.gravity)} m/s^2): weight "
          f"{rec['weight_N']:.4g} N on {len(stance.grippers)} grips")
    print(f"  {'gripper':8s} {'normal [N]':>11s} {'tangential':>11s} {'|F| [N]':>10s} {'share':>7s}")
    for name, w, share in zip(stance.grippers, stance.wrenches, stance.share()):
        normal = w[2]  # flat ground in the preset's frame: the surface's normal is +z, a push is positive
        tangential = math.hypot(w[0], w[1])
        print(f"  {name:8s} {normal:11.4g} {tangential:11.4g} {math.hypot(normal, tangential):10.4g} {share:7.4f}")
    pulled = [name for name, w in zip(stance.grippers, stance.wrenches) if w[2] < 0.0]
    if tree.holding_force is not None:
        over = [name for name, w in zip(stance.grippers, stance.wrenches)
                if w[2] < 0.0 and np.linalg.norm(w[:3]) > tree.holding_force]
        print(f"  holding force {tree.holding_force:g} N (a grip fails when pulled with |F| above it): "
              f"{'grips over it: ' + ', '.join(over) if over else 'every grip holds'}"
              f"{'; pulled: ' + ', '.join(pulled) if pulled else ''}")
    print(f"  largest joint torque {np.max(np.abs(stance.torques)):.4g} N m"
          f"{chr(10) + '  wrote ' + args.json if args.json else ''}")
    return 0


def _vector(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


DEBUG_HELP = "on an error, show the Python traceback instead of one line"
LOG_EVERY_HELP = ("write every N-th sample of the time series, the first always (default: %(default)s, every "
                  "sample); the summary, its peaks and the figures still use every sample")
SCHEDULER_TIMEOUT_HELP = ("seconds to wait for --scheduler to answer before giving up with exit status 2 "
                          "(default: %(default)s)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="reactionless",
        description="Reactionless gaits for ground-gripping robots: simulate, control, study.",
        epilog="Exit status: 0 done; 1 internal error (one line; --debug shows the traceback); 2 bad input "
               "(one line naming the file, field or flag); 3 the run did not complete (--strict); "
               "141 stdout closed early.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"reactionless {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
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
    p.add_argument("--flexible", action="store_true", help="elastic joints: each motor behind a torsional spring "
                   "(the config's [flexible] section, or inferred Harmonic Drive values; docs/flexible.md)")
    p.add_argument("--out", metavar="DIR", default="out/experiment", help="output folder (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures and the animation")
    p.add_argument("--log-every", type=_log_every_arg, default=1, metavar="N", help=LOG_EVERY_HELP)
    p.add_argument("--strict", action="store_true", help="exit 3 unless the run completed")
    p.set_defaults(func=_experiment)

    p = sub.add_parser("walk", help="walk the 6-DOF robot over one random terrain (section 5); a spatial robot walks "
                                    "over 3-D terrain, one with more than two grippers crawls (docs/crawl.md)")
    _add_walk_args(p)
    p.add_argument("--out", metavar="DIR", default="out/walk", help="output folder (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures, the animations and the report")
    p.add_argument("--log-every", type=_log_every_arg, default=1, metavar="N", help=LOG_EVERY_HELP)
    p.add_argument("--strict", action="store_true", help="exit 3 unless the walk completed")
    p.set_defaults(func=_walk)

    p = sub.add_parser("montecarlo", help="Monte Carlo study over independent random terrains")
    _add_walk_args(p)
    p.add_argument("--runs", type=int, default=50, help="number of terrains (default: %(default)s)")
    p.add_argument("--workers", type=int, help="worker processes of the local Dask cluster; 0 = serial "
                                               "(default: one per CPU)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="send the runs to this existing Dask scheduler")
    p.add_argument("--scheduler-timeout", type=_seconds_arg, default=5.0, metavar="SECONDS",
                   help=SCHEDULER_TIMEOUT_HELP)
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/montecarlo-AXIS)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_montecarlo)

    p = sub.add_parser("speed", help="how fast can it go: the shortest swing time at which each law completes "
                                     "the terrains (docs/grip-limits.md)")
    _add_walk_args(p)
    p.add_argument("--laws", type=_laws_arg, default=["qp", "no-rns"], metavar="LAW,LAW",
                   help="the laws compared (default: qp,no-rns)")
    p.add_argument("--swing-times", type=_times_arg, default=[8.0, 6.0, 4.0, 3.0], metavar="S,S",
                   help="swing times [s] tried (default: 8,6,4,3)")
    p.add_argument("--runs", type=int, default=50, help="terrains per study (default: %(default)s)")
    p.add_argument("--target", type=int, help="runs a law must complete (default: all but one)")
    p.add_argument("--workers", type=int, help="worker processes of the local Dask cluster; 0 = serial "
                                               "(default: one per CPU)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="send the runs to this existing Dask scheduler")
    p.add_argument("--scheduler-timeout", type=_seconds_arg, default=5.0, metavar="SECONDS",
                   help=SCHEDULER_TIMEOUT_HELP)
    p.add_argument("--out", metavar="DIR", default="out/speed", help="output folder (default: %(default)s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_speed)

    p = sub.add_parser("paper", help="regenerate every result of the paper into one folder with an index")
    p.add_argument("--out", metavar="DIR", default="out/paper", help="output folder (default: %(default)s)")
    p.add_argument("--runs", type=int, default=50, help="terrains per study (default: %(default)s)")
    p.add_argument("--cycles", type=int, default=8, help="motion cycles per walk (default: %(default)s)")
    p.add_argument("--workers", type=int, help="Dask worker processes (default: one per CPU; 0 = serial)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler")
    p.add_argument("--scheduler-timeout", type=_seconds_arg, default=5.0, metavar="SECONDS",
                   help=SCHEDULER_TIMEOUT_HELP)
    p.add_argument("--log-every", type=_log_every_arg, default=1, metavar="N",
                   help="the experiments' and walks' timeseries.csv: " + LOG_EVERY_HELP)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=_paper)

    p = sub.add_parser("flexible", help="the experiment on flexible joints: a sweep of the joints' stiffness, "
                       "with and without RNS (does elasticity explain the paper's 0.5 N?)")
    p.add_argument("--stiffness", type=_stiffness_list, metavar="K1,K2,...",
                   help="joint stiffnesses [N m/rad] (default: 10 to 10000, the Harmonic Drive range inside)")
    p.add_argument("--rotor-inertia", type=float, metavar="B", help="reflected rotor inertia [kg m^2] "
                   "(default: the config's [flexible] value, 0.067)")
    p.add_argument("--sensing", choices=("motor", "link"), help="what the controller reads (default: motor)")
    p.add_argument("--config", metavar="FILE", help="TOML configuration of the experiment")
    p.add_argument("--engine", choices=ENGINES, help="compiled (fast, default) or Python reference loop")
    p.add_argument("--out", metavar="DIR", default="out/flexible", help="output folder (default: %(default)s)")
    p.add_argument("--no-figures", action="store_true", help="skip the two figures")
    p.set_defaults(func=_flexible)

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

    p = sub.add_parser("stand", help="standing still on several grips: each grip's share of the weight and the "
                                     "joint torques that hold the posture (flat ground, the preset's z up)")
    p.add_argument("--robot", metavar="NAME|FILE", default="quadruped-hubrobo",
                   help="robot preset or file, spatial (default: %(default)s)")
    p.add_argument("--grippers", metavar="A,B,...", help="the grippers that hold (default: all)")
    p.add_argument("--gravity", default="lab", metavar="NAME|GX,GY,GZ",
                   help="zero, asteroid (1e-4 m/s^2), lab (9.81 m/s^2) or a vector gx,gy,gz [m/s^2], world frame, z up "
                        "(a leading minus needs --gravity=-9.81,0,0) (default: %(default)s)")
    p.add_argument("--contact", choices=("point", "6d"), default="point",
                   help="a grip transmits a force (point) or a force and a moment (6d) (default: %(default)s)")
    p.add_argument("--json", metavar="FILE", help="also write the result as JSON")
    p.set_defaults(func=_stand)

    p = sub.add_parser("robot", help="validate and print a robot description")
    p.add_argument("spec", nargs="?", metavar="NAME|FILE")
    p.add_argument("--list", action="store_true", help="list the shipped presets (planar and spatial)")
    p.set_defaults(func=_robot)
    for p in sub.choices.values():  # --debug also after the command (`reactionless walk --debug`)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    return parser


def _error(message: str) -> None:
    print(f"reactionless: error: {_one_line(message)}", file=sys.stderr)


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A Python warning as one line (not the source line under it): ``reactionless: warning: ...``."""
    try:
        print(f"reactionless: warning: {category.__name__}: {_one_line(message)}", file=file or sys.stderr)
    except OSError:  # pragma: no cover - stderr gone
        pass


def _silence_stdout() -> None:
    """After a closed pipe: point stdout at /dev/null, so that the interpreter's last flush is quiet too."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (a test's capture)
        pass


def _run(raw: list[str], running: dict) -> int:
    """Parse and run; ``running["command"]`` says which command, for the message of an internal error."""
    args = build_parser().parse_args(raw)  # argparse's own errors: one line, SystemExit(2)
    running["command"] = f"reactionless {args.command}"
    if getattr(args, "out", None) is not None:
        _check_out_dir(args.out)
    keep_freed_memory()  # glibc keeps freed memory for the next phase (_memory), in this process from now on
    status = args.func(args)
    sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's last flush
    return status


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (the module's docstring gives the rule)."""
    raw = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in raw
    running = {"command": "reactionless"}
    try:
        with warnings.catch_warnings():
            if not debug:
                warnings.showwarning = _warning_line
            return _run(raw, running)
    except BrokenPipeError:
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        print("reactionless: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ReactionlessError as exc:
        if debug:
            raise
        _error(str(exc))
        return EXIT_BAD_INPUT
    except OSError as exc:  # a file or folder the command was given cannot be read or written
        if debug:
            raise
        if exc.filename is None:
            _error(f"{running['command']} failed: {type(exc).__name__}: {exc} ({DEBUG_HINT})")
            return EXIT_INTERNAL
        what = exc.strerror or type(exc).__name__
        other = f" -> {exc.filename2}" if exc.filename2 is not None else ""
        _error(f"{exc.filename}{other}: {what}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # a bug: one line, the traceback behind --debug
        if debug:
            raise
        _error(f"internal error in {running['command']}: {type(exc).__name__}: {exc} ({DEBUG_HINT})")
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
