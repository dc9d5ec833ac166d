"""The planar robots' phases on the general core, in the planar chain's coordinates.

The planar scenarios (the paper's experiment, walks, their studies) keep their
inputs and outputs in the planar chain's coordinates (``q = (x, y, theta, phi)``
of :mod:`reactionless.dynamics`, rooted at the supporting arm ``a`` or ``b``;
``timeseries.csv``), and run on the general core (:mod:`reactionless.sim.phase`,
compiled in :mod:`reactionless.sim.compiled`). This module is the map between
the two:

* the tree (:func:`reactionless.model.tree.tree_from_planar`) is rooted at the
  same gripper with its root joint turned by pi from the grip frame
  (``build_rooted(..., turn=pi)``: the grip frame points out of the gripper,
  the chain's root axis into it), so that the root coordinates are the
  chain's, the same numbers;
* its canonical joint angles are the chain's rooted at ``a``; rooted at ``b``
  the chain's are reversed and negated (:func:`reactionless.dynamics.reroot_configuration`);
  rates and torques map the same way;
* the reactions, world quantities at the grip in the surface frame, are the
  same numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .. import dynamics as dyn
from ..dynamics import NX
from ..model import rooted as R
from ..model.tree import tree_from_planar
from ..plan.swing import SpatialSwing
from ..errors import ConfigError
from ..records import PhaseResult, SpatialResult, TimeSeries
from ..trajectory import SwingTrajectory
from .. import engines
from . import simulate
from .phase import PoseReach, SpatialPhase, planar_surface

__all__ = ["PlanarModels", "planar_swing", "planar_phase", "planar_result", "simulate_planar"]

class PlanarModels:
    """The robot's tree rooted at either gripper, built once (``models[root]``)."""

    def __init__(self, robot) -> None:
        self.tree = tree_from_planar(robot)
        self._models: dict[str, R.RootedModel] = {}

    def __getitem__(self, root: str) -> R.RootedModel:
        if root not in self._models:
            self._models[root] = R.build_rooted(self.tree, root, turn=math.pi)
        return self._models[root]


def _joints_to_general(chain: dyn.ChainModel, x: np.ndarray) -> np.ndarray:
    """Joint quantities (angles, rates, torques) in the chain's order -> canonical (last axis)."""
    x = np.asarray(x, dtype=float)
    return x.copy() if chain.root == "a" else -x[..., ::-1]


def _joints_to_chain(chain: dyn.ChainModel, x: np.ndarray) -> np.ndarray:
    """Canonical joint quantities -> the chain's order (its own inverse)."""
    return _joints_to_general(chain, x)


def planar_swing(trajectory) -> SpatialSwing:
    """A planar :class:`~reactionless.trajectory.SwingTrajectory` as a swing in space (the plane z = 0)."""
    if not isinstance(trajectory, SwingTrajectory):
        raise ConfigError(f"trajectory: the general core takes a swing ellipse (SwingTrajectory), got "
                          f"{type(trajectory).__name__}")
    return SpatialSwing(planar=trajectory, origin=np.zeros(3), basis=np.eye(3),
                        R0=pin.utils.rotate("z", trajectory.gamma0), R1=pin.utils.rotate("z", trajectory.gamma_f))


def planar_phase(models: PlanarModels, chain: dyn.ChainModel, *, q0, v0, trajectory, controller, servo, grip, axis,
                 tangent_angle: float, duration: float, settings, t0: float = 0.0, reach=None,
                 anchor=None) -> SpatialPhase:
    """The phase :func:`reactionless.simulation.simulate_phase` would run, on the general core.

    The arguments are that function's, in the chain's coordinates; ``reach`` a
    :class:`reactionless.simulation.Reach` (its target ``(x, y, gamma)``).
    """
    q0, v0 = np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)
    anchor = q0[:NX] if anchor is None else np.asarray(anchor, dtype=float)
    pose_reach = None
    if reach is not None:
        x, y, gamma = reach.target
        pose_reach = PoseReach(position=np.array([x, y, 0.0]), rotation=pin.utils.rotate("z", gamma),
                               pos_tol=reach.pos_tol, ang_tol=reach.ang_tol, t_from=reach.t_from)
    return SpatialPhase(model=models[chain.root], tip=chain.idle, trajectory=planar_swing(trajectory),
                        controller=controller, servo=servo, axis=axis, surface=planar_surface(tangent_angle),
                        x_s=q0[:NX].copy(), phi0=_joints_to_general(chain, q0[NX:]),
                        phid0=_joints_to_general(chain, v0[NX:]), duration=duration, t0=t0, settings=settings,
                        grip=grip, xd_s0=v0[:NX].copy(), anchor=anchor.copy(), reach=pose_reach)


def planar_result(result: SpatialResult, chain: dyn.ChainModel, trajectory, *, step_index: int = 0,
                  q0=None, v0=None) -> PhaseResult:
    """A general-core run of a planar robot as the planar loop's record (:class:`TimeSeries`).

    The state maps back as in :func:`planar_phase`; the tip pose ``x_h`` (its
    angle unwrapped: the chain's sum of angles) and the base's centre come
    from the chain's kinematics at the logged state, ``x_d`` from the planar
    swing. ``q0``, ``v0``: the phase's initial state, the final state of a
    phase that logged nothing.
    """
    s = result.series
    N, n = len(s), chain.n
    log = TimeSeries.empty(N, n)
    log.t[:] = s.t
    log.q[:, :NX] = s.x_s
    log.q[:, NX:] = _joints_to_chain(chain, s.phi)
    log.v[:, :NX], log.v[:, NX:] = s.xd_s, _joints_to_chain(chain, s.phid)
    log.tau[:], log.phid_d[:] = _joints_to_chain(chain, s.tau), _joints_to_chain(chain, s.phid_d)
    log.reaction_rigid[:], log.reaction_spring[:], log.reaction_axis[:] = s.reaction, s.reaction_spring, s.reaction_axis
    log.u[:], log.v_m[:], log.w[:] = s.u, s.v_m, s.w
    log.support[:], log.step[:] = (0 if chain.root == "a" else 1), step_index
    if N:
        # the chain's kinematics, for all samples at once: body k's frame sits at p_k, turned by
        # theta_k = theta + phi_1 + ... + phi_k; p_{k+1} = p_k + L_k (cos theta_k, sin theta_k), each
        # coordinate an (N, n + 1) array summed along its rows
        theta = log.q[:, 2:3] + np.cumsum(np.concatenate([np.zeros((N, 1)), log.q[:, NX:]], axis=1), axis=1)
        lengths = np.array([b.length for b in chain.bodies])
        k = chain.base_index
        for i, trig in enumerate((np.cos, np.sin)):
            step = trig(theta)
            step *= lengths
            reach = np.cumsum(step, axis=1)  # p_{k+1} - p_0
            log.p_base[:, i] = (log.q[:, i] + (reach[:, k - 1] if k else 0.0)) + 0.5 * step[:, k]
            log.x_h[:, i] = log.q[:, i] + reach[:, -1]
        log.x_h[:, 2] = theta[:, -1]  # the chain's tip angle: the sum of its angles, not wrapped
        log.x_d[:] = trajectory.desired(s.t)  # the swing's poses at every sample at once (SwingTrajectory.desired)
    if N:
        q_end, v_end = log.q[-1].copy(), log.v[-1].copy()
    else:
        q_end = np.asarray(q0, dtype=float).copy() if q0 is not None else np.full(chain.nv, np.nan)
        v_end = np.asarray(v0, dtype=float).copy() if v0 is not None else np.full(chain.nv, np.nan)
    return PhaseResult(outcome=result.outcome, reason=result.reason, series=log, q=q_end, v=v_end,
                       t_end=result.t_end, reached=result.reached, info=dict(result.info))


def simulate_planar(models: PlanarModels, chain: dyn.ChainModel, *, engine: str = engines.DEFAULT, step_index: int = 0,
                    **phase) -> tuple[PhaseResult, str]:
    """A planar phase on the general core: ``(PhaseResult, the engine that ran)``.

    ``phase``: the arguments of :func:`planar_phase` (the chain's coordinates);
    the run is :func:`reactionless.sim.simulate` on ``engine``, its record
    mapped back by :func:`planar_result`.
    """
    engines.check(engine)  # a bad name is refused before anything is built
    general, used = simulate(planar_phase(models, chain, **phase), engine)
    return planar_result(general, chain, phase["trajectory"], step_index=step_index, q0=phase["q0"],
                         v0=phase["v0"]), used
