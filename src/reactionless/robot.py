"""Robot description: a planar dual-arm chain gripper - arm - base - arm - gripper.

A :class:`Robot` is immutable and validated. It is read from a TOML file
(:func:`load_robot`), from a mapping (:func:`robot_from_dict`) or from a shipped
preset (:func:`preset`). Nothing in this module talks to Pinocchio: the
description is turned into a dynamic model by :mod:`reactionless.dynamics`.

Geometry conventions (SPEC section 7)
-------------------------------------
* Every link is a planar rigid body along its own axis. Its *inner* end is the
  end nearer the base, its *outer* end the end nearer the gripper tip.
* Joints sit at link ends: each arm link (and each gripper) carries a revolute
  joint at its inner end. The two shoulder joints sit at the two ends of the
  base. The grip point (the tip) is the outer end of each gripper.
* ``com`` is the distance of the centre of mass from the link's inner end
  along the link (default: the midpoint). For the base it is measured from
  arm ``a``'s shoulder.
* Joint angles follow the chain rooted at arm ``a``'s gripper (the paper's
  order): joint ``k`` is the angle of body ``k + 1`` relative to body ``k`` when
  the chain is walked from gripper ``a`` through the base to gripper ``b``.

TOML format
-----------
.. code-block:: toml

    name = "air-floating"
    description = "free text"

    [grip]            # virtual inertia of a gripper that holds the surface
    mass = 1000.0
    inertia = 1.0e9

    [base]
    mass = 9.690
    inertia = 0.15481713
    length = 0.158

    [[arms]]          # arm "a": links from the base outward, the gripper last
    links = [
      { mass = 0.565, inertia = 0.00216655, length = 0.14997 },
      { mass = 0.350, inertia = 0.00085437, length = 0.13597 },
    ]

    [[arms]]          # arm "b"
    links = [ ... ]

    [joints]          # optional
    limits_deg = [[-170, 170], ...]   # one [lo, hi] per joint, chain order
    initial_deg = [35, -35, -35, 35]  # optional default posture

Unknown keys, missing keys, non-numbers, non-positive masses, inertias or
lengths, and counts that do not match all raise :class:`RobotFileError` with a
message that names the offending field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .checks import check_number, read_toml_file
from .errors import RobotFileError

__all__ = [
    "Link",
    "Body",
    "Robot",
    "load_robot",
    "robot_from_dict",
    "robot_to_dict",
    "preset",
    "preset_names",
    "resolve_robot",
]

ARM_NAMES = ("a", "b")


def _check_number(value: Any, where: str, *, positive: bool = False, nonneg: bool = False) -> float:
    return check_number(value, where, positive=positive, nonneg=nonneg, error=RobotFileError)


def _check_keys(table: Any, where: str, *, required: Sequence[str], optional: Sequence[str] = ()) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise RobotFileError(f"{where}: expected a table, got {type(table).__name__}")
    unknown = sorted(set(table) - set(required) - set(optional))
    if unknown:
        allowed = ", ".join(list(required) + list(optional))
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} (allowed: {allowed})")
    missing = [k for k in required if k not in table]
    if missing:
        raise RobotFileError(f"{where}: missing key(s) {', '.join(map(repr, missing))}")
    return table


@dataclass(frozen=True)
class Link:
    """One planar rigid link.

    Parameters
    ----------
    mass : float
        Mass [kg], > 0.
    inertia : float
        Rotational inertia about the centre of mass, normal to the plane
        [kg m^2], > 0.
    length : float
        Distance between the link's two joints (or joint and tip) [m], > 0.
    com : float, optional
        Distance of the centre of mass from the inner end along the link [m];
        defaults to ``length / 2``.
    name : str
        Label used in messages and logs.
    """

    mass: float
    inertia: float
    length: float
    com: float | None = None
    name: str = "link"

    def __post_init__(self) -> None:
        where = self.name
        object.__setattr__(self, "mass", _check_number(self.mass, f"{where}.mass", positive=True))
        object.__setattr__(self, "inertia", _check_number(self.inertia, f"{where}.inertia", positive=True))
        object.__setattr__(self, "length", _check_number(self.length, f"{where}.length", positive=True))
        com = self.length / 2.0 if self.com is None else _check_number(self.com, f"{where}.com")
        object.__setattr__(self, "com", com)


@dataclass(frozen=True)
class Body:
    """A link as it is walked along a chain (what the dynamics needs).

    ``com_from_proximal`` is measured from the end that the walk enters.
    """

    name: str
    mass: float
    inertia: float
    length: float
    com_from_proximal: float


@dataclass(frozen=True)
class Robot:
    """Immutable description of a planar dual-arm ground-gripping robot.

    Parameters
    ----------
    name : str
    base : Link
    arms : tuple of two tuples of Link
        ``arms[0]`` is arm ``a``, ``arms[1]`` arm ``b``; each lists its links
        from the base outward and ends with its gripper.
    grip_mass, grip_inertia : float
        Virtual inertia of a gripper while it holds the surface (paper:
        1000 kg and 1e9 kg m^2).
    joint_limits : tuple of (lo, hi) or None
        Joint limits [rad] in chain order (rooted at arm ``a``), or None.
    initial_joints : tuple of float or None
        A default posture [rad] in chain order, or None.
    description : str
    """

    name: str
    base: Link
    arms: tuple[tuple[Link, ...], tuple[Link, ...]]
    grip_mass: float = 1000.0
    grip_inertia: float = 1.0e9
    joint_limits: tuple[tuple[float, float], ...] | None = None
    initial_joints: tuple[float, ...] | None = None
    description: str = ""
    notes: tuple[str, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.base, Link):
            raise RobotFileError("base: expected a Link")
        if len(self.arms) != 2:
            raise RobotFileError(f"arms: expected exactly 2 arms, got {len(self.arms)}")
        arms = tuple(tuple(arm) for arm in self.arms)
        for name, arm in zip(ARM_NAMES, arms):
            if len(arm) < 1:
                raise RobotFileError(f"arms[{name}].links: an arm needs at least its gripper link")
            for link in arm:
                if not isinstance(link, Link):
                    raise RobotFileError(f"arms[{name}].links: expected Link objects")
        object.__setattr__(self, "arms", arms)
        object.__setattr__(self, "grip_mass", _check_number(self.grip_mass, "grip.mass", positive=True))
        object.__setattr__(self, "grip_inertia", _check_number(self.grip_inertia, "grip.inertia", positive=True))
        n = self.n_joints
        if self.joint_limits is not None:
            limits = tuple((float(lo), float(hi)) for lo, hi in self.joint_limits)
            if len(limits) != n:
                raise RobotFileError(f"joints.limits_deg: expected {n} [lo, hi] pairs (one per joint), got {len(limits)}")
            for k, (lo, hi) in enumerate(limits):
                if not lo < hi:
                    raise RobotFileError(f"joints.limits_deg[{k}]: lower limit must be below upper, got [{lo}, {hi}]")
            object.__setattr__(self, "joint_limits", limits)
        if self.initial_joints is not None:
            init = tuple(float(x) for x in self.initial_joints)
            if len(init) != n:
                raise RobotFileError(f"joints.initial_deg: expected {n} values (one per joint), got {len(init)}")
            object.__setattr__(self, "initial_joints", init)

    # ------------------------------------------------------------------ sizes
    @property
    def n_joints(self) -> int:
        """Number of joints n (the manipulator's degrees of freedom)."""
        return len(self.arms[0]) + len(self.arms[1])

    @property
    def total_mass(self) -> float:
        """Real mass of the whole robot [kg] (no virtual gripping inertia)."""
        return self.base.mass + sum(link.mass for arm in self.arms for link in arm)

    def gripper(self, arm: str) -> Link:
        """The gripper link of arm ``"a"`` or ``"b"``."""
        return self.arms[_arm_index(arm)][-1]

    # ------------------------------------------------------------------ chain
    def chain(self, root: str = "a") -> tuple[Body, ...]:
        """Bodies in the order the chain is walked from the gripper ``root``.

        The first body is the supporting gripper (real inertia: the dynamics
        substitutes the virtual one while it grips), the last the idling one.
        """
        i = _arm_index(root)
        first, second = self.arms[i], self.arms[1 - i]
        bodies: list[Body] = []
        for link in reversed(first):  # walked from its outer end inward
            bodies.append(Body(link.name, link.mass, link.inertia, link.length, link.length - link.com))
        base = self.base
        base_com = base.com if i == 0 else base.length - base.com
        bodies.append(Body(base.name, base.mass, base.inertia, base.length, base_com))
        for link in second:  # walked from its inner end outward
            bodies.append(Body(link.name, link.mass, link.inertia, link.length, link.com))
        return tuple(bodies)

    def joints_for_root(self, phi: Sequence[float], root: str) -> np.ndarray:
        """Convert joint angles in chain order rooted at ``a`` to rooted at ``root``.

        Walking the chain backwards reverses the joint order and the sign of
        every relative angle. The map is its own inverse.
        """
        phi = np.asarray(phi, dtype=float)
        if phi.shape != (self.n_joints,):
            raise ValueError(f"phi: expected shape ({self.n_joints},), got {phi.shape}")
        return phi.copy() if _arm_index(root) == 0 else -phi[::-1].copy()

    def limits_for_root(self, root: str) -> np.ndarray | None:
        """Joint limits, shape (n, 2), in the chain order rooted at ``root``."""
        if self.joint_limits is None:
            return None
        lim = np.asarray(self.joint_limits, dtype=float)
        if _arm_index(root) == 0:
            return lim
        return -lim[::-1, ::-1]


def _arm_index(arm: str) -> int:
    if arm not in ARM_NAMES:
        raise ValueError(f"arm: expected 'a' or 'b', got {arm!r}")
    return ARM_NAMES.index(arm)


# ---------------------------------------------------------------------- reading


def _link_from_table(table: Any, where: str, default_name: str) -> Link:
    table = _check_keys(table, where, required=("mass", "inertia", "length"), optional=("com", "name"))
    name = table.get("name", default_name)
    if not isinstance(name, str):
        raise RobotFileError(f"{where}.name: expected a string, got {name!r}")
    mass = _check_number(table["mass"], f"{where}.mass", positive=True)
    inertia = _check_number(table["inertia"], f"{where}.inertia", positive=True)
    length = _check_number(table["length"], f"{where}.length", positive=True)
    com = table.get("com")
    if com is not None:
        com = _check_number(com, f"{where}.com")
    return Link(mass=mass, inertia=inertia, length=length, com=com, name=name)


def _number_list(value: Any, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise RobotFileError(f"{where}: expected a list of numbers, got {value!r}")
    return [_check_number(v, f"{where}[{k}]") for k, v in enumerate(value)]


def robot_from_dict(data: Mapping[str, Any], *, source: str = "robot") -> Robot:
    """Build a validated :class:`Robot` from a mapping with the TOML layout.

    Raises
    ------
    RobotFileError
        With a message ``"<source>: <field>: <problem>"``.
    """
    if isinstance(data, Mapping) and "urdf" in data:
        raise RobotFileError(f"{source}: a spatial robot (URDF and sidecar); the scenarios run planar robots only "
                             "so far: `reactionless robot` describes it, reactionless.model builds its dynamics")
    try:
        return _robot_from_dict(data)
    except RobotFileError as exc:
        raise RobotFileError(f"{source}: {exc}") from None


def _robot_from_dict(data: Mapping[str, Any]) -> Robot:
    data = _check_keys(
        data, "robot", required=("name", "base", "arms"), optional=("description", "grip", "joints", "notes")
    )
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"name: expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise RobotFileError("description: expected a string")
    notes = data.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(s, str) for s in notes):
        raise RobotFileError("notes: expected a list of strings")
    grip = _check_keys(data.get("grip", {}), "grip", required=(), optional=("mass", "inertia"))
    grip_mass = _check_number(grip.get("mass", 1000.0), "grip.mass", positive=True)
    grip_inertia = _check_number(grip.get("inertia", 1.0e9), "grip.inertia", positive=True)
    base = _link_from_table(data["base"], "base", "base")
    arms_raw = data["arms"]
    if not isinstance(arms_raw, list):
        raise RobotFileError("arms: expected an array of two tables [[arms]]")
    if len(arms_raw) != 2:
        raise RobotFileError(f"arms: expected exactly 2 arms, got {len(arms_raw)}")
    arms = []
    for arm_name, arm in zip(ARM_NAMES, arms_raw):
        where = f"arms[{arm_name}]"
        arm = _check_keys(arm, where, required=("links",))
        links_raw = arm["links"]
        if not isinstance(links_raw, list) or len(links_raw) < 1:
            raise RobotFileError(f"{where}.links: expected a non-empty list of link tables (the gripper last)")
        links = []
        for k, link in enumerate(links_raw):
            last = k == len(links_raw) - 1
            default_name = f"gripper_{arm_name}" if last else f"{arm_name}{k + 1}"
            links.append(_link_from_table(link, f"{where}.links[{k}]", default_name))
        arms.append(tuple(links))
    n = len(arms[0]) + len(arms[1])
    joints = _check_keys(data.get("joints", {}), "joints", required=(), optional=("limits_deg", "initial_deg"))
    limits = None
    if "limits_deg" in joints:
        raw = joints["limits_deg"]
        if not isinstance(raw, list):
            raise RobotFileError("joints.limits_deg: expected a list of [lo, hi] pairs")
        if len(raw) != n:
            raise RobotFileError(f"joints.limits_deg: expected {n} [lo, hi] pairs (one per joint), got {len(raw)}")
        limits = []
        for k, pair in enumerate(raw):
            vals = _number_list(pair, f"joints.limits_deg[{k}]")
            if len(vals) != 2:
                raise RobotFileError(f"joints.limits_deg[{k}]: expected [lo, hi], got {pair!r}")
            if not vals[0] < vals[1]:
                raise RobotFileError(
                    f"joints.limits_deg[{k}]: lower limit must be below upper, got [{vals[0]:g}, {vals[1]:g}] deg")
            limits.append((math.radians(vals[0]), math.radians(vals[1])))
    initial = None
    if "initial_deg" in joints:
        vals = _number_list(joints["initial_deg"], "joints.initial_deg")
        if len(vals) != n:
            raise RobotFileError(f"joints.initial_deg: expected {n} values (one per joint), got {len(vals)}")
        initial = tuple(math.radians(v) for v in vals)
    return Robot(
        name=name,
        base=base,
        arms=(arms[0], arms[1]),
        grip_mass=grip_mass,
        grip_inertia=grip_inertia,
        joint_limits=None if limits is None else tuple(limits),
        initial_joints=initial,
        description=description,
        notes=tuple(notes),
    )


def robot_to_dict(robot: Robot) -> dict[str, Any]:
    """The inverse of :func:`robot_from_dict` (angles in degrees)."""

    def link(l: Link) -> dict[str, Any]:
        return {"name": l.name, "mass": l.mass, "inertia": l.inertia, "length": l.length, "com": l.com}

    out: dict[str, Any] = {
        "name": robot.name,
        "description": robot.description,
        "grip": {"mass": robot.grip_mass, "inertia": robot.grip_inertia},
        "base": link(robot.base),
        "arms": [{"links": [link(l) for l in arm]} for arm in robot.arms],
    }
    joints: dict[str, Any] = {}
    if robot.joint_limits is not None:
        joints["limits_deg"] = [[math.degrees(lo), math.degrees(hi)] for lo, hi in robot.joint_limits]
    if robot.initial_joints is not None:
        joints["initial_deg"] = [math.degrees(x) for x in robot.initial_joints]
    if joints:
        out["joints"] = joints
    if robot.notes:
        out["notes"] = list(robot.notes)
    return out


def load_robot(path: str | Path) -> Robot:
    """Read a robot description from a TOML file.

    Raises
    ------
    RobotFileError
        If the file cannot be read, is not valid TOML, or fails validation.
    """
    path = Path(path)
    data = read_toml_file(path, what="robot file", error=RobotFileError)
    return robot_from_dict(data, source=str(path))


def preset_names() -> tuple[str, ...]:
    """Names of the shipped robot presets: the planar TOML ones and the URDF + sidecar ones."""
    folder = resources.files("reactionless") / "presets"
    return tuple(sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml")))


def preset(name: str) -> Robot:
    """A shipped robot preset: ``"air-floating"`` (paper Table 1) or ``"planar-6dof"`` (Table 2)."""
    names = preset_names()
    if name not in names:
        raise RobotFileError(f"robot preset {name!r} unknown (available: {', '.join(names)})")
    text = (resources.files("reactionless") / "presets" / f"{name}.toml").read_text(encoding="utf-8")
    return robot_from_dict(tomllib.loads(text), source=f"preset {name}")


def resolve_robot(spec: str | Path | Robot) -> Robot:
    """A :class:`Robot` from a preset name, a path to a TOML file, or a Robot."""
    if isinstance(spec, Robot):
        return spec
    spec_str = str(spec)
    if isinstance(spec, str) and spec in preset_names():
        return preset(spec)
    if spec_str.endswith(".toml") or Path(spec_str).exists():
        return load_robot(spec_str)
    raise RobotFileError(
        f"robot {spec_str!r}: neither a preset ({', '.join(preset_names())}) nor a TOML file that exists"
    )
