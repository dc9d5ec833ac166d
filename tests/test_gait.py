"""The rough-terrain gait: placement, grip points, re-rooting at each grip, step targets.

Short walks (2 s swings, one cycle) keep this fast; the physics is the same as
the paper's 8 s steps. The walks' physics runs on both engines (``engine``
parametrised over ``reference`` and ``fast``; a one-cycle walk costs ~1.3 s on
the reference engine, ~0.1 s on the fast one), so a mistake in either engine's
law, servo or grip model fails here, not only in the engines' comparison
(``tests/test_fast.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless import fast
from reactionless.gait import WalkConfig, grip_x, place_robot, terrain_rng, walk
from reactionless.robot import preset
from reactionless.simulation import Outcome
from reactionless.surface import TerrainParams, generate_terrain

SHORT = WalkConfig(cycles=1, step_time=2.0, settle_time=1.0).with_control(axis="normal")
ENGINES = ("reference", pytest.param("fast", marks=pytest.mark.skipif(not fast.available(),
                                                                     reason="compiled engine not built")))
engines = pytest.mark.parametrize("engine", ENGINES)


@pytest.fixture(scope="module", params=ENGINES)
def short_walk(request):
    """One cycle (two steps) on terrain (0, 2), normal axis, on each engine."""
    res = walk(SHORT.with_engine(request.param), seed=0, run=2)
    assert res.config.simulation.engine == request.param
    return res


def test_grip_x_avoids_connectors():
    """Grip points land on the 9 mm lines, 1 mm clear of their ends, never on a 1 mm connector."""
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
    """Arm a grips along the outward normal, arm b's tip sits on the terrain along the inward normal."""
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
    """Arm b swings, then arm a; each step ends within the tolerances of a target a stride ahead on the terrain."""
    res = short_walk
    assert res.outcome == Outcome.COMPLETED, res.reason
    assert [s.arm for s in res.steps] == ["b", "a"]
    for st in res.steps:
        assert st.final_tip_error_m <= SHORT.pos_tol
        assert st.final_posture_error_rad <= math.radians(SHORT.ang_tol_deg)
        assert st.target[0] - st.start[0] == pytest.approx(SHORT.stride, abs=0.0085)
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
    """Along the normal axis the rigid-grip reaction and the spring force stay within 2e-4 / 1e-4 of the tangential."""
    s = short_walk.series
    peak_cross = np.max(np.abs(s.reaction_rigid[:, 0]))
    # What leaks is the zero-order hold within each 1 ms step (it grows with the
    # swing's speed: ~1e-7 relative for the paper's 8 s swings, ~5e-5 for these 2 s ones).
    assert np.max(s.reaction_axis) < 2e-4 * peak_cross
    # eq. 24's spring force along the normal stays tiny too
    assert np.max(np.abs(s.reaction_spring[:, 1])) < 1e-4 * np.max(np.abs(s.reaction_spring[:, 0]))


@engines
def test_walk_is_deterministic(engine):
    """Two walks over the same terrain give the same record and bit-identical states."""
    a = walk(SHORT.with_engine(engine), seed=5)
    b = walk(SHORT.with_engine(engine), seed=5)
    assert a.record() == b.record()
    assert np.array_equal(a.series.q, b.series.q)


@engines
def test_tangential_axis_moves_the_base_backwards(engine):
    """The paper's explanation for case 1: the base moves against the direction of travel."""
    cfg = SHORT.with_control(axis="tangential").with_engine(engine)
    res = walk(cfg, seed=0, run=0)
    first = res.steps[0]
    assert first.base_dx < 0.0
    res_n = walk(SHORT.with_engine(engine), seed=0, run=0)
    assert res_n.steps[0].base_dx > 0.0
