"""Planar ground surfaces as piecewise-linear height maps ``y = h(x)``.

The surface is a polyline through vertices ``(xs[i], ys[i])`` with strictly
increasing ``xs``; beyond the ends the first and last segments are extended
linearly. Angles are in radians, lengths in metres.

Besides the general :class:`PolylineSurface` this module provides

* :meth:`PolylineSurface.flat` -- a horizontal floor,
* :meth:`PolylineSurface.from_tip_poses` -- the two-plane surface under the
  air-floating experiment, built from the start and target tip poses,
* :func:`generate_terrain` / :func:`terrain_from_seed` -- the random rough
  terrain of the paper's section 5.1 (SPEC section 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reactionless.checks import check_number
from reactionless.errors import ConfigError

__all__ = [
    "PolylineSurface",
    "TerrainParams",
    "generate_terrain",
    "terrain_from_seed",
]


def _as_float_vector(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: cannot be converted to a float array ({exc})") from None
    if arr.ndim != 1:
        raise ConfigError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: all values must be finite")
    return arr


def _as_point(value, name: str) -> np.ndarray:
    arr = _as_float_vector(value, name)
    if arr.shape != (2,):
        raise ConfigError(f"{name}: expected shape (2,), got {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class PolylineSurface:
    """Piecewise-linear height map ``y = h(x)``.

    Parameters
    ----------
    xs : numpy.ndarray, shape (m,)
        Vertex X coordinates [m], strictly increasing, ``m >= 2``.
    ys : numpy.ndarray, shape (m,)
        Vertex heights [m].

    Notes
    -----
    Outside ``[xs[0], xs[-1]]`` the first / last segment is extended linearly.
    At an exact vertex the slope (and hence tangent and normal) is that of the
    segment to the right of the vertex; at the last vertex it is that of the
    last segment. The arrays are stored as read-only copies. Instances compare
    by identity (``eq=False``) because they hold arrays.
    """

    xs: np.ndarray
    ys: np.ndarray

    def __post_init__(self) -> None:
        xs = _as_float_vector(self.xs, "xs")
        ys = _as_float_vector(self.ys, "ys")
        if xs.size < 2:
            raise ConfigError(f"xs: need at least 2 vertices, got {xs.size}")
        if ys.shape != xs.shape:
            raise ConfigError(f"ys: shape {ys.shape} does not match xs shape {xs.shape}")
        if not np.all(np.diff(xs) > 0.0):
            raise ConfigError("xs: must be strictly increasing")
        xs.setflags(write=False)
        ys.setflags(write=False)
        slopes = np.diff(ys) / np.diff(xs)
        slopes.setflags(write=False)
        object.__setattr__(self, "xs", xs)
        object.__setattr__(self, "ys", ys)
        object.__setattr__(self, "_slopes", slopes)

    # ------------------------------------------------------------------ helpers
    def _segment(self, x) -> np.ndarray:
        """Index of the segment containing ``x`` (right segment at a vertex)."""
        idx = np.searchsorted(self.xs, x, side="right") - 1
        return np.minimum(np.maximum(idx, 0), self.xs.size - 2)  # np.clip, without its wrapper's cost

    def _height_on(self, x: np.ndarray, i) -> np.ndarray:
        """``h(x)`` on segments ``i`` (:meth:`_segment` of ``x``)."""
        return self.ys[i] + self._slopes[i] * (x - self.xs[i])

    # ------------------------------------------------------------------ queries
    def height(self, x):
        """Surface height ``h(x)``.

        Parameters
        ----------
        x : float or array_like, shape (...)

        Returns
        -------
        float or numpy.ndarray, shape (...)
        """
        xa = np.asarray(x, dtype=float)
        h = self._height_on(xa, self._segment(xa))
        return float(h) if h.ndim == 0 else h

    def slope(self, x):
        """Slope ``dh/dx`` of the segment containing ``x``, shape like ``x``."""
        xa = np.asarray(x, dtype=float)
        s = self._slopes[self._segment(xa)]
        return float(s) if s.ndim == 0 else s

    def slope_angle(self, x):
        """Inclination ``atan(dh/dx)`` [rad] of the segment containing ``x``.

        Parameters
        ----------
        x : float or array_like, shape (...)

        Returns
        -------
        float or numpy.ndarray, shape (...)
            In ``(-pi/2, pi/2)``. At an exact vertex the segment to the right
            is used.
        """
        a = np.arctan(np.asarray(self.slope(x), dtype=float))
        return float(a) if a.ndim == 0 else a

    def tangent(self, x) -> np.ndarray:
        """Unit tangent ``(cos a, sin a)`` pointing towards +X.

        Returns
        -------
        numpy.ndarray, shape (2,) or (..., 2)
        """
        a = np.asarray(self.slope_angle(x), dtype=float)
        return np.stack([np.cos(a), np.sin(a)], axis=-1)

    def normal(self, x) -> np.ndarray:
        """Unit outward normal ``(-sin a, cos a)`` (pointing up, out of the ground).

        Returns
        -------
        numpy.ndarray, shape (2,) or (..., 2)
        """
        a = np.asarray(self.slope_angle(x), dtype=float)
        return np.stack([-np.sin(a), np.cos(a)], axis=-1)

    def normal_angle(self, x):
        """Direction of the outward normal [rad], ``slope_angle(x) + pi/2``."""
        a = np.asarray(self.slope_angle(x), dtype=float) + 0.5 * np.pi
        return float(a) if a.ndim == 0 else a

    def height_above(self, points) -> np.ndarray:
        """Signed vertical height ``p_y - h(p_x)`` of points (positive above ground).

        Parameters
        ----------
        points : array_like, shape (k, 2) or (2,)

        Returns
        -------
        numpy.ndarray, shape (k,) (or a float for a single point of shape (2,))
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1] != 2:
            raise ValueError(f"points must have shape (k, 2), got {p.shape}")
        d = p[..., 1] - np.asarray(self.height(p[..., 0]))
        return float(d) if d.ndim == 0 else d

    def height_above_and_slope(self, points) -> tuple[np.ndarray, np.ndarray]:
        """``(height_above(points), slope(points[:, 0]))`` of points ``(k, 2)``, the segments looked up once."""
        p = np.asarray(points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"points must have shape (k, 2), got {p.shape}")
        x = p[:, 0]
        i = self._segment(x)
        return p[:, 1] - self._height_on(x, i), self._slopes[i]

    # ------------------------------------------------------------ constructors
    @classmethod
    def flat(cls, y0: float = 0.0, *, x_range: tuple[float, float] = (-1.0, 1.0)) -> "PolylineSurface":
        """Horizontal floor ``y = y0`` (two vertices spanning ``x_range``)."""
        y0 = check_number(y0, "y0")
        x_lo, x_hi = (float(v) for v in x_range)
        if not x_hi > x_lo:
            raise ConfigError(f"x_range: need x_range[1] > x_range[0], got {x_range}")
        return cls(np.array([x_lo, x_hi]), np.array([float(y0), float(y0)]))

    @classmethod
    def from_tip_poses(
        cls,
        start_xy,
        start_normal_angle: float,
        target_xy,
        target_normal_angle: float,
        *,
        extension: float = 0.5,
    ) -> "PolylineSurface":
        """Two-plane surface under the start and target tip positions.

        Each tip sits on a line perpendicular to its outward normal (normal
        angle measured from +X, e.g. ``pi/2`` for a horizontal floor; the
        normal must point upwards, ``sin(angle) > 1e-12``). The surface consists
        of the start line and the target line joined at their intersection,
        each extended ``extension`` metres in X beyond its point.

        Parameters
        ----------
        start_xy, target_xy : array_like, shape (2,)
            Tip positions [m]; their X coordinates must differ (by 1e-12 m at least).
        start_normal_angle, target_normal_angle : float
            Outward normal directions [rad].
        extension : float, optional
            X extent of the extensions beyond the points [m].

        Returns
        -------
        PolylineSurface

        Notes
        -----
        When the intersection is a valley or step (the left point's line is
        the less steep one) the result is the upper envelope of the two lines;
        when it is a ridge it is their lower envelope -- in both cases the
        surface passes through both points. Fallback: if the lines are
        parallel or their intersection does not lie strictly between the two
        points in X, the points are joined by a straight segment instead
        (the two lines are still used beyond the points).
        """
        p0 = _as_point(start_xy, "start_xy")
        p1 = _as_point(target_xy, "target_xy")
        n0 = check_number(start_normal_angle, "start_normal_angle")
        n1 = check_number(target_normal_angle, "target_normal_angle")
        for name, ang in (("start_normal_angle", n0), ("target_normal_angle", n1)):
            if math.sin(ang) <= 1e-12:
                raise ConfigError(f"{name}: outward normal must point upwards (sin > 1e-12), got {ang!r}")
        extension = check_number(extension, "extension")
        if not extension > 0.0:
            raise ConfigError(f"extension: must be positive, got {extension!r}")
        s0 = -math.cos(n0) / math.sin(n0)
        s1 = -math.cos(n1) / math.sin(n1)
        if abs(p1[0] - p0[0]) < 1e-12:
            raise ConfigError("target_xy: X coordinate must differ from start_xy's")
        if p1[0] < p0[0]:
            p0, p1, s0, s1 = p1, p0, s1, s0
        xs = [p0[0] - extension, p0[0]]
        ys = [p0[1] - s0 * extension, p0[1]]
        if abs(s1 - s0) > 1e-12:
            # s0 (x - x0) + y0 = s1 (x - x1) + y1
            xk = (p1[1] - p0[1] + s0 * p0[0] - s1 * p1[0]) / (s0 - s1)
            span = p1[0] - p0[0]
            if p0[0] + 1e-9 * span < xk < p1[0] - 1e-9 * span:
                xs.append(xk)
                ys.append(p0[1] + s0 * (xk - p0[0]))
        xs += [p1[0], p1[0] + extension]
        ys += [p1[1], p1[1] + s1 * extension]
        return cls(np.array(xs), np.array(ys))


# --------------------------------------------------------------------- terrain
MAX_TERRAIN_LINES = 1_000_000  # a bound on the lines of a terrain (the paper's has 100)


@dataclass(frozen=True)
class TerrainParams:
    """Parameters of the random rough terrain (SPEC section 5, paper sec. 5.1).

    Parameters
    ----------
    line_length : float
        X extent of each randomly inclined "line" [m] (paper: 9 mm).
    connector_length : float
        X extent of the segment joining consecutive lines [m] (paper: 1 mm).
    max_inclination_deg : float
        Line inclinations are uniform in ``[-max, max]`` degrees (paper: 30).
    max_height_step : float
        Each line's centre height is the previous centre plus a uniform value
        in ``[-max, max]`` [m] (paper: 10 mm).
    x_start : float
        X of the first line's start point [m].
    length : float
        Minimum total X extent to cover [m]; whole line+connector periods are
        added until ``x_start + length`` is reached.
    start_height : float
        Centre height of the first line [m].
    """

    line_length: float = 0.009
    connector_length: float = 0.001
    max_inclination_deg: float = 30.0
    max_height_step: float = 0.010
    x_start: float = -0.3
    length: float = 1.0
    start_height: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "line_length",
            "connector_length",
            "max_inclination_deg",
            "max_height_step",
            "x_start",
            "length",
            "start_height",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(f"{name}: expected a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ConfigError(f"{name}: must be finite, got {value!r}")
        if not self.line_length > 0.0:
            raise ConfigError(f"line_length: must be positive, got {self.line_length!r}")
        if not self.connector_length > 0.0:
            raise ConfigError(f"connector_length: must be positive, got {self.connector_length!r}")
        if not 0.0 <= self.max_inclination_deg < 90.0:
            raise ConfigError(
                f"max_inclination_deg: must lie in [0, 90), got {self.max_inclination_deg!r}"
            )
        if not self.max_height_step >= 0.0:
            raise ConfigError(f"max_height_step: must be non-negative, got {self.max_height_step!r}")
        if not self.length > 0.0:
            raise ConfigError(f"length: must be positive, got {self.length!r}")
        if self.n_lines > MAX_TERRAIN_LINES:
            raise ConfigError(f"length: {self.length!r} m in lines of {self.line_length!r} m needs {self.n_lines:.3g} "
                              f"lines, more than a terrain may have ({MAX_TERRAIN_LINES})")

    @property
    def n_lines(self) -> int:
        """Number of lines needed to cover ``length``."""
        period = self.line_length + self.connector_length
        return max(1, math.ceil((self.length + self.connector_length) / period - 1e-12))


def generate_terrain(params: TerrainParams, rng: np.random.Generator) -> PolylineSurface:
    """Random piecewise-linear rough terrain (SPEC section 5).

    Line ``k`` spans ``[x_start + k P, x_start + k P + line_length]`` in X,
    ``P = line_length + connector_length``; its inclination is uniform in
    ``[-max_inclination_deg, max_inclination_deg]`` and its centre height is
    ``start_height`` for ``k = 0`` and the previous centre height plus a
    uniform value in ``[-max_height_step, max_height_step]`` otherwise.
    Consecutive lines are joined by connector segments (a line's end point to
    the next line's start point), ``connector_length`` long in X.

    Parameters
    ----------
    params : TerrainParams
    rng : numpy.random.Generator
        The only source of randomness: first all ``n`` inclinations are drawn,
        then the ``n - 1`` centre-height steps. The result is a deterministic
        function of the generator state.

    Returns
    -------
    PolylineSurface
        ``2 n`` vertices: the start and end point of each line, in order.
    """
    if not isinstance(params, TerrainParams):
        raise ConfigError(f"params: expected TerrainParams, got {type(params).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng: expected numpy.random.Generator, got {type(rng).__name__}")
    n = params.n_lines
    # abs(): a limit given as -0.0 passes the checks (it is >= 0) but numpy's uniform(0.0, -0.0) refuses it
    max_inc = abs(math.radians(params.max_inclination_deg))
    max_step = abs(params.max_height_step)
    inclinations = rng.uniform(-max_inc, max_inc, size=n)
    steps = rng.uniform(-max_step, max_step, size=n - 1)
    centres = params.start_height + np.concatenate([[0.0], np.cumsum(steps)])
    period = params.line_length + params.connector_length
    x0 = params.x_start + period * np.arange(n)
    x1 = x0 + params.line_length
    half_rise = 0.5 * params.line_length * np.tan(inclinations)
    xs = np.column_stack([x0, x1]).ravel()
    ys = np.column_stack([centres - half_rise, centres + half_rise]).ravel()
    return PolylineSurface(xs, ys)


def terrain_from_seed(seed: int, params: TerrainParams = TerrainParams()) -> PolylineSurface:
    """Rough terrain from an integer seed.

    Equivalent to ``generate_terrain(params, numpy.random.default_rng(seed))``;
    the same seed always yields the same terrain.

    Parameters
    ----------
    seed : int
        Non-negative integer seed.
    params : TerrainParams, optional
        Defaults to ``TerrainParams()`` (the paper's terrain).

    Returns
    -------
    PolylineSurface
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")
    return generate_terrain(params, np.random.default_rng(int(seed)))
