"""The single-swing experiment for a spatial robot (paper section 4, in space; SPEC section 9).

One gripper holds the ground, the other swings to a target on the same ground
along the paper's ellipse, with reactionless control over the chosen reaction
components. It is the air-floating experiment's protocol on any robot tree:

* the supporting gripper holds the plane ``z = 0`` at the world origin, its
  grip frame's approach axis (z, out of the gripper) pointing down;
* the robot starts in its sidecar's initial posture, at rest;
* the target is the start tip position plus ``target_offset`` (world, on the
  ground), the tip turned by ``target_turn_deg`` about the ground's normal;
* the tip leaves along the normal and arrives along it (2 deg), on the
  shortest ellipse with 2 mm of clearance, turning at a constant rate (SLERP);
* K = 2 1/s on every row of the tip task (the paper's K = diag(2, 2, 2) of the
  air-floating experiment); 16 s of control, 18 s measured.

**Inferred** (the paper's experiment is planar): the placement, the target
(4 cm forward, 2 cm sideways, turned 20 deg: a short step on the ground), the
axis ``force`` (the three force components; ``--axis`` changes it) and K on
the rotation rows. ``simulation.engine = "fast"`` (the default) runs the
compiled loop (:mod:`reactionless.sim.compiled`) for every built-in law, and
the Python loop (:mod:`reactionless.sim.phase`) for a user's own; the summary
says which.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ._threads import single_threaded
from .checks import check_whole
from .config import (ControlConfig, FlexibleConfig, GripConfig, Scenario, ServoConfig, SimulationConfig,
                     TrajectoryConfig, build_runtime, from_mapping, read_toml, to_dict)
from .errors import ConfigError, SimulationError
from .model import describe_tree, load_tree
from .model import rooted as R
from .model.tree import RobotTree
from .plan.swing import SpatialSwing, plan_spatial_swing
from .records import SpatialResult
from .sim import simulate
from .sim.phase import SpatialPhase

__all__ = ["SpatialExperimentConfig", "SpatialExperimentResult", "run_spatial_experiment", "spatial_experiment_phase",
           "load_spatial_experiment_config", "COMPONENTS"]

COMPONENTS = ("t1", "t2", "n", "m1", "m2", "mn")
_DOWN = pin.SE3(pin.utils.rotate("x", math.pi), np.zeros(3))  # grip frame z pointing into the ground


@dataclass(frozen=True)
class SpatialExperimentConfig(Scenario):
    """Settings of the spatial single-swing experiment (TOML sections in brackets).

    Parameters
    ----------
    robot : str
        Preset name or sidecar TOML of a spatial robot.
    support, tip : str
        The supporting and the swinging gripper (tip default: the first other one).
    joints_deg : tuple or None
        Initial joint angles [deg], the tree's joint order; None: the robot's own.
    target_offset : (dx, dy, dz)
        Target tip position relative to the start, world axes [m] (INFERRED).
    target_turn_deg : float
        Turn of the tip about the ground's normal [deg] (INFERRED).
    task : {"pose", "position"}
        The tip task: full pose (6 rows) or position only (3).
    control_time, measure_time : float
        Swing duration and total simulated time [s].
    """

    robot: str = "spatial-dual-arm"
    support: str = "a"
    tip: str | None = None
    joints_deg: tuple[float, ...] | None = None
    target_offset: tuple[float, float, float] = (0.04, 0.02, 0.0)
    target_turn_deg: float = 20.0
    task: str = "pose"
    control_time: float = 16.0
    measure_time: float = 18.0
    control: ControlConfig = field(default_factory=lambda: ControlConfig(axis="force", gains=(2.0,) * 6))
    servo: ServoConfig = field(default_factory=ServoConfig)
    grip: GripConfig = field(default_factory=GripConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    flexible: FlexibleConfig = field(default_factory=FlexibleConfig)

    def __post_init__(self) -> None:
        if self.grip.model != "rigid":
            raise ConfigError(f"grip.model: a spatial robot's gripper is held rigidly so far, got {self.grip.model!r}")
        if self.task not in ("pose", "position"):
            raise ConfigError(f"task: expected 'pose' or 'position', got {self.task!r}")
        if not self.control_time > 0:
            raise ConfigError(f"control_time: must be > 0, got {self.control_time}")
        if not self.measure_time >= self.control_time:
            raise ConfigError(f"measure_time: must be >= control_time ({self.control_time}), got {self.measure_time}")
        rows = 6 if self.task == "pose" else 3
        if len(self.control.gains) != rows:
            raise ConfigError(f"control.gains: the {self.task} task has {rows} rows; give {rows} gains, "
                              f"got {len(self.control.gains)}")


def load_spatial_experiment_config(path: str | Path | None = None, **overrides) -> SpatialExperimentConfig:
    """The default configuration, updated from a TOML file and keyword overrides."""
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    cfg = from_mapping(SpatialExperimentConfig, data, "config" if path is None else str(path))
    return cfg.replace(**overrides) if overrides else cfg


@dataclass
class SpatialExperimentResult:
    """The run, its plan and what ``summary.json`` and ``timeseries.parquet`` hold."""

    config: SpatialExperimentConfig
    tree: RobotTree
    model: R.RootedModel
    phase: SpatialResult
    swing: SpatialSwing
    target: tuple[np.ndarray, np.ndarray]
    reactionless: bool
    engine: str = "reference"

    @property
    def series(self):
        return self.phase.series

    def final_errors(self) -> tuple[float, float]:
        """Final tip position error [m] and rotation error [rad] against the target."""
        s = self.series
        p1, R1 = self.target
        return (float(np.linalg.norm(s.tip_position[-1] - p1)),
                float(np.linalg.norm(pin.log3(R1 @ s.tip_rotation[-1].T))))

    def summary(self) -> dict[str, Any]:
        s = self.series
        pos, ang = self.final_errors()
        peak = np.max(np.abs(s.reaction), axis=0)
        peak_world = np.max(np.abs(s.reaction_world), axis=0)
        e = self.swing.planar.ellipse
        return {
            "scenario": "single swing of a spatial robot (paper section 4 in space)",
            "robot": self.tree.name,
            "reactionless": self.reactionless,
            "controller": self.config.control.controller,
            "axis": self.config.control.axis,
            "engine": self.engine,
            "outcome": self.phase.outcome.value,
            "reason": self.phase.reason,
            "t_end_s": self.phase.t_end,
            "peak_reaction": dict(zip(COMPONENTS, map(float, peak))),
            "peak_reaction_world": dict(zip(("fx", "fy", "fz", "mx", "my", "mz"), map(float, peak_world))),
            "peak_reaction_note": "rigid-grip reaction (the wrench holding the supporting gripper still) at the grip "
                                  "point; surface frame (t1, t2, n; moments about them), N and N m",
            "peak_reaction_axis": float(np.max(s.reaction_axis)) if len(s) else 0.0,
            "final_tip_error_m": pos,
            "final_rotation_error_rad": ang,
            "final_rotation_error_deg": math.degrees(ang),
            "min_u": float(np.min(s.u)), "min_v": float(np.min(s.v_m)), "min_w": float(np.min(s.w)),
            "start": {"position": self.swing.origin.tolist(), "rotation": self.swing.R0.tolist()},
            "target": {"position": self.target[0].tolist(), "rotation": self.target[1].tolist()},
            "trajectory": {"objective": "shortest arc length", "plane_basis": self.swing.basis.tolist(),
                           "a": e.a, "b": e.b, "psi": e.psi, "rx": e.rx, "ry": e.ry, "theta1": e.theta1,
                           "theta2": e.theta2, "arc_length_m": e.arc_length(), "duration_s": self.swing.duration},
            "config": to_dict(self.config),
            "robot_description": describe_tree(self.tree),
            "samples": len(s),
        }

    def columns(self) -> dict[str, np.ndarray]:
        """The time series as named columns (full double precision), enough to replay the run elsewhere."""
        s = self.series
        names = self.tree.joint_names
        N = len(s)
        grip = R.frame_pose(self.model, self.model.create_data(), np.concatenate([np.zeros(6), s.phi[0]]),
                            self.model.root) if N else pin.SE3.Identity()
        cols: dict[str, np.ndarray] = {"t": s.t}
        quat = pin.SE3ToXYZQUAT(grip)
        for k, name in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw")):
            cols[f"support_{name}"] = np.full(N, quat[k])  # held still: pose constant, twist zero
        for name in ("vx", "vy", "vz", "wx", "wy", "wz"):
            cols[f"support_{name}"] = np.zeros(N)
        for prefix, arr in (("phi", s.phi), ("phid", s.phid), ("tau", s.tau), ("phid_d", s.phid_d)):
            for j, name in enumerate(names):
                cols[f"{prefix}_{name}"] = arr[:, j]
        for k, name in enumerate(("fx", "fy", "fz", "mx", "my", "mz")):
            cols[f"reaction_world_{name}"] = s.reaction_world[:, k]
        for k, name in enumerate(COMPONENTS):
            cols[f"reaction_{name}"] = s.reaction[:, k]
        cols["reaction_axis"] = s.reaction_axis
        for label, pos, rot in (("tip", s.tip_position, s.tip_rotation),
                                ("desired", s.desired_position, s.desired_rotation)):
            for k, name in enumerate("xyz"):
                cols[f"{label}_{name}"] = pos[:, k]
            q = np.array([pin.Quaternion(r).coeffs() for r in rot]) if N else np.zeros((0, 4))
            for k, name in enumerate(("qx", "qy", "qz", "qw")):
                cols[f"{label}_{name}"] = q[:, k]
        cols["u"], cols["v"], cols["w"] = s.u, s.v_m, s.w
        if self.config.flexible.enabled:  # the motors' angles and rates (reactionless.flexible)
            for prefix, arr in (("theta", s.theta), ("thetad", s.thetad)):
                for j, name in enumerate(names):
                    cols[f"{prefix}_{name}"] = arr[:, j]
        return cols

    def write(self, out_dir: str | Path, *, figures: bool = True, csv: bool = False, log_every: int = 1) -> Path:
        """Write ``summary.json``, ``timeseries.parquet`` (and ``timeseries.csv`` with ``csv``), the figures.

        ``log_every``: the time series keep every ``log_every``-th sample (the first always); the summary and
        the figures use every sample.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        log_every = check_whole(log_every, "log_every", minimum=1)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        cols = {k: v[::log_every] for k, v in self.columns().items()}
        table = pa.table(cols)
        table = table.replace_schema_metadata({"robot": self.tree.name, "units": "SI (m, rad, s, N, N m)",
                                               "frames": "world; reaction_t1..mn in the surface frame at the grip"})
        pq.write_table(table, out / "timeseries.parquet")
        if csv:
            with open(out / "timeseries.csv", "w", encoding="utf-8") as f:
                f.write(",".join(cols) + "\n")
                for row in zip(*cols.values()):
                    f.write(",".join(repr(float(x)) for x in row) + "\n")
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        if figures:
            from . import plotting

            plotting.spatial_experiment_figures(self, out)
        return out


def _reach(tree: RobotTree, support: str, tip: str) -> float:
    """An upper bound of the distance between two grip points: the sum of the link offsets between them."""
    a, b = tree.limb_joints(support), tree.limb_joints(tip)
    path = set(a) ^ set(b)
    return float(sum(np.linalg.norm(tree.joints[k].translation) for k in path)
                 + np.linalg.norm(tree.gripper(support).translation) + np.linalg.norm(tree.gripper(tip).translation))


def run_spatial_experiment(config: SpatialExperimentConfig | None = None, **overrides) -> SpatialExperimentResult:
    """Run the spatial experiment (see the module's docstring)."""
    with single_threaded():
        cfg = config or SpatialExperimentConfig()
        if overrides:
            cfg = cfg.replace(**overrides)
        phase, tree, model, swing, target, rt = spatial_experiment_phase(cfg)
        result, engine = simulate(phase, cfg.simulation.engine)
        return SpatialExperimentResult(config=cfg, tree=tree, model=model, phase=result, swing=swing, target=target,
                                       reactionless=rt.controller.reactionless, engine=engine)


def spatial_experiment_phase(cfg: SpatialExperimentConfig):
    """The experiment's swing, planned and ready to simulate: ``(phase, tree, model, swing, target, runtime)``."""
    with single_threaded():
        tree = load_tree(cfg.robot)
        if tree.planar:
            raise ConfigError(f"robot {tree.name!r} is planar: `reactionless experiment` runs the planar experiment")
        tree.gripper(cfg.support)
        tip = cfg.tip or next(g for g in tree.gripper_names if g != cfg.support)
        if tip == cfg.support:
            raise ConfigError("tip: the swinging gripper must differ from the supporting one")
        tree.gripper(tip)
        if cfg.joints_deg is not None:
            if len(cfg.joints_deg) != tree.n_joints:
                raise ConfigError(f"joints_deg: expected {tree.n_joints} angles for {tree.name!r}, got {len(cfg.joints_deg)}")
            phi0 = np.radians(cfg.joints_deg)
        elif tree.initial_joints is not None:
            phi0 = np.array(tree.initial_joints)
        else:
            raise ConfigError(f"joints_deg: robot {tree.name!r} has no initial posture; give joints_deg")
        model = R.build_rooted(tree, cfg.support, origin=_DOWN)
        data = model.create_data()
        q0 = np.concatenate([np.zeros(6), phi0])
        start = R.frame_pose(model, data, q0, tip)
        p1 = start.translation + np.asarray(cfg.target_offset, dtype=float)
        R1 = pin.utils.rotate("z", math.radians(cfg.target_turn_deg)) @ start.rotation
        if math.hypot(*p1) > _reach(tree, cfg.support, tip):  # hypot: no overflow for a target 1e300 m away
            raise SimulationError(f"target ({p1[0]:.3f}, {p1[1]:.3f}, {p1[2]:.3f}) m is out of reach: "
                                  f"{math.hypot(*p1):.3f} m from the grip point, the limbs reach "
                                  f"{_reach(tree, cfg.support, tip):.3f} m at most")
        tcfg = cfg.trajectory
        normal = np.array([0.0, 0.0, 1.0])
        swing = plan_spatial_swing(start=(start.translation, start.rotation), target=(p1, R1), start_normal=normal,
                                   target_normal=normal, duration=cfg.control_time, eps0=math.radians(tcfg.eps0_deg),
                                   epsd=math.radians(tcfg.epsd_deg), clearance=tcfg.clearance,
                                   profile=tcfg.profile)
        rt = build_runtime(cfg)
        phase = SpatialPhase(model=model, tip=tip, trajectory=swing, controller=rt.controller, servo=rt.servo,
                             axis=cfg.control.axis, surface=np.eye(3), x_s=np.zeros(6), phi0=phi0,
                             phid0=np.zeros(tree.n_joints), task=cfg.task, duration=cfg.measure_time,
                             settings=rt.settings, flexible=cfg.flexible.joints())
        return phase, tree, model, swing, (p1, R1), rt
