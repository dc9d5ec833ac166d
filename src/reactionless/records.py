"""The records of a run: how it ended (:class:`Outcome`), its samples, its result.

One module for them, so that the loops (:mod:`reactionless.simulation`,
:mod:`reactionless.sim.phase`) and the compiled engine
(:mod:`reactionless.sim.compiled`) share the records
without importing each other. Planar runs log :class:`TimeSeries` (one row per
sample, the planar chain's coordinates); runs on the general core log
:class:`SpatialSeries` (canonical joint order, 3-D quantities).

Names: ``v`` is a velocity (Pinocchio's convention); the manipulability
measures are ``u``, ``v_m``, ``w`` (the paper's u, v, w); ``support`` is the
index of the supporting gripper in a series, ``root`` the gripper a model is
rooted at.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from .dynamics import NX

__all__ = ["Outcome", "TimeSeries", "PhaseResult", "SpatialSeries", "SpatialResult"]


def write_summary(out_dir, summary: dict):
    """``out_dir/summary.json`` (the folder made if needed): a run's summary, indented JSON; returns the folder."""
    import json
    from pathlib import Path

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return out


class Outcome(str, enum.Enum):
    """How a run ended."""

    COMPLETED = "completed"
    DIVERGED = "diverged"
    TARGET_NOT_REACHED = "target_not_reached"
    DETACHED = "detached"
    INFEASIBLE = "infeasible"  # the law could give no command (an infeasible QP, a failed solver)


@dataclass
class TimeSeries:
    """Sampled signals of one phase (or of a whole walk, concatenated).

    All arrays have the sample count ``N`` as first dimension. World
    quantities are in world components; reactions in the surface frame
    (tangential, normal, moment). ``F_spring`` is all zeros with a rigid grip.
    """

    t: np.ndarray
    q: np.ndarray  # (N, 3 + n): x_s (x, y, theta) then phi
    v: np.ndarray  # (N, 3 + n)
    tau: np.ndarray  # (N, n)
    phid_d: np.ndarray  # (N, n)
    reaction_rigid: np.ndarray  # (N, 3) rigid-grip reaction, surface frame
    reaction_spring: np.ndarray  # (N, 3) spring-damper force, surface frame
    reaction_axis: np.ndarray  # (N,) rigid-grip reaction along the reactionless direction(s) (norm)
    x_h: np.ndarray  # (N, 3)
    x_d: np.ndarray  # (N, 3)
    p_base: np.ndarray  # (N, 2) centre of the base
    u: np.ndarray
    v_m: np.ndarray
    w: np.ndarray
    support: np.ndarray  # (N,) the supporting gripper: 0 while arm a supports, 1 while arm b
    step: np.ndarray  # (N,) step index

    def __len__(self) -> int:
        return len(self.t)

    @classmethod
    def empty(cls, N: int, n: int) -> "TimeSeries":
        z = lambda *shape: np.zeros(shape)  # noqa: E731
        return cls(
            t=z(N), q=z(N, NX + n), v=z(N, NX + n), tau=z(N, n), phid_d=z(N, n), reaction_rigid=z(N, 3),
            reaction_spring=z(N, 3), reaction_axis=z(N), x_h=z(N, 3), x_d=z(N, 3), p_base=z(N, 2), u=z(N), v_m=z(N), w=z(N),
            support=np.zeros(N, dtype=int), step=np.zeros(N, dtype=int),
        )

    def truncated(self, N: int) -> "TimeSeries":
        return TimeSeries(**{k: getattr(self, k)[:N].copy() for k in self.__dataclass_fields__})

    @classmethod
    def concatenate(cls, parts: list["TimeSeries"]) -> "TimeSeries":
        return cls(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in cls.__dataclass_fields__})

    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns, in the order of ``timeseries.csv``."""
        n = self.tau.shape[1]
        cols: dict[str, np.ndarray] = {"t": self.t, "step": self.step, "support": self.support}
        for i, name in enumerate(("xs_x", "xs_y", "xs_theta")):
            cols[name] = self.q[:, i]
        for j in range(n):
            cols[f"phi_{j + 1}"] = self.q[:, NX + j]
        for j in range(n):
            cols[f"phid_{j + 1}"] = self.v[:, NX + j]
        for j in range(n):
            cols[f"phid_d_{j + 1}"] = self.phid_d[:, j]
        for j in range(n):
            cols[f"tau_{j + 1}"] = self.tau[:, j]
        for i, name in enumerate(("tangential", "normal", "moment")):
            cols[f"reaction_{name}"] = self.reaction_rigid[:, i]
        for i, name in enumerate(("tangential", "normal", "moment")):
            cols[f"spring_{name}"] = self.reaction_spring[:, i]
        cols["reaction_axis"] = self.reaction_axis
        for i, name in enumerate(("x", "y", "gamma")):
            cols[f"tip_{name}"] = self.x_h[:, i]
        for i, name in enumerate(("x", "y", "gamma")):
            cols[f"des_{name}"] = self.x_d[:, i]
        cols["base_x"], cols["base_y"] = self.p_base[:, 0], self.p_base[:, 1]
        cols["u"], cols["v"], cols["w"] = self.u, self.v_m, self.w
        return cols

    def write_csv(self, path, *, every: int = 1) -> None:
        """Write one row per sample, with a header (see :meth:`columns`).

        ``every``: write every ``every``-th sample only (rows 0, N, 2N, ...; the first is always kept).
        """
        cols = {k: np.asarray(c, dtype=float)[::every] for k, c in self.columns().items()}
        data = np.column_stack(list(cols.values())) if len(self) else np.zeros((0, len(cols)))
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


@dataclass
class PhaseResult:
    """Result of :func:`simulate_phase`.

    ``outcome`` and ``reason`` say how it ended; ``q``, ``v`` the final state
    (full coordinates of ``chain``, also for a rigid grip); ``series`` the log.
    """

    outcome: Outcome
    reason: str
    series: TimeSeries
    q: np.ndarray
    v: np.ndarray
    t_end: float
    reached: bool = False
    info: dict = field(default_factory=dict)


@dataclass
class SpatialSeries:
    """Samples of a spatial phase (one row per sample; canonical joint order)."""

    t: np.ndarray
    phi: np.ndarray
    phid: np.ndarray
    tau: np.ndarray
    phid_d: np.ndarray
    x_s: np.ndarray  # (N, nx) the supporting gripper's root coordinates
    xd_s: np.ndarray  # (N, nx) and their rates
    reaction: np.ndarray  # (N, nx) rigid-grip reaction, surface components
    reaction_spring: np.ndarray  # (N, nx) the spring-damper's force (zero for a rigid grip), surface components
    reaction_world: np.ndarray  # (N, 6) the same as a world wrench at the grip point (force, moment)
    reaction_axis: np.ndarray  # (N,) |S F|: the reactionless components
    tip_position: np.ndarray  # (N, 3)
    tip_rotation: np.ndarray  # (N, 3, 3)
    desired_position: np.ndarray
    desired_rotation: np.ndarray
    u: np.ndarray
    v_m: np.ndarray
    w: np.ndarray
    theta: np.ndarray  # (N, n) the motors' angles (reactionless.flexible); the joints' own with rigid joints
    thetad: np.ndarray  # (N, n) and their rates

    @classmethod
    def empty(cls, N: int, n: int, nx: int) -> "SpatialSeries":
        z = np.zeros
        return cls(t=z(N), phi=z((N, n)), phid=z((N, n)), tau=z((N, n)), phid_d=z((N, n)), x_s=z((N, nx)),
                   xd_s=z((N, nx)), reaction=z((N, nx)), reaction_spring=z((N, nx)),
                   reaction_world=z((N, 6)), reaction_axis=z(N), tip_position=z((N, 3)), tip_rotation=z((N, 3, 3)),
                   desired_position=z((N, 3)), desired_rotation=z((N, 3, 3)), u=z(N), v_m=z(N), w=z(N),
                   theta=z((N, n)), thetad=z((N, n)))

    def truncated(self, N: int) -> "SpatialSeries":
        return SpatialSeries(**{k: v[:N].copy() for k, v in self.__dict__.items()})

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class SpatialResult:
    """Result of a phase on the general core: how it ended, its log, and whether the tip reached its target.

    ``info["min_grip_margin"]``: the smallest grip-limit margin over the phase
    (None without grip limits).
    """

    outcome: Outcome
    reason: str
    series: SpatialSeries
    t_end: float
    reached: bool = False
    info: dict = field(default_factory=dict)
