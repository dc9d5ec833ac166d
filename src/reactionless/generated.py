"""Generated dynamics: the robot's own CRBA, bias, tip Jacobian and ABA as compiled C (docs/generated.md).

The compiled engine's step is mostly Pinocchio's generic algorithms, which
spend their time on products with zeros that one robot's structure makes known.
:func:`library_for` runs Pinocchio's algorithms once on CasADi's symbolic scalar
over the phase's own model (``reactionless._codegen``, built with the package
when the ``casadi`` wheel is there), has CasADi write the expression graphs as
plain C, compiles that with the system's C compiler into a shared library and
returns its path; the engine (``cpp/spatial.cpp``) then calls it instead of
the generic algorithms. The result is the same to rounding, only faster.

Where and when the code is made:

* **At first use, for every robot, cached on disk** by a hash of the model (the
  joints, placements, inertias and the two frames the step reads) and of the
  compiler's flags (:func:`isa_flags`: AVX's encoding where the CPU has it) in
  ``$REACTIONLESS_CACHE`` (default ``~/.cache/reactionless``), ``generated/``.
  Shipped presets are not generated at build time: a preset has one model per
  supporting gripper, the user's own robots need the same path anyway, and the
  first use of a preset costs a few seconds once per machine.
* **The parameters are constants** of the generated code (so the products with
  zero and one fold away); a changed robot is a new hash, hence a new library.
* **The world placement is not part of it.** The gripping tree is generated with
  its root frame at the world's origin and the engine moves the tip's pose and
  Jacobian to the phase's origin (a walk on rough terrain roots every phase at
  a new grip, with the same library); the welded tree likewise, since in zero
  gravity (the engine's, always) its joint accelerations do not depend on where
  it is welded.

Fallback: without the generator (the package built without ``casadi``), without
a C compiler (``$CC``, else Python's, else ``cc``), or if generating fails, the
engine runs Pinocchio's generic algorithms, with a one-line notice on stderr
(once per process and reason). ``REACTIONLESS_GENERATED=0`` turns the generated
dynamics off.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

__all__ = ["VERSION", "enabled", "cache_dir", "compiler", "model_arrays", "canonical_arrays", "welded_arrays", "library_for",
           "inputs_given", "without_residue", "notice", "C_FLAGS", "isa_flags"]

#: The generated functions' layout (names, inputs, outputs) and calling contract: part of every cache key. The
#: generator (cpp/codegen.cpp) says which layout it writes as ``_codegen.LAYOUT``; another is not used.
#: 2: compiled on the contract that every input is given (:func:`inputs_given`).
#: 3: CasADi's common subexpression elimination on every function (a joint's sin and cos computed once in rl_terms).
VERSION = 3

#: CasADi's read of one input element, which stands for 0 when the input's pointer is null: ``arg[i]? arg[i][k] : 0``.
_INPUT_READ = re.compile(r"\barg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")


def inputs_given(source: str) -> tuple[str, int]:
    """CasADi's C ``source`` with every read of an input element made unconditional; (the source, the reads changed).

    CasADi's generated functions accept a null pointer for an input and read it as zeros, so every element is
    read as ``arg[i]? arg[i][k] : 0``. The engine gives every input (``GeneratedFn::call`` refuses a null one).
    Each such read is a branch, and a branch between a joint's ``cos(q)`` and ``sin(q)`` keeps the compiler from
    computing both in one ``sincos`` call: in ``planar-6dof``'s ABA, 4 of its 14 pairs were paired, all 14 are once
    the reads are plain ``arg[i][k]``. The arithmetic is the same, and so are the results, bit for bit (with glibc,
    whose ``sincos`` gives ``sin``'s and ``cos``'s values).

    Only for the code this package generates: SX functions, whose ``arg`` is always the caller's. A source with
    CasADi's call of one of its own functions (``arg1``, which it may fill with null pointers for absent inputs) is
    returned unchanged.
    """
    if re.search(r"\barg1\[", source):
        return source, 0
    return _INPUT_READ.subn(r"arg[\1][\2]", source)

_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelPX": 3, "JointModelPY": 4,
          "JointModelPZ": 5, "JointModelRevoluteUnaligned": 6, "JointModelPrismaticUnaligned": 7}

_noticed: set[str] = set()
_libraries: dict[str, str | None] = {}  # key -> library path (None: generating failed), this process
_welded: dict[tuple, tuple] = {}  # (id(tree), root, planar) -> (tree, the welded model at the origin)


def notice(message: str) -> None:
    """Print ``message`` on stderr once per process."""
    if message not in _noticed:
        _noticed.add(message)
        print(f"reactionless: {message}", file=sys.stderr, flush=True)


def enabled() -> bool:
    """False if ``REACTIONLESS_GENERATED`` is ``0`` (or ``false``, ``no``, ``off``)."""
    return os.environ.get("REACTIONLESS_GENERATED", "1").strip().lower() not in ("0", "false", "no", "off")


def cache_dir() -> Path:
    """``$REACTIONLESS_CACHE/generated``, default ``$XDG_CACHE_HOME`` or ``~/.cache``, ``reactionless/generated``."""
    base = os.environ.get("REACTIONLESS_CACHE")
    if not base:
        base = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache"), "reactionless")
    return Path(base) / "generated"


def compiler() -> str | None:
    """The C compiler's path: ``$CC``, else the one Python was built with, else ``cc``; None if not found."""
    for cand in (os.environ.get("CC"), (sysconfig.get_config_var("CC") or "").split(" ")[0], "cc", "gcc"):
        if cand:
            found = shutil.which(cand)
            if found:
                return found
            if os.environ.get("CC") == cand:  # asked for by name, and absent: no silent second choice
                return None
    return None


#: The flags every generated library is compiled with (gcc and clang read them alike). -O2: -O3 gave the same code's
#: speed (docs/benchmarks.md). -ffp-contract=off: no multiply-add is fused where the target has them (aarch64, a
#: compiler whose default target has FMA), so each operation rounds as the engine's own code does.
C_FLAGS = ("-O2", "-ffp-contract=off", "-fPIC", "-shared")


_CPUINFO = "/proc/cpuinfo"


@functools.lru_cache(maxsize=None)
def isa_flags() -> tuple[str, ...]:
    """The instruction-set flags for the generated C on this machine: ``-mavx`` on an x86-64 CPU whose kernel has
    AVX on (Linux's ``/proc/cpuinfo`` lists ``avx`` only then), else none. Read once per process.

    AVX's three-operand encoding makes the generated functions 15-25 % faster (docs/benchmarks.md) and changes no
    bit: AVX has no fused multiply-add (FMA is its own CPU flag, and ``-ffp-contract=off`` would keep it unused),
    the compiler does not reassociate, each operation rounds as before, and glibc's ``sin``/``cos`` are the ones
    it picks for the CPU in any case. The flags are part of the cache key, so a cache shared by machines of other
    CPUs never hands one of them a library it cannot run."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return ()
    try:
        with open(_CPUINFO, encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return ("-mavx",) if "avx" in line.partition(":")[2].split() else ()
    except OSError:
        pass
    return ()


def model_arrays(model: pin.Model, frames: list[int]) -> dict:
    """The engine's ``ModelSpec`` of a Pinocchio model as plain arrays: every joint and body, the frames ``frames``."""
    J = model.njoints - 1
    codes, axes, rot, trans = [], np.zeros((J, 3)), np.zeros((J, 9)), np.zeros((J, 3))
    mass, com, inert = np.zeros(J), np.zeros((J, 3)), np.zeros((J, 9))
    for k, j in enumerate(range(1, model.njoints)):
        name = model.joints[j].shortname()
        if name not in _CODES:
            raise ValueError(f"joint type {name} is not supported by the compiled engine")
        codes.append(_CODES[name])
        if _CODES[name] >= 6:
            axes[k] = np.asarray(model.joints[j].extract().axis, dtype=float)
        M = model.jointPlacements[j]
        rot[k], trans[k] = M.rotation.reshape(9), M.translation
        inertia = model.inertias[j]
        mass[k], com[k], inert[k] = inertia.mass, inertia.lever, inertia.inertia.reshape(9)
    return {
        "parents": [int(model.parents[j]) for j in range(1, model.njoints)], "codes": codes, "axes": axes,
        "rotations": rot, "translations": trans, "masses": mass, "coms": com, "inertias": inert,
        "frame_joints": [int(model.frames[f].parentJoint) for f in frames],
        "frame_rotations": np.array([model.frames[f].placement.rotation.reshape(9) for f in frames]).reshape(-1, 9),
        "frame_translations": np.array([model.frames[f].placement.translation for f in frames]).reshape(-1, 3),
    }


#: Rounding residue (generated.without_residue): entries within this many ulps of zero, relative to their array's
#: scale (1 for the rotations, the largest entry for the translations and centres of mass).
RESIDUE_ULPS = 8


def without_residue(arrays: dict) -> dict:
    """A copy of ``arrays`` (:func:`model_arrays`) with the rounding residue in its placements made exact zeros.

    A URDF's angles and the re-rooting of a tree leave entries like ``cos(pi / 2) = 6e-17`` or ``2.2e-16`` where the
    placement has a zero: ``quadruped-hubrobo``'s joints have 18 of them (16 in rotations). Each costs the generated
    code products that a zero would fold away (its welded ABA: 4525 operations, 3867 without them). Entries of the
    rotations within ``RESIDUE_ULPS`` ulps of 0, and of the translations and centres of mass within as many ulps of
    their array's largest entry, are set to 0. That moves the model by rounding only (a rotation by at most 2e-15), so the
    generated dynamics still agree with the exact model's to rounding: the engine checks the generated terms (M, the
    bias, the tip's Jacobian and position) against Pinocchio's generic algorithms on the exact model before use, and
    the tests check the ABAs too. Masses and inertias are left as they are: their small entries
    (HubRobo's products of inertia, 1e-9 of its moments) are data, not residue.
    """
    out = dict(arrays)
    eps = RESIDUE_ULPS * np.finfo(float).eps
    for key in ("rotations", "frame_rotations", "translations", "frame_translations", "coms"):
        a = np.array(arrays[key], dtype=float)
        scale = 1.0 if key.endswith("rotations") else (float(np.abs(a).max()) if a.size else 0.0)
        a[np.abs(a) <= eps * scale] = 0.0
        out[key] = a
    return out


def canonical_arrays(rooted, tip: str) -> dict:
    """The gripping tree of ``rooted`` (a :class:`~reactionless.model.rooted.RootedModel` with a root joint)
    with its root at the world's origin: the first root joint's placement (``rooted.origin``) made the identity;
    its frames are the two the step reads, the supporting grip and the tip ``tip``. Independent of where the
    phase is rooted."""
    if rooted.nx == 0 or int(rooted.model.parents[1]) != 0:
        raise ValueError("canonical_arrays: a model with a root joint first")
    arrays = model_arrays(rooted.model, [rooted.grip_frames[rooted.root], rooted.grip_frames[tip]])
    arrays["rotations"][0] = np.eye(3).reshape(9)
    arrays["translations"][0] = 0.0
    return arrays


def welded_arrays(rooted) -> dict:
    """The welded tree of ``rooted`` (its supporting gripper held), welded at the world's origin."""
    from .model import rooted as R

    key = (id(rooted.tree), rooted.root, bool(rooted.planar))
    hit = _welded.get(key)
    if hit is None or hit[0] is not rooted.tree:
        if len(_welded) > 64:
            _welded.clear()
        hit = (rooted.tree, model_arrays(R.build_rooted(rooted.tree, rooted.root, fixed=True,
                                                        planar=rooted.planar).model, []))
        _welded[key] = hit
    return hit[1]


def _key(model: dict, fixed: dict | None, flags: tuple[str, ...]) -> str:
    def plain(d):
        return None if d is None else {k: np.asarray(v).tolist() for k, v in sorted(d.items())}

    import casadi

    blob = json.dumps({"version": VERSION, "casadi": casadi.__version__, "model": plain(model),
                       "fixed": plain(fixed), "flags": list(flags)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _codegen():
    try:
        gen = importlib.import_module("reactionless._codegen")
    except ImportError as exc:  # built without casadi, or its library missing at run time
        return None, f"the package was built without its code generator, or casadi is missing ({exc})"
    layout = getattr(gen, "LAYOUT", None)
    if layout != VERSION:  # a generator left from another build would write another layout under this key
        return None, (f"the code generator was built for layout {layout}, this package's is {VERSION} "
                      "(rebuild the package)")
    return gen, ""


def library_for(model: dict, fixed: dict | None, *, name: str = "robot") -> str | None:
    """The path of the compiled library of the generated dynamics of ``model`` (:func:`canonical_arrays`: frame 0
    the supporting grip, 1 the tip) and of the welded tree ``fixed`` if given (:func:`welded_arrays`), made and
    cached at the first call; None (after a notice) if it cannot be."""
    if not enabled():
        return None
    gen, why = _codegen()
    if gen is None:
        notice(f"no generated dynamics: {why}; the engine runs Pinocchio's generic algorithms (same results, slower)")
        return None
    model = without_residue(model)
    fixed = None if fixed is None else without_residue(fixed)
    isa = isa_flags()
    key = _key(model, fixed, C_FLAGS + isa)
    if key in _libraries:
        return _libraries[key]
    target = cache_dir() / f"rl_{key}.so"
    if target.exists():
        _libraries[key] = str(target)
        return str(target)
    cc = compiler()
    if cc is None:
        notice("no generated dynamics: no C compiler found (set CC); the engine runs Pinocchio's generic "
               "algorithms (same results, slower)")
        _libraries[key] = None
        return None
    t0 = time.perf_counter()
    notice(f"generating the dynamics of {name} in C (once per robot; cached in {cache_dir()})")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="rl_gen_", dir=target.parent) as tmp:
            src = os.path.join(tmp, "rl_gen.c")
            gen.generate(model, fixed, src)
            with open(src, encoding="utf-8") as f:
                text, _ = inputs_given(f.read())
            with open(src, "w", encoding="utf-8") as f:
                f.write(text)
            lib = os.path.join(tmp, "rl_gen.so")
            run = subprocess.run([cc, *C_FLAGS, *isa, "-o", lib, src, "-lm"], capture_output=True, text=True)
            if run.returncode != 0 and isa:
                # a compiler that does not take them: the portable code, as correct (kept under the key of the flags
                # asked for, which this machine can run; the compiler's own identity is not part of the key)
                run = subprocess.run([cc, *C_FLAGS, "-o", lib, src, "-lm"], capture_output=True, text=True)
            if run.returncode != 0:
                raise RuntimeError(f"{os.path.basename(cc)} failed: {run.stderr.strip().splitlines()[-1:]}")
            os.replace(lib, target)  # atomic: a parallel worker sees the whole library or none
    except Exception as exc:  # noqa: BLE001 - any failure falls back to the generic algorithms
        notice(f"no generated dynamics for {name}: {exc}; the engine runs Pinocchio's generic algorithms "
               "(same results, slower)")
        _libraries[key] = None
        return None
    notice(f"generated the dynamics of {name} in {time.perf_counter() - t0:.1f} s")
    _libraries[key] = str(target)
    return str(target)
