"""Code paths no other test exercised: each test names the bug it would catch.

* joint limits that a swing crosses end the run at the first sample beyond the
  limit, naming the joint, on both engines; ``check_joint_limits=False`` lets
  the run pass; limits of the chain rooted at ``b`` are the robot's, reversed,
  negated and swapped (checked by hand and by a run on that chain);
* a pull-out limit ignores pushing (positive normal force) and fires on
  pulling, on both engines;
* a study in which some runs detach counts them, in memory and on disk;
* a study folder with a gap, a torn run file or a foreign run file resumes
  exactly the missing runs and leaves the others untouched;
* the terrain seed streams of :func:`reactionless.gait.terrain_rng`;
* ``DynamicTerms.H_star`` / ``c_star`` against the Schur complement and ABA.

Expectations come from an independent source: an unconstrained run of the same
phase (limits and grip checks do not change the dynamics, so the run with a
limit must equal it up to the first sample beyond the limit), hand-written
numbers, or a definition.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os

import numpy as np
import pytest
from conftest import count_computed_runs
from planar_engines import ENGINES, planar_run

from reactionless import dynamics as dyn
from reactionless import study
from reactionless.config import GripConfig
from reactionless.control import ComputedTorqueServo, TaskPriorityRNS
from reactionless.experiment import ExperimentConfig, run_experiment
from reactionless.gait import WalkConfig, terrain_rng
from reactionless.reaction import GripLimits, RigidGrip
from reactionless.robot import preset, robot_from_dict, robot_to_dict
from reactionless.simulation import Outcome, SimSettings
from reactionless.study import run_study
from reactionless.surface import TerrainParams, generate_terrain

NX = 3

# ------------------------------------------------------------------ one short swing of the 4-DOF robot
#
# The air-floating experiment shortened to 2 s of control, 2.5 s simulated, a
# 1 cm x 0.5 cm move: from [35, -35, -35, 35] deg the joints end near
# [27.1, -57.7, 14.6, 43.4] deg, joint 4 peaking near 50.5 deg; the rigid-grip
# normal reaction pushes up to ~2.2 N and pulls at most ~0.18 N.

PHI0_DEG = (35.0, -35.0, -35.0, 35.0)
SUPPORT = (0.0, 0.0, -math.pi / 2)
DURATION = 2.5
N_SAMPLES = 2501  # samples 0 .. 2500 at 1 ms
WIDE = [-170.0, 170.0]


@functools.lru_cache(maxsize=None)
def _swing():
    """The planned swing ellipse (planning only; the phases below are simulated here)."""
    cfg = ExperimentConfig(control_time=2.0, measure_time=2.0, target_offset=(0.01, 0.005)).with_engine("fast")
    return run_experiment(cfg).trajectory


def _robot(limits_deg=None):
    """The air-floating robot, with ``[joints] limits_deg`` if given (robot order)."""
    data = robot_to_dict(preset("air-floating"))
    if limits_deg is not None:
        data["joints"] = dict(data["joints"], limits_deg=[list(p) for p in limits_deg])
    return robot_from_dict(data, source="test robot")


def _phase(robot, engine, *, root="a", settings=SimSettings()):
    """The swing on ``engine`` with the chain rooted at ``root``, a rigid grip and the paper's law (K = 2)."""
    chain = dyn.build_chain(robot, root=root)
    q0 = np.concatenate([SUPPORT, np.radians(PHI0_DEG)])
    return planar_run(
        chain, engine, q0=q0, v0=np.zeros(chain.nv), trajectory=_swing(),
        controller=TaskPriorityRNS(K=np.diag([2.0, 2.0, 2.0])), servo=ComputedTorqueServo(), grip=RigidGrip(),
        axis="tangential", tangent_angle=math.radians(90.0), duration=DURATION, settings=settings)


@functools.lru_cache(maxsize=None)
def _free(engine):
    """The same swing without any limit (the oracle of the limited runs)."""
    res = _phase(_robot(), engine)
    assert res.outcome == Outcome.COMPLETED and len(res.series) == N_SAMPLES
    return res


def _assert_prefix_equal(limited, free):
    """The limited run logged exactly the free run's samples (a check never changes the dynamics)."""
    k = len(limited.series)
    for name in ("t", "q", "v", "tau", "reaction_rigid"):
        np.testing.assert_array_equal(getattr(limited.series, name), getattr(free.series, name)[:k], err_msg=name)


# ------------------------------------------------------------------ 1. joint limits a run hits

# (joint index in robot order, its limits [deg], which side the swing crosses)
LIMIT_CASES = [
    pytest.param(2, (-90.0, 0.0), "upper", id="joint3-upper"),  # joint 3 rises from -35 to ~14.6 deg
    pytest.param(1, (-45.0, 170.0), "lower", id="joint2-lower"),  # joint 2 falls from -35 to ~-57.7 deg
]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("joint, limits, side", LIMIT_CASES)
def test_run_stops_at_the_first_sample_beyond_a_joint_limit(engine, joint, limits, side):
    """A swing that crosses one joint's limit ends ``diverged`` at the first sample beyond it, naming that joint.

    The expected sample is where the unlimited run's logged angle first leaves
    the limits; the reason names the joint (1-based, robot order) and that
    sample's time; the last logged angle is beyond the limit, the previous one
    within, and every earlier sample of every joint is within its limits.
    Catches: a wrong comparison or side, an off-by-one joint number, a check
    on the wrong sample or on the wrong joint, a check that never fires.
    """
    lims = [list(WIDE)] * 4
    lims[joint] = list(limits)
    res = _phase(_robot(lims), engine)
    free = _free(engine)
    lo, hi = (math.radians(x) for x in limits)
    phi_free = free.series.q[:, NX + joint]
    beyond = (phi_free > hi) if side == "upper" else (phi_free < lo)
    assert beyond.any() and not beyond[0]  # the swing does cross the limit, from inside
    k = int(np.flatnonzero(beyond)[0])
    assert res.outcome == Outcome.DIVERGED
    assert len(res.series) == k + 1
    t_k = float(free.series.t[k])
    assert res.reason.startswith(f"joint {joint + 1} at ")
    assert "outside its limits" in res.reason and res.reason.endswith(f"t = {t_k:.3f} s")
    phi = res.series.q[:, NX:]
    if side == "upper":
        assert phi[-1, joint] > hi and phi[-2, joint] <= hi
    else:
        assert phi[-1, joint] < lo and phi[-2, joint] >= lo
    rad = np.radians(np.array(lims))
    assert np.all((phi[:-1] >= rad[:, 0]) & (phi[:-1] <= rad[:, 1]))
    np.testing.assert_allclose(res.q, res.series.q[-1])
    _assert_prefix_equal(res, free)


@pytest.mark.parametrize("engine", ENGINES)
def test_joint_limits_are_not_checked_when_switched_off(engine):
    """``SimSettings(check_joint_limits=False)`` lets a run pass limits it crosses: it completes like the free run.

    Joints 3 and 4 both leave their limits on this swing (checked on the log);
    with the check off the run is the unlimited run, sample for sample.
    Catches: the setting ignored (the run would stop near t = 1.085 s).
    """
    lims = [WIDE, WIDE, [-90.0, 0.0], [-170.0, 45.0]]
    res = _phase(_robot(lims), engine, settings=SimSettings(check_joint_limits=False))
    assert res.outcome == Outcome.COMPLETED and res.reason == ""
    assert len(res.series) == N_SAMPLES
    phi = res.series.q[:, NX:]
    assert phi[:, 2].max() > 0.0 and phi[:, 3].max() > math.radians(45.0)  # both limits passed
    _assert_prefix_equal(res, _free(engine))


def test_limits_for_root_b_are_reversed_negated_and_swapped():
    """Limits in the chain rooted at b: joint k of the robot is joint n + 1 - k there, with [-hi, -lo].

    Hand-written for four different, asymmetric pairs; the chain model
    rooted at b reports the same, the chain rooted at a the robot's own.
    Catches: no reversal, no negation, no swap of lo/hi, or a map applied to a.
    """
    lims = [(-10.0, 20.0), (-30.0, 40.0), (-50.0, 60.0), (-70.0, 80.0)]
    robot = _robot(lims)
    expect_b = np.radians([[-80.0, 70.0], [-60.0, 50.0], [-40.0, 30.0], [-20.0, 10.0]])
    np.testing.assert_allclose(robot.limits_for_root("b"), expect_b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(robot.limits_for_root("a"), np.radians(lims), rtol=0, atol=1e-15)
    np.testing.assert_allclose(dyn.build_chain(robot, root="b").joint_limits(), expect_b, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dyn.build_chain(robot, root="a").joint_limits(), np.radians(lims), rtol=0, atol=1e-15)
    assert _robot().limits_for_root("b") is None


@pytest.mark.parametrize("engine", ENGINES)
def test_run_rooted_at_b_checks_the_mapped_limit(engine):
    """A limit on robot joint 1 stops a swing of the chain rooted at b when that chain's joint 4 crosses [-hi, -lo].

    The air-floating robot is symmetric (identical arms, base COM at its
    middle), so the chain rooted at b with the same coordinates makes the
    same swing as the one rooted at a (checked). Robot joint 1 limited to
    [-45, 170] deg is that chain's joint 4 limited to [-170, 45] deg, which
    its joint 4 (35 -> ~50 deg) crosses: the run must stop there, naming
    joint 4. Catches any wrong map of the limits (not reversed: joint 1 with
    [-170, 45] would not fire; not negated/swapped: [-45, 170] would not).
    The general core (``fast``) names the joint in the robot's own numbering
    and angle: robot joint 1 at -45 deg (the chain's joint 4 at +45).
    """
    robot = _robot([[-45.0, 170.0], WIDE, WIDE, WIDE])
    chain_a, chain_b = dyn.build_chain(robot, root="a"), dyn.build_chain(robot, root="b")
    q0 = np.concatenate([SUPPORT, np.radians(PHI0_DEG)])
    np.testing.assert_allclose(dyn.tip_pose(chain_b, chain_b.create_data(), q0),
                               dyn.tip_pose(chain_a, chain_a.create_data(), q0), atol=1e-15)
    res = _phase(robot, engine, root="b")
    free = _free(engine)
    phi4 = free.series.q[:, NX + 3]
    k = int(np.flatnonzero(phi4 > math.radians(45.0))[0])
    assert res.outcome == Outcome.DIVERGED and len(res.series) == k + 1
    assert res.reason.startswith("joint 4 at " if engine == "reference" else "joint 1 at -45.")
    assert res.series.q[-1, NX + 3] > math.radians(45.0) >= res.series.q[-2, NX + 3]
    assert np.all(res.series.support == 1)
    # the same robot rooted at a: joint 1 (35 -> ~27 deg) stays inside [-45, 170]
    assert _phase(robot, engine, root="a").outcome == Outcome.COMPLETED


# ------------------------------------------------------------------ 2. pushing versus pull-out


@pytest.mark.parametrize("engine", ENGINES)
def test_pushing_beyond_the_pull_out_limit_does_not_detach(engine):
    """A grip that pushes (F_n > 0) harder than the pull-out limit stays attached; only pulling counts.

    On the free run the normal reaction pushes beyond 1 N (up to ~2.2 N) and
    pulls at most ~0.18 N: with ``pull_out = 1`` the run completes, and the
    grip margin is ``1 - max(-F_n) / 1``, the pull alone (hand formula).
    Catches: ``|F_n|`` or ``+F_n`` compared with the pull-out limit.
    """
    Fn = _free(engine).series.reaction_rigid[:, 1]
    assert Fn.max() > 2.0 and 0.1 < -Fn.min() < 1.0  # pushes beyond the limit, pulls within
    res = _phase(_robot(), engine, settings=SimSettings(grip_limits=GripLimits(pull_out=1.0)))
    assert res.outcome == Outcome.COMPLETED and len(res.series) == N_SAMPLES
    assert res.info["min_grip_margin"] == pytest.approx(1.0 - (-Fn.min()) / 1.0, rel=1e-9)


@pytest.mark.parametrize("engine", ENGINES)
def test_pulling_beyond_the_pull_out_limit_detaches_at_the_first_pulling_sample(engine):
    """With ``pull_out = 0.1`` N the grip lets go at the first sample that pulls more than 0.1 N, not earlier.

    Long before that sample the grip pushes beyond 0.1 N (up to ~0.87 N): a
    check on ``|F_n|`` or on the wrong sign would detach there. At the
    detaching sample the logged normal reaction is negative and beyond the
    limit; the reason names the pull-out force and the limit.
    """
    free = _free(engine)
    Fn = free.series.reaction_rigid[:, 1]
    k = int(np.flatnonzero(-Fn > 0.1)[0])
    assert np.any(Fn[:k] > 0.1)  # pushes beyond the number before
    res = _phase(_robot(), engine, settings=SimSettings(grip_limits=GripLimits(pull_out=0.1)))
    assert res.outcome == Outcome.DETACHED
    assert len(res.series) == k + 1
    F_last = res.series.reaction_rigid[-1]
    assert F_last[1] < -0.1
    assert np.all(-res.series.reaction_rigid[:-1, 1] <= 0.1)
    assert res.reason.startswith(f"pull-out force {-F_last[1]:.4g} N beyond the grip's 0.1 N at t = ")
    assert res.reason.endswith(f"t = {free.series.t[k]:.3f} s")
    assert res.info["min_grip_margin"] == pytest.approx(1.0 - (-F_last[1]) / 0.1, rel=1e-9)
    _assert_prefix_equal(res, free)


# ------------------------------------------------------------------ 3-4. studies

TINY = WalkConfig(cycles=1, step_time=1.0, settle_time=0.5).with_control(axis="normal")
TANGENTIAL_LIMIT = 0.3  # N; peaks of seed 0's first runs (spring grip): 0.230, 0.287, 0.352, 0.314


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_study_counts_detached_runs(tmp_path):
    """A study whose grip limit some runs exceed counts them as ``detached``, in memory, summary.json and runs.csv.

    Which runs must detach comes from the same study without a limit: run i
    detaches iff its peak spring tangential force exceeds the limit (the
    limit check does not change the motion); those that do not are the
    unlimited rows, unchanged. Counts sum to the number of runs.
    Catches: detached runs dropped from ``outcomes()`` / the summary, a
    limit not passed from ``[grip]`` to the runs, a wrong count on disk.
    """
    runs = 4
    free = run_study(TINY, runs=runs, seed=0, workers=0, progress=False)
    peaks = [r["peak_spring_tangential"] for r in free.rows]
    expect = ["detached" if p > TANGENTIAL_LIMIT else "completed" for p in peaks]
    assert all(r["outcome"] == "completed" for r in free.rows)
    assert 0 < expect.count("detached") < runs  # some runs detach and others do not
    cfg = TINY.replace(grip=GripConfig(model="spring", tangential_limit=TANGENTIAL_LIMIT))
    out = tmp_path / "s"
    res = run_study(cfg, runs=runs, seed=0, out=out, workers=0, progress=False)
    assert [r["outcome"] for r in res.rows] == expect
    for row, free_row, e in zip(res.rows, free.rows, expect):
        if e == "completed":
            assert row == free_row
        else:
            assert "tangential reaction" in row["reason"] and f"the grip's {TANGENTIAL_LIMIT:.4g} N" in row["reason"]
            assert row["peak_spring_tangential"] > TANGENTIAL_LIMIT
    n_det = expect.count("detached")
    counts = {"completed": runs - n_det, "diverged": 0, "target_not_reached": 0, "detached": n_det}
    assert res.outcomes() == counts
    summary = res.summary()
    assert summary["outcomes"] == counts and sum(summary["outcomes"].values()) == summary["runs"] == runs
    on_disk = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert on_disk["outcomes"] == counts and on_disk["runs"] == runs
    table = _read_csv(out / "runs.csv")
    assert [r["outcome"] for r in table] == expect
    assert [int(r["run"]) for r in table] == list(range(runs))


def _age(paths):
    """Set the files' times to an hour ago; return (mtime_ns, bytes) to compare with later."""
    state = {}
    for p in paths:
        st = p.stat()
        os.utime(p, ns=(st.st_atime_ns - 3600 * 10**9, st.st_mtime_ns - 3600 * 10**9))
        state[p.name] = (p.stat().st_mtime_ns, p.read_bytes())
    return state


def test_resume_fills_a_gap_and_leaves_finished_runs_untouched(tmp_path, monkeypatch):
    """Runs 0 and 2 finished, run 1 missing: resuming computes run 1 only, and the table equals an uninterrupted study.

    The files of runs 0 and 2 keep their bytes and modification times; the
    rows, ``runs.csv`` and the outcome counts equal those of the same study
    run in one go into another folder.
    Catches: resuming from the first missing run onwards, recomputing
    everything, rewriting loaded runs, rows out of order.
    """
    whole = run_study(TINY, runs=3, seed=5, out=tmp_path / "whole", workers=0, progress=False)
    out = tmp_path / "s"
    run_study(TINY, runs=3, seed=5, out=out, workers=0, progress=False)
    (out / "runs" / "run_0001.json").unlink()
    before = _age([out / "runs" / "run_0000.json", out / "runs" / "run_0002.json"])
    computed = count_computed_runs(monkeypatch)
    res = run_study(TINY, runs=3, seed=5, out=out, workers=0, progress=False)
    assert computed == [1] and res.computed == 1
    for name, (mtime, blob) in before.items():
        p = out / "runs" / name
        assert p.stat().st_mtime_ns == mtime and p.read_bytes() == blob
    assert res.rows == whole.rows
    assert (out / "runs.csv").read_bytes() == (tmp_path / "whole" / "runs.csv").read_bytes()
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["computed_this_call"] == 1 and summary["outcomes"] == whole.outcomes()
    rec = json.loads((out / "runs" / "run_0001.json").read_text(encoding="utf-8"))
    assert rec["run"] == 1 and rec["row"] == whole.rows[1] and rec["study_key"] == summary["study_key"]


@pytest.mark.parametrize("bad", ["torn", "other-key", "renamed"])
def test_resume_recomputes_a_torn_or_foreign_run_file(tmp_path, monkeypatch, bad):
    """A run file that is not valid JSON, holds another study's key or another run, is recomputed and replaced.

    The foreign file carries a bogus row that must not reach the table; the
    other runs are loaded, not recomputed.
    Catches: a crash on a torn file, reuse of a row whose study_key differs.
    """
    out = tmp_path / "s"
    first = run_study(TINY, runs=3, seed=5, out=out, workers=0, progress=False)
    path = out / "runs" / "run_0001.json"
    if bad == "torn":
        path.write_text(path.read_text(encoding="utf-8")[:25], encoding="utf-8")
        with pytest.raises(json.JSONDecodeError):
            json.loads(path.read_text(encoding="utf-8"))
    elif bad == "renamed":  # run 0's record copied under run 1's name
        path.write_text((out / "runs" / "run_0000.json").read_text(encoding="utf-8"), encoding="utf-8")
    else:
        bogus = dict(first.rows[1], outcome="diverged", reason="from another study")
        path.write_text(json.dumps({"study_key": "0123456789abcdef", "run": 1, "row": bogus}), encoding="utf-8")
    computed = count_computed_runs(monkeypatch)
    res = run_study(TINY, runs=3, seed=5, out=out, workers=0, progress=False)
    assert computed == [1] and res.computed == 1
    assert res.rows == first.rows
    rec = json.loads(path.read_text(encoding="utf-8"))
    assert rec["study_key"] == study.study_key(TINY, 5) and rec["row"] == first.rows[1]


# ------------------------------------------------------------------ 5. seed streams


def _head(rng, k=8):
    return rng.random(k)


def test_terrain_streams_of_different_runs_differ():
    """Streams of different (seed, run) pairs differ; the same pair repeats exactly.

    In particular (s, r) vs (s + 1, r - 1) (equal under a ``[seed + run]``
    bug), (s, r) vs (r, s) (equal under a sorted or summed key), and
    neighbouring runs.
    """
    for s, r in [(0, 3), (3, 5), (7, 1), (10, 11)]:
        ref = _head(terrain_rng(s, r))
        np.testing.assert_array_equal(ref, _head(terrain_rng(s, r)))
        assert not np.array_equal(ref, _head(terrain_rng(s + 1, r - 1))), (s, r)
        assert not np.array_equal(ref, _head(terrain_rng(r, s))), (s, r)
        assert not np.array_equal(ref, _head(terrain_rng(s, r + 1))), (s, r)
        assert not np.array_equal(ref, _head(terrain_rng(s + 1, r))), (s, r)


def test_single_walk_walks_the_terrain_of_run_zero():
    """A single walk (``run=None``) of seed s walks run 0's terrain of the study with seed s, by design.

    numpy's ``SeedSequence`` pads its entropy with zeros, so ``[s]`` and
    ``[s, 0]`` are the same key (documented in :func:`terrain_rng`): ``walk
    --seed s`` reproduces run 0 of ``montecarlo --seed s`` and its figures.
    Every other run differs from the single walk.
    """
    for s in (0, 1, 5):
        np.testing.assert_array_equal(_head(terrain_rng(s)), _head(terrain_rng(s, 0)))
        assert not np.array_equal(_head(terrain_rng(s)), _head(terrain_rng(s, 1))), s



def test_terrain_stream_is_pinned():
    """Pins numpy's ``SeedSequence([seed, run])`` stream so that published studies stay reproducible.

    The first number of ``terrain_rng(0, 3)`` and the first vertices of
    ``generate_terrain(TerrainParams(), terrain_rng(0, 3))`` were computed
    once (numpy 2.4, PCG64) and pasted here; also the definition,
    ``Generator(PCG64(SeedSequence([0, 3])))``, gives the same stream.
    A change of the key (order, extra words, another bit generator) or of
    the terrain's draw order changes these.
    """
    assert terrain_rng(0, 3).random() == 0.8949727407898387
    by_definition = np.random.Generator(np.random.PCG64(np.random.SeedSequence([0, 3])))
    np.testing.assert_array_equal(_head(terrain_rng(0, 3)), _head(by_definition))
    terrain = generate_terrain(TerrainParams(), terrain_rng(0, 3))
    np.testing.assert_array_equal(terrain.xs[:4], [-0.3, -0.291, -0.29, -0.28099999999999997])
    np.testing.assert_array_equal(
        terrain.ys[:4], [-0.0019752086875463076, 0.0019752086875463076, -0.0028178150266462186, 0.0007500561005382861])


# ------------------------------------------------------------------ 6. H* and c* (eqs. 3-4)

DYN_CASES = [(name, root) for name in ("air-floating", "planar-6dof") for root in ("a", "b")]


@pytest.mark.parametrize("name, root", DYN_CASES)
def test_generalised_inertia_is_the_schur_complement(name, root, rng):
    """``H_star()`` is the inverse of the lower-right (n, n) block of ``inv(H)`` (Schur complement identity).

    For a free-floating chain (real gripper inertia, so the coupling with the
    root matters: H* differs from H_m by far more than the tolerance) at
    random states. Catches a wrong sign, transpose or block in eq. 3.
    """
    chain = dyn.build_chain(preset(name), root=root, gripping=False)
    data = chain.create_data()
    for _ in range(5):
        q = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi, 1 + chain.n)])
        terms = dyn.compute_terms(chain, data, q, np.zeros(chain.nv))
        expect = np.linalg.inv(np.linalg.inv(terms.H)[NX:, NX:])
        H_star = terms.H_star()
        scale = np.abs(terms.H_m).max()
        assert np.abs(H_star - terms.H_m).max() > 1e-3 * scale  # the test can tell H* from H_m
        np.testing.assert_allclose(H_star, expect, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(H_star, H_star.T, rtol=0, atol=1e-14 * scale)


@pytest.mark.parametrize("name, root", DYN_CASES)
def test_generalised_torque_equation_holds_on_a_floating_chain(name, root, rng):
    """``tau = H* phidd + c*`` (eq. 2 with F_s = 0) for the phidd that ABA gives a free-floating chain under tau.

    ``dynamics.forward_dynamics`` (Pinocchio's ABA, another algorithm than
    the CRBA/RNEA terms) gives the accelerations for random states, rates and
    torques; H* and c* must reproduce the torques. c* differs from c_m there
    (checked), so a wrong eq. 4 fails. Catches a wrong sign, block or a
    missing coupling term in c*.
    """
    chain = dyn.build_chain(preset(name), root=root, gripping=False)
    data = chain.create_data()
    for _ in range(5):
        q = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-np.pi, np.pi, 1 + chain.n)])
        v = rng.uniform(-1.0, 1.0, chain.nv)
        tau = rng.uniform(-1.0, 1.0, chain.n)
        terms = dyn.compute_terms(chain, data, q, v)
        phidd = dyn.forward_dynamics(chain, data, q, v, tau)[NX:]
        c_star = terms.c_star()
        assert np.abs(c_star - terms.c_m).max() > 1e-3 * np.abs(terms.c_m).max()
        np.testing.assert_allclose(terms.H_star() @ phidd + c_star, tau, rtol=0, atol=1e-10)
        # with zero rates c* vanishes (no gravity): tau = H* phidd alone
        terms0 = dyn.compute_terms(chain, data, q, np.zeros(chain.nv))
        np.testing.assert_allclose(terms0.c_star(), 0.0, atol=1e-14)
