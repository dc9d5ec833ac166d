"""The spring grip's step: RK4's stability on the grip's modes is checked before a run, by both loops.

A gripper held on the spring-damper (eq. 24) with its real inertia instead of the paper's virtual one
(1000 kg, 1e9 kg m^2) has a mode far faster than the default step can integrate; the run used to end in a
divergence of the joints that did not say why. The checks here compare with what is independent of
:func:`reactionless.sim.phase.check_spring_step`: RK4's own step on ``y' = lambda y`` and its known
stability limits, the eigenvalues of the whole linearised plant, and runs of the engine on either side of
the step the message names.
"""

from __future__ import annotations

import dataclasses
import re
from importlib import resources

import numpy as np
import pytest

from reactionless.config import FlexibleConfig, GripConfig, build_runtime
from reactionless.errors import ConfigError
from reactionless.experiment import experiment_phase, load_experiment_config, plan_experiment
from reactionless.model import rooted as R
from reactionless.reaction import RigidGrip
from reactionless.sim import simulate
from reactionless.sim import compiled as sim_compiled
from reactionless.sim import phase as sim_phase
from reactionless.sim.phase import check_spring_step, motor_state, rk4_gain, spring_modes, spring_gains
from reactionless.simulation import rk4_step
from planar_engines import needs_engine
from test_cli_fuzz import assert_clean_failure, call

#: RK4's stability limits on the negative real axis and on the imaginary one (|R| = 1 there)
RK4_REAL_LIMIT = 2.785293563405282
RK4_IMAG_LIMIT = 2.0 * np.sqrt(2.0)


def _light_robot(tmp_path):
    """The air-floating robot with its supporting gripper's own inertia as its gripping one."""
    text = (resources.files("reactionless") / "presets" / "air-floating.toml").read_text()
    text = text.replace("mass = 1000.0\ninertia = 1.0e9", "mass = 0.350\ninertia = 0.00085437")
    assert "mass = 0.350\ninertia = 0.00085437\n\n[base]" in text
    path = tmp_path / "light.toml"
    path.write_text(text)
    return path


def _phase(robot="air-floating", **grip):
    cfg = load_experiment_config(None, robot=str(robot), grip=GripConfig(model="spring", **grip))
    rb, chain, q0, _, _, _, traj = plan_experiment(cfg)
    return experiment_phase(cfg, rb, q0, traj, build_runtime(cfg), chain)


def _with_dt(phase, dt, duration):
    return dataclasses.replace(phase, settings=dataclasses.replace(phase.settings, dt=dt), duration=duration)


@pytest.mark.parametrize("z", [-0.5, -2.0, -2.7, -3.0, 0.3j, -0.4 + 1.9j, -1.0 - 2.5j, 2.9j])
def test_rk4_gain_is_the_amplification_of_one_rk4_step(z):
    lam, h = z / 1e-3, 1e-3
    y1 = rk4_step(lambda y: lam * y, np.array([1.0 + 0.0j]), h)
    assert rk4_gain(z) == pytest.approx(abs(y1[0]), rel=1e-13)


def test_rk4_gain_is_one_at_rk4s_stability_limits():
    assert rk4_gain(-RK4_REAL_LIMIT) == pytest.approx(1.0, abs=1e-12)
    assert rk4_gain(1j * RK4_IMAG_LIMIT) == pytest.approx(1.0, abs=1e-12)
    assert rk4_gain(-0.99 * RK4_REAL_LIMIT) < 1.0 < rk4_gain(-1.01 * RK4_REAL_LIMIT)


def test_rk4s_region_holds_the_left_half_disc_of_radius_2_6():
    # what the check's first, cheap bound relies on; at 2.65 the boundary is crossed
    angle = np.linspace(0.5 * np.pi, 1.5 * np.pi, 2001)
    disc = np.linspace(0.0, 2.6, 261)[:, None] * np.exp(1j * angle)[None, :]
    assert rk4_gain(disc).max() <= 1.0 + 1e-12
    assert rk4_gain(2.65 * np.exp(1j * angle)).max() > 1.0


def test_spring_modes_are_the_whole_linearised_plants(tmp_path):
    # the root's modes with the joints free, from the Schur reduction (H^-1)_ss, against the eigenvalues of the
    # whole tree's linearisation H qdd = -K q - C qd (K, C on the root's rows only): the joints add zeros
    phase = _phase(_light_robot(tmp_path), kp=4000.0, kc=700.0)  # k_p and k_c apart, each in its place
    m = phase.model
    nx, nv = m.nx, m.nv
    H = R.compute_terms(m, m.create_data(), np.concatenate([phase.x_s, phase.phi0]), np.zeros(nv), phase.tip).H
    kp, kc = spring_gains(phase.grip, nx)
    K, C = np.zeros((nv, nv)), np.zeros((nv, nv))
    K[:nx, :nx], C[:nx, :nx] = np.diag(kp), np.diag(kc)
    Z = np.block([[np.zeros((nv, nv)), np.eye(nv)], [-np.linalg.solve(H, K), -np.linalg.solve(H, C)]])
    full = np.linalg.eigvals(Z)
    full = full[np.argsort(-np.abs(full))]
    got = spring_modes(phase)
    assert len(got) == 2 * nx
    # the free joints' double zeros, to round-off (a double root moves by sqrt(eps |Z|), about 2e-5 here)
    assert np.abs(full[2 * nx:]).max() < 1e-3 < np.abs(got).min()
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(full[:2 * nx]), rtol=1e-6)
    # the light gripper on the damper: a mode far beyond RK4's reach at the default step
    assert np.abs(got).max() * phase.settings.dt > 50.0


def _named_limit(message: str) -> float:
    found = re.search(r"at most ([0-9.e+-]+) s", message)
    assert found, message
    return float(found.group(1))


@needs_engine
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_light_gripper_on_the_spring_grip_is_refused_with_the_step_it_needs(tmp_path, engine):
    phase = _phase(_light_robot(tmp_path))
    with pytest.raises(ConfigError, match=r"simulation\.dt: the spring grip's fastest mode .* RK4 unstable at "
                                          r"dt = 0\.001 s; it needs a step of at most") as err:
        simulate(phase, engine)
    h_max = _named_limit(str(err.value))
    # the limit is RK4's on the fastest mode: on its real axis, 2.785 / |lambda|
    lam = np.abs(spring_modes(phase)).max()
    assert h_max == pytest.approx(RK4_REAL_LIMIT / lam, rel=5e-3)  # the message's three digits
    # below the limit the check passes, just above it not, and the default step cut into enough substeps passes
    check_spring_step(_with_dt(phase, 0.9 * h_max, 0.001))
    with pytest.raises(ConfigError, match="simulation.dt"):
        check_spring_step(_with_dt(phase, 1.05 * h_max, 0.001))
    n = int(np.ceil(phase.settings.dt / h_max)) + 1
    check_spring_step(phase, substeps=n)
    with pytest.raises(ConfigError, match=f"dt = 0.001 s / {n // 2} substeps"):
        check_spring_step(phase, substeps=n // 2)
    # a rigid grip has no such mode
    check_spring_step(dataclasses.replace(phase, grip=RigidGrip()))


@needs_engine
def test_the_step_the_check_names_is_where_the_engine_stops_being_stable(tmp_path, monkeypatch):
    # the check bypassed: the engine's own runs either side of the limit it names
    phase = _phase(_light_robot(tmp_path))
    with pytest.raises(ConfigError) as err:
        check_spring_step(phase)
    h_max = _named_limit(str(err.value))
    monkeypatch.setattr(sim_compiled, "check_spring_step", lambda *a, **k: None)
    inside, _ = simulate(_with_dt(phase, 0.9 * h_max, 5000 * 0.9 * h_max), "fast")
    assert inside.outcome.value == "completed"
    assert np.abs(inside.series.xd_s).max() < 1e-4  # the swing's own slow motion of the root
    beyond, _ = simulate(_with_dt(phase, 1.3 * h_max, 5000 * 1.3 * h_max), "fast")
    assert beyond.outcome.value == "diverged"


def test_the_presets_spring_grips_are_deep_inside_rk4s_region():
    # the paper's virtual gripping inertia keeps the grip's modes slow: |lambda| dt about 2e-3 (the experiment on
    # air-floating, a walk's swing on planar-6dof)
    from reactionless.bench import walk_swing_case
    from reactionless.sim.planar import PlanarModels, planar_phase

    chain, kw = walk_swing_case()
    swing = planar_phase(PlanarModels(chain.robot), chain, duration=1.0, **kw)
    assert swing.grip.name == "spring"
    for phase in (_phase("air-floating"), swing):
        check_spring_step(phase)
        assert np.abs(spring_modes(phase)).max() * phase.settings.dt < 0.01


def test_flexible_joints_on_the_spring_grip_count_their_steps_with_the_root_free(tmp_path):
    # on the spring grip the joints' springs see, within a step, the links with the root free (H*, eq. 3);
    # a soft damper keeps the grip's own modes slow, and a stiffness is sought where the two counts differ
    base = _phase(_light_robot(tmp_path), kp=1.0, kc=0.1)
    m = base.model
    T = R.compute_terms(m, m.create_data(), np.concatenate([base.x_s, base.phi0]), np.zeros(m.nv), base.tip)
    dt = base.settings.dt
    flex = FlexibleConfig(enabled=True, damping=0.0).joints()
    for k in np.geomspace(100.0, 20000.0, 60):
        joints = dataclasses.replace(flex, stiffness=float(k))
        if joints.steps(dt, T.H_star()) != joints.steps(dt, T.H_m):
            break
    else:
        pytest.fail("no stiffness found where the root's freedom changes the count")
    phase = dataclasses.replace(base, flexible=joints)
    assert motor_state(phase)[5] == joints.steps(dt, T.H_star()) > joints.steps(dt, T.H_m)
    # held rigidly, the root does not move: the links' own H_m
    rigid = dataclasses.replace(phase, grip=RigidGrip())
    assert motor_state(rigid)[5] == joints.steps(dt, T.H_m)


def test_the_cli_refuses_a_light_gripper_on_the_spring_grip_in_one_line(tmp_path):
    config = tmp_path / "light-spring.toml"
    config.write_text(f'robot = "{_light_robot(tmp_path)}"\n[grip]\nmodel = "spring"\n')
    out = tmp_path / "out"
    code, stdout, err = call(["experiment", "--config", str(config), "--out", str(out), "--no-figures"])
    assert_clean_failure(code, err, "experiment")
    assert "simulation.dt" in err and "at most" in err
    assert not out.exists() or not any(out.iterdir())


def test_the_python_loop_and_the_engine_check_the_same_phase(monkeypatch, tmp_path):
    # one gate, called by both loops with the plant's step
    seen = []
    monkeypatch.setattr(sim_phase, "check_spring_step", lambda phase, substeps=1: seen.append(("ref", substeps)))
    monkeypatch.setattr(sim_compiled, "check_spring_step", lambda phase, substeps=1: seen.append(("fast", substeps)))
    rigid_joints = _with_dt(_phase(), 1e-3, 0.002)
    flexible = dataclasses.replace(rigid_joints, flexible=FlexibleConfig(enabled=True).joints())
    n = motor_state(flexible)[5]
    assert n > 1  # the plant's step is dt / n
    engines = ["reference"] + (["fast"] if sim_compiled._engine_module() is not None else [])
    for engine in engines:
        simulate(rigid_joints, engine)
        simulate(flexible, engine)
    want = {"reference": "ref", "fast": "fast"}
    assert seen == [x for e in engines for x in ((want[e], 1), (want[e], n))]
