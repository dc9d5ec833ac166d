"""The engines a planar phase runs on, for the tests (not a test module).

``reference``: the planar chain's own loop (:func:`reactionless.simulation.simulate_phase`,
checked against MuJoCo); ``fast``: the general core's compiled loop on the robot's tree
(:func:`reactionless.sim.planar.simulate_planar`), in the chain's coordinates. A test
parametrised over :data:`ENGINES` checks the physics on both, not only their agreement.
"""

from __future__ import annotations

import pytest

from reactionless.sim.planar import PlanarModels, simulate_planar
from reactionless.simulation import simulate_phase


def built() -> bool:
    """Whether the compiled engine is importable."""
    try:
        from reactionless import _engine  # noqa: F401
    except ImportError:
        return False
    return True


needs_engine = pytest.mark.skipif(not built(), reason="compiled engine not built")
ENGINES = ("reference", pytest.param("fast", marks=needs_engine))


_MODELS: dict[int, tuple[object, PlanarModels]] = {}


def _models(robot) -> PlanarModels:
    """The robot's trees, built once per robot object (robots need not be hashable)."""
    if id(robot) not in _MODELS:
        _MODELS[id(robot)] = (robot, PlanarModels(robot))  # the robot is kept alive, so its id stays its own
    return _MODELS[id(robot)][1]


def planar_run(chain, engine: str, **kw):
    """One phase of ``chain`` (the arguments of ``simulate_phase``) on ``engine``; "fast" must run compiled.

    ``reference`` runs the planar chain's loop; any other name goes to the general core, which
    checks it (and quietly runs on its Python loop what the compiled one cannot take: asserted not
    to happen here).
    """
    if engine == "reference":
        return simulate_phase(chain, **kw)
    res, used = simulate_planar(_models(chain.robot), chain, engine=engine, **kw)
    assert used == engine
    return res
