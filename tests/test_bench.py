"""``reactionless bench``: MuJoCo's bare RK4 step timed beside the compiled engine, when MuJoCo is installed.

Tiny runs only (a few steps, one repeat): nothing here is a timing, and nothing asserts on speed.
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest
from planar_engines import needs_engine

from reactionless import bench

TINY = dict(repeats=1, studies=False, swing_s=0.02, mujoco_steps=5)


@needs_engine
def test_bench_times_mujoco_rk4_beside_fast():
    """With MuJoCo: ``us_per_step["mujoco_rk4"]`` (one sample a repeat) and ``ratios["fast_over_mujoco_rk4"]``."""
    pytest.importorskip("mujoco")
    lines: list[str] = []
    res = bench.run_bench(log=lines.append, **TINY)
    us = res["us_per_step"]
    assert set(us) == {"reference", "fast", "generated", "floor", "floor_generated", "mujoco_rk4"}
    assert math.isfinite(us["mujoco_rk4"]) and us["mujoco_rk4"] > 0
    assert res["ratios"]["generated_over_mujoco_rk4"] == pytest.approx(us["generated"] / us["mujoco_rk4"])
    assert res["ratios"]["fast_over_generated"] == pytest.approx(us["fast"] / us["generated"])
    assert len(res["samples_us_per_step"]["mujoco_rk4"]) == TINY["repeats"]
    assert res["ratios"]["fast_over_mujoco_rk4"] == pytest.approx(us["fast"] / us["mujoco_rk4"])
    assert any("mujoco_rk4" in line for line in lines)
    assert not any("not installed" in line for line in lines)


def test_mujoco_rk4_timer_steps_the_chain():
    """The timer's model is the walk's chain (9 dofs, 6 motors, RK4 at 1 ms, the grip's spring-damper on the root)."""
    mujoco = pytest.importorskip("mujoco")
    from reactionless.mjcf import mjcf

    chain, kwargs = bench.walk_swing_case()
    timer, missing = bench.mujoco_rk4_timer(chain, kwargs["q0"], kwargs["grip"], steps=3)
    assert missing is None and timer() > 0
    grip = kwargs["grip"]
    m = mujoco.MjModel.from_xml_string(mjcf(chain.robot, chain.root, kp=grip.kp, kc=grip.kc, anchor=kwargs["q0"][:3]))
    assert (m.nv, m.nu, m.opt.timestep, m.opt.integrator) == (9, 6, 1e-3, mujoco.mjtIntegrator.mjINT_RK4)
    assert list(m.jnt_stiffness[:3]) == list(grip.kp * np.ones(3))


@needs_engine
def test_bench_without_mujoco_says_so_and_omits_the_key(monkeypatch):
    """MuJoCo's import made to fail: one line says so; no ``mujoco_rk4`` key, no ratio; the rest as usual."""
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    lines: list[str] = []
    res = bench.run_bench(log=lines.append, **TINY)
    assert set(res["us_per_step"]) == {"reference", "fast", "generated", "floor", "floor_generated"}
    # the generated floor: the same calls as the floor, on the generated library, with its ratio and one line
    assert res["us_per_step"]["floor_generated"] > 0.0
    assert res["ratios"]["floor_over_floor_generated"] == pytest.approx(
        res["us_per_step"]["floor"] / res["us_per_step"]["floor_generated"])
    assert sum(re.search(r" generated floor: [0-9.]+ us/step .*at most [0-9.]+x from the dynamics alone", line)
               is not None for line in lines) == 1
    assert "fast_over_mujoco_rk4" not in res["ratios"] and "generated_over_mujoco_rk4" not in res["ratios"]
    # building each engine for the phase is timed apart from its steps, and reported
    assert set(res["engine_build_ms"]) == {"fast", "generated"} and min(res["engine_build_ms"].values()) > 0.0
    assert sum(re.search(r" generated: [0-9.]+ us/step .*building the engine [0-9.]+ ms, apart", line) is not None
               for line in lines) == 1
    notices = [line for line in lines if "MuJoCo is not installed" in line]
    assert len(notices) == 1


@needs_engine
def test_bench_without_generated_dynamics_says_so_and_omits_the_column(monkeypatch):
    monkeypatch.setenv("REACTIONLESS_GENERATED", "0")
    lines: list[str] = []
    res = bench.run_bench(log=lines.append, **TINY)
    assert "generated" not in res["us_per_step"] and "fast_over_generated" not in res["ratios"]
    assert "floor_generated" not in res["us_per_step"] and "floor_over_floor_generated" not in res["ratios"]
    assert not any("generated floor" in line for line in lines)
    assert set(res["engine_build_ms"]) == {"fast"}
    assert sum("generated: not available" in line for line in lines) == 1


@needs_engine
def test_generated_floor_needs_the_generated_engine(monkeypatch):
    """The generated floor times the engine's own generated library: an engine on the generic algorithms has none,
    and says so instead of timing something else."""
    from reactionless.sim.compiled import engine_for
    from reactionless.sim.planar import PlanarModels, planar_phase

    chain, kwargs = bench.walk_swing_case()
    phase = planar_phase(PlanarModels(chain.robot), chain, duration=0.01, **kwargs)
    assert engine_for(phase).generated_floor_us(2) > 0.0
    with pytest.raises(ValueError, match="runs without generated dynamics"):
        engine_for(phase, generate=False).generated_floor_us(2)


def test_bench_runs_both_studies_on_one_cluster_started_apart(monkeypatch):
    """The two studies share one cluster (as ``reactionless paper``), whose start is timed apart from them."""
    from reactionless import study

    from contextlib import contextmanager

    events: list = []

    class Result:
        def outcomes(self):
            return {"completed": 1}

    @contextmanager
    def cluster(workers=None, scheduler=None):
        events.append(("start", workers))
        yield "tcp://fake:8786"
        events.append(("close",))

    def run_study(config, *, runs, seed, workers, scheduler, progress):
        events.append(("study", config.control.axis, runs, scheduler))
        return Result()

    monkeypatch.setattr(study, "shared_cluster", cluster)
    monkeypatch.setattr(study, "run_study", run_study)
    monkeypatch.setattr(bench, "_time_phase", lambda *a, **k: {})
    monkeypatch.setattr(bench, "mujoco_rk4_timer", lambda *a, **k: (None, "test"))
    lines: list[str] = []
    res = bench.run_bench(log=lines.append, runs=2, workers=2, repeats=1, swing_s=0.02)
    assert events == [("start", 2), ("study", "tangential", 2, "tcp://fake:8786"),
                      ("study", "normal", 2, "tcp://fake:8786"), ("close",)]
    assert set(res["montecarlo_s"]) == {"tangential", "normal"} and res["cluster_start_s"] >= 0.0
    assert res["montecarlo_outcomes"]["normal"] == {"completed": 1}
    assert sum("cluster started in" in line for line in lines) == 1
