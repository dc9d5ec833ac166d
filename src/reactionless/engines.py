"""The engine choice, in one place: which loop runs a phase.

Two engines run every phase of the general core: ``reference``, the Python loop
(the readable specification and the test oracle,
:func:`reactionless.sim.phase.simulate_spatial_phase`), and ``fast``, the
compiled loop of the same phase (:mod:`reactionless.sim.compiled`). ``fast`` is the
default; a phase that the compiled loop does not run (a user's own law, a
trajectory other than the swing ellipse) runs on the reference loop, with the
same result, only slower, and the engine that ran is reported.

:func:`choose` is the rule; :func:`reactionless.sim.simulate` applies it. (The
planar chain's own loop, :func:`reactionless.simulation.simulate_phase`, is a
third, independent reference of the planar robots, used by the tests.)
"""

from __future__ import annotations

from .errors import ConfigError

__all__ = ["ENGINES", "DEFAULT", "check", "choose"]

#: The engines, the default first.
ENGINES: tuple[str, ...] = ("fast", "reference")
DEFAULT = ENGINES[0]


def check(engine, where: str = "engine") -> str:
    """``engine`` if it is one of :data:`ENGINES`, else a :class:`ConfigError` naming ``where``."""
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ConfigError(f"{where}: expected 'fast' or 'reference', got {engine!r}")
    return engine


def choose(engine: str, supported: bool) -> str:
    """The engine that runs: ``fast`` when it is asked for and supports the phase, else ``reference``."""
    return "fast" if check(engine) == "fast" and supported else "reference"

