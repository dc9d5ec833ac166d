"""Continuous locomotion over rough terrain (paper section 5): the gait.

A walk alternates the arms. Each step:

1. **Plan the target.** The idling tip's target is the terrain point a
   stride further along +X from where the tip grips now,
   ``x_target = x_tip + stride``, ``y_target = h(x_target)``, moved off
   the terrain's steep 1 mm connecting segments onto the nearest line
   (:func:`grip_x`); the gripper arrives along the inward surface normal
   there (posture = inward normal's angle).
2. **Plan the swing.** The ellipse of eqs. 18-23 from the tip's grip point
   (leaving along the outward normal) to the target (arriving along the
   inward normal), above this terrain with the configured clearance.
3. **Swing** (phase 3) with the spring-damper gripper of eq. 24 under the
   configured controller, for the step time; the step ends when the tip is
   within ``pos_tol`` and ``ang_tol_deg`` of the target after the swing
   time, or, failing that ``settle_time`` later, as *target not reached*.
4. **Grip and release** (phases 1-2, instantaneous): the chain is re-rooted
   at the new grip, whose spring is anchored at the tip's pose at that
   moment; the released gripper takes its real inertia. Phases 1-2 take
   no time (as in the paper) and end with the robot at rest: the residual
   joint rates at the end of the swing (a fraction of a mrad/s) are zeroed,
   so every swing starts with zero momentum along the reactionless axis,
   as eq. 5 assumes.

Initial placement (our rule, the paper gives none): arm ``a``'s gripper grips
the terrain at ``start_x`` along its outward normal; the joints start at the
robot's initial posture (paper: [-15, -105, 30, 30, -105, -15] deg), adjusted
by least squares (scipy) so that arm ``b``'s gripper also grips the terrain
along its inward normal at the X where the unadjusted posture puts it on a
flat floor. Arm ``b`` swings first.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from . import dynamics as dyn
from ._threads import single_threaded
from .checks import check_seed, check_whole, wrap_angle
from .config import (
    ControlConfig,
    Scenario,
    build_runtime,
    check_walk_timing,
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
from .errors import SimulationError, TrajectoryError
from .robot import Robot, resolve_robot
from .records import Outcome, TimeSeries
from .sim.planar import PlanarModels, simulate_planar
from .simulation import Reach
from .surface import PolylineSurface, TerrainParams, generate_terrain
from .trajectory import plan_swing
from .plan.preview import preview_swing

__all__ = ["WalkConfig", "StepRecord", "WalkResult", "walk", "place_robot", "plan_step", "terrain_rng", "load_walk_config"]


@dataclass(frozen=True)
class WalkConfig(Scenario):
    """Settings of a walk over rough terrain (paper section 5; TOML sections in brackets).

    ``stride`` [m], ``step_time`` [s] (the swing duration), ``cycles``
    (one step of each arm), ``settle_time`` [s] allowed after the swing to
    reach the target within ``pos_tol`` [m] and ``ang_tol_deg``.
    ``start_x`` is where arm a grips first. ``terrain`` holds the
    generator's parameters (SPEC section 5).
    """

    robot: str = "planar-6dof"
    joints_deg: tuple[float, ...] | None = None
    stride: float = 0.04
    step_time: float = 8.0
    cycles: int = 8
    settle_time: float = 2.0
    pos_tol: float = 1e-3
    ang_tol_deg: float = 1.0
    start_x: float = 0.0
    control: ControlConfig = field(default_factory=lambda: ControlConfig(gains=(12.0, 12.0, 12.0)))
    servo: ServoConfig = field(default_factory=ServoConfig)
    grip: GripConfig = field(default_factory=lambda: GripConfig(model="spring"))
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    terrain: TerrainParams = field(default_factory=TerrainParams)

    def __post_init__(self) -> None:
        check_walk_timing(self)



def load_walk_config(path: str | Path | None = None) -> WalkConfig:
    """The default walk configuration, updated from a TOML file."""
    data: dict[str, Any] = read_toml(path) if path is not None else {}
    return from_mapping(WalkConfig, data, "config" if path is None else str(path))


def terrain_rng(seed: int, run: int | None = None) -> np.random.Generator:
    """The generator of terrain ``run`` of a study with ``seed`` (or of a single walk).

    ``numpy.random.default_rng([seed, run])``: run ``i``'s terrain depends only on
    ``(seed, i)``, not on how many runs there are or in which order they finish.
    A single walk (``run=None``) uses ``[seed]``, which numpy's ``SeedSequence``
    pads with zeros into the same key as ``[seed, 0]``: ``walk --seed S`` walks
    the terrain of run 0 of the study with seed S. A negative seed or run is a
    :class:`~reactionless.errors.ConfigError`.
    """
    seed = check_seed(int(seed), "seed")
    if run is None:
        return np.random.default_rng([seed])
    return np.random.default_rng([seed, check_seed(int(run), "run")])


@dataclass(frozen=True)
class StepRecord:
    """One step of a walk."""

    index: int
    arm: str  # the swinging arm
    outcome: str
    reason: str
    t_start: float
    t_end: float
    start: tuple[float, float, float]
    target: tuple[float, float, float]
    final_tip_error_m: float
    final_posture_error_rad: float
    base_dx: float  # base centre displacement along X over the step [m]
    base_backward_m: float  # largest backward excursion of the base centre during the step [m]


@dataclass
class WalkResult:
    """A finished walk: outcome, steps, time series, terrain."""

    config: WalkConfig
    seed: int
    run: int | None
    outcome: Outcome
    reason: str
    steps: list[StepRecord]
    series: TimeSeries
    terrain: PolylineSurface
    chains: dict = field(repr=False, default_factory=dict)

    @property
    def steps_completed(self) -> int:
        return sum(1 for s in self.steps if s.outcome == Outcome.COMPLETED.value)

    def record(self) -> dict[str, Any]:
        """The walk's one-row summary (the Monte Carlo table's row)."""
        s = self.series
        last = self.steps[-1] if self.steps else None
        peak_rigid = np.max(np.abs(s.reaction_rigid), axis=0) if len(s) else np.zeros(3)
        peak_spring = np.max(np.abs(s.reaction_spring), axis=0) if len(s) else np.zeros(3)
        back = [st.base_backward_m for st in self.steps]
        dx = [st.base_dx for st in self.steps]
        return {
            "run": self.run, "seed": self.seed, "axis": _axis_name(self.config.control.axis),
            "controller": self.config.control.controller,
            "outcome": self.outcome.value, "reason": self.reason,
            "steps_completed": self.steps_completed, "steps_planned": 2 * self.config.cycles,
            "end_step": last.index if last else -1, "t_end_s": float(s.t[-1]) if len(s) else 0.0,
            "min_u": float(np.min(s.u)) if len(s) else float("nan"),
            "min_v": float(np.min(s.v_m)) if len(s) else float("nan"),
            "min_w": float(np.min(s.w)) if len(s) else float("nan"),
            "peak_spring_tangential": float(peak_spring[0]), "peak_spring_normal": float(peak_spring[1]),
            "peak_spring_moment": float(peak_spring[2]),
            "peak_rigid_tangential": float(peak_rigid[0]), "peak_rigid_normal": float(peak_rigid[1]),
            "peak_rigid_moment": float(peak_rigid[2]),
            "peak_axis_reaction": float(np.max(s.reaction_axis)) if len(s) else 0.0,
            "max_base_backward_m": float(max(back)) if back else 0.0,
            "mean_base_dx_m": float(np.mean(dx)) if dx else 0.0,
            "max_tracking_error_m": float(np.max(np.hypot(*(s.x_h[:, :2] - s.x_d[:, :2]).T))) if len(s) else 0.0,
            "max_final_tip_error_m": float(max((st.final_tip_error_m for st in self.steps
                                                if st.outcome == Outcome.COMPLETED.value), default=0.0)),
        }

    def gripper_peaks(self) -> dict[str, dict[str, float]]:
        """Every gripper's peak force while it held (the force it transmits: the spring's with the spring grip,
        else the rigid-grip reaction; surface frame at its grip, newtons): tangential ``|F_t|``, normal
        ``|F_n|``, pull-out ``max(0, -F_n)``, moment ``|M|``; a gripper that never held has zeros."""
        from .reaction import grip_peaks

        s = self.series
        F = s.reaction_spring if self.config.grip.model == "spring" else s.reaction_rigid
        return {name: grip_peaks(F[s.support == index]) for index, name in enumerate(("a", "b"))}

    def summary(self) -> dict[str, Any]:
        out = self.record()
        out["grippers"] = self.gripper_peaks()
        out["steps"] = [dataclasses.asdict(st) for st in self.steps]
        out["config"] = to_dict(self.config)
        return out

    def write(self, out_dir: str | Path, *, figures: bool = True, animation: bool = True, log_every: int = 1) -> Path:
        """``summary.json``, ``timeseries.csv`` (every ``log_every``-th sample; the summary and the figures
        use every sample), the figures and ``walk.gif``."""
        log_every = check_whole(log_every, "log_every", minimum=1)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.series.write_csv(out / "timeseries.csv", every=log_every)
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        if figures or animation:
            from . import plotting

            if figures:
                plotting.walk_figures(self, out)
            if animation:
                plotting.walk_animation(self, out / "walk.gif")
        return out


def _axis_name(axis) -> str:
    return axis if isinstance(axis, str) else json.dumps(axis)


def _wrap_near(angle: float, ref: float) -> float:
    """``angle`` shifted by a multiple of 2 pi to lie within pi of ``ref``."""
    return ref + wrap_angle(angle - ref)


def grip_x(terrain: PolylineSurface, x: float, *, min_length: float = 0.002, margin: float = 0.001) -> float:
    """Where a gripper aiming at ``x`` grips: on a segment at least ``min_length`` long in X.

    The terrain's 1 mm connecting segments are steps up to ~80 deg steep; a
    gripper does not grip those (our rule). ``x`` on such a segment (or
    within ``margin`` of a line's end) moves to the nearest point of a
    line at least ``margin`` from its ends.
    """
    xs = np.asarray(terrain.xs)
    lengths = np.diff(xs)
    ok = np.flatnonzero(lengths >= min_length)
    if ok.size == 0:
        return float(x)
    lo = xs[ok] + margin
    hi = xs[ok + 1] - margin
    cand = np.clip(x, lo, hi)
    return float(cand[np.argmin(np.abs(cand - x))])


def place_robot(robot: Robot, terrain: PolylineSurface, *, start_x: float, phi0: np.ndarray) -> np.ndarray:
    """Initial configuration ``q`` (chain rooted at arm a), both grippers on the terrain.

    Arm a grips at ``start_x`` along the outward normal. The joints are
    ``phi0`` corrected by least squares so that arm b's tip sits on the
    terrain, along the inward normal, at the X that ``phi0`` gives it on a
    flat floor. Both X are moved off the steep connecting segments
    (:func:`grip_x`).

    Raises
    ------
    SimulationError
        If no posture puts arm b's gripper on the terrain (residual > 0.1 mm).
    """
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    flat_tip = dyn.tip_pose(chain, data, np.concatenate([[0.0, 0.0, math.pi / 2], phi0]))
    start_x = grip_x(terrain, start_x)
    x_b = grip_x(terrain, start_x + flat_tip[0])
    y_a = float(terrain.height(start_x))
    root = np.array([start_x, y_a, float(terrain.normal_angle(start_x))])
    target = np.array([x_b, float(terrain.height(x_b)), float(terrain.normal_angle(x_b)) - math.pi])
    target[2] = _wrap_near(target[2], flat_tip[2] + root[2] - math.pi / 2)

    def residual(phi):
        x_h = dyn.tip_pose(chain, data, np.concatenate([root, phi]))
        e = tip_error(target, x_h)
        return np.concatenate([e * np.array([1.0, 1.0, 0.05]) * 1e3, 1e-3 * (phi - phi0)])

    sol = least_squares(residual, phi0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
    q = np.concatenate([root, sol.x])
    err = tip_error(target, dyn.tip_pose(chain, data, q))
    if np.hypot(err[0], err[1]) > 1e-4 or abs(err[2]) > math.radians(0.1):
        raise SimulationError(
            f"initial placement: cannot put arm b's gripper on the terrain at x = {x_b:.3f} m "
            f"(residual {1000 * np.hypot(err[0], err[1]):.2f} mm, {math.degrees(err[2]):.2f} deg)")
    # Snap the posture exactly onto the target angle: keep the least-squares joints.
    return q


def walk(config: WalkConfig | None = None, *, seed: int = 0, run: int | None = None,
         terrain: PolylineSurface | None = None) -> WalkResult:
    """Walk the robot over one random terrain.

    Parameters
    ----------
    config : WalkConfig, optional
    seed, run : int
        The terrain is ``generate_terrain(config.terrain, terrain_rng(seed, run))``.
    terrain : PolylineSurface, optional
        Use this terrain instead.

    Returns
    -------
    WalkResult
        Never raises for a run that goes wrong: a swing with no feasible
        ellipse ends the walk as ``target_not_reached`` with the reason.

    Raises
    ------
    ConfigError
        A spring grip whose modes RK4 cannot integrate at ``simulation.dt``
        (:func:`reactionless.sim.phase.check_spring_step`), at the first swing
        where they are found: a configuration to change, not an outcome.
    """
    with single_threaded():
        cfg = config or WalkConfig()
        robot = resolve_robot(cfg.robot)
        if terrain is None:
            terrain = generate_terrain(cfg.terrain, terrain_rng(seed, run))
        phi0 = initial_joints(robot, cfg.joints_deg)
        rt = build_runtime(cfg)
        settings = rt.settings
        chains = {"a": dyn.build_chain(robot, root="a"), "b": dyn.build_chain(robot, root="b")}
        models = PlanarModels(robot)
        chain = chains["a"]
        data = chain.create_data()
        q = place_robot(robot, terrain, start_x=cfg.start_x, phi0=phi0)
        v = np.zeros(chain.nv)
        t = 0.0
        steps: list[StepRecord] = []
        parts: list[TimeSeries] = []
        outcome, reason = Outcome.COMPLETED, ""
        ang_tol = math.radians(cfg.ang_tol_deg)
        # the holds steer the centre of mass back to its height at the start (trajectory.preview)
        check = None
        if cfg.trajectory.preview:
            height = com_height(chain, data, q, float(dyn.tip_pose(chain, data, q)[1]))
            check = _preview_check(cfg, rt, terrain, chains, height)
        for k in range(2 * cfg.cycles):
            # The planner (SLSQP from several starts) is not continuous at rounding
            # level: inputs that differ by 1e-15 can pick another local optimum. So
            # it plans from the tip pose rounded to 1 nm / 1 nrad, which makes the
            # plan a function of the state to far better than the tolerances, and
            # the two engines (equal to ~1e-12) plan the same swings.
            start = np.round(dyn.tip_pose(chain, data, q), 9)
            try:
                traj, target = plan_step(cfg, terrain, start, t,
                                         check=check(chain, q, k == 2 * cfg.cycles - 1) if check else None)
            except TrajectoryError as exc:
                target = np.array([start[0] + cfg.stride, float(terrain.height(start[0] + cfg.stride)), start[2]])
                outcome, reason = Outcome.TARGET_NOT_REACHED, f"step {k}: no swing trajectory: {exc}"
                steps.append(_step_record(k, chain, Outcome.TARGET_NOT_REACHED, reason, t, t, start, target, start, None))
                break
            reach = Reach(target=target, pos_tol=cfg.pos_tol, ang_tol=ang_tol, t_from=t + cfg.step_time)
            tangent = float(terrain.slope_angle(q[0]))
            phase, _ = simulate_planar(
                models, chain, q0=q, v0=v, trajectory=traj, controller=rt.controller, servo=rt.servo, grip=rt.grip,
                axis=cfg.control.axis, tangent_angle=tangent, duration=cfg.step_time + cfg.settle_time,
                settings=settings, t0=t, reach=reach, engine=cfg.simulation.engine, step_index=k)
            parts.append(phase.series)
            x_end = phase.series.x_h[-1] if len(phase.series) else start
            if phase.outcome != Outcome.COMPLETED:
                outcome, reason = phase.outcome, f"step {k}: {phase.reason}"
            elif not phase.reached:
                e = tip_error(target, x_end)
                outcome = Outcome.TARGET_NOT_REACHED
                reason = (f"step {k}: tip {1000 * np.hypot(e[0], e[1]):.2f} mm / {math.degrees(abs(e[2])):.2f} deg "
                          f"from the target {cfg.settle_time:g} s after the swing")
            steps.append(_step_record(k, chain, outcome, reason, t, phase.t_end, start, target, x_end, phase.series))
            if outcome != Outcome.COMPLETED:
                break
            # grip with the idling gripper, release the supporting one: re-root.
            q = dyn.reroot_configuration(chain, data, phase.q)
            v = np.zeros(chain.nv)  # phases 1-2 end at rest
            chain = chains[chain.idle]
            data = chain.create_data()
            t = phase.t_end + settings.dt
        series = TimeSeries.concatenate(parts) if parts else TimeSeries.empty(0, robot.n_joints)
        return WalkResult(config=cfg, seed=seed, run=run, outcome=outcome, reason=reason, steps=steps,
                          series=series, terrain=terrain, chains=chains)


def _target_offsets(search: float, step: float = 0.002) -> list[float]:
    """0, -step, +step, -2 step, ... up to ``search`` [m]: nearest first."""
    out = [0.0]
    k = 1
    while k * step <= search + 1e-12:
        out += [-k * step, k * step]
        k += 1
    return out


def _preview_check(cfg: WalkConfig, rt, terrain: PolylineSurface, chains, height: float | None = None):
    """``check(chain, q, last)``: the preview of each candidate swing from ``q`` (``trajectory.preview``).

    A candidate passes when its own preview passes (:func:`~reactionless.plan.preview.preview_swing`)
    and, from the configuration its preview ends in, the next step (the other
    gripper swinging) has a candidate hold whose preview passes: a one-step
    look-ahead, since the held axis fixes the centre of mass for the next
    swing where this one leaves it. Like the start pose, the configuration is
    rounded to 1 nrad, so that a hold's choice is a function of the state well
    beyond the engines' agreement (1e-12). With ``height`` the candidates are
    ranked by :func:`_height_rank` against it; ``last``: the walk's last step (no look-ahead).
    """
    tcfg, settings = cfg.trajectory, rt.settings
    data = {root: chain.create_data() for root, chain in chains.items()}

    def preview(chain, q0, traj):
        tangent = float(terrain.slope_angle(q0[0]))
        return preview_swing(chain, rt.controller, q0, traj, axis=cfg.control.axis, tangent_angle=tangent,
                             swing_time=cfg.step_time, settle_time=cfg.settle_time, w_min=tcfg.preview_w_min,
                             max_rate=settings.max_joint_rate, pos_tol=cfg.pos_tol,
                             ang_tol=math.radians(cfg.ang_tol_deg), dt=tcfg.preview_dt)

    def next_feasible(chain, q_end, t_next) -> bool:
        nxt = chains[chain.idle]
        q1 = np.round(dyn.reroot_configuration(chain, data[chain.root], q_end), 9)
        start = np.round(dyn.tip_pose(nxt, data[nxt.root], q1), 9)
        return any(preview(nxt, q1, traj).passed for traj, _ in _candidate_swings(cfg, terrain, start, t_next, []))

    def check(chain, q, last: bool):
        q0 = np.round(q, 9)

        def run(traj, target):
            seen = preview(chain, q0, traj)
            if seen.passed and not last:
                t_next = traj.t0 + seen.duration + settings.dt
                seen = dataclasses.replace(seen, passed=next_feasible(chain, seen.q_end, t_next))
            return seen
        run.rank = None if height is None else _height_rank(cfg, terrain, chain, data[chain.root], q0, height)
        return run
    return check


def com_height(chain, data, q: np.ndarray, tip_y: float) -> float:
    """Height of the moving bodies' centre of mass above the mean height of the two grips [m]."""
    return float(dyn.moving_com(chain, data, q)[1] - 0.5 * (q[1] + tip_y))


def _height_rank(cfg: WalkConfig, terrain: PolylineSurface, chain, data, q: np.ndarray, height: float):
    """``rank(target)``: how far from ``height`` a hold leaves the centre of mass after the next swing [m].

    Held along the support's normal, the centre of mass travels along the
    support's tangent: over a swing it rises by about ``stride / 2 * tan(a)``,
    ``a`` the support's inclination, while the robot advances half a stride.
    After this swing (support ``a_S``) and the next one (support: the hold,
    ``a_T``), its height above the grips' mean is about
    ``h_now + stride / 2 * (tan a_S + tan a_T) - (y_T - y_P) / 2``, ``y_P``
    the swinging tip's height now (the next step's terrain change unknown: 0).
    """
    x_tip = dyn.tip_pose(chain, data, q)
    h_now = com_height(chain, data, q, float(x_tip[1]))
    rise_now = 0.5 * cfg.stride * math.tan(float(terrain.slope_angle(q[0])))

    def rank(target) -> float:
        rise_next = 0.5 * cfg.stride * math.tan(float(terrain.slope_angle(target[0])))
        return abs(h_now + rise_now + rise_next - 0.5 * (target[1] - x_tip[1]) - height)
    return rank


def _candidate_swings(cfg: WalkConfig, terrain: PolylineSurface, start: np.ndarray, t: float, errors: list):
    """Every candidate ``(swing, target)`` of one step, in the planner's order (:func:`plan_step`).

    The nominal target first, then the others within ``trajectory.target_search``, nearest
    first; then, for the targets no ellipse reached, the same with the tolerances relaxed.
    The ellipse solver's errors are appended to ``errors``.
    """
    tcfg = cfg.trajectory
    ladder = [(tcfg.eps0_deg, tcfg.epsd_deg)] + [(max(e, tcfg.eps0_deg), max(e, tcfg.epsd_deg))
                                                   for e in tcfg.relax_deg]
    planned = set()
    for eps0_deg, epsd_deg in ladder:
        tried = set()
        for offset in _target_offsets(tcfg.target_search):
            x_t = grip_x(terrain, start[0] + cfg.stride + offset)
            key = round(x_t, 9)
            if key in tried or key in planned:
                continue
            tried.add(key)
            target = np.array([x_t, float(terrain.height(x_t)), 0.0])
            target[2] = _wrap_near(float(terrain.normal_angle(x_t)) - math.pi, start[2])
            try:
                traj = plan_swing(
                    start_pose=start, target_pose=target, depart_angle=start[2] + math.pi, arrive_angle=target[2],
                    duration=cfg.step_time, surface=terrain, t0=t, eps0=math.radians(eps0_deg),
                    epsd=math.radians(epsd_deg), clearance=tcfg.clearance, profile=tcfg.profile,
                )
            except TrajectoryError as exc:
                errors.append(exc)
                continue
            planned.add(key)
            yield traj, target


def plan_step(cfg: WalkConfig, terrain: PolylineSurface, start: np.ndarray, t: float, *, check=None):
    """Target and swing of one step: the nominal target, or the nearest one an ellipse reaches.

    Our rule: when no ellipse reaches the nominal target within the tangent
    tolerances (a step next to it can block the arrival along its normal),
    the gripper aims at the nearest grippable point up to
    ``trajectory.target_search`` before or after it; failing that, the same
    with the tolerances relaxed to each of ``trajectory.relax_deg``.

    With ``check`` (``check(traj, target) -> SwingPreview``, the walk's
    :mod:`~reactionless.plan.preview` when ``trajectory.preview`` is on), a
    candidate is taken only if its preview passes; when none does, the one
    whose preview kept ``w`` highest (the walk then tells whether it holds).
    A ``check.rank(target)`` (lower first) orders the candidates before they are
    checked; every candidate's ellipse is then planned first.
    """
    tcfg = cfg.trajectory
    errors: list = []
    best = None  # (score, traj, target) of the best candidate that did not pass
    candidates = _candidate_swings(cfg, terrain, start, t, errors)
    if check is not None and getattr(check, "rank", None) is not None:
        candidates = sorted(candidates, key=lambda c: check.rank(c[1]))  # stable: the planner's order on ties
    for traj, target in candidates:
        if check is None:
            return traj, target
        seen = check(traj, target)
        if seen.passed:
            return traj, target
        score = (seen.w_min >= tcfg.preview_w_min, seen.w_min)  # passed itself, failed the look-ahead: first
        if best is None or score > best[0]:
            best = (score, traj, target)
    if best is not None:
        return best[1], best[2]
    raise TrajectoryError(
        f"{errors[0] if errors else 'no candidate'} (also at every target within {1000 * tcfg.target_search:g} mm, "
        f"with tolerances up to {max([tcfg.eps0_deg, *tcfg.relax_deg]):g} deg)")


def _step_record(k, chain, outcome, reason, t0, t1, start, target, x_end, series) -> StepRecord:
    e = tip_error(target, x_end)
    if series is not None and len(series):
        bx = series.p_base[:, 0]
        base_dx, backward = float(bx[-1] - bx[0]), float(max(0.0, bx[0] - np.min(bx)))
    else:
        base_dx, backward = 0.0, 0.0
    return StepRecord(
        index=k, arm=chain.idle, outcome=outcome.value, reason=reason, t_start=float(t0), t_end=float(t1),
        start=tuple(float(x) for x in start), target=tuple(float(x) for x in target),
        final_tip_error_m=float(np.hypot(e[0], e[1])), final_posture_error_rad=float(abs(e[2])),
        base_dx=base_dx, base_backward_m=backward,
    )
