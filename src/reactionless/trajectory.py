"""Elliptical swing trajectory of the idling gripper (SPEC section 4, paper eqs. 18-23).

The idling tip moves on an ellipse with semi-axes ``a >= b > 0``, tilt
``psi`` and centre ``r = (rx, ry)``::

    x(theta) = a cos(theta) cos(psi) - b sin(theta) sin(psi) + rx
    y(theta) = a cos(theta) sin(psi) + b sin(theta) cos(psi) + ry

from ``theta1`` (the start tip position) to ``theta2`` (the target). The paper
finds the ellipse by a constrained nonlinear optimisation without naming the
objective; :func:`solve_ellipse` minimises the **arc length** from ``theta1``
to ``theta2`` subject to

* passing through the start at ``theta1`` and the target at ``theta2``;
* the direction of motion (the tangent *with the sign of travel*) being
  within ``eps0`` of ``depart_angle`` at the start and within ``epsd`` of
  ``arrive_angle`` at the target (paper eqs. 22-23);
* ``max_axis >= a >= b >= min_b`` and ``0 < |theta2 - theta1| < 2 pi``;
* if a surface is given, a clearance profile ``clearance * 4 s (1 - s)``
  above the surface, ``s`` being the normalised parameter
  ``(theta - theta1) / (theta2 - theta1)``. It is imposed at ``n_samples``
  evenly spaced interior points, and the result is verified on a dense
  sample plus, exactly, wherever the arc crosses the vertical through a
  surface vertex; violated points are added to the imposed set and the
  solve is repeated (so thin terrain steps next to the feet are not missed).

The shortest arc tends to be flat: it hugs the chord as closely as the
clearance profile, ``min_b`` and the end directions allow; raise
``clearance`` for a higher swing.

The tip posture angle ``gamma`` goes from its start to its target value at a
constant rate, as does ``theta`` (:class:`SwingTrajectory`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, OptimizeResult, minimize

from reactionless.checks import check_number
from reactionless.errors import ConfigError, TrajectoryError
from reactionless.surface import PolylineSurface

__all__ = [
    "Ellipse",
    "EllipseProblem",
    "EllipseResult",
    "SwingTrajectory",
    "ellipse_point",
    "ellipse_tangent",
    "solve_ellipse",
    "plan_swing",
]

_TWO_PI = 2.0 * math.pi
_DEFAULT_EPS = float(np.deg2rad(2.0))

# Tolerances used to decide success (world units) and margins by which the
# optimiser's constraints are tightened so that its answer passes them.
_TOL_ENDPOINT = 1e-9  # m
_TOL_ANGLE = 1e-6  # rad (the optimiser meets active angle constraints to ~1e-8)
_TOL_CLEARANCE = 1e-6  # m
_MARGIN_ANGLE = 1e-6  # rad
_MARGIN_CLEARANCE = 2e-6  # m
_N_DENSE = 400  # uniform samples of the verification, besides the vertex crossings
_MAX_CUT_ROUNDS = 8


def _check_point(name: str, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected an array of shape (2,), got {value!r}") from None
    if arr.shape != (2,):
        raise ConfigError(f"{name}: expected shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: must be finite")
    arr.setflags(write=False)
    return arr


def _rot(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


# ------------------------------------------------------------------ ellipse
def ellipse_point(params, theta):
    """Point of the ellipse at parameter ``theta`` (paper eqs. 18-21).

    Parameters
    ----------
    params : Ellipse
        Anything with attributes ``a, b, psi, rx, ry``.
    theta : float or array_like, shape (n,)

    Returns
    -------
    numpy.ndarray, shape (2,) or (n, 2)
    """
    th = np.asarray(theta, dtype=float)
    c, s = np.cos(th), np.sin(th)
    cp, sp = math.cos(params.psi), math.sin(params.psi)
    ex, ey = params.a * c, params.b * s
    return np.stack([cp * ex - sp * ey + params.rx, sp * ex + cp * ey + params.ry], axis=-1)


def ellipse_tangent(params, theta):
    """Derivative ``d p / d theta`` of :func:`ellipse_point`.

    Parameters
    ----------
    params : Ellipse
    theta : float or array_like, shape (n,)

    Returns
    -------
    numpy.ndarray, shape (2,) or (n, 2)
        Not normalised; points in the direction of increasing ``theta``.
    """
    th = np.asarray(theta, dtype=float)
    c, s = np.cos(th), np.sin(th)
    cp, sp = math.cos(params.psi), math.sin(params.psi)
    ex, ey = -params.a * s, params.b * c
    return np.stack([cp * ex - sp * ey, sp * ex + cp * ey], axis=-1)


def _gauss_legendre_01(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


_GL_OBJ = _gauss_legendre_01(48)
_GL_FINE = _gauss_legendre_01(24)
_EYE2 = np.eye(2)
_EYE2.setflags(write=False)


@dataclass(frozen=True)
class Ellipse:
    """Elliptical arc from ``theta1`` to ``theta2``.

    Parameters
    ----------
    a, b : float
        Semi-axes [m], ``a >= b > 0``.
    psi : float
        Tilt of the ``a`` axis from +X [rad].
    rx, ry : float
        Centre [m].
    theta1, theta2 : float
        Start and end parameter [rad], ``theta1 != theta2``; motion runs from
        ``theta1`` to ``theta2`` (clockwise if ``theta2 < theta1``).
    """

    a: float
    b: float
    psi: float
    rx: float
    ry: float
    theta1: float
    theta2: float

    def __post_init__(self) -> None:
        for name in ("a", "b", "psi", "rx", "ry", "theta1", "theta2"):
            object.__setattr__(self, name, check_number(getattr(self, name), name))
        if not self.b > 0.0:
            raise ConfigError(f"b: must be positive, got {self.b!r}")
        if not self.a >= self.b:
            raise ConfigError(f"a: must be >= b = {self.b!r}, got {self.a!r}")
        if self.theta2 == self.theta1:
            raise ConfigError("theta2: must differ from theta1")

    @property
    def direction(self) -> float:
        """``sign(theta2 - theta1)``: +1 counter-clockwise, -1 clockwise."""
        return 1.0 if self.theta2 > self.theta1 else -1.0

    @property
    def start(self) -> np.ndarray:
        """Point at ``theta1``, shape (2,)."""
        return self.point(self.theta1)

    @property
    def end(self) -> np.ndarray:
        """Point at ``theta2``, shape (2,)."""
        return self.point(self.theta2)

    def point(self, theta):
        """Point(s) at ``theta``, shape (2,) or (n, 2); see :func:`ellipse_point`."""
        return ellipse_point(self, theta)

    def tangent(self, theta):
        """``d p / d theta``, shape (2,) or (n, 2); see :func:`ellipse_tangent`."""
        return ellipse_tangent(self, theta)

    def velocity_direction(self, theta):
        """Unit direction of motion ``sign(theta2 - theta1) dp/dtheta / |dp/dtheta|``.

        Returns
        -------
        numpy.ndarray, shape (2,) or (n, 2)
        """
        t = ellipse_tangent(self, theta)
        return self.direction * t / np.linalg.norm(t, axis=-1, keepdims=True)

    def arc_length(self) -> float:
        """Length of the arc from ``theta1`` to ``theta2`` [m] (composite Gauss-Legendre)."""
        s, w = _GL_FINE
        edges = np.linspace(self.theta1, self.theta2, 17)
        th = (edges[:-1, None] + np.diff(edges)[:, None] * s[None, :]).ravel()
        speed = np.hypot(self.a * np.sin(th), self.b * np.cos(th))
        return float(abs(self.theta2 - self.theta1) / 16.0 * np.sum(np.tile(w, 16) * speed))

    def sample(self, n: int) -> np.ndarray:
        """``n >= 2`` points at evenly spaced ``theta`` from ``theta1`` to ``theta2``.

        Returns
        -------
        numpy.ndarray, shape (n, 2)
        """
        if int(n) != n or n < 2:
            raise ConfigError(f"n: must be an integer >= 2, got {n!r}")
        return self.point(np.linspace(self.theta1, self.theta2, int(n)))


# ------------------------------------------------------------------ problem
@dataclass(frozen=True, eq=False)
class EllipseProblem:
    """Conditions on the swing ellipse.

    Parameters
    ----------
    start, target : numpy.ndarray, shape (2,)
        Start and target tip positions [m] (distinct).
    depart_angle : float
        Desired direction of motion when leaving ``start`` [rad], e.g. the
        outward surface normal there.
    arrive_angle : float
        Desired direction of motion on arrival at ``target`` [rad], e.g. the
        *inward* surface normal there.
    eps0, epsd : float
        Tolerances on the departure / arrival direction [rad], in
        ``[0, pi/2)``; default 2 deg.
    surface : PolylineSurface or None
        Ground to keep clear of; ``None`` disables the clearance condition.
    clearance : float
        Required height above the surface at mid-arc [m]; the required
        profile is ``clearance * 4 s (1 - s)`` (see :meth:`required_clearance`
        for ends that lie below the surface).
    min_b : float
        Lower bound on the minor semi-axis [m].
    max_axis : float
        Upper bound on the major semi-axis [m].
    n_samples : int
        Number of interior samples ``s = k / (n_samples + 1)`` at which the
        clearance is imposed and checked.

    Notes
    -----
    :func:`solve_ellipse` adds further constrained samples where its dense
    verification finds the clearance violated, so ``n_samples`` is the
    starting set, not the final one.
    """

    start: np.ndarray
    target: np.ndarray
    depart_angle: float
    arrive_angle: float
    eps0: float = _DEFAULT_EPS
    epsd: float = _DEFAULT_EPS
    surface: PolylineSurface | None = None
    clearance: float = 0.002
    min_b: float = 1e-3
    max_axis: float = 1.0
    n_samples: int = 40

    def __post_init__(self) -> None:
        start = _check_point("start", self.start)
        target = _check_point("target", self.target)
        if np.linalg.norm(target - start) < 1e-9:
            raise ConfigError("target: must differ from start")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "target", target)
        for name in ("depart_angle", "arrive_angle", "eps0", "epsd", "clearance", "min_b", "max_axis"):
            object.__setattr__(self, name, check_number(getattr(self, name), name))
        for name in ("eps0", "epsd"):
            if not 0.0 <= getattr(self, name) < 0.5 * math.pi:
                raise ConfigError(f"{name}: must lie in [0, pi/2), got {getattr(self, name)!r}")
        if self.surface is not None and not isinstance(self.surface, PolylineSurface):
            raise ConfigError(f"surface: expected PolylineSurface or None, got {type(self.surface).__name__}")
        if not self.clearance >= 0.0:
            raise ConfigError(f"clearance: must be non-negative, got {self.clearance!r}")
        if not self.min_b > 0.0:
            raise ConfigError(f"min_b: must be positive, got {self.min_b!r}")
        if not self.max_axis > self.min_b:
            raise ConfigError(f"max_axis: must exceed min_b = {self.min_b!r}, got {self.max_axis!r}")
        if isinstance(self.n_samples, bool) or not isinstance(self.n_samples, (int, np.integer)) or self.n_samples < 1:
            raise ConfigError(f"n_samples: must be a positive integer, got {self.n_samples!r}")
        object.__setattr__(self, "n_samples", int(self.n_samples))
        sink = (0.0, 0.0)
        if self.surface is not None:
            sink = tuple(min(0.0, float(self.surface.height_above(p))) for p in (start, target))
        object.__setattr__(self, "_sink", sink)

    @property
    def depart_direction(self) -> np.ndarray:
        """Unit vector of ``depart_angle``, shape (2,)."""
        return np.array([math.cos(self.depart_angle), math.sin(self.depart_angle)])

    @property
    def arrive_direction(self) -> np.ndarray:
        """Unit vector of ``arrive_angle``, shape (2,)."""
        return np.array([math.cos(self.arrive_angle), math.sin(self.arrive_angle)])

    def sample_parameters(self) -> np.ndarray:
        """Interior normalised parameters ``s``, shape (n_samples,)."""
        return np.arange(1, self.n_samples + 1) / (self.n_samples + 1.0)

    def required_clearance(self, s) -> np.ndarray:
        """Required height above the surface at normalised parameter(s) ``s``.

        ``clearance * 4 s (1 - s)``, lowered by ``d0 (1 - s) + d1 s`` where
        ``d0, d1 <= 0`` are the heights of the start / target above the
        surface when they lie below it (zero otherwise), so that an arc from a
        tip slightly sunk into the ground may emerge from it.

        Parameters
        ----------
        s : float or array_like, shape (n,)

        Returns
        -------
        numpy.ndarray, shape like ``s``
        """
        s = np.asarray(s, dtype=float)
        return self.clearance * 4.0 * s * (1.0 - s) + self._sink[0] * (1.0 - s) + self._sink[1] * s


class EllipseResult(OptimizeResult):
    """Outcome of :func:`solve_ellipse` (a :class:`scipy.optimize.OptimizeResult`).

    Attributes
    ----------
    ellipse : Ellipse
        Best ellipse found (the feasible one of shortest arc on success).
    success : bool
        Whether every condition of the problem holds (checked after solving).
    message : str
        ``"ok"`` or the failed conditions at the best attempt.
    arc_length : float
        Arc length [m] (the objective).
    depart_error, arrive_error : float
        Angle [rad] between the direction of motion and the desired one.
    min_clearance : float
        Smallest ``height_above`` over the interior samples [m] (``inf``
        without a surface).
    clearance_margin : float
        Smallest height above the required clearance profile [m].
    endpoint_error : float
        Largest distance from the arc ends to start / target [m].
    x : numpy.ndarray, shape (7,)
        ``(a, b, psi, rx, ry, theta1, theta2)``.
    nit : int
        Total SLSQP iterations over all starting guesses tried.
    n_starts : int
        Number of starting guesses tried.
    """


def _direction_error(m: np.ndarray, d: np.ndarray) -> float:
    return float(abs(math.atan2(m[0] * d[1] - m[1] * d[0], m[0] * d[0] + m[1] * d[1])))


def _evaluate(problem: EllipseProblem, ell: Ellipse) -> dict:
    """Check every condition of ``problem`` on ``ell``; return metrics and failures."""
    return _verdict(problem, ell, _metrics(problem, ell))


def _metrics(problem: EllipseProblem, ell: Ellipse) -> dict:
    """The numbers :func:`_verdict` judges ``ell`` by (the reference of ``_planner``'s ``check``).

    The end errors and directions; over a surface, the clearance profile's smallest height, its
    smallest margin over the required profile (with the height, the requirement and ``x`` there),
    and the parameters of the worst violations (at most one per 1/40 of the arc, 8 in all).
    """
    e0 = float(np.linalg.norm(ell.start - problem.start))
    e1 = float(np.linalg.norm(ell.end - problem.target))
    dep = _direction_error(ell.velocity_direction(ell.theta1), problem.depart_direction)
    arr = _direction_error(ell.velocity_direction(ell.theta2), problem.arrive_direction)
    out = {"e0": e0, "e1": e1, "dep": dep, "arr": arr, "min_clearance": math.inf, "margin": math.inf,
           "height_k": math.nan, "required_k": math.nan, "x_k": math.nan, "bad_s": np.empty(0)}
    if problem.surface is not None:
        sv, pts, hgt = _clearance_profile(problem.surface, ell)
        req = problem.required_clearance(sv)
        gap = hgt - req
        k = int(np.argmin(gap))
        out.update(min_clearance=float(hgt.min()), margin=float(gap[k]), height_k=float(hgt[k]),
                   required_k=float(req[k]), x_k=float(pts[k, 0]), bad_s=_pick_cuts(sv, gap))
    return out


#: The :func:`_metrics` that ``_planner``'s ``check`` returns after the ellipse and its arc length, in its order.
_CHECK_METRICS = ("e0", "e1", "dep", "arr", "min_clearance", "margin", "height_k", "required_k", "x_k", "bad_s")


def _pick_cuts(sv: np.ndarray, gap: np.ndarray) -> np.ndarray:
    """The parameters of the worst clearance violations (``gap < -1 um``), the worst first (ties in ``sv``'s
    order), none within 1/40 of the arc of one picked before, 8 at most: the new cuts."""
    bad = gap < -_TOL_CLEARANCE
    picked: list[float] = []
    for sk in sv[bad][np.argsort(gap[bad], kind="stable")]:
        if all(abs(sk - q) > 0.025 for q in picked):
            picked.append(float(sk))
        if len(picked) == 8:
            break
    return np.array(picked)


def _verdict(problem: EllipseProblem, ell: Ellipse, m: dict) -> dict:
    """The failures and the violation of ``ell`` from its :func:`_metrics` ``m`` (Python's or compiled)."""
    fails: list[str] = []
    e0, e1, dep, arr, margin = m["e0"], m["e1"], m["dep"], m["arr"], m["margin"]
    if e0 > _TOL_ENDPOINT:
        fails.append(f"arc misses the start by {e0:.3g} m")
    if e1 > _TOL_ENDPOINT:
        fails.append(f"arc misses the target by {e1:.3g} m")
    if dep > problem.eps0 + _TOL_ANGLE:
        fails.append(
            f"departure direction off by {math.degrees(dep):.3g} deg > eps0 = {math.degrees(problem.eps0):.3g} deg"
        )
    if arr > problem.epsd + _TOL_ANGLE:
        fails.append(
            f"arrival direction off by {math.degrees(arr):.3g} deg > epsd = {math.degrees(problem.epsd):.3g} deg"
        )
    if ell.b < problem.min_b * (1.0 - 1e-9):
        fails.append(f"minor semi-axis b = {ell.b:.4g} m < min_b = {problem.min_b:.4g} m")
    if ell.a > problem.max_axis * (1.0 + 1e-9):
        fails.append(f"major semi-axis a = {ell.a:.4g} m > max_axis = {problem.max_axis:.4g} m")
    span = abs(ell.theta2 - ell.theta1)
    if span >= _TWO_PI:
        fails.append(f"|theta2 - theta1| = {span:.4f} rad >= 2 pi")
    if margin < -_TOL_CLEARANCE:
        hk, rk, xk = m["height_k"], m["required_k"], m["x_k"]
        if hk < 0.0:
            fails.append(f"arc dips {-hk * 1e3:.3g} mm below the surface at x = {xk:.4f} m")
        else:
            fails.append(f"arc clearance {hk * 1e3:.3g} mm < required {rk * 1e3:.3g} mm at x = {xk:.4f} m")
    chord = float(np.linalg.norm(problem.target - problem.start))
    violation = (
        max(e0, e1) / chord
        + max(0.0, dep - problem.eps0)
        + max(0.0, arr - problem.epsd)
        + max(0.0, -margin) / chord
        + max(0.0, problem.min_b - ell.b) / chord
        + max(0.0, ell.a - problem.max_axis) / chord
    )
    return {
        "endpoint_error": max(e0, e1),
        "depart_error": dep,
        "arrive_error": arr,
        "min_clearance": m["min_clearance"],
        "clearance_margin": margin,
        "failures": fails,
        "violation": violation,
        "bad_s": m["bad_s"],
    }


def _clearance_profile(surface: PolylineSurface, ell: Ellipse, n_dense: int = _N_DENSE):
    """Height of the open arc above ``surface`` where it matters.

    Uniform samples in ``s`` plus, exactly, every point where the arc crosses
    the vertical line through a surface vertex (where the polyline has its
    kinks, so that a thin step between two samples cannot go unnoticed).

    Returns
    -------
    s : numpy.ndarray, shape (k,)
        Normalised parameters in ``(0, 1)``.
    points : numpy.ndarray, shape (k, 2)
    height : numpy.ndarray, shape (k,)
        ``surface.height_above(points)``.
    """
    span = ell.theta2 - ell.theta1
    s_u = np.arange(1, n_dense + 1) / (n_dense + 1.0)
    x_u = ell.point(ell.theta1 + s_u * span)[:, 0]
    lo, hi = min(x_u.min(), ell.start[0], ell.end[0]), max(x_u.max(), ell.start[0], ell.end[0])
    i0, i1 = np.searchsorted(surface.xs, [lo, hi])
    xv = surface.xs[max(i0 - 1, 0) : i1 + 1]
    # x(theta) - rx = A cos(theta) + B sin(theta) = R cos(theta - delta)
    A, B = ell.a * math.cos(ell.psi), -ell.b * math.sin(ell.psi)
    R, delta = math.hypot(A, B), math.atan2(B, A)
    ratio = (xv - ell.rx) / R
    ok = np.abs(ratio) <= 1.0
    acos = np.arccos(ratio[ok])
    th = np.concatenate([delta + acos, delta - acos])
    s_v = np.mod((th - ell.theta1) * math.copysign(1.0, span), _TWO_PI) / abs(span)
    s_v = s_v[(s_v > 1e-12) & (s_v < 1.0 - 1e-12)]
    sv = np.concatenate([s_u, s_v])
    pts = ell.point(ell.theta1 + sv * span)
    return sv, pts, np.asarray(surface.height_above(pts))


# ----------------------------------------------------------- the optimiser
class _Model:
    """Objective and constraints in normalised coordinates.

    This class is the reference. ``fast``, when ``reactionless._planner`` is
    built, is its compiled twin (``cpp/planner.cpp``): the same formulas,
    equal to round-off (tested), which SLSQP calls through :meth:`callbacks`.

    Lengths are divided by the chord length ``L`` and measured from the
    start, so the start is the origin and the target the unit vector ``D``.
    The ellipse is written as the affine image of a unit-circle arc,
    ``p(phi) = M (cos phi - cos alpha, sin phi + sin alpha)`` for ``phi`` from
    ``-alpha`` to ``alpha``; both ends are met exactly when
    ``M = [w, D / (2 sin alpha)]``, which leaves three variables
    ``z = (w_x, w_y, alpha)``, ``0 < alpha < pi``. The motion direction at
    ``phi`` is ``M (-sin phi, cos phi)`` for either orientation, the semi-axes
    are the singular values of ``M`` and ``theta2 - theta1 = +-2 alpha``.
    """

    lb = np.array([-np.inf, -np.inf, 1e-3])  # SLSQP's bounds on z, the same for every problem
    ub = np.array([np.inf, np.inf, math.pi - 1e-3])
    lb.setflags(write=False)
    ub.setflags(write=False)

    def __init__(self, problem: EllipseProblem, *, compiled: bool | None = None) -> None:
        self.problem = problem
        chord = problem.target - problem.start
        self.L = float(np.linalg.norm(chord))
        self.D = chord / self.L
        self.Dperp = np.array([self.D[1], -self.D[0]])  # d det(M) / d w * (2 sin alpha)
        self.d0 = problem.depart_direction
        self.d1 = problem.arrive_direction
        self.sin_e0 = math.sin(max(problem.eps0 - min(_MARGIN_ANGLE, 0.5 * problem.eps0), 0.0))
        self.sin_ed = math.sin(max(problem.epsd - min(_MARGIN_ANGLE, 0.5 * problem.epsd), 0.0))
        self.mb = problem.min_b / self.L
        self.mx = problem.max_axis / self.L
        self.fast = _compiled_model(self, compiled)
        self.set_samples(problem.sample_parameters())
        self._cache_z = None
        self._ends_z = None

    def callbacks(self):
        """SLSQP's ``(objective, ineq, ineq_jac)``: the compiled ones when built, else this class's."""
        if self.fast is not None:
            return self.fast.objective, self.fast.ineq, self.fast.ineq_jac
        return self.objective, self.ineq, self.ineq_jac

    def set_samples(self, s: np.ndarray) -> None:
        """Normalised parameters at which the clearance constraint is imposed."""
        self.s_cl = np.asarray(s, dtype=float)
        self.req = (self.problem.required_clearance(self.s_cl) + _MARGIN_CLEARANCE) / self.L
        self._cache_z = None
        if self.fast is not None:
            self.fast.set_samples(self.s_cl, self.req)

    # -------------------------------------------------------------- geometry
    def points(self, z: np.ndarray, s: np.ndarray):
        """Points ``(n, 2)`` at normalised parameters ``s`` and their jacobian ``(n, 2, 3)``."""
        w, al = z[:2], z[2]
        sa, ca = math.sin(al), math.cos(al)
        u = 2.0 * s - 1.0
        phi = al * u
        sp, cp = np.sin(phi), np.cos(phi)
        f = cp - ca
        g = (sp + sa) / (2.0 * sa)
        df = -u * sp + sa
        dg = ((u * cp + ca) * sa - (sp + sa) * ca) / (2.0 * sa * sa)
        p = f[:, None] * w + g[:, None] * self.D
        jac = np.zeros((s.size, 2, 3))
        jac[:, 0, 0] = f
        jac[:, 1, 1] = f
        jac[:, :, 2] = df[:, None] * w + dg[:, None] * self.D
        return p, jac

    def _end_velocities(self, z: np.ndarray):
        """``(v, jac)`` of :meth:`_end_velocity` at both ends, for the last ``z`` asked (SLSQP asks the
        objective and the constraints at the same point: the objective reuses the constraints' velocities)."""
        if self._ends_z is None or not (z == self._ends_z).all():
            self._ends_z, self._ends = z.copy(), (self._end_velocity(z, 0), self._end_velocity(z, 1))
        return self._ends

    def _end_velocity(self, z: np.ndarray, end: int):
        """Velocity ``M (-sin phi, cos phi)`` at ``phi = -+alpha`` and its jacobian (2, 3)."""
        w, al = z[:2], z[2]
        sa, ca = math.sin(al), math.cos(al)
        sgn = 1.0 if end == 0 else -1.0  # -sin(phi) = +sin(alpha) at the start
        v = sgn * sa * w + (ca / (2.0 * sa)) * self.D
        jac = np.zeros((2, 3))
        jac[0, 0] = jac[1, 1] = sgn * sa
        jac[:, 2] = sgn * ca * w - self.D / (2.0 * sa * sa)
        return v, jac

    # ------------------------------------------------------------- objective
    def objective(self, z: np.ndarray):
        w, al = z[:2], z[2]
        sa, ca = math.sin(al), math.cos(al)
        s, wt = _GL_OBJ
        phi = al * (2.0 * s - 1.0)
        e2 = self.D / (2.0 * sa)
        sp, cp = np.sin(phi), np.cos(phi)
        v = -sp[:, None] * w + cp[:, None] * e2
        nv = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-300)
        uv = v / nv[:, None]
        length = 2.0 * al * float(wt @ nv)
        g = np.zeros(3)
        g[:2] = 2.0 * al * (wt * -sp) @ uv
        dv_dal = -(cp * ca / (2.0 * sa * sa))[:, None] * self.D  # at fixed phi
        (v0, _), (v1, _) = self._end_velocities(z)
        g[2] = np.hypot(v0[0], v0[1]) + np.hypot(v1[0], v1[1]) + 2.0 * al * float(wt @ np.sum(uv * dv_dal, axis=1))
        return length, g

    # ----------------------------------------------------------- constraints
    def _ineq_all(self, z: np.ndarray):
        if self._cache_z is not None and (z == self._cache_z).all():
            return self._cache
        vals, jacs = [], []
        for (v, jv), d, se in zip(self._end_velocities(z), (self.d0, self.d1), (self.sin_e0, self.sin_ed)):
            nv = float(np.hypot(v[0], v[1]))
            m = v / nv
            dm = (_EYE2 - m[:, None] * m[None, :]) @ jv / nv  # (I - m m^T) jv / |v|
            cross = m[0] * d[1] - m[1] * d[0]
            dcross = dm[0] * d[1] - dm[1] * d[0]
            vals += [m @ d, se - cross, se + cross]
            jacs += [d @ dm, -dcross, dcross]
        # semi-axes: mb <= sigma_min(M), sigma_max(M) <= mx, via 2x2 PSD tests
        w, al = z[:2], z[2]
        sa, ca = math.sin(al), math.cos(al)
        F = float(w @ w) + 1.0 / (4.0 * sa * sa)
        dF = np.array([2.0 * w[0], 2.0 * w[1], -ca / (2.0 * sa**3)])
        det = float(w @ self.Dperp) / (2.0 * sa)
        ddet = np.array([self.Dperp[0] / (2.0 * sa), self.Dperp[1] / (2.0 * sa), -det * ca / sa])
        mb2, mx2 = self.mb**2, self.mx**2
        vals += [F - 2.0 * mb2, det * det / mb2 - F + mb2, 2.0 * mx2 - F, mx2 - F + det * det / mx2]
        jacs += [dF, 2.0 * det * ddet / mb2 - dF, -dF, 2.0 * det * ddet / mx2 - dF]
        val, jac = np.array(vals), np.array(jacs)
        surf = self.problem.surface
        if surf is not None:
            p, jp = self.points(z, self.s_cl)
            world = self.problem.start + self.L * p
            above, slope = surf.height_above_and_slope(world)
            h = above / self.L - self.req
            jh = jp[:, 1, :] - slope[:, None] * jp[:, 0, :]
            val, jac = np.concatenate([val, h]), np.vstack([jac, jh])
        self._cache_z, self._cache = z.copy(), (val, jac)
        return val, jac

    def ineq(self, z):
        return self._ineq_all(z)[0]

    def ineq_jac(self, z):
        return self._ineq_all(z)[1]

    # ------------------------------------------------------- initial guesses
    def _exact_tangent(self, d0, d1, h: float) -> np.ndarray | None:
        """``z`` of an ellipse whose motion is exactly along ``d0`` / ``d1`` at the ends.

        With ``M T0 = k0 d0`` and ``M T1 = k1 d1`` (``T`` the circle's unit
        tangents at ``-+alpha``), ``k0 d0 + k1 d1 = cot(alpha) D``; the shape
        parameter ``h = cot(alpha) sqrt(m0 m1)`` fixes the one-parameter family
        (``h`` is the bulge of the half ellipse when ``d1 = -d0``).
        """
        D = self.D
        det = d0[0] * d1[1] - d0[1] * d1[0]
        if abs(det) > 1e-9:
            m = np.linalg.solve(np.column_stack([d0, d1]), D)
            if m[0] * m[1] <= 1e-12:
                return None  # an inflection would be needed: no ellipse fits both exactly
            cot = math.copysign(h / math.sqrt(m[0] * m[1]), m[0])
            k = cot * m
        elif d0 @ d1 < 0.0 and abs(d0[0] * D[1] - d0[1] * D[0]) > 1e-9:
            cot, k = 0.0, np.array([h, h])
        else:
            return None
        alpha = min(max(math.atan2(1.0, cot), 2e-3), math.pi - 2e-3)
        w = (k[0] * d0 - k[1] * d1) / (2.0 * math.sin(alpha))
        return np.array([w[0], w[1], alpha])

    def guesses(self) -> list[np.ndarray]:
        """Deterministic starting guesses, most promising first."""
        out = []
        for h in (0.5, 0.25, 1.0):
            z = self._exact_tangent(self.d0, self.d1, h)
            if z is not None:
                out.append(z)
        # half ellipses over the chord, first on the side the departure points to
        n = np.array([-self.D[1], self.D[0]])
        side = 1.0 if n @ self.d0 >= 0.0 else -1.0
        for sgn, h in ((side, 0.5), (side, 1.0), (-side, 0.5)):
            out.append(np.array([sgn * h * n[0], sgn * h * n[1], 0.5 * math.pi]))
        return out

    def check(self, z: np.ndarray):
        """``(arc length, Ellipse, _evaluate's verdict)`` of ``z``, or None for a degenerate ellipse.

        Through ``fast.check`` when compiled (the twin of :meth:`to_ellipse`, :meth:`Ellipse.arc_length`
        and :func:`_metrics`), else those; both are judged by :func:`_verdict`.
        """
        if self.fast is None:
            try:
                ell = self.to_ellipse(z)
            except ConfigError:
                return None
            return ell.arc_length(), ell, _evaluate(self.problem, ell)
        out = self.fast.check(np.asarray(z, dtype=float))
        if out is None:
            return None
        try:
            ell = Ellipse(*out[:7])
        except ConfigError:
            return None
        return out[7], ell, _verdict(self.problem, ell, dict(zip(_CHECK_METRICS, out[8:])))

    def to_ellipse(self, z: np.ndarray) -> Ellipse:
        """World :class:`Ellipse` of ``z``."""
        w, al = np.asarray(z[:2], dtype=float), float(z[2])
        sa, ca = math.sin(al), math.cos(al)
        M = self.L * np.column_stack([w, self.D / (2.0 * sa)])
        c = self.problem.start - M @ np.array([ca, -sa])
        det = float(np.linalg.det(M))
        if not np.all(np.isfinite(M)) or abs(det) <= 1e-300:
            raise ConfigError("degenerate ellipse")
        U, S, _ = np.linalg.svd(M)
        if np.linalg.det(U) < 0.0:
            U[:, 1] *= -1.0
        a, b = float(S[0]), float(S[1])
        psi = math.atan2(U[1, 0], U[0, 0])
        loc = _rot(-psi) @ (self.problem.start - c)
        th1 = math.atan2(loc[1] / b, loc[0] / a)
        th2 = th1 + math.copysign(2.0 * al, det)
        return Ellipse(a, b, psi, float(c[0]), float(c[1]), th1, th2)


@functools.cache  # a missing module is looked for once, not at every plan
def _planner_module():
    """``reactionless._planner`` (cpp/planner.cpp), or None when the package was built without it."""
    try:
        from reactionless import _planner
    except ImportError:
        return None
    return _planner


def _compiled_model(model: _Model, compiled: bool | None):
    """The compiled twin of ``model``'s callbacks (``compiled``: None = when built, True = required, False = none)."""
    if compiled is False:
        return None
    mod = _planner_module()
    if mod is None:
        if compiled:
            raise ConfigError("compiled planner: reactionless._planner is not built; reinstall with `pip install .`")
        return None
    surf = model.problem.surface
    empty = np.zeros(0)
    xs, ys, slopes = (empty, empty, empty) if surf is None else (surf.xs, surf.ys, surf._slopes)
    s, w = _GL_OBJ
    p = model.problem
    return mod.EllipseModel(model.D, model.d0, model.d1, model.sin_e0, model.sin_ed, model.mb, model.mx, model.L,
                            np.asarray(p.start, dtype=float), s, w, xs, ys, slopes,
                            np.asarray(p.target[:2], dtype=float), p.clearance, p._sink[0], p._sink[1],
                            _TOL_CLEARANCE, _N_DENSE, *_GL_FINE)


#: The scipy releases whose SLSQP iteration :func:`_slsqp` drives (the C interface of 1.16 and 1.17).
_SLSQP_DIRECT_SCIPY = ((1, 16), (1, 17))


@functools.cache
def _slsqp_core():
    """scipy's SLSQP iteration, the C function under ``minimize(method="SLSQP")``, or None.

    ``scipy.optimize._slsqplib.slsqp`` is private, and its state and work space change between
    releases (scipy's main branch adds two fields to the state): it is used only on the releases
    of ``_SLSQP_DIRECT_SCIPY``, and only if, on a small problem with a bound and a constraint, the
    direct loop gives ``minimize``'s iterate, bit for bit. Otherwise :func:`_slsqp` calls
    ``minimize``: the same plans, only slower.
    """
    import scipy

    if tuple(int(v) for v in scipy.__version__.split(".")[:2]) not in _SLSQP_DIRECT_SCIPY:
        return None
    try:
        from scipy.optimize._slsqplib import slsqp
    except ImportError:
        return None
    return slsqp if _direct_agrees(slsqp) else None


def _direct_agrees(core) -> bool:
    """Whether the direct loop with ``core`` iterates as ``minimize`` on a small bounded, constrained problem."""
    def fun(x):
        return float((x[0] - 2.0) ** 2 + (x[1] + 1.0) ** 2 + x[0] * x[1]), \
            np.array([2.0 * (x[0] - 2.0) + x[1], 2.0 * (x[1] + 1.0) + x[0]])

    def ineq(x):
        return np.array([1.0 - x[0] ** 2 - x[1] ** 2])

    def ineq_jac(x):
        return np.array([[-2.0 * x[0], -2.0 * x[1]]])

    lb, ub = np.array([-np.inf, -0.5]), np.array([0.9, np.inf])
    try:
        with np.errstate(all="ignore"):
            got = _slsqp_loop(core, fun, ineq, ineq_jac, np.array([0.1, 0.2]), lb, ub, maxiter=50, ftol=1e-12)
    except Exception:  # noqa: BLE001 - another interface: use minimize
        return False
    want = _slsqp_minimize(fun, ineq, ineq_jac, np.array([0.1, 0.2]), lb, ub, maxiter=50, ftol=1e-12)
    return bool(np.array_equal(got[0], want[0]) and got[1:] == want[1:])


def _slsqp(fun, ineq, ineq_jac, z0, lb, ub, *, maxiter: int, ftol: float, direct: bool | None = None,
           fused=None):
    """SLSQP from ``z0``: returns ``(x, nit, status)``, the iterates of ``scipy.optimize.minimize``.

    ``fun`` returns the objective and its gradient; the constraints are ``ineq(z) >= 0`` with
    jacobian ``ineq_jac``; ``lb``/``ub`` bound each variable (``-inf``/``inf`` for none).
    ``direct`` (None = when available) drives scipy's own SLSQP iteration (:func:`_slsqp_core`)
    with the loop that ``minimize`` runs, less its wrappers, which cost more than our
    compiled callbacks and than the iteration itself; False calls ``minimize``. The two are
    the same to the bit (tests/test_trajectory.py). Whichever driver found a plan, the planner's
    check judges it (:meth:`_Model.check`, :func:`_verdict`). ``fused`` (the compiled model, with
    ``fun``, ``ineq`` and ``ineq_jac`` its own) answers each of the direct loop's requests with
    one call that writes into SLSQP's arrays.
    """
    core = _slsqp_core() if direct is not False else None
    if core is None:
        if direct:
            raise ConfigError("direct SLSQP: scipy.optimize._slsqplib.slsqp is not available or not the interface "
                              f"of scipy {' or '.join('.'.join(map(str, v)) for v in _SLSQP_DIRECT_SCIPY)}")
        return _slsqp_minimize(fun, ineq, ineq_jac, z0, lb, ub, maxiter=maxiter, ftol=ftol)
    return _slsqp_loop(core, fun, ineq, ineq_jac, z0, lb, ub, maxiter=maxiter, ftol=ftol, fused=fused)


def _slsqp_minimize(fun, ineq, ineq_jac, z0, lb, ub, *, maxiter: int, ftol: float):
    """:func:`_slsqp` through ``scipy.optimize.minimize``."""
    res = minimize(fun, z0, jac=True, method="SLSQP", bounds=Bounds(lb, ub),
                   constraints=[{"type": "ineq", "fun": ineq, "jac": ineq_jac}],
                   options={"maxiter": maxiter, "ftol": ftol})
    return res.x, int(res.nit), int(res.status)


def _slsqp_loop(core, fun, ineq, ineq_jac, z0, lb, ub, *, maxiter: int, ftol: float, fused=None):
    """scipy.optimize._slsqp_py._minimize_slsqp with one group of inequalities, a jacobian, no callback."""
    x = np.array(z0, dtype=float).ravel()
    n = x.size
    lb, ub = np.asarray(lb, dtype=float), np.asarray(ub, dtype=float)
    if lb.shape != (n,) or ub.shape != (n,) or np.isnan(lb).any() or np.isnan(ub).any() or (lb > ub).any():
        raise ValueError(f"SLSQP bounds: expected {n} lower and upper bounds, none NaN, lower <= upper")
    x = np.clip(x, lb, ub)
    xl = np.where(np.isfinite(lb), lb, np.nan).astype(float)
    xu = np.where(np.isfinite(ub), ub, np.nan).astype(float)
    d0 = np.atleast_1d(ineq(x)).ravel()
    m = d0.size
    state = {"acc": ftol, "alpha": 0.0, "f0": 0.0, "gs": 0.0, "h1": 0.0, "h2": 0.0, "h3": 0.0, "h4": 0.0,
             "t": 0.0, "t0": 0.0, "tol": 10.0 * ftol, "exact": 0, "inconsistent": 0, "reset": 0, "iter": 0,
             "itermax": int(maxiter), "line": 0, "m": m, "meq": 0, "mode": 0, "n": n}
    # the work space scipy sizes for the C function (its formula with no equality constraint), which does not check
    # what it is given: with slack, so that a size one release got wrong could not turn into a silent overwrite
    # (unused space changes nothing)
    indices = np.zeros(max(m + 2 * n + 2, 1) + 8, dtype=np.int32)
    size = n * (n + 1) // 2 + 3 * m * n + 9 * m + 8 * n * n + 35 * n + 28
    if m == 0:
        size += 2 * n * (n + 1)
    buffer = np.zeros(max(size, 1) + 2 * n * (n + 1) + 64, dtype=np.float64)
    fx, g = fun(x)
    g = np.array(g, dtype=float).ravel()  # a copy: the requests below write into it
    if g.shape != (n,):
        raise ValueError(f"SLSQP gradient: expected {n} values, got {g.size}")
    mult = np.zeros(max(1, m + 2 * n + 2), dtype=np.float64)
    C = np.zeros((max(1, m), n), dtype=np.float64, order="F")
    d = np.zeros(max(1, m), dtype=np.float64)
    if m:
        C[:m] = np.atleast_2d(ineq_jac(x))
        d[:m] = d0
    if fused is not None and m:
        fc, gc = fused.fc, fused.gc  # C is m x n: the very array SLSQP reads
    else:
        def fc(x, d):  # the objective, and the constraints into d
            if m:
                d[:m] = np.atleast_1d(ineq(x)).ravel()
            return fun(x)[0]

        def gc(x, g, C):  # the gradients, into g and C
            g[:] = np.asarray(fun(x)[1], dtype=float).ravel()
            if m:
                C[:m] = np.atleast_2d(ineq_jac(x))
    fx = float(fx)
    while True:
        core(state, fx, g, C, d, x, mult, xl, xu, buffer, indices)
        mode = state["mode"]
        if mode == 1:
            fx = float(fc(x, d))
        elif mode == -1:
            gc(x, g, C)
        else:
            return x, int(state["iter"]), int(mode)


def solve_ellipse(problem: EllipseProblem, *, raise_on_failure: bool = True, max_success: int = 2,
                  compiled: bool | None = None) -> EllipseResult:
    """Find the shortest elliptical arc meeting the conditions of ``problem``.

    Objective: the arc length from ``theta1`` to ``theta2``. Constraints: see
    the module docstring. The problem is solved with SLSQP (analytic
    gradients, lengths normalised by the chord) from deterministic starting
    guesses built from the chord and the two desired directions: ellipses
    that are tangent to both directions exactly (affine images of a circular
    arc, three shapes), then half ellipses over the chord. Each candidate is
    re-checked independently: the clearance on 400 uniform samples and,
    exactly, where the arc crosses the vertical through a surface vertex;
    parameters where it is violated are added to the constrained samples
    (cutting planes) and the solve is warm-restarted, at most
    ``_MAX_CUT_ROUNDS`` times. The search stops once ``max_success``
    feasible ellipses are found and returns the shortest.

    Conditions are judged with tolerances of 1e-9 m on the end points,
    1e-6 rad on the directions and 1 um on the clearance (the optimiser
    works with margins 1e-6 rad and 2 um inside them).

    Parameters
    ----------
    problem : EllipseProblem
    raise_on_failure : bool, optional
        If true (default) raise :class:`TrajectoryError` when no feasible
        ellipse is found; otherwise return the best attempt with
        ``success=False``.
    max_success : int, optional
        Stop after this many feasible candidates.
    compiled : bool, optional
        SLSQP's callbacks from the compiled ``reactionless._planner`` (the
        same formulas as ``_Model``'s, equal to round-off): None (default)
        when it is built, True to require it, False for the Python ones.

    Returns
    -------
    EllipseResult

    Raises
    ------
    TrajectoryError
        No feasible ellipse; the message lists the conditions violated by the
        best (least infeasible) attempt.
    """
    if not isinstance(problem, EllipseProblem):
        raise ConfigError(f"problem: expected EllipseProblem, got {type(problem).__name__}")
    model = _Model(problem, compiled=compiled)
    objective, ineq, ineq_jac = model.callbacks()
    best_ok, best_bad = None, None
    n_ok, nit, n_starts = 0, 0, 0
    for z0 in model.guesses():
        n_starts += 1
        z, cand = z0, None
        for _ in range(_MAX_CUT_ROUNDS):
            with np.errstate(all="ignore"):
                x, it, _ = _slsqp(objective, ineq, ineq_jac, z, model.lb, model.ub, maxiter=150, ftol=1e-12,
                                  fused=model.fast)
            nit += it
            if not np.all(np.isfinite(x)):
                break
            checked = model.check(x)
            if checked is None:
                break
            cand = checked
            ev = cand[2]
            if not ev["bad_s"].size:
                break
            # semi-infinite clearance constraint: add the violated parameters as cuts
            cuts = np.union1d(model.s_cl, ev["bad_s"])
            if cuts.size == model.s_cl.size and (cuts == model.s_cl).all() and (x == z).all():
                break  # SLSQP stayed at z and no cut is new: every further round would repeat this one
            model.set_samples(cuts)
            z = x
        if cand is None:
            continue
        if not cand[2]["failures"]:
            n_ok += 1
            if best_ok is None or cand[0] < best_ok[0]:
                best_ok = cand
            if n_ok >= max_success:
                break
        elif best_bad is None or cand[2]["violation"] < best_bad[2]["violation"]:
            best_bad = cand
    chosen = best_ok if best_ok is not None else best_bad
    if chosen is None:
        msg = "no ellipse fits: every starting guess failed numerically"
        if raise_on_failure:
            raise TrajectoryError(msg)
        return EllipseResult(ellipse=None, success=False, message=msg, nit=nit, n_starts=n_starts)
    length, ell, ev = chosen
    success = best_ok is not None
    message = "ok" if success else "no feasible swing ellipse: " + "; ".join(ev["failures"])
    result = EllipseResult(
        ellipse=ell,
        success=success,
        message=message,
        arc_length=length,
        depart_error=ev["depart_error"],
        arrive_error=ev["arrive_error"],
        min_clearance=ev["min_clearance"],
        clearance_margin=ev["clearance_margin"],
        endpoint_error=ev["endpoint_error"],
        x=np.array([ell.a, ell.b, ell.psi, ell.rx, ell.ry, ell.theta1, ell.theta2]),
        fun=length,
        nit=nit,
        n_starts=n_starts,
    )
    if not success and raise_on_failure:
        raise TrajectoryError(message)
    return result


# ------------------------------------------------------------- trajectory
#: The swing's timing profiles (:class:`SwingTrajectory`), the paper's first.
PROFILES = ("linear", "min-jerk")


@dataclass(frozen=True)
class SwingTrajectory:
    """Desired tip pose ``(x, y, gamma)`` over one swing.

    ``theta`` runs from ``ellipse.theta1`` to ``ellipse.theta2`` and the tip
    posture angle from ``gamma0`` to ``gamma_f`` over ``[t0, t0 + duration]``,
    with the progress ``s(tau)`` of ``profile`` (``tau`` the elapsed fraction of
    the swing); before ``t0`` the start pose is held, after ``t0 + duration``
    the end pose.

    * ``"linear"`` (the paper's): ``s = tau``, both at constant rates; the tip's
      velocity steps at both ends;
    * ``"min-jerk"``: ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, which starts and ends
      at rest with zero acceleration (**our** option: the velocity steps of the
      paper's profile are what a crawl's grips feel most, ``docs/crawl.md``).

    Parameters
    ----------
    ellipse : Ellipse
    gamma0, gamma_f : float
        Start and final tip posture angle [rad].
    duration : float
        Swing time ``T`` [s], positive.
    t0 : float, optional
        Start time [s].
    profile : {"linear", "min-jerk"}, optional
        The timing along the path (default the paper's ``"linear"``).
    """

    ellipse: Ellipse
    gamma0: float
    gamma_f: float
    duration: float
    t0: float = 0.0
    profile: str = "linear"

    def __post_init__(self) -> None:
        if not isinstance(self.ellipse, Ellipse):
            raise ConfigError(f"ellipse: expected Ellipse, got {type(self.ellipse).__name__}")
        for name in ("gamma0", "gamma_f", "duration", "t0"):
            object.__setattr__(self, name, check_number(getattr(self, name), name))
        if self.profile not in PROFILES:
            raise ConfigError(f"trajectory.profile: expected one of {', '.join(PROFILES)}, got {self.profile!r}")
        if not self.duration > 0.0:
            raise ConfigError(f"duration: must be positive, got {self.duration!r}")

    @property
    def t_end(self) -> float:
        """End time ``t0 + duration`` [s]."""
        return self.t0 + self.duration

    def _fraction(self, t):
        return np.clip((np.asarray(t, dtype=float) - self.t0) / self.duration, 0.0, 1.0)

    def _progress(self, t):
        """The progress ``s`` in [0, 1] along the path at time(s) ``t`` (the ``profile``)."""
        tau = self._fraction(t)
        if self.profile == "linear":
            return tau
        return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)

    def _rate(self, t):
        """``ds/dt`` [1/s] at time(s) ``t`` (zero outside the swing)."""
        ta = np.asarray(t, dtype=float)
        inside = ((ta >= self.t0) & (ta <= self.t_end)).astype(float)
        if self.profile == "linear":
            return inside / self.duration
        tau = self._fraction(ta)
        return inside * 30.0 * tau**2 * (1.0 - tau) ** 2 / self.duration

    def desired(self, t) -> np.ndarray:
        """Desired pose at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like, shape (n,)

        Returns
        -------
        numpy.ndarray, shape (3,) or (n, 3)
            ``(x, y, gamma)``.
        """
        tau = self._progress(t)
        e = self.ellipse
        p = e.point(e.theta1 + tau * (e.theta2 - e.theta1))
        gamma = self.gamma0 + tau * (self.gamma_f - self.gamma0)
        return np.concatenate([p, np.asarray(gamma)[..., None]], axis=-1)

    def desired_velocity(self, t) -> np.ndarray:
        """Time derivative of :meth:`desired`; zero outside ``[t0, t0 + T]``.

        Returns
        -------
        numpy.ndarray, shape (3,) or (n, 3)
        """
        ta = np.asarray(t, dtype=float)
        tau = self._progress(ta)
        e = self.ellipse
        if self.profile == "linear":  # the paper's, as it always was computed (bit for bit)
            inside = ((ta >= self.t0) & (ta <= self.t_end)).astype(float)
            rate = (e.theta2 - e.theta1) / self.duration
            v = e.tangent(e.theta1 + tau * (e.theta2 - e.theta1)) * rate
            gdot = np.full(ta.shape, (self.gamma_f - self.gamma0) / self.duration)
            return np.concatenate([v, gdot[..., None]], axis=-1) * inside[..., None]
        rate = self._rate(ta)
        v = e.tangent(e.theta1 + tau * (e.theta2 - e.theta1)) * ((e.theta2 - e.theta1) * rate)[..., None]
        gdot = (self.gamma_f - self.gamma0) * rate
        return np.concatenate([v, gdot[..., None]], axis=-1)


def plan_swing(
    *,
    start_pose,
    target_pose,
    depart_angle: float,
    arrive_angle: float,
    duration: float,
    surface: PolylineSurface | None = None,
    t0: float = 0.0,
    eps0: float = _DEFAULT_EPS,
    epsd: float = _DEFAULT_EPS,
    clearance: float = 0.002,
    profile: str = "linear",
) -> SwingTrajectory:
    """Solve the swing ellipse and wrap it in a :class:`SwingTrajectory`.

    Parameters
    ----------
    start_pose, target_pose : array_like, shape (3,)
        ``(x, y, gamma)`` of the tip at the start and the target [m, m, rad].
    depart_angle, arrive_angle : float
        Desired directions of motion at the ends [rad] (see
        :class:`EllipseProblem`).
    duration, t0 : float
        Swing time and start time [s].
    surface, eps0, epsd, clearance
        As in :class:`EllipseProblem`.

    Returns
    -------
    SwingTrajectory

    Raises
    ------
    TrajectoryError
        If no feasible ellipse exists.
    """
    poses = []
    for name, pose in (("start_pose", start_pose), ("target_pose", target_pose)):
        arr = np.asarray(pose, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ConfigError(f"{name}: expected 3 finite values (x, y, gamma), got {pose!r}")
        poses.append(arr)
    problem = EllipseProblem(
        start=poses[0][:2],
        target=poses[1][:2],
        depart_angle=depart_angle,
        arrive_angle=arrive_angle,
        eps0=eps0,
        epsd=epsd,
        surface=surface,
        clearance=clearance,
    )
    result = solve_ellipse(problem)
    return SwingTrajectory(result.ellipse, float(poses[0][2]), float(poses[1][2]), duration, t0, profile)
