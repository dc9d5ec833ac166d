"""Standing on several grips (reactionless.support): the weight's share, checked against independent physics.

* The weight comes from the URDF's own ``<mass>`` elements, summed here.
* The grip forces and the torques of a posture are replayed through Pinocchio's
  *constrained* forward dynamics (``pin.constraintDynamics``: a KKT system with
  rigid contacts, which shares nothing with the least-norm statics under test).
  Given the torques, its contact forces are unique (point contacts on the
  quadruped, 12 constraints on 18 degrees of freedom), so they must be the
  statics' forces, and the robot must not accelerate.
* Balance of forces and of moments about the centre of mass (Pinocchio's
  ``centerOfMass``), for random postures and gravity vectors.
"""

from __future__ import annotations

import json
import re
from importlib import resources

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reactionless.errors import ConfigError
from reactionless.model import load_tree
from reactionless.model.rooted import build_floating
from reactionless.checks import GRAVITY, check_gravity
from reactionless.support import hold_posture

from conftest import run_cli

QUAD = load_tree("quadruped-hubrobo")
DUAL = load_tree("spatial-dual-arm")


def urdf_mass(name: str) -> float:
    text = (resources.files("reactionless") / "presets" / f"{name}.urdf").read_text()
    return sum(float(m) for m in re.findall(r'<mass\s+value="([^"]+)"', text))


def constrained(tree, stance, phi, contact):
    """Pinocchio's constrained forward dynamics at rest under the stance's torques: (accelerations, forces (k, 3|6))."""
    fm = build_floating(tree)
    model = fm.model
    model.gravity = pin.Motion(stance.gravity, np.zeros(3))
    data = model.createData()
    q = fm.configuration(pin.SE3.Identity(), phi)
    kind = pin.ContactType.CONTACT_3D if contact == "point" else pin.ContactType.CONTACT_6D
    cmodels = pin.StdVec_RigidConstraintModel()
    for name in stance.grippers:
        frame = model.frames[fm.grip_frames[name]]
        cmodels.append(pin.RigidConstraintModel(kind, model, frame.parentJoint, frame.placement,
                                                pin.LOCAL_WORLD_ALIGNED))
    cdatas = pin.StdVec_RigidConstraintData()
    for cm in cmodels:
        cdatas.append(cm.createData())
    pin.initConstraintDynamics(model, data, cmodels, cdatas)
    tau = np.zeros(model.nv)
    tau[6:] = stance.torques[fm.order]
    prox = pin.ProximalSettings(1e-14, 1e-12, 1)
    a = pin.constraintDynamics(model, data, q, np.zeros(model.nv), tau, cmodels, cdatas, prox)
    rows = 3 if contact == "point" else 6
    forces = np.array([cd.contact_force.vector[:rows] if rows == 6 else cd.contact_force.linear for cd in cdatas])
    return a, forces


def test_the_quadruped_standing_in_the_lab_puts_a_quarter_of_its_weight_on_each_grip():
    """Issue 10: flat ground, the lab's gravity, the symmetric posture: each grip carries W/4 to 1e-6 relative."""
    stance = hold_posture(QUAD, gravity="lab")
    weight = urdf_mass("quadruped-hubrobo") * 9.81
    assert weight == pytest.approx(22.1107, rel=1e-5)  # 2.25389 kg (ClimbLab's HubRobo)
    np.testing.assert_allclose(stance.wrenches[:, 2], weight / 4, rtol=1e-6)
    np.testing.assert_allclose(stance.share(), 0.25, rtol=1e-6)
    assert np.max(np.abs(stance.wrenches[:, :2])) < 1e-9 * weight  # nothing sideways
    assert np.all(stance.wrenches[:, 3:] == 0.0)  # point contacts carry no moment
    # standing still for real: the constrained dynamics under these torques neither moves nor shares otherwise
    a, forces = constrained(QUAD, stance, QUAD.initial_joints, "point")
    assert np.max(np.abs(a)) < 1e-9
    np.testing.assert_allclose(forces[:, 2], weight / 4, rtol=1e-6)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), contact=st.sampled_from(["point", "6d"]))
def test_the_statics_hold_in_any_posture_and_gravity(seed, contact):
    """Random posture within the joint limits, random gravity: the grips balance the weight and its moment about
    the centre of mass, and Pinocchio's constrained dynamics under the torques stays at rest with the same forces."""
    rng = np.random.default_rng(seed)
    tree = QUAD if contact == "point" else DUAL  # the dual arm's 12 6-D constraints on 20 dof: unique forces
    limits = tree.joint_limits()
    lo, hi = (limits[:, 0], limits[:, 1]) if limits is not None else (-np.ones(tree.n_joints),) * 2
    phi = tree.initial_joints + 0.2 * rng.uniform(-1, 1, tree.n_joints)
    if limits is not None:
        phi = np.clip(phi, lo, hi)
    g = rng.normal(size=3) * 5.0
    stance = hold_posture(tree, phi, gravity=g, contact=contact)
    mass = urdf_mass(tree.name)
    np.testing.assert_allclose(stance.wrenches[:, :3].sum(axis=0), -mass * g, atol=1e-9 * mass * np.linalg.norm(g))
    np.testing.assert_allclose(stance.weight, mass * g, rtol=1e-12)
    assert stance.share().sum() == pytest.approx(1.0, rel=1e-9)  # the shares along -g add up to the weight
    fm = build_floating(tree)
    data = fm.model.createData()
    com = pin.centerOfMass(fm.model, data, fm.configuration(pin.SE3.Identity(), phi))
    moment = sum(np.cross(p - com, w[:3]) + w[3:] for p, w in zip(stance.grip_points, stance.wrenches))
    assert np.linalg.norm(moment) < 1e-9 * mass * np.linalg.norm(g)
    a, forces = constrained(tree, stance, phi, contact)
    assert np.max(np.abs(a)) < 1e-7 * max(1.0, np.linalg.norm(g))
    rows = 3 if contact == "point" else 6
    np.testing.assert_allclose(forces, stance.wrenches[:, :rows], atol=1e-7 * mass * np.linalg.norm(g))


def test_the_least_norm_share_has_no_internal_force_that_balance_does_not_need():
    """Three grips of four: statically determinate in the vertical, and the least-norm share is the plane's
    lever rule: the forces along gravity are those of three supports under a point load (solved here)."""
    stance = hold_posture(QUAD, grippers=["a", "b", "c"], gravity="lab")
    p = stance.grip_points[:, :2]
    fm = build_floating(QUAD)
    com = pin.centerOfMass(fm.model, fm.model.createData(), fm.configuration(pin.SE3.Identity(),
                                                                              QUAD.initial_joints))[:2]
    M = np.vstack([np.ones(3), p.T])  # sum f = W, sum p f = c W: three equations, three vertical forces
    W = urdf_mass("quadruped-hubrobo") * 9.81
    f = np.linalg.solve(M, np.array([W, *(com * W)]))
    np.testing.assert_allclose(stance.wrenches[:, 2], f, rtol=0, atol=1e-12 * W)
    # the centre of mass lies on the diagonal a-c (the legs are turned copies): a and c carry half each, b none
    np.testing.assert_allclose(stance.wrenches[:, 2], [W / 2, 0.0, W / 2], rtol=0, atol=1e-12 * W)
    assert np.max(np.abs(stance.wrenches[:, :2])) < 1e-12 * W  # and nothing sideways


def test_zero_gravity_needs_no_force_and_the_named_vectors():
    stance = hold_posture(QUAD, gravity="zero")
    assert np.all(stance.wrenches == 0.0) and np.all(stance.torques == 0.0)
    assert np.all(stance.share() == 0.0)
    assert check_gravity("asteroid") == (0.0, 0.0, -1e-4) == GRAVITY["asteroid"]
    assert check_gravity("1, 2,3") == (1.0, 2.0, 3.0) == check_gravity([1, 2, 3]) == check_gravity("1 2 3")
    for bad in ("", "1,2", "1,2,3,4", [1, 2, float("inf")], [True, 0, 0], 9.81, None, "lab "):
        if bad == "lab ":
            assert check_gravity(bad) == GRAVITY["lab"]  # spaces around a name are forgiven
            continue
        with pytest.raises(ConfigError, match="gravity: expected one of zero, asteroid, lab"):
            check_gravity(bad)
    small = hold_posture(QUAD, gravity="asteroid")
    np.testing.assert_allclose(small.wrenches[:, 2], urdf_mass("quadruped-hubrobo") * 1e-4 / 4, rtol=1e-6)


@pytest.mark.parametrize("kwargs, needle", [
    ({"grippers": ["a"]}, "cannot hold this posture with point contacts"),
    ({"grippers": ["a"], "gravity": [0, 0, -1e-9]}, "cannot hold this posture"),  # relative, however small g is
    ({"gravity": [1e308, 0, 0]}, "gravity: at most 1000 m/s^2"),
    ({"grippers": ["a", "z"]}, "no gripper 'z'"),
    ({"grippers": ["a", "a", "b"]}, "named twice"),
    ({"grippers": []}, "at least one gripper"),
    ({"contact": "glue"}, "contact: expected one of point, 6d"),
    ({"gravity": "moon"}, "gravity: expected one of zero, asteroid, lab"),
    ({"gravity": [0, 0, float("nan")]}, "three finite numbers"),
    ({"gravity": [0, 9.81]}, "three finite numbers"),
    ({"phi": np.zeros(3)}, "phi: expected 12 finite joint angles"),
])
def test_bad_requests_are_named(kwargs, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        hold_posture(QUAD, **kwargs)


def test_one_clamping_grip_holds_with_6d_contacts():
    """A gripper that clamps (force and moment) holds the whole weight alone; a point contact cannot."""
    stance = hold_posture(QUAD, grippers=["a"], contact="6d", gravity="lab")
    W = urdf_mass("quadruped-hubrobo") * 9.81
    np.testing.assert_allclose(stance.wrenches[0, :3], [0, 0, W], atol=1e-9 * W)
    arm = stance.grip_points[0]  # the weight at the centre of mass (on the z axis, by symmetry) about the grip
    fm = build_floating(QUAD)
    com = pin.centerOfMass(fm.model, fm.model.createData(), fm.configuration(pin.SE3.Identity(),
                                                                              QUAD.initial_joints))
    np.testing.assert_allclose(stance.wrenches[0, 3:], -np.cross(com - arm, [0, 0, -W]), atol=1e-9 * W)


def test_stand_on_the_command_line(tmp_path):
    out = tmp_path / "stand.json"
    res = run_cli("stand", "--json", str(out))
    assert res.returncode == 0, res.stderr
    assert "quadruped-hubrobo" in res.stdout and "every grip holds" in res.stdout
    assert res.stdout.count("0.2500") == 4
    rec = json.loads(out.read_text())
    assert rec["robot"] == "quadruped-hubrobo" and set(rec["grippers"]) == {"a", "b", "c", "d"}
    assert rec["weight_N"] == pytest.approx(urdf_mass("quadruped-hubrobo") * 9.81, rel=1e-9)
    wall = run_cli("stand", "--gravity=-9.81,0,0", "--grippers", "a,b,c")  # a wall, x down, on three grips
    assert wall.returncode == 0, wall.stderr
    assert "grips over it: a; pulled: a" in wall.stdout  # a is pulled off the wall with |F| = 9.19 N > 9 N
    for argv, needle in [(["--gravity", "up"], "--gravity: expected"), (["--grippers", "a"], "cannot hold"),
                         (["--robot", "no-such-robot"], "no-such-robot")]:
        bad = run_cli("stand", *argv)
        assert bad.returncode == 2 and bad.stdout == ""
        assert needle in bad.stderr and "Traceback" not in bad.stderr
