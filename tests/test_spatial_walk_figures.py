"""A spatial walk's figures and animation (:func:`reactionless.plotting.spatial_walk_figures`,
:func:`~reactionless.plotting.spatial_walk_animation`), on the short walk of ``test_spatial_walk``.

Checked: the files are written, and only into the output folder, as valid PNGs and a GIF of several frames;
the robot is drawn where the walk put it (each phase's supporting grip point where that gripper took hold,
the drawn tip where the log has it, each step starting where the previous one ended); a walk with no step
still draws its terrain and has no animation; ``--no-figures`` and the Monte Carlo study write none.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from PIL import Image
from test_spatial_walk import SEED, SHORT

from reactionless import plotting
from reactionless.spatial_walk import spatial_walk

FIGURES = {"motion_3d.png", "reactions.png", "manipulability.png"}


@pytest.fixture(scope="module")
def walk():
    result = spatial_walk(SHORT, seed=SEED)
    assert result.record()["outcome"] == "completed" and len(result.phases) == 2
    return result


def test_figures_and_animation_are_written_into_out_dir_only(walk, tmp_path, monkeypatch):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    out = walk.write(tmp_path / "out")
    assert {p.name for p in out.iterdir()} == FIGURES | {"walk.gif", "summary.json", "timeseries.parquet"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cwd", "out"] and not any(cwd.iterdir())
    for name in FIGURES:
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.width >= 600 and im.height >= 300
            im.verify()
    with Image.open(out / "walk.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames > 1 and gif.width >= 400
        for j in range(gif.n_frames):
            gif.seek(j)
            gif.load()


@pytest.fixture(scope="module")
def spring_walk():
    result = spatial_walk(SHORT.replace(grip=dataclasses.replace(SHORT.grip, model="spring")), seed=SEED)
    assert result.record()["outcome"] == "completed" and len(result.phases) == 2
    assert np.max(np.abs(result.phases[0].series.x_s[-1][:3])) > 1e-7  # the spring is deflected at the swap
    return result


@pytest.mark.parametrize("which", ["walk", "spring_walk"])
def test_the_robot_is_drawn_where_the_walk_put_it(which, request):
    """World placement: phase k's model is rooted at its support's grip pose, so [x_s, phi] give world points.

    The support's grip point must be where that gripper took hold: the terrain's grip point at ``start_x`` for
    the first step, where the previous step's tip arrived for the others (1e-9 m; both come from the same
    kinematics, so they agree to rounding). The robot at a step's last sample and at the next step's first is
    the same physical state (the joint angles carry over, the new root sits where the tip was) computed from
    the other end of the tree: about ten rigid transforms of at most 0.1 m, so rounding of order 1e-15 m;
    1e-12 m leaves three orders of margin, while a misplaced phase would be off by centimetres (the stride).
    On the spring-damper grip, the next gripper takes hold where the tip is, its support's spring deflected
    (about 10 um here, far above the tolerance).
    """
    walk = request.getfixturevalue(which)
    terrain, cfg = walk.terrain, walk.config
    for k, (step, phase) in enumerate(zip(walk.steps, walk.phases)):
        s = phase.series
        _, grips = plotting.spatial_walk_pose(walk, k, 0)
        held = (terrain.point(*terrain.grip_point(cfg.start_x, 0.0)) if k == 0
                else walk.phases[k - 1].series.tip_position[-1])
        assert np.linalg.norm(grips[step["support"]] - held) < 1e-9
        for i in np.linspace(0, len(s) - 1, 7).astype(int):  # the drawn tip is the logged tip
            assert np.linalg.norm(plotting.spatial_walk_pose(walk, k, i)[1][step["tip"]] - s.tip_position[i]) < 1e-9
        if k + 1 < len(walk.phases):
            end = np.array(plotting.spatial_walk_pose(walk, k, len(s) - 1)[0])
            start = np.array(plotting.spatial_walk_pose(walk, k + 1, 0)[0])
            assert end.shape == start.shape and np.max(np.abs(end - start)) < 1e-12
    stride = np.linalg.norm(walk.phases[1].series.tip_position[-1] - walk.phases[1].series.tip_position[0])
    assert stride > 0.03  # the check above is not trivially met: the robot moved


def test_a_walk_with_no_step_draws_its_terrain_and_has_no_animation(walk, tmp_path):
    empty = dataclasses.replace(walk, steps=[], phases=[], models=[])
    assert [p.name for p in plotting.spatial_walk_figures(empty, tmp_path)] == ["motion_3d.png"]
    assert plotting.spatial_walk_animation(empty, tmp_path / "walk.gif") is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion_3d.png"]


def test_no_figures_flag_and_studies_write_no_figures(tmp_path, capsys):
    from reactionless.cli import main
    from reactionless.study import run_study

    config = tmp_path / "short.toml"
    config.write_text("step_time = 2.0\nsettle_time = 0.5\n")
    out = tmp_path / "walk"
    assert main(["walk", "--robot", "spatial-dual-arm", "--seed", str(SEED), "--cycles", "1", "--config",
                 str(config), "--out", str(out), "--no-figures"]) == 0
    assert capsys.readouterr().out.endswith("summary.json, timeseries.parquet\n")
    assert {p.name for p in out.iterdir()} == {"summary.json", "timeseries.parquet"}
    cfg = SHORT.replace(step_time=2.0, settle_time=0.5)
    run_study(cfg, runs=1, seed=0, out=tmp_path / "study", workers=0, progress=False)
    assert not [p for p in (tmp_path / "study").rglob("*") if p.suffix in (".png", ".gif")]
