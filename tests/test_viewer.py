"""``animation.html``: the interactive MeshCat animation of a walk or an experiment, planar or spatial.

The page must open offline (no ``src``/``href`` to the network, meshcat's viewer script inline) and hold the
scene as meshcat commands (base64 msgpack). They are decoded here, as the viewer does, and the animation is
checked against the run: one key per frame, at the frames' simulated times, the first frame the run's first
sample and the last its last; each grip point's and joint's sphere is where the run's own kinematics put it
(``plotting.walk_chain_and_q`` with ``dynamics.body_positions`` for the planar walk, ``spatial_walk_pose`` for
the spatial one) to 1e-9 m; a link never turns over between frames, across a change of support included.
"""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest
import umsgpack

from reactionless import dynamics as dyn
from reactionless import plotting, viewer
from reactionless.experiment import ExperimentConfig, run_experiment
from reactionless.gait import WalkConfig, walk
from reactionless.spatial_experiment import SpatialExperimentConfig, run_spatial_experiment
from reactionless.spatial_walk import SpatialWalkConfig, spatial_walk

NODE = "/meshcat/" + viewer.ROOT_NODE + "/visuals/"


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.scripts = [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.refs += [(tag, k, a[k]) for k in ("src", "href") if k in a]
        if tag == "script":
            self.scripts.append(a)


def read_scene(path):
    """The page's meshcat commands, decoded; and the animation: node path -> {track: (times, values)}."""
    text = path.read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(text)
    assert parser.refs == []  # nothing loaded from anywhere: no src, no href at all
    assert not any("src" in s for s in parser.scripts)
    assert viewer._viewer_script() in text and "MeshCat.Viewer(" in text  # meshcat's viewer, inline
    blob = re.search(r'<script type="application/json" id="meshcat-commands">(.*?)</script>', text, re.S).group(1)
    commands = [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(blob)]
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    tracks = {}
    for a in animations[0]["animations"]:
        tracks[a["path"]] = {t["name"]: (np.array([k["time"] for k in t["keys"]]),
                                         np.array([k["value"] for k in t["keys"]])) for t in a["clip"]["tracks"]}
    return commands, tracks


def _check_tracks(tracks, times):
    for node, t in tracks.items():
        assert set(t) == {".position", ".quaternion"}
        for key_times, values in t.values():
            assert np.array_equal(key_times, times - times[0])  # one key per frame, in simulated seconds
        q = t[".quaternion"][1]
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        if "/link_" in node or "/body_" in node:  # no link turns over from one frame to the next
            turn = 2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0))
            assert np.max(turn, initial=0.0) < 0.6, node


@pytest.fixture(scope="module")
def planar_walk():
    res = walk(WalkConfig(cycles=1, step_time=2.0, settle_time=1.0).with_control(axis="normal"))
    assert res.outcome.value == "completed" and len(res.steps) == 2
    return res


@pytest.fixture(scope="module")
def spatial():
    res = spatial_walk(SpatialWalkConfig(cycles=1, step_time=2.0, settle_time=0.5))
    assert len([p for p in res.phases if len(p.series)]) == 2
    return res


def test_planar_walk_animation(planar_walk, tmp_path):
    path = viewer.write_animation(planar_walk, tmp_path / "animation.html")
    assert path == tmp_path / "animation.html" and path.stat().st_size < 4e6
    commands, tracks = read_scene(path)
    kind, models, frames, times = viewer.walk_frames(planar_walk)
    assert kind == "planar" and set(models) == {"a", "b"} and 10 < len(frames) <= 400
    s = planar_walk.series
    assert times[0] == s.t[0] and times[-1] == s.t[-1]
    _check_tracks(tracks, times)
    robot = planar_walk.config.robot
    names = {n[len(NODE):] for n in tracks}
    n_joints = planar_walk.chains["a"].n
    assert {"grip_a", "grip_b"} <= names and sum(n.startswith("joint_") for n in names) == n_joints
    for j, i in ((0, 0), (-1, len(s) - 1)):  # first and last frame: the run's first and last sample
        chain, q = plotting.walk_chain_and_q(planar_walk, i)
        pts = dyn.body_positions(chain, chain.create_data(), q)  # grip, joints, idling tip (the plane's x, y)
        pos = {n: tracks[NODE + n][".position"][1][j] for n in names}
        assert np.allclose(pos[f"grip_{chain.root}"], [*pts[0], 0.0], atol=1e-9, rtol=0)
        assert np.allclose(pos[f"grip_{chain.idle}"], [*pts[-1], 0.0], atol=1e-9, rtol=0)
        joints = np.array(sorted(tuple(v) for n, v in pos.items() if n.startswith("joint_")))
        expect = np.array(sorted((x, y, 0.0) for x, y in pts[1:-1]))
        assert np.allclose(joints, expect, atol=1e-9, rtol=0)
    # the support changed once: both chains drew frames
    assert {key for key, _ in frames} == {"a", "b"} and robot in path.read_text()
    # the scene: the robot's shapes, the terrain, the swings' tip paths
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {NODE.rstrip("/") + "/" + n for n in names} <= objects
    assert "/meshcat/terrain" in objects and sum(p.startswith("/meshcat/tip_paths/") for p in objects) == 2


def test_spatial_walk_animation(spatial, tmp_path):
    path = viewer.write_animation(spatial, tmp_path / "animation.html")
    commands, tracks = read_scene(path)
    kind, models, frames, times = viewer.walk_frames(spatial)
    assert kind == "spatial" and set(models) == {0, 1}
    _check_tracks(tracks, times)
    tree = spatial.tree
    names = {n[len(NODE):] for n in tracks}
    assert {f"grip_{g}" for g in tree.gripper_names} | {f"joint_{j.name}" for j in tree.joints} <= names
    last = len(spatial.phases) - 1
    for j, (k, i) in ((0, (0, 0)), (-1, (last, len(spatial.phases[last].series) - 1))):
        segments, grips = plotting.spatial_walk_pose(spatial, k, i)
        for g, p in grips.items():
            assert np.allclose(tracks[NODE + f"grip_{g}"][".position"][1][j], p, atol=1e-9, rtol=0)
        for m, joint in enumerate(tree.joints):  # segment m runs from joint m's parent body to its child
            assert np.allclose(tracks[NODE + f"joint_{joint.name}"][".position"][1][j], segments[m][1],
                               atol=1e-9, rtol=0)
    assert len(times) == len(tracks[NODE + "grip_a"][".position"][0])


def test_frames_are_capped_and_keep_both_ends(planar_walk):
    _, _, frames, times = viewer.walk_frames(planar_walk, max_frames=7)
    s = planar_walk.series
    assert len(frames) == len(times) == 7 and times[0] == s.t[0] and times[-1] == s.t[-1]
    assert np.all(np.diff(times) > 0)
    _, _, frames, times = viewer.walk_frames(planar_walk, fps=20, speed=5)
    assert np.allclose(np.diff(times)[:-1], 0.25, atol=2e-3)  # 5x real time at 20 frames per second


@pytest.mark.parametrize("which", ["planar", "spatial-dual-arm", "quadruped-hubrobo"])
def test_experiment_animation(which, tmp_path):
    if which == "planar":
        res = run_experiment(ExperimentConfig(control_time=2.0, measure_time=2.5))
        tip_positions, tip = res.series.x_h[:, :2], "b"
        tip_positions = np.column_stack([tip_positions, np.zeros(len(tip_positions))])
    else:
        res = run_spatial_experiment(SpatialExperimentConfig(robot=which, control_time=2.0, measure_time=2.5,
                                                             target_offset=(0.02, 0.01, 0.0)))
        tip_positions = res.series.tip_position
        tip = res.config.tip or next(g for g in res.tree.gripper_names if g != res.config.support)
    path = viewer.write_animation(res, tmp_path / "animation.html")
    _, tracks = read_scene(path)
    _, _, frames, times = viewer.walk_frames(res)
    _check_tracks(tracks, times)
    positions = tracks[NODE + f"grip_{tip}"][".position"][1]
    assert np.allclose(positions[[0, -1]], tip_positions[[0, -1]], atol=1e-9, rtol=0)


def test_cli_writes_the_animation_unless_no_figures(tmp_path):
    from reactionless.cli import main

    config = tmp_path / "short.toml"
    config.write_text("control_time = 1.0\nmeasure_time = 1.2\n")
    assert main(["experiment", "--config", str(config), "--out", str(tmp_path / "a")]) == 0
    read_scene(tmp_path / "a" / "animation.html")
    assert main(["experiment", "--config", str(config), "--out", str(tmp_path / "b"), "--no-figures"]) == 0
    assert not (tmp_path / "b" / "animation.html").exists()


def test_a_run_with_no_sample_has_no_animation(spatial, tmp_path):
    import dataclasses

    empty = dataclasses.replace(spatial, steps=[], phases=[], models=[])
    assert viewer.write_animation(empty, tmp_path / "animation.html") is None
    assert not (tmp_path / "animation.html").exists()
