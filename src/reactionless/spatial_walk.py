"""A spatial robot's walk over rough 3-D terrain (paper section 5, in space), on the general core.

Each step swings the idling gripper ``stride`` metres along +x to the terrain
point there, arriving along the inward normal, with reactionless control over
the chosen reaction components; then it grips, the other lets go, and the roles
swap (the tree is re-rooted at the new supporting gripper). A cycle is one step
of each gripper (the paper's motion cycle).

Choices (**inferred**; the paper's walk is planar):

* the terrain is :mod:`reactionless.model.terrain`'s facet terrain from the seed;
* gripper ``a`` first holds the terrain at ``(start_x, 0)``, its approach axis
  along the inward normal; the robot starts at rest near its sidecar posture,
  with gripper ``b`` put on the terrain under it (:func:`place_second_gripper`);
* a target keeps the tip's heading (its yaw about the vertical) and tilts its
  approach axis onto the inward normal there; grippers grip facets, not the
  steep gaps between them (:meth:`FacetTerrain.grip_point`, 1 mm from the edges);
* the supporting gripper is held rigidly during a step (the compiled engine's
  grip; ``grip.model = "spring"`` runs the spring-damper of eq. 24 on the Python
  loop); at a swap the joint rates carry over and the new supporting gripper is
  held still where the tip arrived;
* a step that ends more than ``pos_tol``/``ang_tol_deg`` from its target after
  ``step_time + settle_time`` ends the walk as ``target_not_reached``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ._threads import single_threaded
from .checks import check_whole
from .config import (ControlConfig, GripConfig, Scenario, ServoConfig, SimulationConfig, TrajectoryConfig,
                     build_runtime, check_walk_timing, from_mapping, read_toml, to_dict)
from .errors import ConfigError, TrajectoryError
from .model import load_tree
from .model import rooted as R
from .model.terrain import FacetTerrain, TerrainParams3D, surface_frame
from .model.tree import RobotTree, limits_inside
from .plan.swing import plan_spatial_swing
from .reaction import grip_peaks, wrench_parts
from .records import Outcome, SpatialResult, write_summary
from .sim import simulate
from .sim.phase import SpatialPhase

__all__ = ["SpatialWalkConfig", "SpatialWalkResult", "spatial_walk", "load_spatial_walk_config", "walk_start", "step_phase",
           "place_second_gripper", "PLACE_CLEARANCE_DEG"]


@dataclass(frozen=True)
class SpatialWalkConfig(Scenario):
    """Settings of a spatial walk (TOML sections in brackets); see the module's docstring."""

    robot: str = "spatial-dual-arm"
    stride: float = 0.04
    step_time: float = 8.0
    settle_time: float = 2.0
    cycles: int = 2
    pos_tol: float = 1e-3
    ang_tol_deg: float = 1.0
    start_x: float = 0.0
    task: str = "pose"
    control: ControlConfig = field(default_factory=lambda: ControlConfig(axis="normal", gains=(12.0,) * 6))
    servo: ServoConfig = field(default_factory=ServoConfig)
    grip: GripConfig = field(default_factory=GripConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    terrain: TerrainParams3D = field(default_factory=TerrainParams3D)

    def __post_init__(self) -> None:
        check_walk_timing(self)
        if self.trajectory.preview:
            raise ConfigError("trajectory.preview: the swing preview is for planar walks only; "
                              "a spatial walk plans its steps without it")
        rows = 6 if self.task == "pose" else 3
        if self.task not in ("pose", "position"):
            raise ConfigError(f"task: expected 'pose' or 'position', got {self.task!r}")
        if len(self.control.gains) != rows:
            raise ConfigError(f"control.gains: the {self.task} task has {rows} rows; give {rows} gains")


def load_spatial_walk_config(path: str | Path | None = None) -> SpatialWalkConfig:
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    return from_mapping(SpatialWalkConfig, data, "config" if path is None else str(path))


def _tilt(R_level: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``R_level`` (approach axis z pointing straight down) turned so that its z points along ``-normal``."""
    down = np.array([0.0, 0.0, -1.0])
    target = -np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    axis = np.cross(down, target)
    s, c = np.linalg.norm(axis), float(down @ target)
    if s < 1e-15:
        return R_level.copy()
    return pin.exp3(axis / s * math.atan2(s, c)) @ R_level


def _level(R: np.ndarray) -> np.ndarray:
    """The frame with the same heading as ``R`` (its x projected on the ground) and z pointing down."""
    x = np.array([R[0, 0], R[1, 0], 0.0])
    if np.linalg.norm(x) < 1e-9:  # x vertical: take y's heading
        x = np.cross(np.array([R[0, 1], R[1, 1], 0.0]), [0.0, 0.0, -1.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([x, np.cross(z, x), z])


@dataclass
class SpatialWalkResult:
    config: SpatialWalkConfig
    tree: RobotTree
    seed: int
    terrain: FacetTerrain
    steps: list[dict]
    phases: list[SpatialResult]
    outcome: Outcome
    reason: str
    engine: str
    run: int | None = None
    models: list[R.RootedModel] = field(default_factory=list)  # phase k's model, rooted where its support holds

    def record(self) -> dict[str, Any]:
        """The walk's one-row summary (the Monte Carlo table's row)."""
        w = [float(np.min(p.series.w)) for p in self.phases if len(p.series)]
        axis = [float(np.max(p.series.reaction_axis)) for p in self.phases if len(p.series)]
        return {
            "robot": self.tree.name, "seed": self.seed, "axis": self.config.control.axis,
            "controller": self.config.control.controller, "engine": self.engine,
            "outcome": self.outcome.value, "reason": self.reason,
            "steps_completed": sum(1 for s in self.steps if s["outcome"] == "completed"),
            "steps_planned": 2 * self.config.cycles,
            "run": self.run, "peak_reaction_axis": max(axis) if axis else 0.0,
            "min_w": min(w) if w else float("nan"),
            "max_final_tip_error_m": max((st.get("final_tip_error_m", 0.0) for st in self.steps
                                          if st["outcome"] == "completed"), default=0.0),
        } | self._peaks()

    def _peaks(self) -> dict[str, Any]:
        """The grip's peak forces over the walk (surface frame at each step's grip; in newtons): tangential
        ``|(F_t1, F_t2)|``, normal ``|F_n|``, moment ``|M|``, of the rigid-grip reaction and of the spring's
        force (0 with the rigid grip), as the planar walk's record gives them; the smallest grip margin (None
        without grip limits)."""
        out: dict[str, Any] = {}
        for kind, attr in (("spring", "reaction_spring"), ("rigid", "reaction")):
            F = [getattr(p.series, attr) for p in self.phases if len(p.series)]
            ft, fn, mm = wrench_parts(np.concatenate(F) if F else np.zeros((0, 6)))
            out[f"peak_{kind}_tangential"] = float(np.max(ft, initial=0.0))
            out[f"peak_{kind}_normal"] = float(np.max(np.abs(fn), initial=0.0))
            out[f"peak_{kind}_moment"] = float(np.max(mm, initial=0.0))
        margins = [p.info.get("min_grip_margin") for p in self.phases]
        margins = [m for m in margins if m is not None]
        out["min_grip_margin"] = min(margins) if margins else None
        return out

    def gripper_peaks(self) -> dict[str, dict[str, float]]:
        """Every gripper's peak force while it held (the force it transmits: the spring's with the spring grip,
        else the rigid-grip reaction; surface frame, newtons): tangential, normal, pull-out ``max(0, -F_n)``,
        moment; a gripper that never held has zeros."""
        spring = self.config.grip.model == "spring"
        held = {g: [np.zeros((0, 6))] for g in self.tree.gripper_names}
        for step, p in zip(self.steps, self.phases):
            held[step["support"]].append(p.series.reaction_spring if spring else p.series.reaction)
        return {g: grip_peaks(np.concatenate(F)) for g, F in held.items()}

    def write(self, out_dir: str | Path, *, figures: bool = True, animation: bool = True, log_every: int = 1) -> Path:
        """``summary.json`` and ``timeseries.parquet`` (every step, with its index and supporting gripper; every
        ``log_every``-th sample of the whole walk, the first always); the figures
        (:func:`reactionless.plotting.spatial_walk_figures`, from every sample) and ``walk.gif``."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        log_every = check_whole(log_every, "log_every", minimum=1)
        out = write_summary(out_dir, self.record() | {"grippers": self.gripper_peaks(), "steps": self.steps,
                                                      "config": to_dict(self.config)})
        cols: dict[str, list] = {}
        names = self.tree.joint_names
        for i, (step, phase) in enumerate(zip(self.steps, self.phases)):
            s = phase.series
            part = {"t": s.t, "step": np.full(len(s), i), "support": np.full(len(s), step["support"])}
            for j, name in enumerate(names):
                part[f"phi_{name}"], part[f"phid_{name}"], part[f"tau_{name}"] = s.phi[:, j], s.phid[:, j], s.tau[:, j]
            for k, name in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
                part[f"reaction_world_{name}"] = s.reaction_world[:, k]
            for k, name in enumerate(("t1", "t2", "n", "m1", "m2", "mn")):
                part[f"reaction_{name}"] = s.reaction[:, k]
                if self.config.grip.model == "spring":
                    part[f"reaction_spring_{name}"] = s.reaction_spring[:, k]
            part["reaction_axis"] = s.reaction_axis
            for k, name in enumerate("xyz"):
                part[f"tip_{name}"], part[f"desired_{name}"] = s.tip_position[:, k], s.desired_position[:, k]
            part["u"], part["v"], part["w"] = s.u, s.v_m, s.w
            for key, val in part.items():
                cols.setdefault(key, []).append(np.asarray(val))
        table = pa.table({k: np.concatenate(v)[::log_every] for k, v in cols.items()} if cols else {})
        pq.write_table(table, out / "timeseries.parquet")
        if figures or animation:
            from . import plotting

            if figures:
                plotting.spatial_walk_figures(self, out)
            if animation:
                plotting.spatial_walk_animation(self, out / "walk.gif")
        return out


def plan_step(cfg: SpatialWalkConfig, terrain: FacetTerrain, start: pin.SE3, t: float):
    """The step's swing and target, as the planar walk plans (``reactionless.gait``): the point ``stride``
    ahead; failing that, points up to ``trajectory.target_search`` before or after it (1 mm apart); then the
    same with the tangent tolerances relaxed to each of ``trajectory.relax_deg``."""
    tcfg = cfg.trajectory
    # the planner is not continuous at rounding level: plan from the start rounded to 1 nm (as the planar walk)
    p0 = np.round(start.translation, 9)
    n0 = terrain.normal(*p0[:2])
    ladder = [(tcfg.eps0_deg, tcfg.epsd_deg)] + [(max(e, tcfg.eps0_deg), max(e, tcfg.epsd_deg))
                                                   for e in tcfg.relax_deg]
    offsets = sorted(np.arange(-round(tcfg.target_search, 6), tcfg.target_search + 1e-12, 1e-3), key=abs)
    first = None
    for eps0_deg, epsd_deg in ladder:
        for off in offsets:
            xy = terrain.grip_point(*(p0[:2] + [cfg.stride + off, 0.0]))
            p1, n1 = terrain.point(*xy), terrain.normal(*xy)
            R1 = _tilt(_level(start.rotation), n1)
            try:
                swing = plan_spatial_swing(start=(p0, start.rotation), target=(p1, R1), start_normal=n0,
                                           target_normal=n1, duration=cfg.step_time, t0=t, terrain=terrain,
                                           eps0=math.radians(eps0_deg), epsd=math.radians(epsd_deg),
                                           clearance=tcfg.clearance, profile=tcfg.profile)
                return swing, p1, R1
            except TrajectoryError as exc:
                first = first or exc
    raise TrajectoryError(f"{first} (also at every target within {1000 * tcfg.target_search:g} mm, with tolerances "
                          f"up to {max([tcfg.eps0_deg, *tcfg.relax_deg]):g} deg)")


#: How far inside its limits [deg] the walk's first posture keeps each joint where it can (inferred).
PLACE_CLEARANCE_DEG = 2.0


def place_second_gripper(tree: RobotTree, support: str, tip: str, origin: pin.SE3, terrain: FacetTerrain) -> np.ndarray:
    """Joint angles near the sidecar posture that put ``tip`` on the terrain, along its inward normal.

    ``support`` holds at ``origin``. Least squares (scipy) on the tip's pose error
    at the terrain point under where the sidecar posture puts the tip, with a
    small pull (1e-3) towards the sidecar posture, within the joint limits; raises
    if the tip cannot get within 0.1 mm and 0.1 deg.

    The joints are kept ``PLACE_CLEARANCE_DEG`` inside their limits where the
    tip can reach so (**inferred**, our choice): a robot placed on a limit
    leaves it at its first motion (on `spatial-dual-arm`, seed 0, runs 3 and
    4 put the elbow at its 120 deg limit and every law without a joint-limit
    constraint ended ``diverged`` at t = 1 ms). Where it cannot, the limits
    themselves bound the placement.
    """
    from scipy.optimize import least_squares

    model = R.build_rooted(tree, support, origin=origin)
    data = model.create_data()
    phi0 = np.array(tree.initial_joints)
    start = R.frame_pose(model, data, np.concatenate([np.zeros(6), phi0]), tip)
    xy = terrain.grip_point(*start.translation[:2])
    target = pin.SE3(_tilt(_level(start.rotation), terrain.normal(*xy)), terrain.point(*xy))

    def residual(phi):
        pose = R.frame_pose(model, data, np.concatenate([np.zeros(6), phi]), tip)
        err = pin.log6(target.actInv(pose)).vector
        return np.concatenate([err, 1e-3 * (phi - phi0)])

    def place(bounds):
        start = np.clip(phi0, *bounds) if lim is not None else phi0
        sol = least_squares(residual, start, bounds=bounds, xtol=1e-15, ftol=1e-15, gtol=1e-15)
        pose = R.frame_pose(model, data, np.concatenate([np.zeros(6), sol.x]), tip)
        e = pin.log6(target.actInv(pose)).vector
        return sol.x, bool(np.linalg.norm(e[:3]) <= 1e-4 and math.degrees(np.linalg.norm(e[3:])) <= 0.1)

    lim = tree.joint_limits()
    if lim is None:
        phi, ok = place((-np.inf, np.inf))
    else:
        inner = limits_inside(lim, math.radians(PLACE_CLEARANCE_DEG))
        ok = False
        if np.all(inner[:, 0] < inner[:, 1]):  # least squares needs open ranges: a joint narrower than 2
            phi, ok = place((inner[:, 0], inner[:, 1]))  # clearances (or fixed) skips to the limits themselves
        if not ok:
            phi, ok = place((lim[:, 0], lim[:, 1]))
    if not ok:
        raise ConfigError(f"walk: gripper {tip!r} cannot reach the terrain at ({xy[0]:.3f}, {xy[1]:.3f}) m from the "
                          "starting posture")
    return phi


def walk_robot(cfg: SpatialWalkConfig) -> RobotTree:
    """The robot of ``cfg``, checked to be one the spatial walk steps: spatial, two grippers, an initial posture
    (a study checks it before it starts, so that a robot it cannot walk leaves nothing behind)."""
    tree = load_tree(cfg.robot)
    if tree.planar:
        raise ConfigError(f"robot {tree.name!r} is planar: `reactionless walk` walks the planar robots")
    if len(tree.grippers) != 2:
        raise ConfigError(f"robot {tree.name!r} has {len(tree.grippers)} grippers; the spatial walk steps with "
                          "two; `reactionless walk` crawls a robot with more (reactionless.crawl), studies of crawls are not built")
    if tree.initial_joints is None:
        raise ConfigError(f"robot {tree.name!r} has no initial posture")
    return tree


def walk_start(cfg: SpatialWalkConfig, seed: int = 0, run: int | None = None) -> tuple[RobotTree, FacetTerrain, pin.SE3,
                                                                                      np.ndarray]:
    """``(tree, terrain, origin, phi)``: where a walk starts (module docstring), checked; ``origin`` is the
    first supporting gripper's grip pose, ``phi`` the joint angles that put the other on the terrain."""
    from .gait import terrain_rng
    from .model.terrain import generate_terrain_3d

    tree = walk_robot(cfg)
    terrain = generate_terrain_3d(cfg.terrain, terrain_rng(seed, run))
    support, tip = tree.gripper_names
    xy0 = terrain.grip_point(cfg.start_x, 0.0)
    p0 = terrain.point(*xy0)
    n0 = terrain.normal(*xy0)
    level = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # heading +x, z down
    origin = pin.SE3(_tilt(level, n0), p0)
    return tree, terrain, origin, place_second_gripper(tree, support, tip, origin, terrain)


def step_phase(cfg: SpatialWalkConfig, rt, tree: RobotTree, terrain: FacetTerrain, support: str, tip: str,
               origin: pin.SE3, phi: np.ndarray, phid: np.ndarray, t: float):
    """``(phase, p1, R1, model)``: one step's swing, ``support`` holding at ``origin``, from joint state
    ``(phi, phid)`` at time ``t`` (``rt``: :func:`reactionless.config.build_runtime` of ``cfg``); ``p1``,
    ``R1`` are its target. Raises :class:`~reactionless.errors.TrajectoryError` if no swing is found."""
    model = R.build_rooted(tree, support, origin=origin)
    start = R.frame_pose(model, model.create_data(), np.concatenate([np.zeros(6), phi]), tip)
    swing, p1, R1 = plan_step(cfg, terrain, start, t)
    surface = surface_frame(terrain.normal(*origin.translation[:2]))
    phase = SpatialPhase(model=model, tip=tip, trajectory=swing, controller=rt.controller, servo=rt.servo,
                         axis=cfg.control.axis, surface=surface, x_s=np.zeros(6), phi0=phi, phid0=phid,
                         task=cfg.task, duration=cfg.step_time + cfg.settle_time, t0=t, settings=rt.settings,
                         grip=rt.grip)
    return phase, p1, R1, model


def spatial_walk(config: SpatialWalkConfig | None = None, *, seed: int = 0, run: int | None = None) -> SpatialWalkResult:
    """Walk ``config.cycles`` cycles over terrain ``run`` of ``seed`` (see the module's docstring).

    The terrain's generator is :func:`reactionless.gait.terrain_rng` ``(seed, run)``,
    as for the planar walk: ``run=None`` is run 0 of the study with ``seed``.
    """
    with single_threaded():
        cfg = config or SpatialWalkConfig()
        tree, terrain, origin, phi = walk_start(cfg, seed, run)
        rt = build_runtime(cfg)
        support, tip = tree.gripper_names
        phid = np.zeros(tree.n_joints)
        steps, phases, models = [], [], []
        outcome, reason = Outcome.COMPLETED, ""
        engine = "reference"
        t = 0.0
        for i in range(2 * cfg.cycles):
            try:
                phase, p1, R1, model = step_phase(cfg, rt, tree, terrain, support, tip, origin, phi, phid, t)
            except TrajectoryError as exc:
                reason = f"step {i + 1}: no swing trajectory: {exc}"
                outcome = Outcome.TARGET_NOT_REACHED
                steps.append({"index": i, "support": support, "tip": tip, "outcome": outcome.value, "reason": reason,
                              "t_end": t})
                break
            res, engine = simulate(phase, cfg.simulation.engine)
            phases.append(res)
            models.append(model)
            s = res.series
            err = float(np.linalg.norm(s.tip_position[-1] - p1)) if len(s) else math.inf
            ang = float(np.linalg.norm(pin.log3(R1 @ s.tip_rotation[-1].T))) if len(s) else math.inf
            step_outcome, step_reason = res.outcome, res.reason
            if step_outcome == Outcome.COMPLETED and (err > cfg.pos_tol or math.degrees(ang) > cfg.ang_tol_deg):
                step_outcome = Outcome.TARGET_NOT_REACHED
                step_reason = (f"step {i + 1}: the tip ended {1000 * err:.2f} mm and {math.degrees(ang):.2f} deg from "
                               f"its target (tolerance {1000 * cfg.pos_tol:g} mm, {cfg.ang_tol_deg:g} deg)")
            steps.append({"index": i, "support": support, "tip": tip, "outcome": step_outcome.value,
                          "reason": step_reason, "t_end": res.t_end, "final_tip_error_m": err,
                          "final_rotation_error_deg": math.degrees(ang),
                          "peak_reaction_axis": float(np.max(s.reaction_axis)) if len(s) else 0.0,
                          "min_w": float(np.min(s.w)) if len(s) else None, "target": p1.tolist()})
            if step_outcome != Outcome.COMPLETED:
                outcome, reason = step_outcome, step_reason
                break
            # swap: the tip grips where it arrived (on the spring, with the support's deflection x_s), the support
            # lets go; joint rates carry over
            phi, phid = s.phi[-1].copy(), s.phid[-1].copy()
            origin = R.frame_pose(model, model.create_data(), np.concatenate([s.x_s[-1], phi]), tip)
            support, tip = tip, support
            t = res.t_end + rt.settings.dt
        return SpatialWalkResult(config=cfg, tree=tree, seed=seed, terrain=terrain, steps=steps, phases=phases,
                                 outcome=outcome, reason=reason, engine=engine, run=run,
                                 models=models)
