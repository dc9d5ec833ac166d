"""Exceptions raised by :mod:`reactionless`.

Every error that a user can cause (a wrong robot file, a bad configuration, an
infeasible trajectory) derives from :class:`ReactionlessError`, so the command
line can print one clear line for it and exit non-zero.
"""

from __future__ import annotations

__all__ = [
    "ReactionlessError",
    "ConfigError",
    "RobotFileError",
    "TrajectoryError",
    "SimulationError",
]


class ReactionlessError(Exception):
    """Base class of every error that bad input can cause."""


class ConfigError(ReactionlessError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class RobotFileError(ConfigError):
    """A robot description (TOML file or mapping) is invalid."""


class TrajectoryError(ReactionlessError):
    """No swing trajectory meets the required conditions."""


class SimulationError(ReactionlessError):
    """A simulation cannot be started (bad initial state, unreachable target)."""
