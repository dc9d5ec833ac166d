"""Tests of reactionless.trajectory: the swing ellipse and the desired tip motion."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import OptimizeResult

from reactionless.errors import ConfigError, TrajectoryError
from reactionless.surface import PolylineSurface, terrain_from_seed
from reactionless.trajectory import (
    Ellipse,
    EllipseProblem,
    EllipseResult,
    SwingTrajectory,
    ellipse_point,
    ellipse_tangent,
    plan_swing,
    solve_ellipse,
)

FAST = settings(max_examples=25, deadline=None)
EPS = math.radians(2.0)

AIR_START = np.array([0.0, 0.0])
AIR_TARGET = np.array([0.08, 0.04])


def air_floating_problem(**kwargs) -> EllipseProblem:
    surface = PolylineSurface.from_tip_poses(AIR_START, math.pi / 2, AIR_TARGET, math.radians(120.0))
    return EllipseProblem(
        start=AIR_START,
        target=AIR_TARGET,
        depart_angle=math.pi / 2,
        arrive_angle=math.radians(-60.0),
        surface=surface,
        **kwargs,
    )


def terrain_problem(seed: int, stride: float = 0.04) -> EllipseProblem:
    s = terrain_from_seed(seed)
    start = np.array([0.0, s.height(0.0)])
    target = np.array([stride, s.height(stride)])
    return EllipseProblem(
        start=start,
        target=target,
        depart_angle=s.normal_angle(0.0),
        arrive_angle=s.normal_angle(stride) - math.pi,  # inward normal
        surface=s,
    )


def _angle_between(u: np.ndarray, v: np.ndarray) -> float:
    return abs(math.atan2(u[0] * v[1] - u[1] * v[0], u @ v))


def check_solution_independently(problem: EllipseProblem, ell: Ellipse) -> None:
    """Endpoint, direction and clearance conditions, checked without the solver's helpers."""
    assert ell.a >= ell.b >= problem.min_b * (1 - 1e-9)
    assert ell.a <= problem.max_axis * (1 + 1e-9)
    span = ell.theta2 - ell.theta1
    assert 0.0 < abs(span) < 2 * math.pi
    assert np.linalg.norm(ell.point(ell.theta1) - problem.start) < 1e-9
    assert np.linalg.norm(ell.point(ell.theta2) - problem.target) < 1e-9
    # direction of motion from a small step along the arc (not from the tangent formula)
    h = 1e-6 * span  # central differences across the ends
    d_start = ell.point(ell.theta1 + h) - ell.point(ell.theta1 - h)
    d_end = ell.point(ell.theta2 + h) - ell.point(ell.theta2 - h)
    want0 = np.array([math.cos(problem.depart_angle), math.sin(problem.depart_angle)])
    want1 = np.array([math.cos(problem.arrive_angle), math.sin(problem.arrive_angle)])
    assert _angle_between(d_start, want0) <= problem.eps0 + 1e-6
    assert _angle_between(d_end, want1) <= problem.epsd + 1e-6
    if problem.surface is not None:
        s = np.linspace(0.0, 1.0, 20001)[1:-1]
        pts = ell.point(ell.theta1 + s * span)
        gap = problem.surface.height_above(pts) - problem.clearance * 4 * s * (1 - s)
        assert gap.min() >= -2e-6


# ------------------------------------------------------------------ Ellipse
ELLIPSES = st.builds(
    lambda b, ratio, psi, rx, ry, t1, dt: Ellipse(b * ratio, b, psi, rx, ry, t1, t1 + dt),
    st.floats(0.001, 0.5),
    st.floats(1.0, 5.0),
    st.floats(-math.pi, math.pi),
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(-math.pi, math.pi),
    st.one_of(st.floats(0.05, 6.0), st.floats(-6.0, -0.05)),
)


def test_ellipse_point_matches_paper_equations():
    e = Ellipse(a=0.3, b=0.1, psi=0.4, rx=0.05, ry=-0.02, theta1=0.2, theta2=2.0)
    th = 0.7
    x = 0.3 * math.cos(th) * math.cos(0.4) - 0.1 * math.sin(th) * math.sin(0.4) + 0.05
    y = 0.3 * math.cos(th) * math.sin(0.4) + 0.1 * math.sin(th) * math.cos(0.4) - 0.02
    np.testing.assert_allclose(ellipse_point(e, th), [x, y])
    np.testing.assert_allclose(e.point(th), [x, y])
    assert e.point(np.linspace(0, 1, 5)).shape == (5, 2)
    assert ellipse_tangent(e, np.linspace(0, 1, 5)).shape == (5, 2)


@FAST
@given(ell=ELLIPSES, th=st.floats(-10.0, 10.0))
def test_ellipse_tangent_matches_finite_differences(ell, th):
    h = 1e-6
    fd = (ellipse_point(ell, th + h) - ellipse_point(ell, th - h)) / (2 * h)
    np.testing.assert_allclose(ellipse_tangent(ell, th), fd, atol=1e-8 * max(ell.a, 1.0))


@FAST
@given(ell=ELLIPSES, th=st.floats(-10.0, 10.0))
def test_velocity_direction_is_unit_and_along_motion(ell, th):
    v = ell.velocity_direction(th)
    assert np.linalg.norm(v) == pytest.approx(1.0)
    step = ell.point(th + 1e-6 * ell.direction) - ell.point(th)
    assert v @ step > 0.0


def test_arc_length():
    circle = Ellipse(0.2, 0.2, 0.3, 0.0, 0.0, 0.5, 0.5 - 2.5)
    assert circle.arc_length() == pytest.approx(0.2 * 2.5, rel=1e-12)
    e = Ellipse(0.3, 0.01, 0.7, 1.0, 2.0, -0.4, 2.9)
    ref, _ = quad(lambda t: np.linalg.norm(e.tangent(t)), -0.4, 2.9, limit=200, epsabs=1e-13)
    assert e.arc_length() == pytest.approx(ref, rel=1e-9)
    pts = e.sample(20001)
    assert e.arc_length() == pytest.approx(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)), rel=1e-6)


def test_sample():
    e = Ellipse(0.3, 0.1, 0.0, 0.0, 0.0, 0.0, math.pi)
    pts = e.sample(3)
    np.testing.assert_allclose(pts, [[0.3, 0.0], [0.0, 0.1], [-0.3, 0.0]], atol=1e-15)
    np.testing.assert_allclose(e.sample(2), [[0.3, 0.0], [-0.3, 0.0]], atol=1e-15)  # the smallest n: the ends
    for bad in (1, 0, 2.5):
        with pytest.raises(ConfigError, match=r"^n: must be an integer >= 2, got "):
            e.sample(bad)


@pytest.mark.parametrize("n", [1, 2, 5, 24, 48])
def test_gauss_legendre_rule_on_the_unit_interval(n):
    """The arc-length quadrature's rule: n nodes inside (0, 1), ascending, weights summing to 1, exact on
    every polynomial of degree < 2n (int_0^1 x^k dx = 1 / (k + 1)) and, for a few nodes, not on degree 2n."""
    from reactionless.trajectory import _gauss_legendre_01

    x, w = _gauss_legendre_01(n)
    assert x.shape == w.shape == (n,)
    assert np.all((x > 0) & (x < 1)) and np.all(np.diff(x) > 0) and np.all(w > 0)
    for k in range(2 * n):
        assert np.dot(w, x**k) == pytest.approx(1.0 / (k + 1), rel=1e-12), k
    if n <= 5:  # the error on degree 2n: visible only for a few nodes
        assert abs(np.dot(w, x ** (2 * n)) - 1.0 / (2 * n + 1)) > 1e-9


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"a": 0.1, "b": 0.2}, "a"),
        ({"b": 0.0}, "b"),
        ({"b": -1.0}, "b"),
        ({"psi": float("nan")}, "psi"),
        ({"theta2": 0.0}, "theta2"),
    ],
)
def test_ellipse_validation(kwargs, field):
    args = {"a": 0.3, "b": 0.1, "psi": 0.0, "rx": 0.0, "ry": 0.0, "theta1": 0.0, "theta2": 1.0}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        Ellipse(**args)


# ------------------------------------------------------------ EllipseProblem
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"start": [0.0, 0.0, 0.0]}, "start"),
        ({"target": [0.0, 0.0]}, "target"),
        ({"eps0": -0.1}, "eps0"),
        ({"epsd": math.pi}, "epsd"),
        ({"clearance": -0.001}, "clearance"),
        ({"min_b": 0.0}, "min_b"),
        ({"max_axis": 1e-4}, "max_axis"),
        ({"depart_angle": float("inf")}, "depart_angle"),
        ({"surface": "flat"}, "surface"),
        ({"n_samples": 0}, "n_samples"),
    ],
)
def test_problem_validation_names_the_field(kwargs, field):
    args = {"start": [0.0, 0.0], "target": [0.04, 0.0], "depart_angle": 1.5, "arrive_angle": -1.5}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        EllipseProblem(**args)


# ----------------------------------------------------------------- solving
def test_air_floating_case():
    problem = air_floating_problem()
    result = solve_ellipse(problem)
    assert isinstance(result, EllipseResult)
    assert isinstance(result, OptimizeResult)
    assert result.success
    assert result.message == "ok"
    check_solution_independently(problem, result.ellipse)
    # the reported metrics agree with the ellipse
    assert result.endpoint_error < 1e-9
    assert result.depart_error <= EPS + 1e-9
    assert result.arrive_error <= EPS + 1e-9
    assert result.min_clearance >= 0.0
    assert result.arc_length == pytest.approx(result.ellipse.arc_length())
    # the shortest arc is longer than the chord but not by much
    chord = float(np.linalg.norm(AIR_TARGET - AIR_START))
    assert chord < result.arc_length < 1.5 * chord


def test_solve_is_deterministic():
    a = solve_ellipse(air_floating_problem())
    b = solve_ellipse(air_floating_problem())
    assert a.ellipse == b.ellipse


def test_more_clearance_gives_a_longer_arc():
    low = solve_ellipse(air_floating_problem(clearance=0.001))
    high = solve_ellipse(air_floating_problem(clearance=0.02))
    check_solution_independently(air_floating_problem(clearance=0.02), high.ellipse)
    assert high.arc_length > low.arc_length


def test_flat_floor_half_ellipse_without_surface():
    problem = EllipseProblem(start=[0.0, 0.0], target=[0.04, 0.0], depart_angle=math.pi / 2, arrive_angle=-math.pi / 2)
    result = solve_ellipse(problem)
    check_solution_independently(problem, result.ellipse)
    assert result.min_clearance == math.inf
    # the shortest arc sits on the smallest allowed minor axis
    assert result.ellipse.b == pytest.approx(problem.min_b, rel=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_terrain_cases_are_solved(seed):
    problem = terrain_problem(seed)
    result = solve_ellipse(problem)
    assert result.success
    check_solution_independently(problem, result.ellipse)


def test_infeasible_directions_raise_naming_the_condition():
    problem = EllipseProblem(
        start=[0.0, 0.0],
        target=[0.04, 0.0],
        depart_angle=-3 * math.pi / 4,  # away from the target, into the ground
        arrive_angle=-math.pi / 2,
        eps0=0.0,
        epsd=0.0,
        surface=PolylineSurface.flat(0.0),
        clearance=0.5,
    )
    with pytest.raises(TrajectoryError, match="departure direction off by .* deg > eps0 = 0 deg"):
        solve_ellipse(problem)
    result = solve_ellipse(problem, raise_on_failure=False)
    assert not result.success
    assert "departure direction" in result.message
    assert isinstance(result.ellipse, Ellipse)


def test_blocking_wall_reports_the_surface():
    # a 10 cm wall between start and target, ellipses limited to 5 cm semi-axes
    surface = PolylineSurface(np.array([-1.0, 0.019, 0.02, 0.021, 1.0]), np.array([0.0, 0.0, 0.1, 0.0, 0.0]))
    problem = EllipseProblem(
        start=[0.0, 0.0],
        target=[0.04, 0.0],
        depart_angle=math.pi / 2,
        arrive_angle=-math.pi / 2,
        surface=surface,
        max_axis=0.05,
    )
    with pytest.raises(TrajectoryError, match=r"below the surface at x = |clearance .* < required"):
        solve_ellipse(problem)


def test_start_sunk_slightly_into_the_ground_is_tolerated():
    surface = PolylineSurface.flat(0.0)
    problem = EllipseProblem(
        start=[0.0, -3e-4], target=[0.04, 0.0], depart_angle=math.pi / 2, arrive_angle=-math.pi / 2, surface=surface
    )
    np.testing.assert_allclose(problem.required_clearance([0.0, 0.5, 1.0]), [-3e-4, 0.002 - 1.5e-4, 0.0])
    result = solve_ellipse(problem)
    s = np.linspace(0.0, 1.0, 2001)[1:-1]
    e = result.ellipse
    gap = surface.height_above(e.point(e.theta1 + s * (e.theta2 - e.theta1))) - problem.required_clearance(s)
    assert gap.min() >= -2e-6


# ----------------------------------------------------------- SwingTrajectory
@pytest.fixture(scope="module")
def swing() -> SwingTrajectory:
    ell = solve_ellipse(air_floating_problem()).ellipse
    return SwingTrajectory(ell, gamma0=-math.pi / 2, gamma_f=math.radians(-60.0), duration=16.0, t0=2.0)


def test_swing_hits_start_and_target(swing):
    np.testing.assert_allclose(swing.desired(2.0), [0.0, 0.0, -math.pi / 2], atol=1e-12)
    np.testing.assert_allclose(swing.desired(18.0), [0.08, 0.04, math.radians(-60.0)], atol=1e-12)
    np.testing.assert_allclose(swing.desired(-5.0), swing.desired(2.0))  # held before t0
    np.testing.assert_allclose(swing.desired(100.0), swing.desired(18.0))  # held after t0 + T


def test_swing_gamma_and_theta_are_linear_in_time(swing):
    t = np.linspace(2.0, 18.0, 9)
    q = swing.desired(t)
    assert q.shape == (9, 3)
    np.testing.assert_allclose(q[:, 2], np.linspace(-math.pi / 2, math.radians(-60.0), 9), atol=1e-12)
    e = swing.ellipse
    np.testing.assert_allclose(q[:, :2], e.point(np.linspace(e.theta1, e.theta2, 9)), atol=1e-12)


def test_swing_velocity_matches_finite_differences(swing):
    h = 1e-5
    for t in (2.5, 6.0, 10.0, 17.5):
        fd = (swing.desired(t + h) - swing.desired(t - h)) / (2 * h)
        np.testing.assert_allclose(swing.desired_velocity(t), fd, rtol=1e-6, atol=1e-10)
    np.testing.assert_array_equal(swing.desired_velocity(1.0), np.zeros(3))
    np.testing.assert_array_equal(swing.desired_velocity(19.0), np.zeros(3))
    assert swing.desired_velocity(np.array([1.0, 5.0, 30.0])).shape == (3, 3)


@pytest.fixture(scope="module")
def smooth(swing) -> SwingTrajectory:
    return dataclasses.replace(swing, profile="min-jerk")


def test_the_min_jerk_swing_has_the_same_path_and_ends_at_rest(swing, smooth):
    """Same start, target and path as the paper's profile; s(1/2) = 1/2; velocity zero at both ends and
    continuous there; the velocity is the finite difference of the pose."""
    for t in (-1.0, 2.0, 18.0, 30.0):
        np.testing.assert_allclose(smooth.desired(t), swing.desired(t), atol=1e-15)
    np.testing.assert_allclose(smooth.desired(10.0), swing.desired(10.0), atol=1e-15)  # halfway: s = 1/2
    e = smooth.ellipse
    tau = 0.25  # s = 10/64 - 15/256 + 6/1024 by hand
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    assert s == pytest.approx(0.103515625, abs=1e-15)
    np.testing.assert_allclose(smooth.desired(2.0 + 16 * tau)[:2], e.point(e.theta1 + s * (e.theta2 - e.theta1)),
                               atol=1e-15)
    for t in (2.0, 18.0, 2.0 + 1e-9, 18.0 - 1e-9):
        assert np.max(np.abs(smooth.desired_velocity(t))) < 1e-12
    h = 1e-5
    for t in (2.5, 6.0, 10.0, 17.5):
        fd = (smooth.desired(t + h) - smooth.desired(t - h)) / (2 * h)
        np.testing.assert_allclose(smooth.desired_velocity(t), fd, rtol=1e-6, atol=1e-10)
    # peak speed 15/8 of the mean, at mid-swing
    assert smooth.desired_velocity(10.0)[2] == pytest.approx(15 / 8 * swing.desired_velocity(10.0)[2], rel=1e-12)
    assert smooth.desired_velocity(np.array([1.0, 5.0, 30.0])).shape == (3, 3)


def test_an_unknown_profile_is_named(swing):
    with pytest.raises(ConfigError, match="trajectory.profile"):
        dataclasses.replace(swing, profile="cubic")
    from reactionless.config import TrajectoryConfig

    with pytest.raises(ConfigError, match="trajectory.profile"):
        TrajectoryConfig(profile="fast")


@pytest.mark.parametrize(("kwargs", "field"), [({"duration": 0.0}, "duration"), ({"t0": float("nan")}, "t0")])
def test_swing_validation(swing, kwargs, field):
    args = {"ellipse": swing.ellipse, "gamma0": 0.0, "gamma_f": 1.0, "duration": 1.0}
    args.update(kwargs)
    with pytest.raises(ConfigError, match=field):
        SwingTrajectory(**args)
    with pytest.raises(ConfigError, match="ellipse"):
        SwingTrajectory((1, 2, 3), 0.0, 1.0, 1.0)


def test_plan_swing():
    s = terrain_from_seed(1)
    start = (0.0, s.height(0.0), 0.3)
    target = (0.04, s.height(0.04), -0.2)
    traj = plan_swing(
        start_pose=start,
        target_pose=target,
        depart_angle=s.normal_angle(0.0),
        arrive_angle=s.normal_angle(0.04) - math.pi,
        duration=8.0,
        surface=s,
        t0=1.0,
    )
    assert isinstance(traj, SwingTrajectory)
    np.testing.assert_allclose(traj.desired(1.0), start, atol=1e-9)
    np.testing.assert_allclose(traj.desired(9.0), target, atol=1e-9)
    with pytest.raises(ConfigError, match="start_pose"):
        plan_swing(start_pose=(0.0, 0.0), target_pose=target, depart_angle=1.0, arrive_angle=-1.0, duration=1.0)
    with pytest.raises(TrajectoryError):
        plan_swing(
            start_pose=(0.0, 0.0, 0.0),
            target_pose=(0.04, 0.0, 0.0),
            depart_angle=-3 * math.pi / 4,
            arrive_angle=-math.pi / 2,
            duration=1.0,
            eps0=0.0,
            epsd=0.0,
            surface=PolylineSurface.flat(),
            clearance=0.5,
        )


@pytest.mark.parametrize("x0", [-0.05, 0.013, 0.047])
def test_clearance_profile_samples_every_vertex_under_the_arc(x0):
    """The clearance check takes, exactly, every point where the arc crosses the vertical through a surface
    vertex: also the surface's first vertex when the arc starts left of it (the arc spans x in [-0.1, 0.1])."""
    from reactionless.surface import PolylineSurface
    from reactionless.trajectory import _clearance_profile

    ell = Ellipse(0.1, 0.05, 0.0, 0.0, 0.0, math.pi, 0.0)  # the upper half, from x = -0.1 to x = 0.1
    xs = np.array([x0, x0 + 0.011, 0.5])
    surface = PolylineSurface(xs, np.zeros(3))
    s, pts, height = _clearance_profile(surface, ell, n_dense=7)
    assert s.shape == (7 + 2,) and np.all((s > 0) & (s < 1))
    for xv in xs[:2]:  # the two vertices under the arc, each crossed once by the upper half
        hits = np.flatnonzero(np.abs(pts[:, 0] - xv) < 1e-12)
        assert hits.size == 1, xv
        np.testing.assert_allclose(pts[hits[0], 1], 0.05 * math.sqrt(1 - (xv / 0.1) ** 2), atol=1e-12)
    np.testing.assert_allclose(height, pts[:, 1], atol=1e-15)


def test_sample_parameters_are_the_interior_of_n_plus_one_equal_parts():
    problem = EllipseProblem(start=[0.0, 0.0], target=[0.04, 0.0], depart_angle=math.pi / 2,
                             arrive_angle=-math.pi / 2, n_samples=4)
    np.testing.assert_allclose(problem.sample_parameters(), [0.2, 0.4, 0.6, 0.8], atol=1e-15)


def test_clearance_profile_reaches_back_to_the_arcs_start():
    """The arc runs from x = -0.1 (its start, left of every uniform sample: the first is at -0.0924) to 0.1;
    both vertices between the start and the first sample are crossed and must be sampled."""
    from reactionless.surface import PolylineSurface
    from reactionless.trajectory import _clearance_profile

    ell = Ellipse(0.1, 0.05, 0.0, 0.0, 0.0, math.pi, 0.0)
    xs = np.array([-0.098, -0.095, 0.5])
    s, pts, _ = _clearance_profile(PolylineSurface(xs, np.zeros(3)), ell, n_dense=7)
    assert pts[:7, 0].min() > -0.093  # the uniform samples: none left of the two vertices
    for xv in xs[:2]:
        assert np.sum(np.abs(pts[:, 0] - xv) < 1e-12) == 1, xv


def test_evaluate_words_a_dip_in_millimetres_and_sums_the_violations():
    """An arc 10 mm deep under a flat surface 8.7655 mm below its ends, with a major semi-axis over the cap: the
    failure names the deepest dip, 1.2345 mm at the arc's lowest point (x = 0.02; the dense samples straddle it),
    in millimetres to 3 digits; the violation is the sum of the relative excesses, the axis's included."""
    from reactionless.surface import PolylineSurface
    from reactionless.trajectory import _evaluate

    ell = Ellipse(0.02, 0.01, 0.0, 0.02, 0.0, math.pi, 2 * math.pi)  # the lower half, from (0, 0) to (0.04, 0)
    surface = PolylineSurface(np.array([-1.0, 1.0]), np.array([-0.0087655, -0.0087655]))
    problem = EllipseProblem(start=[0.0, 0.0], target=[0.04, 0.0], depart_angle=-math.pi / 2,
                             arrive_angle=math.pi / 2, surface=surface, clearance=0.0, max_axis=0.015)
    ev = _evaluate(problem, ell)
    dips = [f for f in ev["failures"] if f.startswith("arc dips")]
    assert len(dips) == 1 and re.fullmatch(r"arc dips 1\.23 mm below the surface at x = 0\.0(199|200) m", dips[0])
    assert "major semi-axis a = 0.02 m > max_axis = 0.015 m" in ev["failures"]
    chord = 0.04
    expected = 0.0012345 / chord + (0.02 - 0.015) / chord  # the ends are met: no endpoint term
    assert ev["violation"] == pytest.approx(expected, rel=1e-4)


def test_the_result_counts_every_slsqp_iteration_and_start(monkeypatch):
    """``nit`` is the total over every SLSQP run (each start and each cutting-plane round), ``n_starts`` the
    starting guesses tried: counted here by wrapping the SLSQP driver (a sampled mutant kept only the last run's)."""
    from reactionless import trajectory

    runs = []
    real = trajectory._slsqp

    def counting(*args, **kwargs):
        res = real(*args, **kwargs)
        runs.append(res[1])
        return res

    monkeypatch.setattr(trajectory, "_slsqp", counting)
    result = solve_ellipse(air_floating_problem(), max_success=2)
    assert len(runs) >= 2 and min(runs) > 0
    assert result.nit == sum(runs) and result.n_starts >= 2


def test_evaluate_words_a_clearance_shortfall_in_millimetres():
    """The same 10 mm deep arc over a flat surface 12.3456 mm below its ends, 5 mm of clearance required at mid-arc:
    the arc stays above the surface, 2.3456 mm at its lowest point, and the failure says so in millimetres (a
    sampled mutant wrote metres divided by 1000)."""
    from reactionless.surface import PolylineSurface
    from reactionless.trajectory import _evaluate

    ell = Ellipse(0.02, 0.01, 0.0, 0.02, 0.0, math.pi, 2 * math.pi)
    surface = PolylineSurface(np.array([-1.0, 1.0]), np.array([-0.0123456, -0.0123456]))
    problem = EllipseProblem(start=[0.0, 0.0], target=[0.04, 0.0], depart_angle=-math.pi / 2,
                             arrive_angle=math.pi / 2, surface=surface, clearance=0.005)
    shortfalls = [f for f in _evaluate(problem, ell)["failures"] if f.startswith("arc clearance")]
    assert len(shortfalls) == 1, shortfalls
    assert re.fullmatch(r"arc clearance 2\.35 mm < required 5 mm at x = 0\.0(199|200) m", shortfalls[0]), shortfalls


# ------------------------------------------------- the solver's own model (what SLSQP sees)
def _model_problems():
    steps = PolylineSurface(np.array([-0.5, 0.012, 0.0125, 0.5]), np.array([0.0, 0.0, 0.006, 0.006]))
    return [terrain_problem(3), air_floating_problem(),
            EllipseProblem(start=np.array([0.0, 0.0]), target=np.array([0.04, 0.006]), depart_angle=math.pi / 2,
                           arrive_angle=-math.pi / 2, surface=steps)]


def _fd_jacobian(fun, z, h=1e-7):
    """Central differences, and where the forward and backward ones disagree (a kink of the polyline between
    them) NaN, so that the row is not compared."""
    f0 = np.atleast_1d(fun(z))
    cols = []
    for k in range(z.size):
        dz = np.zeros_like(z)
        dz[k] = h
        fp, fm = np.atleast_1d(fun(z + dz)), np.atleast_1d(fun(z - dz))
        fwd, bwd = (fp - f0) / h, (f0 - fm) / h
        col = 0.5 * (fwd + bwd)
        col[np.abs(fwd - bwd) > 1e-4 * (1.0 + np.abs(col))] = np.nan
        cols.append(col)
    return np.column_stack(cols)


@pytest.mark.parametrize("index", range(3))
def test_the_solvers_analytic_gradients_match_finite_differences(index):
    """SLSQP is given the arc length's gradient and the constraints' Jacobian in closed form (``_Model``): both
    against central differences of the values, at random points of the search space (the rows of clearance
    samples that cross a vertex of the polyline within the difference step are not compared)."""
    from reactionless.trajectory import _Model

    problem = _model_problems()[index]
    rng = np.random.default_rng(index)
    compared, guesses = 0, _Model(problem).guesses()
    for z0 in guesses:  # where the solver searches: about its starting guesses
        z = z0 + [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2)]
        model = _Model(problem)
        length, grad = model.objective(z)
        # the arc length (over the chord) of M (cos phi - cos a, sin phi + sin a), phi in [-a, a], by scipy's quad;
        # the gradient is that of this exact length (Leibniz's rule), the value its 48-point Gauss-Legendre sum
        exact = lambda x: quad(lambda phi: float(np.linalg.norm(  # noqa: E731
            np.column_stack([x[:2], model.D / (2.0 * math.sin(x[2]))]) @ [-math.sin(phi), math.cos(phi)])),
            -x[2], x[2], epsabs=1e-13, epsrel=1e-13, limit=200)[0]
        assert length == pytest.approx(exact(z), rel=1e-12)
        # a step of 1e-5: quad's error (1e-13) over the step stays far below the tolerance
        np.testing.assert_allclose(grad, _fd_jacobian(exact, z, h=1e-5)[0], rtol=1e-6, atol=1e-7)
        jac = model.ineq_jac(z)
        fdj = _fd_jacobian(lambda x: _Model(problem).ineq(x), z)
        ok = np.isfinite(fdj)
        np.testing.assert_allclose(jac[ok], fdj[ok], rtol=1e-5, atol=1e-6)
        compared += int(ok.sum())
        assert length > 0.0 and jac.shape == (10 + model.s_cl.size, 3)
    assert compared > 0.9 * len(guesses) * 3 * (10 + _Model(problem).s_cl.size)


def test_the_solvers_model_answers_each_point_alike_in_any_order():
    """The model caches what SLSQP asks at the same point twice (the constraints' values and Jacobian, the
    ends' velocities shared with the objective). Asked in any order, at points that differ in one coordinate
    or in every one, or in one array changed in place (as SLSQP does), every answer is bit for bit that of a
    fresh model."""
    from reactionless.trajectory import _Model

    problem = _model_problems()[2]
    z1 = np.array([0.3, -0.2, 1.1])
    z2, z3 = z1.copy(), z1.copy()
    z2[2] += 1e-3
    z3[0] -= 1e-3
    z4 = z1 + [2e-3, -1e-3, 3e-3]  # differs from each of the others in every coordinate

    def fresh(z):
        m = _Model(problem)
        return m.objective(z), m.ineq(z), m.ineq_jac(z)

    # SLSQP hands the callbacks one array that it changes in place between calls: the caches must copy it
    model, x = _Model(problem), z1.copy()
    for z in (z1, z2, z3, z4, z1, z4):
        x[:] = z
        for name in ("objective", "ineq", "ineq_jac"):
            got, (length, grad), val, jac = getattr(model, name)(x), *fresh(z)
            want = {"objective": None, "ineq": val, "ineq_jac": jac}[name]
            if name == "objective":
                assert got[0] == length
                np.testing.assert_array_equal(got[1], grad)
            else:
                np.testing.assert_array_equal(got, want)

    model = _Model(problem)
    for z in (z1, z2, z1, z3, z3, z4, z2, z4):
        for order in (("objective", "ineq", "ineq_jac"), ("ineq_jac", "objective", "ineq")):
            got = {name: getattr(model, name)(z) for name in order}
            (length, grad), val, jac = fresh(z)
            assert got["objective"][0] == length
            np.testing.assert_array_equal(got["objective"][1], grad)
            np.testing.assert_array_equal(got["ineq"], val)
            np.testing.assert_array_equal(got["ineq_jac"], jac)


# ------------------------------------------------------------- the compiled planner (reactionless._planner)
try:
    from reactionless import _planner
except ImportError:  # a build without it: only the fallback test below runs
    _planner = None
needs_planner = pytest.mark.skipif(_planner is None, reason="the compiled planner is not built")


@needs_planner
@pytest.mark.parametrize("index", range(5))
def test_the_compiled_callbacks_equal_the_python_model_to_round_off(index):
    """``reactionless._planner`` computes SLSQP's callbacks in C++, formula for formula as ``_Model`` (the
    reference, itself checked against quadrature and finite differences above). At random points of the
    search space, over the problem's own clearance samples and over random extra ones (points beyond the
    polyline's ends too), the arc length, its gradient, the constraint rows and their Jacobian agree to
    round-off: only the order of numpy's BLAS sums differs."""
    from reactionless.trajectory import _Model

    short = PolylineSurface(np.array([0.01, 0.02, 0.03]), np.array([0.001, -0.002, 0.004]))  # ends inside the chord
    problem = [*_model_problems(), dataclasses.replace(_model_problems()[2], surface=short),
               dataclasses.replace(air_floating_problem(), surface=None)][index]  # no surface: no clearance rows
    rng = np.random.default_rng(100 + index)
    py, cc = _Model(problem, compiled=False), _Model(problem, compiled=True)
    assert py.fast is None and cc.fast is not None
    for samples in (None, np.sort(rng.uniform(-0.2, 1.2, 57))):
        if samples is not None:
            py.set_samples(samples)
            cc.set_samples(samples)
        objective, ineq, ineq_jac = cc.callbacks()
        for _ in range(40):
            z = np.array([rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(0.3, math.pi - 0.3)])
            (length, grad), (c_length, c_grad) = py.objective(z), objective(z)
            assert c_length == pytest.approx(length, rel=1e-14)
            np.testing.assert_allclose(c_grad, grad, rtol=1e-12, atol=1e-12 * np.abs(grad).max())
            val, jac = py._ineq_all(z)
            c_val, c_jac = ineq(z), ineq_jac(z)
            assert c_val.shape == val.shape == (10 + (py.s_cl.size if problem.surface is not None else 0),)
            assert c_jac.shape == jac.shape
            np.testing.assert_allclose(c_val, val, rtol=1e-13, atol=1e-13 * np.abs(val).max())
            np.testing.assert_allclose(c_jac, jac, rtol=1e-13, atol=1e-13 * np.abs(jac).max())


@needs_planner
def test_the_compiled_callbacks_answer_each_point_alike_in_any_order():
    """The compiled twin caches the ends' velocities and the constraint rows by point, as ``_Model`` does: asked
    in any order and through one array changed in place (as SLSQP does), each answer is that of a fresh twin, and
    new clearance samples are taken at once."""
    from reactionless.trajectory import _Model

    problem = _model_problems()[2]
    z0 = np.array([0.3, -0.2, 1.1])
    # each point differs from the one before in one coordinate only (each one in turn), or in all of them
    points = [z0, z0 + [0.0, 0.0, 1e-3], z0 + [-1e-3, 0.0, 1e-3], z0 + [-1e-3, 2e-3, 1e-3], z0 + [2e-3, -1e-3, 3e-3]]

    def fresh(z, samples=None):
        m = _Model(problem, compiled=True)
        if samples is not None:
            m.set_samples(samples)
        return tuple(f(z) for f in m.callbacks())

    model, x = _Model(problem, compiled=True), points[0].copy()
    objective, ineq, ineq_jac = model.callbacks()
    for z in points + points[::-1] + [points[1], points[1], points[3]]:
        x[:] = z
        for name, f in (("jac", ineq_jac), ("objective", objective), ("ineq", ineq), ("ineq", ineq)):
            (length, grad), val, jac = fresh(z)
            got = f(x)
            if name == "objective":
                assert got[0] == length
                np.testing.assert_array_equal(got[1], grad)
            else:
                np.testing.assert_array_equal(got, {"ineq": val, "jac": jac}[name])
    more = np.union1d(model.s_cl, [0.013, 0.5, 0.987])
    ineq(points[0])
    model.set_samples(more)  # the same point, new rows: not the cached ones
    _, val, jac = fresh(points[0], more)
    np.testing.assert_array_equal(ineq(points[0]), val)
    np.testing.assert_array_equal(ineq_jac(points[0]), jac)
    assert val.size == 10 + more.size


@needs_planner
def test_the_compiled_planner_plans_the_python_ones_ellipses():
    """Without a surface the optimum is smooth and unique, and the compiled callbacks' plan is the Python ones' to
    1e-9. Over terrain, the clearance is a semi-infinite constraint met by cutting planes: where the cuts fall
    follows the solver's path, and that path is chaotic at round-off (moving the start by one ulp changes the
    Python plan's length by up to 4 %, and flips 8 of 315 hard problems of a study between success and failure;
    docs/benchmarks.md; the compiled check moves 206 study plans' lengths by up to 8 %, these by 1.3 % at most). On
    these easier ones both
    plans must succeed or fail alike (as they do here), meet every condition when re-checked independently
    (``_evaluate``) and be about as short."""
    from reactionless.trajectory import _evaluate

    free = dataclasses.replace(air_floating_problem(), surface=None)
    a, b = (solve_ellipse(free, compiled=c) for c in (False, True))
    assert b.arc_length == pytest.approx(a.arc_length, rel=1e-9)
    np.testing.assert_allclose(b.ellipse.point(np.linspace(b.ellipse.theta1, b.ellipse.theta2, 9)),
                               a.ellipse.point(np.linspace(a.ellipse.theta1, a.ellipse.theta2, 9)), atol=1e-9)
    for problem in [_model_problems()[2], *(terrain_problem(k) for k in (0, 1, 2, 3))]:
        a, b = (solve_ellipse(problem, raise_on_failure=False, compiled=c) for c in (False, True))
        assert a.success == b.success
        if a.success:
            assert _evaluate(problem, b.ellipse)["failures"] == []
            assert b.arc_length == pytest.approx(a.arc_length, rel=0.02)


def test_without_the_compiled_planner_the_python_callbacks_plan_and_asking_for_it_is_refused(monkeypatch):
    """A package built without ``reactionless._planner`` plans with ``_Model``'s callbacks (the same plan as
    ``compiled=False``, bit for bit); requiring the compiled one then names what is missing."""
    import reactionless.trajectory as T

    problem = _model_problems()[2]
    want = solve_ellipse(problem, compiled=False)
    monkeypatch.setattr(T, "_planner_module", lambda: None)
    assert T._Model(problem).fast is None
    got = solve_ellipse(problem)
    np.testing.assert_array_equal(got.x, want.x)
    assert got.nit == want.nit
    with pytest.raises(ConfigError, match=r"^compiled planner: reactionless\._planner is not built; "
                                          r"reinstall with `pip install \.`$"):
        solve_ellipse(problem, compiled=True)


@needs_planner
def test_the_compiled_twin_refuses_malformed_input():
    """Wrong sizes are refused by the twin itself, not read out of bounds."""
    D = np.array([1.0, 0.0])
    gl = np.array([0.5])
    xs, ys, slopes = np.array([0.0, 1.0]), np.array([0.0, 0.0]), np.array([0.0])
    head = [D, D, D, 0.1, 0.1, 0.01, 10.0, 1.0, np.zeros(2), gl, gl]
    tail = [D, 0.002, 0.0, 0.0, 1e-6, 400, gl, gl]  # target, clearance, sinks, tolerance, n_dense, the arc's rule
    m = _planner.EllipseModel(*head, xs, ys, slopes, *tail)
    m.set_samples(np.array([0.5]), np.array([0.0]))
    with pytest.raises(ValueError, match="z: expected 3"):
        m.ineq(np.zeros(2))
    with pytest.raises(ValueError, match="z: expected 3"):
        m.check(np.zeros(4))
    with pytest.raises(ValueError, match="s, req"):
        m.set_samples(np.array([0.5, 0.6]), np.array([0.0]))
    with pytest.raises(ValueError, match="d: expected one value per constraint row"):
        m.fc(np.ones(3), np.zeros(10))  # 11 rows: 10 and one clearance sample
    with pytest.raises(ValueError, match="C: expected one row per constraint"):
        m.gc(np.ones(3), np.zeros(3), np.zeros((10, 3), order="F"))
    with pytest.raises(ValueError, match="g: expected 3"):
        m.gc(np.ones(3), np.zeros(2), np.zeros((11, 3), order="F"))
    with pytest.raises(TypeError):  # C in C order: nanobind refuses it rather than write it transposed
        m.gc(np.ones(3), np.zeros(3), np.zeros((11, 3)))
    with pytest.raises(ValueError, match="D: expected 2"):
        _planner.EllipseModel(np.zeros(3), *head[1:], xs, ys, slopes, *tail)
    with pytest.raises(ValueError, match="slopes"):
        _planner.EllipseModel(*head, xs, ys, np.zeros(3), *tail)
    with pytest.raises(ValueError, match="target: expected 2"):
        _planner.EllipseModel(*head, xs, ys, slopes, np.zeros(3), *tail[1:])
    with pytest.raises(ValueError, match="arc_s, arc_w"):
        _planner.EllipseModel(*head, xs, ys, slopes, *tail[:-1], np.zeros(2))
    with pytest.raises(ValueError, match="n_dense"):
        _planner.EllipseModel(*head, xs, ys, slopes, *tail[:5], 0, gl, gl)


@pytest.mark.parametrize("moves, new_cut, rounds", [(False, False, 1), (True, False, 8), (False, True, 8)])
def test_a_start_stuck_at_its_point_with_no_new_cut_ends_its_rounds(monkeypatch, moves, new_cut, rounds):
    """A cutting-plane round whose SLSQP run stays at its point, and whose check finds no violated sample not
    already imposed, would be repeated exactly by every further round: the start ends there (the plans are the
    same; ``nit`` counts only the iterations run). A run that moved, or a new cut, goes on to the next round (up to
    ``_MAX_CUT_ROUNDS``). Here SLSQP stands still or takes a
    small step, and every check fails the clearance at an imposed sample or a new one."""
    from reactionless import trajectory as T

    calls = []

    def fake_slsqp(fun, ineq, ineq_jac, z, lb, ub, **kwargs):
        calls.append(z.copy())
        x = z.copy()
        if moves:
            x[0] += 1e-9  # one coordinate only: the others stay where they were
        return x, 1, 8

    real_verdict = T._verdict

    def failing_verdict(problem, ell, m):  # the compiled check and the Python one both end here
        ev = real_verdict(problem, ell, m)
        new = 0.123456789 + 1e-6 * len(calls)
        ev["bad_s"] = np.array([new if new_cut else problem.sample_parameters()[3]])
        ev["failures"] = ev["failures"] or ["arc clearance (stand-in)"]
        ev["violation"] = max(ev["violation"], 1e-3)
        return ev

    monkeypatch.setattr(T, "_slsqp", fake_slsqp)
    monkeypatch.setattr(T, "_verdict", failing_verdict)
    problem = _model_problems()[2]
    result = solve_ellipse(problem, raise_on_failure=False)
    starts = len(T._Model(problem).guesses())
    assert T._MAX_CUT_ROUNDS == 8 and not result.success
    assert len(calls) == starts * rounds and result.n_starts == starts



@needs_planner
def test_at_a_vertex_the_compiled_clearance_row_takes_the_right_segment():
    """A clearance sample whose point lies exactly on a vertex of the polyline (the check adds such samples, where
    the arc crosses a vertex's vertical) takes the slope of the segment on its right, as numpy's
    ``searchsorted(side="right")`` does in ``_Model``. With the chord from (0, 0) to (1, 0) and ``w_x = 0`` the
    sample s = 1/2 lands exactly on x = 1/2, where the slope changes from 0 to 1/3."""
    from reactionless.trajectory import _Model

    surface = PolylineSurface(np.array([-1.0, 0.5, 2.0]), np.array([-0.2, -0.2, 0.3]))
    problem = EllipseProblem(start=np.array([0.0, 0.0]), target=np.array([1.0, 0.0]), depart_angle=math.pi / 2,
                             arrive_angle=-math.pi / 2, surface=surface)
    z = np.array([0.0, 0.4, 1.2])
    py, cc = _Model(problem, compiled=False), _Model(problem, compiled=True)
    for m in (py, cc):
        m.set_samples(np.array([0.5]))
    p, _ = py.points(z, np.array([0.5]))
    assert p[0, 0] == 0.5
    f = 1.0 - math.cos(1.2)  # the row's w_x derivative is -slope * f
    assert cc.fast.ineq_jac(z)[-1, 0] == pytest.approx(-f / 3.0, rel=1e-15)
    np.testing.assert_array_equal(cc.fast.ineq_jac(z)[-1], py.ineq_jac(z)[-1])


# ------------------------------------------------------------- the SLSQP loop and the compiled check
def _slsqp_cases():
    """``(problem, compiled)`` pairs: the model problems, terrain, no surface; the Python and compiled callbacks."""
    problems = [*_model_problems(), terrain_problem(0), terrain_problem(2),
                dataclasses.replace(air_floating_problem(), surface=None)]
    return [(p, c) for p in problems for c in ((False, True) if _planner is not None else (False,))]


needs_core = pytest.mark.skipif(
    __import__("reactionless.trajectory", fromlist=["_slsqp_core"])._slsqp_core() is None,
    reason="this scipy has no scipy.optimize._slsqplib.slsqp")


@needs_core
@pytest.mark.parametrize("case", range(len(_slsqp_cases())))
def test_the_direct_slsqp_loop_iterates_as_scipys_minimize_bit_for_bit(case):
    """``_slsqp`` drives scipy's own SLSQP iteration with the loop of ``minimize``, less its wrappers: from each
    starting guess (one of them outside the bounds on alpha, which both clip), to convergence, to the iteration
    limit and to a failed line search, the iterate, the iteration count and the exit status are those of
    ``scipy.optimize.minimize(method="SLSQP")``, bit for bit, and so are the compiled twin's fused requests."""
    from reactionless.trajectory import _Model, _slsqp

    problem, compiled = _slsqp_cases()[case]
    model = _Model(problem, compiled=compiled)
    f, g, gj = model.callbacks()
    starts = model.guesses() + [np.array([0.2, 0.1, math.pi + 0.3])]
    statuses = set()
    for z0 in starts:
        for maxiter in (150, 3):
            ref = _slsqp(f, g, gj, z0, model.lb, model.ub, maxiter=maxiter, ftol=1e-12, direct=False)
            drivers = [dict(direct=True)] + ([dict(direct=True, fused=model.fast)] if compiled else [])
            for kw in drivers:
                got = _slsqp(f, g, gj, z0, model.lb, model.ub, maxiter=maxiter, ftol=1e-12, **kw)
                np.testing.assert_array_equal(got[0], ref[0])
                assert got[1:] == ref[1:], kw
            statuses.add(ref[2])
    assert 9 in statuses and statuses & {0, 8}  # the limit, and convergence or a failed line search, were met


@needs_core
def test_the_direct_slsqp_loop_without_constraints_is_scipys():
    """With no constraint row (SLSQP's work space then grows by 2 n (n + 1)), the direct loop still iterates as
    ``minimize``, here on a bounded quadratic whose minimum lies on a bound."""
    from reactionless.trajectory import _slsqp

    def fun(x):
        return float((x[0] - 1.0) ** 2 + 10.0 * (x[1] + 2.0) ** 2 + (x[2] - 3.0) ** 4), \
            np.array([2.0 * (x[0] - 1.0), 20.0 * (x[1] + 2.0), 4.0 * (x[2] - 3.0) ** 3])

    none, none_jac = (lambda x: np.zeros(0)), (lambda x: np.zeros((0, 3)))
    lb, ub = np.array([-np.inf, -1.0, -np.inf]), np.array([np.inf, np.inf, 2.5])
    ref = _slsqp(fun, none, none_jac, np.zeros(3), lb, ub, maxiter=100, ftol=1e-12, direct=False)
    got = _slsqp(fun, none, none_jac, np.zeros(3), lb, ub, maxiter=100, ftol=1e-12, direct=True)
    np.testing.assert_array_equal(got[0], ref[0])
    assert got[1:] == ref[1:] and ref[2] == 0
    np.testing.assert_allclose(ref[0], [1.0, -1.0, 2.5], atol=1e-5)  # on the bounds of y and z


def test_without_scipys_slsqp_core_minimize_plans_the_same_and_asking_for_it_is_refused(monkeypatch):
    """Where ``scipy.optimize._slsqplib.slsqp`` is missing (scipy before 1.16, or a private name gone), the planner
    calls ``minimize``: the same plan, bit for bit. Requiring the direct loop then says what is missing."""
    import reactionless.trajectory as T

    problem = _model_problems()[2]
    want = solve_ellipse(problem)
    monkeypatch.setattr(T, "_slsqp_core", lambda: None)
    calls = []
    real = T.minimize
    monkeypatch.setattr(T, "minimize", lambda *a, **k: calls.append(1) or real(*a, **k))
    got = solve_ellipse(problem)
    assert calls  # minimize ran
    np.testing.assert_array_equal(got.x, want.x)
    assert (got.nit, got.n_starts, got.message) == (want.nit, want.n_starts, want.message)
    model = T._Model(problem)
    with pytest.raises(ConfigError, match=r"^direct SLSQP: scipy\.optimize\._slsqplib\.slsqp is not available or not "
                                          r"the interface of scipy 1\.16 or 1\.17$"):
        T._slsqp(*model.callbacks(), model.guesses()[0], model.lb, model.ub, maxiter=10, ftol=1e-12, direct=True)


@needs_planner
@pytest.mark.parametrize("index", range(5))
def test_the_compiled_check_equals_the_python_one_to_round_off(index):
    """``fast.check`` is the twin of ``_Model.to_ellipse``, ``Ellipse.arc_length`` and ``_metrics``. At random points
    of the search space its ellipse is the same curve (its tilt from a closed-form 2x2 SVD may differ from numpy's by
    pi: compared by the points along the arc), its arc length, end errors, directions and clearance profile agree
    to round-off, and the violated parameters it picks as new cuts are the same; the verdicts are the same."""
    from reactionless.trajectory import _metrics, _Model, _pick_cuts, _verdict

    short = PolylineSurface(np.array([0.01, 0.02, 0.03]), np.array([0.001, -0.002, 0.004]))
    problem = [*_model_problems(), dataclasses.replace(_model_problems()[2], surface=short),
               dataclasses.replace(air_floating_problem(), surface=None)][index]
    rng = np.random.default_rng(200 + index)
    py, cc = _Model(problem, compiled=False), _Model(problem, compiled=True)
    keys = ("e0", "e1", "dep", "arr", "min_clearance", "margin", "height_k", "required_k", "x_k")
    with_cuts = 0
    for _ in range(60):
        z = np.array([rng.normal(0.0, 0.7), rng.normal(0.0, 0.7), rng.uniform(0.05, 3.0)])
        ell = py.to_ellipse(z)
        out = cc.fast.check(z)
        twin = Ellipse(*out[:7])
        s = np.linspace(0.0, 1.0, 9)
        np.testing.assert_allclose(twin.point(twin.theta1 + s * (twin.theta2 - twin.theta1)),
                                   ell.point(ell.theta1 + s * (ell.theta2 - ell.theta1)), rtol=0, atol=1e-12 * py.L)
        assert (twin.a, twin.b) == (pytest.approx(ell.a, rel=1e-13), pytest.approx(ell.b, rel=1e-13))
        assert out[7] == pytest.approx(ell.arc_length(), rel=1e-11)
        m = _metrics(problem, ell)
        for k, got in zip(keys, out[8:17]):
            want = m[k]
            if not math.isfinite(want):
                assert (got == want) or (math.isnan(got) and math.isnan(want)), k
            else:
                assert got == pytest.approx(want, rel=1e-11, abs=1e-12 * py.L), k
        np.testing.assert_allclose(out[17], m["bad_s"], rtol=0, atol=1e-12)
        with_cuts += out[17].size > 0
        if problem.surface is not None:  # on the twin's own profile, its choices are exactly Python's rules
            s_c, x_c, h_c = cc.fast.profile(z)
            gap_c = h_c - problem.required_clearance(s_c)
            k = int(np.argmin(gap_c))  # the first of equal gaps, as numpy's argmin
            assert (out[12], out[13], out[14], out[16]) == (h_c.min(), gap_c[k], h_c[k], x_c[k])
            np.testing.assert_array_equal(out[17], _pick_cuts(s_c, gap_c))
        got_v, want_v = _verdict(problem, twin, dict(zip(keys + ("bad_s",), out[8:]))), _verdict(problem, ell, m)
        assert len(got_v["failures"]) == len(want_v["failures"])
        assert got_v["violation"] == pytest.approx(want_v["violation"], rel=1e-9, abs=1e-12)
    if problem.surface is not None:
        assert with_cuts >= 10  # the cuts were compared, not only empty lists
    # a degenerate ellipse (w = 0: det M = 0), or a non-finite one, is None for the twin, ConfigError for the reference
    for z in (np.array([0.0, 0.0, 1.0]), np.array([np.nan, 0.2, 1.0])):  # (the loop checks isfinite first)
        with np.errstate(invalid="ignore"):  # numpy's det of a NaN matrix
            assert cc.fast.check(z) is None and cc.check(z) is None and py.check(z) is None
            with pytest.raises(ConfigError):
                py.to_ellipse(z)


@needs_planner
def test_the_compiled_check_takes_circles_and_picks_among_equal_gaps_as_python():
    """A circle's minor semi-axis, |det M| / a, can round one ulp above a; the twin keeps b <= a, so the half-circle
    starting guesses (w = n / 2 across the chord, alpha = pi / 2) are checked, not thrown away as degenerate. On the
    symmetric arc of the dip test, gaps tie exactly at s and 1 - s: the twin takes the first, as numpy does."""
    from reactionless.trajectory import _Model, _pick_cuts

    rng = np.random.default_rng(3)
    for _ in range(300):
        target = rng.uniform(-0.1, 0.1, 2)
        problem = EllipseProblem(start=np.zeros(2), target=target, depart_angle=1.0, arrive_angle=-1.0)
        model = _Model(problem, compiled=True)
        n = np.array([-model.D[1], model.D[0]])
        z = np.array([0.5 * n[0], 0.5 * n[1], math.pi / 2])
        out = model.fast.check(z)
        assert out is not None and out[1] <= out[0] and out[1] == pytest.approx(out[0], rel=1e-14)
        assert model.check(z) is not None
    base = EllipseProblem(start=np.array([0.0, 0.0]), target=np.array([0.04, 0.0]), depart_angle=-math.pi / 2,
                          arrive_angle=math.pi / 2, clearance=0.0)
    surface = PolylineSurface(np.array([-1.0, 1.0]), np.full(2, -0.012 + 2e-6))
    problem = dataclasses.replace(base, surface=surface)
    fast = _Model(problem, compiled=True).fast
    z = np.array([0.0, -0.3, math.pi / 2])
    s_c, x_c, h_c = fast.profile(z)
    gap = h_c - problem.required_clearance(s_c)
    out = fast.check(z)
    k = int(np.argmin(gap))
    assert out[16] == x_c[k]
    np.testing.assert_array_equal(out[17], _pick_cuts(s_c, gap))


def test_the_direct_loop_is_used_only_on_the_scipy_it_was_checked_against(monkeypatch):
    """The private SLSQP function is taken only on scipy 1.16 and 1.17, and only if the direct loop with it gives
    ``minimize``'s iterate on a small problem: another release, a function of another interface (scipy's main
    branch adds fields to its state) or one that iterates otherwise leaves the planner on ``minimize``."""
    import scipy
    from scipy.optimize import _slsqplib

    import reactionless.trajectory as T

    find = T._slsqp_core.__wrapped__  # uncached
    real = _slsqplib.slsqp
    monkeypatch.setattr(scipy, "__version__", "1.17.1")
    assert find() is real
    for version in ("1.18.0", "2.0.0", "1.15.3"):
        monkeypatch.setattr(scipy, "__version__", version)
        assert find() is None, version
    monkeypatch.setattr(scipy, "__version__", "1.16.2")

    def other_interface(state, *args):
        if "optimality" not in state:
            raise _slsqplib.error("optimality not found in the dictionary.")

    def other_iterates(state, fx, g, C, d, x, *args):
        real(state, fx, g, C, d, x, *args)
        x[0] += 1e-12

    def other_end(state, fx, g, C, d, x, *args):  # the same iterations and status, another final point
        real(state, fx, g, C, d, x, *args)
        if abs(state["mode"]) != 1:
            x[0] += 1e-12

    for core in (other_interface, other_iterates, other_end):
        monkeypatch.setattr(_slsqplib, "slsqp", core)
        assert find() is None, core.__name__
    monkeypatch.setattr(_slsqplib, "slsqp", real)
    assert find() is real


@needs_core
def test_the_direct_loop_refuses_bounds_and_gradients_it_cannot_pass_on():
    """Bounds of the wrong length, NaN or crossed, and a gradient of the wrong size, are refused before scipy's C
    function could read past an array."""
    from reactionless.trajectory import _slsqp

    def fun(x):
        return float(x @ x), 2.0 * x

    def none(x):
        return np.zeros(0)

    def none_jac(x):
        return np.zeros((0, 3))

    z, inf = np.zeros(3), np.inf
    for lb, ub in (([-inf] * 2, [inf] * 2), ([-inf, np.nan, 0.0], [inf] * 3), ([-inf, 1.0, 0.0], [inf, 0.5, inf])):
        with pytest.raises(ValueError, match="SLSQP bounds"):
            _slsqp(fun, none, none_jac, z, np.array(lb), np.array(ub), maxiter=5, ftol=1e-12, direct=True)
    with pytest.raises(ValueError, match="SLSQP gradient: expected 3 values, got 2"):
        _slsqp(lambda x: (0.0, np.zeros(2)), none, none_jac, z, np.full(3, -inf), np.full(3, inf), maxiter=5,
               ftol=1e-12, direct=True)


def test_the_cuts_are_the_worst_violations_one_per_fortieth_of_the_arc():
    """The check hands back, as new cuts, the parameters of the worst clearance violations: the worst first, no
    two within 1/40 of the arc, at most 8; every violating sample left out lies within 1/40 of a cut at least as
    bad (or 8 were taken). Here an arc dips under a flat surface over its middle third."""
    from reactionless.trajectory import _clearance_profile, _metrics

    ell = Ellipse(0.02, 0.01, 0.0, 0.02, 0.0, math.pi, 2 * math.pi)  # the lower half, from (0, 0) to (0.04, 0)
    for depth, n_cuts in ((-0.0095, None), (-0.003, 8)):
        surface = PolylineSurface(np.array([-1.0, 1.0]), np.array([depth, depth]))
        problem = EllipseProblem(start=[0.0, 0.0], target=[0.04, 0.0], depart_angle=-math.pi / 2,
                                 arrive_angle=math.pi / 2, surface=surface, clearance=0.0)
        cuts = _metrics(problem, ell)["bad_s"]
        sv, _, hgt = _clearance_profile(surface, ell)
        gap = hgt - problem.required_clearance(sv)
        gap_at = dict(zip(sv.tolist(), gap.tolist()))
        assert cuts[0] == sv[np.argmin(gap)]
        assert 1 <= cuts.size <= 8 and (n_cuts is None or cuts.size == n_cuts)
        assert all(abs(a - b) > 0.025 for i, a in enumerate(cuts) for b in cuts[i + 1:])
        assert [gap_at[c] for c in cuts] == sorted(gap_at[c] for c in cuts)
        if cuts.size < 8:
            for s_k, g_k in zip(sv, gap):
                if g_k < -1e-6 and s_k not in cuts:
                    assert any(abs(s_k - c) <= 0.025 and gap_at[c] <= g_k for c in cuts), s_k


@needs_planner
def test_the_compiled_clearance_profile_crosses_every_vertex_the_python_one_does():
    """``fast.profile`` is the twin of ``_clearance_profile``: the uniform samples, then the arc's crossings of the
    verticals through the polyline's vertices, in that order. The vertices are placed where a search window
    narrower by one vertex would miss them: between the arc's true x extreme and its outermost uniform sample (arcs
    that bulge beyond their ends), and two each between the start and the first uniform sample and between the
    last one and the target. Python's profile crosses each of them, and the compiled one gives the same samples,
    points and heights."""
    from reactionless.trajectory import _clearance_profile, _Model

    base = EllipseProblem(start=np.array([0.0, 0.0]), target=np.array([0.04, 0.006]), depart_angle=math.pi / 2,
                          arrive_angle=-math.pi / 2)
    rng = np.random.default_rng(7)
    beyond = {"min": 0, "max": 0}
    for z in (np.array([0.3, -0.6, 2.6]), np.array([-0.2, 0.5, 2.2]), np.array([0.4, 0.3, 1.0]),
              np.array([-0.5, -0.4, 2.9]), np.array([0.1, 0.9, 2.4]), np.array([0.0, 0.15, 0.6])):
        ell = _Model(base, compiled=False).to_ellipse(z)  # the last arc is flat: its ends are its x extremes
        span = ell.theta2 - ell.theta1
        x_u = ell.point(ell.theta1 + np.arange(1, 401) / 401.0 * span)[:, 0]
        x_all = ell.point(ell.theta1 + np.linspace(0.0, 1.0, 400001) * span)[:, 0]
        lo, hi = min(x_u.min(), ell.start[0], ell.end[0]), max(x_u.max(), ell.start[0], ell.end[0])
        placed = []
        if x_all.min() < lo - 1e-9:
            placed.append(0.5 * (x_all.min() + lo))
            beyond["min"] += 1
        if x_all.max() > hi + 1e-9:
            placed.append(0.5 * (x_all.max() + hi))
            beyond["max"] += 1
        for x_end, x_near in ((ell.start[0], x_u[0]), (ell.end[0], x_u[-1])):
            placed += [x_near + f * (x_end - x_near) for f in (0.3, 0.6)]
        xs = np.sort([x_all.min() - 0.01, x_all.max() + 0.01, *placed])
        surface = PolylineSurface(xs, rng.uniform(-0.01, 0.0, xs.size))
        sv, pts, hgt = _clearance_profile(surface, ell)
        for xv in placed:
            assert np.abs(pts[400:, 0] - xv).min() < 1e-12, xv  # Python crosses each placed vertex
        s_c, x_c, h_c = _Model(dataclasses.replace(base, surface=surface), compiled=True).fast.profile(z)
        assert s_c.shape == sv.shape
        np.testing.assert_allclose(s_c, sv, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x_c, pts[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(h_c, hgt, rtol=0, atol=1e-12)
    assert beyond["min"] and beyond["max"] and ell.end[0] > x_u.max() and ell.start[0] < x_u.min()
    assert _Model(base, compiled=True).fast.profile(z) is None  # no surface: no profile


@needs_planner
def test_a_dip_within_the_clearance_tolerance_is_no_cut_for_either_check():
    """An arc whose lowest point lies 0.5 um under a flat surface passes (the tolerance is 1 um): no cut, in the
    Python check and the compiled one; 2 um under, the lowest point is the one cut of both."""
    from reactionless.trajectory import _metrics, _Model

    base = EllipseProblem(start=np.array([0.0, 0.0]), target=np.array([0.04, 0.0]), depart_angle=-math.pi / 2,
                          arrive_angle=math.pi / 2, clearance=0.0)
    z = np.array([0.0, -0.3, math.pi / 2])
    ell = _Model(base, compiled=False).to_ellipse(z)
    y_low = ell.point(np.linspace(ell.theta1, ell.theta2, 100001))[:, 1].min()
    assert y_low == pytest.approx(-0.012, rel=1e-9)  # semi-axes 20 and 12 mm: the lower half over the chord
    for under, cuts in ((5e-7, 0), (2e-6, 1)):
        surface = PolylineSurface(np.array([-1.0, 1.0]), np.full(2, y_low + under))
        problem = dataclasses.replace(base, surface=surface)
        out = _Model(problem, compiled=True).fast.check(z)
        m = _metrics(problem, ell)
        assert out[17].size == m["bad_s"].size == cuts
        # the uniform samples straddle the lowest point (s = 1/2 is none of them): 0.1 um higher
        assert out[13] == pytest.approx(-under, abs=1.5e-7) and m["margin"] == pytest.approx(-under, abs=1.5e-7)
        if cuts:
            assert out[17][0] == pytest.approx(0.5, abs=1.5 / 401) and m["bad_s"][0] == pytest.approx(0.5, abs=1.5 / 401)
