"""The compiled engine against the reference engine, number for number, on the planar scenarios.

The planar scenarios run on the general core (:mod:`reactionless.sim.planar`),
so both engines here are its own: the Python loop (``reference``) and the
compiled loop (``fast``, ``cpp/spatial.cpp``).
On a terrain walk (2 cycles, 4 steps at the default step and settle times;
the experiment's full runs are compared in test_experiment.py, which has
them), every logged time series of the fast engine equals the reference's to
1e-9 relative (to each signal's largest magnitude), and the outcomes and
reasons are identical. Also: selection rules (a Python controller runs on the
reference engine), and that the fast engine is deterministic.
"""

from __future__ import annotations

import numpy as np
import pytest
from planar_engines import needs_engine

from reactionless.control import ControlOutput, TaskPriorityRNS
from reactionless.experiment import ExperimentConfig, run_experiment
from reactionless.gait import WalkConfig, walk

pytestmark = needs_engine

FIELDS = ("t", "q", "v", "tau", "phid_d", "reaction_rigid", "reaction_spring", "reaction_axis", "x_h", "x_d",
          "p_base", "u", "v_m", "w", "support", "step")


# reaction_axis is the rigid-grip reaction along the reactionless axis: what is
# left after a cancellation (~1e-8 N of ~0.1 N), so its rounding is judged
# against the reaction it is a component of.
SCALE_OF = {"reaction_axis": "reaction_rigid"}


def assert_series_equal(ref, fst, rtol=1e-9):
    assert len(ref) == len(fst)
    for name in FIELDS:
        a, b = getattr(ref, name), getattr(fst, name)
        assert a.shape == b.shape, name
        ref_scale = getattr(ref, SCALE_OF.get(name, name))
        scale = max(float(np.max(np.abs(ref_scale))), 1e-300) if a.size else 1.0
        err = float(np.max(np.abs(a - b))) / scale if a.size else 0.0
        assert err <= rtol, f"{name}: relative difference {err:.3g} > {rtol}"


@pytest.mark.parametrize("grip", ["spring"])
def test_experiment_spring_grip_fast_equals_reference(grip):
    from reactionless.config import GripConfig

    cfg = ExperimentConfig(control_time=3.0, measure_time=3.5, target_offset=(0.02, 0.01), grip=GripConfig(model=grip))
    ref = run_experiment(cfg.with_engine("reference"))
    fst = run_experiment(cfg.with_engine("fast"))
    assert_series_equal(ref.series, fst.series)


@pytest.mark.slow
def test_full_walk_fast_equals_reference():
    """Two cycles of the default walk at its own step and settle times (four steps, the support swapped
    three times, each way): the engines agree over 40 s of walking. The 8-cycle default walk took 6 minutes
    on the reference loop here, a quarter of the suite's time, and repeats these same kinds of step."""
    cfg = WalkConfig(cycles=2).with_control(axis="normal")
    ref = walk(cfg.with_engine("reference"), seed=0, run=0)
    fst = walk(cfg.with_engine("fast"), seed=0, run=0)
    assert ref.outcome == fst.outcome and ref.reason == fst.reason
    assert len(ref.steps) == len(fst.steps) == 4
    assert_series_equal(ref.series, fst.series)


@pytest.mark.parametrize("controller", ["dls", "sr-tp", "w-gradient"])
def test_singularity_robust_laws_fast_equal_reference(controller):
    cfg = WalkConfig(cycles=1, step_time=2.0, settle_time=0.5).with_control(axis="tangential", controller=controller)
    ref = walk(cfg.with_engine("reference"), seed=0, run=0)
    fst = walk(cfg.with_engine("fast"), seed=0, run=0)
    assert ref.outcome == fst.outcome and ref.reason == fst.reason
    # w-gradient differentiates w by forward differences (h = 1e-6 rad): the
    # subtraction multiplies rounding (1e-16) by 1/h, so the engines agree to
    # ~1e-8 there; the other laws to rounding.
    assert_series_equal(ref.series, fst.series, rtol=1e-6 if controller == "w-gradient" else 1e-9)


def test_divergence_and_detachment_match():
    from reactionless.config import GripConfig, SimulationConfig

    cfg = WalkConfig(cycles=1, step_time=2.0, settle_time=0.5, grip=GripConfig(model="spring", tangential_limit=0.01))
    cfg = cfg.with_control(axis="normal")
    ref = walk(cfg.with_engine("reference"), seed=0, run=1)
    fst = walk(cfg.with_engine("fast"), seed=0, run=1)
    assert ref.outcome.value == fst.outcome.value == "detached"
    assert ref.reason == fst.reason
    assert_series_equal(ref.series, fst.series)
    cfg = WalkConfig(cycles=1, step_time=2.0, simulation=SimulationConfig(max_joint_rate=0.05))
    ref = walk(cfg.with_engine("reference"), seed=0, run=1)
    fst = walk(cfg.with_engine("fast"), seed=0, run=1)
    assert ref.outcome.value == fst.outcome.value == "diverged"
    assert ref.reason == fst.reason


class MyLaw(TaskPriorityRNS):
    """A user's law in Python: a subclass, so it must run on the reference engine."""

    def __call__(self, inp):
        out = super().__call__(inp)
        return ControlOutput(phid_d=0.5 * out.phid_d, Hhat_sm=out.Hhat_sm, R_rns=out.R_rns, Hhat_pinv=out.Hhat_pinv,
                             u=out.u, v_m=out.v_m, w=out.w)


def test_python_controller_runs_on_reference():
    """A Python subclass of a built-in law runs its own ``__call__`` on the reference engine, even if 'fast' is asked.

    ``MyLaw`` halves the paper law's command. Run with ``engine="fast"``, its
    ``__call__`` is called once per sample, at the sample times; the whole log
    is bit for bit the reference engine's run of it; the logged command is half
    of what the built-in law, called here on the logged state, gives; and the
    built-in law's own (compiled) run commands about twice as much and moves
    further. Had the compiled engine taken the subclass as the built-in law it
    derives from, none of this would hold.
    """
    import math

    from reactionless import dynamics as dyn
    from reactionless.control import ComputedTorqueServo, ControlInput, selection_matrix
    from reactionless.reaction import RigidGrip
    from reactionless.sim import compiled
    from reactionless.sim.planar import PlanarModels, planar_phase, simulate_planar
    from reactionless.simulation import SimSettings

    calls = []

    class CountingLaw(MyLaw):
        def __call__(self, inp):
            calls.append(inp.t)
            return super().__call__(inp)

    exp = run_experiment(ExperimentConfig(control_time=2.0, measure_time=2.0, target_offset=(0.01, 0.005)))
    chain = dyn.build_chain(exp.robot)
    q0 = exp.series.q[0]
    K = np.diag([2.0, 2.0, 2.0])

    models = PlanarModels(exp.robot)

    def kwargs(law):
        return dict(q0=q0, v0=np.zeros(chain.nv), trajectory=exp.trajectory, controller=law,
                    servo=ComputedTorqueServo(), grip=RigidGrip(), axis="tangential",
                    tangent_angle=math.radians(90.0), duration=0.2, settings=SimSettings())

    def run(law, engine):
        res, used = simulate_planar(models, chain, engine=engine, **kwargs(law))
        assert used == ("fast" if engine == "fast" and type(law) is TaskPriorityRNS else "reference")
        return res

    assert compiled.supports(planar_phase(models, chain, **kwargs(TaskPriorityRNS(K=K))))
    assert not compiled.supports(planar_phase(models, chain, **kwargs(MyLaw(K=K))))

    mine = run(CountingLaw(K=K), "fast")
    assert len(mine.series) == 201
    np.testing.assert_array_equal(calls, mine.series.t)  # its own __call__, once per sample
    calls.clear()
    mine_ref = run(CountingLaw(K=K), "reference")
    assert len(calls) == 201
    for name in FIELDS:
        assert np.array_equal(getattr(mine.series, name), getattr(mine_ref.series, name)), name
    # the logged command is half the built-in law's at the logged state (the law called here directly)
    data = chain.create_data()
    S = selection_matrix("tangential", math.radians(90.0))
    for k in (20, 100, 200):
        q, v, t = mine.series.q[k], mine.series.v[k], float(mine.series.t[k])
        inp = ControlInput(terms=dyn.compute_terms(chain, data, q, v), S=S, x_d=exp.trajectory.desired(t),
                           xd_d=exp.trajectory.desired_velocity(t), phid=v[3:], t=t)
        full = TaskPriorityRNS(K=K)(inp).phid_d
        assert np.abs(full).max() > 1e-3
        np.testing.assert_allclose(mine.series.phid_d[k], 0.5 * full, rtol=1e-12, atol=1e-14)
    # the built-in law itself (compiled) commands about twice as much, and the runs part ways
    builtin = run(TaskPriorityRNS(K=K), "fast")
    ratio = np.abs(builtin.series.phid_d[100]).max() / np.abs(mine.series.phid_d[100]).max()
    assert 1.5 < ratio < 2.5
    assert np.abs(mine.series.q[-1, 3:] - q0[3:]).max() < 0.75 * np.abs(builtin.series.q[-1, 3:] - q0[3:]).max()


def test_fast_is_deterministic():
    cfg = ExperimentConfig(control_time=2.0, measure_time=2.0, target_offset=(0.01, 0.005))
    a = run_experiment(cfg).series
    b = run_experiment(cfg).series
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
