"""The swing in space: the paper's ellipse in the plane through start, target and the surface normals.

SPEC section 9: the ellipse lies in the plane through the start, the target
and the mean of the two surfaces' normals; orientation interpolates (SLERP) at
a constant rate. The plane's frame is

* origin: the start point ``p0``;
* ``e_u``: the chord ``p1 - p0``, normalised;
* ``e_v``: the mean normal ``(n0 + n1) / 2`` without its component along the
  chord, normalised (the "up" of the swing);

and in ``(u, v)`` the swing is exactly the planar one of
:mod:`reactionless.trajectory`: the same ellipse problem (shortest arc through
both ends, leaving along the start normal, arriving along the target's inward
normal, each within ``eps``, a clearance profile above the ground), solved by
the same solver, with the ground being the terrain's section under the chord
(a polyline sampled every ``section_step``), expressed in the plane's
coordinates. The departure and arrival directions are the normals projected
on the plane: when a normal leans out of the plane, the swing leaves along its
in-plane part (**inferred**: the paper's swing is planar).

The tip's orientation goes from ``R0`` to ``R1`` along the shortest rotation
at a constant angular rate (SLERP), over the same time as ``theta``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ConfigError, TrajectoryError
from ..surface import PolylineSurface
from ..trajectory import EllipseProblem, SwingTrajectory, solve_ellipse

__all__ = ["SpatialSwing", "plan_spatial_swing", "swing_plane"]


def swing_plane(p0: np.ndarray, p1: np.ndarray, n0: np.ndarray, n1: np.ndarray) -> np.ndarray:
    """``(e_u, e_v, e_w)`` as the columns of a rotation: chord, in-plane "up", plane normal."""
    chord = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    length = float(np.linalg.norm(chord))
    if length < 1e-9:
        raise ConfigError("swing: the target must differ from the start")
    e_u = chord / length
    m = 0.5 * (np.asarray(n0, dtype=float) / np.linalg.norm(n0) + np.asarray(n1, dtype=float) / np.linalg.norm(n1))
    up = m - (m @ e_u) * e_u
    if np.linalg.norm(up) < 1e-6:
        raise TrajectoryError("swing: the mean surface normal lies along the chord; no swing plane through them")
    e_v = up / np.linalg.norm(up)
    return np.column_stack([e_u, e_v, np.cross(e_u, e_v)])


@dataclass(frozen=True, eq=False)
class SpatialSwing:
    """Desired tip pose ``(p, R)`` and twist over one swing (world frame).

    ``planar`` is the swing in the plane's coordinates (``x, y`` = ``u, v``;
    its posture angle unused); ``origin`` and ``basis`` place the plane;
    ``R0``, ``R1`` the start and target orientations.
    """

    planar: SwingTrajectory
    origin: np.ndarray
    basis: np.ndarray
    R0: np.ndarray
    R1: np.ndarray

    @property
    def t0(self) -> float:
        return self.planar.t0

    @property
    def t_end(self) -> float:
        return self.planar.t_end

    @property
    def duration(self) -> float:
        return self.planar.duration

    def _rotation_vector(self) -> np.ndarray:
        return pin.log3(self.R0.T @ self.R1)  # in the start frame

    def desired(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(p, R)``: the tip position (3,) and orientation (3, 3) at time ``t``."""
        uv = self.planar.desired(t)[:2]
        p = self.origin + self.basis[:, :2] @ uv
        s = float(self.planar._progress(t))
        return p, self.R0 @ pin.exp3(s * self._rotation_vector())

    def desired_velocity(self, t: float) -> np.ndarray:
        """Twist ``(v, w)`` (6,), world axes: ``v`` the tip's velocity, ``w`` its (constant) angular velocity."""
        uvd = self.planar.desired_velocity(t)[:2]
        inside = self.t0 <= t <= self.t_end
        if self.planar.profile == "linear":  # the paper's, as it always was computed (bit for bit)
            w = self.R0 @ self._rotation_vector() / self.duration if inside else np.zeros(3)
        else:
            w = self.R0 @ self._rotation_vector() * float(self.planar._rate(t))
        return np.concatenate([self.basis[:, :2] @ uvd, w])


def _section(terrain, p0: np.ndarray, basis: np.ndarray, chord: float, step: float, margin: float) -> PolylineSurface:
    """The terrain under the chord, in the plane's (u, v) coordinates."""
    us = np.arange(-margin, chord + margin + 0.5 * step, step)
    pts = []
    for u in us:
        q = p0 + u * basis[:, 0]
        g = terrain.point(q[0], q[1])
        d = g - p0
        pts.append((d @ basis[:, 0], d @ basis[:, 1]))
    kept = [pts[0]]
    for u, v in pts[1:]:  # a polyline needs increasing u (a steep fold seen from a tilted plane may not be)
        if u > kept[-1][0] + 1e-9:
            kept.append((u, v))
    kept = np.array(kept)
    return PolylineSurface(kept[:, 0], kept[:, 1])


def plan_spatial_swing(*, start: tuple[np.ndarray, np.ndarray], target: tuple[np.ndarray, np.ndarray],
                       start_normal: np.ndarray, target_normal: np.ndarray, duration: float, t0: float = 0.0,
                       terrain=None, eps0: float = math.radians(2.0), epsd: float = math.radians(2.0),
                       clearance: float = 0.002, section_step: float = 0.0005,
                       profile: str = "linear") -> SpatialSwing:
    """Solve the swing from ``start = (p0, R0)`` to ``target = (p1, R1)``.

    ``start_normal``/``target_normal`` are the outward surface normals at the
    two grips; ``terrain`` (with ``point(x, y)``) adds the clearance condition
    over its section under the chord, None leaves it out (free space).

    Raises
    ------
    TrajectoryError
        If no ellipse meets the conditions.
    """
    p0, R0 = (np.asarray(x, dtype=float) for x in start)
    p1, R1 = (np.asarray(x, dtype=float) for x in target)
    basis = swing_plane(p0, p1, start_normal, target_normal)
    to_plane = basis[:, :2].T
    chord = float(np.linalg.norm(p1 - p0))

    def angle(direction: np.ndarray) -> float:
        d = to_plane @ direction
        if np.linalg.norm(d) < 1e-6:
            raise TrajectoryError("swing: a surface normal is normal to the swing plane")
        return math.atan2(d[1], d[0])

    surface = None
    if terrain is not None:
        surface = _section(terrain, p0, basis, chord, section_step, margin=0.25 * chord + 0.01)
    problem = EllipseProblem(start=np.zeros(2), target=to_plane @ (p1 - p0),
                             depart_angle=angle(np.asarray(start_normal, dtype=float)),
                             arrive_angle=angle(-np.asarray(target_normal, dtype=float)),
                             eps0=eps0, epsd=epsd, surface=surface, clearance=clearance)
    result = solve_ellipse(problem)
    planar = SwingTrajectory(result.ellipse, 0.0, 0.0, duration, t0, profile)
    return SpatialSwing(planar=planar, origin=p0, basis=basis, R0=R0, R1=R1)
