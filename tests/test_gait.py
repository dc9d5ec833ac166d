"""The rough-terrain gait: placement, grip points, re-rooting at each grip, step targets.

Short walks (2 s swings, one or two cycles) keep this fast; the physics is the
same as the paper's 8 s steps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless.gait import WalkConfig, grip_x, place_robot, terrain_rng, walk
from reactionless.robot import preset
from reactionless.simulation import Outcome
from reactionless.surface import TerrainParams, generate_terrain

FAST = WalkConfig(cycles=1, step_time=2.0, settle_time=1.0).with_control(axis="normal")


@pytest.fixture(scope="module")
def short_walk():
    return walk(FAST, seed=0, run=2)


def test_grip_x_avoids_connectors():
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, 0))
    xs = np.asarray(terrain.xs)
    lengths = np.diff(xs)
    for x in np.linspace(-0.1, 0.5, 301):
        g = grip_x(terrain, x)
        seg = np.searchsorted(xs, g, side="right") - 1
        assert lengths[seg] >= 0.002  # on a 9 mm line, not a 1 mm connector
        assert xs[seg] + 0.001 - 1e-12 <= g <= xs[seg + 1] - 0.001 + 1e-12
        assert abs(g - x) <= 0.0055  # never far: a connector is 1 mm, margins 1 mm


@pytest.mark.parametrize("run", range(4))
def test_placement_puts_both_grippers_on_the_terrain(run):
    robot = preset("planar-6dof")
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, run))
    q = place_robot(robot, terrain, start_x=0.0, phi0=np.array(robot.initial_joints))
    chain = dyn.build_chain(robot, root="a")
    data = chain.create_data()
    # supporting gripper: on the surface, along the outward normal
    assert q[1] == pytest.approx(terrain.height(q[0]), abs=1e-12)
    assert q[2] == pytest.approx(terrain.normal_angle(q[0]), abs=1e-12)
    tip = dyn.tip_pose(chain, data, q)
    assert tip[1] == pytest.approx(terrain.height(tip[0]), abs=1e-4)
    inward = terrain.normal_angle(tip[0]) - math.pi
    assert abs(math.remainder(tip[2] - inward, 2 * math.pi)) < math.radians(0.1)


def test_steps_alternate_and_reach_their_targets(short_walk):
    res = short_walk
    assert res.outcome == Outcome.COMPLETED, res.reason
    assert [s.arm for s in res.steps] == ["b", "a"]
    for st in res.steps:
        assert st.final_tip_error_m <= FAST.pos_tol
        assert st.final_posture_error_rad <= math.radians(FAST.ang_tol_deg)
        assert st.target[0] - st.start[0] == pytest.approx(FAST.stride, abs=0.0085)
        assert st.target[1] == pytest.approx(res.terrain.height(st.target[0]), abs=1e-12)


def test_rerooting_at_the_grip_keeps_geometry(short_walk):
    """The last sample of step 0 and the first of step 1 are the same robot, walked backwards."""
    res = short_walk
    s = res.series
    i_end = int(np.flatnonzero(s.step == 0)[-1])
    i_new = i_end + 1
    assert s.root[i_end] == 0 and s.root[i_new] == 1
    ca, cb = res.chains["a"], res.chains["b"]
    pa = dyn.body_positions(ca, ca.create_data(), s.q[i_end])
    pb = dyn.body_positions(cb, cb.create_data(), s.q[i_new])
    np.testing.assert_allclose(pb[::-1], pa, atol=1e-12)
    # the new supporting gripper sits where the idling tip arrived, the new idling tip at the old grip point
    np.testing.assert_allclose(s.q[i_new, :2], s.x_h[i_end, :2], atol=1e-12)
    np.testing.assert_allclose(s.x_h[i_new, :2], s.q[i_end, :2], atol=1e-12)
    # and it starts the next swing at rest
    assert np.all(s.v[i_new] == 0.0)


def test_reactionless_axis_is_kept_on_terrain(short_walk):
    s = short_walk.series
    peak_cross = np.max(np.abs(s.reaction_rigid[:, 0]))
    # What leaks is the zero-order hold within each 1 ms step (it grows with the
    # swing's speed: ~1e-7 relative for the paper's 8 s swings, ~5e-5 for these 2 s ones).
    assert np.max(s.reaction_axis) < 2e-4 * peak_cross
    # eq. 24's spring force along the normal stays tiny too
    assert np.max(np.abs(s.reaction_spring[:, 1])) < 1e-4 * np.max(np.abs(s.reaction_spring[:, 0]))


def test_walk_is_deterministic():
    a = walk(FAST.replace(cycles=1), seed=5)
    b = walk(FAST.replace(cycles=1), seed=5)
    assert a.record() == b.record()
    assert np.array_equal(a.series.q, b.series.q)


def test_tangential_axis_moves_the_base_backwards():
    """The paper's explanation for case 1: the base moves against the direction of travel."""
    cfg = FAST.with_control(axis="tangential")
    res = walk(cfg.replace(cycles=1), seed=0, run=0)
    first = res.steps[0]
    assert first.base_dx < 0.0
    res_n = walk(FAST.replace(cycles=1), seed=0, run=0)
    assert res_n.steps[0].base_dx > 0.0
