"""An MJCF model (MuJoCo's XML) of a planar robot's chain, written from :meth:`reactionless.robot.Robot.chain` only.

Nothing goes through the package's Pinocchio model: :func:`mjcf` reads each
body's mass, inertia, length and ``com_from_proximal`` from ``robot.chain(root)``
(and the grip's virtual inertia from the robot), so that MuJoCo computes its own
mass matrix, bias forces, forward dynamics and RK4 step from an independent
description of the same chain. ``tests/test_mujoco.py`` checks the package's
dynamics and engines against it; ``reactionless bench`` times MuJoCo's bare RK4
step of it (:mod:`reactionless.bench`).

The chain mirrors the conventions of :mod:`reactionless.dynamics`:

* root joints slide-x, slide-y (world axes) and hinge-z, all three in the
  supporting gripper's body and anchored at its frame origin, the grip point;
  MuJoCo composes a body's joints in order, so the slides come first, in world
  axes, and the hinge turns the body about the grip point: Pinocchio's planar
  root PX-PY-RZ. The generalised force on the hinge is the moment about the grip
  point, as on our root;
* then one hinge-z per body at its proximal end (``length`` of the previous
  body along its x axis); dof order ``[root_x, root_y, root_theta, phi_1 ..
  phi_n]``, the package's ``q`` / ``v`` order;
* each body's centre of mass at ``com_from_proximal`` along its x axis, with a
  diagonal inertia ``(I, I, I)`` about it (``dynamics._inertia``: only ``I_zz``
  acts in the plane); the supporting gripper carries ``robot.grip_mass`` /
  ``robot.grip_inertia`` while it grips (``build_chain(gripping=True)``);
* gravity as asked (zero by default), no geoms (nothing can collide, contacts disabled too), zero
  armature, friction loss and damping except where intended, no joint or
  control limits, one motor (gear 1) per arm joint, ``integrator="RK4"``,
  timestep ``timestep`` (1 ms);
* the spring-damper grip of paper eq. 24, ``F_s = -kp (x_s - anchor) - kc
  xd_s`` per world component (x, y, theta), is MuJoCo's own joint stiffness
  (``springref`` = the anchor's component) and damping on the three root
  joints: MuJoCo evaluates it at every RK4 stage, as our RK4 does;
* a rigid grip is a model with no root joints: the first body welded to the
  world at the grip pose (``pos``, ``axisangle`` about z).

Writing the XML needs no MuJoCo; loading it does (an optional dependency, the
``bench`` and ``test`` extras).
"""

from __future__ import annotations

import numpy as np

__all__ = ["mjcf", "DT"]

#: The models' default timestep (s): the package's 1 kHz.
DT = 1e-3


def _num(x) -> str:
    return repr(float(x))


def mjcf(robot, root: str, *, gripping: bool = True, kp=0.0, kc=0.0, anchor=(0.0, 0.0, 0.0), fixed_pose=None,
         timestep: float = DT, gravity=(0.0, 0.0, 0.0)) -> str:
    """MJCF of ``robot`` rooted at gripper ``root``, from ``robot.chain(root)`` only.

    ``fixed_pose=None``: planar root (slide-x, slide-y, hinge-z at the grip
    point) with joint stiffness ``kp``, damping ``kc`` and ``springref`` =
    ``anchor`` per component (eq. 24; 0 gives a free-floating root). Otherwise
    the supporting gripper is welded to the world at ``fixed_pose`` (x, y, theta)
    and only the arm joints move. ``gripping`` gives the supporting gripper the
    virtual grip inertia (ignored when it is welded: it does not move).
    ``timestep``: the RK4 step (s). ``gravity`` [m/s^2]: MuJoCo's own; a gripping
    supporting gripper gets ``gravcomp = 1 - m / m_grip``, so that its virtual
    mass weighs what its real mass ``m`` does (the package's
    :func:`~reactionless.model.rooted.gravity_twin`, modelled independently).
    """
    bodies = robot.chain(root)
    kp, kc, anchor = (np.broadcast_to(np.asarray(a, dtype=float), (3,)) for a in (kp, kc, anchor))
    xml = [
        f'<mujoco model="{robot.name}@{root}">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="false"/>',
        f'  <option timestep="{_num(timestep)}" integrator="RK4" gravity="{" ".join(_num(g) for g in gravity)}" '
        'viscosity="0" density="0">',
        '    <flag contact="disable"/>',
        '  </option>',
        '  <default>',
        '    <joint armature="0" damping="0" frictionloss="0" stiffness="0" limited="false"/>',
        '    <geom contype="0" conaffinity="0"/>',
        '    <motor gear="1" ctrllimited="false" forcelimited="false"/>',
        '  </default>',
        '  <worldbody>',
    ]
    for k, body in enumerate(bodies):
        mass, inertia = body.mass, body.inertia
        if k == 0 and fixed_pose is not None:
            x, y, th = fixed_pose
            xml.append(f'<body name="body0" pos="{_num(x)} {_num(y)} 0" axisangle="0 0 1 {_num(th)}">')
        elif k == 0:
            weighs = f' gravcomp="{_num(1.0 - body.mass / robot.grip_mass)}"' if gripping and any(gravity) else ""
            xml.append(f'<body name="body0" pos="0 0 0"{weighs}>')
            for j, (name, kind, axis) in enumerate((("root_x", "slide", "1 0 0"), ("root_y", "slide", "0 1 0"),
                                                    ("root_theta", "hinge", "0 0 1"))):
                xml.append(f'<joint name="{name}" type="{kind}" axis="{axis}" pos="0 0 0" stiffness="{_num(kp[j])}" '
                           f'springref="{_num(anchor[j])}" damping="{_num(kc[j])}"/>')
            if gripping:
                mass, inertia = robot.grip_mass, robot.grip_inertia
        else:
            xml.append(f'<body name="body{k}" pos="{_num(bodies[k - 1].length)} 0 0">')
            xml.append(f'<joint name="phi{k}" type="hinge" axis="0 0 1" pos="0 0 0"/>')
        xml.append(f'<inertial pos="{_num(body.com_from_proximal)} 0 0" mass="{_num(mass)}" '
                   f'diaginertia="{_num(inertia)} {_num(inertia)} {_num(inertia)}"/>')
    xml += ["</body>"] * len(bodies)
    xml += ["  </worldbody>", "  <actuator>"]
    xml += [f'    <motor name="tau{k}" joint="phi{k}"/>' for k in range(1, len(bodies))]
    xml += ["  </actuator>", "</mujoco>"]
    return "\n".join(xml)
