"""``reactionless bench``: the engines' cost per step, side by side in one run.

Measures, on this machine and in this process:

* ``us_per_step``: microseconds per simulated 1 kHz step of the 6-DOF robot
  (spring-damper grip, the paper's law, normal axis, one 8 s swing on terrain
  0, on the general core as the walks run it) for the ``reference`` (Python)
  engine, the compiled engine on Pinocchio's generic algorithms (``fast``), the
  compiled engine on the robot's generated dynamics (``generated``,
  :mod:`reactionless.generated`; what runs by default where it can), and the
  ``floor``: Pinocchio's own C++ calls that one step needs (CRBA, the bias
  forces and the frame Jacobians once, ABA with the grip wrench four times) and
  nothing else; ``floor_generated``: the same calls on the generated library, so that
  ``ratios["floor_over_floor_generated"]`` is the most the generated dynamics can
  speed a step up (the rest of a step costs the same on either engine);
  ``--robot NAME`` the same for any preset (:func:`run_general_bench`);
* ``us_per_step["mujoco_rk4"]`` (``planar-6dof`` only, when MuJoCo is installed:
  the ``bench`` extra): MuJoCo's own ``mj_step`` of the same chain
  (:func:`reactionless.mjcf.mjcf`, rooted at ``a``, RK4 at 1 ms, the same
  spring-damper root, zero controls, no controller at all), timed in the same
  repeats as ``fast`` and ``generated``, one beside the other, and
  ``ratios["fast_over_mujoco_rk4"]``, ``ratios["generated_over_mujoco_rk4"]``;
  without MuJoCo, one line says so and the key is left out;
* ``montecarlo_s``: wall time of the 50-terrain study for both axes on the
  default engine, both on one local Dask cluster (one worker per CPU) as
  ``reactionless paper`` runs them; the cluster's start (``cluster_start_s``)
  is timed apart.

``fast`` and ``generated`` are timed as whole ``engine.run()`` calls (the law,
servo, log, checks and RK4 of every step, the engine's construction included).

Each figure is the median of ``repeats`` timings; the JSON keeps them all.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import dynamics as dyn
from ._threads import single_threaded
from .control import ComputedTorqueServo, TaskPriorityRNS
from .gait import WalkConfig, plan_step, place_robot, terrain_rng
from .reaction import SpringDamperGrip
from .robot import preset
from .simulation import SimSettings
from .surface import generate_terrain

__all__ = ["run_bench", "run_general_bench", "general_case", "walk_swing_case", "mujoco_rk4_timer"]


def walk_swing_case():
    """The walk's first swing of ``planar-6dof`` on terrain 0, as the planar loop's arguments ``(chain, kwargs)``."""
    robot = preset("planar-6dof")
    cfg = WalkConfig()
    terrain = generate_terrain(cfg.terrain, terrain_rng(0, 0))
    q0 = place_robot(robot, terrain, start_x=0.0, phi0=np.array(robot.initial_joints))
    chain = dyn.build_chain(robot, root="a")
    start = np.round(dyn.tip_pose(chain, chain.create_data(), q0), 9)
    traj, _ = plan_step(cfg, terrain, start, 0.0)  # the walk's first swing
    kwargs = dict(q0=q0, v0=np.zeros(chain.nv), trajectory=traj, controller=TaskPriorityRNS(K=[12.0, 12.0, 12.0]),
                  servo=ComputedTorqueServo(), grip=SpringDamperGrip(), axis="normal",
                  tangent_angle=float(terrain.slope_angle(q0[0])), settings=SimSettings())
    return chain, kwargs


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    info = {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
            "processor": platform.processor() or platform.machine()}
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return info


def general_case(name: str):
    """A swing of preset ``name`` on the general core (8 s at 1 kHz), as a :class:`~reactionless.sim.phase.SpatialPhase`.

    A spatial robot: the spatial experiment's swing. A planar one: the
    air-floating experiment's swing (its paper settings), the tree rooted at
    gripper ``a`` with a planar root.
    """
    from .model import load_tree

    tree = load_tree(name)
    if not tree.planar:
        from .spatial_experiment import SpatialExperimentConfig, spatial_experiment_phase

        return spatial_experiment_phase(SpatialExperimentConfig(robot=name, control_time=8.0, measure_time=8.0))[0]
    from .config import build_runtime
    from .experiment import ExperimentConfig, experiment_phase, plan_experiment

    cfg = ExperimentConfig(robot=name, control_time=8.0, measure_time=8.0)
    robot, _, q0, _, _, _, trajectory = plan_experiment(cfg)
    return experiment_phase(cfg, robot, q0, trajectory, build_runtime(cfg))


def run_general_bench(name: str, *, repeats: int = 5, log=print) -> dict[str, Any]:
    """``us_per_step`` {reference, fast, generated, floor} of preset ``name`` on the general core's engines."""
    return _time_phase(name, general_case(name), repeats=repeats, log=log)


def mujoco_rk4_timer(chain, q0, grip, *, steps: int = 8000):
    """A timer of MuJoCo's bare RK4 step of ``chain``'s robot, or None (with the reason) when MuJoCo is missing.

    The model is :func:`reactionless.mjcf.mjcf` of the robot rooted at ``chain``'s
    root (RK4, 1 ms), the root on ``grip``'s spring-damper anchored at the start
    pose ``q0[:3]``; started at ``q0`` at rest with zero controls. The timer runs
    ``steps`` calls of ``mj_step`` and returns microseconds per step.
    """
    try:
        import mujoco
    except ImportError as exc:
        return None, f"{exc.__class__.__name__}: {exc}"
    from .mjcf import mjcf

    q0 = np.asarray(q0, dtype=float)
    model = mujoco.MjModel.from_xml_string(mjcf(chain.robot, chain.root, kp=grip.kp, kc=grip.kc, anchor=q0[:3]))
    data = mujoco.MjData(model)
    step = mujoco.mj_step

    def timer() -> float:
        data.qpos[:] = q0
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0
        data.time = 0.0
        t0 = time.perf_counter()
        for _ in range(steps):
            step(model, data)
        return (time.perf_counter() - t0) / steps * 1e6

    return timer, None


def _time_phase(name: str, phase, *, repeats: int, log, extra: dict | None = None) -> dict[str, Any]:
    """The engines' cost per step on ``phase``: the Python loop on its first second, the compiled loop on all of it,
    and the floor (the Pinocchio calls of one compiled step), each the median of ``repeats``; ``extra`` {key: timer}:
    more timers (microseconds per step), each run right after the compiled loop in every repeat, reported beside it
    (key in ``us_per_step``, ``fast_over_<key>`` in ``ratios``)."""
    import dataclasses

    from .sim.compiled import engine_for
    from .sim.phase import simulate_spatial_phase

    extra = extra or {}
    short = dataclasses.replace(phase, duration=min(1.0, phase.duration))
    with single_threaded():
        ref, fst = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = simulate_spatial_phase(short)
            ref.append((time.perf_counter() - t0) / len(res.series) * 1e6)
        log(f"{name} reference: {statistics.median(ref):.1f} us/step (median of {repeats} x {len(res.series)} steps)")
        more: dict[str, list[float]] = {key: [] for key in extra}
        gen: list[float] = []
        setup: dict[str, list[float]] = {"fast": [], "generated": []}  # building the engine for the phase [ms]
        has_generated = engine_for(phase).generated  # made (and cached) here, outside the timings

        def timed_run(key: str, generate: bool) -> tuple[float, int]:
            """us per step of one run; the engine's build for the phase timed apart (a phase's set-up, not a
            step: MuJoCo's step beside it does not build its model either)."""
            t0 = time.perf_counter()
            engine = engine_for(phase, generate=generate)
            t1 = time.perf_counter()
            out = engine.run()
            setup[key].append((t1 - t0) * 1e3)
            return (time.perf_counter() - t1) / out.samples * 1e6, out.samples

        for _ in range(repeats):
            us, n_steps = timed_run("fast", False)
            fst.append(us)
            if has_generated:
                gen.append(timed_run("generated", True)[0])
            for key, timer in extra.items():
                more[key].append(timer())
        log(f"{name} fast:      {statistics.median(fst):.2f} us/step (median of {repeats} x {n_steps} steps; "
            f"building the engine for the phase {statistics.median(setup['fast']):.2f} ms, apart)")
        if has_generated:
            log(f"{name} generated: {statistics.median(gen):.2f} us/step (median of {repeats}, beside fast; "
                f"building the engine {statistics.median(setup['generated']):.2f} ms, apart)")
        else:
            log(f"{name} generated: not available (see the notice above)")
        for key, samples in more.items():
            log(f"{name} {key}: {statistics.median(samples):.2f} us/step (median of {repeats}, beside fast)")
        engine = engine_for(phase, generate=False)
        gen_engine = engine_for(phase) if has_generated else None
        floor, gen_floor = [], []
        for _ in range(repeats):  # side by side: the same calls, generic then generated
            floor.append(engine.floor_us(5000))
            if gen_engine is not None:
                gen_floor.append(gen_engine.generated_floor_us(5000))
        log(f"{name} floor:     {statistics.median(floor):.2f} us/step (Pinocchio calls only)")
        if gen_floor:
            log(f"{name} generated floor: {statistics.median(gen_floor):.2f} us/step (the same calls, generated: "
                f"at most {statistics.median(floor) / statistics.median(gen_floor):.1f}x from the dynamics alone)")
    result = {
        "robot": name, "engine": "general core (reactionless.sim)",
        "us_per_step": {"reference": statistics.median(ref), "fast": statistics.median(fst),
                        "floor": statistics.median(floor)},
        "samples_us_per_step": {"reference": ref, "fast": fst, "floor": floor},
        "engine_build_ms": {"fast": statistics.median(setup["fast"])},
        "ratios": {"reference_over_fast": statistics.median(ref) / statistics.median(fst),
                   "fast_over_floor": statistics.median(fst) / statistics.median(floor)},
        "machine": machine(),
    }
    if has_generated:
        result["engine_build_ms"]["generated"] = statistics.median(setup["generated"])
        result["us_per_step"]["generated"] = statistics.median(gen)
        result["samples_us_per_step"]["generated"] = gen
        result["ratios"]["fast_over_generated"] = statistics.median(fst) / statistics.median(gen)
        result["us_per_step"]["floor_generated"] = statistics.median(gen_floor)
        result["samples_us_per_step"]["floor_generated"] = gen_floor
        result["ratios"]["floor_over_floor_generated"] = statistics.median(floor) / statistics.median(gen_floor)
    for key, samples in more.items():
        result["us_per_step"][key] = statistics.median(samples)
        result["samples_us_per_step"][key] = samples
        result["ratios"][f"fast_over_{key}"] = statistics.median(fst) / statistics.median(samples)
        if has_generated:
            result["ratios"][f"generated_over_{key}"] = statistics.median(gen) / statistics.median(samples)
    return result


def run_bench(*, repeats: int = 5, runs: int = 50, studies: bool = True, workers: int | None = None,
              log=print, robot: str | None = None, swing_s: float = 8.0, mujoco_steps: int = 8000) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-ready result.

    ``robot`` None or ``planar-6dof``: the engines on the walk's first swing (and
    the studies), and MuJoCo's bare RK4 step of the same chain beside the
    compiled loop (``mujoco_steps`` steps a repeat), when MuJoCo is installed; any
    other preset: :func:`run_general_bench`. ``swing_s``: the simulated time of
    the compiled loop's swing (the Python loop's: at most 1 s of it).
    """
    from .sim.planar import PlanarModels, planar_phase

    if robot not in (None, "planar-6dof"):
        return run_general_bench(robot, repeats=repeats, log=log)
    chain, kwargs = walk_swing_case()
    phase = planar_phase(PlanarModels(chain.robot), chain, duration=swing_s, **kwargs)
    timer, missing = mujoco_rk4_timer(chain, kwargs["q0"], kwargs["grip"], steps=mujoco_steps)
    if timer is None:
        log(f"bench: MuJoCo is not installed (pip install 'reactionless[bench]'), no mujoco_rk4 timing ({missing})")
    extra = {} if timer is None else {"mujoco_rk4": timer}
    result = _time_phase("planar-6dof (walk swing)", phase, repeats=repeats, log=log, extra=extra)
    if studies:
        from . import study

        result["montecarlo_s"] = {}
        result["montecarlo_outcomes"] = {}
        t0 = time.perf_counter()
        # one cluster for both studies, as `reactionless paper` runs them
        with study.shared_cluster(workers) as address:
            result["cluster_start_s"] = time.perf_counter() - t0
            if address is not None:
                log(f"montecarlo: a local Dask cluster started in {result['cluster_start_s']:.1f} s, apart")
            for axis in ("tangential", "normal"):
                t0 = time.perf_counter()
                res = study.run_study(WalkConfig().with_control(axis=axis), runs=runs, seed=0, workers=workers,
                                      scheduler=address, progress=False)
                result["montecarlo_s"][axis] = time.perf_counter() - t0
                result["montecarlo_outcomes"][axis] = res.outcomes()
                log(f"montecarlo {axis} ({runs} runs): {result['montecarlo_s'][axis]:.1f} s, {res.outcomes()}")
        result["montecarlo_runs"] = runs
    return result


def write_json(result: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
