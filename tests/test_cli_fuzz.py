"""The command line never shows a traceback: bad input is exit status 2 and one line, nothing is written.

Two parts:

* **The known cases** (issue 11), each with its own message: TOML nested too
  deeply for the parser (robot file, sidecar, configuration), a negative
  ``--seed``, an ``--out`` that cannot be made, a ``--scheduler`` where
  nothing listens, stdout closed early (``reactionless robot X | head``), an
  internal error (one line and the ``--debug`` hint; ``--debug`` shows the
  traceback).
* **Fuzzing** (hypothesis, derandomized: the same examples on every run):
  planar robot TOMLs, sidecars and their URDF, the four configuration
  formats (planar and spatial walk and experiment), and the flags of every
  command, both as mutated documents (a value replaced, a key deleted or
  added) and as mutated text (bytes inserted or deleted, nesting thousands
  deep). Every call goes through ``cli.main`` in this process, in a fresh
  working folder. The functions that would *run* something (a walk, an
  experiment, a study, ...) are replaced by a stand-in that stops the call
  (:class:`WouldRun`): an input that gets that far passed every check the
  command line makes before running, and counts as valid. Every other input
  must end with exit status 2 and exactly one line on stderr, no
  ``Traceback``; and the working folder (inputs and ``--out`` included) is
  left exactly as it was: nothing is half-written.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from conftest import without_generation_notices
from hypothesis import strategies as st

import reactionless
from reactionless import cli
from reactionless.config import to_dict
from reactionless.crawl import CrawlConfig
from reactionless.experiment import ExperimentConfig
from reactionless.gait import WalkConfig
from reactionless.spatial_experiment import SpatialExperimentConfig
from reactionless.spatial_walk import SpatialWalkConfig

# Deterministic by default (the same examples on every run, no example database). To hunt further:
# REACTIONLESS_FUZZ_EXAMPLES=2000 REACTIONLESS_FUZZ_RANDOM=1 python -m pytest tests/test_cli_fuzz.py
FUZZ = settings(max_examples=int(os.environ.get("REACTIONLESS_FUZZ_EXAMPLES", "100")), deadline=None,
                derandomize=not os.environ.get("REACTIONLESS_FUZZ_RANDOM"), database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
PRESETS = resources.files("reactionless") / "presets"

# ----------------------------------------------------------------------------- harness


class WouldRun(BaseException):
    """Raised by the stand-ins of the functions that run something: the input passed every check before it.

    A BaseException, so that the command line's guard (which catches Exception) lets it through.
    """


RUNNERS = [("reactionless.gait", "walk"), ("reactionless.spatial_walk", "spatial_walk"),
           ("reactionless.experiment", "run_experiment"),
           ("reactionless.spatial_experiment", "run_spatial_experiment"), ("reactionless.study", "run_study"),
           ("reactionless.paper", "run_paper"), ("reactionless.compare", "run_compare"),
           ("reactionless.bench", "run_bench"), ("reactionless.support", "hold_posture"),
           ("reactionless.crawl", "crawl")]
REAL = {(m, n): getattr(importlib.import_module(m), n) for m, n in RUNNERS}


@pytest.fixture(scope="module", autouse=True)
def nothing_runs():
    """In this module every runner stops at :class:`WouldRun` (a test that needs one puts it back)."""
    mp = pytest.MonkeyPatch()

    def stop(*args, **kwargs):
        raise WouldRun

    for module, name in RUNNERS:
        mp.setattr(importlib.import_module(module), name, stop)
    yield
    mp.undo()


@contextlib.contextmanager
def _fd2_captured():
    """What C or C++ code writes to file descriptor 2 (Python's ``sys.stderr`` is redirected apart)."""
    text = io.StringIO()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield text
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text.write(tmp.read().decode("utf-8", "replace"))


def call(argv: list[str]) -> tuple[int | None, str, str]:
    """``cli.main(argv)`` in this process: (exit status, or None if it got to running; stdout; stderr).

    stderr is both Python's ``sys.stderr`` and what compiled code writes to descriptor 2.
    """
    out, err = io.StringIO(), io.StringIO()
    with _fd2_captured() as fd2, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
        except WouldRun:
            code = None
    return code, out.getvalue(), fd2.getvalue() + err.getvalue()


def snapshot(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*"))}


@contextlib.contextmanager
def workspace():
    """A fresh working folder (the current one while inside); yields it; checks nothing in it changed."""
    root = Path(tempfile.mkdtemp(prefix="rl-fuzz-"))
    old = os.getcwd()
    os.chdir(root)
    try:
        (root / "in").mkdir()
        (root / "in" / "afile").write_text("a regular file\n")
        yield root
    finally:
        os.chdir(old)
        shutil.rmtree(root, ignore_errors=True)


def assert_clean_failure(code, err, argv) -> None:
    """Exit 2 and exactly one line on stderr, naming itself, no traceback."""
    assert code == 2, (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    assert err.endswith("\n") and err.count("\n") == 1, (argv, err)
    assert err.startswith("reactionless"), (argv, err)


STATS: list[tuple[int | None, str]] = []  # (exit status, stderr) of every call, for a look at what was tried


def check(argv: list[str], root: Path, *, valid_ok: bool = True) -> int | None:
    """Run ``argv`` in ``root``; bad input must fail cleanly and nothing in ``root`` may change."""
    before = snapshot(root)
    code, out, err = call(argv)
    STATS.append((code, err))
    if code is None or code == 0:
        assert valid_ok, (argv, code, out, err)
        assert "Traceback" not in err, (argv, err)
    else:
        assert_clean_failure(code, err, argv)
        assert out == "", (argv, out)
    assert snapshot(root) == before, f"{argv} wrote into the working folder"
    return code


# ----------------------------------------------------------------------------- TOML documents


def _key(k: str) -> str:
    return json.dumps(k)


def toml_value(v) -> str:
    """``v`` as an inline TOML value (no null in TOML: None is left out by the callers)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items() if x is not None) + "}"
    raise TypeError(v)


def toml_dumps(doc: dict) -> str:
    return "".join(f"{_key(k)} = {toml_value(v)}\n" for k, v in doc.items() if v is not None)


def _strip_none(v):
    if isinstance(v, dict):
        return {k: _strip_none(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_strip_none(x) for x in v]
    return v


NASTY_NUMBERS = [0, -1, 1, 0.0, -0.0, -1.0, 1e-300, -1e-12, 1e300, 2**63, -(2**63) - 1, math.nan, math.inf, -math.inf]
scalars = st.one_of(
    st.sampled_from(NASTY_NUMBERS),
    st.integers(min_value=-(2**64), max_value=2**64),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=6),
    st.sampled_from(["", "rigid", "spring", "paper", "dls", "fast", "reference", "normal", "tangential", "a", "z",
                     "pose", "position", "planar-6dof", "spatial-dual-arm", "x.urdf", "/dev/null", "..", "in"]),
)
values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                      | st.dictionaries(st.text(min_size=1, max_size=5), inner, max_size=3), max_leaves=6)


def paths(doc, prefix=()):
    """Every (container path, key or index) in a parsed document."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from paths(v, prefix + (k,))


def _parent(doc, path):
    for k in path[:-1]:
        doc = doc[k]
    return doc


def mutate(data, doc: dict) -> dict:
    """1-3 mutations of ``doc``: a value replaced (often by a number at an edge), a key deleted or added."""
    doc = json.loads(json.dumps(doc))  # a deep copy (the documents are plain data)
    for _ in range(data.draw(st.integers(1, 3), label="mutations")):
        all_paths = list(paths(doc))
        op = data.draw(st.sampled_from(["replace", "replace", "delete", "add"]), label="op")
        if op == "add" or not all_paths:
            tables = [()] + [p for p in all_paths if isinstance(_parent(doc, p + ("",)), dict)]
            where = data.draw(st.sampled_from(tables), label="table")
            target = _parent(doc, where + ("",))
            target[data.draw(st.text(min_size=1, max_size=8), label="key")] = data.draw(values, label="value")
            continue
        path = data.draw(st.sampled_from(all_paths), label="path")
        parent = _parent(doc, path)
        if op == "delete":
            del parent[path[-1]]
        else:
            parent[path[-1]] = data.draw(values, label="value")
    return doc


def mutate_text(data, text: str) -> bytes:
    """``text`` with bytes inserted, deleted or replaced, a line duplicated, or nesting thousands deep."""
    raw = text.encode()
    op = data.draw(st.sampled_from(["insert", "delete", "truncate", "deep", "duplicate"]), label="text op")
    at = data.draw(st.integers(0, len(raw)), label="at")
    if op == "insert":
        return raw[:at] + data.draw(st.binary(min_size=1, max_size=8), label="bytes") + raw[at:]
    if op == "delete":
        return raw[:at] + raw[at + data.draw(st.integers(1, 40), label="n"):]
    if op == "truncate":
        return raw[:at]
    if op == "deep":
        n = data.draw(st.sampled_from([2, 50, 400, 3000, 20000]), label="depth")
        opener, closer = data.draw(st.sampled_from([("[", "]"), ("{a = ", "}")]), label="nest")
        return f"deep = {opener * n}{closer * n}\n".encode() + raw
    lines = raw.splitlines(keepends=True)
    k = data.draw(st.integers(0, max(0, len(lines) - 1)), label="line")
    return b"".join(lines[: k + 1] + lines[k:])


def preset_doc(name: str) -> tuple[str, dict]:
    text = (PRESETS / f"{name}.toml").read_text(encoding="utf-8")
    return text, tomllib.loads(text)


CONFIGS = {  # command line, default document
    "walk": (["walk"], _strip_none(to_dict(WalkConfig()))),
    "experiment": (["experiment"], _strip_none(to_dict(ExperimentConfig()))),
    "spatial-walk": (["walk", "--robot", "spatial-dual-arm"], _strip_none(to_dict(SpatialWalkConfig()))),
    "crawl": (["walk", "--robot", "quadruped-hubrobo"], _strip_none(to_dict(CrawlConfig()))),
    "spatial-experiment": (["experiment", "--robot", "spatial-dual-arm"],
                           _strip_none(to_dict(SpatialExperimentConfig()))),
}


# ----------------------------------------------------------------------------- the known cases


def _deep(path: Path, depth: int = 5000) -> Path:
    path.write_text("a = " + "[" * depth + "]" * depth + "\n")
    return path


@pytest.mark.parametrize("argv, what", [
    (["robot", "{f}"], "not a robot file"),
    (["experiment", "--config", "{f}", "--out", "o"], "not a configuration file"),
    (["walk", "--config", "{f}", "--out", "o"], "not a configuration file"),
    (["montecarlo", "--config", "{f}", "--out", "o"], "not a configuration file"),
    (["experiment", "--robot", "{f}", "--out", "o"], "not a robot file"),
])
def test_toml_nested_too_deeply_is_one_line_naming_the_file(argv, what):
    with workspace() as root:
        f = _deep(root / "in" / "deep.toml")
        argv = [a.replace("{f}", str(f)) for a in argv]
        check(argv, root, valid_ok=False)
        code, _, err = call(argv)
        assert f"{f}: {what}: arrays or tables nested too deeply to read" in err


def test_a_sidecar_nested_too_deeply_is_named():
    """A sidecar (a TOML with ``urdf``) is sniffed, then read: the deep nesting is reported by the sidecar reader."""
    from reactionless.errors import RobotFileError
    from reactionless.model.urdf import load_sidecar

    with workspace() as root:
        f = root / "in" / "side.toml"
        f.write_text('urdf = "x.urdf"\n' + "a = " + "[" * 5000 + "]" * 5000 + "\n")
        with pytest.raises(RobotFileError, match="nested too deeply"):
            load_sidecar(f)
        check(["robot", str(f)], root, valid_ok=False)


def test_files_that_are_not_text_or_not_files_are_named():
    with workspace() as root:
        bad = root / "in" / "bad.toml"
        bad.write_bytes(b"name = \"\xff\xfe\"\n")
        for argv in (["robot", str(bad)], ["walk", "--config", str(bad)], ["robot", str(root / "in")],
                     ["experiment", "--config", str(root / "in")]):
            check(argv, root, valid_ok=False)
            assert call(argv)[2].startswith(f"reactionless: error: {argv[-1]}: ")


@pytest.mark.parametrize("command", ["walk", "montecarlo"])
@pytest.mark.parametrize("seed", ["-1", "-12345678901234567890", "1.5", "x"])
def test_a_bad_seed_is_refused_before_anything_runs(command, seed):
    with workspace() as root:
        check([command, "--seed", seed, "--out", "o"], root, valid_ok=False)
        assert f"argument --seed: expected a whole number >= 0, got '{seed}'" in call([command, "--seed", seed])[2]
        assert check([command, "--seed", "0", "--out", "o"], root) is None  # 0 is a seed


def test_negative_seeds_are_refused_by_the_library_too(tmp_path):
    """Every function that takes a seed: one ConfigError naming it, before anything is written."""
    from reactionless import gait
    from reactionless.checks import check_seed
    from reactionless.errors import ConfigError

    with pytest.raises(ConfigError, match=r"^seed: must be a whole number >= 0, got -1$"):
        check_seed(-1)
    for bad in (True, 1.0, "1", None):
        with pytest.raises(ConfigError, match="seed: expected a whole number"):
            check_seed(bad)
    assert check_seed(0) == 0 and check_seed(2**70) == 2**70
    with pytest.raises(ConfigError, match="seed"):
        gait.terrain_rng(-1)
    with pytest.raises(ConfigError, match="run"):
        gait.terrain_rng(0, -2)
    calls = [lambda: REAL[("reactionless.gait", "walk")](WalkConfig(cycles=1), seed=-1),
             lambda: REAL[("reactionless.spatial_walk", "spatial_walk")](SpatialWalkConfig(cycles=1), seed=-1),
             lambda: REAL[("reactionless.study", "run_study")](WalkConfig(cycles=1), runs=1, seed=-1,
                                                               out=tmp_path / "s"),
             lambda: REAL[("reactionless.paper", "run_paper")](tmp_path / "p", seed=-1),
             lambda: REAL[("reactionless.compare", "run_compare")](tmp_path / "c", seed=-1)]
    for fn in calls:
        with pytest.raises(ConfigError, match="seed: must be a whole number >= 0, got -1"):
            fn()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["walk"], ["experiment"], ["montecarlo"], ["paper"], ["compare"],
                                  ["walk", "--robot", "spatial-dual-arm"]])
def test_an_output_folder_that_cannot_be_made_is_named(argv):
    with workspace() as root:
        out = root / "in" / "afile" / "sub"
        check([*argv, "--out", str(out)], root, valid_ok=False)
        err = call([*argv, "--out", str(out)])[2]
        assert err == (f"reactionless: error: --out {out}: cannot create this folder: "
                       f"{root / 'in' / 'afile'} is not a folder\n")


@pytest.mark.parametrize("command", ["walk", "montecarlo"])
def test_the_preview_of_a_spatial_walk_is_refused_in_one_line(command):
    with workspace() as root:
        check([command, "--robot", "spatial-dual-arm", "--preview"], root, valid_ok=False)
        code, _, err = call([command, "--robot", "spatial-dual-arm", "--preview"])
        assert code == 2 and err == ("reactionless: error: trajectory.preview: the swing preview is for planar "
                                     "walks only; a spatial walk plans its steps without it\n")


@pytest.mark.parametrize("flags, needle", [(["--axis", "normal"], "no reactionless axis"),
                                          (["--preview"], "planar walks only"),
                                          (["--controller", "paper"], "a crawl runs no-rns or qp"),
                                          (["--cycles", "0"], "--cycles")])
def test_a_crawl_refuses_what_it_does_not_do_in_one_line(flags, needle):
    with workspace() as root:
        check(["walk", "--robot", "quadruped-hubrobo", *flags], root, valid_ok=False)
        code, _, err = call(["walk", "--robot", "quadruped-hubrobo", *flags])
        assert code == 2 and needle in err


def test_montecarlo_default_output_folder_is_checked_too():
    """Without --out the study goes to out/montecarlo-AXIS; an ``out`` that is a file is named."""
    with workspace() as root:
        (root / "out").write_text("")
        check(["montecarlo", "--runs", "1"], root, valid_ok=False)
        assert "out/montecarlo-tangential: cannot create this folder: out is not a folder" in call(
            ["montecarlo", "--runs", "1"])[2]


def test_an_unreachable_scheduler_is_reported_after_the_timeout(monkeypatch):
    """Nothing listens at the address: exit 2 after about --scheduler-timeout seconds, with the address."""
    monkeypatch.setattr(importlib.import_module("reactionless.study"), "run_study",
                        REAL[("reactionless.study", "run_study")])
    with workspace() as root:
        cfg = root / "in" / "tiny.toml"
        cfg.write_text("cycles = 1\nstep_time = 1.0\nsettle_time = 0.5\n")
        t0 = time.perf_counter()
        code, out, err = call(["montecarlo", "--config", str(cfg), "--runs", "1", "--no-progress",
                               "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "0.5", "--out", "mc"])
        wall = time.perf_counter() - t0
    assert code == 2 and out == ""
    assert err == "reactionless: error: scheduler tcp://127.0.0.1:1: no Dask scheduler answered within 0.5 s\n"
    assert wall < 20.0
    with workspace() as root:
        code, _, err = call(["montecarlo", "--scheduler", "nonsense", "--runs", "1", "--out", "mc"])
        assert code == 2 and "scheduler 'nonsense': not a Dask scheduler address" in err


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "x", ""])
def test_a_bad_scheduler_timeout_is_refused(value):
    for command in ("montecarlo", "paper"):
        code, _, err = call([command, "--scheduler-timeout", value])
        assert code == 2 and err.count("\n") == 1
        assert f"argument --scheduler-timeout: expected a number of seconds > 0, got '{value}'" in err


def test_a_closed_stdout_is_quiet():
    """``reactionless robot X | head``: no traceback, nothing on stderr, exit status 141 (128 + SIGPIPE)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(reactionless.__file__).resolve().parents[1]) + os.pathsep + env.get("PYTHONPATH", "")
    for args in (["robot", "--list"], ["robot", "spatial-dual-arm"]):
        proc = subprocess.Popen([sys.executable, "-m", "reactionless", *args], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, env=env)
        proc.stdout.close()  # the reader is gone before the first line
        err = proc.stderr.read().decode()
        assert proc.wait(timeout=60) == cli.EXIT_BROKEN_PIPE, err
        assert err == ""


def test_a_broken_pipe_in_process_returns_141(monkeypatch):
    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(cli, "_robot", broken)  # the parser is built at each call: it takes the stand-in
    assert call(["robot", "x"]) == (cli.EXIT_BROKEN_PIPE, "", "")


def test_an_internal_error_is_one_line_with_the_debug_hint(monkeypatch):
    def bug(args):
        raise ValueError("boom\nsecond line")

    monkeypatch.setattr(cli, "_robot", bug)
    code, out, err = call(["robot", "planar-6dof"])
    assert code == cli.EXIT_INTERNAL == 1 and out == ""
    assert err == ("reactionless: error: internal error in reactionless robot: ValueError: boom second line "
                   "(run again with --debug to see the traceback)\n")
    for argv in (["--debug", "robot", "planar-6dof"], ["robot", "--debug", "planar-6dof"]):
        with pytest.raises(ValueError, match="boom"):
            call(argv)


def test_debug_shows_the_traceback_of_bad_input_too():
    from reactionless.errors import RobotFileError

    with pytest.raises(RobotFileError, match="neither a preset"):
        call(["--debug", "robot", "no-such-robot"])
    assert call(["robot", "no-such-robot"])[0] == 2


def test_an_os_error_names_the_file(monkeypatch):
    def unwritable(args):
        raise PermissionError(13, "Permission denied", "/some/file.csv")

    monkeypatch.setattr(cli, "_robot", unwritable)
    assert call(["robot", "x"]) == (2, "", "reactionless: error: /some/file.csv: Permission denied\n")


@pytest.mark.parametrize("argv", [["walk", "--bogus"], ["nonsense"], [], ["walk", "--cycles", "x"],
                                  ["walk", "--controller", "nope"], ["walk", "--log-every", "0"],
                                  ["experiment", "--log-every", "1.5"], ["paper", "--log-every", "-2"]])
def test_argparse_errors_are_one_line(argv):
    with workspace() as root:
        check(argv, root, valid_ok=False)


def _bad_urdf(root: Path, old: str, new: str | bytes) -> Path:
    """The spatial-dual-arm sidecar in ``root/in`` with its URDF's first ``old`` replaced."""
    f, _, urdf = _copy_robot(root, "spatial-dual-arm")
    f.write_text((PRESETS / "spatial-dual-arm.toml").read_text(encoding="utf-8"), encoding="utf-8")
    data = urdf.encode().replace(old.encode(), new if isinstance(new, bytes) else new.encode(), 1)
    (root / "in" / "spatial-dual-arm.urdf").write_bytes(data)
    return f


@pytest.mark.parametrize("old, new, needle", [
    ('velocity="', 'velocity="x', "velocity value (x"),  # urdfdom wrote 6 lines to fd 2, then Pinocchio raised
    ('<origin xyz="0 0 0"', '<origin xyz="0"', "Parser found 1 elements but 3 expected"),  # urdfdom went on
    ("<robot", b"\x80<robot", "the URDF is not UTF-8 text"),  # UnicodeDecodeError (exit 1)
    ('ixx="0.001733333333" ixy="0"', 'ixx="1e308" ixy="-1e308"', "too large to compute with"),  # LinAlgError
])
def test_what_the_fuzzing_found_in_urdfs(old, new, needle):
    with workspace() as root:
        f = _bad_urdf(root, old, new)
        check(["robot", str(f)], root, valid_ok=False)
        assert needle in call(["robot", str(f)])[2]


@pytest.mark.parametrize("argv, text, needle", [
    (["walk"], "[terrain]\nlength = 1e300\n", "more than a terrain may have"),  # ValueError deep in numpy
    (["walk", "--robot", "spatial-dual-arm"], "[terrain]\nwidth = 1e300\n", "terrain.width: at most 1000 m"),
    (["walk", "--robot", "spatial-dual-arm"], "[terrain]\nwidth = 999\nlength = 999\n", "more than a terrain may have"),
    (["experiment"], "[flexible]\nstiffness = [0, []]\n", "flexible.stiffness"),
    (["walk", "--robot", "spatial-dual-arm"], "[terrain]\nmax_height_step = 1e300\n", "terrain.max_height_step"),
    (["walk", "--robot", "quadruped-hubrobo"], "stride = 1e300\n", "longer than the terrain"),
    (["experiment"], "support_tangent_deg = nan\n", "expected a finite number"),  # IndexError after the run
    (["experiment"], "support_pose = [inf, 0.0, -90.0]\n", "support_pose[0]: expected a finite number"),
    (["experiment"], "target_posture_deg = 1e400\n", "expected a finite number"),
])
def test_what_the_fuzzing_found_in_configurations(argv, text, needle):
    with workspace() as root:
        f = root / "in" / "c.toml"
        f.write_text(text)
        check([*argv, "--config", str(f), "--out", "o"], root, valid_ok=False)
        assert needle in call([*argv, "--config", str(f), "--out", "o"])[2]


def test_a_far_spatial_target_is_refused_without_an_overflow_warning():
    with pytest.MonkeyPatch.context() as mp, workspace() as root:
        mp.setattr(importlib.import_module("reactionless.spatial_experiment"), "run_spatial_experiment",
                   REAL[("reactionless.spatial_experiment", "run_spatial_experiment")])
        f = root / "in" / "far.toml"
        f.write_text("target_offset = [1e300, 0.0, 0.0]\n")
        argv = ["experiment", "--robot", "spatial-dual-arm", "--config", str(f), "--out", "o"]
        check(argv, root, valid_ok=False)
        assert "is out of reach" in call(argv)[2]


def test_a_warning_is_one_line(monkeypatch):
    import warnings

    def warns(args):
        warnings.warn("something odd\nover two lines", RuntimeWarning)
        return 0

    monkeypatch.setattr(cli, "_robot", warns)
    assert call(["robot", "x"]) == (0, "", "reactionless: warning: RuntimeWarning: something odd over two lines\n")


# ----------------------------------------------------------------------------- fuzzing


@FUZZ
@given(data=st.data(), name=st.sampled_from(["air-floating", "planar-6dof"]), text_level=st.booleans())
def test_fuzz_planar_robot_files(data, name, text_level):
    text, doc = preset_doc(name)
    with workspace() as root:
        f = root / "in" / "robot.toml"
        if text_level:
            f.write_bytes(mutate_text(data, text))
        else:
            f.write_text(toml_dumps(mutate(data, doc)), encoding="utf-8")
        check(["robot", str(f)], root)
        check(["experiment", "--robot", str(f), "--out", "o"], root)


def _copy_robot(root: Path, name: str) -> tuple[Path, dict, str]:
    urdf = (PRESETS / f"{name}.urdf").read_text(encoding="utf-8")
    (root / "in" / f"{name}.urdf").write_text(urdf, encoding="utf-8")
    return root / "in" / "robot.toml", preset_doc(name)[1], urdf


_NUMBER_ATTR = re.compile(r'(?<=")[-+0-9.eE ]+(?=")')


@FUZZ
@given(data=st.data(), name=st.sampled_from(["spatial-dual-arm", "quadruped-hubrobo"]),
       part=st.sampled_from(["sidecar", "sidecar-text", "urdf-numbers", "urdf-text"]))
def test_fuzz_sidecars_and_their_urdf(data, name, part):
    with workspace() as root:
        f, doc, urdf = _copy_robot(root, name)
        text = (PRESETS / f"{name}.toml").read_text(encoding="utf-8")
        if part == "sidecar":
            text = toml_dumps(mutate(data, doc))
        elif part == "sidecar-text":
            text = mutate_text(data, text).decode("utf-8", "replace")
        elif part == "urdf-numbers":  # a number attribute (mass, inertia, origin, axis, limit) replaced
            spans = [m.span() for m in _NUMBER_ATTR.finditer(urdf)]
            for _ in range(data.draw(st.integers(1, 3), label="numbers")):
                a, b = data.draw(st.sampled_from(spans), label="span")
                new = data.draw(st.sampled_from(["0", "-1", "nan", "inf", "1e308", "", "1 2", "x", "1e-300",
                                                 "-0.001 0 0", "0 0 0", "1 1 1 1"]), label="number")
                urdf = urdf[:a] + new.ljust(b - a)[: max(b - a, len(new))] + urdf[b:]
                spans = [m.span() for m in _NUMBER_ATTR.finditer(urdf)] or [(0, 0)]
            (root / "in" / f"{name}.urdf").write_text(urdf, encoding="utf-8")
        else:
            (root / "in" / f"{name}.urdf").write_bytes(mutate_text(data, urdf))
        f.write_text(text, encoding="utf-8")
        check(["robot", str(f)], root)


@FUZZ
@given(data=st.data(), kind=st.sampled_from(sorted(CONFIGS)), text_level=st.booleans())
def test_fuzz_configuration_files(data, kind, text_level):
    argv, doc = CONFIGS[kind]
    with workspace() as root:
        f = root / "in" / "config.toml"
        if text_level:
            f.write_bytes(mutate_text(data, toml_dumps(doc)))
        else:
            f.write_text(toml_dumps(mutate(data, doc)), encoding="utf-8")
        check([*argv, "--config", str(f), "--out", "o", "--no-figures"], root)


@FUZZ
@given(data=st.data(), kind=st.sampled_from(sorted(CONFIGS)))
def test_fuzz_partial_configuration_files(data, kind):
    """A few sections or keys of the defaults, some replaced: the shape a user's file usually has."""
    argv, doc = CONFIGS[kind]
    keys = data.draw(st.lists(st.sampled_from(sorted(doc)), min_size=1, max_size=3, unique=True), label="keys")
    part = {k: doc[k] for k in keys}
    with workspace() as root:
        f = root / "in" / "config.toml"
        f.write_text(toml_dumps(mutate(data, part)), encoding="utf-8")
        check([*argv, "--config", str(f), "--out", "o"], root)


FLAG_VALUES = ["0", "1", "2", "-1", "-0", "1.5", "1e3", "nan", "inf", "", "x", "--", "normal", "tangential",
               "t1,t2", "moment", "force", "all", "sideways", "paper", "dls", "no-rns", "fast", "reference",
               "planar-6dof", "air-floating", "spatial-dual-arm", "quadruped-hubrobo", "no-such-robot",
               "tcp://", "a" * 300, "in", "in/afile", "in/afile/sub", "in/missing.toml", "in/deep.toml",
               "in/valid.toml"]
FLAGS = {  # flag: takes a value
    "walk": {"--robot": 1, "--axis": 1, "--controller": 1, "--seed": 1, "--cycles": 1, "--config": 1, "--engine": 1,
             "--out": 1, "--no-figures": 0, "--strict": 0, "--log-every": 1, "--preview": 0},
    "experiment": {"--no-rns": 0, "--controller": 1, "--config": 1, "--robot": 1, "--axis": 1, "--engine": 1,
                   "--out": 1, "--no-figures": 0, "--strict": 0, "--log-every": 1},
    "montecarlo": {"--robot": 1, "--axis": 1, "--controller": 1, "--seed": 1, "--cycles": 1, "--config": 1,
                   "--engine": 1, "--runs": 1, "--workers": 1, "--scheduler": 1, "--scheduler-timeout": 1,
                   "--out": 1, "--no-progress": 0, "--preview": 0},
    "paper": {"--out": 1, "--runs": 1, "--cycles": 1, "--workers": 1, "--scheduler": 1, "--scheduler-timeout": 1,
              "--no-progress": 0, "--log-every": 1},
    "compare": {"--out": 1, "--runs": 1, "--cycles": 1, "--workers": 1, "--no-progress": 0},
    "bench": {"--json": 1, "--repeats": 1, "--runs": 1, "--no-studies": 0, "--workers": 1, "--robot": 1},
    "robot": {"--list": 0},
    "stand": {"--robot": 1, "--grippers": 1, "--gravity": 1, "--contact": 1, "--json": 1},
}


@FUZZ
@given(data=st.data(), command=st.sampled_from(sorted(FLAGS) + ["nonsense"]))
def test_fuzz_flags(data, command):
    """Random flags and values (edges, garbage, files that are not what they should be) for every command."""
    flags = FLAGS.get(command, {"--x": 1})
    argv = [command]
    for flag in data.draw(st.lists(st.sampled_from(sorted(flags) + ["--bogus"]), max_size=5), label="flags"):
        argv.append(flag)
        if flags.get(flag, 0):
            argv.append(data.draw(st.sampled_from(FLAG_VALUES), label=flag))
    if command == "robot" and data.draw(st.booleans(), label="spec"):
        argv.append(data.draw(st.sampled_from(FLAG_VALUES), label="spec"))
    with workspace() as root:
        _deep(root / "in" / "deep.toml", 3000)
        (root / "in" / "valid.toml").write_text("cycles = 1\n")
        code = check(argv, root)
        if code is None or code == 0:  # valid: no flag value was refused, so argparse took them all
            assert "--bogus" not in argv and command != "nonsense"


TINY = {"experiment": {"control_time": 0.05, "measure_time": 0.06},
        "spatial-experiment": {"control_time": 0.05, "measure_time": 0.06},
        "walk": {"cycles": 1, "step_time": 0.2, "settle_time": 0.05},
        "crawl": {"cycles": 1, "step_time": 0.2, "settle_time": 0.05}}
# kept: the run stays short (dt is not made tiny, the walk not long)
FIXED = {"control_time", "measure_time", "dt", "robot", "cycles", "step_time", "settle_time"}


@settings(FUZZ, max_examples=max(1, FUZZ.max_examples // 2))
@given(data=st.data(), kind=st.sampled_from(sorted(TINY)))
def test_fuzz_short_experiments_that_really_run(data, kind):
    """Mutated numbers of a short experiment's or walk's configuration, run for real: exit 0 (it ran, whatever
    its outcome) or 2 (refused, one line); only ``--out`` is written."""
    with pytest.MonkeyPatch.context() as mp:
        for module, name in (("reactionless.experiment", "run_experiment"), ("reactionless.gait", "walk"),
                             ("reactionless.spatial_experiment", "run_spatial_experiment"),
                             ("reactionless.crawl", "crawl")):
            mp.setattr(importlib.import_module(module), name, REAL[(module, name)])
        _short_experiment(data, kind)


def _short_experiment(data, kind):
    argv, doc = CONFIGS[kind]
    doc = json.loads(json.dumps(doc)) | TINY[kind]
    numbers = [p for p in paths(doc) if p[-1] not in FIXED and isinstance(_parent(doc, p)[p[-1]], (int, float))
               and not isinstance(_parent(doc, p)[p[-1]], bool)]
    for path in data.draw(st.lists(st.sampled_from(numbers), min_size=1, max_size=3), label="numbers"):
        old = _parent(doc, path)[path[-1]]
        _parent(doc, path)[path[-1]] = data.draw(st.sampled_from(NASTY_NUMBERS + [old * 10, old * -1, old * 0.1]),
                                                 label=str(path))
    with workspace() as root:
        f = root / "in" / "config.toml"
        f.write_text(toml_dumps(doc), encoding="utf-8")
        before = snapshot(root)
        code, out, err = call([*argv, "--config", str(f), "--out", "o", "--no-figures"])
        assert code in (0, 2), (doc, code, err)
        assert "Traceback" not in err
        if code == 2:
            assert_clean_failure(code, err, doc)
            assert snapshot(root) == before
        else:
            assert without_generation_notices(err) == "", (doc, err)
            after = snapshot(root)
            assert {k for k in after if not k.startswith("o")} == set(before)
            assert {k for k in after if k.startswith("o")} >= {"o", "o/summary.json"}
