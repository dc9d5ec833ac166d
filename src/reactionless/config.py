"""Configuration records shared by the scenarios, and their TOML reading.

Each section of a configuration file is a frozen dataclass; unknown keys,
wrong types and out-of-range values raise :class:`ConfigError` naming the
field (``control.gains: ...``). :func:`to_dict` gives the resolved
configuration back as plain data for ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Mapping

from . import engines, laws
from .checks import check_gravity, check_number, read_toml_file
from .control import ComputedTorqueServo
from .flexible import FlexibleJoints
from .reaction import SpringDamperGrip, make_grip
from .simulation import SimSettings
from .errors import ConfigError

__all__ = [
    "Scenario",
    "Runtime",
    "build_runtime",
    "initial_joints",
    "check_walk_timing",
    "ControlConfig",
    "ServoConfig",
    "GripConfig",
    "SimulationConfig",
    "TrajectoryConfig",
    "FlexibleConfig",
    "from_mapping",
    "to_dict",
    "read_toml",
]


#: Every built-in law's own settings: fields of ``[control]``.
_LAW_SETTINGS = tuple(dict.fromkeys(name for law in laws.LAWS.values() for name in law.settings))


@dataclasses.dataclass(frozen=True)
class ControlConfig:
    """Controller: which law, its gains, the reactionless axis.

    ``controller`` is a built-in law's name (``paper``: eq. 13;
    ``no-rns``: the baseline without reactionless control; ``dls``,
    ``sr-tp``, ``w-gradient``: the singularity-robust laws of
    :mod:`reactionless.singular`, with ``sigma0``, ``lambda_max``, ``k_w``); ``axis`` a
    reactionless direction in the surface frame (``tangential``,
    ``normal``, ``moment``, a list of them, or [t, n, m]); ``gains`` the
    diagonal of K (3 numbers; 6 for a spatial robot's pose task); ``feedforward`` adds the desired tip rate (off in the paper).
    ``hold_axis``, ``margin``, ``mu``, ``horizon``, ``rate_fraction``, ``joint_clearance``, ``solver``: the ``qp`` law's own
    settings (:class:`reactionless.qp.GripQP`; None: its defaults).
    """

    controller: str = "paper"
    axis: Any = "tangential"
    gains: tuple[float, ...] = (2.0, 2.0, 2.0)
    feedforward: bool = False
    sigma0: float | None = None
    lambda_max: float | None = None
    k_w: float | None = None
    hold_axis: bool | None = None
    margin: float | None = None
    mu: float | None = None
    horizon: float | None = None
    rate_fraction: float | None = None
    joint_clearance: float | None = None
    solver: str | None = None

    def params(self) -> dict:
        """The law's own settings (None: the law's default)."""
        return {name: getattr(self, name) for name in _LAW_SETTINGS}

    def __post_init__(self) -> None:
        if self.controller not in laws.NAMES:
            raise ConfigError(f"control.controller: unknown {self.controller!r} (available: {', '.join(laws.NAMES)})")
        for name in ("sigma0", "lambda_max", "k_w"):
            val = getattr(self, name)
            if val is not None:
                check_number(val, f"control.{name}", nonneg=True)
        if self.controller == "qp":  # the law checks its own settings, naming the field
            laws.make("qp", K=self.gains, feedforward=self.feedforward, **self.params())
        if len(self.gains) not in (3, 6):
            raise ConfigError(f"control.gains: expected 3 numbers (diagonal of K; 6 for a spatial pose task), "
                              f"got {len(self.gains)}")
        for k, g in enumerate(self.gains):
            check_number(g, f"control.gains[{k}]", nonneg=True)


@dataclasses.dataclass(frozen=True)
class ServoConfig:
    """Computed-torque joint servo gains (see :class:`reactionless.control.ComputedTorqueServo`)."""

    kv: float = ComputedTorqueServo.kv  # the servo's own defaults: one source
    km: float = ComputedTorqueServo.km
    project: bool = ComputedTorqueServo.project

    def __post_init__(self) -> None:
        check_number(self.kv, "servo.kv", nonneg=True)
        check_number(self.km, "servo.km", nonneg=True)


@dataclasses.dataclass(frozen=True)
class GripConfig:
    """Supporting-gripper model: ``rigid`` or ``spring`` (eq. 24 with ``kp``, ``kc``).

    ``tangential_limit`` [N], ``pull_out_limit`` [N], ``moment_limit`` [N m]:
    the grip's holding limits (none by default); a run whose grip force
    exceeds one ends ``detached``. In space the tangential limit bounds the
    norm of the two tangential components and the moment limit the norm of
    the moment (:class:`reactionless.reaction.GripLimits`).
    """

    model: str = "rigid"
    kp: float = SpringDamperGrip.kp  # the grip model's own defaults (eq. 24)
    kc: float = SpringDamperGrip.kc
    tangential_limit: float | None = None
    pull_out_limit: float | None = None
    moment_limit: float | None = None

    def limits(self):
        """The :class:`reactionless.reaction.GripLimits` (None: no limit)."""
        from .reaction import GripLimits

        inf = float("inf")
        return GripLimits(
            tangential=inf if self.tangential_limit is None else self.tangential_limit,
            pull_out=inf if self.pull_out_limit is None else self.pull_out_limit,
            moment=inf if self.moment_limit is None else self.moment_limit,
        )

    def __post_init__(self) -> None:
        for name in ("tangential_limit", "pull_out_limit", "moment_limit"):
            val = getattr(self, name)
            if val is not None:
                check_number(val, f"grip.{name}", positive=True)
        if self.model not in ("rigid", "spring"):
            raise ConfigError(f"grip.model: expected 'rigid' or 'spring', got {self.model!r}")
        check_number(self.kp, "grip.kp", nonneg=True)
        check_number(self.kc, "grip.kc", nonneg=True)


@dataclasses.dataclass(frozen=True)
class FlexibleConfig:
    """Flexible joints (:class:`reactionless.flexible.FlexibleJoints`): off by default (rigid joints).

    ``enabled`` turns them on (``--flexible``); ``stiffness`` [N m/rad], ``damping``
    [N m s/rad] and ``rotor_inertia`` [kg m^2] (reflected to the joint) take one number for
    every joint or a list of one per joint; ``sensing`` (``motor`` or ``link``) is what the
    controller reads; ``substeps`` the plant's RK4 steps per control period (none: automatic).
    """

    enabled: bool = False
    stiffness: Any = FlexibleJoints.stiffness  # the model's own defaults: one source
    damping: Any = FlexibleJoints.damping
    rotor_inertia: Any = FlexibleJoints.rotor_inertia
    sensing: str = FlexibleJoints.sensing
    substeps: int | None = FlexibleJoints.substeps

    def __post_init__(self) -> None:
        self.joints(check_only=True)

    def joints(self, check_only: bool = False) -> FlexibleJoints | None:
        """The :class:`FlexibleJoints` (None when not enabled)."""
        if not (self.enabled or check_only):
            return None
        as_list = lambda v: list(v) if isinstance(v, (list, tuple)) else v  # noqa: E731
        return FlexibleJoints(stiffness=as_list(self.stiffness), damping=as_list(self.damping),
                              rotor_inertia=as_list(self.rotor_inertia), sensing=self.sensing,
                              substeps=self.substeps)


@dataclasses.dataclass(frozen=True)
class SimulationConfig:
    """Integrator step [s], divergence limits (see :class:`reactionless.simulation.SimSettings`) and engine.

    ``engine``: ``fast`` (the compiled loop, default; a controller written in
    Python still runs on the reference) or ``reference`` (the Python loop).
    ``gravity``: ``[gx, gy, gz]`` [m/s^2] in the world frame, or ``"zero"`` (the
    default, the paper's), ``"asteroid"`` (1e-4), ``"lab"`` (9.81), each along -z
    (:data:`reactionless.checks.GRAVITY`). A planar robot moves in the x-y plane: give
    it ``[0, -9.81, 0]`` for a vertical plane. Both engines have it.
    """

    dt: float = SimSettings.dt  # the loop's own defaults: one source
    max_joint_rate: float = SimSettings.max_joint_rate
    min_w: float = SimSettings.min_w
    engine: str = engines.DEFAULT
    gravity: Any = SimSettings.gravity

    def __post_init__(self) -> None:
        engines.check(self.engine, "simulation.engine")
        object.__setattr__(self, "gravity", check_gravity(self.gravity, "simulation.gravity"))
        check_number(self.dt, "simulation.dt", positive=True)
        if self.dt > 0.1:
            raise ConfigError(f"simulation.dt: a step of {self.dt} s is too long (at most 0.1 s)")
        check_number(self.max_joint_rate, "simulation.max_joint_rate", positive=True)
        check_number(self.min_w, "simulation.min_w", nonneg=True)


@dataclasses.dataclass(frozen=True)
class TrajectoryConfig:
    """Swing ellipse tolerances.

    ``eps0_deg``, ``epsd_deg``: tangent errors allowed at the ends; ``clearance``
    [m] at mid-arc. On a walk, a step whose target no ellipse reaches tries
    targets up to ``target_search`` [m] before or after it, then again with
    the tangent tolerances relaxed to each of ``relax_deg`` in turn (the
    paper's eps exist "to address cases in which a perfect elliptical
    trajectory cannot be generated").

    ``preview`` (default False, the paper's rule): also preview each candidate
    swing kinematically under the walk's law (:mod:`reactionless.plan.preview`)
    and take the first hold whose preview keeps ``w >= preview_w_min`` and
    reaches the target; the preview steps by ``preview_dt`` [s]. Planar walks.

    ``profile``: the timing along the swing's path, ``"linear"`` (the paper's:
    constant rates, the tip's velocity steps at both ends) or ``"min-jerk"``
    (starts and ends at rest; :class:`reactionless.trajectory.SwingTrajectory`);
    both engines have both.
    """

    eps0_deg: float = 2.0
    epsd_deg: float = 2.0
    clearance: float = 0.002
    relax_deg: tuple[float, ...] = (5.0, 10.0, 20.0)
    target_search: float = 0.008
    preview: bool = False
    preview_w_min: float = 1e-3
    preview_dt: float = 0.02
    profile: str = "linear"

    def __post_init__(self) -> None:
        if not isinstance(self.preview, bool):
            raise ConfigError(f"trajectory.preview: expected true or false, got {self.preview!r}")
        check_number(self.preview_w_min, "trajectory.preview_w_min", nonneg=True)
        check_number(self.preview_dt, "trajectory.preview_dt", positive=True)
        for k, val in enumerate(self.relax_deg):
            check_number(val, f"trajectory.relax_deg[{k}]", positive=True)
        check_number(self.target_search, "trajectory.target_search", nonneg=True)
        check_number(self.eps0_deg, "trajectory.eps0_deg", nonneg=True)
        check_number(self.epsd_deg, "trajectory.epsd_deg", nonneg=True)
        check_number(self.clearance, "trajectory.clearance", nonneg=True)
        from .trajectory import PROFILES

        if self.profile not in PROFILES:
            raise ConfigError(f"trajectory.profile: expected one of {', '.join(PROFILES)}, got {self.profile!r}")


def check_walk_timing(cfg) -> None:
    """A walk's timing and tolerance fields, for the planar and the spatial walk alike.

    ``stride``, ``step_time``, ``pos_tol``, ``ang_tol_deg`` (where the walk has one) > 0;
    ``settle_time`` >= 0; ``cycles`` a whole number >= 1 (not a bool).
    """
    for name in ("stride", "step_time", "pos_tol", "ang_tol_deg"):
        if not hasattr(cfg, name):  # the crawl's tip task is its position: it has no angle tolerance
            continue
        val = getattr(cfg, name)
        if not (math.isfinite(val) and val > 0):
            raise ConfigError(f"{name}: must be a number > 0, got {val!r}")
    if not (math.isfinite(cfg.settle_time) and cfg.settle_time >= 0):
        raise ConfigError(f"settle_time: must be >= 0, got {cfg.settle_time!r}")
    if isinstance(cfg.cycles, bool) or not isinstance(cfg.cycles, int) or cfg.cycles < 1:
        raise ConfigError(f"cycles: must be a whole number >= 1, got {cfg.cycles!r}")
    terrain = getattr(cfg, "terrain", None)
    if hasattr(terrain, "length") and cfg.stride > terrain.length:  # the 3-D walks' facet terrain
        raise ConfigError(f"stride: a step of {cfg.stride!r} m is longer than the terrain "
                          f"(terrain.length = {terrain.length!r} m)")


class Scenario:
    """Copy helpers shared by the scenario configurations (frozen dataclasses
    with ``control`` and ``simulation`` sections)."""

    def replace(self, **changes):
        """A copy with fields replaced."""
        return dataclasses.replace(self, **changes)

    def with_control(self, **changes):
        """A copy with fields of the ``[control]`` section replaced."""
        return self.replace(control=dataclasses.replace(self.control, **changes))

    def with_engine(self, engine: str):
        """A copy that runs on ``engine`` (``fast`` or ``reference``)."""
        return self.replace(simulation=dataclasses.replace(self.simulation, engine=engine))


@dataclasses.dataclass(frozen=True)
class Runtime:
    """The objects a scenario's sections configure: law, servo, grip model, settings."""

    controller: Any
    servo: Any
    grip: Any
    settings: Any


def build_runtime(cfg) -> Runtime:
    """Controller, servo, grip model and simulation settings from a scenario's sections."""
    c = cfg.control
    return Runtime(
        controller=laws.make(c.controller, K=c.gains, feedforward=c.feedforward, **c.params()),
        servo=ComputedTorqueServo(kv=cfg.servo.kv, km=cfg.servo.km, project=cfg.servo.project),
        grip=make_grip(cfg.grip.model, kp=cfg.grip.kp, kc=cfg.grip.kc),
        settings=SimSettings(dt=cfg.simulation.dt, max_joint_rate=cfg.simulation.max_joint_rate,
                             min_w=cfg.simulation.min_w, grip_limits=cfg.grip.limits(),
                             gravity=cfg.simulation.gravity),
    )


def initial_joints(robot, joints_deg):
    """The starting joint angles [rad]: ``joints_deg`` if given, else the robot's own posture."""
    import numpy as np

    if joints_deg is not None:
        if len(joints_deg) != robot.n_joints:
            raise ConfigError(
                f"joints_deg: expected {robot.n_joints} angles for robot {robot.name!r}, got {len(joints_deg)}")
        return np.radians(joints_deg)
    if robot.initial_joints is not None:
        return np.array(robot.initial_joints)
    raise ConfigError(f"joints_deg: robot {robot.name!r} has no initial posture; give joints_deg")


def _convert(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is Any:
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is float:  # TOML has nan and inf; no setting takes them (None is "no limit")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the floats
            raise ConfigError(f"{where}: expected a finite number, got {value!r}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected a whole number, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{k}]") for k, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, f"{where}[{k}]") for k, (v, a) in enumerate(zip(value, args)))
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if dataclasses.is_dataclass(hint):
        return from_mapping(hint, value, where)
    return value


def _field_default(cls, name: str, base: Any):
    """The value field ``name`` takes when a file does not give it: ``base``'s, else the field's default."""
    if base is not None:
        return getattr(base, name)
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def from_mapping(cls, data: Any, where: str, base: Any = None):
    """Build dataclass ``cls`` from a mapping, checking keys and types.

    The merge rule: a key the mapping does not give keeps its default, at every
    level. A section (a field that is itself a dataclass, such as ``[grip]``)
    given in part is merged onto *that field's* default in ``cls`` (or in
    ``base``, an instance of ``cls`` to update): a walk's partial ``[grip]``
    keeps the walk's spring model, not the grip section's own class defaults.

    Raises
    ------
    ConfigError
        Naming ``where.key`` for an unknown key or a bad value.
    """
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} (allowed: {', '.join(names)})")
    kwargs = {}
    for k, v in data.items():
        hint = hints[k]
        if dataclasses.is_dataclass(hint) and isinstance(v, Mapping):
            default = _field_default(cls, k, base)
            kwargs[k] = from_mapping(hint, v, f"{where}.{k}", base=default if isinstance(default, hint) else None)
        else:
            kwargs[k] = _convert(v, hint, f"{where}.{k}")
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except TypeError as exc:  # pragma: no cover - defensive
        raise ConfigError(f"{where}: {exc}") from None


def to_dict(obj: Any) -> Any:
    """Plain data (dicts, lists, numbers, strings) for JSON."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if hasattr(obj, "tolist"):
        return obj.tolist()
    return obj


def read_toml(path: str | Path) -> dict:
    """Read a configuration file; a missing or malformed file is a :class:`ConfigError`
    (see :func:`reactionless.checks.read_toml_file`)."""
    return read_toml_file(path, what="configuration file", error=ConfigError)
