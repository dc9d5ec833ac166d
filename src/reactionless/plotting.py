"""Figures (matplotlib). Compute modules never import this one.

Every ``plot_*`` function takes ``ax=`` (a new figure when None) and returns
the axes it drew on. ``experiment_figures`` writes the experiment's PNGs; ``walk_figures``/``spatial_walk_figures`` and
``walk_animation``/``spatial_walk_animation`` a walk's PNGs and GIF.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import dynamics as dyn

__all__ = [
    "plot_robot",
    "plot_motion_sequence",
    "plot_reactions",
    "plot_tip_path",
    "plot_posture",
    "plot_manipulability",
    "plot_surface",
    "experiment_figures",
    "plot_spatial_motion",
    "plot_spatial_reactions",
    "spatial_experiment_figures",
    "spatial_walk_pose",
    "walk_chain_and_q",
    "plot_spatial_walk",
    "spatial_walk_figures",
    "spatial_walk_animation",
    "study_runs",
    "plot_flexible_sweep",
    "plot_flexible_reactions",
    "plot_speed",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _axes(ax, **kw):
    if ax is None:
        plt = _plt()
        _, ax = plt.subplots(**kw)
    return ax


def plot_robot(chain: dyn.ChainModel, q: np.ndarray, *, ax=None, color="C0", alpha=1.0, lw=2.0, data=None):
    """Draw the chain at configuration ``q`` as a stick figure (grip point marked)."""
    ax = _axes(ax)
    data = data or chain.create_data()
    pts = dyn.body_positions(chain, data, q)
    ax.plot(pts[:, 0], pts[:, 1], "-", color=color, alpha=alpha, lw=lw)
    ax.plot(pts[1:-1, 0], pts[1:-1, 1], "o", color=color, alpha=alpha, ms=3)
    ax.plot(pts[0, 0], pts[0, 1], "s", color="k", alpha=alpha, ms=5)
    ax.plot(pts[-1, 0], pts[-1, 1], "^", color=color, alpha=alpha, ms=5)
    return ax


def plot_surface(surface, *, x_range=None, ax=None, color="0.4", label="surface"):
    """Draw a :class:`reactionless.surface.PolylineSurface` (filled below)."""
    ax = _axes(ax)
    xs, ys = np.asarray(surface.xs), np.asarray(surface.ys)
    if x_range is not None:
        lo, hi = x_range
        grid = np.concatenate([[lo], xs[(xs > lo) & (xs < hi)], [hi]])
        xs, ys = grid, surface.height(grid)
    ax.plot(xs, ys, "-", color=color, lw=1.0, label=label)
    ax.fill_between(xs, ys, np.min(ys) - 0.02, color=color, alpha=0.15, lw=0)
    return ax


def plot_motion_sequence(chain, series, *, frames: int = 7, ax=None, trajectory=None, surface=None, title=None):
    """Robot drawn at ``frames`` evenly spaced samples, early faint to late dark (paper Figs. 5, 8, 11)."""
    ax = _axes(ax, figsize=(6, 6))
    data = chain.create_data()
    idx = np.linspace(0, len(series) - 1, frames).round().astype(int)
    for k, i in enumerate(idx):
        plot_robot(chain, series.q[i], ax=ax, color=_plt().cm.viridis(k / max(frames - 1, 1)),
                   alpha=0.35 + 0.65 * k / max(frames - 1, 1), data=data)
    if trajectory is not None:
        pts = trajectory.ellipse.sample(200)
        ax.plot(pts[:, 0], pts[:, 1], "--", color="C3", lw=1.0, label="desired ellipse")
    if surface is not None:
        xmin, xmax = ax.get_xlim()
        plot_surface(surface, ax=ax, x_range=(xmin, xmax))
    ax.plot(series.x_h[:, 0], series.x_h[:, 1], "-", color="C1", lw=1.0, label="tip path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("I_x [m]")
    ax.set_ylabel("I_y [m]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"Motion sequence ({frames} frames, t = {series.t[0]:.0f} to {series.t[-1]:.0f} s)")
    if trajectory is not None:  # the swing is small beside the robot: zoom on it
        pts = trajectory.ellipse.sample(200)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.15 * max(hi - lo) + 1e-3
        inset = ax.inset_axes([0.03, 0.55, 0.33, 0.33])
        inset.plot(pts[:, 0], pts[:, 1], "--", color="C3", lw=1.0)
        inset.plot(series.x_h[:, 0], series.x_h[:, 1], "-", color="C1", lw=1.0)
        if surface is not None:
            plot_surface(surface, ax=inset, x_range=(lo[0] - pad, hi[0] + pad), label=None)
        inset.set_xlim(lo[0] - pad, hi[0] + pad)
        inset.set_ylim(lo[1] - pad, hi[1] + pad)
        inset.set_aspect("equal", adjustable="box")  # its limits are fixed: the box takes the aspect
        inset.tick_params(labelsize=6)
        inset.set_title("swing (zoom)", fontsize=7)
    return ax


def plot_reactions(series, *, ax=None, which: str = "rigid", title=None, label_prefix=""):
    """Reactions on the supporting gripper in the surface frame against time (paper Figs. 6, 9, 12)."""
    ax = _axes(ax, figsize=(7, 4))
    arr = series.reaction_rigid if which == "rigid" else series.reaction_spring
    names = ("tangential F_t [N]", "normal F_n [N]", "moment M [N m]")
    for i, name in enumerate(names):
        ax.plot(series.t, arr[:, i], lw=1.0, label=label_prefix + name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("reaction")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    kind = "rigid-grip reaction (inverse dynamics)" if which == "rigid" else "spring-damper force (eq. 24)"
    ax.set_title(title or f"Reaction on the supporting gripper: {kind}")
    return ax


def plot_tip_path(series, trajectory, *, ax=None, title=None):
    """Tip path over the desired ellipse (paper Fig. 7a)."""
    ax = _axes(ax, figsize=(5, 5))
    pts = trajectory.ellipse.sample(300)
    ax.plot(pts[:, 0], pts[:, 1], "--", color="C3", lw=1.5, label="desired ellipse arc")
    ax.plot(series.x_d[:, 0], series.x_d[:, 1], ":", color="C2", lw=1.0, label="desired x_d(t)")
    ax.plot(series.x_h[:, 0], series.x_h[:, 1], "-", color="C0", lw=1.2, label="tip x_h(t)")
    ax.plot(*series.x_h[0, :2], "o", color="k", label="start")
    ax.plot(*pts[-1], "x", color="C3", ms=8, label="target")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("I_x [m]")
    ax.set_ylabel("I_y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "Tip position")
    return ax


def plot_posture(series, *, ax=None, title=None):
    """Tip posture angle gamma and its desired value against time (paper Fig. 7b)."""
    ax = _axes(ax, figsize=(7, 3.5))
    ax.plot(series.t, np.degrees(series.x_d[:, 2]), "--", color="C3", label="desired")
    ax.plot(series.t, np.degrees(series.x_h[:, 2]), "-", color="C0", label="tip")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("tip posture gamma [deg]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "Tip posture")
    return ax


def plot_manipulability(series, *, ax=None, title=None):
    """Manipulability measures u, v, w against time (paper Figs. 10, 13), log scale."""
    ax = _axes(ax, figsize=(7, 3.5))
    for arr, name in ((series.u, "u (constraint)"), (series.v_m, "v (tip)"), (series.w, "w (algorithmic)")):
        ax.semilogy(series.t, np.maximum(arr, 1e-12), lw=1.0, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("manipulability")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "Manipulability measures")
    return ax


def _save(ax, path: Path) -> Path:
    fig = ax.figure
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def experiment_figures(result, out_dir) -> list[Path]:
    """Write the experiment's figures (paper Figs. 5-7, plus u, v, w) into ``out_dir``."""
    out = Path(out_dir)
    tag = "RNS" if result.reactionless else "no RNS"
    s = result.series
    paths = [
        _save(plot_motion_sequence(result.chain, s, trajectory=result.trajectory, surface=result.surface,
                                   title=f"Motion sequence, {tag}"), out / "motion_sequence.png"),
        _save(plot_reactions(s, title=f"Rigid-grip reaction on the supporting gripper, {tag}"), out / "reactions.png"),
        _save(plot_tip_path(s, result.trajectory, title=f"Tip position, {tag}"), out / "tip_path.png"),
        _save(plot_posture(s, title=f"Tip posture, {tag}"), out / "posture.png"),
        _save(plot_manipulability(s, title=f"Manipulability, {tag}"), out / "manipulability.png"),
    ]
    if result.config.grip.model == "spring":
        paths.append(_save(plot_reactions(s, which="spring", title=f"Spring-damper force, {tag}"),
                           out / "reactions_spring.png"))
    return paths


def walk_chain_and_q(result, i):
    """A planar walk's sample ``i``: the chain rooted at the arm that supports then, and its configuration
    ``q`` (world placements by forward kinematics of that chain)."""
    root = "a" if result.series.support[i] == 0 else "b"
    return result.chains[root], result.series.q[i]


def plot_walk_sequence(result, *, frames_per_step: int = 1, ax=None, title=None):
    """The robot at the start of every step and at the end, over the terrain (paper Figs. 8, 11)."""
    ax = _axes(ax, figsize=(10, 4))
    s = result.series
    starts = [int(np.flatnonzero(s.step == k)[0]) for k in np.unique(s.step)] + [len(s) - 1]
    datas = {}
    for j, i in enumerate(starts):
        chain, q = walk_chain_and_q(result, i)
        data = datas.setdefault(chain.root, chain.create_data())
        plot_robot(chain, q, ax=ax, color=_plt().cm.viridis(j / max(len(starts) - 1, 1)), data=data, lw=1.5)
    for j, k in enumerate(np.unique(s.step)):
        m = s.step == k
        ax.plot(s.x_h[m, 0], s.x_h[m, 1], "-", color="C1", lw=0.8, label="idling tip path" if j == 0 else None)
    ax.plot(s.p_base[:, 0], s.p_base[:, 1], "-", color="C3", lw=0.8, label="base centre")
    xmin, xmax = ax.get_xlim()
    plot_surface(result.terrain, ax=ax, x_range=(xmin, xmax))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.legend(loc="upper right", fontsize=8)
    rec = result.record()
    ax.set_title(title or f"Walk, axis {rec['axis']}, seed {result.seed}: {rec['outcome']} "
                          f"after {rec['steps_completed']} of {rec['steps_planned']} steps")
    return ax


def walk_figures(result, out_dir) -> list[Path]:
    """Write a walk's figures (paper Figs. 8-13 for one terrain)."""
    out = Path(out_dir)
    s = result.series
    axis = result.record()["axis"]
    paths = [_save(plot_walk_sequence(result), out / "motion_sequence.png")]
    if len(s):
        paths.append(_save(plot_reactions(s, which="spring", title=f"Spring-damper reaction (eq. 24), axis {axis}"),
                           out / "reactions.png"))
        paths.append(_save(plot_reactions(s, which="rigid", title=f"Rigid-grip reaction, axis {axis}"),
                           out / "reactions_rigid.png"))
        paths.append(_save(plot_manipulability(s, title=f"Manipulability, axis {axis}"), out / "manipulability.png"))
    ax = plot_surface(result.terrain, x_range=(float(result.terrain.xs[0]), float(result.terrain.xs[-1])))
    ax.set_title(f"Terrain, seed {result.seed}")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    paths.append(_save(ax, out / "terrain.png"))
    return paths


def _save_gif(frames, path, fps: float) -> Path:
    """Write RGB ``frames`` (Pillow images) as a looping GIF at ``fps``, every frame on the first one's palette.

    The palette is the first frame's median cut (256 colours); the others are mapped onto it without dithering.
    Pillow's default, a median cut of every frame, took about 40 ms a frame, most of a walk's GIF; these
    plots' colours (the terrain, the robot, text, the grid) are all in the first frame.
    """
    from PIL import Image

    palette = frames[0].quantize()
    frames = [palette] + [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames[1:]]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    return Path(path)


def walk_animation(result, path, *, fps: int = 15, speed: float = 8.0) -> Path | None:
    """An animated GIF of the walk (Pillow), ``speed`` times real time.

    The terrain, the axes and their labels are drawn once; each frame redraws only the robot and the title on
    that background (blitting) and hands the picture to Pillow, as matplotlib's ``PillowWriter`` would. A full
    redraw of every frame (matplotlib's animation writers) cost about 0.1 s a frame, 35 s for a 16-step walk.
    """
    plt = _plt()
    from PIL import Image

    s = result.series
    if len(s) < 2:
        return None
    dt_frame = speed / fps
    times = np.arange(s.t[0], s.t[-1], dt_frame)
    idx = np.searchsorted(s.t, times).clip(0, len(s) - 1)
    fig, ax = plt.subplots(figsize=(8, 3.5))
    pad = 0.08
    x_lo, x_hi = np.min(s.p_base[:, 0]) - 0.25, np.max(s.x_h[:, 0]) + pad
    plot_surface(result.terrain, ax=ax, x_range=(x_lo, x_hi))
    ax.set_xlim(x_lo, x_hi)
    ylo = float(np.min(result.terrain.height(np.linspace(x_lo, x_hi, 50)))) - 0.03
    ax.set_ylim(ylo, ylo + 0.28)
    ax.set_aspect("equal")
    (line,) = ax.plot([], [], "-o", color="C0", lw=2, ms=3, animated=True)
    title = ax.set_title("")
    title.set_animated(True)
    datas = {r: result.chains[r].create_data() for r in result.chains}
    canvas = fig.canvas
    canvas.draw()  # everything but the animated robot and title
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for i in idx:
        chain, q = walk_chain_and_q(result, i)
        pts = dyn.body_positions(chain, datas[chain.root], q)
        line.set_data(pts[:, 0], pts[:, 1])
        title.set_text(f"t = {s.t[i]:5.1f} s, step {s.step[i]}, w = {s.w[i]:.2e}")
        canvas.restore_region(background)
        ax.draw_artist(line)  # over everything, the axes' spines too (a full redraw drew them over the robot)
        ax.draw_artist(title)
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB"))
    plt.close(fig)
    return _save_gif(frames, path, fps)


def experiment_comparison(without, with_rns, path) -> Path:
    """Paper Fig. 6: reactions without (a) and with (b) reactionless control, same scale."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    plot_reactions(without.series, ax=axes[0], title="(a) without reactionless control")
    plot_reactions(with_rns.series, ax=axes[1], title="(b) with reactionless control")
    fig.suptitle("Rigid-grip reaction on the supporting gripper (surface frame; tangential = reactionless axis)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def study_outcomes(counts: dict, paper: dict, path) -> Path:
    """Bar chart of a study's outcome counts per axis, with the paper's divergence counts."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    axes_names = list(counts)
    cats = ("completed", "diverged", "target_not_reached")
    width = 0.2
    x = np.arange(len(axes_names))
    for j, cat in enumerate(cats):
        vals = [counts[a].get(cat, 0) for a in axes_names]
        bars = ax.bar(x + (j - 1) * width, vals, width, label=f"ours: {cat.replace('_', ' ')}")
        ax.bar_label(bars, fontsize=8)
    pv = [paper.get(a, {}).get("diverged", np.nan) for a in axes_names]
    bars = ax.bar(x + 2 * width, pv, width, color="0.6", hatch="//", label="paper: diverged")
    ax.bar_label(bars, fontsize=8)
    ax.set_xticks(x + 0.5 * width, [f"axis {a}" for a in axes_names])
    ax.set_ylabel("terrains")
    ax.legend(fontsize=8)
    ax.set_title("Outcomes of the rough-terrain study")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def controller_comparison(walks: dict, path, *, title: str = "") -> Path:
    """w, and the spring reaction along and across the axis, for several controllers on one terrain."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for k, (name, res) in enumerate(walks.items()):
        s = res.series
        if not len(s):
            continue
        color = f"C{k}"
        rec = res.record()
        label = f"{name}: {rec['outcome']} ({rec['steps_completed']}/{rec['steps_planned']} steps)"
        axes[0].semilogy(s.t, np.maximum(s.w, 1e-12), color=color, lw=0.9, label=label)
        along = 0 if rec["axis"] == "tangential" else 1
        axes[1].semilogy(s.t, np.maximum(np.abs(s.reaction_spring[:, along]), 1e-14), color=color, lw=0.8)
        axes[2].plot(s.t, s.reaction_spring[:, 1 - along], color=color, lw=0.8)
    axes[0].set_ylabel("w (algorithmic)")
    axes[0].legend(fontsize=7, loc="lower left")
    axes[1].set_ylabel("|spring reaction| along axis [N]")
    axes[2].set_ylabel("spring reaction across axis [N]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Controllers on one hard terrain ({title})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


# ---------------------------------------------------------------------------- spatial robots
def _tree_points(model, data, phi, x_s=None):
    """World positions at ``q = [x_s, phi]`` (``x_s`` zero when None): body frame origins (by body index) and
    grip points (by gripper name).

    A rooted model's root joint sits at its ``origin`` (the grip pose it holds at), so Pinocchio's placements
    at the phase's own coordinates are world placements.
    """
    import pinocchio as pin

    x_s = np.zeros(model.nx) if x_s is None else np.asarray(x_s, dtype=float)
    pin.framesForwardKinematics(model.model, data, model.to_pinocchio(np.concatenate([x_s, phi])))
    bodies = {b: data.oMf[f].translation.copy() for b, f in model.body_frames.items()}
    grips = {g: data.oMf[f].translation.copy() for g, f in model.grip_frames.items()}
    return bodies, grips


def _segments(tree, bodies, grips):
    """Line segments (pairs of points) from each body's joint to its children's joints and grip points."""
    return ([(bodies[j.parent], bodies[j.child]) for j in tree.joints]
            + [(bodies[g.body], grips[g.name]) for g in tree.grippers])


def _tree_segments(model, data, phi, x_s=None):
    """The robot's line segments at ``q = [x_s, phi]``, world positions (:func:`_tree_points`)."""
    return _segments(model.tree, *_tree_points(model, data, phi, x_s))


def _axes_3d(ax, figsize):
    if ax is None:
        fig = _plt().figure(figsize=figsize)
        ax = fig.add_subplot(projection="3d")
    return ax


def _finish_3d(ax, title, *, elev=20.0, azim=-60.0, box=None, zoom=1.0):
    """Labels, the view (from the front left, above the ground), equal aspect, ticks spaced by each axis' extent.

    ``box``: ``(lo, hi)`` corners (3,) of the region to show (default: the data's); ``zoom`` enlarges the box in
    the figure (mplot3d leaves a wide margin around a flat box)."""
    from matplotlib.ticker import FixedLocator, MaxNLocator

    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=elev, azim=azim)
    ax.set_proj_type("ortho")  # lengths along each axis to one scale, as the equal aspect means
    if box is not None:
        ax.set_xlim(box[0][0], box[1][0])
        ax.set_ylim(box[0][1], box[1][1])
        ax.set_zlim(box[0][2], box[1][2])
    ax.set_aspect("equal")
    if zoom != 1.0:
        ax.set_box_aspect(ax.get_box_aspect(), zoom=zoom)
    lims = (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())
    largest = max(abs(hi - lo) for lo, hi in lims)
    for axis, (lo, hi) in zip((ax.xaxis, ax.yaxis, ax.zaxis), lims):  # a short axis gets fewer ticks: no overlaps
        bins = round(5 * abs(hi - lo) / largest)
        if bins >= 2:
            axis.set_major_locator(MaxNLocator(bins, steps=[1, 2, 5, 10]))
        else:  # one tick, a round number near the middle
            ticks = [v for v in MaxNLocator(3).tick_values(lo, hi) if min(lo, hi) <= v <= max(lo, hi)]
            axis.set_major_locator(FixedLocator([min(ticks, key=lambda v: abs(v - 0.5 * (lo + hi)))] if ticks else []))
    ax.set_title(title)
    return ax


def plot_spatial_motion(result, *, frames: int = 5, ax=None, title=None):
    """3-D view: the robot at ``frames`` instants (light to dark), the desired and the actual tip path."""
    ax = _axes_3d(ax, (7, 6))
    s = result.series
    model = result.model
    data = model.create_data()
    for i, k in enumerate(np.linspace(0, len(s) - 1, frames).astype(int)):
        alpha = 0.25 + 0.75 * i / max(frames - 1, 1)
        for a, b in _tree_segments(model, data, s.phi[k], s.x_s[k]):
            ax.plot(*zip(a, b), color="C0", alpha=alpha, lw=2)
    ax.plot(*s.desired_position.T, "--", color="C1", lw=1, label="desired tip path")
    ax.plot(*s.tip_position.T, color="C3", lw=1.2, label="tip")
    ax.scatter(*model.origin.translation, color="k", marker="s", label="supporting grip")
    ax.legend(loc="upper left", fontsize=8)
    return _finish_3d(ax, title or "Motion")


def _plot_wrench(series, *, title):
    """A spatial series' rigid-grip reaction in the surface frame against time: forces (t1, t2, n), moments."""
    plt = _plt()
    fig, (af, am) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    s = series
    for k, name in enumerate(("t1", "t2", "n")):
        af.plot(s.t, s.reaction[:, k], lw=1.0, label=f"F_{name}")
        am.plot(s.t, s.reaction[:, 3 + k], lw=1.0, label=f"M_{name}")
    af.set_ylabel("force [N]")
    am.set_ylabel("moment [N m]")
    am.set_xlabel("t [s]")
    for ax in (af, am):
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    af.set_title(title)
    return af


def plot_spatial_reactions(result, *, title=None):
    """Reaction on the supporting gripper in the surface frame: forces (t1, t2, n) and moments, two panels."""
    return _plot_wrench(result.series, title=title or "Rigid-grip reaction, surface frame")


def spatial_experiment_figures(result, out_dir) -> list[Path]:
    """Write the spatial experiment's figures into ``out_dir``."""
    out = Path(out_dir)
    tag = f"{'RNS ' + str(result.config.control.axis) if result.reactionless else 'no RNS'}"
    s = result.series
    return [
        _save(plot_spatial_motion(result, title=f"{result.tree.name}: swing, {tag}"), out / "motion_3d.png"),
        _save(plot_spatial_reactions(result, title=f"Reaction on the supporting gripper, {tag}"), out / "reactions.png"),
        _save(plot_manipulability(s, title=f"Manipulability, {tag}"), out / "manipulability.png"),
    ]


# ---------------------------------------------------------------------------- spatial walks
def spatial_walk_pose(result, k: int, i: int, *, data=None):
    """The robot of a spatial walk's phase ``k`` at its sample ``i``, in the world: (segments, grip points).

    Phase ``k``'s model (``result.models[k]``) is rooted at its supporting gripper with its root joint at
    ``model.origin``, the grip pose where that gripper took hold; the sample's root coordinates ``x_s`` and
    joint angles ``phi`` then give world placements directly (:func:`_tree_points`). ``data``: the model's
    Pinocchio data, to reuse.
    """
    model, s = result.models[k], result.phases[k].series
    data = model.create_data() if data is None else data
    bodies, grips = _tree_points(model, data, s.phi[i], s.x_s[i])
    return _segments(model.tree, bodies, grips), grips


def _walk_series(result):
    """A spatial walk's phases end to end, as one series."""
    from dataclasses import fields

    from .records import SpatialSeries

    parts = [p.series for p in result.phases if len(p.series)]
    return SpatialSeries(**{f.name: np.concatenate([getattr(s, f.name) for s in parts]) for f in fields(SpatialSeries)})


def _walk_window(points, *, margin: float = 0.04):
    """The (x, y) ranges of terrain to draw: around ``points`` (N, 3), ``margin`` beyond, at least 0.1 m across y."""
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    half = max(0.5 * (hi[1] - lo[1]), 0.05)
    mid = 0.5 * (hi[1] + lo[1])
    return (float(lo[0]), float(hi[0])), (mid - half, mid + half)


def _plot_terrain_3d(ax, terrain, x_range, y_range):
    """The facet terrain over a window, under everything else drawn later: a surface through every facet's
    corners (the facets are planes, so it is exact on them), sand-coloured, each quad a little darker the
    farther its normal turns from the light (the steep gaps between facets darkest). Returns its z range."""

    def edges(starts, lo, hi):
        e = np.concatenate([starts, starts + terrain.size])
        return np.concatenate([[lo], np.sort(e[(e > lo) & (e < hi)]), [hi]])

    X, Y = np.meshgrid(edges(terrain.x0, *x_range), edges(terrain.y0, *y_range))
    Z = np.vectorize(terrain.height)(X, Y)
    P = np.stack([X, Y, Z], axis=-1)
    n = np.cross(P[1:, 1:] - P[:-1, :-1], P[1:, :-1] - P[:-1, 1:])
    n *= np.sign(n[..., 2:]) / np.linalg.norm(n, axis=-1, keepdims=True)
    light = np.array([-0.3, -0.5, 1.0]) / np.linalg.norm([-0.3, -0.5, 1.0])
    shade = 0.62 + 0.38 * np.clip(n @ light, 0.0, 1.0)
    colors = np.ones(X.shape + (4,))
    colors[:-1, :-1, :3] = shade[..., None] * np.array([0.93, 0.90, 0.84])
    ax.computed_zorder = False  # the terrain below, the robot and the paths drawn over it
    ax.plot_surface(X, Y, Z, rstride=1, cstride=1, facecolors=colors, linewidth=0, antialiased=False, shade=False,
                    zorder=0)
    return float(Z.min()), float(Z.max())


def _walk_scene(ax, result, points):
    """The terrain around ``points`` (N, 3) and the box (lo, hi) that holds both."""
    x_range, y_range = _walk_window(points)
    z_lo, z_hi = _plot_terrain_3d(ax, result.terrain, x_range, y_range)
    lo = np.array([x_range[0], y_range[0], min(z_lo, points[:, 2].min())])
    hi = np.array([x_range[1], y_range[1], max(z_hi, points[:, 2].max()) + 0.01])
    return lo, hi


def _walk_title(result) -> str:
    rec = result.record()
    return (f"{rec['robot']} walk, axis {rec['axis']}, seed {result.seed}: {rec['outcome'].replace('_', ' ')} "
            f"after {rec['steps_completed']} of {rec['steps_planned']} steps")


def plot_spatial_walk(result, *, ax=None, title=None):
    """3-D view of a spatial walk over its terrain: the robot at the start and end of every step (light to dark;
    a step ends where the next starts), each swing's tip path, the base's path, the grip points."""
    plt = _plt()
    ax = _axes_3d(ax, (10, 6.5))
    runs = [k for k, p in enumerate(result.phases) if len(p.series)]
    picks = [(k, 0) for k in runs] + [(runs[-1], len(result.phases[runs[-1]].series) - 1)] if runs else []
    datas = {k: result.models[k].create_data() for k in runs}
    poses = [spatial_walk_pose(result, k, i, data=datas[k]) for k, i in picks]
    points = [p for segs, _ in poses for seg in segs for p in seg]
    points += [p for k in runs for p in result.phases[k].series.tip_position]
    if not points:  # no step ran: the terrain at the start
        points = [result.terrain.point(result.config.start_x, 0.0)]
    box = _walk_scene(ax, result, np.array(points))
    for j, (segs, _) in enumerate(poses):
        color = plt.cm.Blues(0.3 + 0.7 * j / max(len(poses) - 1, 1))
        for m, (a, b) in enumerate(segs):
            ax.plot(*zip(a, b), color=color, lw=2, zorder=3,
                    label="robot at each step's start and end (light to dark)" if j == m == 0 else None)
    base = result.tree.bodies[0].name
    for n, k in enumerate(runs):
        s, model = result.phases[k].series, result.models[k]
        ax.plot(*s.tip_position.T, color="C1", lw=1.2, zorder=4, label="tip path of each swing" if n == 0 else None)
        idx = np.linspace(0, len(s) - 1, min(len(s), 60)).round().astype(int)
        path = np.array([_tree_points(model, datas[k], s.phi[i], s.x_s[i])[0][0] for i in idx])
        ax.plot(*path.T, color="C3", lw=1.2, zorder=4, label=f"{base} path" if n == 0 else None)
    # where a gripper held: the idling one at the start, each phase's support, the last completed step's arrival
    grips = np.array([result.phases[k].series.tip_position[0] for k in runs[:1]]
                     + [result.models[k].origin.translation for k in runs]
                     + [result.phases[k].series.tip_position[-1] for k in runs[-1:]
                        if result.steps[k]["outcome"] == "completed"])
    if len(grips):
        ax.scatter(*grips.T, color="k", marker="s", s=18, zorder=5, depthshade=False, label="grip points")
    failed = [st for st in result.steps if st["outcome"] != "completed" and "target" in st]
    if failed:
        ax.scatter(*np.array(failed[0]["target"]), color="C3", marker="x", s=40, zorder=5, depthshade=False,
                   label="target not reached")
    if runs:
        ax.legend(loc="upper right", fontsize=8)  # above the box's low right side, where nothing is drawn
    return _finish_3d(ax, title or _walk_title(result), elev=25.0, azim=-60.0, box=box, zoom=1.3)


def _mark_steps(ax, result, *, labels: bool = True):
    """A time axis' step boundaries (dotted) and, along its top, which gripper holds during each step."""
    mids, names = [], []
    for k, (step, phase) in enumerate(zip(result.steps, result.phases)):
        s = phase.series
        if not len(s):
            continue
        if k:
            ax.axvline(s.t[0], color="0.4", lw=0.8, ls=":")
        mids.append(0.5 * (s.t[0] + s.t[-1]))
        names.append(f"step {k + 1}: {step['support']} holds")
    if labels and mids:
        top = ax.secondary_xaxis("top")
        top.set_xticks(mids, names)
        top.tick_params(length=0, labelsize=7, labelcolor="0.3")
    return ax


def spatial_walk_figures(result, out_dir) -> list[Path]:
    """Write a spatial walk's figures into ``out_dir``: the 3-D view of the walk, the reaction on the supporting
    gripper (surface frame) and u, v, w over the whole walk, step boundaries marked."""
    out = Path(out_dir)
    tag = f"axis {result.config.control.axis}, seed {result.seed}"
    paths = [_save(plot_spatial_walk(result), out / "motion_3d.png")]
    if any(len(p.series) for p in result.phases):
        s = _walk_series(result)
        af = _plot_wrench(s, title=f"Rigid-grip reaction on the supporting gripper (its surface frame), {tag}")
        for j, ax in enumerate(af.figure.axes):
            _mark_steps(ax, result, labels=j == 0)
        paths.append(_save(af, out / "reactions.png"))
        ax = _mark_steps(plot_manipulability(s, title=f"Manipulability, {tag}"), result)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)  # the walk's u, v, w fill the axes
        paths.append(_save(ax, out / "manipulability.png"))
    return paths


def spatial_walk_animation(result, path, *, fps: int = 8, speed: float = 8.0, max_frames: int = 60) -> Path | None:
    """An animated GIF of a spatial walk in 3-D (Pillow), ``speed`` times real time; at most ``max_frames``
    frames (a longer walk plays faster), the last one the walk's end.

    Each frame is drawn once and handed to Pillow as it is (matplotlib's animation writers draw a 3-D frame
    two or three times, which made this GIF cost about three times as much).
    """
    plt = _plt()
    from PIL import Image

    runs = [k for k, p in enumerate(result.phases) if len(p.series)]
    t = np.concatenate([result.phases[k].series.t for k in runs]) if runs else np.zeros(0)
    if len(t) < 2:
        return None
    phase = np.concatenate([np.full(len(result.phases[k].series), k) for k in runs])
    sample = np.concatenate([np.arange(len(result.phases[k].series)) for k in runs])
    times = np.arange(t[0], t[-1], speed / fps)
    if len(times) >= max_frames:
        times = np.linspace(t[0], t[-1], max_frames - 1, endpoint=False)
    idx = np.append(np.searchsorted(t, times).clip(0, len(t) - 1), len(t) - 1)
    datas = {k: result.models[k].create_data() for k in runs}
    poses = [spatial_walk_pose(result, phase[j], sample[j], data=datas[phase[j]]) for j in idx]
    points = np.array([p for segs, _ in poses for seg in segs for p in seg])
    fig = plt.figure(figsize=(7, 4.5), dpi=80)
    ax = fig.add_subplot(projection="3d")
    box = _walk_scene(ax, result, points)
    for k in runs:
        ax.plot(*result.phases[k].series.tip_position.T, color="C1", lw=0.8, alpha=0.6, zorder=2)
    (robot,) = ax.plot([], [], [], "-", color="C0", lw=2, zorder=3)
    (grip,) = ax.plot([], [], [], "s", color="k", ms=5, zorder=4)
    label = fig.text(0.5, 0.97, "", ha="center", va="top", fontsize=9)
    _finish_3d(ax, "", elev=25.0, azim=-60.0, box=box, zoom=1.2)
    fig.subplots_adjust(left=0, right=0.97, bottom=0.02, top=1)
    frames = []
    for j, (segs, grips) in enumerate(poses):
        k, i = phase[idx[j]], sample[idx[j]]
        robot.set_data_3d(*np.concatenate([np.vstack([a, b, np.full(3, np.nan)]) for a, b in segs]).T)
        support = result.steps[k]["support"]
        grip.set_data_3d(*np.array([grips[support]]).T)
        s = result.phases[k].series
        end = f"; {result.outcome.value.replace('_', ' ')}" if j == len(poses) - 1 else ""
        label.set_text(f"{result.tree.name}, t = {s.t[i]:5.1f} s: step {k + 1}, {support} holds, "
                       f"w = {s.w[i]:.2e}{end}")
        fig.canvas.draw()
        frames.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())).convert("RGB"))
    plt.close(fig)
    return _save_gif(frames, path, fps)


def study_runs(rows: list[dict], path) -> Path:
    """A study's runs at a glance: the steps each completed (bars) and its smallest w (log scale), by outcome."""
    plt = _plt()
    colours = {"completed": "C2", "diverged": "C3", "target_not_reached": "C1"}
    runs = np.array([r["run"] for r in rows])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for outcome in dict.fromkeys(r["outcome"] for r in rows):
        m = np.array([r["outcome"] == outcome for r in rows])
        colour = colours.get(outcome, "0.4")
        label = outcome.replace("_", " ")
        top.bar(runs[m], [r["steps_completed"] for r, k in zip(rows, m) if k], color=colour, label=label)
        w = np.array([r.get("min_w", np.nan) for r, k in zip(rows, m) if k], dtype=float)
        bottom.semilogy(runs[m], np.maximum(w, 1e-12), "o", color=colour, ms=4, label=label)
    top.axhline(rows[0]["steps_planned"], color="0.5", lw=0.8, ls=":", label="steps planned")
    top.set_ylabel("steps completed")
    top.legend(fontsize=8, loc="lower right")
    top.set_title(f"{len(rows)} runs: steps completed and the smallest w of each")
    bottom.set_ylabel("min w (algorithmic)")
    bottom.set_xlabel("run (terrain)")
    from matplotlib.ticker import MaxNLocator

    bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in (top, bottom):
        ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_flexible_sweep(rows, catalog_range, path) -> Path:
    """Peak F_y (tangential) and normal reaction against the joints' stiffness, without and with RNS (issue 12)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    rigid = {r.reactionless: r for r in rows if r.stiffness is None}
    for ax, key, name in ((axes[0], "peak_tangential", "peak $F_y$ (tangential, the reactionless axis) [N]"),
                          (axes[1], "peak_normal", "peak normal reaction [N]")):
        for rns, color, label in ((False, "C3", "no RNS"), (True, "C0", "RNS (eq. 13)")):
            pts = sorted((r.stiffness, getattr(r, key), r.outcome) for r in rows
                         if r.stiffness is not None and r.reactionless == rns)
            ks = [p[0] for p in pts]
            ax.loglog(ks, [p[1] for p in pts], "o-", color=color, label=label)
            for k, v, outcome in pts:
                if outcome != "completed":
                    ax.plot(k, v, "x", color="k", ms=9)
            if rns in rigid:
                ax.axhline(getattr(rigid[rns], key), color=color, ls=":", lw=1, label=f"{label}, rigid joints")
        ax.axvspan(*catalog_range, color="0.85", zorder=0, label="Harmonic Drive sizes 8-14 ($K_1$)")
        if key == "peak_tangential":
            ax.axhline(0.5, color="k", ls="--", lw=1, label="paper, hardware: about 0.5 N")
        ax.set_xlabel("joint stiffness k [N m/rad]")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle("Air-floating experiment on flexible joints (x: the run did not complete)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_flexible_reactions(results, stiffnesses, path) -> Path:
    """Like the paper's Fig. 6: F_x and F_y (world axes) on the supporting gripper, (a) without and (b) with RNS."""
    plt = _plt()
    cases = [(None, "rigid joints")] + [(k, f"k = {k:g} N m/rad") for k in stiffnesses]
    fig, axes = plt.subplots(2, len(cases), figsize=(4.2 * len(cases), 6), squeeze=False, sharex=True)
    for j, (k, name) in enumerate(cases):
        for i, (rns, tag) in enumerate(((False, "(a) without reactionless control"), (True, "(b) with reactionless control"))):
            ax = axes[i, j]
            res = results.get((k, rns))
            if res is None:
                ax.set_visible(False)
                continue
            s = res.series
            ax.plot(s.t, s.reaction_world[:, 0], lw=0.8, label="$F_x$")
            ax.plot(s.t, s.reaction_world[:, 1], lw=0.8, label="$F_y$")
            ax.set_title(f"{tag}\n{name}", fontsize=9)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel("force on the supporting gripper [N]")
            if i == 1:
                ax.set_xlabel("t [s]")
            ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_speed(rows, path, *, target: int | None = None, runs: int | None = None) -> Path:
    """Completion rate against swing time, one curve per law (and the target's rate as a line)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    styles = [("o", "-", 7), ("s", "--", 5.5), ("^", ":", 4.5), ("D", "-.", 3.5)]  # curves on top of each other
    for i, law in enumerate(dict.fromkeys(r["law"] for r in rows)):        # (all at 0, say) stay visible
        pts = sorted((r["swing_time_s"], r["completion_rate"]) for r in rows if r["law"] == law)
        marker, ls, size = styles[i % len(styles)]
        ax.plot([p[0] for p in pts], [100 * p[1] for p in pts], marker=marker, ls=ls, ms=size, label=law)
    if target is not None and runs:
        ax.axhline(100 * target / runs, color="0.5", ls="--", lw=1, label=f"{target} of {runs}")
    ax.set_xlabel("swing time [s]")
    ax.set_ylabel("walks completed [%]")
    ax.set_ylim(-5, 105)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def crawl_figure(result, path) -> Path:
    """A crawl's grip forces: for each gripper, its spring force's tangential norm and normal component [mN]
    while it holds (surface frame), the holding limits dashed, the swings' boundaries dotted and named."""
    plt = _plt()
    names = result.tree.gripper_names
    fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(9, 1.9 * len(names) + 0.8), squeeze=False)
    limits = result.config.grip.limits()
    for k, (g, ax) in enumerate(zip(names, axes[:, 0])):
        for phase in result.phases:
            if not len(phase):
                continue
            held = phase.gripping[:, k]
            F = np.where(held[:, None], phase.surface[:, k], np.nan)
            ax.plot(phase.t, 1e3 * np.hypot(F[:, 0], F[:, 1]), color="C0", lw=1.0)
            ax.plot(phase.t, 1e3 * F[:, 2], color="C1", lw=1.0)
        if np.isfinite(limits.tangential):
            ax.axhline(1e3 * limits.tangential, color="C0", ls="--", lw=0.8)
        if np.isfinite(limits.pull_out):
            ax.axhline(-1e3 * limits.pull_out, color="C1", ls="--", lw=0.8)
        ax.set_ylabel(f"{g} [mN]")
        ax.grid(alpha=0.3)
        for step, phase in zip(result.steps, result.phases):
            if len(phase) and step["index"]:
                ax.axvline(phase.t[0], color="0.4", lw=0.8, ls=":")
    axes[0, 0].plot([], [], color="C0", label="|F_t| tangential")
    axes[0, 0].plot([], [], color="C1", label="F_n normal (< 0 pulls out)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(f"Grip forces of a crawl, {result.tree.name}, {result.config.control.controller}, "
                         f"seed {result.seed} (gaps: the gripper swings)", fontsize=10)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(axes[0, 0], Path(path))
