"""Mutation testing of the physics and study modules, module by module (docs/mutation.md).

Usage (from the repository root, in the venv that has the package installed
with its test extras and ``mutmut``)::

    python tools/mutation.py                 # every module of MODULES
    python tools/mutation.py control study   # some of them
    python tools/mutation.py --report        # only tabulate the last results
    python tools/mutation.py --survivors --report control   # diffs of what is left
    python tools/mutation.py --equivalent NAME --reason "why it cannot change behaviour"
    python tools/mutation.py --sample 100 gait   # 100 more untested mutants, drawn at random
    python tools/mutation.py --retest gait trajectory   # only the earlier survivors, again
    python tools/mutation.py --fresh-map study   # rebuild the map of which tests call which function first

It runs ``mutmut run "reactionless.MODULE.*"`` for each module, then prints, per
module, the mutants killed, survived (and not run, timed out, suspicious),
the survivors listed as equivalent in ``tools/mutation_equivalents.toml``
(each with the reason it cannot change behaviour), and the score

    killed / (all - equivalent)

With ``--sample N`` it tests only N more of each module's mutants not tested yet,
drawn at random (``--seed``): for a module whose full run takes longer than a
session (``gait``, ``trajectory``: every survivor costs all the tests that cover
its function), the score over the tested mutants is then an estimate of the
module's, given with its 95 % (Wilson) interval.

The compiled engine is copied from the installed package into ``src/`` first:
mutmut runs the tests on a mutated copy of ``src/`` (``mutants/src``), and the
fast engine's tests need the extension there.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import random
import re
import shutil
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULES = ("reaction", "control", "dynamics", "simulation", "study", "gait", "surface", "trajectory")
EQUIVALENTS = ROOT / "tools" / "mutation_equivalents.toml"
MUTANTS = ROOT / "mutants" / "src" / "reactionless"  # mutmut's working copy and its verdicts (*.py.meta)
KEPT = ROOT / "tools" / "mutation-results"  # the verdicts, kept in the repository between checkouts
_LINE = re.compile(r"^\s*(reactionless\.(\w+)\.\S+): (.+)$")


def copy_engine() -> None:
    """Put the installed compiled modules (the engine, the code generator, the planner's callbacks) beside the
    sources that mutmut copies, and into its mutated copy (mutmut keeps a file it copied once, so a rebuilt engine
    would not reach it)."""
    target_dir = ROOT / "src" / "reactionless"
    missing = [name for name in ("_engine", "_codegen", "_planner")
               if not (any(target_dir.glob(f"{name}*.so")) or any(target_dir.glob(f"{name}*.pyd")))]
    if missing:
        sys.path = [p for p in sys.path if Path(p or ".").resolve() not in (ROOT, ROOT / "src")]
        for name in missing:
            spec = importlib.util.find_spec(f"reactionless.{name}")
            if spec is None or spec.origin is None:
                if name == "_engine":
                    sys.exit("mutation: the compiled engine is not installed; run `pip install .` first")
                continue
            shutil.copy2(spec.origin, target_dir / Path(spec.origin).name)
    if MUTANTS.exists():
        for built in (*target_dir.glob("_*.so"), *target_dir.glob("_*.pyd")):
            shutil.copy2(built, MUTANTS / built.name)


def mutmut_env() -> dict:
    """The environment of ``mutmut run``: ``PYTHONPATH`` on the mutated copy, so that the tests that start the
    package in a child process (the CLI's) run the active mutant too, not an installed copy."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "mutants" / "src")] + [p for p in (env.get("PYTHONPATH"),) if p])
    # the code generator's module finds CasADi's library by a path relative to its own ($ORIGIN/../casadi, the
    # installed package's neighbour); copied into mutants/src it does not, so its tests failed mutmut's first
    # pass ("failed to collect stats"): the loader is told where CasADi is
    casadi = importlib.util.find_spec("casadi")
    if casadi is not None and casadi.origin:
        lib = str(Path(casadi.origin).parent)
        env["LD_LIBRARY_PATH"] = os.pathsep.join([lib] + [p for p in (env.get("LD_LIBRARY_PATH"),) if p])
    return env


def check_not_editable() -> None:
    """Refuse an editable install of the package: its import hook comes before ``sys.path``, so the tests
    would import the sources in the working tree, never the mutants (every mutant would survive)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        direct = json.loads(distribution("reactionless").read_text("direct_url.json") or "{}")
    except PackageNotFoundError:  # not installed: the tests import mutants/src (PYTHONPATH)
        return
    if direct.get("dir_info", {}).get("editable"):
        sys.exit("mutation: reactionless is installed in editable mode (pip install -e), whose import hook "
                 "hides the mutants; install it with `pip install .` or uninstall it")


def _meta(module: str) -> Path:
    return MUTANTS / f"{module}.py.meta"


def saved_verdicts(module: str) -> dict:
    """``mutant name -> exit code`` (None: not run yet) that mutmut holds for ``module`` now."""
    path = _meta(module)
    if not path.exists():
        return {}
    return json.loads(path.read_text(encoding="utf-8")).get("exit_code_by_key", {})


def restore_results() -> None:
    """Put the verdicts kept in ``tools/mutation-results/`` where mutmut looks for them.

    mutmut keys each verdict by a hash of the mutated function, so a kept verdict
    is reused only for a function that has not changed; a fresh checkout then
    tests only what changed since the results were kept.
    """
    MUTANTS.mkdir(parents=True, exist_ok=True)
    for kept in sorted(KEPT.glob("*.py.meta")):
        target = MUTANTS / kept.name
        if not target.exists():
            shutil.copy2(kept, target)


def save_results(module: str) -> None:
    """Keep ``module``'s verdicts in ``tools/mutation-results/`` (committed with the scores)."""
    if _meta(module).exists():
        KEPT.mkdir(exist_ok=True)
        data = json.loads(_meta(module).read_text(encoding="utf-8"))
        (KEPT / _meta(module).name).write_text(json.dumps(data, indent=0, sort_keys=True) + "\n", encoding="utf-8")


def results() -> dict[str, str]:
    """``mutant name -> status`` from ``mutmut results --all true``."""
    out = subprocess.run(["mutmut", "results", "--all", "true"], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout
    found = {}
    for line in out.splitlines():
        m = _LINE.match(line)
        if m:
            found[m.group(1)] = m.group(3).strip()
    return found


def equivalents() -> dict[str, dict]:
    """The equivalent mutants: ``name -> {"reason", "diff"}`` (the diff's changed lines, to spot stale entries)."""
    if not EQUIVALENTS.exists():
        return {}
    data = tomllib.loads(EQUIVALENTS.read_text(encoding="utf-8"))
    return {name: entry for name, entry in data.get("mutant", {}).items()}


def changed_lines(name: str) -> list[str]:
    """The ``-``/``+`` lines of ``mutmut show NAME``."""
    out = subprocess.run(["mutmut", "show", name], cwd=ROOT, capture_output=True, text=True).stdout
    return [ln.rstrip() for ln in out.splitlines()
            if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]


def _toml_str(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a JSON string is a valid TOML basic string


def add_equivalent(name: str, reason: str) -> None:
    """Record ``name`` as equivalent, with the reason and its diff (to notice when it changes)."""
    if name not in results():
        sys.exit(f"mutation: no mutant {name!r} in the last results")
    lines = changed_lines(name)
    entry = (f"\n[mutant.{_toml_str(name)}]\nreason = {_toml_str(reason)}\n"
             f"diff = [{', '.join(_toml_str(ln) for ln in lines)}]\n")
    if not EQUIVALENTS.exists():
        EQUIVALENTS.write_text("# Surviving mutants that cannot change behaviour (docs/mutation.md), each with the reason.\n"
                               "# Written by `python tools/mutation.py --equivalent NAME --reason ...`.\n",
                               encoding="utf-8")
    if name in equivalents():
        sys.exit(f"mutation: {name} is listed already")
    with EQUIVALENTS.open("a", encoding="utf-8") as fh:
        fh.write(entry)


def report(modules, *, check_equivalents: bool = True) -> tuple[list[dict], list[str]]:
    status = results()
    equiv = equivalents()
    rows, problems = [], []
    for mod in modules:
        mine = {k: v for k, v in status.items() if k.startswith(f"reactionless.{mod}.")}
        counts = Counter(mine.values())
        survivors = sorted(k for k, v in mine.items() if v != "killed")
        eq = [k for k in survivors if k in equiv]
        if check_equivalents:
            for k in eq:
                if changed_lines(k) != equiv[k].get("diff", []):
                    problems.append(f"{k}: listed as equivalent, but its mutation changed; check it again")
        for k, v in mine.items():
            if k in equiv and v == "killed":
                problems.append(f"{k}: listed as equivalent but killed; remove it from the list")
        total = len(mine)
        denom = total - len(eq)
        killed = counts.get("killed", 0)
        score = killed / denom if denom else 1.0
        tested = total - counts.get("not checked", 0)
        judged = tested - len(eq)  # the tested mutants that can change behaviour
        rows.append({"module": mod, "mutants": total, "killed": killed,
                     "equivalent": len(eq), "survived": len(survivors) - len(eq),
                     "not_killed_by_status": dict(sorted((s, c) for s, c in counts.items() if s != "killed")),
                     "score": score, "tested": tested,
                     "score_tested": killed / judged if judged else 1.0,
                     "interval_95": wilson(killed, judged)})
    return rows, problems


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a proportion ``k / n`` (95 % for z = 1.96); (0, 1) for n = 0."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def sample(modules, n: int, seed: int) -> list[str]:
    """``n`` untested mutants of each module (mutmut's verdict None), drawn at random with ``seed``."""
    names = []
    for mod in modules:
        verdicts = saved_verdicts(mod)
        if not verdicts:
            sys.exit(f"mutation: no mutants of {mod} yet; run `python tools/mutation.py {mod}` once (it makes them)")
        untested = sorted(k for k, v in verdicts.items() if v is None)
        names += random.Random(f"{seed}:{mod}").sample(untested, min(n, len(untested)))
    return names


def print_table(rows) -> None:
    print(f"{'module':<12} {'mutants':>7} {'killed':>7} {'equiv.':>7} {'left':>6} {'score':>7} "
          f"{'tested':>7} {'of tested (95 % interval)':>26}")
    for r in rows:
        lo, hi = r["interval_95"]
        print(f"{r['module']:<12} {r['mutants']:>7} {r['killed']:>7} {r['equivalent']:>7} {r['survived']:>6} "
              f"{100 * r['score']:>6.1f}% {r['tested']:>7} {100 * r['score_tested']:>9.1f}% "
              f"({100 * lo:.1f}-{100 * hi:.1f})   {r['not_killed_by_status']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("modules", nargs="*", metavar="MODULE",
                    help=f"modules to mutate (default: all of {', '.join(MODULES)})")
    ap.add_argument("--report", action="store_true", help="only tabulate the results of the last runs")
    ap.add_argument("--survivors", action="store_true", help="also print each surviving, non-equivalent mutant's diff")
    ap.add_argument("--json", metavar="FILE", help="write the table as JSON")
    ap.add_argument("--recheck-equivalents", action="store_true",
                    help="also run the survivors recorded as equivalent again (by default they are not re-run)")
    ap.add_argument("--equivalent", metavar="NAME", help="record mutant NAME as equivalent (with --reason)")
    ap.add_argument("--reason", help="why the --equivalent mutant cannot change behaviour")
    ap.add_argument("--sample", type=int, metavar="N",
                    help="test only N more untested mutants of each module, drawn at random (the score of the "
                         "tested ones estimates the module's)")
    ap.add_argument("--seed", type=int, default=0, help="the --sample draw's seed (default 0)")
    ap.add_argument("--retest", action="store_true",
                    help="run only the modules' earlier survivors (not those recorded as equivalent) again: after "
                         "tests were added to kill them, mutmut's own verdict says so")
    ap.add_argument("--fresh-map", action="store_true",
                    help="forget mutmut's map of which tests call which function (mutants/mutmut-stats.json), so "
                         "that it is made again from the whole suite: the map keeps its old entries, and a "
                         "function split out of an old one is then run against too few tests")
    args = ap.parse_args(argv)
    if args.equivalent:
        if not args.reason:
            ap.error("--equivalent needs --reason")
        add_equivalent(args.equivalent, args.reason)
        return 0
    unknown = sorted(set(args.modules) - set(MODULES))
    if unknown:
        ap.error(f"unknown module(s) {', '.join(unknown)} (use {', '.join(MODULES)})")
    modules = args.modules or list(MODULES)
    if not args.report:
        check_not_editable()
        copy_engine()
        restore_results()
        if args.fresh_map:
            (ROOT / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)
        # One mutmut run for all the modules asked for: each run starts by running the whole suite once
        # (which tests cover which function), several minutes here.
        print(f"mutation: {', '.join('reactionless.' + m for m in modules)}", flush=True)
        # mutmut keeps a survivor's verdict from an earlier run even when tests were
        # added since; the survivors it already had are named again after the run (not with --sample: a
        # sample is for a module too large to run whole, whose survivors cost the most)
        # (not those recorded as equivalent: each costs every test that covers it).
        known = set() if args.recheck_equivalents else set(equivalents())
        earlier = [k for mod in modules for k, v in saved_verdicts(mod).items() if v not in (None, 1) and k not in known]
        if args.retest:
            chosen = earlier
            print(f"mutation: {len(chosen)} earlier survivors again", flush=True)
        else:
            chosen = sample(modules, args.sample, args.seed) if args.sample else [f"reactionless.{mod}.*"
                                                                                 for mod in modules]
        if chosen:
            subprocess.run(["mutmut", "run", *chosen], cwd=ROOT, stdout=subprocess.DEVNULL, env=mutmut_env())
        again = [] if args.sample or args.retest else [k for k in earlier if results().get(k) not in ("killed", None)]
        if again:
            print(f"mutation: {len(again)} earlier survivors again", flush=True)
            subprocess.run(["mutmut", "run", *again], cwd=ROOT, stdout=subprocess.DEVNULL, env=mutmut_env())
        for mod in modules:
            save_results(mod)
    rows, problems = report(modules)
    print_table(rows)
    for p in problems:
        print("mutation:", p)
    if args.survivors:
        equiv = equivalents()
        for name, st in sorted(results().items()):
            if st not in ("killed", "not checked") and name not in equiv and name.split(".")[1] in modules:
                print(f"\n## {name}: {st}")
                print("\n".join(changed_lines(name)))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
