"""The general core's robot model: kinematic trees (URDF + sidecar, or the planar TOML) and their dynamics.

* :mod:`~reactionless.model.tree`: :class:`RobotTree`, the validated description.
* :mod:`~reactionless.model.urdf`: a URDF and its TOML sidecar -> :class:`RobotTree` (Pinocchio's parser).
* :mod:`~reactionless.model.rooted`: the tree rooted at its supporting gripper (paper eq. 1, 3-D or planar).
"""

import numpy as np

from .tree import RobotTree, TreeBody, TreeGripper, TreeJoint, tree_from_planar

__all__ = ["RobotTree", "TreeBody", "TreeJoint", "TreeGripper", "tree_from_planar", "load_tree", "describe_tree"]


def load_tree(spec) -> RobotTree:
    """A :class:`RobotTree` from a tree, a planar :class:`~reactionless.robot.Robot`, a preset name or a TOML file.

    A TOML file with a ``urdf`` key is a sidecar (:func:`~reactionless.model.urdf.load_sidecar`); any
    other is the planar format, converted with :func:`tree_from_planar`.
    """
    import tomllib
    from importlib import resources
    from pathlib import Path

    from ..errors import RobotFileError
    from ..robot import Robot, load_robot, preset_names
    from .urdf import load_sidecar

    if isinstance(spec, RobotTree):
        return spec
    if isinstance(spec, Robot):
        return tree_from_planar(spec)
    text = str(spec)
    if isinstance(spec, str) and text in preset_names():
        with resources.as_file(resources.files("reactionless") / "presets" / f"{text}.toml") as path:
            return load_tree(path)
    path = Path(text)
    if not path.exists():
        raise RobotFileError(f"robot {text!r}: neither a preset ({', '.join(preset_names())}) nor a file that exists")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
        data = {}  # the loaders below say what is wrong
    if "urdf" in data:
        return load_sidecar(path)
    return tree_from_planar(load_robot(path))


def describe_tree(tree: RobotTree) -> dict:
    """A JSON-ready summary: joints with types and limits [deg], grippers, masses."""
    import math

    def deg(x: float) -> float | None:
        return None if not math.isfinite(x) else round(math.degrees(x), 9)

    return {
        "name": tree.name,
        "description": tree.description,
        "source": tree.source,
        "planar": tree.planar,
        "total_mass": tree.total_mass,
        "grip": {"mass": tree.grip_mass, "inertia": _inertia_json(np.asarray(tree.grip_inertia))},
        "holding_force": tree.holding_force,
        "bodies": [{"name": b.name, "mass": b.mass} for b in tree.bodies],
        "joints": [{"name": j.name, "type": j.kind, "parent": tree.bodies[j.parent].name,
                    "child": tree.bodies[j.child].name,
                    "limits_deg": None if j.limits is None else [deg(j.limits[0]), deg(j.limits[1])]}
                   for j in tree.joints],
        "grippers": {g.name: tree.bodies[g.body].name for g in tree.grippers},
        "initial_deg": None if tree.initial_joints is None else [deg(x) for x in tree.initial_joints],
        "notes": list(tree.notes),
    }


def _inertia_json(I: np.ndarray):
    return float(I[0, 0]) if np.array_equal(I, I[0, 0] * np.eye(3)) else I.tolist()
