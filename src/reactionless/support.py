"""Standing on several grips: how the weight is shared, and the torques that hold a posture.

A robot that grips with several grippers at once is statically indeterminate:
the grips' wrenches that balance its weight are not unique, the joints' torques
choose among them (the *internal* forces). This module answers the question a
user asks before a lab test: standing still in a given posture under a given
gravity, what does each grip carry, and is it within the gripper's holding
force?

The model
---------
The robot is Pinocchio's floating-base model of the tree
(:func:`reactionless.model.rooted.build_floating`) with its **real** inertias:
the paper's virtual gripping inertia is a device of the swing simulation, it has
no weight. At rest (``v = 0``, ``a = 0``) the equation of motion
``M a + b = S^T tau + sum_i J_i^T w_i`` reduces to

    g(q) = S^T tau + sum_i J_i^T w_i,

``g`` Pinocchio's generalised gravity, ``J_i`` the grip frame's Jacobian with
world axes at the grip point (``LOCAL_WORLD_ALIGNED``) and ``w_i`` the wrench the
surface exerts on the robot at grip ``i`` (world components: force, then moment
about the grip point). Its six base rows involve the grips alone: the grips must
carry the weight and its moment. Among the wrenches that do, :func:`hold_posture`
takes the one of least Euclidean norm (no internal force that the base rows do
not need; an inferred choice, ``docs/inferences.md``), and the joint rows then
give the torques.

``contact = "point"`` lets each grip transmit a force only (3 components;
three grips not on one line are needed in general), ``"6d"`` a force and a
moment (a gripper that clamps; the norm then adds N and N m as they are).

Which way is up: ``gravity`` is a vector in the world frame, in which the base
is placed at ``base`` (identity by default: the preset's frame, its z axis up
for the quadruped). :data:`reactionless.checks.GRAVITY` names the three of the
issue: zero (the paper's), an asteroid's and the lab's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pinocchio as pin

from .checks import check_gravity
from .errors import ConfigError
from .model.rooted import build_floating
from .model.tree import RobotTree

__all__ = ["Stance", "hold_posture", "CONTACTS"]

CONTACTS = ("point", "6d")
_RESIDUAL = 1e-9  # relative: the base rows must balance to this, or the grips cannot hold the posture


@dataclass(frozen=True)
class Stance:
    """What holds a posture at rest (:func:`hold_posture`).

    Attributes
    ----------
    grippers : the gripping grippers, in the order of ``wrenches``.
    wrenches : (k, 6) the surface's wrench on the robot at each grip point, world
        components ``(fx, fy, fz, mx, my, mz)``; the moments are zero with point contacts.
    torques : (n,) joint torques [N m], canonical joint order.
    weight : (3,) the robot's weight ``m g`` [N] (real masses).
    grip_points : (k, 3) the grip points, world frame.
    """

    grippers: tuple[str, ...]
    wrenches: np.ndarray
    torques: np.ndarray
    weight: np.ndarray
    grip_points: np.ndarray
    contact: str = "point"
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def share(self, up: Sequence[float] | None = None) -> np.ndarray:
        """Each grip's share of the weight: its force along ``-gravity`` (or ``up``) over ``|m g|``."""
        direction = -self.gravity if up is None else np.asarray(up, dtype=float)
        norm = np.linalg.norm(direction)
        weight = np.linalg.norm(self.weight)
        if norm == 0.0 or weight == 0.0:
            return np.zeros(len(self.grippers))
        return self.wrenches[:, :3] @ (direction / norm) / weight

    def record(self) -> dict:
        """A JSON-ready summary: per gripper its force, moment, norm and share of the weight."""
        shares = self.share()
        return {
            "contact": self.contact,
            "gravity": self.gravity.tolist(),
            "weight_N": float(np.linalg.norm(self.weight)),
            "grippers": {name: {"force_N": w[:3].tolist(), "moment_Nm": w[3:].tolist(),
                                "force_norm_N": float(np.linalg.norm(w[:3])), "share": float(s)}
                         for name, w, s in zip(self.grippers, self.wrenches, shares)},
            "torques_Nm": self.torques.tolist(),
        }


def hold_posture(tree: RobotTree, phi: Sequence[float] | None = None, grippers: Sequence[str] | None = None, *,
                 gravity: Sequence[float] | str = "lab", base: pin.SE3 | None = None,
                 contact: str = "point") -> Stance:
    """The grip wrenches and joint torques that hold ``tree`` still at joint angles ``phi`` (module docstring).

    ``phi`` defaults to the robot's initial posture, ``grippers`` to all of
    them. Raises ConfigError naming the problem when a gripper is unknown, the
    contact model is neither of :data:`CONTACTS`, or the grips cannot balance
    the weight (e.g. point contacts on fewer than three grips, or on one line).
    """
    if contact not in CONTACTS:
        raise ConfigError(f"contact: expected one of {', '.join(CONTACTS)}, got {contact!r}")
    g = np.array(check_gravity(gravity), dtype=float)
    names = tuple(tree.gripper_names if grippers is None else grippers)
    if not names:
        raise ConfigError("grippers: at least one gripper must hold")
    for name in names:
        if name not in tree.gripper_names:
            raise ConfigError(f"grippers: no gripper {name!r} (grippers: {', '.join(tree.gripper_names)})")
    if len(set(names)) != len(names):
        raise ConfigError(f"grippers: a gripper is named twice ({', '.join(names)})")
    if phi is None:
        phi = tree.initial_joints if tree.initial_joints is not None else np.zeros(tree.n_joints)
    phi = np.asarray(phi, dtype=float)
    if phi.shape != (tree.n_joints,) or not np.all(np.isfinite(phi)):
        raise ConfigError(f"phi: expected {tree.n_joints} finite joint angles, got shape {phi.shape}")
    fm = build_floating(tree)  # real inertias: the virtual gripping inertia has no weight
    model = fm.model
    model.gravity = pin.Motion(g, np.zeros(3))
    data = model.createData()
    q = fm.configuration(pin.SE3.Identity() if base is None else base, phi)
    g_gen = pin.computeGeneralizedGravity(model, data, q)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    rows = 3 if contact == "point" else 6
    J = np.vstack([pin.getFrameJacobian(model, data, fm.grip_frames[name], pin.LOCAL_WORLD_ALIGNED)[:rows]
                   for name in names])  # (rows k, nv)
    A = J[:, :6].T  # the base rows of sum J_i^T w_i
    w, *_ = np.linalg.lstsq(A, g_gen[:6], rcond=None)  # least-norm wrenches that carry the weight
    residual = np.linalg.norm(A @ w - g_gen[:6])
    if residual > _RESIDUAL * np.linalg.norm(g_gen[:6]):  # relative: in zero gravity both are exactly zero
        hint = " (a planar robot's grips lie on one line)" if tree.planar and contact == "point" else ""
        raise ConfigError(f"grippers: {', '.join(names)} cannot hold this posture with {contact} contacts{hint} "
                          f"(the base's balance is off by {residual:.3g}); add a gripper or use contact '6d'")
    tau = fm.joints_from_pinocchio(g_gen - J.T @ w)
    wrenches = np.zeros((len(names), 6))
    wrenches[:, :rows] = w.reshape(len(names), rows)
    points = np.array([data.oMf[fm.grip_frames[name]].translation for name in names])
    return Stance(grippers=names, wrenches=wrenches, torques=tau, weight=tree.total_mass * g,
                  grip_points=points, contact=contact, gravity=g)
