"""``reactionless paper``: every result of the paper, regenerated into one folder.

Writes, under ``DIR``:

* ``experiment-rns/`` and ``experiment-no-rns/``: the air-floating experiment
  with and without reactionless control (section 4, Figs. 5-7);
* ``experiment-comparison.png``: Fig. 6 (a) and (b) side by side;
* ``montecarlo-tangential/`` and ``montecarlo-normal/``: the 50-terrain studies
  (section 5), resumable;
* ``walk-tangential/`` and ``walk-normal/``: one walk each on terrain 0 of the
  study (Figs. 8-13) with its animation, made in a process of their own beside
  the experiments and the studies (:class:`_Walker`; here after the studies when
  the run is serial);
* ``outcomes.png``: outcome counts of both studies;
* ``index.md``: each figure beside the paper's claim it tests, and the
  comparison table;
* ``report.html``: the same as one self-contained page (figures embedded, the
  configuration, every study's runs, the software versions), and a
  ``report.html`` in each walk and study folder (:mod:`reactionless.report`).
"""

from __future__ import annotations

import json
import multiprocessing
import time
from pathlib import Path
from typing import Any

from .checks import check_seed, check_whole
from .experiment import ExperimentConfig, run_experiment
from .gait import WalkConfig, walk
from .study import check_workers, run_study, shared_cluster

__all__ = ["run_paper", "paper_sections"]

PAPER_COUNTS = {"tangential": {"diverged": 50, "runs": 50}, "normal": {"diverged": 8, "runs": 50}}


def run_paper(out: str | Path = "out/paper", *, runs: int = 50, cycles: int = 8, seed: int = 0,
              workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              log=print, scheduler_timeout: float = 5.0, log_every: int = 1) -> dict[str, Any]:
    """Regenerate the paper's results into ``out``; returns the index's data.

    ``log_every``: the experiments' and walks' ``timeseries.csv`` keep every ``log_every``-th sample
    (figures and summaries use every sample). ``scheduler_timeout``: see :func:`reactionless.study.run_study`.
    """
    check_seed(seed, "seed")
    check_whole(log_every, "log_every", minimum=1)
    check_workers(workers)  # before anything starts
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from . import plotting

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    configs = {axis: WalkConfig(cycles=cycles).with_control(axis=axis) for axis in ("tangential", "normal")}
    jobs = [(axis, cfg, seed, str(out / f"walk-{axis}"), log_every) for axis, cfg in configs.items()]
    # the two walks run beside the experiments and the studies in a process of their own, unless the run is
    # serial (workers == 0): then after the studies, here
    walker = None if workers == 0 else _Walker(jobs)
    exp, studies = {}, {}
    try:
        for tag, cfg in (("rns", ExperimentConfig()), ("no-rns", ExperimentConfig().with_control(controller="no-rns"))):
            t = time.perf_counter()
            exp[tag] = run_experiment(cfg)
            exp[tag].write(out / f"experiment-{tag}", log_every=log_every)
            timings[f"experiment-{tag}"] = time.perf_counter() - t
            log(f"experiment {tag}: {exp[tag].outcome.value}, peak tangential "
                f"{exp[tag].peak_reaction()['tangential']:.3e} N")
        plotting.experiment_comparison(exp["no-rns"], exp["rns"], out / "experiment-comparison.png")
        with shared_cluster(workers, scheduler) as address:  # both studies on one cluster: it starts once
            for axis, cfg in configs.items():
                t = time.perf_counter()
                studies[axis] = run_study(cfg, runs=runs, seed=seed, out=out / f"montecarlo-{axis}",
                                          workers=workers, scheduler=address, scheduler_timeout=scheduler_timeout,
                                          progress=progress)
                timings[f"montecarlo-{axis}"] = time.perf_counter() - t
                log(f"montecarlo {axis}: {studies[axis].outcomes()}")
        walked = walker.results() if walker is not None else _walks(jobs)
    finally:
        if walker is not None:
            walker.stop()
    for axis, (_, seconds) in walked.items():
        timings[f"walk-{axis}"] = seconds
    walks = {axis: record for axis, (record, _) in walked.items()}  # each walk's record
    plotting.study_outcomes({a: s.outcomes() for a, s in studies.items()}, PAPER_COUNTS, out / "outcomes.png")
    timings["total"] = time.perf_counter() - t0
    sections = paper_sections(exp, studies, walks, timings, runs)
    (out / "index.md").write_text(_index(sections), encoding="utf-8")
    data = {
        "experiment": {k: v.summary() for k, v in exp.items()},
        "montecarlo": {k: v.summary() for k, v in studies.items()},
        "walks": walks,
        "timings_s": timings,
    }
    (out / "paper.json").write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    _write_reports(out, sections, data, studies)
    return data


def _walks(jobs) -> dict[str, tuple[dict, float]]:
    """The paper's walks: for each ``(axis, config, seed, folder, log_every)``, the walk on terrain 0 of the study,
    written into ``folder`` (its figures, animation and samples); ``{axis: (its record, seconds)}``."""
    done = {}
    for axis, cfg, seed, folder, log_every in jobs:
        t = time.perf_counter()
        result = walk(cfg, seed=seed, run=0)
        result.write(folder, log_every=log_every)
        done[axis] = (result.record(), time.perf_counter() - t)
    return done


def _walks_to(jobs, conn) -> None:
    """:func:`_walks` in :class:`_Walker`'s process: ``("ok", answer)`` sent on ``conn``, or ``("error", exception,
    its traceback)`` (an exception that would not arrive whole: a RuntimeError with its message)."""
    import os
    import pickle
    import threading
    import traceback

    from ._memory import keep_freed_memory

    parent = multiprocessing.parent_process()
    if parent is not None:  # a parent killed outright (no stop()) ends this process too
        threading.Thread(target=lambda: (parent.join(), os._exit(1)), daemon=True).start()
    keep_freed_memory()  # as the CLI's own process does (reactionless._memory)
    try:
        message = ("ok", _walks(jobs))
    except BaseException as exc:  # noqa: BLE001 - re-raised in the parent (_Walker.results)
        tb = traceback.format_exc()
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:  # noqa: BLE001 - it would not arrive whole: its words do
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        message = ("error", exc, tb)
    conn.send(message)
    conn.close()


class _Walker:
    """:func:`_walks` in a process of its own (spawned: nothing of this one's state is shared), started before the
    studies and collected after them.

    The walks are one core's work (about 14 s in a full run, most of it their figures, animation and CSV) that
    would otherwise wait for the studies and then leave the cluster's workers idle; beside the studies they take
    the time the studies leave between runs and their share of the cores. Their results are the same to the bit
    (the same code on the same inputs). The process ignores Ctrl-C (this one stops it, :meth:`stop`) and ends when
    this one does. As with Dask's local cluster, a script that calls :func:`run_paper` must guard its entry point
    (``if __name__ == "__main__":``): the new interpreter imports the script's module.
    """

    def __init__(self, jobs):
        import signal
        import threading

        ctx = multiprocessing.get_context("spawn")
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_walks_to, args=(jobs, send), name="reactionless-paper-walks", daemon=True)
        # started with SIGINT ignored, which the new interpreter keeps: a Ctrl-C reaches this process only
        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            self._proc.start()
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        send.close()  # the child holds the only sending end: its exit ends recv() with EOFError
        self.exitcode: int | None = None  # set by stop()

    def results(self) -> dict[str, tuple[dict, float]]:
        """The walks' ``{axis: (record, seconds)}``; the exception they raised, raised here (with their
        traceback as its note)."""
        try:
            message = self._recv.recv()
        except EOFError:
            self._proc.join()
            raise RuntimeError(f"the paper's walks: their process ended without an answer (exit code "
                               f"{self._proc.exitcode})") from None
        self._proc.join()
        if message[0] == "error":
            _, exc, tb = message
            exc.add_note(f"in the paper's walks' process:\n{tb}")
            raise exc
        return message[1]

    def stop(self) -> None:
        """End the process if it still runs (an error or an interrupt in the studies); ``exitcode`` its code."""
        if self.exitcode is not None:
            return
        if self._proc.is_alive():
            self._proc.terminate()
        self._proc.join()
        self.exitcode = self._proc.exitcode
        self._recv.close()
        self._proc.close()


def _write_reports(out: Path, sections: list[dict], data: dict, studies: dict) -> None:
    """``report.html`` of each walk, of each study (run 0 links to the walk of its terrain), and of the whole."""
    from .report import write_paper_report, write_study_report, write_walk_report

    for axis, study in studies.items():
        write_walk_report(out / f"walk-{axis}", back="../report.html")
        write_study_report(out / f"montecarlo-{axis}", study.summary(), study.rows,
                           run_links={0: f"../walk-{axis}/report.html"})
    write_paper_report(out, sections, data, studies={a: s.rows for a, s in studies.items()},
                       run_links={a: {0: f"walk-{a}/report.html"} for a in studies})


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def paper_sections(exp, studies, walks, timings, runs) -> list[dict]:
    """The paper's claims beside this run's numbers and figures, as data: ``index.md`` (:func:`_index`) and
    ``report.html`` (:func:`reactionless.report.write_paper_report`) are both rendered from it.

    A section is ``{"title", "level", "blocks"}`` (the first one, level 1, is the page's title and preamble). A
    block is ``{"text": str}`` (a paragraph; Markdown's inline code allowed), ``{"table": [header, *rows]}``,
    or ``{"claim": str, "figures": [(path, caption), ...]}``: the figures, relative to the output folder, that
    test the claim. ``exp``: the experiments' results by tag; ``studies``: the studies' by axis; ``walks``: each
    axis's walk record (:meth:`~reactionless.gait.WalkResult.record`); ``timings``: seconds by part.
    """
    rns, base = exp["rns"], exp["no-rns"]
    pr, pb = rns.peak_reaction(), base.peak_reaction()
    ratio = pr["tangential"] / pb["tangential"] if pb["tangential"] else float("nan")
    sections = [
        {"title": "The paper's results, regenerated", "level": 1, "blocks": [
            {"text": "Generated by `reactionless paper`. Numbers are this run's; the paper's claims are quoted "
                     "beside them."}]},
        {"title": "Air-floating experiment (paper section 4)", "level": 2, "blocks": [
            {"table": [
                ["", "paper", "this run, no RNS", "this run, RNS"],
                ["peak reaction along the reactionless axis (F_y)", "about 0.5 N without, near zero with (hardware)",
                 f"{_fmt(pb['tangential'])} N", f"{_fmt(pr['tangential'])} N (ratio {ratio:.2e})"],
                ["peak normal reaction", "not given", f"{_fmt(pb['normal'])} N", f"{_fmt(pr['normal'])} N"],
                ["peak moment", "not given", f"{_fmt(pb['moment'])} N m", f"{_fmt(pr['moment'])} N m"],
                ["final tip error", "tip follows the ellipse", f"{1000 * base.final_errors()[0]:.3f} mm",
                 f"{1000 * rns.final_errors()[0]:.3f} mm"],
                ["final posture error", "posture follows", f"{base.final_errors()[1] * 57.2958:.3f} deg",
                 f"{rns.final_errors()[1] * 57.2958:.3f} deg"],
            ]},
            {"claim": "Claim (Fig. 6): reactionless control keeps F_y near zero. Test:",
             "figures": [("experiment-comparison.png", "reactions without and with RNS")]},
            {"claim": "Claim (Fig. 5, 7): the tip follows the ellipse and the posture with RNS. Test:",
             "figures": [("experiment-rns/motion_sequence.png", "motion"), ("experiment-rns/tip_path.png", "tip"),
                         ("experiment-rns/posture.png", "posture")]},
            {"text": "Our reactions are those of a rigid simulated robot: no joint elasticity, so no vibration, and "
                     "the no-RNS peak is far below the paper's 0.5 N measured on hardware (see "
                     "docs/paper-comparison.md)."},
        ]},
    ]
    table = [["axis", "paper: diverged", "this run: completed", "diverged", "target not reached"]]
    for axis in ("tangential", "normal"):
        o = studies[axis].outcomes()
        table.append([axis, f"{PAPER_COUNTS[axis]['diverged']} of {PAPER_COUNTS[axis]['runs']}",
                      str(o.get("completed", 0)), str(o.get("diverged", 0)), str(o.get("target_not_reached", 0))])
    sections.append({"title": f"Rough-terrain study (paper section 5), {runs} terrains, seed 0", "level": 2,
                     "blocks": [{"table": table},
                                {"claim": "Claim: the reactionless axis decides whether the robot can keep walking; "
                                          "tangential diverges, normal mostly completes. Test:",
                                 "figures": [("outcomes.png", "outcomes")]}]})
    for axis, (fa, fb, fc) in (("tangential", (8, 9, 10)), ("normal", (11, 12, 13))):
        rec = walks[axis]
        sections.append({
            "title": f"One walk, axis {axis} (paper Figs. {fa}-{fc}), terrain 0: {rec['outcome']} after "
                     f"{rec['steps_completed']} of {rec['steps_planned']} steps, min w {rec['min_w']:.3g}",
            "level": 3, "blocks": [
                {"claim": f"Claim (Fig. {fa}): the robot walks the terrain by alternating its grippers. Test:",
                 "figures": [(f"walk-{axis}/motion_sequence.png", "sequence")]},
                {"claim": f"Claim (Figs. {fb}, {fc}): the reaction along the axis stays near zero; the walk ends "
                          "where w falls to zero. Test:",
                 "figures": [(f"walk-{axis}/reactions.png", "reactions"),
                             (f"walk-{axis}/manipulability.png", "manipulability")]},
                {"claim": "", "figures": [(f"walk-{axis}/walk.gif", "animation")]},
            ]})
    sections.append({"title": "Wall time", "level": 2,
                     "blocks": [{"text": "The walks run in a process of their own beside the experiments and the "
                                         "studies (unless the run is serial): their times overlap theirs."},
                                {"table": [["part", "s"]] + [[k, f"{v:.1f}"] for k, v in timings.items()]}]})
    return sections


def _index(sections: list[dict]) -> str:
    """``index.md``: the sections of :func:`paper_sections` in Markdown."""
    lines: list[str] = []
    for section in sections:
        lines += ["#" * section["level"] + " " + section["title"], ""]
        for block in section["blocks"]:
            if "table" in block:
                header, *rows = block["table"]
                lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
                lines += ["| " + " | ".join(row) + " |" for row in rows]
            elif "figures" in block:
                if block["claim"]:
                    lines += [block["claim"], ""]
                lines += [" ".join(f"![{alt}]({path})" for path, alt in block["figures"])]
            else:
                lines.append(block["text"])
            lines.append("")
    return "\n".join(lines)
