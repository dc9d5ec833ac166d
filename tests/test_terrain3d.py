"""Tests of the 3-D facet terrain (:mod:`reactionless.model.terrain`).

Checked against: the planar terrain of :mod:`reactionless.surface` (its special
case, same seed, to 1e-15); central finite differences of the height (the
gradient and the normal, on facets, in gaps and at corners); the facets' own
planes (the height at a facet's points); the paper's ranges for the draws;
determinism (same seed, same bits; other seed, other terrain).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from reactionless.errors import ConfigError
from reactionless.model.terrain import (FacetTerrain, TerrainParams3D, generate_terrain_3d, surface_frame,
                                        terrain_3d_from_seed)
from reactionless.surface import terrain_from_seed

SMALL = TerrainParams3D(length=0.1, width=0.05, x_start=0.0, y_start=0.0)


@pytest.mark.parametrize("seed", [0, 7])
def test_one_row_without_cross_tilt_is_the_planar_terrain(seed):
    planar = terrain_from_seed(seed)
    params = TerrainParams3D(width=0.005, max_cross_inclination_deg=0.0)  # one row of facets
    terrain = terrain_3d_from_seed(seed, params)
    assert terrain.centre.shape[0] == 1
    for x in np.linspace(-0.35, 0.75, 997):
        for y in (-0.3, 0.0, 0.4):
            assert terrain.height(x, y) == pytest.approx(float(planar.height(x)), abs=1e-15)
    x = -0.3 + 0.0095  # in the first gap
    g = terrain.height_and_gradient(x, 0.1)[1]
    assert g[1] == 0.0 and g[0] == pytest.approx(float(planar.slope(x)), rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-0.01, 0.11), y=st.floats(-0.01, 0.06))
def test_gradient_and_normal_against_finite_differences(x, y):
    terrain = terrain_3d_from_seed(3, SMALL)
    h, g = terrain.height_and_gradient(x, y)
    eps = 1e-7
    # one-sided differences where a facet edge lies within eps (the blend has a kink there)
    fx = (terrain.height(x + eps, y) - terrain.height(x - eps, y)) / (2 * eps)
    fy = (terrain.height(x, y + eps) - terrain.height(x, y - eps)) / (2 * eps)
    period = SMALL.facet + SMALL.gap
    near_edge_x = min(abs(((x - SMALL.x_start) % period) - e) for e in (0.0, SMALL.facet, period)) < 2 * eps
    near_edge_y = min(abs(((y - SMALL.y_start) % period) - e) for e in (0.0, SMALL.facet, period)) < 2 * eps
    if not near_edge_x:
        assert g[0] == pytest.approx(fx, abs=1e-6)
    if not near_edge_y:
        assert g[1] == pytest.approx(fy, abs=1e-6)
    n = terrain.normal(x, y)
    assert np.linalg.norm(n) == pytest.approx(1.0) and n[2] > 0
    np.testing.assert_allclose(n[:2] / n[2], -g, atol=1e-12)


def test_height_is_continuous_and_a_facet_is_its_plane():
    terrain = terrain_3d_from_seed(5, SMALL)
    rng = np.random.default_rng(0)
    for _ in range(200):  # continuity: nearby points, nearby heights (slopes are bounded)
        x, y = rng.uniform(0.0, 0.1), rng.uniform(0.0, 0.05)
        d = rng.normal(size=2) * 1e-9
        assert abs(terrain.height(x + d[0], y + d[1]) - terrain.height(x, y)) < 1e-6
    j, i = 2, 3
    xc, yc = terrain.x0[i] + 0.0045, terrain.y0[j] + 0.0045
    for dx, dy in [(0, 0), (0.004, -0.003), (-0.0045, 0.0045)]:
        expected = terrain.centre[j, i] + terrain.slope_x[j, i] * dx + terrain.slope_y[j, i] * dy
        assert terrain.height(xc + dx, yc + dy) == pytest.approx(expected, abs=1e-15)
    # the middle of a gap between two facets in x: the mean of their edge heights
    xm = terrain.x0[i] + 0.009 + 0.0005
    left = terrain.centre[j, i] + terrain.slope_x[j, i] * 0.0045
    right = terrain.centre[j, i + 1] - terrain.slope_x[j, i + 1] * 0.0045
    assert terrain.height(xm, yc) == pytest.approx(0.5 * (left + right), abs=1e-15)


def test_draws_stay_in_the_papers_ranges_and_are_deterministic():
    a = terrain_3d_from_seed(11)
    b = terrain_3d_from_seed(11)
    c = terrain_3d_from_seed(12)
    for name in ("centre", "slope_x", "slope_y"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.centre, c.centre)
    limit = math.tan(math.radians(30.0))
    assert np.abs(a.slope_x).max() <= limit and np.abs(a.slope_y).max() <= limit
    assert np.abs(a.slope_x).max() > 0.8 * limit and np.abs(a.slope_y).max() > 0.8 * limit  # spread over the range
    steps_first_row = np.diff(a.centre[0])
    assert np.abs(steps_first_row).max() <= 0.010
    # every other facet: within one step of the mean of its two earlier neighbours
    mean = 0.5 * (a.centre[:-1, 1:] + a.centre[1:, :-1])
    assert np.abs(a.centre[1:, 1:] - mean).max() <= 0.010
    assert a.centre.shape == (61, 101)  # as the planar terrain: enough whole periods to cover 1.0 m (0.6 m)


def test_surface_frame_is_right_handed_with_t1_along_travel():
    n = np.array([0.2, -0.1, 1.0])
    R = surface_frame(n, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], n / np.linalg.norm(n))
    d = np.array([1.0, 0.0, 0.0])
    projected = d - (d @ R[:, 2]) * R[:, 2]  # the direction of travel on the surface
    np.testing.assert_allclose(R[:, 0], projected / np.linalg.norm(projected), atol=1e-15)
    with pytest.raises(ConfigError, match="along the normal"):
        surface_frame([0, 0, 1], [0, 0, 2])


def test_flat_terrain_and_bad_parameters():
    flat = FacetTerrain.flat(0.25)
    assert flat.height(3.0, -2.0) == 0.25
    np.testing.assert_array_equal(flat.normal(0.1, 0.2), [0.0, 0.0, 1.0])
    for kwargs, field in [({"facet": 0.0}, "facet"), ({"max_inclination_deg": 90.0}, "max_inclination_deg"),
                          ({"max_height_step": -1.0}, "max_height_step"), ({"width": float("nan")}, "width")]:
        with pytest.raises(ConfigError, match=field):
            TerrainParams3D(**kwargs)
    with pytest.raises(ConfigError, match="seed"):
        terrain_3d_from_seed(-1)
    with pytest.raises(ConfigError, match="rng"):
        generate_terrain_3d(SMALL, 3)


def test_grip_point_is_on_a_facet_away_from_its_edges():
    terrain = terrain_3d_from_seed(1, SMALL)
    for x, y in [(0.0095, 0.0045), (0.0091, 0.0099), (0.05, 0.02), (-0.5, 2.0)]:
        gx, gy = terrain.grip_point(x, y)
        for u, starts in ((gx, terrain.x0), (gy, terrain.y0)):
            inside = (starts + 0.001 <= u + 1e-15) & (u <= starts + terrain.size - 0.001 + 1e-15)
            assert inside.any()
        if 0.0 <= x <= 0.1 and 0.0 <= y <= 0.05:  # inside the grid: at most half a gap plus the margin away
            assert abs(gx - x) <= 0.0015 + 1e-12 and abs(gy - y) <= 0.0015 + 1e-12
    assert terrain.grip_point(0.0045, 0.0045) == (0.0045, 0.0045)  # a facet's centre stays
