"""Rough 3-D terrain: a height map ``z = h(x, y)`` of randomly tilted square facets (paper sec. 5.1 in space).

The paper's planar terrain is a chain of 9 mm "lines" with random inclinations
in [-30, 30] deg, each centre 10 mm at most above or below the previous one,
joined by 1 mm connecting segments. In space the lines become square
**facets** (9 mm by 9 mm by default) on a grid with 1 mm gaps:

* each facet is a plane through its centre ``(xc, yc, c)``, with inclination
  ``alpha_x`` along x and ``alpha_y`` along y, each uniform in
  ``[-max_inclination, max_inclination]`` (``z = c + tan(alpha_x) (x - xc) +
  tan(alpha_y) (y - yc)``);
* centre heights: along the first row a random walk, ``c[i] = c[i-1] + U(-s, s)``
  (the paper's rule); every further facet ``c[i, j] = (c[i-1, j] + c[i, j-1]) / 2
  + U(-s, s)`` (its first column from the facet below), so that each step to a
  neighbour stays of the paper's size (**inferred**: the paper's terrain is planar);
* in a gap the height blends linearly between the facets on either side,
  evaluated at their edges (bilinearly at the corners where four meet): the
  surface is continuous, and inside a facet it is exactly the facet's plane.

With one row of facets and no cross inclination, ``h(x, y)`` is the planar
terrain of :func:`reactionless.surface.terrain_from_seed` with the same seed for
every ``y`` (its height axis, the planar ``y``, is ``z`` here): the planar
terrain is this one's special case (tested).

Random draws, in this order (a deterministic function of the generator): the
``nx * ny`` inclinations along x (row by row), the first row's ``nx - 1`` height
steps, then the inclinations along y, then the remaining height steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import check_number
from ..errors import ConfigError

__all__ = ["TerrainParams3D", "FacetTerrain", "generate_terrain_3d", "terrain_3d_from_seed", "surface_frame"]


MAX_FACETS = 1_000_000  # a bound on the facets of a terrain (the default has 6000)
#: The largest length or height [m] a terrain's settings may give (a kilometre: far beyond any robot's reach).
MAX_EXTENT = 1000.0


@dataclass(frozen=True)
class TerrainParams3D:
    """Parameters of the facet terrain; defaults are the paper's ranges (sec. 5.1).

    ``facet`` and ``gap`` are the side of a facet and the gap between facets [m]
    (paper: 9 mm lines, 1 mm connectors); ``max_inclination_deg`` bounds each
    inclination (paper: 30); ``max_cross_inclination_deg`` the one along y
    (default the same; 0 makes every facet level across); ``max_height_step``
    bounds each centre-height step [m] (paper: 10 mm); the grid starts at
    ``(x_start, y_start)`` and covers at least ``length`` by ``width`` [m].
    """

    facet: float = 0.009
    gap: float = 0.001
    max_inclination_deg: float = 30.0
    max_cross_inclination_deg: float | None = None
    max_height_step: float = 0.010
    x_start: float = -0.3
    y_start: float = -0.3
    length: float = 1.0
    width: float = 0.6
    start_height: float = 0.0

    def __post_init__(self) -> None:
        for name in ("facet", "gap", "length", "width"):
            check_number(getattr(self, name), f"terrain.{name}", positive=True)
        for name in ("x_start", "y_start", "start_height"):
            check_number(getattr(self, name), f"terrain.{name}")
        check_number(self.max_height_step, "terrain.max_height_step", nonneg=True)
        for name in ("facet", "gap", "length", "width", "x_start", "y_start", "start_height", "max_height_step"):
            if abs(getattr(self, name)) > MAX_EXTENT:  # heights of 1e300 overflowed deep inside the walks
                raise ConfigError(f"terrain.{name}: at most {MAX_EXTENT:g} m in size, got {getattr(self, name)!r}")
        for name in ("max_inclination_deg", "max_cross_inclination_deg"):
            value = getattr(self, name)
            if value is None and name.startswith("max_cross"):
                continue
            if not 0.0 <= check_number(value, f"terrain.{name}") < 90.0:
                raise ConfigError(f"terrain.{name}: must lie in [0, 90), got {value!r}")
        facets = self.count(self.length) * self.count(self.width)
        if facets > MAX_FACETS:
            raise ConfigError(f"terrain: {self.length!r} m by {self.width!r} m in facets of {self.facet!r} m needs "
                              f"{facets:.3g} facets, more than a terrain may have ({MAX_FACETS})")

    @property
    def cross_inclination_deg(self) -> float:
        return self.max_inclination_deg if self.max_cross_inclination_deg is None else self.max_cross_inclination_deg

    def count(self, extent: float) -> int:
        period = self.facet + self.gap
        return max(1, math.ceil((extent + self.gap) / period - 1e-12))


@dataclass(frozen=True, eq=False)
class FacetTerrain:
    """A height map of planar facets on a grid, blended linearly across the gaps.

    ``x0``/``y0`` (nx,)/(ny,) are the facets' lower edges, ``size`` their side,
    ``centre`` (ny, nx) the centre heights, ``slope_x``, ``slope_y`` (ny, nx) the
    planes' slopes (tangents of the inclinations). Outside the grid the outer
    facets' planes extend.
    """

    x0: np.ndarray
    y0: np.ndarray
    size: float
    centre: np.ndarray
    slope_x: np.ndarray
    slope_y: np.ndarray

    def _weights(self, starts: np.ndarray, u: float):
        """(index a, index b, weight of b, d weight/du, clamped u for a, for b, du_a/du, du_b/du)."""
        ends = starts + self.size
        k = int(np.searchsorted(starts, u, side="right")) - 1
        if k < 0:
            return 0, 0, 0.0, 0.0, u, u, 1.0, 1.0  # before the first facet: its plane extends
        if u <= ends[k] or k == len(starts) - 1:
            return k, k, 0.0, 0.0, u, u, 1.0, 1.0  # on facet k (or beyond the last: it extends)
        gap = starts[k + 1] - ends[k]
        wb = (u - ends[k]) / gap
        return k, k + 1, wb, 1.0 / gap, ends[k], starts[k + 1], 0.0, 0.0

    def _plane(self, j: int, i: int, x: float, y: float) -> tuple[float, float, float]:
        xc, yc = self.x0[i] + 0.5 * self.size, self.y0[j] + 0.5 * self.size
        sx, sy = self.slope_x[j, i], self.slope_y[j, i]
        return self.centre[j, i] + sx * (x - xc) + sy * (y - yc), sx, sy

    def height_and_gradient(self, x: float, y: float) -> tuple[float, np.ndarray]:
        """``h(x, y)`` and ``(dh/dx, dh/dy)``."""
        ia, ib, wx, dwx, xa, xb, dxa, dxb = self._weights(self.x0, float(x))
        ja, jb, wy, dwy, ya, yb, dya, dyb = self._weights(self.y0, float(y))
        h, gx, gy = 0.0, 0.0, 0.0
        for i, px, wi, dwi, dpx in ((ia, xa, 1.0 - wx, -dwx, dxa), (ib, xb, wx, dwx, dxb)):
            for j, py, wj, dwj, dpy in ((ja, ya, 1.0 - wy, -dwy, dya), (jb, yb, wy, dwy, dyb)):
                if wi == 0.0 and dwi == 0.0 or wj == 0.0 and dwj == 0.0:
                    continue
                z, sx, sy = self._plane(j, i, px, py)
                h += wi * wj * z
                gx += dwi * wj * z + wi * wj * sx * dpx
                gy += wi * dwj * z + wi * wj * sy * dpy
        return h, np.array([gx, gy])

    def height(self, x: float, y: float) -> float:
        return self.height_and_gradient(x, y)[0]

    def normal(self, x: float, y: float) -> np.ndarray:
        """Unit outward normal (pointing away from the rock, +z side) at ``(x, y)``."""
        _, g = self.height_and_gradient(x, y)
        n = np.array([-g[0], -g[1], 1.0])
        return n / np.linalg.norm(n)

    def point(self, x: float, y: float) -> np.ndarray:
        """The surface point above/below ``(x, y)``."""
        return np.array([x, y, self.height(x, y)])

    def grip_point(self, x: float, y: float, *, margin: float = 0.001) -> tuple[float, float]:
        """Where a gripper aiming at ``(x, y)`` grips: on the nearest facet, at least ``margin`` from its edges.

        The gaps between facets are steps up to ~85 deg steep; a gripper does not
        grip those (the planar walk's rule, ``reactionless.gait.grip_x``, in 2-D).
        """
        def snap(starts: np.ndarray, u: float) -> float:
            lo, hi = starts + margin, starts + self.size - margin
            cand = np.clip(u, lo, hi)
            return float(cand[np.argmin(np.abs(cand - u))])

        return snap(self.x0, float(x)), snap(self.y0, float(y))

    @classmethod
    def flat(cls, z0: float = 0.0) -> "FacetTerrain":
        """A level plane ``z = z0``."""
        one = np.ones((1, 1))
        return cls(np.array([-1e3]), np.array([-1e3]), 2e3, z0 * one, 0.0 * one, 0.0 * one)


def surface_frame(normal: np.ndarray, travel: np.ndarray = (1.0, 0.0, 0.0)) -> np.ndarray:
    """Rotation whose columns are ``(t1, t2, n)`` at a grip (SPEC section 9).

    ``t1`` is the direction of ``travel`` projected on the surface, ``n`` the
    outward normal, ``t2 = n x t1``. The reaction's surface components are
    ``R^T f``.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    d = np.asarray(travel, dtype=float)
    t1 = d - (d @ n) * n
    if np.linalg.norm(t1) < 1e-9:
        raise ConfigError("surface_frame: the direction of travel is along the normal")
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, np.cross(n, t1), n])


def generate_terrain_3d(params: TerrainParams3D, rng: np.random.Generator) -> FacetTerrain:
    """Random facet terrain (see the module's docstring for the draws and their order)."""
    if not isinstance(params, TerrainParams3D):
        raise ConfigError(f"params: expected TerrainParams3D, got {type(params).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"rng: expected numpy.random.Generator, got {type(rng).__name__}")
    nx, ny = params.count(params.length), params.count(params.width)
    period = params.facet + params.gap
    # abs(): a limit given as -0.0 passes the checks (it is >= 0) but numpy's uniform(0.0, -0.0) refuses it
    a = abs(math.radians(params.max_inclination_deg))
    incl_x = rng.uniform(-a, a, size=(ny, nx))
    s = abs(params.max_height_step)
    first_steps = rng.uniform(-s, s, size=nx - 1)
    b = math.radians(params.cross_inclination_deg)
    incl_y = rng.uniform(-b, b, size=(ny, nx)) if b > 0.0 else np.zeros((ny, nx))
    centre = np.empty((ny, nx))
    centre[0] = params.start_height + np.concatenate([[0.0], np.cumsum(first_steps)])
    if ny > 1:
        steps = rng.uniform(-s, s, size=(ny - 1, nx))
        for j in range(1, ny):
            centre[j, 0] = centre[j - 1, 0] + steps[j - 1, 0]
            for i in range(1, nx):
                centre[j, i] = 0.5 * (centre[j - 1, i] + centre[j, i - 1]) + steps[j - 1, i]
    x0 = params.x_start + period * np.arange(nx)
    y0 = params.y_start + period * np.arange(ny)
    return FacetTerrain(x0, y0, params.facet, centre, np.tan(incl_x), np.tan(incl_y))


def terrain_3d_from_seed(seed: int, params: TerrainParams3D = TerrainParams3D()) -> FacetTerrain:
    """``generate_terrain_3d(params, numpy.random.default_rng(seed))``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed: expected a non-negative integer, got {seed!r}")
    return generate_terrain_3d(params, np.random.default_rng(int(seed)))
