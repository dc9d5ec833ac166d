"""Tests of reactionless.surface: polyline height maps and the random terrain."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reactionless.errors import ConfigError
from reactionless.surface import (
    PolylineSurface,
    TerrainParams,
    generate_terrain,
    terrain_from_seed,
)

FAST = settings(max_examples=20, deadline=None)


def _lines(surface: PolylineSurface):
    """Start/end vertices of the terrain's lines, shapes (n, 2) each."""
    pts = np.column_stack([surface.xs, surface.ys])
    return pts[0::2], pts[1::2]


# ------------------------------------------------------------ PolylineSurface
def test_height_interpolates_and_extends_linearly():
    s = PolylineSurface(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 0.0]))
    assert s.height(0.5) == pytest.approx(0.5)
    assert s.height(1.5) == pytest.approx(0.5)
    assert s.height(-1.0) == pytest.approx(-1.0)  # first segment extended
    assert s.height(3.0) == pytest.approx(-1.0)  # last segment extended
    h = s.height(np.array([[0.25, 1.0], [1.75, 2.5]]))
    assert h.shape == (2, 2)
    np.testing.assert_allclose(h, [[0.25, 1.0], [0.25, -0.5]])
    assert isinstance(s.height(0.3), float)


def test_slope_angle_at_vertex_uses_right_segment():
    s = PolylineSurface(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 1.0]))
    assert s.slope_angle(1.0) == pytest.approx(0.0)
    assert s.slope_angle(0.0) == pytest.approx(math.pi / 4)
    assert s.slope_angle(0.999) == pytest.approx(math.pi / 4)
    assert s.slope_angle(2.0) == pytest.approx(0.0)  # last vertex: last segment
    np.testing.assert_allclose(s.slope_angle([-5.0, 1.0, 7.0]), [math.pi / 4, 0.0, 0.0])


def test_tangent_normal_of_a_slope():
    s = PolylineSurface(np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    r = math.sqrt(0.5)
    np.testing.assert_allclose(s.tangent(0.5), [r, r])
    np.testing.assert_allclose(s.normal(0.5), [-r, r])
    assert s.normal_angle(0.5) == pytest.approx(3 * math.pi / 4)
    assert s.normal(np.array([0.1, 0.2, 0.3])).shape == (3, 2)


@FAST
@given(seed=st.integers(0, 10_000), x=st.lists(st.floats(-0.5, 0.8), min_size=1, max_size=20))
def test_normal_is_unit_and_perpendicular_to_tangent(seed, x):
    s = terrain_from_seed(seed)
    xa = np.array(x)
    t, n = s.tangent(xa), s.normal(xa)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(t * n, axis=1), 0.0, atol=1e-12)
    assert np.all(t[:, 0] > 0.0)  # tangent points to +X
    assert np.all(n[:, 1] > 0.0)  # normal points up, out of the ground
    # normal is the tangent turned +90 deg
    np.testing.assert_allclose(n, np.column_stack([-t[:, 1], t[:, 0]]), atol=1e-12)


@FAST
@given(seed=st.integers(0, 10_000), x=st.floats(-0.3, 0.7), dy=st.floats(-0.05, 0.05))
def test_height_above_sign(seed, x, dy):
    s = terrain_from_seed(seed)
    p = np.array([[x, s.height(x) + dy]])
    h = s.height_above(p)
    assert h.shape == (1,)
    assert h[0] == pytest.approx(dy, abs=1e-12)


def test_height_above_points_above_and_below():
    s = PolylineSurface.flat(0.1)
    np.testing.assert_allclose(s.height_above(np.array([[0.0, 0.3], [0.5, -0.2], [2.0, 0.1]])), [0.2, -0.3, 0.0])


def test_flat_surface():
    s = PolylineSurface.flat(0.2, x_range=(-2.0, 3.0))
    np.testing.assert_allclose(s.xs, [-2.0, 3.0])
    assert s.height(10.0) == pytest.approx(0.2)
    np.testing.assert_allclose(s.normal(0.0), [0.0, 1.0])
    with pytest.raises(ConfigError, match="x_range"):
        PolylineSurface.flat(0.0, x_range=(1.0, 1.0))


def test_arrays_are_read_only_copies():
    xs = np.array([0.0, 1.0])
    s = PolylineSurface(xs, np.array([0.0, 0.0]))
    xs[0] = -5.0
    assert s.xs[0] == 0.0
    with pytest.raises(ValueError):
        s.xs[0] = 3.0


@pytest.mark.parametrize(
    ("xs", "ys", "field"),
    [
        ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], "xs"),  # not strictly increasing
        ([1.0, 0.0], [0.0, 0.0], "xs"),
        ([0.0], [0.0], "xs"),  # too few vertices
        ([0.0, 1.0], [0.0, 0.0, 0.0], "ys"),  # shape mismatch
        ([0.0, 1.0], [0.0, np.nan], "ys"),
        ([[0.0, 1.0]], [0.0, 1.0], "xs"),  # not 1-D
        (["a", "b"], [0.0, 1.0], "xs"),
    ],
)
def test_polyline_validation_names_the_field(xs, ys, field):
    with pytest.raises(ConfigError, match=field):
        PolylineSurface(xs, ys)


# ------------------------------------------------------------ from_tip_poses
def test_from_tip_poses_air_floating_geometry():
    start, target = np.array([0.0, 0.0]), np.array([0.08, 0.04])
    s = PolylineSurface.from_tip_poses(start, math.pi / 2, target, math.radians(120.0))
    assert s.height(0.0) == pytest.approx(0.0, abs=1e-15)
    assert s.height(0.08) == pytest.approx(0.04)
    np.testing.assert_allclose(s.normal(0.0), [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(s.normal(0.08 - 1e-6), [math.cos(math.radians(120)), math.sin(math.radians(120))])
    np.testing.assert_allclose(s.normal(0.08), s.normal(0.5))
    # the upper envelope of the two lines
    x = np.linspace(-0.5, 0.58, 201)
    line0 = np.zeros_like(x)
    line1 = 0.04 + math.tan(math.radians(30.0)) * (x - 0.08)
    np.testing.assert_allclose(s.height(x), np.maximum(line0, line1), atol=1e-12)
    # kink at the intersection, extensions 0.5 m beyond the points
    assert s.xs[0] == pytest.approx(-0.5)
    assert s.xs[-1] == pytest.approx(0.58)
    assert np.any(np.isclose(s.xs, 0.08 - 0.04 / math.tan(math.radians(30.0))))


def test_from_tip_poses_order_independent():
    a = PolylineSurface.from_tip_poses([0.0, 0.0], math.pi / 2, [0.08, 0.04], math.radians(120.0))
    b = PolylineSurface.from_tip_poses([0.08, 0.04], math.radians(120.0), [0.0, 0.0], math.pi / 2)
    np.testing.assert_allclose(a.xs, b.xs)
    np.testing.assert_allclose(a.ys, b.ys)


def test_from_tip_poses_parallel_fallback_joins_points():
    # both floors horizontal at different heights: parallel lines
    s = PolylineSurface.from_tip_poses([0.0, 0.0], math.pi / 2, [0.1, 0.02], math.pi / 2)
    assert s.height(0.0) == pytest.approx(0.0)
    assert s.height(0.1) == pytest.approx(0.02)
    assert s.height(0.05) == pytest.approx(0.01)  # straight join
    assert s.height(-0.3) == pytest.approx(0.0)
    assert s.height(0.4) == pytest.approx(0.02)


def test_from_tip_poses_ridge_passes_through_both_points():
    # start line rises, target line falls: a ridge between them
    s = PolylineSurface.from_tip_poses([0.0, 0.0], math.radians(135.0), [0.1, 0.0], math.radians(45.0))
    assert s.height(0.0) == pytest.approx(0.0, abs=1e-12)
    assert s.height(0.1) == pytest.approx(0.0, abs=1e-12)
    assert s.height(0.05) == pytest.approx(0.05)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"start_normal_angle": -math.pi / 2}, "start_normal_angle"),
        ({"target_normal_angle": 0.0}, "target_normal_angle"),
        ({"target_xy": [0.0, 0.1]}, "target_xy"),
        ({"start_xy": [0.0, 0.0, 0.0]}, "start_xy"),
    ],
)
def test_from_tip_poses_validation(kwargs, field):
    args = {
        "start_xy": [0.0, 0.0],
        "start_normal_angle": math.pi / 2,
        "target_xy": [0.08, 0.04],
        "target_normal_angle": math.radians(120.0),
    }
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        PolylineSurface.from_tip_poses(**args)


# ------------------------------------------------------------------- terrain
def test_terrain_segment_lengths_alternate():
    s = terrain_from_seed(3)
    dx = np.diff(s.xs)
    assert dx.size % 2 == 1
    np.testing.assert_allclose(dx[0::2], 0.009, atol=1e-12)
    np.testing.assert_allclose(dx[1::2], 0.001, atol=1e-12)


def test_terrain_covers_requested_range():
    p = TerrainParams()
    s = terrain_from_seed(0, p)
    assert s.xs[0] == pytest.approx(p.x_start)
    assert s.xs[-1] >= p.x_start + p.length - 1e-12
    assert s.xs[-1] < p.x_start + p.length + p.line_length + p.connector_length


def test_terrain_inclinations_and_centre_steps_within_limits():
    for seed in range(5):
        s = terrain_from_seed(seed)
        a, b = _lines(s)
        incl = np.degrees(np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0]))
        assert np.all(np.abs(incl) <= 30.0 + 1e-9)
        centres = 0.5 * (a[:, 1] + b[:, 1])
        assert centres[0] == pytest.approx(0.0, abs=1e-15)
        steps = np.diff(centres)
        assert np.all(np.abs(steps) <= 0.010 + 1e-12)
        # and they are actually spread over the ranges, not degenerate
        assert np.ptp(incl) > 40.0
        assert np.ptp(steps) > 0.015


def test_terrain_is_continuous():
    s = terrain_from_seed(11)
    d = 1e-9
    left = s.height(s.xs[1:] - d)
    right = s.height(s.xs[:-1] + d)
    np.testing.assert_allclose(left, s.ys[1:], atol=1e-6)
    np.testing.assert_allclose(right, s.ys[:-1], atol=1e-6)
    np.testing.assert_allclose(s.height(s.xs), s.ys, atol=1e-15)


def test_terrain_deterministic_per_seed():
    a, b, c = terrain_from_seed(7), terrain_from_seed(7), terrain_from_seed(8)
    np.testing.assert_array_equal(a.xs, b.xs)
    np.testing.assert_array_equal(a.ys, b.ys)
    np.testing.assert_array_equal(a.xs, c.xs)  # same X layout
    assert not np.array_equal(a.ys, c.ys)
    g = generate_terrain(TerrainParams(), np.random.default_rng(7))
    np.testing.assert_array_equal(g.ys, a.ys)


def test_generate_terrain_uses_only_the_given_generator():
    rng1, rng2 = np.random.default_rng(5), np.random.default_rng(5)
    a = generate_terrain(TerrainParams(length=0.2), rng1)
    b = generate_terrain(TerrainParams(length=0.2), rng2)
    np.testing.assert_array_equal(a.ys, b.ys)
    # a generator that has already been used gives another terrain
    c = generate_terrain(TerrainParams(length=0.2), rng1)
    assert not np.array_equal(a.ys, c.ys)


@FAST
@given(
    seed=st.integers(0, 2**32 - 1),
    line=st.floats(0.001, 0.05),
    conn=st.floats(0.0005, 0.01),
    inc=st.floats(0.0, 60.0),
    step=st.floats(0.0, 0.05),
    h0=st.floats(-1.0, 1.0),
)
def test_terrain_properties_hold_for_any_parameters(seed, line, conn, inc, step, h0):
    p = TerrainParams(
        line_length=line,
        connector_length=conn,
        max_inclination_deg=inc,
        max_height_step=step,
        length=0.3,
        start_height=h0,
    )
    s = generate_terrain(p, np.random.default_rng(seed))
    dx = np.diff(s.xs)
    np.testing.assert_allclose(dx[0::2], line, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dx[1::2], conn, rtol=1e-9, atol=1e-12)
    a, b = _lines(s)
    slope = (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
    assert np.all(np.abs(slope) <= math.tan(math.radians(inc)) * (1 + 1e-9) + 1e-12)
    centres = 0.5 * (a[:, 1] + b[:, 1])
    assert centres[0] == pytest.approx(h0, abs=1e-12)
    assert np.all(np.abs(np.diff(centres)) <= step + 1e-12)
    assert s.xs[-1] >= p.x_start + p.length - 1e-12


@pytest.mark.parametrize(
    "field",
    ["line_length", "connector_length", "max_inclination_deg", "max_height_step", "length"],
)
def test_terrain_params_validation_names_the_field(field):
    bad = {"max_inclination_deg": 90.0}.get(field, -1.0)
    with pytest.raises(ConfigError, match=field):
        TerrainParams(**{field: bad})


@pytest.mark.parametrize("field", ["x_start", "start_height", "line_length"])
def test_terrain_params_rejects_non_numbers(field):
    with pytest.raises(ConfigError, match=field):
        TerrainParams(**{field: float("nan")})
    with pytest.raises(ConfigError, match=field):
        TerrainParams(**{field: "0.1"})


def test_generate_terrain_argument_checks():
    with pytest.raises(ConfigError, match="rng"):
        generate_terrain(TerrainParams(), 3)
    with pytest.raises(ConfigError, match="params"):
        generate_terrain({"line_length": 0.009}, np.random.default_rng(0))
    with pytest.raises(ConfigError, match="seed"):
        terrain_from_seed(-1)
    with pytest.raises(ConfigError, match="seed"):
        terrain_from_seed(1.5)


def test_a_limit_of_minus_zero_gives_the_same_terrain_as_zero():
    """``max_inclination_deg = -0.0`` and ``max_height_step = -0.0`` pass the checks (they are >= 0); the terrain
    is the one of 0.0, not numpy's ``high - low < 0`` (found by the CLI fuzz)."""
    import numpy as np
    from reactionless.model.terrain import TerrainParams3D, generate_terrain_3d
    from reactionless.surface import TerrainParams, generate_terrain

    a = generate_terrain(TerrainParams(max_inclination_deg=-0.0, max_height_step=-0.0), np.random.default_rng(1))
    b = generate_terrain(TerrainParams(max_inclination_deg=0.0, max_height_step=0.0), np.random.default_rng(1))
    np.testing.assert_array_equal(a.xs, b.xs)
    np.testing.assert_array_equal(a.ys, b.ys)
    assert np.all(a.ys == 0.0)
    c = generate_terrain_3d(TerrainParams3D(max_inclination_deg=-0.0, max_height_step=-0.0), np.random.default_rng(1))
    d = generate_terrain_3d(TerrainParams3D(max_inclination_deg=0.0, max_height_step=0.0), np.random.default_rng(1))
    for name in ("centre", "slope_x", "slope_y"):
        np.testing.assert_array_equal(getattr(c, name), getattr(d, name))
    assert np.all(c.centre == 0.0) and np.all(c.slope_x == 0.0)


def test_height_above_and_slope_in_worked_numbers_and_against_the_single_queries():
    """The planner's one lookup of both: on the polyline (0, 0) (1, 1) (2, 1), the point (0.5, 0.2) is 0.3 below
    the surface on slope 1, (1.5, 1.25) 0.25 above on slope 0, a point at the vertex x = 1 takes the right segment
    and points beyond the ends the end segments extended; at random points it equals height_above and slope."""
    s = PolylineSurface(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 1.0]))
    pts = np.array([[0.5, 0.2], [1.5, 1.25], [1.0, 1.0], [-1.0, 0.0], [3.0, 2.0]])
    above, slope = s.height_above_and_slope(pts)
    np.testing.assert_allclose(above, [-0.3, 0.25, 0.0, 1.0, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(slope, [1.0, 0.0, 0.0, 1.0, 0.0])
    rng = np.random.default_rng(5)
    t = terrain_from_seed(2)
    pts = np.column_stack([rng.uniform(t.xs[0] - 0.1, t.xs[-1] + 0.1, 200), rng.uniform(-0.05, 0.05, 200)])
    pts[:20, 0] = t.xs[rng.integers(0, t.xs.size, 20)]  # exactly at vertices
    above, slope = t.height_above_and_slope(pts)
    np.testing.assert_array_equal(above, t.height_above(pts))
    np.testing.assert_array_equal(slope, t.slope(pts[:, 0]))
    for bad in (np.zeros(2), np.zeros((3, 3))):
        with pytest.raises(ValueError, match=rf"points must have shape \(k, 2\), got {re.escape(str(bad.shape))}"):
            t.height_above_and_slope(bad)
