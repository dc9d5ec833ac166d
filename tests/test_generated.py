"""Generated dynamics (:mod:`reactionless.generated`, ``cpp/codegen.cpp``): Pinocchio's algorithms on CasADi's
SX, written as C, compiled and called by the engine in place of the generic algorithms.

Checked against Pinocchio's own generic algorithms (an independent evaluation of the same model: the Python
bindings, not the engine), stage by stage on several robots, roots, origins and grips, then whole runs against
the Python loop; the cache (one library per robot and supporting gripper, whatever the phase's origin); a stale
library refused; and the fallback (no generator, no compiler, switched off) with its notice, the same results.
"""

from __future__ import annotations

import dataclasses
import sys
import types

import numpy as np
import pinocchio as pin
import pytest

from reactionless import generated
from reactionless.control import NoReactionless, TaskPriorityRNS
from reactionless.model import load_tree
from reactionless.model import rooted as R
from reactionless.reaction import SpringDamperGrip
from reactionless.sim.compiled import engine_for, simulate_compiled
from reactionless.sim.phase import simulate_spatial_phase
from test_spatial_control import _dual_arm_phase

pytest.importorskip("reactionless._engine")
pytest.importorskip("reactionless._codegen")


def _phase(law=TaskPriorityRNS, duration=0.5, spring=False):
    phase = _dual_arm_phase(law(K=np.full(6, 2.0)), duration=duration)[0]
    return dataclasses.replace(phase, grip=SpringDamperGrip()) if spring else phase


def _random_state(rm, rng):
    q = np.concatenate([rng.uniform(-0.01, 0.01, rm.nx), np.asarray(rm.tree.initial_joints) + rng.uniform(-0.3, 0.3, rm.n)])
    v = rng.uniform(-0.2, 0.2, rm.nv)
    return q, v


@pytest.mark.parametrize("robot,root", [("spatial-dual-arm", "a"), ("spatial-dual-arm", "b"),
                                        ("quadruped-hubrobo", None)])
def test_generated_terms_and_aba_equal_pinocchio_generic_algorithms(robot, root, rng):
    """At random states, the generated library's terms and both ABAs against Pinocchio's Python bindings on
    the same model, rooted at an origin that is not the world's (the library is generated at the identity)."""
    tree = load_tree(robot)
    origin = pin.SE3(pin.utils.rotate("x", 0.7) @ pin.utils.rotate("z", -1.1), np.array([0.3, -0.2, 0.1]))
    root = root or tree.gripper_names[0]
    rm = R.build_rooted(tree, root, origin=origin)
    tip = rm.tips[0]
    for spring in (False, True):
        base = _phase(spring=spring)
        phase = dataclasses.replace(base, model=rm, tip=tip, x_s=np.zeros(rm.nx), phi0=np.asarray(tree.initial_joints),
                                    phid0=np.zeros(rm.n))
        gen, plain = engine_for(phase), engine_for(phase, generate=False)
        assert gen.generated and not plain.generated
        data = rm.create_data()
        for _ in range(3):
            q, v = _random_state(rm, rng)
            H, c, J, tip_R, tip_p = gen.terms(q, v)
            ref = R.compute_terms(rm, data, q, v, tip)
            scale = np.abs(ref.H).max()
            np.testing.assert_allclose(H, ref.H, atol=1e-13 * scale)
            np.testing.assert_allclose(c, np.concatenate([ref.c_s, ref.c_m]), atol=1e-13 * (1 + np.abs(c).max()))
            np.testing.assert_allclose(J[:, rm.nx:], ref.J_m, atol=1e-14)
            np.testing.assert_allclose(tip_R, ref.tip.rotation, atol=1e-14)
            np.testing.assert_allclose(tip_p, ref.tip.translation, atol=1e-14)
            tau = rng.uniform(-0.01, 0.01, rm.n)
            if spring:
                a, b = gen.spring_accel(q, v, tau), plain.spring_accel(q, v, tau)
            else:
                a, b = gen.fixed_accel(q[rm.nx:], v[rm.nx:], tau), plain.fixed_accel(q[rm.nx:], v[rm.nx:], tau)
            np.testing.assert_allclose(a, b, atol=1e-12 * (1 + np.abs(b).max()))


def test_planar_generated_stages_equal_pinocchio():
    from reactionless.bench import walk_swing_case
    from reactionless.sim.planar import PlanarModels, planar_phase

    chain, kwargs = walk_swing_case()
    phase = planar_phase(PlanarModels(chain.robot), chain, duration=0.3, **kwargs)
    gen, plain = engine_for(phase), engine_for(phase, generate=False)
    assert gen.generated and not plain.generated
    rng = np.random.default_rng(3)
    rm = phase.model
    for _ in range(3):
        q, v = _random_state(rm, rng)
        for a, b in zip(gen.terms(q, v), plain.terms(q, v)):
            np.testing.assert_allclose(a, b, atol=1e-13 * (1 + np.abs(b).max()))
        tau = rng.uniform(-0.01, 0.01, rm.n)
        a, b = gen.spring_accel(q, v, tau), plain.spring_accel(q, v, tau)
        np.testing.assert_allclose(a, b, atol=1e-12 * (1 + np.abs(b).max()))
    a, b = simulate_compiled(phase), simulate_spatial_phase(phase)
    assert a.outcome == b.outcome
    for name in ("phi", "tau", "reaction", "reaction_spring", "tip_position", "w"):
        x, y = getattr(b.series, name), getattr(a.series, name)
        np.testing.assert_allclose(y, x, atol=1e-9 * (1e-12 + np.abs(x).max()), err_msg=name)


@pytest.mark.parametrize("law,spring", [(TaskPriorityRNS, False), (NoReactionless, True)])
def test_whole_generated_run_equals_the_python_loop_and_the_generic_engine(law, spring):
    phase = _phase(law, duration=0.5, spring=spring)
    ref = simulate_spatial_phase(phase)
    gen = simulate_compiled(phase)
    plain_engine = engine_for(phase, generate=False)
    plain = plain_engine.run()
    assert engine_for(phase).generated
    assert gen.outcome == ref.outcome and len(gen.series) == len(ref.series) == plain.samples
    for name in ("phi", "phid", "tau", "reaction", "reaction_spring", "tip_position", "w"):
        x, y = getattr(ref.series, name), getattr(gen.series, name)
        np.testing.assert_allclose(y, x, atol=1e-9 * (1e-12 + np.abs(x).max()), err_msg=name)
    np.testing.assert_allclose(gen.series.phi, plain.phi, atol=1e-12)


def test_one_library_per_robot_and_root_whatever_the_origin(tmp_path, monkeypatch):
    """The library's key is the model at the world's origin: two origins (a walk's phases), one library;
    another robot, another library. The dual arm is symmetric: rooted at b (tip a) it is the same model as rooted
    at a (tip b) but for rounding residue, and with the residue gone (generated.without_residue) one library
    serves both roots."""
    monkeypatch.setenv("REACTIONLESS_CACHE", str(tmp_path))
    monkeypatch.setattr(generated, "_libraries", {})
    tree = load_tree("spatial-dual-arm")
    a1 = R.build_rooted(tree, "a", origin=pin.SE3(pin.utils.rotate("y", 0.3), np.array([1.0, 2.0, 3.0])))
    a2 = R.build_rooted(tree, "a")
    b = R.build_rooted(tree, "b")
    lib1 = generated.library_for(generated.canonical_arrays(a1, "b"), generated.welded_arrays(a1))
    lib2 = generated.library_for(generated.canonical_arrays(a2, "b"), generated.welded_arrays(a2))
    lib_b = generated.library_for(generated.canonical_arrays(b, "a"), generated.welded_arrays(b))
    quad = R.build_rooted(load_tree("quadruped-hubrobo"), "a")
    lib3 = generated.library_for(generated.canonical_arrays(quad, quad.tips[0]), generated.welded_arrays(quad))
    assert lib1 == lib2 == lib_b != lib3
    # the same robot and root with another tip (the quadruped's adjacent and diagonal legs): another library
    lib4 = generated.library_for(generated.canonical_arrays(quad, quad.tips[1]), generated.welded_arrays(quad))
    assert lib4 not in (lib1, lib3)
    assert sorted(p.name for p in (tmp_path / "generated").iterdir()) == sorted(
        {lib.split("/")[-1] for lib in (lib1, lib3, lib4)})
    # a second process finds it on disk
    monkeypatch.setattr(generated, "_libraries", {})
    assert generated.library_for(generated.canonical_arrays(a2, "b"), generated.welded_arrays(a2)) == lib1


@pytest.mark.parametrize("other", ["heavier", "quadruped"])
def test_a_library_of_another_robot_is_refused_and_the_run_falls_back(other, monkeypatch, capsys):
    """A library that is not this robot's (a stale or corrupted cache): the same sizes but another grip mass,
    or other sizes altogether, is refused by the engine's check, with a notice; the run is the generic one."""
    phase = _phase()
    tree = load_tree("spatial-dual-arm")
    if other == "heavier":
        wrong_model = R.build_rooted(dataclasses.replace(tree, grip_mass=2.0 * tree.grip_mass), "a")
        tip = "b"
    else:
        wrong_model = R.build_rooted(load_tree("quadruped-hubrobo"), "a")
        tip = wrong_model.tips[0]
    wrong = generated.library_for(generated.canonical_arrays(wrong_model, tip), generated.welded_arrays(wrong_model))
    monkeypatch.setattr(generated, "library_for", lambda *a, **k: wrong)
    monkeypatch.setattr(generated, "_noticed", set())
    capsys.readouterr()  # the notices of making the wrong library
    eng = engine_for(phase)
    assert not eng.generated
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the library does not match this robot" in err
    a, b = simulate_compiled(phase), simulate_spatial_phase(phase)
    np.testing.assert_allclose(a.series.phi, b.series.phi, atol=1e-12)


@pytest.mark.parametrize("why", ["off", "no-compiler", "no-generator", "stale-generator"])
def test_fallback_runs_the_generic_algorithms_with_one_notice(why, monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("REACTIONLESS_CACHE", str(tmp_path))  # nothing cached
    monkeypatch.setattr(generated, "_libraries", {})
    monkeypatch.setattr(generated, "_noticed", set())
    if why == "off":
        monkeypatch.setenv("REACTIONLESS_GENERATED", "0")
    elif why == "no-compiler":
        monkeypatch.setenv("CC", "no-such-compiler-here")
    elif why == "no-generator":
        monkeypatch.setitem(sys.modules, "reactionless._codegen", None)  # its import raises ImportError
    else:  # a generator of another build, which writes another layout: never called
        def generate(*args):
            raise AssertionError("a generator of another layout was called")
        monkeypatch.setitem(sys.modules, "reactionless._codegen",
                            types.SimpleNamespace(LAYOUT=generated.VERSION - 1, generate=generate))
    phase = _phase(duration=0.2)
    engines = [engine_for(phase), engine_for(phase)]
    assert not any(e.generated for e in engines)
    err = capsys.readouterr().err
    if why == "off":
        assert err == ""
    else:
        expected = {"no-compiler": "no C compiler found", "no-generator": "built without its code generator",
                    "stale-generator": f"built for layout {generated.VERSION - 1}, this package's is "
                                       f"{generated.VERSION} (rebuild the package)"}[why]
        assert err.count("reactionless: no generated dynamics") == 1 and expected in err
        assert "generic algorithms (same results, slower)" in err
    a, b = simulate_compiled(phase), simulate_spatial_phase(phase)
    np.testing.assert_allclose(a.series.phi, b.series.phi, atol=1e-12)
    assert list((tmp_path / "generated").glob("*.so")) == [] if (tmp_path / "generated").exists() else True


def test_first_generation_says_what_it_does(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("REACTIONLESS_CACHE", str(tmp_path))
    monkeypatch.setattr(generated, "_libraries", {})
    monkeypatch.setattr(generated, "_noticed", set())
    phase = _phase(duration=0.2)
    assert engine_for(phase).generated
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("reactionless: generating the dynamics of spatial-dual-arm in C (once per robot")
    assert err[1].startswith("reactionless: generated the dynamics of spatial-dual-arm in ")
    assert len(list((tmp_path / "generated").glob("rl_*.so"))) == 1
    assert engine_for(phase).generated and capsys.readouterr().err == ""  # cached: silent


def _call(lib, name: str, inputs: list[np.ndarray]) -> list[np.ndarray]:
    """Call generated function ``name`` of the library ``lib`` (ctypes) on ``inputs`` in CasADi's convention (the
    engine's GeneratedFn, written again here from CasADi's documented interface): its outputs, dense."""
    import ctypes

    i64, dbl = ctypes.c_longlong, ctypes.c_double
    n_out = getattr(lib, f"{name}_n_out")
    n_out.restype = i64
    sp_out = getattr(lib, f"{name}_sparsity_out")
    sp_out.restype = ctypes.POINTER(i64)
    sizes = [(sp_out(i)[0], sp_out(i)[1]) for i in range(n_out())]
    sz = [i64() for _ in range(4)]
    getattr(lib, f"{name}_work")(*[ctypes.byref(x) for x in sz])
    ins = [np.ascontiguousarray(x, dtype=float) for x in inputs]
    outs = [np.zeros(r * c) for r, c in sizes]
    arg = (ctypes.POINTER(dbl) * max(sz[0].value, 1))(*[x.ctypes.data_as(ctypes.POINTER(dbl)) for x in ins])
    res = (ctypes.POINTER(dbl) * max(sz[1].value, 1))(*[x.ctypes.data_as(ctypes.POINTER(dbl)) for x in outs])
    iw, w = (i64 * max(sz[2].value, 1))(), (dbl * max(sz[3].value, 1))()
    assert getattr(lib, name)(arg, res, iw, w, 0) == 0
    return outs


def test_only_the_eight_joint_kinds_of_the_compiled_collection_reach_it(tmp_path):
    """The compiled modules are built for revolute and prismatic joints about x, y, z or an axis (cpp/model.hpp's
    joint collection). Every one of the 8 is coded (and the generated dynamics of a chain of all 8 equals
    Pinocchio's Python ABA); any other kind, a spherical joint here, is refused in Python with its name, and a code
    outside 0-7 by the C++ model builder."""
    import reactionless._codegen as cg

    model = pin.Model()
    model.gravity = pin.Motion.Zero()  # the compiled models' (generated.py: zero gravity, weight added apart)
    kinds = [pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(), pin.JointModelPX(), pin.JointModelPY(),
             pin.JointModelPZ(), pin.JointModelRevoluteUnaligned(0.6, 0.0, 0.8),
             pin.JointModelPrismaticUnaligned(0.0, 0.6, 0.8)]
    rng = np.random.default_rng(3)
    parent = 0
    for k, joint in enumerate(kinds):
        parent = model.addJoint(parent, joint, pin.SE3(pin.utils.rpyToMatrix(*rng.uniform(-1, 1, 3)),
                                                       rng.uniform(-0.1, 0.1, 3)), f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    grip = model.addFrame(pin.Frame("grip", 0, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    tip = model.addFrame(pin.Frame("tip", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    arrays = generated.model_arrays(model, [grip, tip])
    assert arrays["codes"] == list(range(8))
    ops = cg.generate(arrays, None, str(tmp_path / "rl.c"))
    assert set(ops) == {"rl_terms", "rl_aba"}
    cc = generated.compiler()
    if cc is not None:  # the generated ABA, compiled and called as C, against Pinocchio's Python ABA
        import ctypes
        import subprocess

        subprocess.run([cc, "-O1", "-fPIC", "-shared", "-o", str(tmp_path / "rl.so"), str(tmp_path / "rl.c"), "-lm"],
                       check=True)
        lib = ctypes.CDLL(str(tmp_path / "rl.so"))
        for _ in range(3):
            q, v, tau = (rng.uniform(-1.0, 1.0, 8) for _ in range(3))
            (ddq,) = _call(lib, "rl_aba", [q, v, tau])
            expected = pin.aba(model, model.createData(), q, v, tau)
            np.testing.assert_allclose(ddq, expected, rtol=0, atol=1e-12 * (1.0 + np.abs(expected).max()))

    ball = pin.Model()
    ball.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(ValueError, match="joint type JointModelSpherical is not supported by the compiled engine"):
        generated.model_arrays(ball, [])
    arrays["codes"] = [8] + arrays["codes"][1:]
    with pytest.raises(ValueError, match="unknown joint code 8"):
        cg.generate(arrays, None, str(tmp_path / "bad.c"))


def test_inputs_given_makes_each_input_read_plain_and_nothing_else():
    """CasADi's read of an input element, ``arg[i]? arg[i][k] : 0`` (a null input reads as zeros), becomes
    ``arg[i][k]``, multi-digit indices included; anything that is not exactly that read (another pointer
    tested than read, an output, a work array) is left as it is."""
    src = ("  a00=arg[2]? arg[2][0] : 0;\n  a01=arg[0]? arg[0][17] : 0;\n  a02=arg[11]? arg[11][3] : 0;\n"
           "  a03=arg[1]? arg[2][0] : 0;\n  if (res[0]) res[0][4]=a02;\n  w[3]=a01;\n")
    out, n = generated.inputs_given(src)
    assert n == 3
    assert out == ("  a00=arg[2][0];\n  a01=arg[0][17];\n  a02=arg[11][3];\n"
                   "  a03=arg[1]? arg[2][0] : 0;\n  if (res[0]) res[0][4]=a02;\n  w[3]=a01;\n")
    # CasADi calling one of its own functions (MX code) may pass null inputs through arg1: left as it is
    mx = src + "  arg1[0]=0;\n  if (casadi_f1(arg1, res1, iw, w, 0)) return 1;\n"
    assert generated.inputs_given(mx) == (mx, 0)


def test_the_library_is_compiled_from_the_rewritten_source(tmp_path, monkeypatch):
    """library_for compiles what inputs_given returns (not the source as CasADi wrote it)."""
    monkeypatch.setenv("REACTIONLESS_CACHE", str(tmp_path))
    monkeypatch.setattr(generated, "_libraries", {})
    seen = []
    real = generated.inputs_given

    def spy(source):
        out, n = real(source)
        seen.append(n)
        return out + "\nint rl_rewritten_marker = 1;\n", n

    monkeypatch.setattr(generated, "inputs_given", spy)
    rm = R.build_rooted(load_tree("spatial-dual-arm"), "a")
    lib = generated.library_for(generated.canonical_arrays(rm, "b"), None)
    assert len(seen) == 1 and seen[0] > 0
    import ctypes
    assert ctypes.c_int.in_dll(ctypes.CDLL(lib), "rl_rewritten_marker").value == 1


def _walk_swing_source(tmp_path, welded: bool = False):
    """The generator's C for planar-6dof's walk swing (its gripping tree; with ``welded``, its welded tree too):
    (the source, the gripping tree's arrays, the welded tree's or None)."""
    import reactionless._codegen as cg
    from reactionless.bench import walk_swing_case
    from reactionless.sim.planar import PlanarModels, planar_phase

    chain, kwargs = walk_swing_case()
    phase = planar_phase(PlanarModels(chain.robot), chain, duration=0.1, **kwargs)
    arrays = generated.canonical_arrays(phase.model, phase.tip)
    fixed = generated.welded_arrays(phase.model) if welded else None
    path = tmp_path / "rl.c"
    cg.generate(arrays, fixed, str(path))
    return path.read_text(), arrays, fixed


def test_the_compiled_source_reads_every_input_plainly(tmp_path):
    """On the generator's own C for planar-6dof's walk (its rl_terms and rl_aba), every CasADi read of an input
    element is rewritten: none of the conditional form is left for the compiler (the pairing of sin and cos
    needs all of them gone), and the function bodies are otherwise unchanged (the same lines, but those)."""
    import re

    src = _walk_swing_source(tmp_path)[0]
    out, n = generated.inputs_given(src)
    conditional = re.compile(r"arg\[\d+\]\s*\?")
    assert n == len(conditional.findall(src)) > 0
    assert conditional.findall(out) == []
    before, after = src.splitlines(), out.splitlines()
    assert len(before) == len(after)
    assert sum(a != b for a, b in zip(before, after)) == n  # one read a line, as CasADi writes them


def test_each_function_computes_a_joints_sin_and_cos_once(tmp_path):
    """rl_terms runs CRBA, the bias and the frame Jacobian, each computing the joints' sin and cos again: made with
    CasADi's common subexpression elimination, every function computes them once per revolute joint of its tree
    that its outputs depend on (on planar-6dof's swing: rl_terms and rl_aba on the gripping tree, rl_aba_fixed on
    the welded one; without the merging rl_terms had three times as many). The built generator writes the layout
    this package keys by."""
    import re

    import reactionless._codegen as cg

    assert cg.LAYOUT == generated.VERSION
    src, arrays, welded = _walk_swing_source(tmp_path, welded=True)
    # CasADi writes casadi_f0, f1, f2 for rl_terms, rl_aba, rl_aba_fixed, each body closed by a "}" at column 0
    bodies = re.split(r"\nstatic int casadi_f\d+\(", src)[1:]
    assert len(bodies) == 3
    calls = [[len(re.findall(rf"\b{f}\(", b.split("\n}\n", 1)[0])) for f in ("sin", "cos")] for b in bodies]
    revolute_codes = {c for kind, c in generated._CODES.items() if kind.startswith("JointModelR")}
    revolute = [sum(c in revolute_codes for c in a["codes"]) for a in (arrays, arrays, welded)]
    assert revolute[0] > revolute[2] > 0  # the gripping tree's root turns too
    assert calls[:2] == [[revolute[0]] * 2] * 2, (calls, revolute)
    # the welded tree's first joint turns the whole tree about its axis, which in zero gravity changes no
    # acceleration: its angle drops out of rl_aba_fixed, and every other joint's sin and cos appear once
    assert calls[2] == [revolute[2] - 1] * 2, (calls, revolute)


def test_rounding_residue_in_the_placements_is_made_zero_and_nothing_else():
    """generated.without_residue: the rotations' entries within 8 ulps of 0 become 0 (cos(pi/2), 2.2e-16 from
    composing placements), the translations' and centres of mass' within 8 ulps of their array's largest entry;
    an entry just above either bound, the masses and the inertias (small products of inertia are data) are kept;
    the input is not changed."""
    eps = np.finfo(float).eps
    rot = np.eye(3).reshape(1, 9).repeat(2, axis=0)
    rot[0, 1], rot[0, 3], rot[1, 2] = np.cos(np.pi / 2), -2.2e-16, 9 * eps  # residue, residue, kept
    rot[1, 5] = -8 * eps  # on the bound: residue
    frot = np.eye(3).reshape(1, 9).copy()
    frot[0, 5] = 1.2246467991473532e-16  # sin(pi)
    arrays = {"rotations": rot, "frame_rotations": frot,
              "translations": np.array([[0.1, 1e-18, 0.0], [0.0, 0.0, 9 * eps * 0.1]]),
              "frame_translations": np.array([[0.05, 1e-17, 0.0]]), "coms": np.array([[0.02, 1e-19, 0.0]]),
              "masses": np.array([1e-17, 1.0]),
              "inertias": np.array([[1e-5, 1e-17, 0, 1e-17, 1e-5, 0, 0, 0, 1e-5]] * 2)}
    before = {k: np.array(v, copy=True) for k, v in arrays.items()}
    out = generated.without_residue(arrays)
    for k, v in before.items():
        np.testing.assert_array_equal(arrays[k], v)  # the input untouched
    expected_rot = np.eye(3).reshape(1, 9).repeat(2, axis=0)
    expected_rot[1, 2] = 9 * eps
    np.testing.assert_array_equal(out["rotations"], expected_rot)
    np.testing.assert_array_equal(out["frame_rotations"], np.eye(3).reshape(1, 9))
    np.testing.assert_array_equal(out["translations"], [[0.1, 0.0, 0.0], [0.0, 0.0, 9 * eps * 0.1]])
    np.testing.assert_array_equal(out["frame_translations"], [[0.05, 0.0, 0.0]])
    np.testing.assert_array_equal(out["coms"], [[0.02, 0.0, 0.0]])
    np.testing.assert_array_equal(out["masses"], before["masses"])
    np.testing.assert_array_equal(out["inertias"], before["inertias"])


def test_the_generated_dynamics_without_residue_are_smaller(tmp_path):
    """On quadruped-hubrobo (18 residual entries in its placements, 16 in rotations) each generated function is smaller
    without the residue. (That the engine's library, made without it, agrees with Pinocchio's generic algorithms on
    the exact model to 1e-13 is test_generated_terms_and_aba_equal_pinocchio_generic_algorithms.)"""
    import reactionless._codegen as cg

    rm = R.build_rooted(load_tree("quadruped-hubrobo"), "a")
    a, f = generated.canonical_arrays(rm, rm.tips[0]), generated.welded_arrays(rm)
    exact = cg.generate(a, f, str(tmp_path / "exact.c"))
    clean = cg.generate(generated.without_residue(a), generated.without_residue(f), str(tmp_path / "clean.c"))
    assert set(exact) == set(clean) == {"rl_terms", "rl_aba", "rl_aba_fixed"}
    assert all(clean[k] < 0.9 * exact[k] for k in exact), (exact, clean)


def _isa_libraries(tmp_path, monkeypatch, isa, name="cc", refuse=""):
    """planar-6dof's walk-swing library (both trees), made by library_for under isa_flags() -> ``isa`` with the
    compiler ``$CC`` set to a wrapper of the real one that logs its arguments (and fails on the flag ``refuse``):
    (the library, the compile commands it ran, the gripping tree's arrays, the welded tree's)."""
    import stat

    log = tmp_path / f"{name}.log"
    wrapper = tmp_path / name
    check = (f'for a in "$@"; do [ "$a" = {refuse} ] && {{ echo "{name}: unknown option {refuse}" >&2; exit 1; }}; '
             'done\n') if refuse else ""
    wrapper.write_text(f'#!/bin/sh\necho "$@" >> {log}\n{check}exec {generated.compiler()} "$@"\n')
    wrapper.chmod(wrapper.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("REACTIONLESS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", str(wrapper))
    monkeypatch.setattr(generated, "_libraries", {})
    monkeypatch.setattr(generated, "isa_flags", lambda: isa)
    _, arrays, welded = _walk_swing_source(tmp_path, welded=True)
    lib = generated.library_for(arrays, welded)
    return lib, log.read_text().splitlines() if log.exists() else [], arrays, welded


def test_the_isa_flags_key_the_cache_and_change_no_bit(tmp_path, monkeypatch, rng):
    """The library made with this machine's instruction-set flags (isa_flags) and the portable one: each compiled
    with exactly its flags, cached under its own key (a cache shared with a CPU without AVX never hands it the AVX
    library), and every output of rl_terms, rl_aba and rl_aba_fixed the same bit for bit at random states."""
    import ctypes

    isa = generated.isa_flags()
    if not isa:
        pytest.skip("this machine compiles the generated C portably (no AVX)")
    plain, plain_cmds, arrays, welded = _isa_libraries(tmp_path, monkeypatch, (), name="cc0")
    fast, fast_cmds, _, _ = _isa_libraries(tmp_path, monkeypatch, isa, name="cc1")
    assert plain != fast and len(list((tmp_path / "cache" / "generated").glob("rl_*.so"))) == 2
    assert len(plain_cmds) == len(fast_cmds) == 1
    assert "-mavx" not in plain_cmds[0].split() and all(f in fast_cmds[0].split() for f in isa)
    assert "-ffp-contract=off" in plain_cmds[0].split()  # no fused multiply-add on any target
    assert all(f in c.split() for c in plain_cmds + fast_cmds for f in generated.C_FLAGS)
    libs = [ctypes.CDLL(plain), ctypes.CDLL(fast)]
    nv, n = len(arrays["codes"]), len(welded["codes"])
    for _ in range(20):
        q, v, tau = (rng.uniform(-2, 2, nv) for _ in range(3))
        for name, ins in (("rl_terms", [q, v]), ("rl_aba", [q, v, tau]), ("rl_aba_fixed", [q[-n:], v[-n:], tau[-n:]])):
            a, b = (_call(lib, name, ins) for lib in libs)
            assert all(np.isfinite(x).all() for x in a)
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x.view(np.uint64), y.view(np.uint64), err_msg=name)


def test_a_compiler_that_refuses_the_isa_flags_makes_the_portable_library(tmp_path, monkeypatch):
    """A compiler that does not take -mavx: library_for compiles again without it (the engine still gets its
    generated dynamics, no notice of a fallback)."""
    lib, cmds, _, _ = _isa_libraries(tmp_path, monkeypatch, ("-mavx",), name="picky-cc", refuse="-mavx")
    assert lib is not None and len(cmds) == 2 and "-mavx" in cmds[0].split() and "-mavx" not in cmds[1].split()
    import ctypes
    assert ctypes.CDLL(lib).rl_aba_fixed is not None


@pytest.mark.parametrize("machine,flags,expected", [
    ("x86_64", "fpu sse2 avx avx2 fma", ("-mavx",)),
    ("x86_64", "fpu sse2 sse4_2 avx512f", ()),  # only whole words: no "avx" itself
    ("x86_64", "fpu sse2 sse4_2", ()),
    ("aarch64", "fp asimd avx", ()),  # the flag is x86's: never on another machine
])
def test_isa_flags_read_the_cpus_avx(machine, flags, expected, tmp_path, monkeypatch):
    import platform

    info = tmp_path / "cpuinfo"
    info.write_text(f"processor\t: 0\nmodel name\t: test\nflags\t\t: {flags}\n\nprocessor\t: 1\n")
    monkeypatch.setattr(generated, "_CPUINFO", str(info))
    monkeypatch.setattr(platform, "machine", lambda: machine)
    generated.isa_flags.cache_clear()  # read once per process: each case reads its own file
    try:
        assert generated.isa_flags() == expected
        generated.isa_flags.cache_clear()
        monkeypatch.setattr(generated, "_CPUINFO", str(tmp_path / "none"))  # no cpuinfo (not Linux): portable
        assert generated.isa_flags() == ()
        generated.isa_flags.cache_clear()
        info.write_text("flags\n")  # a flags line without its colon: no flags, no error
        monkeypatch.setattr(generated, "_CPUINFO", str(info))
        assert generated.isa_flags() == ()
    finally:
        generated.isa_flags.cache_clear()  # the machine's own, for the tests after
