"""Rigid-body dynamics of the chain, on Pinocchio (the only module that talks to it).

The chain is rooted at the supporting gripper's grip point (the free end of the
gripper link, where it holds the surface). The root is a planar joint built
from three Pinocchio joints, prismatic X, prismatic Y and revolute Z, so that
the supporting gripper's pose ``x_s = (x, y, theta)`` and its velocity are
world coordinates, and the generalised force on them is the world force and
the moment about the grip point: exactly the ``F_s`` of paper eq. 1 and of the
spring-damper of eq. 24 (per component). The ``n`` joints follow as revolute Z
joints, one at the proximal end of each body. Generalised coordinates are
``q = [x_s, phi]`` (size ``3 + n``), velocities ``v = [xd_s, phid]``.

Partition of paper eq. 1 (with ``F_h = 0``)::

    [ H_s    H_sm ] [ xdd_s ]   [ c_s ]   [ F_s ]
    [ H_sm^T H_m  ] [ phidd ] + [ c_m ] = [ tau ]

``H`` is Pinocchio's joint-space inertia matrix (CRBA) and ``c`` its
nonlinear effects (RNEA with zero acceleration; there is no gravity).

Following Pinocchio, a :class:`ChainModel` never changes; work memory lives
in a ``pinocchio.Data`` made by :meth:`ChainModel.create_data`, and every
function takes ``(chain, data, q, v, ...)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .checks import wrap_angle
from .robot import Robot

__all__ = [
    "ChainModel",
    "DynamicTerms",
    "build_chain",
    "compute_terms",
    "tip_pose",
    "tip_jacobian",
    "coupling_and_jacobian",
    "forward_dynamics",
    "forward_dynamics_fixed",
    "grip_reaction",
    "centroidal_momentum",
    "root_momentum",
    "reroot_configuration",
    "body_positions",
]

NX = 3  # planar pose of the supporting gripper (x, y, theta)
_ROWS = [0, 1, 5]  # planar rows (vx, vy, wz) of a 6-D spatial quantity


@dataclass(frozen=True, eq=False)
class ChainModel:
    """Pinocchio model of the robot rooted at one gripper.

    Build it with :func:`build_chain`. Attributes mirror Pinocchio's names:
    ``model`` is the ``pinocchio.Model``; ``n`` the number of joints;
    ``nv = 3 + n``; ``tip_frame`` the id of the idling tip's frame.
    """

    robot: Robot
    root: str
    gripping: bool
    model: pin.Model
    tip_frame: int
    n: int
    bodies: tuple = field(repr=False)

    @property
    def nv(self) -> int:
        return NX + self.n

    @property
    def base_index(self) -> int:
        """Index of the base among ``bodies`` (the walk order from the root)."""
        return len(self.robot.arms[0 if self.root == "a" else 1])

    @property
    def idle(self) -> str:
        """Name of the idling arm."""
        return "b" if self.root == "a" else "a"

    def create_data(self) -> pin.Data:
        """Fresh Pinocchio work memory for this model."""
        return self.model.createData()

    def joint_limits(self) -> np.ndarray | None:
        """Joint limits, shape (n, 2), in this chain's joint order."""
        return self.robot.limits_for_root(self.root)

    def rerooted(self) -> "ChainModel":
        """The same robot rooted at the other gripper (gripping there)."""
        return build_chain(self.robot, root=self.idle, gripping=self.gripping)


def _inertia(mass: float, inertia: float, com: float) -> pin.Inertia:
    # Planar body: only I_zz matters. I_xx = I_yy = I_zz keeps the 3-D tensor
    # physically valid (triangle inequality) without touching planar motion.
    return pin.Inertia(mass, np.array([com, 0.0, 0.0]), np.eye(3) * inertia)


def _add_bodies(model: pin.Model, jid: int, fid: int, bodies, first_inertia: pin.Inertia | None) -> int:
    """Append the chain's bodies after joint ``jid``; returns the tip frame id.

    ``first_inertia`` is the first body's, carried by the root joint ``jid``;
    with ``jid == 0`` (the gripper held: part of the universe) it is not used.
    """
    eye = pin.SE3.Identity()
    first = bodies[0]
    if jid > 0:
        model.appendBodyToJoint(jid, first_inertia, eye)
        fid = model.addBodyFrame(first.name, jid, eye, fid)
    else:  # rigidly held: the supporting gripper is part of the universe
        placement = model.frames[fid].placement
        fid = model.addFrame(pin.Frame(first.name, 0, fid, placement, pin.FrameType.BODY), False)
    prev_length = first.length
    for k, body in enumerate(bodies[1:], start=1):
        placement = pin.SE3(np.eye(3), np.array([prev_length, 0.0, 0.0]))
        if jid == 0:
            placement = model.frames[fid].placement * placement
        jid = model.addJoint(jid, pin.JointModelRZ(), placement, f"phi{k}")
        model.appendBodyToJoint(jid, _inertia(body.mass, body.inertia, body.com_from_proximal), eye)
        fid = model.addJointFrame(jid, fid)
        fid = model.addBodyFrame(body.name, jid, eye, fid)
        prev_length = body.length
    tip = pin.Frame("tip", jid, fid, pin.SE3(np.eye(3), np.array([prev_length, 0.0, 0.0])), pin.FrameType.OP_FRAME)
    return model.addFrame(tip, False)


def build_chain(robot: Robot, *, root: str = "a", gripping: bool = True) -> ChainModel:
    """Build the Pinocchio model of ``robot`` rooted at the gripper of arm ``root``.

    Parameters
    ----------
    robot : Robot
    root : {"a", "b"}
        The supporting arm.
    gripping : bool
        If True the supporting gripper carries the robot's virtual gripping
        inertia (``robot.grip_mass``, ``robot.grip_inertia``); if False its
        real inertia (a free-floating robot, used for conservation checks).
    """
    bodies = robot.chain(root)
    model = pin.Model()
    model.name = f"{robot.name}@{root}"
    model.gravity = pin.Motion.Zero()  # microgravity: no gravity at all
    eye = pin.SE3.Identity()
    jid = model.addJoint(0, pin.JointModelPX(), eye, "root_x")
    jid = model.addJoint(jid, pin.JointModelPY(), eye, "root_y")
    jid = model.addJoint(jid, pin.JointModelRZ(), eye, "root_theta")
    fid = model.addJointFrame(jid, 0)  # parent: the universe frame
    first = bodies[0]
    if gripping:
        inertia = _inertia(robot.grip_mass, robot.grip_inertia, first.com_from_proximal)
    else:
        inertia = _inertia(first.mass, first.inertia, first.com_from_proximal)
    tip_frame = _add_bodies(model, jid, fid, bodies, inertia)
    return ChainModel(robot=robot, root=root, gripping=gripping, model=model, tip_frame=tip_frame,
                      n=robot.n_joints, bodies=bodies)


@dataclass(frozen=True)
class DynamicTerms:
    """The partitioned dynamics and tip kinematics at one state (paper eqs. 1-4).

    Shapes: ``H_s`` (3, 3), ``H_sm`` (3, n), ``H_m`` (n, n), ``c_s`` (3,),
    ``c_m`` (n,), ``J_m`` (3, n) (idling tip's planar velocity (x, y, gamma)
    per joint rate, root held still), ``x_h`` (3,) tip pose (x, y, gamma),
    ``p_base`` (2,) the base's centre (midpoint between the shoulders).
    """

    H_s: np.ndarray
    H_sm: np.ndarray
    H_m: np.ndarray
    c_s: np.ndarray
    c_m: np.ndarray
    J_m: np.ndarray
    x_h: np.ndarray
    p_base: np.ndarray | None = None

    @property
    def H(self) -> np.ndarray:
        """The whole inertia matrix, shape (3 + n, 3 + n)."""
        return np.block([[self.H_s, self.H_sm], [self.H_sm.T, self.H_m]])

    def H_star(self) -> np.ndarray:
        """Generalised inertia H* = H_m - H_sm^T H_s^-1 H_sm (eq. 3)."""
        return self.H_m - self.H_sm.T @ np.linalg.solve(self.H_s, self.H_sm)

    def c_star(self) -> np.ndarray:
        """Generalised nonlinear term c* = c_m - H_sm^T H_s^-1 c_s (eq. 4)."""
        return self.c_m - self.H_sm.T @ np.linalg.solve(self.H_s, self.c_s)


def _symmetric(M: np.ndarray) -> np.ndarray:
    upper = np.triu(M)
    return upper + np.triu(upper, 1).T


def compute_terms(chain: ChainModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> DynamicTerms:
    """Inertia partition, nonlinear terms, tip pose and tip Jacobian at ``(q, v)``."""
    model = chain.model
    M = _symmetric(pin.crba(model, data, q))
    c = pin.nonLinearEffects(model, data, q, v).copy()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacement(model, data, chain.tip_frame)
    J = pin.getFrameJacobian(model, data, chain.tip_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    x_h = _tip_pose_from_data(chain, data, q)
    return DynamicTerms(
        H_s=M[:NX, :NX].copy(), H_sm=M[:NX, NX:].copy(), H_m=M[NX:, NX:].copy(),
        c_s=c[:NX].copy(), c_m=c[NX:].copy(), J_m=J[_ROWS, NX:].copy(), x_h=x_h,
        p_base=_base_centre(chain, data),
    )


def coupling_and_jacobian(chain: ChainModel, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``H_sm`` (3, n) and ``J_m`` (3, n) at ``q`` only (CRBA and the tip Jacobian; no velocity terms)."""
    M = pin.crba(chain.model, data, q)
    J = pin.computeFrameJacobian(chain.model, data, q, chain.tip_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return M[:NX, NX:].copy(), J[_ROWS, NX:].copy()


def _base_centre(chain: ChainModel, data: pin.Data) -> np.ndarray:
    k = chain.base_index
    return (data.oMi[NX + k].act(np.array([0.5 * chain.bodies[k].length, 0.0, 0.0])))[:2].copy()


def _tip_pose_from_data(chain: ChainModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    p = data.oMf[chain.tip_frame].translation
    # For a chain of revolute-Z joints the tip angle is the sum of the angles;
    # it is continuous (no wrapping), unlike atan2 of the rotation matrix.
    return np.array([p[0], p[1], q[2] + np.sum(q[NX:])])


def tip_pose(chain: ChainModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Idling tip pose ``x_h = (x, y, gamma)`` in the world, shape (3,)."""
    pin.framesForwardKinematics(chain.model, data, q)
    return _tip_pose_from_data(chain, data, q)


def tip_jacobian(chain: ChainModel, data: pin.Data, q: np.ndarray, *, full: bool = False) -> np.ndarray:
    """Planar tip Jacobian: ``J_m`` (3, n) w.r.t. the joint rates, or (3, 3 + n) if ``full``."""
    J = pin.computeFrameJacobian(chain.model, data, q, chain.tip_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return J[_ROWS].copy() if full else J[_ROWS, NX:].copy()


def body_positions(chain: ChainModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Joint positions along the chain: grip point, every joint, idling tip; shape (n + 2, 2)."""
    pin.framesForwardKinematics(chain.model, data, q)
    pts = [data.oMi[j].translation[:2].copy() for j in range(NX, chain.model.njoints)]
    pts.append(data.oMf[chain.tip_frame].translation[:2].copy())
    return np.array(pts)


def _root_force(q: np.ndarray, wrench: np.ndarray) -> pin.Force:
    # A world force (fx, fy) at the grip point and a moment mz, in the local
    # frame of the root's revolute joint (origin at the grip point).
    c, s = np.cos(q[2]), np.sin(q[2])
    f_local = np.array([c * wrench[0] + s * wrench[1], -s * wrench[0] + c * wrench[1], 0.0])
    return pin.Force(f_local, np.array([0.0, 0.0, wrench[2]]))


def external_forces(chain: ChainModel) -> "pin.StdVec_Force":
    """A zero external-force vector for ``chain`` (one per joint), reusable as ``fext``."""
    fext = pin.StdVec_Force()
    for _ in range(chain.model.njoints):
        fext.append(pin.Force.Zero())
    return fext


def forward_dynamics(
    chain: ChainModel, data: pin.Data, q: np.ndarray, v: np.ndarray, tau: np.ndarray, wrench: np.ndarray | None = None,
    *, fext: "pin.StdVec_Force | None" = None,
) -> np.ndarray:
    """Accelerations ``[xdd_s, phidd]`` of the floating chain (Pinocchio's ABA).

    Parameters
    ----------
    tau : (n,) joint torques.
    wrench : (3,) or None
        ``F_s``: world force (fx, fy) and moment mz that the surface exerts on
        the supporting gripper at the grip point. It enters ABA as an external
        wrench on the root body.
    fext : optional
        Work vector from :func:`external_forces` (saves an allocation per call).
    """
    model = chain.model
    tau_full = np.zeros(chain.nv)
    tau_full[NX:] = tau
    if wrench is None:
        return pin.aba(model, data, q, v, tau_full).copy()
    if fext is None:
        fext = external_forces(chain)
    fext[NX] = _root_force(q, np.asarray(wrench, dtype=float))
    return pin.aba(model, data, q, v, tau_full, fext).copy()


@dataclass(frozen=True, eq=False)
class FixedRootModel:
    """The chain with its supporting gripper held rigidly at one pose.

    A Pinocchio model with ``n`` revolute joints whose first joint hangs from
    the universe at the gripper's far end; the gripper itself does not move.
    """

    chain: ChainModel
    root_pose: np.ndarray
    model: pin.Model
    tip_frame: int

    def create_data(self) -> pin.Data:
        return self.model.createData()


def fix_root(chain: ChainModel, root_pose: np.ndarray) -> FixedRootModel:
    """The model of ``chain`` with its supporting gripper held rigidly at ``root_pose``."""
    root_pose = np.array(root_pose, dtype=float)
    model = pin.Model()
    model.name = chain.model.name + "-fixed"
    model.gravity = pin.Motion.Zero()
    grip = pin.SE3(pin.utils.rotate("z", root_pose[2]), np.array([root_pose[0], root_pose[1], 0.0]))
    fid = model.addFrame(pin.Frame("grip", 0, 0, grip, pin.FrameType.OP_FRAME), False)
    tip_frame = _add_bodies(model, 0, fid, chain.bodies, None)  # the held gripper's inertia plays no part
    return FixedRootModel(chain=chain, root_pose=root_pose, model=model, tip_frame=tip_frame)


def forward_dynamics_fixed(
    fixed: FixedRootModel, data: pin.Data, phi: np.ndarray, phid: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """Joint accelerations with the supporting gripper held rigidly (ABA on the fixed-root model)."""
    return pin.aba(fixed.model, data, phi, phid, tau).copy()


def grip_reaction(
    chain: ChainModel, data: pin.Data, q: np.ndarray, v: np.ndarray, phidd: np.ndarray
) -> np.ndarray:
    """Rigid-grip reaction ``F_s = H_sm phidd + c_s`` (upper row of eq. 1 with xdd_s = 0).

    The world force and moment about the grip point that holds the
    supporting gripper still while the joints accelerate at ``phidd``
    (Pinocchio's RNEA). Shape (3,).
    """
    a = np.zeros(chain.nv)
    a[NX:] = phidd
    return pin.rnea(chain.model, data, q, v, a)[:NX].copy()


def moving_com(chain: ChainModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Centre of mass (x, y) of every body but the supporting gripper (the root body), world frame.

    While the supporting gripper is still, the linear rows of ``H_sm phid`` are
    this point's velocity times the bodies' mass: a reactionless axis holds it.
    """
    pin.forwardKinematics(chain.model, data, q)
    mass, first = 0.0, np.zeros(3)
    for j in range(NX + 1, chain.model.njoints):
        inertia = chain.model.inertias[j]
        mass += inertia.mass
        first += inertia.mass * data.oMi[j].act(inertia.lever)
    return first[:2] / mass


def centroidal_momentum(chain: ChainModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Planar momentum (px, py, L_z about the centre of mass), world frame, shape (3,)."""
    h = pin.computeCentroidalMomentum(chain.model, data, q, v)
    return np.array([h.linear[0], h.linear[1], h.angular[2]])


def root_momentum(chain: ChainModel, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Momentum conjugate to ``x_s``: ``H_s xd_s + H_sm phid`` (paper eq. 5), shape (3,).

    Linear momentum and angular momentum about the grip point, world frame.
    """
    M = _symmetric(pin.crba(chain.model, data, q))
    return M[:NX] @ v


def reroot_configuration(chain: ChainModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Configuration of the same robot pose in the chain rooted at the other gripper.

    The new root sits at the old idling tip with its axis pointing back into
    the gripper (angle gamma + pi); the joints are reversed and negated.
    """
    x_h = tip_pose(chain, data, q)
    q_new = np.empty_like(q)
    q_new[:2] = x_h[:2]
    q_new[2] = wrap_angle(float(x_h[2]) + np.pi)
    q_new[NX:] = -q[NX:][::-1]
    return q_new
