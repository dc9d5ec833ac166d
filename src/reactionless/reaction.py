"""Gripper reaction models: how the supporting gripper is held.

Two models (SPEC sections 2 and 7):

* :class:`RigidGrip`: the gripper is held still. The simulation integrates the
  joints only, and the reaction is the force that holds the gripper still,
  from inverse dynamics: ``F_s = H_sm phidd + c_s`` (upper row of eq. 1 with
  ``xdd_s = 0``).
* :class:`SpringDamperGrip`: the gripper floats with its virtual inertia
  (1000 kg, 1e9 kg m^2) on a spring-damper to its grip point, paper eq. 24,
  per world component: ``F_s = -k_p (x_s - x_s0) - k_c xd_s``.

Reactions are reported in the surface frame at the grip (tangential,
normal, moment): see :func:`reactionless.control.surface_rotation`. A
positive normal force pushes the gripper away from the rock (compression);
a negative one pulls it out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

__all__ = ["RigidGrip", "SpringDamperGrip", "make_grip"]


@dataclass(frozen=True)
class RigidGrip:
    """A rigidly held supporting gripper (reaction from inverse dynamics)."""

    name: str = "rigid"


def _stiffness(value, where: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(f"{where}: expected a number >= 0 or 3 of them (x, y, theta), got {value!r}")
    return arr


@dataclass(frozen=True)
class SpringDamperGrip:
    """Spring-damper between the supporting gripper and its grip point (eq. 24).

    Parameters
    ----------
    kp, kc : float or (3,)
        Stiffness and damping per world component (x, y, theta), SI units.
        The paper: ``k_p = k_c = 3000``.
    """

    kp: np.ndarray | float = 3000.0
    kc: np.ndarray | float = 3000.0
    name: str = "spring"

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _stiffness(self.kp, "grip.kp"))
        object.__setattr__(self, "kc", _stiffness(self.kc, "grip.kc"))

    def force(self, x_s: np.ndarray, xd_s: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """``F_s = -k_p (x_s - anchor) - k_c xd_s``, world components, shape (3,)."""
        return -self.kp * (x_s - anchor) - self.kc * xd_s


def make_grip(name: str, *, kp=3000.0, kc=3000.0) -> RigidGrip | SpringDamperGrip:
    """A grip model by name: ``"rigid"`` or ``"spring"``."""
    if name == "rigid":
        return RigidGrip()
    if name == "spring":
        return SpringDamperGrip(kp=kp, kc=kc)
    raise ConfigError(f"grip: unknown grip model {name!r} (use 'rigid' or 'spring')")
