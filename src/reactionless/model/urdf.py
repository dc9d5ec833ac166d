"""Robots from a URDF and a TOML sidecar, through Pinocchio's URDF parser; and trees back to URDF.

The sidecar names the URDF and the grippers, and adds what a URDF cannot say::

    name = "my-robot"
    description = "free text"          # optional
    urdf = "my-robot.urdf"             # relative to this file
    approach = "z"                     # optional: the grip frames' axis that points out of the gripper
    planar = false                     # optional: true gives the supporting gripper a planar root

    [grippers]                         # one entry per limb: gripper name = grip-point frame
    a = "left_tip"                     # (a URDF link, or a frame Pinocchio made of one)
    b = "right_tip"

    [grip]                             # optional: virtual inertia of a gripper that holds
    mass = 1000.0
    inertia = 1.0e9                    # a number or a 3x3 matrix

    [joints]                           # optional
    initial_deg = { shoulder = 10.0 }  # by joint name (others 0), or a list in URDF order
    limits_deg = { elbow = [-90, 90] } # overrides the URDF's limits

    [limits]                           # optional: grip limits
    holding_force = 9.0                # N

Pinocchio parses the URDF (and merges links held by fixed joints into their
parent, keeping them as frames). Before that, the XML is read once to check
what Pinocchio accepts silently or reports without a name: a link's mass and
inertia (positive definite, triangle inequality), the joint types we support
(revolute, continuous, prismatic, fixed), and closed loops. Every problem is a
:class:`~reactionless.errors.RobotFileError` naming the file and the field.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pinocchio as pin

from ..checks import check_inertia, check_number, read_toml_file
from ..errors import RobotFileError
from .tree import RobotTree, TreeBody, TreeGripper, TreeJoint

__all__ = ["load_sidecar", "tree_from_urdf", "tree_to_urdf", "sidecar_keys"]

SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")
_SIDECAR_KEYS = {"name", "description", "urdf", "approach", "planar", "grippers", "grip", "joints", "limits", "notes"}
_REQUIRED = ("name", "urdf", "grippers")


def sidecar_keys() -> tuple[str, ...]:
    """The top-level keys a sidecar may have."""
    return tuple(sorted(_SIDECAR_KEYS))


# --------------------------------------------------------------------------- XML checks
def _floats(text: str | None, where: str, size: int) -> np.ndarray:
    parts = (text or "").split()
    if len(parts) != size:
        raise RobotFileError(f"{where}: expected {size} numbers, got {text!r}")
    try:
        return np.array([float(p) for p in parts])
    except ValueError:
        raise RobotFileError(f"{where}: expected {size} numbers, got {text!r}") from None


def _check_xml(text: str, source: str) -> dict[str, str]:
    """Check what Pinocchio does not; returns ``joint name -> child link`` for the movable joints."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotFileError(f"{source}: not a well-formed URDF ({exc})") from None
    if root.tag != "robot":
        raise RobotFileError(f"{source}: not a URDF (the root element is <{root.tag}>, not <robot>)")
    links = [link.get("name") for link in root.findall("link")]
    if not links:
        raise RobotFileError(f"{source}: the URDF has no <link>")
    for link in root.findall("link"):
        name = link.get("name")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"{source}: link {name!r}"
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise RobotFileError(f"{where}: <inertial> without <mass>")
        try:
            mass = float(mass_el.get("value", "nan"))
        except ValueError:
            raise RobotFileError(f"{where}: mass {mass_el.get('value')!r} is not a number") from None
        check_number(mass, f"{where} mass", positive=True, error=RobotFileError)
        I = inertial.find("inertia")
        if I is None:
            raise RobotFileError(f"{where}: <inertial> without <inertia>")
        try:
            v = {k: float(I.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        except ValueError:
            raise RobotFileError(f"{where}: the inertia has a value that is not a number") from None
        check_inertia([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]],
                      f"{where} inertia", error=RobotFileError)
    parent_of: dict[str, str] = {}
    movable: dict[str, str] = {}
    for joint in root.findall("joint"):
        name, kind = joint.get("name"), joint.get("type")
        where = f"{source}: joint {name!r}"
        if kind not in SUPPORTED_JOINTS:
            raise RobotFileError(f"{where}: joint type {kind!r} is not supported "
                                 f"(supported: {', '.join(SUPPORTED_JOINTS)})")
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None:
            raise RobotFileError(f"{where}: needs a <parent> and a <child>")
        p, c = parent.get("link"), child.get("link")
        for end, link in (("parent", p), ("child", c)):
            if link not in links:
                raise RobotFileError(f"{where}: {end} link {link!r} does not exist")
        if c in parent_of:
            raise RobotFileError(f"{where}: link {c!r} is already the child of joint {parent_of[c]!r}: "
                                 "closed loops are not supported")
        parent_of[c] = name
        if kind in ("revolute", "prismatic"):
            limit = joint.find("limit")
            if limit is None or limit.get("lower") is None or limit.get("upper") is None:
                raise RobotFileError(f"{where}: a {kind} joint needs <limit lower=... upper=...> (use 'continuous' "
                                     "for a joint without limits)")
        if kind != "fixed":
            movable[name] = c
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise RobotFileError(f"{source}: the links must form one tree; roots found: {', '.join(map(repr, roots))}")
    return movable


# --------------------------------------------------------------------------- URDF -> tree
@contextlib.contextmanager
def _stderr_captured():
    """Capture what C++ code writes to the process's stderr (file descriptor 2), as a callable giving its lines.

    urdfdom, under Pinocchio's URDF parser, reports a bad URDF there in several lines before Pinocchio
    raises; a command line that prints one line per error needs them out of the way. Without a real
    descriptor 2 nothing is captured.
    """
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):
        yield lambda: lines
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield lambda: lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            lines.extend(line.rstrip() for line in tmp.read().decode("utf-8", "replace").splitlines() if line.strip())


_ALIGNED = {"RX": ("revolute", 0), "RY": ("revolute", 1), "RZ": ("revolute", 2),
            "RUBX": ("continuous", 0), "RUBY": ("continuous", 1), "RUBZ": ("continuous", 2),
            "PX": ("prismatic", 0), "PY": ("prismatic", 1), "PZ": ("prismatic", 2)}


def _joint_kind_axis(joint_model) -> tuple[str, np.ndarray]:
    short = joint_model.shortname().replace("JointModel", "")
    if short in _ALIGNED:
        kind, k = _ALIGNED[short]
        return kind, np.eye(3)[k]
    unaligned = {"RevoluteUnaligned": "revolute", "RevoluteUnboundedUnaligned": "continuous",
                 "PrismaticUnaligned": "prismatic"}
    if short in unaligned:
        return unaligned[short], np.array(joint_model.extract().axis, dtype=float)
    raise RobotFileError(f"joint type {short} is not supported")


def tree_from_urdf(urdf: str | Path, grippers: Mapping[str, str], *, name: str | None = None,
                   approach: str = "z", planar: bool = False, grip_mass: float = 1000.0,
                   grip_inertia: Any = 1.0e9, initial: Mapping[str, float] | None = None,
                   limits: Mapping[str, Any] | None = None, holding_force: float | None = None,
                   description: str = "", notes: tuple[str, ...] = (), source: str | None = None) -> RobotTree:
    """A :class:`RobotTree` from a URDF file and a ``gripper name -> frame name`` map.

    ``initial`` gives joint angles [rad] by joint name (others 0); ``limits``
    ``joint name -> (lo, hi)`` [rad or m] overrides the URDF's.
    """
    urdf = Path(urdf)
    source = source or str(urdf)
    try:
        text = urdf.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RobotFileError(f"{source}: URDF file not found") from None
    except OSError as exc:
        raise RobotFileError(f"{source}: cannot read the URDF ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise RobotFileError(f"{source}: the URDF is not UTF-8 text (byte {exc.start})") from None
    movable = _check_xml(text, source)
    with _stderr_captured() as said:
        try:
            model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        except (RuntimeError, ValueError) as exc:
            failure = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        else:
            failure = None
    # urdfdom says what is wrong on the process's stderr, in several lines, and may then go on without the
    # element it could not read (an <inertial> with a bad <origin>: the link has no mass): any error it
    # reports refuses the file, its first error is the detail
    errors = [line.split(":", 1)[1].strip() for line in said() if line.startswith("Error:")]
    if failure is not None or errors:
        raise RobotFileError(f"{source}: Pinocchio cannot parse the URDF ({errors[0] if errors else failure})")
    for line in said():  # a success's warnings, if any, are not hidden
        print(line, file=sys.stderr)
    root_link = ET.fromstring(text)
    child_links = {j.find("child").get("link") for j in root_link.findall("joint")}
    root_name = next(link.get("name") for link in root_link.findall("link") if link.get("name") not in child_links)

    def body_of(jid: int) -> TreeBody:
        inertia = model.inertias[jid]
        label = root_name if jid == 1 else movable[model.names[jid]]
        if inertia.mass <= 0.0:
            raise RobotFileError(f"{source}: link {label!r} moves but has no mass (give it an <inertial>)")
        return TreeBody(label, inertia.mass, np.array(inertia.lever), np.array(inertia.inertia))

    bodies = [body_of(1)]
    body_index = {1: 0}
    joints = []
    lower, upper = model.lowerPositionLimit, model.upperPositionLimit
    for jid in range(2, model.njoints):
        jm = model.joints[jid]
        jname = model.names[jid]
        kind, axis = _joint_kind_axis(jm)
        body_index[jid] = len(bodies)
        bodies.append(body_of(jid))
        lim = None
        if kind != "continuous":
            lim = (float(lower[jm.idx_q]), float(upper[jm.idx_q]))
        placement = model.jointPlacements[jid]
        joints.append(TreeJoint(jname, "prismatic" if kind == "prismatic" else "revolute",
                                body_index[model.parents[jid]], body_index[jid], np.array(placement.rotation),
                                np.array(placement.translation), axis, lim))
    names = [j.name for j in joints]
    if limits:
        for jname, value in limits.items():
            if jname not in names:
                raise RobotFileError(f"{source}: joints.limits: no joint {jname!r} (joints: {', '.join(names)})")
            k = names.index(jname)
            old = joints[k]
            joints[k] = TreeJoint(old.name, old.kind, old.parent, old.child, old.rotation, old.translation, old.axis,
                                  tuple(value))
    tree_grippers = []
    if not isinstance(grippers, Mapping) or not grippers:
        raise RobotFileError(f"{source}: grippers: expected a table 'gripper name = frame name'")
    for gname, frame_name in grippers.items():
        if not isinstance(frame_name, str) or not model.existFrame(frame_name):
            links = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
            raise RobotFileError(f"{source}: grippers.{gname}: no link or frame {frame_name!r} in the URDF "
                                 f"(links: {', '.join(links)})")
        frame = model.frames[model.getFrameId(frame_name)]
        if frame.parentJoint == 0:
            raise RobotFileError(f"{source}: grippers.{gname}: frame {frame_name!r} is fixed to the world")
        tree_grippers.append(TreeGripper(str(gname), body_index[frame.parentJoint], np.array(frame.placement.rotation),
                                         np.array(frame.placement.translation), approach=approach))
    q0 = None
    if initial:
        q0 = np.zeros(len(joints))
        for jname, value in initial.items():
            if jname not in names:
                raise RobotFileError(f"{source}: joints.initial: no joint {jname!r} (joints: {', '.join(names)})")
            q0[names.index(jname)] = check_number(value, f"joints.initial.{jname}", error=RobotFileError)
    return RobotTree(name=name or model.name, bodies=tuple(bodies), joints=tuple(joints),
                     grippers=tuple(tree_grippers), grip_mass=grip_mass, grip_inertia=grip_inertia,
                     initial_joints=q0, planar=planar, holding_force=holding_force, description=description,
                     source=source, notes=tuple(notes))


def _table(data: Any, where: str, allowed: set[str]) -> Mapping[str, Any]:
    if not isinstance(data, Mapping):
        raise RobotFileError(f"{where}: expected a table")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} (allowed: {', '.join(sorted(allowed))})")
    return data


def load_sidecar(path: str | Path) -> RobotTree:
    """Read a sidecar TOML (see the module's docstring) and the URDF it names."""
    path = Path(path)
    data = read_toml_file(path, what="robot file", error=RobotFileError)
    return tree_from_sidecar(data, base=path.parent, source=str(path))


def tree_from_sidecar(data: Mapping[str, Any], *, base: Path, source: str) -> RobotTree:
    """A :class:`RobotTree` from a parsed sidecar; ``base`` is the folder the URDF path is relative to."""
    _table(data, source, _SIDECAR_KEYS)
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise RobotFileError(f"{source}: missing key(s) {', '.join(map(repr, missing))}")
    if not isinstance(data["urdf"], str):
        raise RobotFileError(f"{source}: urdf: expected a path, got {data['urdf']!r}")
    grip = _table(data.get("grip", {}), f"{source}: grip", {"mass", "inertia"})
    joints = _table(data.get("joints", {}), f"{source}: joints", {"initial_deg", "limits_deg"})
    lims = _table(data.get("limits", {}), f"{source}: limits", {"holding_force"})
    planar = data.get("planar", False)
    if not isinstance(planar, bool):
        raise RobotFileError(f"{source}: planar: expected true or false, got {planar!r}")
    initial = joints.get("initial_deg")
    initial_rad: dict[str, float] | list | None = None
    if isinstance(initial, Mapping):
        initial_rad = {k: math.radians(check_number(v, f"joints.initial_deg.{k}", error=RobotFileError))
                       for k, v in initial.items()}
    elif initial is not None:
        raise RobotFileError(f"{source}: joints.initial_deg: expected a table 'joint name = angle'")
    limits_rad = None
    if "limits_deg" in joints:
        table = _table(joints["limits_deg"], f"{source}: joints.limits_deg", set(joints["limits_deg"]))
        limits_rad = {}
        for k, pair in table.items():
            if not isinstance(pair, list) or len(pair) != 2:
                raise RobotFileError(f"{source}: joints.limits_deg.{k}: expected [lo, hi]")
            limits_rad[k] = tuple(math.radians(check_number(x, f"joints.limits_deg.{k}", error=RobotFileError))
                                  for x in pair)
    notes = data.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise RobotFileError(f"{source}: notes: expected a list of strings")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{source}: name: expected a non-empty string")
    return tree_from_urdf(
        base / data["urdf"], data["grippers"], name=name, approach=data.get("approach", "z"), planar=planar,
        grip_mass=grip.get("mass", 1000.0), grip_inertia=grip.get("inertia", 1.0e9), initial=initial_rad,
        limits=limits_rad, holding_force=lims.get("holding_force"), description=str(data.get("description", "")),
        notes=tuple(notes), source=f"{source} -> {data['urdf']}",
    )


# --------------------------------------------------------------------------- tree -> URDF
def _fmt(values) -> str:
    return " ".join(repr(float(x)) for x in values)


def tree_to_urdf(tree: RobotTree) -> str:
    """The tree as URDF text (full double precision); grip points become massless links on fixed joints.

    A joint without limits is written ``continuous``. Reading it back with
    :func:`tree_from_urdf` gives the same tree (to rounding of the roll-pitch-yaw angles).
    """
    lines = ['<?xml version="1.0"?>', f'<robot name="{tree.name}">']
    for b in tree.bodies:
        I = b.inertia
        lines += [
            f'  <link name="{b.name}">',
            "    <inertial>",
            f'      <origin xyz="{_fmt(b.com)}" rpy="0 0 0"/>',
            f'      <mass value="{float(b.mass)!r}"/>',
            f'      <inertia ixx="{float(I[0, 0])!r}" ixy="{float(I[0, 1])!r}" ixz="{float(I[0, 2])!r}" iyy="{float(I[1, 1])!r}" '
            f'iyz="{float(I[1, 2])!r}" izz="{float(I[2, 2])!r}"/>',
            "    </inertial>",
            "  </link>",
        ]
    for j in tree.joints:
        kind = j.kind if j.kind == "prismatic" or j.limits is not None else "continuous"
        lines += [
            f'  <joint name="{j.name}" type="{kind}">',
            f'    <parent link="{tree.bodies[j.parent].name}"/>',
            f'    <child link="{tree.bodies[j.child].name}"/>',
            f'    <origin xyz="{_fmt(j.translation)}" rpy="{_fmt(pin.rpy.matrixToRpy(j.rotation))}"/>',
            f'    <axis xyz="{_fmt(j.axis)}"/>',
        ]
        if j.limits is not None:
            lines.append(f'    <limit lower="{float(j.limits[0])!r}" upper="{float(j.limits[1])!r}" effort="100" velocity="100"/>')
        lines.append("  </joint>")
    for g in tree.grippers:
        lines += [
            f'  <link name="{g.name}_grip"/>',
            f'  <joint name="{g.name}_grip_joint" type="fixed">',
            f'    <parent link="{tree.bodies[g.body].name}"/>',
            f'    <child link="{g.name}_grip"/>',
            f'    <origin xyz="{_fmt(g.translation)}" rpy="{_fmt(pin.rpy.matrixToRpy(g.rotation))}"/>',
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
