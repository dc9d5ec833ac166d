"""Interactive 3-D animations in the browser: Pinocchio's MeshCat visualizer, exported as one static HTML file.

``write_animation(result, path)`` writes ``animation.html`` for a walk or an experiment, planar or spatial:
the robot over its terrain, which the reader can rotate, zoom and scrub (meshcat's "Animations" panel: play,
pause, and the time slider). It opens offline: the page holds meshcat's viewer script and the scene.

How it is built
---------------
* **Geometry.** Our robots carry no visual geometry, so a Pinocchio ``GeometryModel`` is built from the
  kinematics: a capsule along every link (from a body's frame to the next joint, or to a grip point), a sphere
  at every joint and grip point, and a box for the base (a tree's root body: the uniform box of its mass and
  inertia; a planar robot's base link: a bar). The planar robots get the same shapes, in their plane (x along
  the ground, y up), and the scene turns that plane upright. Every shape is named after the physical link it
  draws, so the models of the phases of a walk (re-rooted at each step) share one set of scene nodes.
* **Placement.** Each frame of the animation is one logged sample; ``pinocchio.visualize.MeshcatVisualizer``
  places the geometry by forward kinematics in the model that logged it: the planar chain rooted at the
  supporting arm (:func:`reactionless.plotting.walk_chain_and_q`), or phase ``k``'s rooted model at
  ``to_pinocchio([x_s, phi])`` (the rule of :func:`reactionless.plotting.spatial_walk_pose`). The
  visualizer's placements of each frame are recorded into a ``meshcat.animation.Animation``.
* **No server.** ``meshcat.Visualizer.static_html()`` asks meshcat's ZMQ server (a process on a port) for the
  scene. Here the visualizer's window is a recorder that keeps each command as the msgpack bytes the server
  would forward; the page embeds meshcat's viewer (``meshcat/viewer/dist/main.min.js``) and those commands
  (base64, in a JSON script element), which it hands to ``viewer.handle_command_bytearray`` on load, as the
  server's page does.

Frames: samples ``speed / fps`` simulated seconds apart (5x real time at 20 frames per second by default), at
most ``max_frames`` (a longer run plays faster), the first and the last sample always included.
"""

from __future__ import annotations

import base64
import html
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

__all__ = ["write_animation", "walk_frames", "ROOT_NODE"]

ROOT_NODE = "robot"  # the robot's scene node: its shapes are ROOT_NODE/visuals/NAME
LIMBS = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.58, 0.4, 0.74)]  # each gripper's limb
BASE = (0.5, 0.5, 0.55)
JOINT = (0.2, 0.2, 0.2)
GRIP = (0.84, 0.15, 0.16)
TERRAIN = 0xE6DFCF
TIP_PATH = 0xFF7F0E
# The planar robots' plane (x along the ground, y up, z towards the reader) turned upright: y to the world's z.
UPRIGHT = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------- geometry from the kinematics
@dataclass(frozen=True)
class _Shape:
    name: str
    frame: int  # the model frame it is fixed to
    placement: pin.SE3  # in that frame
    geometry: object  # a coal shape
    color: tuple


def _along(a: np.ndarray, b: np.ndarray) -> pin.SE3:
    """The pose of a shape whose z axis runs from ``a`` to ``b``, centred between them."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    R = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), d / np.linalg.norm(d)).toRotationMatrix()
    return pin.SE3(R, 0.5 * (np.asarray(a, dtype=float) + np.asarray(b, dtype=float)))


def _box_of_inertia(mass: float, inertia: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Side lengths and axes of the uniform box with this mass and inertia (about its centre), each side at least
    ``floor``: ``I_x = m (b^2 + c^2) / 12`` and so on, solved for the sides along the principal axes."""
    values, axes = np.linalg.eigh(np.asarray(inertia, dtype=float))
    sq = 6.0 / mass * (values.sum() - 2.0 * values)  # side along principal axis k: 6 (I_total - 2 I_k) / m
    return np.maximum(np.sqrt(np.clip(sq, 0.0, None)), floor), axes * np.sign(np.linalg.det(axes))


def _tree_shapes(rm) -> list[_Shape]:
    """Shapes of a spatial robot tree, fixed to the body frames of the rooted model ``rm`` (any root)."""
    import coal

    tree = rm.tree
    lengths = [np.linalg.norm(j.translation) for j in tree.joints] + [np.linalg.norm(g.translation)
                                                                      for g in tree.grippers]
    lengths = [x for x in lengths if x > 1e-9]
    r = 0.1 * float(np.median(lengths)) if lengths else 0.01
    limb = {}
    for n, g in enumerate(tree.gripper_names):
        for k in tree.limb_joints(g):
            limb.setdefault(tree.joints[k].child, LIMBS[n % len(LIMBS)])
    colour = lambda body: limb.get(body, BASE) if body else BASE  # noqa: E731
    shapes = []
    for j in tree.joints:
        frame = rm.body_frames[j.parent]
        if np.linalg.norm(j.translation) > 1e-9 and j.parent != 0:  # the root body is drawn as a box
            shapes.append(_Shape(f"link_{j.name}", frame, _along(np.zeros(3), j.translation),
                                 coal.Capsule(r, float(np.linalg.norm(j.translation))), colour(j.parent)))
        shapes.append(_Shape(f"joint_{j.name}", rm.body_frames[j.child], pin.SE3.Identity(), coal.Sphere(1.3 * r),
                             JOINT))
    for g in tree.grippers:
        if np.linalg.norm(g.translation) > 1e-9:
            shapes.append(_Shape(f"gripper_{g.name}", rm.body_frames[g.body], _along(np.zeros(3), g.translation),
                                 coal.Capsule(r, float(np.linalg.norm(g.translation))), colour(g.body)))
        shapes.append(_Shape(f"grip_{g.name}", rm.grip_frames[g.name], pin.SE3.Identity(), coal.Sphere(1.6 * r),
                             GRIP))
    base = tree.bodies[0]
    sides, axes = _box_of_inertia(base.mass, base.inertia, 2.0 * r)
    shapes.append(_Shape(f"body_{base.name}", rm.body_frames[0], pin.SE3(axes, np.asarray(base.com, dtype=float)),
                         coal.Box(*sides), BASE))
    return shapes


def _chain_shapes(chain) -> list[_Shape]:
    """Shapes of a planar chain (:func:`reactionless.dynamics.build_chain`, rooted at either arm), in its plane.

    Each body's frame sits at the end of the body that the chain's walk enters, its x axis along the body; a
    chain rooted at ``b`` walks every body the other way (its frame at the other end, turned by pi about z). A
    shape is placed so that its own axes in the world do not depend on the root: the frames of the next phase
    put it exactly where this one did, not turned over.
    """
    import coal

    model, bodies = chain.model, chain.bodies
    r = 0.1 * float(np.median([b.length for b in bodies]))
    flip = pin.SE3(pin.utils.rotate("z", math.pi), np.zeros(3)) if chain.root == "b" else pin.SE3.Identity()
    arm_a = {link.name for link in chain.robot.arms[0]}
    shapes = []
    for k, body in enumerate(bodies):
        frame = model.getFrameId(body.name)
        axis = flip.inverse() * _along(np.zeros(3), np.array([body.length, 0.0, 0.0]))
        axis.translation = np.array([0.5 * body.length, 0.0, 0.0])
        if k == chain.base_index:
            shapes.append(_Shape(f"body_{body.name}", frame, axis, coal.Box(2.5 * r, 2.5 * r, body.length),
                                 BASE))
        else:
            shapes.append(_Shape(f"link_{body.name}", frame, axis, coal.Capsule(r, body.length),
                                 LIMBS[0 if body.name in arm_a else 1]))
        if k + 1 < len(bodies):  # the joint at this body's far end, named by the two bodies it joins
            name = "joint_" + "_".join(sorted((body.name, bodies[k + 1].name)))
            shapes.append(_Shape(name, frame, pin.SE3(np.eye(3), np.array([body.length, 0.0, 0.0])),
                                 coal.Sphere(1.3 * r), JOINT))
    shapes.append(_Shape(f"grip_{chain.root}", model.getFrameId(bodies[0].name), pin.SE3.Identity(),
                         coal.Sphere(1.6 * r), GRIP))
    shapes.append(_Shape(f"grip_{chain.idle}", chain.tip_frame, pin.SE3.Identity(), coal.Sphere(1.6 * r), GRIP))
    return shapes


def _geometry_model(model: pin.Model, shapes: list[_Shape]) -> pin.GeometryModel:
    gm = pin.GeometryModel()
    for s in shapes:
        f = model.frames[s.frame]
        obj = pin.GeometryObject(s.name, f.parentJoint, s.frame, f.placement * s.placement, s.geometry)
        obj.meshColor = np.array([*s.color, 1.0])
        gm.addGeometryObject(obj)
    return gm


# ---------------------------------------------------------------------------- a meshcat window without a server
class _Recorder:
    """Stands in for meshcat's ``ViewerWindow`` (the ZMQ server's client): keeps each command as msgpack bytes."""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        import umsgpack

        self.commands.append(umsgpack.packb(command.lower()))


def _meshcat():
    """``meshcat``, imported without the deprecation warning its (unused) ZMQ server module raises."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
        import meshcat.geometry
    return meshcat


def _visualizer(model: pin.Model, shapes: list[_Shape], window: _Recorder):
    meshcat = _meshcat()
    from pinocchio.visualize import MeshcatVisualizer

    gm = _geometry_model(model, shapes)
    viz = MeshcatVisualizer(model, gm, gm)
    viz.initViewer(viewer=meshcat.Visualizer(window=window))
    viz.loadViewerModel(rootNodeName=ROOT_NODE)
    return viz


# ---------------------------------------------------------------------------- frames of a run
def _sample(t: np.ndarray, *, fps: float, speed: float, max_frames: int) -> np.ndarray:
    """Indices of the samples shown: ``speed / fps`` s apart, at most ``max_frames``, first and last included."""
    if len(t) < 2:
        return np.arange(len(t))
    times = np.arange(t[0], t[-1], speed / fps)
    if len(times) >= max_frames:
        times = np.linspace(t[0], t[-1], max_frames - 1, endpoint=False)
    return np.unique(np.append(np.searchsorted(t, times).clip(0, len(t) - 1), len(t) - 1))


def walk_frames(result, *, fps: float = 20.0, speed: float = 5.0, max_frames: int = 400):
    """The animation's frames of a walk or an experiment: ``(kind, models, frames, times)``.

    ``kind`` is ``"planar"`` or ``"spatial"``; ``models`` maps a key to ``(pinocchio model, shapes)``; each frame
    is ``(key, q)``, Pinocchio's configuration of that model, at the simulated ``times``.
    """
    from . import plotting

    if hasattr(result, "chains"):  # a planar walk: the chain rooted at the supporting arm, sample by sample
        s = result.series
        idx = _sample(s.t, fps=fps, speed=speed, max_frames=max_frames)
        frames = [plotting.walk_chain_and_q(result, i) for i in idx]
        models = {c.root: (c.model, _chain_shapes(c)) for c, _ in frames}
        return "planar", models, [(c.root, q) for c, q in frames], s.t[idx]
    if hasattr(result, "chain"):  # the planar experiment: one chain
        s, chain = result.series, result.chain
        idx = _sample(s.t, fps=fps, speed=speed, max_frames=max_frames)
        return "planar", {"a": (chain.model, _chain_shapes(chain))}, [("a", s.q[i]) for i in idx], s.t[idx]
    if hasattr(result, "phases"):  # a spatial walk: phase k's model, rooted where its support holds
        runs = [k for k, p in enumerate(result.phases) if len(p.series)]
        t = np.concatenate([result.phases[k].series.t for k in runs]) if runs else np.zeros(0)
        phase = np.concatenate([np.full(len(result.phases[k].series), k) for k in runs]) if runs else []
        sample = np.concatenate([np.arange(len(result.phases[k].series)) for k in runs]) if runs else []
        idx = _sample(t, fps=fps, speed=speed, max_frames=max_frames)
        models = {k: (result.models[k].model, _tree_shapes(result.models[k])) for k in {int(phase[j]) for j in idx}}
        frames = []
        for j in idx:
            k, i = int(phase[j]), int(sample[j])
            s, rm = result.phases[k].series, result.models[k]
            frames.append((k, rm.to_pinocchio(np.concatenate([s.x_s[i], s.phi[i]]))))
        return "spatial", models, frames, t[idx]
    s, rm = result.series, result.model  # the spatial experiment
    idx = _sample(s.t, fps=fps, speed=speed, max_frames=max_frames)
    return ("spatial", {0: (rm.model, _tree_shapes(rm))},
            [(0, rm.to_pinocchio(np.concatenate([s.x_s[i], s.phi[i]]))) for i in idx], s.t[idx])


# ---------------------------------------------------------------------------- the scene around the robot
def _planar_terrain(surface, x_lo: float, x_hi: float, depth: float):
    """A planar surface drawn as a slab in the robot's plane: its top over z in [-depth, depth] and its front."""
    import meshcat.geometry as mg

    xs = np.asarray(surface.xs)
    x = np.concatenate([[x_lo], xs[(xs > x_lo) & (xs < x_hi)], [x_hi]])
    y = np.asarray(surface.height(x), dtype=float)
    bottom = float(y.min()) - 0.03
    n = len(x)
    top_back = np.column_stack([x, y, np.full(n, -depth)])
    top_front = np.column_stack([x, y, np.full(n, depth)])
    low_front = np.column_stack([x, np.full(n, bottom), np.full(n, depth)])
    v = np.vstack([top_back, top_front, low_front])
    faces = []
    for i in range(n - 1):
        faces += [[i, i + 1, n + i + 1], [i, n + i + 1, n + i],  # top
                  [n + i, n + i + 1, 2 * n + i + 1], [n + i, 2 * n + i + 1, 2 * n + i]]  # front
    return mg.TriangularMeshGeometry(v, np.array(faces))


def _spatial_terrain(terrain, x_range, y_range):
    """The facet terrain over a window: a mesh through every facet's corners (exact on the facets)."""
    import meshcat.geometry as mg

    def edges(starts, lo, hi):
        e = np.concatenate([starts, starts + terrain.size])
        return np.concatenate([[lo], np.sort(e[(e > lo) & (e < hi)]), [hi]])

    X, Y = np.meshgrid(edges(terrain.x0, *x_range), edges(terrain.y0, *y_range))
    Z = np.vectorize(terrain.height)(X, Y)
    ny, nx = X.shape
    v = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    k = np.arange(ny * nx).reshape(ny, nx)
    a, b, c, d = k[:-1, :-1].ravel(), k[:-1, 1:].ravel(), k[1:, 1:].ravel(), k[1:, :-1].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return mg.TriangularMeshGeometry(v, faces)


def _tip_paths(result) -> list[np.ndarray]:
    """Each swing's tip path (N, 3), in the scene's coordinates (the plane's, for planar runs)."""
    if hasattr(result, "phases"):
        return [p.series.tip_position for p in result.phases if len(p.series)]
    s = result.series
    if hasattr(s, "tip_position"):  # the spatial experiment's one swing
        return [s.tip_position] if len(s) else []
    steps = np.unique(s.step) if hasattr(s, "step") and len(s) else [None]
    paths = []
    for k in steps:
        m = slice(None) if k is None else s.step == k
        xy = s.x_h[m, :2]
        paths.append(np.column_stack([xy, np.zeros(len(xy))]))
    return paths


def _caption(result) -> str:
    robot = result.config.robot
    if hasattr(result, "record"):
        rec = result.record()
        return (f"{robot} walk, axis {rec['axis']}, seed {result.seed}: {rec['outcome'].replace('_', ' ')} after "
                f"{rec['steps_completed']} of {rec['steps_planned']} steps")
    outcome = (result.phase.outcome if hasattr(result, "phase") else result.outcome).value
    return (f"{robot} experiment ({'RNS' if result.reactionless else 'no RNS'}), axis {result.config.control.axis}: "
            f"{outcome.replace('_', ' ')}")


# ---------------------------------------------------------------------------- the page
def _viewer_script() -> str:
    import meshcat

    return (Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js").read_text(encoding="utf-8")


PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#caption {{ position: absolute; left: 10px; top: 8px; max-width: 60vw; padding: 6px 10px; border-radius: 4px;
  font: 13px/1.4 system-ui, sans-serif; color: #222; background: rgba(255, 255, 255, 0.85); }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="caption"><b>{title}</b><br>{caption}</div>
<script>
{viewer}
</script>
<script type="application/json" id="meshcat-commands">{commands}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const b64 of JSON.parse(document.getElementById("meshcat-commands").textContent)) {{
  const raw = atob(b64);
  const bytes = new Uint8Array(raw.length);
  for (let i = 0; i < raw.length; i++) bytes[i] = raw.charCodeAt(i);
  viewer.handle_command_bytearray(bytes);
}}
try {{  // meshcat's viewer internals (version 0.3): a later viewer still shows the scene without these
  viewer.gui.open();  // the controls, with the Animations panel (play, pause, time), shown from the start
  viewer.animator.mixer.timeScale = {speed};  // keys are in simulated seconds: play them {speed} times faster
  for (const f of Object.values(viewer.animator.folder.__folders)) {{
    for (const c of f.__controllers) c.updateDisplay();
  }}
}} catch (e) {{ console.info("meshcat controls: " + e); }}
</script>
</body>
</html>
"""


def write_animation(result, path, *, fps: float = 20.0, speed: float = 5.0, max_frames: int = 400) -> Path | None:
    """Write the interactive animation of a walk or an experiment (planar or spatial) as one HTML file.

    Returns the path, or None when the run logged no sample (nothing to show).
    """
    meshcat = _meshcat()
    mg = meshcat.geometry
    Animation = meshcat.animation.Animation

    kind, models, frames, times = walk_frames(result, fps=fps, speed=speed, max_frames=max_frames)
    if not frames:
        return None
    window = _Recorder()
    vis = meshcat.Visualizer(window=window)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    first_key = frames[0][0]
    vizs = {first_key: _visualizer(*models[first_key], window)}  # loads the shapes into the scene
    for key, (model, shapes) in models.items():  # the other phases' models address the same nodes
        vizs.setdefault(key, _visualizer(model, shapes, _Recorder()))
    vizs[first_key].display(frames[0][1])  # the first frame, also where the page opens
    anim = Animation(default_framerate=1)  # a key's time is its sample's simulated time since the first
    points = []
    for j, (key, q) in enumerate(frames):
        viz = vizs[key]
        viz.viewer = anim.at_frame(vis, float(times[j] - times[0]))
        viz.display(q)
        points += [m.translation.copy() for m in viz.visual_data.oMg]
    pts = np.array(points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    margin = 0.1 * float(np.max(hi - lo)) + 0.03
    terrain_node = vis["terrain"]
    paths = _tip_paths(result)
    if kind == "planar":
        surface = result.terrain if hasattr(result, "terrain") else result.surface
        geometry = _planar_terrain(surface, lo[0] - margin, hi[0] + margin, depth=0.06)
    else:
        half = max(0.5 * (hi[1] - lo[1]) + margin, 0.05)
        mid = 0.5 * (hi[1] + lo[1])
        terrain = getattr(result, "terrain", None)
        geometry = _spatial_terrain(terrain, (lo[0] - margin, hi[0] + margin), (mid - half, mid + half)) \
            if terrain is not None else None
        if terrain is None:  # the spatial experiment holds a flat floor at its grip point
            grip = result.model.origin.translation
            geometry = mg.TriangularMeshGeometry(
                np.array([[lo[0] - margin, lo[1] - margin, grip[2]], [hi[0] + margin, lo[1] - margin, grip[2]],
                          [hi[0] + margin, hi[1] + margin, grip[2]], [lo[0] - margin, hi[1] + margin, grip[2]]]),
                np.array([[0, 1, 2], [0, 2, 3]]))
    terrain_node.set_object(geometry, mg.MeshLambertMaterial(color=TERRAIN, flatShading=True))
    for k, p in enumerate(paths):
        p = p[np.linspace(0, len(p) - 1, min(len(p), 200)).round().astype(int)]
        vis["tip_paths"][f"step_{k}"].set_object(mg.Line(mg.PointsGeometry(np.asarray(p, dtype=float).T),
                                                         mg.LineBasicMaterial(color=TIP_PATH)))
    # Everything we draw hangs from meshcat's root node, which puts the middle of the robot's sweep at the
    # origin, where the camera looks and orbits (this viewer has no camera target), and turns a planar robot's
    # plane upright. The nodes below it keep the run's own coordinates.
    size = float(np.max(hi - lo)) + 0.05
    scene = UPRIGHT.copy() if kind == "planar" else np.eye(4)
    scene[:3, 3] = -scene[:3, :3] @ (0.5 * (lo + hi))
    vis.set_transform(scene)
    if kind == "planar":  # the plane's (x, y) is the world's (x, z): look at it from the front, a little above
        offset = np.array([0.2, -1.0, 0.35]) * 1.05 * size
    else:  # from the front right, above
        offset = np.array([0.7, -1.0, 0.6]) * 0.75 * size
    # the camera's own frame is meshcat's "rotated" one, y up: world (x, y, z) is (x, z, -y) there
    vis["/Cameras/default/rotated/<object>"].set_property("position", [offset[0], offset[2], -offset[1]])
    vis.set_animation(anim, play=True, repetitions=1)
    commands = json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands])
    title = "Reactionless: interactive animation"
    caption = (f"{html.escape(_caption(result))}; t = {times[0]:.1f} to {times[-1]:.1f} s in {len(frames)} frames, "
               f"played {speed:g} times faster than real time. Drag to rotate, scroll to zoom, right-drag to pan. "
               "<i>Animations</i>: play, pause, and <i>time</i> (simulated seconds since the start) to scrub; "
               "<i>timeScale</i> sets the speed.")
    path = Path(path)
    path.write_text(PAGE.format(title=title, caption=caption, viewer=_viewer_script(), commands=commands, speed=f"{speed:g}"),
                    encoding="utf-8")
    return path
