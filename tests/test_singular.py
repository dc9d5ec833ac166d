"""Singularity-robust reactionless laws and grip limits.

* Away from singularities each law equals the paper's eq. 13 (DLS and
  w-gradient with k_w = 0 exactly; w-gradient's extra motion moves neither the
  tip nor the reaction; sr-tp exactly without a reactionless axis).
* Through a constructed algorithmic singularity (the air-floating posture
  [35, -35, -35, 35] deg with the axis across the gripper, where w = 0 by
  symmetry) the paper's rates blow up and the robust laws' stay bounded, while
  all keep the reactionless constraint.
* The detachment check fires exactly when a limit is exceeded.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from reactionless import dynamics as dyn
from reactionless.control import ControlInput, TaskPriorityRNS, selection_matrix
from reactionless.experiment import ExperimentConfig, run_experiment
from reactionless.reaction import GripLimits
from reactionless.robot import preset
from reactionless.singular import DampedRNS, GradientRNS, SingularityRobustTP, damped_pinv

K = np.diag([12.0, 12.0, 12.0])


def _input(robot_name, phi_deg, axis="normal", tangent=0.0, e=(0.002, -0.001, 0.01), root_angle=math.pi / 2):
    robot = preset(robot_name)
    chain = dyn.build_chain(robot)
    data, data2 = chain.create_data(), chain.create_data()
    q = np.concatenate([[0.0, 0.0, root_angle], np.radians(phi_deg)])
    terms = dyn.compute_terms(chain, data, q, np.zeros(chain.nv))

    def evaluate(dphi):
        qe = q.copy()
        qe[3:] += dphi
        return dyn.coupling_and_jacobian(chain, data2, qe)

    x_d = terms.x_h + np.asarray(e)
    return ControlInput(terms=terms, S=selection_matrix(axis, tangent), x_d=x_d, xd_d=np.zeros(3),
                        phid=np.zeros(chain.n), evaluate=evaluate)


HEALTHY = ("planar-6dof", [-15, -105, 30, 30, -105, -15])


@pytest.mark.parametrize("axis", ["normal", "tangential"])
def test_laws_equal_the_paper_away_from_singularities(axis):
    inp = _input(*HEALTHY, axis=axis)
    paper = TaskPriorityRNS(K=K)(inp)
    s_min = np.linalg.svd(inp.terms.J_m @ paper.R_rns, compute_uv=False)[-1]
    assert s_min > DampedRNS().sigma0  # healthy: no damping
    dls = DampedRNS(K=K)(inp)
    assert dls.info["damping"] == 0.0
    np.testing.assert_allclose(dls.phid_d, paper.phid_d, rtol=0, atol=1e-12 * np.abs(paper.phid_d).max())
    grad0 = GradientRNS(K=K, k_w=0.0)(inp)
    np.testing.assert_allclose(grad0.phid_d, paper.phid_d, rtol=0, atol=1e-12 * np.abs(paper.phid_d).max())
    grad = GradientRNS(K=K)(inp)
    extra = grad.phid_d - paper.phid_d
    assert np.abs(extra).max() > 1e-6  # it does move the spare joints ...
    J_m, Hhat = inp.terms.J_m, paper.Hhat_sm
    assert np.abs(J_m @ extra).max() < 1e-9 * np.abs(J_m @ paper.phid_d).max()  # ... without moving the tip
    assert np.abs(Hhat @ extra).max() < 1e-12 * np.abs(inp.terms.H_sm).max()  # ... nor the reaction


def test_sr_tp_equals_the_paper_without_axis_and_keeps_the_constraint_with_one():
    inp = _input(*HEALTHY, axis=[])
    np.testing.assert_allclose(SingularityRobustTP(K=K)(inp).phid_d, TaskPriorityRNS(K=K)(inp).phid_d, rtol=1e-10)
    inp = _input(*HEALTHY, axis="normal")
    out = SingularityRobustTP(K=K)(inp)
    assert abs(float((out.Hhat_sm @ out.phid_d)[0])) < 1e-12 * np.abs(out.phid_d).max()


def test_w_gradient_is_the_gradient():
    inp = _input(*HEALTHY)
    law = GradientRNS(K=K)
    g = law.w_gradient(inp)
    # central differences with a larger step agree with the forward ones
    from reactionless.control import pinv_and_w, reaction_null_space

    def w_of(dphi):
        H_sm, J_m = inp.evaluate(dphi)
        R, _ = reaction_null_space(inp.S @ H_sm)
        return pinv_and_w(J_m @ R)[1]

    h = 1e-5
    central = np.array([(w_of(h * e) - w_of(-h * e)) / (2 * h) for e in np.eye(len(g))])
    np.testing.assert_allclose(g, central, rtol=1e-3, atol=1e-6 * np.abs(central).max())


def test_damped_pinv_is_exact_away_and_bounded_at_a_singularity():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 6))
    J, lam, _ = damped_pinv(A, sigma0=1e-3, lambda_max=0.05)
    assert lam == 0.0
    np.testing.assert_allclose(J, np.linalg.pinv(A), atol=1e-12)
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    s[-1] = 0.0
    A0 = (U * s) @ Vt
    J0, lam0, _ = damped_pinv(A0, sigma0=1e-3, lambda_max=0.05)
    assert lam0 == pytest.approx(0.05)
    assert np.linalg.norm(J0, 2) <= 1.0 / s[-2] + 1e-9


def test_robust_laws_stay_bounded_through_an_algorithmic_singularity():
    """Sweep joint 1 through the exact singularity of the air-floating posture."""
    sweep = np.linspace(-0.5, 0.5, 41)  # deg around 35
    peaks = {"paper": 0.0, "dls": 0.0, "sr-tp": 0.0, "w-gradient": 0.0}
    laws = {"paper": TaskPriorityRNS(K=K), "dls": DampedRNS(K=K), "sr-tp": SingularityRobustTP(K=K),
            "w-gradient": GradientRNS(K=K)}
    min_w = np.inf
    for d in sweep:
        inp = _input("air-floating", [35 + d, -35, -35, 35], axis="tangential", tangent=0.0, e=(0.0, 0.001, 0.0),
                     root_angle=-math.pi / 2)
        for name, law in laws.items():
            out = law(inp)
            peaks[name] = max(peaks[name], float(np.abs(out.phid_d).max()))
            # the reactionless constraint holds for every law, singular or not
            assert abs(float((out.Hhat_sm @ out.phid_d)[0])) <= 1e-9 * max(1.0, float(np.abs(out.phid_d).max()))
            min_w = min(min_w, out.w)
    assert min_w < 1e-6  # the sweep does cross the singularity
    assert peaks["paper"] > 100 * max(peaks["dls"], peaks["sr-tp"], peaks["w-gradient"])
    for name in ("dls", "sr-tp", "w-gradient"):
        assert peaks[name] < 1.0, (name, peaks[name])  # rad/s, for a 1 mm task error at K = 12


# ------------------------------------------------------------------ grip limits


def test_grip_limits_fire_exactly_when_exceeded():
    lim = GripLimits(tangential=1.0, pull_out=2.0, moment=0.5)
    assert lim.exceeded([1.0, -2.0, 0.5]) is None  # at the limits: still held
    assert lim.margin([1.0, -2.0, 0.5]) == pytest.approx(0.0)
    assert "tangential" in lim.exceeded([1.0 + 1e-12, 0.0, 0.0])
    assert "tangential" in lim.exceeded([-1.0 - 1e-12, 0.0, 0.0])
    assert "pull-out" in lim.exceeded([0.0, -2.0 - 1e-12, 0.0])
    assert lim.exceeded([0.0, 1e6, 0.0]) is None  # pushing into the rock never detaches
    assert "moment" in lim.exceeded([0.0, 0.0, -0.5 - 1e-12])
    assert lim.margin([0.5, -1.0, 0.0]) == pytest.approx(0.5)
    assert not GripLimits().limited
    with pytest.raises(ValueError, match="grip.limits.moment"):
        GripLimits(moment=0.0)


def test_run_detaches_at_the_first_sample_beyond_the_limit():
    """A moment limit ends the run ``detached`` at the first sample whose |M| exceeds it, identically on both engines.

    The oracle is the same swing without a limit (a limit does not change the
    motion): with the limit at a tenth of its peak |M|, the run must stop at
    the first sample of that run beyond the limit (early in the swing), log |M|
    beyond the limit there and within it at every earlier sample, and give a reason that
    names the moment, its value, the limit and the time. A limit just above
    the peak lets the run complete (margin ~1e-9); just below it detaches.
    Both engines give the same sample, reason and log.
    """
    from reactionless.config import GripConfig

    runs = {}
    for engine in ("reference", "fast"):
        base = ExperimentConfig(control_time=2.0, measure_time=2.5, target_offset=(0.01, 0.005)).with_engine(engine)
        free = run_experiment(base)
        assert free.outcome.value == "completed"
        moment = np.abs(free.series.reaction_rigid[:, 2])
        mpeak = float(moment.max())
        just_above = run_experiment(base.replace(grip=GripConfig(model="rigid", moment_limit=mpeak * (1 + 1e-9))))
        assert just_above.outcome.value == "completed" and len(just_above.series) == len(free.series)
        assert just_above.phase.info["min_grip_margin"] == pytest.approx(1 - 1 / (1 + 1e-9), abs=1e-9)
        just_below = run_experiment(base.replace(grip=GripConfig(model="rigid", moment_limit=mpeak * (1 - 1e-6))))
        assert just_below.outcome.value == "detached"
        limit = 0.1 * mpeak  # |M| rises past it within ~0.1 s, dips below it mid-swing, and rises again
        det = run_experiment(base.replace(grip=GripConfig(model="rigid", moment_limit=limit)))
        first = int(np.flatnonzero(moment > limit)[0])
        assert 0 < first < len(free.series) - 100  # well before the end
        assert det.outcome.value == "detached"
        assert len(det.series) == first + 1  # ended at exactly that sample
        M = np.abs(det.series.reaction_rigid[:, 2])
        assert M[-1] > limit and np.all(M[:-1] <= limit)
        np.testing.assert_array_equal(det.series.q, free.series.q[: first + 1])  # the same motion until then
        t = float(free.series.t[first])
        assert det.phase.reason == f"moment {M[-1]:.4g} N m beyond the grip's {limit:.4g} N m at t = {t:.3f} s"
        assert det.phase.info["min_grip_margin"] == pytest.approx(1 - M[-1] / limit, rel=1e-9)
        runs[engine] = det
    ref, fst = runs["reference"], runs["fast"]
    assert ref.phase.reason == fst.phase.reason and len(ref.series) == len(fst.series)
    for name in ("q", "v", "tau", "reaction_rigid"):
        a, b = getattr(ref.series, name), getattr(fst.series, name)
        assert np.abs(a - b).max() <= 1e-9 * np.abs(a).max(), name


def test_tangential_axis_pins_the_centre_of_mass_on_flat_ground():
    """Why no law can finish a tangential walk: zero tangential momentum fixes the COM's X.

    On flat ground every grip has the same tangent (X). Each reactionless swing
    keeps the linear momentum along X at zero, so the robot's centre of mass
    cannot move along X at all, whatever the law: a walk that must carry the
    robot 0.32 m forward cannot be completed. (On rough terrain the tangents
    differ from grip to grip, which only lets the COM creep along the normals.)
    """
    import pinocchio as pin

    from reactionless.gait import WalkConfig, walk
    from reactionless.surface import PolylineSurface

    flat = PolylineSurface.flat(0.0, x_range=(-1.0, 2.0))
    cfg = WalkConfig(cycles=1, step_time=4.0, settle_time=2.0).with_control(axis="tangential", controller="dls")
    res = walk(cfg, terrain=flat)
    s = res.series
    free = {r: dyn.build_chain(res.chains[r].robot, root=r, gripping=False) for r in ("a", "b")}
    datas = {r: free[r].create_data() for r in free}
    com_x = []
    for i in range(0, len(s), 50):
        r = "a" if s.support[i] == 0 else "b"
        com_x.append(pin.centerOfMass(free[r].model, datas[r], s.q[i])[0])
    com_x = np.array(com_x)
    tips = s.x_h[:, 0]
    assert np.ptp(tips[s.step == 0]) > 0.01  # the swinging tip did move forward
    assert np.ptp(com_x) < 2e-4  # the centre of mass did not (spring give: ~1e-5 m)
