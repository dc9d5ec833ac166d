"""Previewing a swing before it is walked: is this hold feasible under the law in force?

A strict reactionless law keeps the robot's centre of mass fixed along the
held axis for the whole swing (momentum conservation, ``docs/paper-comparison.md``).
With the normal axis that fixes the centre of mass's height above the
supporting grip, and a target that the arm cannot reach at that height drives
the law into its algorithmic singularity (w -> 0, the joint rates blow up):
the 11 walks of 50 that the paper's law loses on the normal axis (seed 0).
Whether a target is inside that reachable set, and whether the swing to it
keeps clear of the singularity, is answered by running the law itself on the
kinematics, which is cheap:

    phi(t + dt) = phi(t) + dt * law(phi(t), x_d(t), xd_d(t)).phid_d

with the supporting gripper held still, joint rates equal to the commanded
ones (a perfect servo), explicit Euler at ``dt`` (default 20 ms, against the
law's time constant 1/K = 83 ms), over the swing and its settle time. A hold
*passes* when the law's ``w`` stays at or above ``w_min``, its commanded rates
stay within ``max_rate``, and the tip ends within the walk's tolerances of the
target. The gait (:func:`reactionless.gait.plan_step`) then takes the first
candidate hold that passes, nearest the nominal one first.

The preview runs the law's rate command, whatever law it is (the registry's
or a user's own); for the ``qp`` law, which decides accelerations within the
grip's limits, it runs its nominal law (``qp.nominal``: eq. 13 when it holds
an axis, the baseline otherwise): the grip limits are not previewed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import dynamics as dyn
from ..control import ControlInput, selection_matrix, tip_error
from ..dynamics import NX, DynamicTerms

__all__ = ["SwingPreview", "preview_swing"]


@dataclass(frozen=True)
class SwingPreview:
    """What the kinematic preview of one swing found.

    ``w_min``: the smallest ``w`` of the law over the swing; ``max_rate``: the
    largest commanded joint rate [rad/s]; ``position_error`` [m] and
    ``posture_error`` [rad]: the tip's distance from the target at the end;
    ``duration`` [s]: the swing time, plus the settle time the tip took to
    come within the tolerances (all of it if it did not); ``q_end``: the
    configuration there; ``passed``: all within the limits of :func:`preview_swing`.
    """

    w_min: float
    max_rate: float
    position_error: float
    posture_error: float
    duration: float
    q_end: np.ndarray
    passed: bool


def _rate_law(controller):
    """The law whose rate command the preview runs (``qp``: its nominal law)."""
    return getattr(controller, "nominal", controller)


def _kinematic_terms(chain: dyn.ChainModel, data, q: np.ndarray) -> DynamicTerms:
    """The terms a rate law reads (``H_sm``, ``J_m``, ``x_h``) at ``q``, at rest; the others unused."""
    H_sm, J_m = dyn.coupling_and_jacobian(chain, data, q)
    x_h = dyn.tip_pose(chain, data, q)
    n = chain.n
    return DynamicTerms(H_s=np.eye(NX), H_sm=H_sm, H_m=np.eye(n), c_s=np.zeros(NX), c_m=np.zeros(n), J_m=J_m, x_h=x_h)


def preview_swing(chain: dyn.ChainModel, controller, q0: np.ndarray, trajectory, *, axis, tangent_angle: float,
                  swing_time: float, settle_time: float, w_min: float, max_rate: float, pos_tol: float,
                  ang_tol: float, dt: float = 0.02) -> SwingPreview:
    """Run ``controller`` on the kinematics of ``chain`` from ``q0`` along ``trajectory`` (module docstring).

    Parameters
    ----------
    chain : ChainModel
        The planar chain rooted at the supporting gripper; ``q0`` its configuration.
    controller : Controller
        The walk's law (``qp``: its nominal law is previewed).
    trajectory : SwingTrajectory
        The swing, previewed from its ``t0`` for ``swing_time`` [s], then until the tip is within
        ``pos_tol`` [m] and ``ang_tol`` [rad] of the target, for at most ``settle_time`` [s] more
        (the walk's rule for a step's end).
    axis, tangent_angle
        The reactionless axis and the supporting surface's inclination [rad], as the walk's phase has them.
    w_min, max_rate
        The pass limits: smallest ``w``, largest commanded joint rate [rad/s].
    dt : float
        The preview's step [s], > 0.

    Returns
    -------
    SwingPreview
    """
    law = _rate_law(controller)
    data = chain.create_data()
    data_eval = chain.create_data()
    S = selection_matrix(axis, tangent_angle)
    target = trajectory.desired(trajectory.t0 + swing_time)
    q = np.array(q0, dtype=float)
    zero_rates = np.zeros(chain.n)
    w_low, rate_high = math.inf, 0.0
    t0 = float(trajectory.t0)
    swing_steps = max(1, int(math.ceil(swing_time / dt - 1e-9)))
    total_steps = swing_steps + int(math.ceil(settle_time / dt - 1e-9))
    k = 0
    while True:
        t = t0 + k * dt
        terms = _kinematic_terms(chain, data, q)
        e = tip_error(target, terms.x_h)
        pos, ang = float(np.hypot(e[0], e[1])), float(abs(e[2]))
        if k >= total_steps or (k >= swing_steps and pos <= pos_tol and ang <= ang_tol):
            break

        def evaluate(dphi, q=q):
            q_eval = q.copy()
            q_eval[NX:] += dphi
            return dyn.coupling_and_jacobian(chain, data_eval, q_eval)

        out = law(ControlInput(terms=terms, S=S, x_d=trajectory.desired(t), xd_d=trajectory.desired_velocity(t),
                               phid=zero_rates, t=t, evaluate=evaluate))
        w_low = min(w_low, float(out.w))
        rate = float(np.max(np.abs(out.phid_d))) if out.phid_d.size else 0.0
        rate_high = max(rate_high, rate if math.isfinite(rate) and not out.failure else math.inf)
        if rate_high > max_rate:
            break
        q = q.copy()
        q[NX:] += dt * out.phid_d
        k += 1
    passed = bool(w_low >= w_min and rate_high <= max_rate and pos <= pos_tol and ang <= ang_tol)
    return SwingPreview(w_min=w_low, max_rate=rate_high, position_error=pos, posture_error=ang,
                        duration=k * dt, q_end=q, passed=passed)
