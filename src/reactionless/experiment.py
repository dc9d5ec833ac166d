"""The paper's air-floating experiment (section 4): one swing of the 4-DOF robot.

:func:`run_experiment` builds the robot, places it, plans the swing ellipse,
simulates it and returns an :class:`ExperimentResult`, which writes
``summary.json``, ``timeseries.csv`` and the figures.

Defaults are the paper's (SPEC section 6): initial joints [35, -35, -35, 35]
deg; target +0.08 m along I_x and +0.04 m along I_y from the start, posture
-60 deg; 16 s of control, 18 s measured; K = diag(2, 2, 2); reactionless
axis parallel to the gripped surface.

Inferred (the paper does not say; see ``docs/inferences.md``):

* the supporting gripper's axis points along -I_y (SPEC section 7);
* the gripped plate runs along I_y, so that the reactionless axis parallel to
  it is I_y, the paper's "F_y". SPEC section 7 reads "F_y" as the direction
  across the gripper axis instead; with the paper's initial posture that
  direction is an exact algorithmic singularity (w = 0 at t = 0, by the
  posture's symmetry), and eq. 13 cannot leave it. ``support_tangent_deg``
  sets this; 0 gives SPEC's reading.
* the tip leaves and arrives along its own gripper axis (tangent tolerance
  2 deg), over a surface made of the two planes through the start and the
  target; 2 mm of clearance at mid-arc.
"""

from __future__ import annotations

import dataclasses

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import dynamics as dyn
from ._threads import single_threaded
from .checks import check_whole
from .config import (
    ControlConfig,
    FlexibleConfig,
    Scenario,
    build_runtime,
    initial_joints,
    GripConfig,
    ServoConfig,
    SimulationConfig,
    TrajectoryConfig,
    from_mapping,
    read_toml,
    to_dict,
)
from .control import tip_error
from .errors import ConfigError, SimulationError
from .robot import Robot, resolve_robot, robot_to_dict
from .records import Outcome, PhaseResult, TimeSeries
from .sim import simulate
from .sim.phase import SpatialPhase
from .sim.planar import PlanarModels, planar_phase, planar_result
from .surface import PolylineSurface
from .trajectory import SwingTrajectory, plan_swing

__all__ = ["ExperimentConfig", "ExperimentResult", "run_experiment", "plan_experiment", "load_experiment_config"]


@dataclass(frozen=True)
class ExperimentConfig(Scenario):
    """Settings of the single-step experiment (TOML sections in brackets).

    Parameters
    ----------
    robot : str
        Preset name or path of a robot TOML file.
    joints_deg : tuple or None
        Initial joint angles [deg] in chain order; None: the robot's own.
    support_pose : (x, y, theta_deg)
        Grip point and axis angle of the supporting gripper (arm a).
    support_tangent_deg : float
        Direction of the gripped surface's tangent [deg] (INFERRED: 90).
    target_offset : (dx, dy)
        Target tip position relative to the start [m].
    target_posture_deg : float
        Target tip posture [deg].
    control_time, measure_time : float
        Swing duration and total simulated time [s].
    control, servo, grip, simulation, trajectory, flexible
        The sections ``[control]``, ``[servo]``, ``[grip]``,
        ``[simulation]``, ``[trajectory]``, ``[flexible]`` (elastic joints, off by default:
        :class:`reactionless.config.FlexibleConfig`).
    """

    robot: str = "air-floating"
    joints_deg: tuple[float, ...] | None = None
    support_pose: tuple[float, float, float] = (0.0, 0.0, -90.0)
    support_tangent_deg: float = 90.0
    target_offset: tuple[float, float] = (0.08, 0.04)
    target_posture_deg: float = -60.0
    control_time: float = 16.0
    measure_time: float = 18.0
    control: ControlConfig = field(default_factory=lambda: ControlConfig(gains=(2.0, 2.0, 2.0)))
    servo: ServoConfig = field(default_factory=ServoConfig)
    grip: GripConfig = field(default_factory=GripConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    flexible: FlexibleConfig = field(default_factory=FlexibleConfig)

    def __post_init__(self) -> None:
        if not self.control_time > 0:
            raise ConfigError(f"control_time: must be > 0, got {self.control_time}")
        if not self.measure_time >= self.control_time:
            raise ConfigError(
                f"measure_time: must be >= control_time ({self.control_time}), got {self.measure_time}")



def load_experiment_config(path: str | Path | None = None, **overrides) -> ExperimentConfig:
    """The default configuration, updated from a TOML file and keyword overrides."""
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    cfg = from_mapping(ExperimentConfig, data, "config" if path is None else str(path))
    return cfg.replace(**overrides) if overrides else cfg


@dataclass
class ExperimentResult:
    """The experiment's outcome, log and plan. ``summary()`` gives ``summary.json``."""

    config: ExperimentConfig
    robot: Robot
    phase: PhaseResult
    trajectory: SwingTrajectory
    surface: PolylineSurface
    start_pose: np.ndarray
    target_pose: np.ndarray
    reactionless: bool
    chain: dyn.ChainModel = field(repr=False)

    @property
    def series(self) -> TimeSeries:
        return self.phase.series

    @property
    def outcome(self) -> Outcome:
        return self.phase.outcome

    def final_errors(self) -> tuple[float, float]:
        """Final tip position error [m] and posture error [rad] against the target."""
        e = tip_error(self.target_pose, self.series.x_h[-1])
        return float(np.hypot(e[0], e[1])), float(abs(e[2]))

    def peak_reaction(self, *, spring: bool = False) -> dict[str, float]:
        arr = self.series.reaction_spring if spring else self.series.reaction_rigid
        peak = np.max(np.abs(arr), axis=0) if len(arr) else np.zeros(3)
        return {"tangential": float(peak[0]), "normal": float(peak[1]), "moment": float(peak[2])}

    def summary(self) -> dict[str, Any]:
        pos_err, ang_err = self.final_errors()
        s = self.series
        e = self.trajectory.ellipse
        out = {
            "scenario": "air-floating experiment (paper section 4)",
            "reactionless": self.reactionless,
            "controller": self.config.control.controller,
            "outcome": self.phase.outcome.value,
            "reason": self.phase.reason,
            "t_end_s": self.phase.t_end,
            "peak_reaction": self.peak_reaction(),
            "peak_reaction_note": "rigid-grip reaction (force holding the supporting gripper still), surface frame, N and N m",
            "peak_reaction_axis": float(np.max(s.reaction_axis)) if len(s) else 0.0,
            "final_tip_error_m": pos_err,
            "final_posture_error_rad": ang_err,
            "final_posture_error_deg": math.degrees(ang_err),
            "min_u": float(np.min(s.u)), "min_v": float(np.min(s.v_m)), "min_w": float(np.min(s.w)),
            "start_pose": self.start_pose.tolist(),
            "target_pose": self.target_pose.tolist(),
            "trajectory": {
                "objective": "shortest arc length",
                "a": e.a, "b": e.b, "psi": e.psi, "rx": e.rx, "ry": e.ry, "theta1": e.theta1, "theta2": e.theta2,
                "arc_length_m": e.arc_length(),
                "gamma0": self.trajectory.gamma0, "gamma_f": self.trajectory.gamma_f,
                "duration_s": self.trajectory.duration,
            },
            "config": to_dict(self.config),
            "robot": robot_to_dict(self.robot),
            "samples": len(s),
        }
        if self.config.grip.model == "spring":
            out["peak_spring_reaction"] = self.peak_reaction(spring=True)
        return out

    def write(self, out_dir: str | Path, *, figures: bool = True, log_every: int = 1) -> Path:
        """Write ``summary.json``, ``timeseries.csv`` (every ``log_every``-th sample; the summary and the
        figures use every sample) and (optionally) the figures."""
        log_every = check_whole(log_every, "log_every", minimum=1)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.series.write_csv(out / "timeseries.csv", every=log_every)
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        if figures:
            from . import plotting

            plotting.experiment_figures(self, out)
        return out


def plan_experiment(cfg: ExperimentConfig):
    """The experiment before it runs: ``(robot, chain, q0, start, target, surface, trajectory)``.

    Places the robot, checks that the target is in reach, and plans the swing.
    """
    with single_threaded():
        robot = resolve_robot(cfg.robot)
        chain = dyn.build_chain(robot, root="a", gripping=True)
        data = chain.create_data()
        phi0 = initial_joints(robot, cfg.joints_deg)
        x, y, th = cfg.support_pose
        q0 = np.concatenate([[x, y, math.radians(th)], phi0])
        start = dyn.tip_pose(chain, data, q0)
        target = np.array([start[0] + cfg.target_offset[0], start[1] + cfg.target_offset[1],
                           math.radians(cfg.target_posture_deg)])
        # The tip can be at most the chain's length, less the idling gripper's, from
        # the grip point to the target's wrist (the gripper's own joint).
        bodies = chain.bodies
        wrist = target[:2] - bodies[-1].length * np.array([math.cos(target[2]), math.sin(target[2])])
        reach = sum(b.length for b in bodies[:-1])
        dist = float(np.hypot(*(wrist - q0[:2])))
        if dist > reach:
            raise SimulationError(
                f"target ({target[0]:.3f}, {target[1]:.3f}) m at {cfg.target_posture_deg:g} deg is out of reach: "
                f"its wrist is {dist:.3f} m from the grip point, the arm reaches {reach:.3f} m")
        # Unwrap the target posture to the turn nearest the start posture.
        target[2] = start[2] + tip_error(target, start)[2]
        # The tip leaves backwards along its gripper axis (away from the surface it
        # touches) and arrives forwards along it (into the target surface).
        depart = start[2] + math.pi
        arrive = target[2]
        surface = PolylineSurface.from_tip_poses(start[:2], depart, target[:2], arrive + math.pi)
        tcfg = cfg.trajectory
        trajectory = plan_swing(
            start_pose=start, target_pose=target, depart_angle=depart, arrive_angle=arrive,
            duration=cfg.control_time, surface=surface, eps0=math.radians(tcfg.eps0_deg),
            epsd=math.radians(tcfg.epsd_deg), clearance=tcfg.clearance, profile=tcfg.profile,
        )
        return robot, chain, q0, start, target, surface, trajectory


def experiment_phase(cfg: ExperimentConfig, robot: Robot, q0: np.ndarray, trajectory: SwingTrajectory, rt,
                     chain: dyn.ChainModel | None = None) -> SpatialPhase:
    """The experiment's swing on the general core: the robot's tree rooted at gripper ``a`` (:mod:`reactionless.sim.planar`)."""
    chain = chain or dyn.build_chain(robot, root="a", gripping=True)
    phase = planar_phase(PlanarModels(robot), chain, q0=q0, v0=np.zeros(chain.nv), trajectory=trajectory,
                         controller=rt.controller, servo=rt.servo, grip=rt.grip, axis=cfg.control.axis,
                         tangent_angle=math.radians(cfg.support_tangent_deg), duration=cfg.measure_time,
                         settings=rt.settings)
    return dataclasses.replace(phase, flexible=cfg.flexible.joints())


def run_experiment(config: ExperimentConfig | None = None, **overrides) -> ExperimentResult:
    """Run the air-floating experiment.

    Parameters
    ----------
    config : ExperimentConfig, optional
        Defaults to the paper's settings.
    **overrides
        Fields of :class:`ExperimentConfig` to replace.

    Returns
    -------
    ExperimentResult
    """
    with single_threaded():
        cfg = config or ExperimentConfig()
        if overrides:
            cfg = cfg.replace(**overrides)
        robot, chain, q0, start, target, surface, trajectory = plan_experiment(cfg)
        rt = build_runtime(cfg)
        general, _ = simulate(experiment_phase(cfg, robot, q0, trajectory, rt, chain), cfg.simulation.engine)
        phase = planar_result(general, chain, trajectory)
        return ExperimentResult(config=cfg, robot=robot, phase=phase, trajectory=trajectory, surface=surface,
                                start_pose=start, target_pose=target, reactionless=rt.controller.reactionless,
                                chain=chain)
