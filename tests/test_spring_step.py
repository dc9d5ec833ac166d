"""The spring grip's step: RK4's stability on the grip's modes is checked before a run, by both loops and the crawl.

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
from reactionless.sim.phase import check_spring_step, motor_state, spring_modes, spring_gains
from reactionless.simulation import RK4_DISC, floor_digits, rk4_gain, rk4_longest_step, rk4_step
from planar_engines import needs_engine
from test_cli_fuzz import assert_clean_failure, call

#: RK4's stability limits on the negative real axis and on the imaginary one (|R| = 1 there)
RK4_REAL_LIMIT = 2.785293563405282
RK4_IMAG_LIMIT = 2.0 * np.sqrt(2.0)


def _light(tmp_path, preset: str, heavy: str, light: str, name: str):
    """Preset ``preset`` with its gripping inertia's lines ``heavy`` replaced by ``light``, written as ``name``."""
    text = (resources.files("reactionless") / "presets" / f"{preset}.toml").read_text()
    assert text.count(heavy) == 1, heavy
    path = tmp_path / name
    path.write_text(text.replace(heavy, light))
    return path


def _light_robot(tmp_path):
    """The air-floating robot with its supporting gripper's own inertia as its gripping one."""
    return _light(tmp_path, "air-floating", "mass = 1000.0\ninertia = 1.0e9\n\n[base]",
                  "mass = 0.350\ninertia = 0.00085437\n\n[base]", "light.toml")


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


def test_rk4s_region_holds_the_left_half_disc_the_cheap_bound_relies_on():
    # the boundary comes nearest the origin at 2.616, at 0.68 pi: the half-disc of RK4_DISC holds, 2.65 does not
    angle = np.linspace(0.5 * np.pi, 1.5 * np.pi, 2001)
    disc = np.linspace(0.0, RK4_DISC, 261)[:, None] * np.exp(1j * angle)[None, :]
    assert rk4_gain(disc).max() <= 1.0 + 1e-12
    assert rk4_gain(2.65 * np.exp(1j * angle)).max() > 1.0
    assert rk4_gain(2.62 * np.exp(0.68j * np.pi)) > 1.0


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


def test_spring_modes_in_space_take_the_root_block_of_the_canonical_inverse_inertia():
    # the dual arm's joints are a signed permutation of Pinocchio's: the modes from crba in Pinocchio's order
    # against those from compute_terms' H in ours (the permutation applied, T^T M T)
    from reactionless.bench import general_case
    from reactionless.reaction import SpringDamperGrip

    phase = dataclasses.replace(general_case("spatial-dual-arm"), grip=SpringDamperGrip(kp=3000.0, kc=700.0))
    m = phase.model
    assert not np.array_equal(m.order, np.arange(m.n)) or np.any(m.sign < 0)  # the permutation is not the identity
    nx = m.nx
    H = R.compute_terms(m, m.create_data(), np.concatenate([phase.x_s, phase.phi0]), np.zeros(m.nv), phase.tip).H
    A = np.linalg.inv(H)[:nx, :nx]
    kp, kc = spring_gains(phase.grip, nx)
    Z = np.block([[np.zeros((nx, nx)), np.eye(nx)], [-A @ np.diag(kp), -A @ np.diag(kc)]])
    np.testing.assert_allclose(np.sort_complex(spring_modes(phase)), np.sort_complex(np.linalg.eigvals(Z)),
                               rtol=1e-9, atol=1e-12)


def _named_limit(message: str) -> float:
    found = re.search(r"at most ([0-9.e+-]+) s", message)
    assert found, message
    return float(found.group(1))


@needs_engine
@pytest.mark.parametrize("engine", ["fast", "reference"])
def test_a_light_gripper_on_the_spring_grip_is_refused_with_the_step_it_needs(tmp_path, engine):
    phase = _phase(_light_robot(tmp_path))
    with pytest.raises(ConfigError, match=r"simulation\.dt: the spring grip's fastest mode .* RK4 unstable at "
                                          r"dt = 0\.001 s; it needs simulation\.dt of at most") as err:
        simulate(phase, engine)
    h_max = _named_limit(str(err.value))
    # the limit is RK4's on the fastest mode: on its real axis, 2.785 / |lambda|
    lam = np.abs(spring_modes(phase)).max()
    assert h_max == pytest.approx(RK4_REAL_LIMIT / lam, rel=5e-3)  # the message's three digits
    # the step it names passes (rounded down), just above the limit does not, and the default step cut into
    # enough substeps passes
    check_spring_step(_with_dt(phase, h_max, 0.001))
    with pytest.raises(ConfigError, match="simulation.dt"):
        check_spring_step(_with_dt(phase, 1.05 * h_max, 0.001))
    n = int(np.ceil(phase.settings.dt / h_max)) + 1
    check_spring_step(phase, substeps=n)
    with pytest.raises(ConfigError, match=f"dt / substeps = 0.001 s / {n // 2}; it needs a plant step of at most"):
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
    # air-floating, a walk's swing on planar-6dof, the spatial presets' swings on the spring grip)
    from reactionless.bench import walk_swing_case
    from reactionless.sim.planar import PlanarModels, planar_phase

    from reactionless.bench import general_case
    from reactionless.reaction import SpringDamperGrip

    chain, kw = walk_swing_case()
    swing = planar_phase(PlanarModels(chain.robot), chain, duration=1.0, **kw)
    assert swing.grip.name == "spring"
    spatial = [dataclasses.replace(general_case(name), grip=SpringDamperGrip())
               for name in ("spatial-dual-arm", "quadruped-hubrobo")]
    for phase in (_phase("air-floating"), swing, *spatial):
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
    # H*'s inverse is the joints' block of the whole tree's inverse inertia (the root free)
    nx = m.nx
    np.testing.assert_allclose(np.linalg.inv(T.H_star()), np.linalg.inv(T.H)[nx:, nx:], rtol=1e-9, atol=1e-12)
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
    monkeypatch.setattr(sim_phase, "check_spring_step", lambda phase, substeps=1: seen.append(("ref", phase, substeps)))
    monkeypatch.setattr(sim_compiled, "check_spring_step",
                        lambda phase, substeps=1: seen.append(("fast", phase, substeps)))
    rigid_joints = _with_dt(_phase(), 1e-3, 0.002)
    flexible = dataclasses.replace(rigid_joints, flexible=FlexibleConfig(enabled=True).joints())
    n = motor_state(flexible)[5]
    assert n > 1  # the plant's step is dt / n
    engines = ["reference"] + (["fast"] if sim_compiled._engine_module() is not None else [])
    for engine in engines:
        simulate(rigid_joints, engine)
        simulate(flexible, engine)
    want = {"reference": "ref", "fast": "fast"}
    assert seen == [x for e in engines for x in ((want[e], rigid_joints, 1), (want[e], flexible, n))]


def test_rk4_longest_step_passes_zero_modes_and_finds_the_real_axis_limit():
    # a free body's zero modes come out of an eigensolver as round-off, and pass
    assert rk4_longest_step(np.array([1e-9 + 1e-10j, -1.0]), 1e-3) is None
    assert rk4_longest_step(np.array([5e-4, -1.0]), 1e-3) is None  # |R| = 1 + 5e-7, a zero mode's round-off
    assert rk4_longest_step(np.array([5e-2, -1.0]), 1e-3) is not None  # a mode that grows
    assert rk4_longest_step(np.array([-1000.0]), 1e-3) is None
    assert rk4_longest_step(np.array([-1000.0]), 3e-3) == pytest.approx(RK4_REAL_LIMIT / 1000.0, rel=1e-12)
    # a bound inside the half-disc answers without the modes (never asked for)
    assert rk4_longest_step(lambda: pytest.fail("modes asked for"), 1e-3, bound=2000.0) is None
    # an underdamped mode where the region is narrowest, just outside it: the bound (its own |lambda|) must not pass it
    lam = np.array([2.7e3 * np.exp(0.68j * np.pi)])
    assert rk4_longest_step(lam, 1e-3, bound=2.7e3) is not None


def test_floor_digits_rounds_a_limit_down():
    assert floor_digits(1.6576384826816467e-06) == pytest.approx(1.65e-6, rel=1e-12)
    assert floor_digits(3.6729e-4) == pytest.approx(3.67e-4, rel=1e-12)
    assert floor_digits(2.0) == pytest.approx(2.0, rel=1e-12)
    assert floor_digits(0.0999999999) == pytest.approx(0.0999, rel=1e-12)
    assert floor_digits(1e-3) == pytest.approx(1e-3, rel=1e-12)  # a power of ten stays
    below = np.nextafter(1e-3, 0.0)
    assert floor_digits(below) <= below  # never above what it is given
    assert floor_digits(1.2399999999999e-3) == pytest.approx(1.23e-3, rel=1e-12)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="floor_digits"):
            floor_digits(bad)


# ----------------------------------------------------------------------------- the crawl's plant (four grips)

def _crawl_plant(virtual_mass=None, gravity=(0.0, 0.0, 0.0), **spring):
    from reactionless.crawl import CrawlConfig, CrawlPlant, crawl_start
    from reactionless.reaction import SpringDamperGrip

    tree, fm, _, _, base, phi, anchors = crawl_start(CrawlConfig(cycles=1), seed=0)
    grips = {g: anchors[g] for g in ("a", "c", "d")}  # b swings
    mass = tree.grip_mass if virtual_mass is None else virtual_mass
    return CrawlPlant(fm, grips, SpringDamperGrip(**spring), np.array(gravity), mass), fm.configuration(base, phi), tree


def test_the_crawl_plants_spring_system_is_its_linearisation():
    # the analytic Z against central differences of the plant's own ABA (springs at rest at the anchors, no
    # weight, v = 0: nothing but the springs is linear in (dq, v))
    import pinocchio as pin

    plant, q, tree = _crawl_plant(virtual_mass=5.0, kp=3000.0, kc=500.0)  # k_p and k_c apart
    nv = plant.model.nv
    tau = np.zeros(tree.n_joints)
    Z = plant.spring_system(q)
    eps = 1e-6
    D = np.zeros((nv, 2 * nv))
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = eps
        D[:, i] = (plant.acceleration(pin.integrate(plant.model, q, e), np.zeros(nv), tau)
                   - plant.acceleration(pin.integrate(plant.model, q, -e), np.zeros(nv), tau)) / (2 * eps)
        D[:, nv + i] = (plant.acceleration(q, e, tau) - plant.acceleration(q, -e, tau)) / (2 * eps)
    scale = np.abs(Z[nv:]).max()
    np.testing.assert_allclose(Z[nv:], D, atol=1e-6 * scale)
    np.testing.assert_array_equal(Z[:nv], np.hstack([np.zeros((nv, nv)), np.eye(nv)]))
    # the springs pull the three gripping grippers only (b swings)
    assert set(plant.forces(q, np.zeros(nv))) == {"a", "c", "d"}


def test_with_gravity_the_crawl_plants_fast_modes_are_still_the_springs():
    # under gravity the plant's linearisation adds the real weight's terms (a slow unstable mode of the free
    # joints, about 6 1/s); the fast modes, which decide the step, are the springs' (the virtual masses cancelled)
    import pinocchio as pin

    plant, q, tree = _crawl_plant(virtual_mass=0.05, gravity=(0.0, 0.0, -9.81), kp=3000.0, kc=500.0)
    nv = plant.model.nv
    tau = np.zeros(tree.n_joints)
    eps = 1e-6
    D = np.zeros((2 * nv, 2 * nv))
    D[:nv, nv:] = np.eye(nv)
    for i in range(nv):
        e = np.zeros(nv)
        e[i] = eps
        D[nv:, i] = (plant.acceleration(pin.integrate(plant.model, q, e), np.zeros(nv), tau)
                     - plant.acceleration(pin.integrate(plant.model, q, -e), np.zeros(nv), tau)) / (2 * eps)
        D[nv:, nv + i] = (plant.acceleration(q, e, tau) - plant.acceleration(q, -e, tau)) / (2 * eps)
    full = np.sort(np.abs(np.linalg.eigvals(D)))[::-1]
    springs = np.sort(np.abs(np.linalg.eigvals(plant.spring_system(q))))[::-1]
    np.testing.assert_allclose(full[:4], springs[:4], rtol=1e-4)
    assert springs[0] > 1e3


def test_the_crawls_mode_bound_holds_in_every_posture_and_spares_the_presets_the_modes(rng, monkeypatch):
    # k_c / m + sqrt(k_p / m) against the modes of random postures: above them, and close for light masses, on a
    # stiff damper (the modes decay, at about k_c / m) and on a soft one (they ring, at about sqrt(k_p / m))
    for kc in (3000.0, 1.0):
        plant, q0, tree = _crawl_plant(virtual_mass=0.05, kp=3000.0, kc=kc)
        worst = 0.0
        for _ in range(20):
            q = q0.copy()
            q[7:] += rng.uniform(-0.5, 0.5, q.size - 7)
            worst = max(worst, np.abs(np.linalg.eigvals(plant.spring_system(q))).max())
        assert worst <= plant.mode_bound() <= 2.0 * worst, kc
    # the preset's 1000 kg: the bound settles it, the modes are never computed
    heavy, q, _ = _crawl_plant()
    monkeypatch.setattr(heavy, "spring_system", lambda q: pytest.fail("modes computed"))
    heavy.check_step(q, 1e-3)
    assert heavy.mode_bound() * 1e-3 < 0.01


def test_the_crawl_refuses_grippers_too_light_for_its_step_and_the_limit_is_the_plants():
    plant, q, tree = _crawl_plant(virtual_mass=0.02)
    with pytest.raises(ConfigError, match=r"simulation\.dt: the grips' fastest mode .* virtual mass 0\.02 kg .*"
                                          r"at dt = 0\.001 s; it needs simulation\.dt of at most") as err:
        plant.check_step(q, 1e-3)
    h_max = _named_limit(str(err.value))
    plant.check_step(q, h_max)
    with pytest.raises(ConfigError, match="simulation.dt"):
        plant.check_step(q, 1.05 * h_max)
    # the plant itself, stepped from a small push with the torques at zero: bounded inside, growing beyond
    nv = plant.model.nv
    v0 = np.full(nv, 1e-6)
    tau = np.zeros(tree.n_joints)
    for factor, grows in ((0.8, False), (1.3, True)):
        x, v = q.copy(), v0.copy()
        for _ in range(400):
            x, v = plant.step(x, v, tau, factor * h_max)
        assert (not np.all(np.isfinite(v)) or np.abs(v).max() > 1.0) == grows, factor
    # the preset's virtual mass (1000 kg) is far inside
    heavy, q, _ = _crawl_plant()
    heavy.check_step(q, 1e-3)


def test_the_crawl_checks_each_swings_plant(monkeypatch):
    import reactionless.crawl as crawl_mod

    # every swing's plant is checked, at the swing's start
    calls = []
    real_check = crawl_mod.CrawlPlant.check_step

    def counted(self, q, dt, t=0.0):
        calls.append((len(self.grips), t))
        return real_check(self, q, dt, t)

    monkeypatch.setattr(crawl_mod.CrawlPlant, "check_step", counted)
    result = crawl_mod.crawl(crawl_mod.CrawlConfig(cycles=1, step_time=0.6, settle_time=0.2), seed=0)  # 5 s
    swings = len(result.steps)
    assert result.outcome.value == "completed" and swings == 4 and len(calls) == swings
    assert all(n == 3 for n, _ in calls)  # three grips hold while one swings
    assert [t for _, t in calls] == pytest.approx([0.8 * k for k in range(swings)], abs=1e-9)
    monkeypatch.setattr(crawl_mod.CrawlPlant, "check_step", real_check)

    real_start = crawl_mod.crawl_start

    def light_start(*args, **kwargs):
        tree, *rest = real_start(*args, **kwargs)
        return (dataclasses.replace(tree, grip_mass=0.02), *rest)

    monkeypatch.setattr(crawl_mod, "crawl_start", light_start)
    with pytest.raises(ConfigError, match="virtual mass 0.02 kg"):
        crawl_mod.crawl(crawl_mod.CrawlConfig(cycles=1, step_time=0.2, settle_time=0.05), seed=0)


# ----------------------------------------------------------------------------- a study on Dask workers

def _light_walker(tmp_path):
    """planar-6dof with its gripper's own inertia as its gripping one (the walk's default grip is the spring)."""
    return _light(tmp_path, "planar-6dof", "[grip]\nmass = 1000.0\ninertia = 1.0e9\n",
                  "[grip]\nmass = 0.35\ninertia = 0.00085437\n", "light-walker.toml")


def test_a_study_on_workers_stops_at_the_refusal_in_one_line(tmp_path):
    # found in a worker, at a walk's first swing: the command line prints the refusal alone (no worker log)
    out = tmp_path / "study"
    code, stdout, err = call(["montecarlo", "--robot", str(_light_walker(tmp_path)), "--runs", "2", "--workers", "2",
                              "--cycles", "1", "--out", str(out), "--no-progress"])
    assert_clean_failure(code, err, "montecarlo")
    assert "simulation.dt: the spring grip's fastest mode" in err and err.endswith("(all 2 runs refused)\n")


def test_a_workers_own_errors_come_back_as_values_and_bugs_as_raised(monkeypatch):
    from reactionless import study

    monkeypatch.setattr(study, "run_one", lambda config, seed, run: (_ for _ in ()).throw(ConfigError("refused")))
    back = study._run_in_worker(None, 0, 0)
    assert isinstance(back, study._Refused) and str(back.error) == "refused"
    monkeypatch.setattr(study, "run_one", lambda config, seed, run: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        study._run_in_worker(None, 0, 0)
    monkeypatch.setattr(study, "run_one", lambda config, seed, run: {"run": run})
    assert study._run_in_worker(None, 0, 3) == {"run": 3}
