"""Further tests of reactionless.surface: error messages, boundaries, worked geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless.errors import ConfigError
from reactionless.surface import PolylineSurface, TerrainParams

FLAT = math.pi / 2  # outward normal of a horizontal floor
UP_45 = 3 * math.pi / 4  # normal of a line rising 45 deg towards +X (slope 1)


def _normal_for_slope(slope: float) -> float:
    """Outward normal angle of a line of the given slope dh/dx."""
    return math.pi / 2 + math.atan(slope)


def _good_args(**kwargs):
    args = {
        "start_xy": [0.04, 0.03],
        "start_normal_angle": FLAT,
        "target_xy": [0.14, 0.025],
        "target_normal_angle": _normal_for_slope(0.25),
    }
    args.update(kwargs)
    return args


# ------------------------------------------------------------------- flat
def test_flat_default_height_is_zero():
    """flat() without arguments is the floor y = 0 over x in [-1, 1]."""
    s = PolylineSurface.flat()
    np.testing.assert_array_equal(s.xs, [-1.0, 1.0])
    np.testing.assert_array_equal(s.ys, [0.0, 0.0])
    assert s.height(0.37) == 0.0


# ------------------------------------------------- from_tip_poses messages
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"start_xy": [[0.04, 0.03]]}, r"^start_xy: expected a 1-D array"),
        ({"start_xy": [0.04, math.nan]}, r"^start_xy: all values must be finite"),
        ({"target_xy": [0.14, math.nan]}, r"^target_xy: all values must be finite"),
        ({"target_xy": [[0.14, 0.025]]}, r"^target_xy: expected a 1-D array"),
        ({"target_xy": [0.14, 0.025, 0.0]}, r"^target_xy: expected shape \(2,\)"),
        ({"start_normal_angle": -1.0}, r"^start_normal_angle: outward normal must point upwards"),
        ({"target_normal_angle": 4.0}, r"^target_normal_angle: outward normal must point upwards"),
    ],
)
def test_from_tip_poses_messages_start_with_the_field(kwargs, pattern):
    """Each validation error message starts with the exact name of the bad argument."""
    with pytest.raises(ConfigError, match=pattern):
        PolylineSurface.from_tip_poses(**_good_args(**kwargs))


@pytest.mark.parametrize("which", ["start_normal_angle", "target_normal_angle"])
@pytest.mark.parametrize("angle", [0.0, 1e-12, math.pi])
def test_normal_with_sin_at_most_1e_minus_12_is_refused(which, angle):
    """A normal with sin(angle) <= 1e-12 (sin(1e-12) == 1e-12 exactly) is refused."""
    assert math.sin(angle) <= 1e-12
    with pytest.raises(ConfigError, match=rf"^{which}: outward normal must point upwards"):
        PolylineSurface.from_tip_poses(**_good_args(**{which: angle}))


def test_normal_just_above_the_sin_limit_is_accepted():
    """A normal with sin(angle) slightly above 1e-12 is accepted (a very steep line)."""
    s = PolylineSurface.from_tip_poses(**_good_args(target_normal_angle=1e-11))
    assert s.height(0.14) == pytest.approx(0.025)


@pytest.mark.parametrize("extension", [0.0, -0.1, -1e-300])
def test_extension_must_be_positive(extension):
    """extension <= 0 (0 included) is refused with a message naming it."""
    with pytest.raises(ConfigError, match=r"^extension: must be positive, got "):
        PolylineSurface.from_tip_poses(**_good_args(extension=extension))


@pytest.mark.parametrize("extension", [math.inf, -math.inf, math.nan, "0.5", None, True])
def test_extension_must_be_a_finite_number(extension):
    """Not a finite number (a string, None, a bool, inf, nan): one ConfigError naming extension."""
    with pytest.raises(ConfigError, match=r"^extension: expected a (finite )?number, got "):
        PolylineSurface.from_tip_poses(**_good_args(extension=extension))


@pytest.mark.parametrize("field", ["start_normal_angle", "target_normal_angle"])
def test_a_normal_angle_that_is_not_a_number_names_its_field(field):
    with pytest.raises(ConfigError, match=rf"^{field}: expected a number, got 'up'"):
        PolylineSurface.from_tip_poses(**_good_args(**{field: "up"}))


def test_flat_refuses_a_height_that_is_not_finite_naming_y0():
    with pytest.raises(ConfigError, match=r"^y0: expected a finite number"):
        PolylineSurface.flat(math.nan)


@pytest.mark.parametrize(
    ("start", "target"),
    [
        ([0.03, 0.01], [0.03, 0.05]),  # same (non-zero) X
        ([-0.02, 0.04], [-0.02, -0.01]),
        ([0.03, 0.01], [0.03 + 5e-13, 0.05]),  # closer than 1e-12 in X
    ],
)
def test_equal_x_is_refused_with_its_message(start, target):
    """Tip positions whose X coordinates differ by less than 1e-12 are refused."""
    with pytest.raises(ConfigError, match=r"^target_xy: X coordinate must differ from start_xy's$"):
        PolylineSurface.from_tip_poses(start, FLAT, target, FLAT)


@pytest.mark.parametrize(
    ("start", "target"),
    [
        ([-0.05, 0.01], [0.05, 0.03]),  # x0 + x1 == 0
        ([0.02, 0.07], [0.07, 0.01]),  # x1 == y0
        ([0.0, 0.02], [1e-12, 0.03]),  # X differ by exactly 1e-12: the limit is strict
    ],
)
def test_distinct_x_is_accepted_and_joined_straight(start, target):
    """Points with distinct X (even exactly 1e-12 apart) on parallel floors are joined straight."""
    s = PolylineSurface.from_tip_poses(start, FLAT, target, FLAT, extension=0.3)
    np.testing.assert_allclose(s.xs, [start[0] - 0.3, start[0], target[0], target[0] + 0.3])
    np.testing.assert_allclose(s.ys, [start[1], start[1], target[1], target[1]], atol=1e-15)


# ----------------------------------------------- from_tip_poses geometry
# Worked example: left tip (0.04, 0.03) on a line of slope -1/2, right tip
# (0.14, 0.025) on a line of slope +1/4, extension 0.2 m.
#   left line:  y = 0.03  - 0.5  (x - 0.04)
#   right line: y = 0.025 + 0.25 (x - 0.14)
#   intersection: 0.05 - 0.5 x = -0.01 + 0.25 x  ->  x = 0.08, y = 0.01
#   left extension end:  x = 0.04 - 0.2 = -0.16, y = 0.03 + 0.5 * 0.2 = 0.13
#   right extension end: x = 0.14 + 0.2 = 0.34,  y = 0.025 + 0.25 * 0.2 = 0.075
LEFT, RIGHT = (0.04, 0.03), (0.14, 0.025)
S_LEFT, S_RIGHT = -0.5, 0.25
WORKED_XS = [-0.16, 0.04, 0.08, 0.14, 0.34]
WORKED_YS = [0.13, 0.03, 0.01, 0.025, 0.075]


def test_from_tip_poses_worked_vertices():
    """Vertices of the worked valley example equal the hand-computed ones."""
    s = PolylineSurface.from_tip_poses(
        LEFT, _normal_for_slope(S_LEFT), RIGHT, _normal_for_slope(S_RIGHT), extension=0.2
    )
    np.testing.assert_allclose(s.xs, WORKED_XS, rtol=0, atol=1e-14)
    np.testing.assert_allclose(s.ys, WORKED_YS, rtol=0, atol=1e-14)
    # a valley: the surface is the upper envelope of the two lines
    x = np.linspace(-0.3, 0.5, 161)
    lines = np.maximum(0.03 + S_LEFT * (x - 0.04), 0.025 + S_RIGHT * (x - 0.14))
    np.testing.assert_allclose(s.height(x), lines, atol=1e-14)


def test_from_tip_poses_worked_vertices_given_right_to_left():
    """The same two poses given right-to-left give the same hand-computed vertices."""
    s = PolylineSurface.from_tip_poses(
        RIGHT, _normal_for_slope(S_RIGHT), LEFT, _normal_for_slope(S_LEFT), extension=0.2
    )
    np.testing.assert_allclose(s.xs, WORKED_XS, rtol=0, atol=1e-14)
    np.testing.assert_allclose(s.ys, WORKED_YS, rtol=0, atol=1e-14)


# Intersection close to a tip: left tip (1, -1.5) on a horizontal floor,
# right tip (3, y1) on a 45 deg line (slope 1); the lines cross at
# x_k = 3 - (y1 + 1.5). It is kept as a vertex only if it lies more than
# 1e-9 * span = 2e-9 inside the interval (1, 3); otherwise the points are
# joined by a straight segment (4 vertices).
def _near_start(offset: float) -> PolylineSurface:
    y1 = 1.5 - (1.0 + offset)  # crossing at x_k = 1 + offset
    return PolylineSurface.from_tip_poses([1.0, -1.5], FLAT, [3.0, y1], UP_45, extension=0.5)


def test_intersection_well_inside_the_tolerance_is_dropped():
    """A crossing 1e-9 (half the 2e-9 tolerance) right of the start tip is not a vertex."""
    s = _near_start(1e-9)
    np.testing.assert_allclose(s.xs, [0.5, 1.0, 3.0, 3.5], rtol=0, atol=1e-15)


def test_intersection_just_beyond_the_tolerance_is_kept():
    """A crossing 3e-9 (1.5 tolerances) right of the start tip is kept as a vertex."""
    s = _near_start(3e-9)
    assert s.xs.size == 5
    np.testing.assert_allclose(s.xs, [0.5, 1.0, 1.0 + 3e-9, 3.0, 3.5], rtol=0, atol=1e-15)
    assert s.ys[2] == pytest.approx(-1.5, abs=1e-15)


def test_intersection_exactly_on_the_start_tolerance_is_dropped():
    """A crossing computed exactly at 1 + 1e-9 * span (float) is not strictly inside: dropped."""
    # y1 chosen so that the crossing evaluates to exactly 1.000000002 in float
    s = PolylineSurface.from_tip_poses([1.0, -1.5], FLAT, [3.0, 0.49999999799999967], UP_45)
    np.testing.assert_allclose(s.xs, [0.5, 1.0, 3.0, 3.5], rtol=0, atol=1e-15)


def test_intersection_exactly_on_the_target_tolerance_is_dropped():
    """A crossing computed exactly at 3 - 1e-9 * span (float) is not strictly inside: dropped."""
    # left line rises 45 deg from (1, -1.5); right floor at y = 0.5 - 2e-9
    # crossing at x = 1 + (0.5 - 2e-9 + 1.5) = 3 - 2e-9, exactly in float
    s = PolylineSurface.from_tip_poses([1.0, -1.5], UP_45, [3.0, 0.499999998], FLAT)
    np.testing.assert_allclose(s.xs, [0.5, 1.0, 3.0, 3.5], rtol=0, atol=1e-15)


# ------------------------------------------------------------ TerrainParams
@pytest.mark.parametrize("field", ["line_length", "connector_length", "length"])
def test_terrain_lengths_zero_is_refused(field):
    """line_length, connector_length and length must be > 0: the value 0 is refused."""
    with pytest.raises(ConfigError, match=rf"^{field}: must be positive, got 0\.0$"):
        TerrainParams(**{field: 0.0})


# ---------------------------------------------------------------------------- the surface's own contract
def test_vertex_arrays_are_read_only_float_copies():
    """xs, ys and the slopes are converted to float, copied and made read-only (a surface cannot change)."""
    xs, ys = [0, 1, 3], [0, 2, 2]
    s = PolylineSurface(xs, ys)
    for arr in (s.xs, s.ys):
        assert isinstance(arr, np.ndarray) and arr.dtype == np.float64
        with pytest.raises(ValueError):
            arr[0] = 5.0
    assert s.ys.tolist() == [0.0, 2.0, 2.0] and ys == [0, 2, 2]
    slopes = [v for v in vars(s).values() if isinstance(v, np.ndarray) and v is not s.xs and v is not s.ys]
    assert slopes, "the segment slopes are kept"
    for arr in slopes:
        with pytest.raises(ValueError):
            arr[0] = 5.0


def test_vertex_errors_name_xs_and_ys():
    with pytest.raises(ConfigError, match=r"^xs: must be strictly increasing$"):
        PolylineSurface([0.0, 0.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(ConfigError, match=r"^ys: "):
        PolylineSurface([0.0, 1.0], [0.0, "a"])
    with pytest.raises(ConfigError, match=r"^xs: "):
        PolylineSurface([0.0, math.nan], [0.0, 1.0])


def test_generate_terrain_names_the_wrong_type():
    from reactionless.surface import TerrainParams, generate_terrain

    with pytest.raises(ConfigError, match=r"^params: expected TerrainParams, got dict$"):
        generate_terrain({}, np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"^rng: expected numpy.random.Generator, got int$"):
        generate_terrain(TerrainParams(), 3)


def test_scalar_queries_return_floats_and_arrays_return_arrays():
    """Each query gives a Python float for a scalar x and an array of the same shape for an array x."""
    s = PolylineSurface([0.0, 1.0, 2.0], [0.0, 1.0, 0.5])
    for query in (s.height, s.slope, s.slope_angle, s.normal_angle):
        assert type(query(0.5)) is float
        out = query(np.array([0.5, 1.5]))
        assert isinstance(out, np.ndarray) and out.shape == (2,)
    assert s.normal_angle(0.5) == pytest.approx(math.atan(1.0) + math.pi / 2)
    assert s.height(1) == 1.0 and s.height([0, 2]).tolist() == [0.0, 0.5]  # ints are fine
    d = s.height_above([0.5, 2.0])
    assert type(d) is float and d == pytest.approx(1.5)
    with pytest.raises(ValueError, match=r"^points must have shape \(k, 2\), got \(3,\)$"):
        s.height_above([1.0, 2.0, 3.0])
