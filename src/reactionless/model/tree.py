"""A robot as a kinematic tree of rigid bodies with named grippers (the general description).

A :class:`RobotTree` is what every robot becomes, whether it was read from a
URDF and its sidecar (:mod:`reactionless.model.urdf`) or from the planar TOML
(:func:`tree_from_planar`). It holds numbers only (numpy arrays): the
dynamic model is built from it by :mod:`reactionless.model.rooted`, rooted at
whichever gripper holds the surface.

Conventions
-----------
* ``bodies[0]`` is the tree's root body (the URDF's root link). Every other
  body is the child of exactly one joint; the tree has no loops.
* A joint's frame is its child body's frame. ``rotation``/``translation`` place
  it in the parent body's frame at ``q = 0``; ``axis`` is a unit vector in the
  joint's own frame. The joint angle ``q`` turns the child about ``axis``
  (right hand) or, for a prismatic joint, moves it along ``axis``.
* ``joints`` is the canonical order of the joint coordinates ``phi``: it does
  not change when another gripper takes hold.
* A gripper is a frame fixed to a leaf body: the grip point, where it holds
  the surface. ``approach`` is the axis of that frame that points out of the
  gripper, into the surface while it holds (``z`` for URDF robots by default,
  ``x`` for the planar ones, whose links lie along their x axes).
* A body's centre of mass ``com`` is in its own frame; ``inertia`` is about the
  centre of mass, in the body frame's axes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..checks import check_axis, check_inertia, check_number, check_rotation, check_vector
from ..errors import RobotFileError

__all__ = ["TreeBody", "TreeJoint", "TreeGripper", "RobotTree", "tree_from_planar", "rot_z", "limits_inside"]


def limits_inside(limits: np.ndarray, clearance: float) -> np.ndarray:
    """Joint limits (n, 2) moved ``clearance`` inwards: a range narrower than twice the clearance closes on
    its middle (lo == hi), a joint without a limit on a side keeps it infinite."""
    jl = np.array(limits, dtype=float)
    with np.errstate(invalid="ignore"):  # (-inf + inf) / 2
        mid = 0.5 * (jl[:, 0] + jl[:, 1])
        lo = np.minimum(jl[:, 0] + clearance, np.where(np.isfinite(mid), mid, np.inf))
        hi = np.maximum(jl[:, 1] - clearance, np.where(np.isfinite(mid), mid, -np.inf))
    return np.column_stack([lo, hi])

JOINT_KINDS = ("revolute", "prismatic")
APPROACH_AXES = {"x": 0, "y": 1, "z": 2}


def rot_z(angle: float) -> np.ndarray:
    """Rotation about z by ``angle``; exact for multiples of pi/2."""
    quarter = angle / (0.5 * math.pi)
    if abs(quarter - round(quarter)) < 1e-15:
        c, s = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][int(round(quarter)) % 4]
    else:
        c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class TreeBody:
    """A rigid body: mass [kg], centre of mass (3,) [m] and inertia (3, 3) [kg m^2] about it."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def __post_init__(self) -> None:
        where = f"links[{self.name}]"
        object.__setattr__(self, "mass", check_number(self.mass, f"{where}.mass", positive=True, error=RobotFileError))
        object.__setattr__(self, "com", check_vector(self.com, f"{where}.com", 3, error=RobotFileError))
        object.__setattr__(self, "inertia", check_inertia(self.inertia, f"{where}.inertia", error=RobotFileError))


@dataclass(frozen=True, eq=False)
class TreeJoint:
    """A one-degree-of-freedom joint from body ``parent`` to body ``child`` (indices)."""

    name: str
    kind: str
    parent: int
    child: int
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        where = f"joints[{self.name}]"
        if self.kind not in JOINT_KINDS:
            raise RobotFileError(f"{where}: joint type {self.kind!r} is not supported (supported: {', '.join(JOINT_KINDS)})")
        object.__setattr__(self, "rotation", check_rotation(self.rotation, f"{where}.rotation", error=RobotFileError))
        object.__setattr__(self, "translation", check_vector(self.translation, f"{where}.translation", 3,
                                                             error=RobotFileError))
        object.__setattr__(self, "axis", check_axis(self.axis, f"{where}.axis", error=RobotFileError))
        if self.limits is not None:
            lo = check_number(self.limits[0], f"{where}.limits[0]", error=RobotFileError)
            hi = check_number(self.limits[1], f"{where}.limits[1]", error=RobotFileError)
            if not lo < hi:
                raise RobotFileError(f"{where}.limits: lower limit must be below upper, got [{lo}, {hi}]")
            object.__setattr__(self, "limits", (lo, hi))


@dataclass(frozen=True, eq=False)
class TreeGripper:
    """A grip point: a frame (rotation, translation) fixed to the leaf body ``body``."""

    name: str
    body: int
    rotation: np.ndarray
    translation: np.ndarray
    approach: str = "z"

    def __post_init__(self) -> None:
        where = f"grippers.{self.name}"
        object.__setattr__(self, "rotation", check_rotation(self.rotation, f"{where}.rotation", error=RobotFileError))
        object.__setattr__(self, "translation", check_vector(self.translation, f"{where}.translation", 3,
                                                             error=RobotFileError))
        if self.approach not in APPROACH_AXES:
            raise RobotFileError(f"{where}.approach: expected one of x, y, z, got {self.approach!r}")


@dataclass(frozen=True, eq=False)
class RobotTree:
    """A validated kinematic tree with named grippers.

    Parameters
    ----------
    name : str
    bodies : sequence of TreeBody
        ``bodies[0]`` is the root of the tree.
    joints : sequence of TreeJoint
        In the canonical order of the joint coordinates.
    grippers : sequence of TreeGripper
        At least two (one holds, one swings), each on a leaf body.
    grip_mass, grip_inertia :
        Virtual inertia of a gripper while it holds the surface (paper: 1000 kg,
        1e9 kg m^2); ``grip_inertia`` a scalar or (3, 3).
    initial_joints : (n,) or None
        A default posture [rad], canonical order.
    planar : bool
        The robot moves in the x-y plane: every joint turns about z (or slides
        in the plane) and every placement is a turn about z with no z offset.
        A planar robot's supporting gripper gets a planar root (x, y, theta);
        any other robot a spatial one (6 coordinates).
    holding_force : float or None
        The gripper's holding force [N], if known (grip limits).
    """

    name: str
    bodies: tuple[TreeBody, ...]
    joints: tuple[TreeJoint, ...]
    grippers: tuple[TreeGripper, ...]
    grip_mass: float = 1000.0
    grip_inertia: np.ndarray | float = 1.0e9
    initial_joints: np.ndarray | None = None
    planar: bool = False
    holding_force: float | None = None
    description: str = ""
    source: str = ""
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        bodies, joints, grippers = tuple(self.bodies), tuple(self.joints), tuple(self.grippers)
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "grippers", grippers)
        if not bodies:
            raise RobotFileError("links: the robot has no body")
        _unique([b.name for b in bodies], "links")
        _unique([j.name for j in joints], "joints")
        _unique([g.name for g in grippers], "grippers")
        nb = len(bodies)
        parent_joint: dict[int, str] = {}
        for j in joints:
            for end in ("parent", "child"):
                idx = getattr(j, end)
                if isinstance(idx, bool) or not isinstance(idx, (int, np.integer)) or not 0 <= idx < nb:
                    raise RobotFileError(f"joints[{j.name}].{end}: no body {idx!r}")
            if j.child == 0:
                raise RobotFileError(f"joints[{j.name}]: the root body {bodies[0].name!r} cannot be a joint's child")
            if j.child in parent_joint:
                raise RobotFileError(f"joints[{j.name}]: body {bodies[j.child].name!r} is already the child of joint "
                                     f"{parent_joint[j.child]!r}: closed loops are not supported")
            parent_joint[j.child] = j.name
        orphans = [bodies[k].name for k in range(1, nb) if k not in parent_joint]
        if orphans:
            raise RobotFileError(f"links: {', '.join(map(repr, orphans))} not connected to the root by any joint")
        self._check_acyclic()
        if len(grippers) < 2:
            raise RobotFileError(f"grippers: a climbing robot needs at least 2 grippers, got {len(grippers)}")
        degree = [0] * nb
        for j in joints:
            degree[j.parent] += 1
            degree[j.child] += 1
        for g in grippers:
            if isinstance(g.body, bool) or not isinstance(g.body, (int, np.integer)) or not 0 <= g.body < nb:
                raise RobotFileError(f"grippers.{g.name}: no body {g.body!r}")
            if degree[g.body] != 1:
                raise RobotFileError(f"grippers.{g.name}: body {bodies[g.body].name!r} is not a leaf "
                                     "(a gripper must end its limb)")
        object.__setattr__(self, "grip_mass", check_number(self.grip_mass, "grip.mass", positive=True,
                                                           error=RobotFileError))
        object.__setattr__(self, "grip_inertia", check_inertia(self.grip_inertia, "grip.inertia", error=RobotFileError))
        if self.initial_joints is not None:
            object.__setattr__(self, "initial_joints", check_vector(self.initial_joints, "joints.initial",
                                                                    len(joints), error=RobotFileError))
        if self.holding_force is not None:
            object.__setattr__(self, "holding_force", check_number(self.holding_force, "limits.holding_force",
                                                                   positive=True, error=RobotFileError))
        if self.planar:
            why = self.why_not_planar()
            if why:
                raise RobotFileError(f"planar: the robot does not move in the x-y plane ({why})")

    def _check_acyclic(self) -> None:
        parent = {j.child: j.parent for j in self.joints}
        for start in parent:
            seen, k = set(), start
            while k in parent:
                if k in seen:
                    raise RobotFileError(f"joints: the joints around body {self.bodies[start].name!r} form a closed loop")
                seen.add(k)
                k = parent[k]

    # ------------------------------------------------------------------ queries
    @property
    def n_joints(self) -> int:
        """Number of joint coordinates n."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def gripper_names(self) -> tuple[str, ...]:
        return tuple(g.name for g in self.grippers)

    @property
    def total_mass(self) -> float:
        """Real mass of the robot [kg] (no virtual gripping inertia)."""
        return float(sum(b.mass for b in self.bodies))

    def gripper(self, name: str) -> TreeGripper:
        for g in self.grippers:
            if g.name == name:
                return g
        raise RobotFileError(f"gripper {name!r} unknown (grippers: {', '.join(self.gripper_names)})")

    def joint_limits(self) -> np.ndarray | None:
        """Limits (n, 2) in canonical order (``-inf, inf`` where a joint has none), or None if no joint has any."""
        if all(j.limits is None for j in self.joints):
            return None
        return np.array([j.limits if j.limits is not None else (-np.inf, np.inf) for j in self.joints])

    def children(self, body: int) -> list[int]:
        """Indices of the joints whose parent is ``body``, in canonical order."""
        return [k for k, j in enumerate(self.joints) if j.parent == body]

    def parent_joint(self, body: int) -> int | None:
        """Index of the joint whose child is ``body`` (None for the root)."""
        for k, j in enumerate(self.joints):
            if j.child == body:
                return k
        return None

    def limb_joints(self, gripper: str) -> list[int]:
        """Joints on the path from the root body to ``gripper``'s body, root first."""
        path, body = [], self.gripper(gripper).body
        while (k := self.parent_joint(body)) is not None:
            path.append(k)
            body = self.joints[k].parent
        return path[::-1]

    def why_not_planar(self) -> str:
        """Empty if the kinematics stays in the x-y plane, else the first reason it does not."""
        ez = np.array([0.0, 0.0, 1.0])
        for j in self.joints:
            if not np.allclose(j.rotation @ ez, ez, atol=1e-12) or abs(j.translation[2]) > 1e-12:
                return f"joint {j.name!r} is not placed by a turn about z in the plane"
            along_z = abs(abs(j.axis[2]) - 1.0) < 1e-12
            if (j.kind == "revolute") != along_z:
                return f"joint {j.name!r} moves out of the plane"
        for g in self.grippers:
            if not np.allclose(g.rotation @ ez, ez, atol=1e-12) or abs(g.translation[2]) > 1e-12:
                return f"gripper {g.name!r} is not placed by a turn about z in the plane"
        return ""


def _unique(names: Sequence[str], where: str) -> None:
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise RobotFileError(f"{where}: the name {name!r} is used twice")
        seen.add(name)


def _rod_inertia(mass: float, inertia: float) -> np.ndarray:
    # A planar body: only I_zz matters. I_xx = I_yy = I_zz keeps the tensor
    # physically valid (triangle inequality) without touching planar motion
    # (the same choice as the planar core, reactionless.dynamics).
    return np.eye(3) * inertia


def tree_from_planar(robot) -> RobotTree:
    """The planar dual-arm :class:`~reactionless.robot.Robot` as a :class:`RobotTree`.

    The tree is the chain walked from gripper ``a`` (its root body) to gripper
    ``b``, so the canonical joint order is the planar robot's chain order
    rooted at ``a`` and the joint angles are the same numbers. Every joint
    turns about +z at the far end of the body before it; body frames sit at a
    body's joint (for gripper ``a``: at its grip point) with x along the chain
    towards ``b``. The grip frames have x pointing out of the gripper
    (``approach = "x"``): for gripper ``a`` that is the body's -x.
    """
    from ..robot import Robot  # the planar description (no Pinocchio there)

    if not isinstance(robot, Robot):
        raise TypeError(f"tree_from_planar: expected a planar Robot, got {type(robot).__name__}")
    chain = robot.chain("a")
    bodies = tuple(TreeBody(b.name, b.mass, [b.com_from_proximal, 0.0, 0.0], _rod_inertia(b.mass, b.inertia))
                   for b in chain)
    limits = robot.joint_limits or [None] * robot.n_joints
    joints = tuple(
        TreeJoint(f"phi{k}", "revolute", k - 1, k, np.eye(3), [chain[k - 1].length, 0.0, 0.0], [0.0, 0.0, 1.0],
                  limits[k - 1])
        for k in range(1, len(chain))
    )
    grippers = (
        TreeGripper("a", 0, rot_z(math.pi), [0.0, 0.0, 0.0], approach="x"),
        TreeGripper("b", len(chain) - 1, np.eye(3), [chain[-1].length, 0.0, 0.0], approach="x"),
    )
    return RobotTree(
        name=robot.name, bodies=bodies, joints=joints, grippers=grippers, grip_mass=robot.grip_mass,
        grip_inertia=robot.grip_inertia, initial_joints=robot.initial_joints, planar=True,
        description=robot.description, source="planar robot", notes=robot.notes,
    )
