"""The general core's simulation: one swing phase of any robot tree (:mod:`.phase`), compiled (:mod:`.compiled`)."""

from __future__ import annotations

from .. import engines

__all__ = ["simulate"]


def simulate(phase, engine: str = engines.DEFAULT):
    """Run a :class:`~reactionless.sim.phase.SpatialPhase` on ``engine``: ``(SpatialResult, engine that ran)``.

    The choice is :func:`reactionless.engines.choose`: the compiled loop when it
    is asked for and runs the phase, the Python loop otherwise.
    """
    from . import compiled
    from .phase import simulate_spatial_phase

    used = engines.choose(engine, compiled.supports(phase))
    return (compiled.simulate_compiled(phase) if used == "fast" else simulate_spatial_phase(phase)), used
