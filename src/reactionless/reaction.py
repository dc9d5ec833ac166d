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

__all__ = ["RigidGrip", "SpringDamperGrip", "GripLimits", "make_grip", "wrench_parts", "grip_peaks"]


def wrench_parts(F_surface: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(|F_t|, F_n, |M|)`` of surface wrenches (..., 3) planar ``(t, n, m)`` or (..., 6) spatial
    ``(t1, t2, n, m1, m2, mn)``, whose tangential force and moment are the norms of their components (the
    limits are round; ``hypot``, nested for the moment: the compiled engine's check is the same libm
    expression, bit for bit)."""
    F = np.asarray(F_surface, dtype=float)
    if F.shape[-1:] == (3,):
        return np.abs(F[..., 0]), F[..., 1], np.abs(F[..., 2])
    if F.shape[-1:] == (6,):
        return np.hypot(F[..., 0], F[..., 1]), F[..., 2], np.hypot(np.hypot(F[..., 3], F[..., 4]), F[..., 5])
    raise ConfigError(f"grip limits: a surface wrench has 3 (planar) or 6 (spatial) components, not shape {F.shape}")


def grip_peaks(F_surface: np.ndarray) -> dict[str, float]:
    """The peaks of surface wrenches (N, 3) or (N, 6) (:func:`wrench_parts`): tangential ``|F_t|``, normal
    ``|F_n|``, pull-out ``max(0, -F_n)``, moment ``|M|``; zeros for no rows."""
    ft, fn, mm = wrench_parts(F_surface)
    return {"tangential": float(np.max(ft, initial=0.0)), "normal": float(np.max(np.abs(fn), initial=0.0)),
            "pull_out": max(0.0, float(np.max(-fn, initial=0.0))),  # never -0.0
            "moment": float(np.max(mm, initial=0.0))}


@dataclass(frozen=True)
class RigidGrip:
    """A rigidly held supporting gripper (reaction from inverse dynamics)."""

    name: str = "rigid"


def _stiffness(value, where: str) -> np.ndarray:
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        arr = None
    if arr is None or not np.all(np.isfinite(arr)) or np.any(arr < 0):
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


@dataclass(frozen=True)
class GripLimits:
    """How much a gripper holds before it lets go (surface frame at the grip).

    Parameters
    ----------
    tangential : float
        Largest ``|F_t|`` [N] (sliding; in space the norm of the two tangential components).
    pull_out : float
        Largest pull-out force ``max(0, -F_n)`` [N]; pushing into the rock
        (``F_n > 0``) never detaches.
    moment : float
        Largest ``|M|`` [N m] (in space the norm of the moment).

    ``inf`` (the default) means no limit. The check applies to the force
    the grip transmits: the spring-damper force (eq. 24) with the spring
    model, the rigid-grip reaction with a rigid grip.
    """

    tangential: float = np.inf
    pull_out: float = np.inf
    moment: float = np.inf

    def __post_init__(self) -> None:
        for name in ("tangential", "pull_out", "moment"):
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float)) or np.isnan(val) or val <= 0:
                raise ConfigError(f"grip.limits.{name}: expected a number > 0 (or inf), got {val!r}")
            object.__setattr__(self, name, float(val))

    @property
    def limited(self) -> bool:
        return bool(np.isfinite([self.tangential, self.pull_out, self.moment]).any())

    @staticmethod
    def _parts(F_surface: np.ndarray) -> tuple[float, float, float]:
        """``(|F_t|, F_n, |M|)`` of a surface wrench: planar ``(t, n, m)``, or spatial ``(t1, t2, n, m1, m2, mn)``
        whose tangential force and moment are the norms of their components (the limits are round)."""
        F = np.asarray(F_surface, dtype=float)
        if F.ndim != 1:
            raise ConfigError(f"grip limits: a surface wrench has 3 (planar) or 6 (spatial) components, not shape "
                              f"{F.shape}")
        return tuple(float(x) for x in wrench_parts(F))

    def loads(self, F_surface: np.ndarray) -> np.ndarray:
        """``(|F_t| / tangential, max(0, -F_n) / pull_out, |M| / moment)``: 1 is the limit.

        ``F_surface`` is planar ``(t, n, m)`` or spatial ``(t1, t2, n, m1, m2, mn)``; in space ``|F_t|`` is
        the norm of the tangential force and ``|M|`` that of the moment.
        """
        ft, fn, mm = self._parts(F_surface)
        return np.array([ft / self.tangential, max(0.0, -fn) / self.pull_out, mm / self.moment])

    def margin(self, F_surface: np.ndarray) -> float:
        """``1 - max(loads)``: the fraction of the grip left (negative once exceeded)."""
        return float(1.0 - np.max(self.loads(F_surface)))

    def exceeded(self, F_surface: np.ndarray) -> str | None:
        """A description of the first limit exceeded (strictly), or None."""
        ft, fn, mm = self._parts(F_surface)
        if ft > self.tangential:
            return f"tangential reaction {ft:.4g} N beyond the grip's {self.tangential:.4g} N"
        if -fn > self.pull_out:
            return f"pull-out force {-fn:.4g} N beyond the grip's {self.pull_out:.4g} N"
        if mm > self.moment:
            return f"moment {mm:.4g} N m beyond the grip's {self.moment:.4g} N m"
        return None


def make_grip(name: str, **spring) -> RigidGrip | SpringDamperGrip:
    """A grip model by name: ``"rigid"``, or ``"spring"`` with :class:`SpringDamperGrip`'s ``kp``, ``kc``.

    The spring's settings are ignored for a rigid grip; those not given take
    :class:`SpringDamperGrip`'s defaults (the paper's 3000).
    """
    if name == "rigid":
        return RigidGrip()
    if name == "spring":
        return SpringDamperGrip(**spring)
    raise ConfigError(f"grip: unknown grip model {name!r} (use 'rigid' or 'spring')")
