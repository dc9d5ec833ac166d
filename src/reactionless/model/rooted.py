"""Dynamics of a robot tree rooted at its supporting gripper, in 3-D or in the plane (paper eq. 1).

Choice of formulation
---------------------
The tree is **re-rooted at the supporting gripper**: a new Pinocchio model is
built whose first body is that gripper, hanging from the world by a root joint
at its grip point; the rest of the tree follows, the joints between the
gripper and the tree's root walked backwards. We chose this over a
floating-base model with a velocity transformation because:

* paper eq. 1 is then Pinocchio's own joint-space inertia matrix and bias
  (CRBA, RNEA), partitioned by rows: no transformation, no time derivative of
  one;
* the virtual gripping inertia (1000 kg, 1e9 kg m^2) sits in ``H_s`` alone. In
  a floating-base model the heavy gripper couples into every base entry
  (about 1e9) and ``H_m`` (about 1e-4) would come out of a transformation as a
  difference of large numbers, losing about 13 of its 16 digits;
* it is how the planar core has always been built, so the planar robots are
  this same code with a planar root.

A floating-base model of the same tree (:func:`build_floating`) is kept as the
independent check: with real inertias both must give the same joint
accelerations, kinetic energy and momentum for the same physical state
(``tests/test_model.py``).

The root joint
--------------
``x_s`` are the coordinates of the supporting gripper's grip frame relative to
a fixed frame ``origin`` (by default the world): for a planar robot
``(x, y, theta)`` (prismatic x, prismatic y, revolute z), for a spatial one
``(x, y, z, yaw, pitch, roll)`` (prismatic x, y, z, then revolute z, y, x:
``R = Rz(yaw) Ry(pitch) Rx(roll)``). The generalised force on ``x_s`` is then
the force on the grip point in ``origin``'s axes and the moments about the
successive rotation axes. Place ``origin`` at the grip pose (the spring's
anchor) to keep the angles near zero, far from the pitch = +-90 deg lock; the
virtual inertia keeps the gripper from turning much.

Joint coordinates
-----------------
``q = [x_s, phi]``, ``v = [xd_s, phid]`` with ``phi`` in the tree's canonical
joint order whichever gripper supports: a joint walked backwards turns its
parent about the reversed axis by the same angle, so no angle changes sign
when another gripper takes hold. Pinocchio's own order (depth-first from the
root) and sign are hidden behind :attr:`RootedModel.order`/``sign``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .tree import RobotTree

__all__ = [
    "RootedModel",
    "FloatingModel",
    "SpatialTerms",
    "build_rooted",
    "build_floating",
    "compute_terms",
    "forward_dynamics",
    "frame_pose",
    "frame_jacobian",
    "centroidal_momentum",
    "kinetic_energy",
    "gravity_twin",
    "generalized_gravity",
    "PLANAR_ROWS",
]

PLANAR_ROWS = [0, 1, 5]  # rows (vx, vy, wz) of a 6-D spatial quantity
_UNIT = np.eye(3)
_AXIS_NAMES = "XYZ"


def _joint_model(kind: str, axis: np.ndarray) -> tuple[object, float]:
    """Pinocchio joint for ``kind`` about/along ``axis`` and the sign of its coordinate.

    An axis along +-x, y or z gets Pinocchio's aligned joint (RX, PZ, ...) with
    the coordinate's sign carrying the axis direction; any other an unaligned one.
    """
    for k in range(3):
        if abs(abs(axis[k]) - 1.0) < 1e-15 and np.count_nonzero(axis) == 1:
            prefix = "R" if kind == "revolute" else "P"
            return getattr(pin, f"JointModel{prefix}{_AXIS_NAMES[k]}")(), float(np.sign(axis[k]))
    if kind == "revolute":
        return pin.JointModelRevoluteUnaligned(np.asarray(axis, dtype=float)), 1.0
    return pin.JointModelPrismaticUnaligned(np.asarray(axis, dtype=float)), 1.0


def _se3(rotation: np.ndarray, translation: np.ndarray) -> pin.SE3:
    return pin.SE3(np.asarray(rotation, dtype=float), np.asarray(translation, dtype=float))


def _body_inertia(tree: RobotTree, k: int, *, virtual: bool) -> pin.Inertia:
    body = tree.bodies[k]
    if virtual:
        return pin.Inertia(tree.grip_mass, body.com, tree.grip_inertia)
    return pin.Inertia(body.mass, body.com, body.inertia)


@dataclass(frozen=True, eq=False)
class RootedModel:
    """Pinocchio model of a :class:`RobotTree` rooted at gripper ``root``.

    Attributes
    ----------
    tree, root : the description and the supporting gripper's name.
    gripping : the supporting gripper carries the virtual gripping inertia (else its real one).
    nx : 3 (planar root), 6 (spatial root) or 0 (welded to the world: ``fixed``).
    model : the ``pinocchio.Model``.
    grip_frames : ``gripper name -> frame id`` of every grip point (the root's included).
    body_frames : ``body index -> frame id`` of every body's frame.
    order, sign : Pinocchio's joint coordinate ``k`` (after the root) is
        ``sign[k] * phi[order[k]]``.
    origin : the fixed frame the root coordinates are measured from.
    planar : the robot moves in the plane: Jacobians keep the planar rows (v_x, v_y, w_z).
    """

    tree: RobotTree
    root: str
    gripping: bool
    nx: int
    model: pin.Model
    grip_frames: dict
    body_frames: dict
    order: np.ndarray
    sign: np.ndarray
    origin: pin.SE3
    planar: bool = False

    @property
    def n(self) -> int:
        return self.tree.n_joints

    @property
    def nv(self) -> int:
        return self.nx + self.n

    @property
    def tips(self) -> tuple[str, ...]:
        """The grippers that do not support."""
        return tuple(g for g in self.tree.gripper_names if g != self.root)

    def create_data(self) -> pin.Data:
        return self.model.createData()

    # -------------------------------------------------- coordinate maps
    def to_pinocchio(self, x: np.ndarray) -> np.ndarray:
        """A vector ``[root part, joint part]`` in canonical order -> Pinocchio's order and signs."""
        x = np.asarray(x, dtype=float)
        out = np.empty(self.nv)
        out[: self.nx] = x[: self.nx]
        out[self.nx:] = self.sign * x[self.nx:][self.order]
        return out

    def from_pinocchio(self, y: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_pinocchio` (the map is a signed permutation)."""
        y = np.asarray(y, dtype=float)
        out = np.empty(self.nv)
        out[: self.nx] = y[: self.nx]
        out[self.nx:][self.order] = self.sign * y[self.nx:]
        return out

    def matrix_from_pinocchio(self, M: np.ndarray) -> np.ndarray:
        """``T^T M T`` for the signed permutation ``T`` (rows and columns to canonical order)."""
        T = self.transform()
        return T.T @ M @ T

    def transform(self) -> np.ndarray:
        """The signed permutation ``T`` with ``v_pinocchio = T v_canonical``, shape (nv, nv)."""
        T = np.zeros((self.nv, self.nv))
        T[: self.nx, : self.nx] = np.eye(self.nx)
        for k, (j, s) in enumerate(zip(self.order, self.sign)):
            T[self.nx + k, self.nx + j] = s
        return T


def _root_joints(model: pin.Model, origin: pin.SE3, planar: bool) -> int:
    eye = pin.SE3.Identity()
    if planar:
        kinds = [pin.JointModelPX(), pin.JointModelPY(), pin.JointModelRZ()]
        names = ["root_x", "root_y", "root_theta"]
    else:
        kinds = [pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
                 pin.JointModelRZ(), pin.JointModelRY(), pin.JointModelRX()]
        names = ["root_x", "root_y", "root_z", "root_yaw", "root_pitch", "root_roll"]
    jid = 0
    for k, (kind, name) in enumerate(zip(kinds, names)):
        jid = model.addJoint(jid, kind, origin if k == 0 else eye, name)
    return jid


def _neighbours(tree: RobotTree, b: int, visited: set) -> list[tuple[int, int, int, bool]]:
    """``(b, joint, neighbour, backwards)``: the joint that carries ``b`` in the tree (walked backwards), then its children."""
    edges = []
    up = tree.parent_joint(b)
    if up is not None and tree.joints[up].parent not in visited:
        edges.append((b, up, tree.joints[up].parent, True))
    edges += [(b, k, tree.joints[k].child, False) for k in tree.children(b) if tree.joints[k].child not in visited]
    return edges


def build_rooted(tree: RobotTree, root: str, *, gripping: bool = True, planar: bool | None = None,
                 origin: pin.SE3 | None = None, fixed: bool = False, turn: float = 0.0) -> RootedModel:
    """Build the model of ``tree`` rooted at the grip point of gripper ``root``.

    Parameters
    ----------
    tree : RobotTree
    root : str
        The supporting gripper.
    gripping : bool
        If True the supporting gripper's body carries the virtual gripping
        inertia (``tree.grip_mass``, ``tree.grip_inertia``, at the body's centre
        of mass); if False its real inertia (a free-floating robot).
    planar : bool, optional
        A planar root (needs a planar tree); default ``tree.planar``.
    origin : pinocchio.SE3, optional
        The fixed frame the root coordinates are measured from (default: the world).
    fixed : bool
        No root joint: the supporting gripper is welded to the world with its
        grip frame at ``origin`` (``nx = 0``; a rigidly held gripper's plant).
    turn : float
        The root joint's frame is the grip frame turned by ``turn`` [rad] about
        its z axis (default 0: the grip frame itself). The planar scenarios use
        pi, so that the root angle is the planar chain's, whose root axis points
        into the gripper (:mod:`reactionless.sim.planar`). The grip frame and
        every pose stay where they are; only the root coordinate's zero moves.
    """
    grip = tree.gripper(root)
    planar = tree.planar if planar is None else bool(planar)
    if planar and tree.why_not_planar():
        raise ValueError(f"build_rooted: a planar root needs a planar robot ({tree.why_not_planar()})")
    origin = pin.SE3.Identity() if origin is None else origin
    model = pin.Model()
    model.name = f"{tree.name}@{root}"
    model.gravity = pin.Motion.Zero()  # microgravity: no gravity at all
    start = grip.body
    # P[b]: pose of body b's own frame in the frame of the joint that carries it here.
    if fixed:
        jid, root_fid = 0, 0
        P = {start: origin * _se3(grip.rotation, grip.translation).inverse()}
    else:
        jid = _root_joints(model, origin, planar)
        root_fid = model.addJointFrame(jid, 0)
        P = {start: (_se3(grip.rotation, grip.translation) * pin.SE3(pin.utils.rotate("z", turn), np.zeros(3))).inverse()}
    carrier = {start: jid}
    parent_frame = {start: root_fid}
    model.appendBodyToJoint(jid, P[start].act(_body_inertia(tree, start, virtual=gripping)), pin.SE3.Identity())
    order, sign = [], []
    body_frames = {start: model.addFrame(
        pin.Frame(tree.bodies[start].name, jid, root_fid, P[start], pin.FrameType.BODY), False)}
    # Depth first (Pinocchio's CRBA needs every subtree's joints to be consecutive).
    # Pinocchio numbers joints in the order they are added; the coordinates follow.
    stack = _neighbours(tree, start, set())[::-1]
    visited = {start}
    while stack:
        b, k, nb, backwards = stack.pop()
        joint = tree.joints[k]
        X = _se3(joint.rotation, joint.translation)  # joint frame (= child frame) in the parent frame
        if backwards:
            # b = joint's child: parent = b * R(axis, -q) * X^-1, a joint at b's origin about -axis.
            placement, axis, P_nb = P[b], -joint.axis, X.inverse()
        else:
            placement, axis, P_nb = P[b] * X, joint.axis, pin.SE3.Identity()
        jm, s = _joint_model(joint.kind, axis)
        new = model.addJoint(carrier[b], jm, placement, joint.name)
        fid = model.addJointFrame(new, parent_frame[b])
        model.appendBodyToJoint(new, P_nb.act(_body_inertia(tree, nb, virtual=False)), pin.SE3.Identity())
        body_frames[nb] = model.addFrame(pin.Frame(tree.bodies[nb].name, new, fid, P_nb, pin.FrameType.BODY), False)
        P[nb], carrier[nb], parent_frame[nb] = P_nb, new, fid
        order.append(k)
        sign.append(s)
        visited.add(nb)
        stack += _neighbours(tree, nb, visited)[::-1]
    grip_frames = {}
    for g in tree.grippers:
        placement = P[g.body] * _se3(g.rotation, g.translation)
        grip_frames[g.name] = model.addFrame(
            pin.Frame(f"grip_{g.name}", carrier[g.body], body_frames[g.body], placement, pin.FrameType.OP_FRAME), False)
    return RootedModel(tree=tree, root=root, gripping=gripping, nx=0 if fixed else 3 if planar else 6, model=model,
                       grip_frames=grip_frames, body_frames=body_frames, order=np.array(order, dtype=int),
                       sign=np.array(sign), origin=origin, planar=planar)


@dataclass(frozen=True)
class SpatialTerms:
    """Paper eq. 1 partitioned at one state, in canonical joint order.

    ``H_s`` (nx, nx), ``H_sm`` (nx, n), ``H_m`` (n, n), ``c_s`` (nx,), ``c_m`` (n,);
    ``J_m`` the tip's Jacobian w.r.t. the joint rates with the root held still:
    (6, n) rows (v_x, v_y, v_z, w_x, w_y, w_z) in world axes (linear velocity of
    the grip point), or the planar rows (v_x, v_y, w_z) for a planar root;
    ``tip`` the tip's grip-frame pose in the world (pinocchio.SE3).
    """

    H_s: np.ndarray
    H_sm: np.ndarray
    H_m: np.ndarray
    c_s: np.ndarray
    c_m: np.ndarray
    J_m: np.ndarray
    tip: pin.SE3

    @property
    def H(self) -> np.ndarray:
        return np.block([[self.H_s, self.H_sm], [self.H_sm.T, self.H_m]])

    def H_star(self) -> np.ndarray:
        """H* = H_m - H_sm^T H_s^-1 H_sm (eq. 3)."""
        return self.H_m - self.H_sm.T @ np.linalg.solve(self.H_s, self.H_sm)

    def c_star(self) -> np.ndarray:
        """c* = c_m - H_sm^T H_s^-1 c_s (eq. 4)."""
        return self.c_m - self.H_sm.T @ np.linalg.solve(self.H_s, self.c_s)


def _symmetric(M: np.ndarray) -> np.ndarray:
    upper = np.triu(M)
    return upper + np.triu(upper, 1).T


def compute_terms(rm: RootedModel, data: pin.Data, q: np.ndarray, v: np.ndarray, tip: str) -> SpatialTerms:
    """Inertia partition, bias, the tip's pose and Jacobian at ``(q, v)`` (canonical order)."""
    T = rm.transform()
    qp, vp = rm.to_pinocchio(q), rm.to_pinocchio(v)
    M = T.T @ _symmetric(pin.crba(rm.model, data, qp)) @ T
    c = T.T @ pin.nonLinearEffects(rm.model, data, qp, vp)
    nx = rm.nx
    J = frame_jacobian(rm, data, q, tip, full=True)
    return SpatialTerms(H_s=M[:nx, :nx].copy(), H_sm=M[:nx, nx:].copy(), H_m=M[nx:, nx:].copy(),
                        c_s=c[:nx].copy(), c_m=c[nx:].copy(), J_m=J[:, nx:].copy(),
                        tip=pin.SE3(data.oMf[rm.grip_frames[tip]]))


def frame_pose(rm: RootedModel, data: pin.Data, q: np.ndarray, gripper: str) -> pin.SE3:
    """World pose of ``gripper``'s grip frame at ``q``."""
    pin.framesForwardKinematics(rm.model, data, rm.to_pinocchio(q))
    return pin.SE3(data.oMf[rm.grip_frames[gripper]])


def frame_jacobian(rm: RootedModel, data: pin.Data, q: np.ndarray, gripper: str, *, full: bool = False) -> np.ndarray:
    """Jacobian of ``gripper``'s grip point, world axes: (6, n), or (6, nx + n) if ``full``; planar rows for a planar root."""
    J = pin.computeFrameJacobian(rm.model, data, rm.to_pinocchio(q), rm.grip_frames[gripper],
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED) @ rm.transform()
    if rm.planar:
        J = J[PLANAR_ROWS]
    return J.copy() if full else J[:, rm.nx:].copy()


def forward_dynamics(rm: RootedModel, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                     force: np.ndarray | None = None) -> np.ndarray:
    """Accelerations ``[xdd_s, phidd]`` (canonical order) from joint torques ``tau`` (n,).

    ``force`` (nx,) is the generalised force on the root coordinates (``F_s``);
    zero if None. Pinocchio's ABA.
    """
    tau_full = np.zeros(rm.nv)
    tau_full[rm.nx:] = tau
    if force is not None:
        tau_full[: rm.nx] = force
    a = pin.aba(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v), rm.to_pinocchio(tau_full))
    return rm.from_pinocchio(a)


def gravity_twin(rm: RootedModel, gravity) -> pin.Model | None:
    """The model that weighs ``rm``'s tree under ``gravity`` (3,) [m/s^2, world frame]; None in zero gravity.

    It is ``rm``'s own Pinocchio model (same joints, placements, coordinates),
    with gravity, and the supporting gripper's **real** inertia in place of the
    virtual gripping one: the paper's 1000 kg and 1e9 kg m^2 stand for the grip's
    hold on the surface, not for mass that weighs (a 1000 kg gripper would hang
    9.8 kN on the spring in the lab). :func:`generalized_gravity` evaluates it.
    """
    g = np.asarray(gravity, dtype=float)
    if not np.any(g):
        return None
    twin = rm.model.copy()
    start = rm.tree.gripper(rm.root).body
    frame = twin.frames[rm.body_frames[start]]
    twin.inertias[frame.parentJoint] = frame.placement.act(_body_inertia(rm.tree, start, virtual=False))
    twin.gravity = pin.Motion(g, np.zeros(3))
    return twin


def generalized_gravity(rm: RootedModel, twin: pin.Model | None, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """The generalised gravity force ``g(q)`` (nv,), canonical order, of :func:`gravity_twin`'s model (``data``
    its own); zeros for None. It joins the bias of eq. 1: ``H qdd + c + g = [F_s, tau]``."""
    if twin is None:
        return np.zeros(rm.nv)
    return rm.from_pinocchio(pin.computeGeneralizedGravity(twin, data, rm.to_pinocchio(q)))


def centroidal_momentum(rm: RootedModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Linear and angular momentum about the centre of mass, world axes, shape (6,)."""
    h = pin.computeCentroidalMomentum(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v))
    return np.concatenate([h.linear, h.angular])


def kinetic_energy(rm: RootedModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> float:
    return float(pin.computeKineticEnergy(rm.model, data, rm.to_pinocchio(q), rm.to_pinocchio(v)))


# --------------------------------------------------------------------------- floating base
@dataclass(frozen=True, eq=False)
class FloatingModel:
    """The tree with a free-flyer joint at its root body (the usual floating-base model).

    Pinocchio's coordinates are ``[p, quat(x, y, z, w), joints]`` (nq = 7 + n) and
    velocities ``[v, w]`` in the root body's frame, then the joint rates
    (nv = 6 + n); its joint ``k`` is ``phi[order[k]]`` (every joint is walked
    forwards, so no sign changes).
    """

    tree: RobotTree
    model: pin.Model
    grip_frames: dict
    body_joints: dict
    order: np.ndarray

    def create_data(self) -> pin.Data:
        return self.model.createData()

    def configuration(self, base: pin.SE3, phi: np.ndarray) -> np.ndarray:
        """Pinocchio's ``q`` for the root body at ``base`` and joint angles ``phi`` (canonical order)."""
        q = np.empty(self.model.nq)
        q[:7] = pin.SE3ToXYZQUAT(base)
        q[7:] = np.asarray(phi, dtype=float)[self.order]
        return q

    def velocity(self, twist: np.ndarray, phid: np.ndarray) -> np.ndarray:
        """Pinocchio's ``v`` for the root body's twist (body frame, (6,)) and joint rates (canonical order)."""
        return np.concatenate([np.asarray(twist, dtype=float), np.asarray(phid, dtype=float)[self.order]])

    def joint_angles(self, q: np.ndarray) -> np.ndarray:
        """The joint angles (canonical order) of Pinocchio's configuration ``q``."""
        out = np.empty(self.tree.n_joints)
        out[self.order] = np.asarray(q, dtype=float)[7:]
        return out

    def joints_from_pinocchio(self, y: np.ndarray) -> np.ndarray:
        """The joint part (canonical order) of a Pinocchio velocity-sized vector."""
        out = np.empty(self.tree.n_joints)
        out[self.order] = np.asarray(y, dtype=float)[6:]
        return out


def build_floating(tree: RobotTree, *, virtual: str | None = None) -> FloatingModel:
    """Floating-base model of ``tree``; ``virtual`` names a gripper that carries the virtual gripping inertia."""
    model = pin.Model()
    model.name = f"{tree.name}-floating"
    model.gravity = pin.Motion.Zero()
    virtual_body = None if virtual is None else tree.gripper(virtual).body
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(jid, _body_inertia(tree, 0, virtual=virtual_body == 0), pin.SE3.Identity())
    body_joints = {0: jid}
    pending = [(0, k) for k in reversed(tree.children(0))]
    order = []
    while pending:  # depth first (CRBA needs each subtree's joints consecutive), children in canonical order
        b, k = pending.pop()
        joint = tree.joints[k]
        jm, s = _joint_model(joint.kind, joint.axis)
        if s < 0:  # keep the canonical sign: an unaligned joint about the same axis
            unaligned = pin.JointModelRevoluteUnaligned if joint.kind == "revolute" else pin.JointModelPrismaticUnaligned
            jm = unaligned(np.asarray(joint.axis, dtype=float))
        new = model.addJoint(body_joints[b], jm, _se3(joint.rotation, joint.translation), joint.name)
        model.appendBodyToJoint(new, _body_inertia(tree, joint.child, virtual=virtual_body == joint.child),
                                pin.SE3.Identity())
        body_joints[joint.child] = new
        order.append(k)
        pending += [(joint.child, c) for c in reversed(tree.children(joint.child))]
    grip_frames = {g.name: model.addFrame(pin.Frame(f"grip_{g.name}", body_joints[g.body], 0,
                                                    _se3(g.rotation, g.translation), pin.FrameType.OP_FRAME), False)
                   for g in tree.grippers}
    return FloatingModel(tree=tree, model=model, grip_frames=grip_frames, body_joints=body_joints,
                         order=np.array(order, dtype=int))
