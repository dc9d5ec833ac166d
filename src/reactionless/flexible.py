"""Flexible joints: Spong's model of a motor behind a torsional spring (issue 12).

Each joint ``j`` is driven by a motor whose angle ``theta_j`` (reflected to the
joint's output through the gear) is tied to the link's angle ``phi_j`` by a
torsional spring of stiffness ``k_j`` and a damper ``d_j`` (Spong 1987,
*Modeling and control of elastic joint robots*)::

    H(phi) phidd + c(phi, phid) = tau_j                 (the links)
    B thetadd + tau_j = tau_m                           (the motors)
    tau_j = k (theta - phi) + d (thetad - phid)         (the gear's elasticity)

``B`` is the rotor's inertia reflected to the output (``N^2`` times the
motor's and the wave generator's inertia for a gear ratio ``N``). The gear's
torsional stiffness is a Harmonic Drive catalog's ``K1`` (the low-torque
region, below ``T1``: the joint torques of this robot are well below 1 N m).

The controller is the rigid one, as the paper's was: it reads the motor-side
encoders (a Harmonic Drive actuator's encoder sits on the motor shaft), so the
laws and the servo see ``(theta, thetad)`` and the rigid model evaluated there.
The servo commands the motor torque of the rigid model with the rotor inertia
(eq. 2 plus ``B phidd_c``), so that in the rigid limit (``k -> inf``,
``theta = phi``) the joints accelerate at the commanded ``phidd_c`` exactly as
with rigid joints. The reaction logged is the true one, of the links.

The spring's period is far shorter than the 1 ms control period (a few ms to
a fraction of one), so the plant is integrated in :attr:`FlexibleJoints.substeps`
RK4 steps per control period, the motor torque held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .simulation import first_order_system

__all__ = ["FlexibleJoints", "joint_torque"]


def _per_joint(value, n: int, name: str, *, positive: bool) -> np.ndarray:
    try:
        arr = None if isinstance(value, (str, bool)) else np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 1 or arr.size not in (1, n) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"flexible.{name}: expected a number or a list of {n} numbers, got {value!r}")
    if np.any(arr <= 0.0) if positive else np.any(arr < 0.0):
        raise ConfigError(f"flexible.{name}: expected numbers {'> 0' if positive else '>= 0'}, got {value!r}")
    return np.broadcast_to(arr, (n,)).copy()


@dataclass(frozen=True, eq=False)
class FlexibleJoints:
    """The joints' elasticity: stiffness, damping and reflected rotor inertia, one value for all or one per joint.

    Defaults (**inferred**, docs/flexible.md): a size-11 Harmonic Drive at ratio 100: ``K1`` of the
    CSF-11-100 (2700 N m/rad) and the reflected inertia of the FHA-11C-100 actuator (motor, wave
    generator and encoder: 6.7e-6 kg m^2 at the input, 0.067 kg m^2 at the output); the damping, which no
    catalog gives, for a damping ratio of 0.05 of the rotor on its spring, ``d = 2 * 0.05 * sqrt(k B)``.

    Parameters
    ----------
    stiffness : float or (n,)
        Torsional stiffness ``k`` [N m/rad] at the output.
    damping : float or (n,)
        Torsional damping ``d`` [N m s/rad] (0: none).
    rotor_inertia : float or (n,)
        The rotor's inertia reflected to the output, ``B`` [kg m^2].
    substeps : int or None
        RK4 steps of the plant per control period; None: enough for the
        fastest joint mode, ``omega_max dt / substeps <= 0.25`` at the phase's
        start (see :meth:`steps`).
    sensing : {"motor", "link"}
        What the controller reads: the motors' encoders (default, as on a
        Harmonic Drive actuator), or the links (output encoders). With the
        rigid servo the link-side loop is non-collocated: at the realistic
        rotor inertias above it destabilises the joints' mode (docs/flexible.md).
    """

    stiffness: object = 2700.0
    damping: object = 1.35
    rotor_inertia: object = 0.067
    substeps: int | None = None
    sensing: str = "motor"

    def __post_init__(self) -> None:
        if self.sensing not in ("link", "motor"):
            raise ConfigError(f"flexible.sensing: expected 'link' or 'motor', got {self.sensing!r}")
        if self.substeps is not None and (isinstance(self.substeps, bool) or not isinstance(self.substeps, int)
                                          or not 1 <= self.substeps <= 10000):
            raise ConfigError(f"flexible.substeps: expected an integer in 1..10000 or none, got {self.substeps!r}")
        for name in ("stiffness", "damping", "rotor_inertia"):
            value = getattr(self, name)
            # a list's length, not np.size: a ragged list ([0, []]) has no size, and _per_joint names it
            count = len(value) if isinstance(value, (list, tuple)) else int(np.size(value))
            _per_joint(value, count or 1, name, positive=name != "damping")

    def resolved(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(k, d, B)`` of ``n`` joints (canonical order), each (n,); a ConfigError if a list has another size."""
        return (_per_joint(self.stiffness, n, "stiffness", positive=True),
                _per_joint(self.damping, n, "damping", positive=False),
                _per_joint(self.rotor_inertia, n, "rotor_inertia", positive=True))

    def steps(self, dt: float, H: np.ndarray) -> int:
        """RK4 steps per control period ``dt``: :attr:`substeps`, or enough for the joints' modes.

        With the motors' torque held, the twists ``delta = theta - phi`` obey
        ``deltadd = -(B^-1 + H^-1) (K delta + D deltad)`` (``H`` the links'
        joint-space inertia, here at the phase's start). Two bounds on the step
        ``h = dt / steps``, the larger count taken:

        * **accuracy** of the oscillating modes: ``omega_max h <= 0.25``, with
          ``omega^2`` the eigenvalues of ``K^1/2 (H^-1 + B^-1) K^1/2`` (the
          undamped modes, :meth:`fastest_mode`). Classical RK4 loses
          ``(omega h)^6 / 72`` of an undamped mode's energy per step: 3e-6 at
          0.25, below the damping that the defaults give.
        * **stability** of every mode, the damped ones too: ``|lambda| h <= 2``
          for each eigenvalue ``lambda`` of the damped twists' equation
          (:meth:`fastest_rate`). RK4's stability region holds the whole
          left half-disc of radius 2.6 (2.785 on the negative real axis, 2.83
          on the imaginary one), so every mode is damped there. A light link
          behind a damper decays far faster than any joint oscillates: on
          ``spatial-dual-arm`` (its wrist 2.5e-5 kg m^2, behind 1.35 N m s/rad)
          the largest eigenvalue of ``(H^-1 + B^-1) D`` is about 2.5e5 1/s (the
          coupled ``(H^-1)_ii`` of the wrist is 1.2e5, three times its
          ``1 / H_ii``). The accuracy bound alone then gave too few steps, and
          RK4 diverged within the first control period.

        (On the spring grip the caller passes ``H*`` (eq. 3), the joints' inertia
        with the root free: the grip's modes are far slower than the joints', so
        within their period the root moves freely. Those slower modes are checked
        apart, by :func:`reactionless.sim.phase.check_spring_step`.)
        """
        if self.substeps is not None:
            return self.substeps
        return max(1, math.ceil(dt * max(self.fastest_mode(H) / 0.25, self.fastest_rate(H) / 2.0)))

    def _twist_terms(self, H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(k, d, A) of the twists' equation ``deltadd = -A (K delta + D deltad)``, ``A = H^-1 + B^-1``."""
        H = np.asarray(H, dtype=float)
        k, d, B = self.resolved(H.shape[0])
        return k, d, np.linalg.inv(H) + np.diag(1.0 / B)

    def fastest_mode(self, H: np.ndarray) -> float:
        """The joints' fastest undamped mode [rad/s] for the links' joint-space inertia ``H`` (n, n); see
        :meth:`steps`."""
        k, _, A = self._twist_terms(H)
        r = np.sqrt(k)
        A = r[:, None] * A * r[None, :]
        return float(np.sqrt(np.linalg.eigvalsh(0.5 * (A + A.T)).max()))

    def fastest_rate(self, H: np.ndarray) -> float:
        """The largest ``|lambda|`` [1/s] over the eigenvalues of the damped twists' equation
        ``deltadd = -(H^-1 + B^-1) (K delta + D deltad)`` as a first-order system; see :meth:`steps`."""
        k, d, A = self._twist_terms(H)
        return float(np.abs(np.linalg.eigvals(first_order_system(A * k[None, :], A * d[None, :]))).max())


def joint_torque(k: np.ndarray, d: np.ndarray, twist, twist_rate) -> np.ndarray:
    """The gear's torque on the link, ``tau_j = k (theta - phi) + d (thetad - phid)``, from the twist ``theta - phi``
    and its rate."""
    return k * np.asarray(twist) + d * np.asarray(twist_rate)

