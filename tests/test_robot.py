"""Tests of the robot description (:mod:`reactionless.robot`) and its file format.

What is checked:

* the shipped presets load, with 4 and 6 joints and the paper's initial postures;
* the planar-6dof preset's *inferred* lengths (the paper gives none) give back
  the paper's Table 2 inertias through the uniform-rod formula
  ``m (3 r^2 + L^2) / 12`` with ``r = 0.01 m`` (the base: a square plate);
* ``chain('a')`` and ``chain('b')`` walk the same bodies in opposite orders,
  with the centre of mass mirrored (``com_from_proximal -> L - com``);
* ``joints_for_root`` is an involution and ``limits_for_root`` is consistent
  with it;
* every kind of bad TOML file raises :class:`RobotFileError` whose message
  names the offending field (and the file);
* the command line ``python -m reactionless robot BADFILE`` exits with
  status 2 and one ``error`` line on stderr, no traceback.
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from reactionless.errors import RobotFileError
from reactionless.robot import Link, Robot, load_robot, preset, preset_names, robot_from_dict

MAIN = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------- helpers


def toml_value(value) -> str:
    """A tiny TOML writer for the test files: scalars, strings, arrays and inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string for the plain text used here
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(value)


def to_toml(data: dict) -> str:
    return "\n".join(f"{key} = {toml_value(val)}" for key, val in data.items()) + "\n"


def valid_robot_dict() -> dict:
    """A valid 4-joint robot in the TOML layout (distinct numbers per link, so fields are traceable)."""
    return {
        "name": "test-bot",
        "description": "a robot for the tests",
        "grip": {"mass": 1000.0, "inertia": 1.0e9},
        "base": {"mass": 2.0, "inertia": 0.003, "length": 0.1},
        "arms": [
            {"links": [{"mass": 0.3, "inertia": 0.0002, "length": 0.08},
                       {"mass": 0.5, "inertia": 0.0001, "length": 0.05}]},
            {"links": [{"mass": 0.31, "inertia": 0.00021, "length": 0.081},
                       {"mass": 0.51, "inertia": 0.00011, "length": 0.051}]},
        ],
        "joints": {"initial_deg": [10.0, 20.0, 30.0, 40.0],
                   "limits_deg": [[-90.0, 90.0], [-100.0, 80.0], [-170.0, 170.0], [-45.0, 135.0]]},
    }


def write(tmp_path: Path, data: dict, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(to_toml(data), encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- presets


def test_preset_names_include_both_paper_robots():
    assert {"air-floating", "planar-6dof"} <= set(preset_names())


def test_presets_load_with_the_papers_joint_counts_and_postures():
    air = preset("air-floating")
    six = preset("planar-6dof")
    assert air.n_joints == 4
    assert six.n_joints == 6
    np.testing.assert_allclose(np.degrees(air.initial_joints), [35, -35, -35, 35], atol=1e-12)
    np.testing.assert_allclose(np.degrees(six.initial_joints), [-15, -105, 30, 30, -105, -15], atol=1e-12)
    for robot in (air, six):
        assert robot.grip_mass == pytest.approx(1000.0)
        assert robot.grip_inertia == pytest.approx(1.0e9)
        assert len(robot.chain("a")) == robot.n_joints + 1


def test_air_floating_matches_table_1():
    air = preset("air-floating")
    assert air.base.mass == pytest.approx(9.690)
    assert air.base.inertia == pytest.approx(0.15481713)
    assert air.base.length == pytest.approx(0.158)
    for arm in air.arms:
        assert [l.mass for l in arm] == pytest.approx([0.565, 0.350])
        assert [l.length for l in arm] == pytest.approx([0.14997, 0.13597])


def rod_inertia(m: float, L: float, r: float = 0.01) -> float:
    return m * (3.0 * r**2 + L**2) / 12.0


def round_sig(x: float, digits: int) -> float:
    return float(f"{x:.{digits - 1}e}")


def test_planar6_inferred_lengths_give_back_table_2_inertias():
    """Table 2's inertias are uniform rods with r = 0.01 m: check the inferred L reproduces them."""
    six = preset("planar-6dof")
    r = 0.01
    # Links 2, 3, 5, 6 (Table 2: m = 0.30, I = 0.0001675): exact to 1e-6 relative.
    for arm in six.arms:
        for link in arm[:-1]:
            assert link.mass == pytest.approx(0.30)
            assert rod_inertia(link.mass, link.length, r) == pytest.approx(0.0001675, rel=1e-6)
            assert link.inertia == pytest.approx(0.0001675, rel=1e-6)
    # Gripper (link 7, Table 2: I = 0.0001167, printed to 4 significant digits):
    # the inferred m = 0.5 kg, L = 0.05 m give 0.00011667, which rounds to the table's value.
    for arm in six.arms:
        grip = arm[-1]
        fitted = rod_inertia(grip.mass, grip.length, r)
        assert round_sig(fitted, 4) == pytest.approx(0.0001167, rel=1e-9)
        assert grip.inertia == pytest.approx(0.0001167, rel=1e-6)
    # Base (Table 2: m = 2.0, I = 0.003333): a square plate of side L.
    base = six.base
    plate = base.mass * (base.length**2 + base.length**2) / 12.0
    assert round_sig(plate, 4) == pytest.approx(0.003333, rel=1e-9)
    assert base.inertia == pytest.approx(0.003333, rel=1e-6)


# ---------------------------------------------------------------------------- chain order


def asymmetric_robot() -> Robot:
    """A robot whose centres of mass are off the midpoints, so mirroring is visible."""
    def link(name, m, i, L, com):
        return Link(mass=m, inertia=i, length=L, com=com, name=name)

    return Robot(
        name="lopsided",
        base=link("base", 2.0, 0.003, 0.1, 0.03),
        arms=(
            (link("a1", 0.3, 0.0002, 0.08, 0.02), link("a2", 0.4, 0.00015, 0.07, 0.05), link("ga", 0.5, 0.0001, 0.05, 0.01)),
            (link("b1", 0.31, 0.00021, 0.081, 0.06), link("b2", 0.41, 0.00016, 0.071, 0.015), link("gb", 0.51, 0.00011, 0.051, 0.04)),
        ),
        joint_limits=tuple((math.radians(lo), math.radians(hi)) for lo, hi in
                           [(-90, 90), (-100, 80), (-170, 10), (-45, 135), (-30, 60), (-120, 20)]),
    )


@pytest.mark.parametrize("make", [asymmetric_robot, lambda: preset("air-floating"), lambda: preset("planar-6dof")])
def test_chain_b_is_chain_a_reversed_with_mirrored_com(make):
    robot = make()
    ca, cb = robot.chain("a"), robot.chain("b")
    assert len(ca) == len(cb) == robot.n_joints + 1
    for body_a, body_b in zip(ca, reversed(cb)):
        assert body_b.name == body_a.name
        assert body_b.mass == body_a.mass
        assert body_b.inertia == body_a.inertia
        assert body_b.length == body_a.length
        assert body_b.com_from_proximal == pytest.approx(body_a.length - body_a.com_from_proximal, abs=1e-15)


def test_chain_a_walks_from_gripper_a_with_com_from_the_entered_end():
    robot = asymmetric_robot()
    names = [b.name for b in robot.chain("a")]
    assert names == ["ga", "a2", "a1", "base", "b1", "b2", "gb"]
    chain = {b.name: b for b in robot.chain("a")}
    # arm a is walked from its outer end inward: com measured from the outer end
    assert chain["ga"].com_from_proximal == pytest.approx(0.05 - 0.01)
    assert chain["a1"].com_from_proximal == pytest.approx(0.08 - 0.02)
    # the base's com is measured from arm a's shoulder, arm b from its inner end
    assert chain["base"].com_from_proximal == pytest.approx(0.03)
    assert chain["b2"].com_from_proximal == pytest.approx(0.015)


def test_joints_for_root_is_an_involution(rng):
    robot = asymmetric_robot()
    for _ in range(20):
        phi = rng.uniform(-np.pi, np.pi, robot.n_joints)
        np.testing.assert_array_equal(robot.joints_for_root(phi, "a"), phi)
        phi_b = robot.joints_for_root(phi, "b")
        np.testing.assert_array_equal(phi_b, -phi[::-1])
        np.testing.assert_array_equal(robot.joints_for_root(phi_b, "b"), phi)
    with pytest.raises(ValueError):
        robot.joints_for_root(np.zeros(robot.n_joints + 1), "b")
    with pytest.raises(ValueError):
        robot.joints_for_root(np.zeros(robot.n_joints), "c")


def test_limits_for_root_follow_the_joint_map(rng):
    robot = asymmetric_robot()
    lim_a = robot.limits_for_root("a")
    lim_b = robot.limits_for_root("b")
    np.testing.assert_allclose(lim_a, np.array(robot.joint_limits))
    assert lim_b.shape == (robot.n_joints, 2)
    assert np.all(lim_b[:, 0] < lim_b[:, 1])
    # joint k of the b-rooted chain is joint n-1-k of the a-rooted one, negated
    np.testing.assert_allclose(lim_b, -lim_a[::-1, ::-1])
    # a posture is inside the limits in one order iff it is inside them in the other
    for _ in range(200):
        phi = rng.uniform(-np.pi, np.pi, robot.n_joints)
        inside_a = np.all((phi >= lim_a[:, 0]) & (phi <= lim_a[:, 1]))
        phi_b = robot.joints_for_root(phi, "b")
        inside_b = np.all((phi_b >= lim_b[:, 0]) & (phi_b <= lim_b[:, 1]))
        assert inside_a == inside_b
    # a robot without limits has none in either order
    unlimited = preset("planar-6dof")
    assert unlimited.joint_limits is None
    assert unlimited.limits_for_root("a") is None and unlimited.limits_for_root("b") is None


# ---------------------------------------------------------------------------- files


def test_valid_file_round_trips(tmp_path):
    path = write(tmp_path, valid_robot_dict())
    robot = load_robot(path)
    assert robot.name == "test-bot"
    assert robot.n_joints == 4
    assert robot.arms[1][0].mass == pytest.approx(0.31)
    np.testing.assert_allclose(np.degrees(robot.initial_joints), [10, 20, 30, 40])
    np.testing.assert_allclose(np.degrees(np.array(robot.joint_limits)), valid_robot_dict()["joints"]["limits_deg"])
    assert robot_from_dict(valid_robot_dict()) == robot


def _set(path, value):
    def mutate(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return mutate


def _delete(path):
    def mutate(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return mutate


BAD_FILES = {
    # id: (mutation of the valid dict, substrings the message must contain)
    "zero base mass": (_set(["base", "mass"], 0.0), ["base.mass"]),
    "negative link mass": (_set(["arms", 0, "links", 0, "mass"], -0.3), ["arms[a].links[0].mass"]),
    "zero inertia": (_set(["arms", 1, "links", 1, "inertia"], 0.0), ["arms[b].links[1].inertia"]),
    "negative inertia": (_set(["base", "inertia"], -1.0), ["base.inertia"]),
    "zero grip inertia": (_set(["grip", "inertia"], 0.0), ["grip.inertia"]),
    "zero length": (_set(["base", "length"], 0.0), ["base.length"]),
    "zero link length": (_set(["arms", 1, "links", 0, "length"], 0), ["arms[b].links[0].length"]),
    "string mass": (_set(["arms", 0, "links", 1, "mass"], "heavy"), ["arms[a].links[1].mass", "number"]),
    "string length": (_set(["base", "length"], "0.1"), ["base.length", "number"]),
    "bool inertia": (_set(["base", "inertia"], True), ["base.inertia", "number"]),
    "unknown top-level key": (_set(["colour"], "red"), ["colour"]),
    "unknown link key": (_set(["arms", 1, "links", 0, "radius"], 0.01), ["arms[b].links[0]", "radius"]),
    "unknown grip key": (_set(["grip", "stiffness"], 1.0), ["grip", "stiffness"]),
    "one arm": (lambda d: d.__setitem__("arms", d["arms"][:1]), ["arms", "2"]),
    "three arms": (lambda d: d["arms"].append(copy.deepcopy(d["arms"][0])), ["arms", "2"]),
    "missing base inertia": (_delete(["base", "inertia"]), ["base", "inertia"]),
    "missing link mass": (_delete(["arms", 0, "links", 1, "mass"]), ["arms[a].links[1]", "mass"]),
    "missing name": (_delete(["name"]), ["name"]),
    "missing base": (_delete(["base"]), ["base"]),
    "short initial_deg": (_set(["joints", "initial_deg"], [1.0, 2.0, 3.0]), ["joints.initial_deg", "4"]),
    "long initial_deg": (_set(["joints", "initial_deg"], [1.0, 2.0, 3.0, 4.0, 5.0]), ["joints.initial_deg"]),
    "short limits_deg": (_set(["joints", "limits_deg"], [[-1.0, 1.0]] * 3), ["joints.limits_deg", "4"]),
    "long limits_deg": (_set(["joints", "limits_deg"], [[-1.0, 1.0]] * 5), ["joints.limits_deg"]),
    "lo > hi": (_set(["joints", "limits_deg", 2], [30.0, -30.0]), ["joints.limits_deg[2]"]),
    "lo == hi": (_set(["joints", "limits_deg", 0], [10.0, 10.0]), ["joints.limits_deg[0]"]),
    "limit not a pair": (_set(["joints", "limits_deg", 1], [1.0, 2.0, 3.0]), ["joints.limits_deg[1]"]),
    "string in limits": (_set(["joints", "limits_deg", 3], ["low", 2.0]), ["joints.limits_deg[3]"]),
    "unknown joints key": (_set(["joints", "stiffness_deg"], [1.0]), ["joints", "stiffness_deg"]),
}


@pytest.mark.parametrize("case", list(BAD_FILES), ids=list(BAD_FILES))
def test_bad_robot_file_names_the_field(tmp_path, case):
    mutate, needles = BAD_FILES[case]
    data = valid_robot_dict()
    mutate(data)
    path = write(tmp_path, data)
    with pytest.raises(RobotFileError) as info:
        load_robot(path)
    message = str(info.value)
    assert str(path) in message
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"
    # the same dict without the file gives the same field in the message
    with pytest.raises(RobotFileError) as info2:
        robot_from_dict(data)
    for needle in needles:
        assert needle in str(info2.value)


def test_limit_order_message_quotes_the_file_in_degrees(tmp_path):
    """The file gives limits_deg in degrees: the message must show the numbers as written."""
    data = valid_robot_dict()
    data["joints"]["limits_deg"][2] = [30.0, -30.0]
    with pytest.raises(RobotFileError) as info:
        load_robot(write(tmp_path, data))
    message = str(info.value)
    assert "joints.limits_deg[2]" in message
    detail = message.split("joints.limits_deg[2]", 1)[1]  # after the field name (the path may hold digits)
    assert "30" in detail and "0.5235" not in detail, message


def test_invalid_toml_syntax(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "x"\n[base\nmass = 1\n', encoding="utf-8")
    with pytest.raises(RobotFileError, match="not valid TOML") as info:
        load_robot(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(RobotFileError, match="not found") as info:
        load_robot(path)
    assert str(path) in str(info.value)


def test_unknown_preset():
    with pytest.raises(RobotFileError, match="planar-6dof"):
        preset("no-such-robot")


def test_robot_file_error_is_a_value_error():
    """Callers that catch ValueError also catch bad robot files."""
    assert issubclass(RobotFileError, ValueError)


# ---------------------------------------------------------------------------- command line


def run_cli(*args: str) -> subprocess.CompletedProcess:
    from conftest import run_cli as _run

    return _run(*args, cwd=MAIN, timeout=60)


def test_cli_bad_robot_file_exits_2_with_one_error_line(tmp_path):
    data = valid_robot_dict()
    data["base"]["mass"] = -2.0
    path = write(tmp_path, data, "bad.toml")
    proc = run_cli("robot", str(path))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "error" in lines[0]
    assert "base.mass" in lines[0]
    assert proc.stdout == ""


def test_cli_good_robot_prints_its_description():
    proc = run_cli("robot", "planar-6dof")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["name"] == "planar-6dof"
    assert len(data["arms"]) == 2
