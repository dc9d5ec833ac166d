"""reactionless: reactionless gaits for ground-gripping robots on asteroids.

Simulate and control planar dual-arm climbing robots that crawl by gripping
the surface, keeping chosen reaction directions on the supporting gripper at
zero with the reaction null-space (Nenchev) while a task-priority law drives
the swinging tip along an elliptical path.

The main entry points::

    from reactionless import preset, run_experiment
    result = run_experiment()            # the paper's air-floating experiment
    result.summary()["peak_reaction"]
"""

from __future__ import annotations

from .errors import ConfigError, ReactionlessError, RobotFileError, SimulationError, TrajectoryError
from .robot import Link, Robot, load_robot, preset, preset_names

__version__ = "0.1.0"

__all__ = [
    "ReactionlessError",
    "ConfigError",
    "RobotFileError",
    "TrajectoryError",
    "SimulationError",
    "Link",
    "Robot",
    "load_robot",
    "preset",
    "preset_names",
    "run_experiment",
    "ExperimentConfig",
    "__version__",
]


def __getattr__(name):  # lazy: keep `import reactionless` light
    if name in ("run_experiment", "ExperimentConfig"):
        from . import experiment

        return getattr(experiment, name)
    raise AttributeError(f"module 'reactionless' has no attribute {name!r}")
