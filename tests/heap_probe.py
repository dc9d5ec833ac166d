"""Run by tests/test_heap.py under LD_PRELOAD of a malloc counter: prints, for each case, the heap allocations of
engine.run() on the case's phase at two durations (the counter's functions come from the preloaded library)."""

from __future__ import annotations

import ctypes
import dataclasses
import json
import sys

import numpy as np

from reactionless import laws
from reactionless.bench import general_case, walk_swing_case
from reactionless.flexible import FlexibleJoints
from reactionless.reaction import SpringDamperGrip
from reactionless.sim.compiled import engine_for
from reactionless.sim.planar import PlanarModels
from reactionless.sim.planar import planar_phase as chain_phase
from test_spatial_control import _dual_arm_phase

counter = ctypes.CDLL(None)
counter.rl_count.restype = ctypes.c_ulonglong


def dual(name="paper", **changes):
    phase = _dual_arm_phase(laws.get(name).cls(K=np.full(6, 2.0)), duration=0.2)[0]
    return dataclasses.replace(phase, **changes)


def walk(grip="rigid"):
    chain, kw = walk_swing_case()
    if grip == "spring":
        kw = dict(kw, anchor=kw["q0"][:3] + np.r_[1e-4, -2e-4, 1e-3])
    return lambda d: chain_phase(PlanarModels(chain.robot), chain, duration=d, **kw)


def cases():
    for name in laws.LAWS:  # every law, on the dual arm held
        yield f"dual-arm {name}", lambda d, n=name: dual(n, duration=d)
    base = dual()
    yield "dual-arm spring", lambda d: dual(grip=SpringDamperGrip(), duration=d)
    yield "dual-arm gravity", lambda d: dual(settings=dataclasses.replace(base.settings, gravity=(0, 0, -9.81)),
                                              duration=d)
    yield "dual-arm flexible, spring", lambda d: dual(grip=SpringDamperGrip(), flexible=FlexibleJoints(),
                                                      theta0=base.phi0 + 1e-4, duration=d)
    yield "planar-6dof walk swing", walk()
    yield "planar-6dof walk swing, spring", walk("spring")
    for preset in ("quadruped-hubrobo", "air-floating"):
        yield preset, lambda d, p=preset: dataclasses.replace(general_case(p), duration=d)


def count(phase, generate):
    engine = engine_for(phase, generate=generate)
    engine.run()  # a first run: whatever is allocated once, lazily, is not counted against either length
    counter.rl_count_on(1)
    before = counter.rl_count()
    out = engine.run()
    after = counter.rl_count()
    counter.rl_count_on(0)
    return out.samples, int(after - before), bool(engine.generated)


result = {}
for label, make in cases():
    for generate in (True, False):
        runs = [count(make(d), generate) for d in (0.2, 0.4)]
        result[f"{label} ({'generated' if runs[0][2] else 'generic'})"] = [r[:2] for r in runs]
json.dump(result, sys.stdout)
