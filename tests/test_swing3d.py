"""Tests of the spatial swing (:mod:`reactionless.plan.swing`).

Checked against: its own conditions computed here from the path (end points,
end directions along the normals, the plane, the clearance above the 3-D
terrain), central finite differences (the twist), the closed form of SLERP
(constant angle rate about one axis), and the planar swing of
:mod:`reactionless.trajectory` (a swing in the x-z plane is the planar one).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from reactionless.errors import TrajectoryError
from reactionless.model.terrain import TerrainParams3D, terrain_3d_from_seed
from reactionless.plan.swing import plan_spatial_swing, swing_plane
from reactionless.trajectory import plan_swing

DOWN = pin.utils.rpyToMatrix(math.pi, 0.0, 0.0)  # a gripper pointing down (-z)


def make_swing(**kw):
    args = dict(start=(np.array([0.0, 0.0, 0.0]), DOWN),
                target=(np.array([0.04, 0.01, 0.003]), DOWN @ pin.utils.rotate("z", 0.4)),
                start_normal=np.array([0.0, 0.0, 1.0]), target_normal=np.array([0.1, 0.0, 1.0]), duration=8.0,
                t0=1.0)
    args.update(kw)
    return plan_spatial_swing(**args)


def test_ends_directions_and_plane():
    sw = make_swing()
    p, R = sw.desired(1.0)
    np.testing.assert_allclose(p, [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(R, DOWN, atol=1e-15)
    p, R = sw.desired(9.0)
    np.testing.assert_allclose(p, [0.04, 0.01, 0.003], atol=1e-9)
    np.testing.assert_allclose(R, DOWN @ pin.utils.rotate("z", 0.4), atol=1e-12)
    w = sw.basis[:, 2]
    for t in np.linspace(1, 9, 33):
        assert abs((sw.desired(t)[0] - sw.origin) @ w) < 1e-15  # in the plane
    # leaves along the start normal's in-plane part, arrives along the target's inward normal
    def in_plane(n):
        d = n - (n @ w) * w
        return d / np.linalg.norm(d)
    v0, v1 = sw.desired_velocity(1.0)[:3], sw.desired_velocity(9.0)[:3]
    assert math.degrees(math.acos(v0 @ in_plane(np.array([0, 0, 1.0])) / np.linalg.norm(v0))) < 2.0 + 1e-4
    n1 = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
    assert math.degrees(math.acos(v1 @ in_plane(-n1) / np.linalg.norm(v1))) < 2.0 + 1e-4


def test_twist_against_finite_differences_and_slerp_rate():
    sw = make_swing()
    h = 1e-5
    for t in (1.5, 4.0, 8.7):
        (pp, Rp), (pm, Rm) = sw.desired(t + h), sw.desired(t - h)
        tw = sw.desired_velocity(t)
        np.testing.assert_allclose(tw[:3], (pp - pm) / (2 * h), atol=1e-9)
        np.testing.assert_allclose(tw[3:], pin.log3(Rp @ Rm.T) / (2 * h), atol=1e-9)
    total = np.linalg.norm(pin.log3(sw.R0.T @ sw.R1))
    for s in (0.25, 0.5, 0.9):
        R = sw.desired(1.0 + 8.0 * s)[1]
        assert np.linalg.norm(pin.log3(sw.R0.T @ R)) == pytest.approx(s * total, rel=1e-12)
    np.testing.assert_array_equal(sw.desired_velocity(0.5), np.zeros(6))
    np.testing.assert_array_equal(sw.desired_velocity(9.5), np.zeros(6))


def test_a_swing_in_the_xz_plane_is_the_planar_swing():
    """Start, target and normals in the x-z plane: (x, z) of the path = (x, y) of the planar plan."""
    sw = make_swing(target=(np.array([0.04, 0.0, 0.003]), DOWN), target_normal=np.array([0.0, 0.0, 1.0]))
    planar = plan_swing(start_pose=[0, 0, 0], target_pose=[0.04, 0.003, 0], depart_angle=math.pi / 2,
                        arrive_angle=-math.pi / 2, duration=8.0, t0=1.0)
    for t in np.linspace(1, 9, 17):
        p = sw.desired(t)[0]
        np.testing.assert_allclose(p[[0, 2]], planar.desired(t)[:2], atol=1e-12)
        assert p[1] == 0.0


@pytest.mark.parametrize("seed", [2, 4])
def test_clearance_above_the_3d_terrain(seed):
    terrain = terrain_3d_from_seed(seed, TerrainParams3D(length=0.2, width=0.1, x_start=-0.05, y_start=-0.05))
    a, b = (0.0045, 0.0045), (0.0445, 0.0045)  # facet centres, 4 facets apart
    sw = plan_spatial_swing(start=(terrain.point(*a), DOWN), target=(terrain.point(*b), DOWN),
                            start_normal=terrain.normal(*a), target_normal=terrain.normal(*b), duration=8.0,
                            terrain=terrain, clearance=0.004)
    for s in np.linspace(0.05, 0.95, 91):
        p = sw.desired(8.0 * s)[0]
        assert p[2] - terrain.height(p[0], p[1]) > 0.0  # above the ground all the way


def test_no_plane_when_the_normal_lies_along_the_chord():
    with pytest.raises(TrajectoryError, match="along the chord"):
        swing_plane(np.zeros(3), np.array([0, 0, 0.05]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]))
