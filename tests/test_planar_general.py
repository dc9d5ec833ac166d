"""The planar scenarios on the general core (:mod:`reactionless.sim.planar`) against the planar loop.

The planar chain's loop (:func:`reactionless.simulation.simulate_phase`, checked
against MuJoCo in ``test_mujoco.py``) is the independent reference here: the
same phase, in the chain's coordinates, run through the tree rooted at either
gripper, must give the same log to rounding, stop at the same sample when the
tip reaches its target, and map the joints of a chain rooted at ``b``
(reversed and negated) back as the chain has them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless.bench import walk_swing_case
from reactionless.gait import WalkConfig, plan_step, terrain_rng
from reactionless.surface import generate_terrain
from reactionless.records import Outcome, SpatialResult, SpatialSeries
from reactionless.sim.phase import simulate_spatial_phase
from reactionless.sim.planar import PlanarModels, planar_phase, planar_result
from reactionless.simulation import Reach, simulate_phase

FIELDS = ("q", "v", "tau", "phid_d", "reaction_rigid", "reaction_spring", "reaction_axis", "x_h", "x_d", "p_base",
          "u", "v_m", "w", "support", "step")


def _case(root: str, duration: float):
    """The walk's first swing (spring-damper grip, normal axis), or a step of arm a from the same stance."""
    chain, kw = walk_swing_case()
    kw = dict(kw)
    if root == "b":
        cfg = WalkConfig()
        terrain = generate_terrain(cfg.terrain, terrain_rng(0, 0))
        chain_b = dyn.build_chain(chain.robot, root="b")
        q0 = dyn.reroot_configuration(chain, chain.create_data(), kw["q0"])
        start = np.round(dyn.tip_pose(chain_b, chain_b.create_data(), q0), 9)
        kw["trajectory"], _ = plan_step(cfg, terrain, start, 0.0)
        kw["q0"], kw["tangent_angle"] = q0, float(terrain.slope_angle(q0[0]))
        chain = chain_b
    return chain, kw, duration


def _both(chain, kw, duration, reach=None):
    ref = simulate_phase(chain, duration=duration, reach=reach, step_index=3, **kw)
    models = PlanarModels(chain.robot)
    phase = planar_phase(models, chain, duration=duration, reach=reach, **kw)
    general = simulate_spatial_phase(phase)
    got = planar_result(general, chain, kw["trajectory"], step_index=3, q0=kw["q0"], v0=kw["v0"])
    return ref, got


@pytest.mark.parametrize("root", ["a", "b"])
def test_a_phase_through_the_general_core_equals_the_planar_loop(root):
    chain, kw, duration = _case(root, 0.6)
    ref, got = _both(chain, kw, duration)
    assert got.outcome == ref.outcome == Outcome.COMPLETED and len(got.series) == len(ref.series) == 601
    for name in FIELDS:
        a, b = getattr(got.series, name), getattr(ref.series, name)
        np.testing.assert_allclose(a, b, atol=1e-10 * (1.0 + np.abs(b).max()), rtol=0, err_msg=name)
    np.testing.assert_allclose(got.q, ref.q, atol=1e-10)
    assert got.t_end == ref.t_end


@pytest.mark.parametrize("root", ["a", "b"])
def test_reaching_the_target_stops_both_loops_at_the_same_sample(root):
    """A target the tip passes within tolerance at t = 0.3 s: both loops stop there, ``reached``."""
    chain, kw, duration = _case(root, 0.6)
    ref_free, _ = _both(chain, kw, duration)
    k = 300
    x = ref_free.series.x_h[k]
    reach = Reach(target=x + np.array([2e-4, -1e-4, 1e-3]), pos_tol=5e-4, ang_tol=2e-3, t_from=kw["trajectory"].t0)
    ref, got = _both(chain, kw, duration, reach=reach)
    assert ref.reached and got.reached
    assert len(got.series) == len(ref.series) < 601
    assert got.t_end == ref.t_end
    # a target never reached: neither stops
    far = dataclasses.replace(reach, target=x + np.array([0.05, 0.0, 0.0]))
    ref, got = _both(chain, kw, duration, reach=far)
    assert not ref.reached and not got.reached and len(got.series) == len(ref.series) == 601


def test_planar_result_maps_arm_b_joints_back_reversed_and_negated():
    """Worked numbers: canonical (1, 2, 3, 4, 5, 6) is chain-b's (-6, -5, -4, -3, -2, -1); the root is the same."""
    chain, kw, _ = _case("b", 0.1)
    n, N = chain.n, 2
    s = SpatialSeries.empty(N, n, 3)
    s.t[:] = [0.0, 0.001]
    s.phi[:] = np.arange(1.0, n + 1)
    s.tau[:] = 10.0 * np.arange(1.0, n + 1)
    s.x_s[:] = [0.1, 0.2, 0.5]
    s.reaction[:] = [1.0, 2.0, 3.0]
    res = planar_result(SpatialResult(outcome=Outcome.COMPLETED, reason="", series=s, t_end=0.001), chain,
                        kw["trajectory"], step_index=7)
    np.testing.assert_array_equal(res.series.q[0, 3:], -np.arange(n, 0, -1.0))
    np.testing.assert_array_equal(res.series.tau[1], -10.0 * np.arange(n, 0, -1.0))
    np.testing.assert_array_equal(res.series.q[0, :3], [0.1, 0.2, 0.5])
    np.testing.assert_array_equal(res.series.reaction_rigid[1], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(res.series.support, [1, 1])
    np.testing.assert_array_equal(res.series.step, [7, 7])
    # the tip pose is the chain's own kinematics at the mapped state
    np.testing.assert_allclose(res.series.x_h[0], dyn.tip_pose(chain, chain.create_data(), res.series.q[0]), atol=0)
    # nothing logged: the final state is the initial one
    empty = planar_result(SpatialResult(outcome=Outcome.DIVERGED, reason="x", series=SpatialSeries.empty(0, n, 3),
                                        t_end=0.0), chain, kw["trajectory"], q0=kw["q0"], v0=kw["v0"])
    np.testing.assert_array_equal(empty.q, kw["q0"])
    assert empty.outcome == Outcome.DIVERGED and len(empty.series) == 0
