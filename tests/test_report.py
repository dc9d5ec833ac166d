"""``report.html`` of ``walk``, ``montecarlo`` and ``paper``: self-contained, every figure there, every link resolves.

Each page is parsed (``html.parser``): every ``<img>`` must be a ``data:image/png;base64`` URI that decodes to a
valid PNG (Pillow), every ``src``/``href`` must be a data URI, an anchor, or a relative path to a file that
exists beside the page (no ``http(s)://`` or protocol-relative address: the page opens offline), and every PNG
figure the command wrote must be embedded, byte for byte. The runs are the test suite's short ones; ``paper``
runs its real code on shortened experiment and walk settings (its own are minutes long).
"""

from __future__ import annotations

import base64
import io
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from reactionless import paper, report, study
from reactionless.cli import main
from reactionless.experiment import ExperimentConfig
from reactionless.errors import ConfigError
from reactionless.gait import WalkConfig


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images: list[dict] = []
        self.refs: list[tuple[str, str, str]] = []  # (tag, attribute, value)
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.images.append(a)
        for key in ("src", "href"):
            if key in a:
                self.refs.append((tag, key, a[key]))

    def handle_data(self, data):
        self.text.append(data)


def check_page(path: Path) -> tuple[_Page, dict[str, bytes]]:
    """Parse the page and check it (see the module's docstring); returns it and its images by title."""
    html = path.read_text(encoding="utf-8")
    page = _Page()
    page.feed(html)
    page.close()
    assert html.startswith("<!DOCTYPE html>") and html.rstrip().endswith("</html>")
    assert "<script" not in html.lower()  # plain HTML and CSS
    images = {}
    for img in page.images:
        m = re.fullmatch(r"data:image/png;base64,([A-Za-z0-9+/=]+)", img["src"])
        assert m, f"{path.name}: <img> not an embedded PNG: {img['src'][:60]}"
        data = base64.b64decode(m.group(1), validate=True)
        with Image.open(io.BytesIO(data)) as im:
            assert im.format == "PNG" and im.width > 100 and im.height > 100
            im.verify()
        assert img.get("alt")
        images[img["title"]] = data
    for tag, key, value in page.refs:
        assert not re.match(r"(?i)\s*(https?:)?//", value), f"{path.name}: <{tag} {key}={value!r}> needs the network"
        if value.startswith(("data:", "#")):
            continue
        assert ":" not in value.split("/")[0], f"{path.name}: <{tag} {key}={value!r}> is not a relative link"
        target = (path.parent / value.split("#")[0]).resolve()
        assert target.is_file(), f"{path.name}: link {value!r} resolves to nothing"
    return page, images


def _pngs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.glob("*.png")}


def _versions_shown(page: _Page) -> None:
    import platform

    import pinocchio

    from reactionless import __version__

    cells = [t.strip() for t in page.text]
    for name, value in (("python", platform.python_version()), ("numpy", np.__version__),
                        ("pinocchio", pinocchio.__version__), ("reactionless", __version__),
                        ("platform", platform.platform())):
        assert cells[cells.index(name) + 1] == value  # the software table: name, then its version


@pytest.mark.parametrize("robot", ["planar-6dof", "spatial-dual-arm"])
def test_walk_writes_a_self_contained_report(robot, tmp_path, capsys):
    config = tmp_path / "short.toml"
    spatial = robot != "planar-6dof"
    config.write_text("step_time = 2.0\nsettle_time = 0.5\n" if spatial else
                      "step_time = 2.0\nsettle_time = 1.0\n[control]\naxis = \"normal\"\n")
    out = tmp_path / "walk"
    assert main(["walk", "--robot", robot, "--cycles", "1", "--config", str(config), "--out", str(out)]) == 0
    assert capsys.readouterr().out.rstrip().endswith("animation.html and report.html")
    page, images = check_page(out / "report.html")
    figures = _pngs(out)
    assert set(figures) == ({"motion_3d.png", "reactions.png", "manipulability.png"} if spatial else
                            {"motion_sequence.png", "reactions.png", "reactions_rigid.png", "manipulability.png",
                             "terrain.png"})
    assert images == figures  # every figure, embedded as written
    hrefs = {v for tag, k, v in page.refs if tag == "a"}
    assert {"animation.html", "walk.gif", "summary.json"} <= hrefs
    summary = json.loads((out / "summary.json").read_text())
    text = " ".join(" ".join(page.text).split())
    # the outcome, the steps, the resolved configuration and the claims, with this run's numbers
    assert summary["outcome"] in text and f"{summary['steps_completed']} of {summary['steps_planned']} steps" in text
    for key in ("control.axis", "control.gains", "terrain.max_inclination_deg", "simulation.engine", "step_time"):
        assert key in text
    assert "Claim: reactionless control keeps the reaction along its axis" in text
    assert f"min w {summary['min_w']:.4g}" in text
    assert len(summary["steps"]) == 2 and text.count("completed") >= 2
    _versions_shown(page)


def test_walk_report_without_figures_says_so(tmp_path):
    from reactionless.gait import walk

    res = walk(WalkConfig(cycles=1, step_time=1.0, settle_time=0.5).with_control(axis="normal"))
    res.write(tmp_path, figures=False, animation=False)
    page, images = check_page(report.write_walk_report(tmp_path))
    assert images == {} and "No figures were written" in " ".join(page.text)


def test_montecarlo_writes_a_report_with_a_row_per_run(tmp_path, capsys):
    config = tmp_path / "tiny.toml"
    config.write_text("step_time = 1.0\nsettle_time = 0.5\n")
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "3", "--cycles", "1", "--workers", "0", "--no-progress", "--axis", "normal",
                 "--config", str(config), "--out", str(out)]) == 0
    assert "report.html" in capsys.readouterr().out
    page, images = check_page(out / "report.html")
    assert images == _pngs(out) == {"runs.png": (out / "runs.png").read_bytes()}
    summary = json.loads((out / "summary.json").read_text())
    text = " ".join(" ".join(page.text).split())
    assert summary["study_key"] in text and "control.axis" in text and "normal" in text
    html = (out / "report.html").read_text()
    rows = re.findall(r"<tr><td[^>]*>(\d+)</td><td[^>]*><span class=\"outcome", html)
    assert rows == ["0", "1", "2"]  # one row per run, in order, none linked: a study draws no run figures
    assert "a study draws no figures of its runs" in text
    # a run whose walk figures exist (a folder runs/run_NNNN/ with them) links to them, and the link resolves
    own = out / "runs" / "run_0002"
    own.mkdir()
    (own / "motion_sequence.png").write_bytes((out / "runs.png").read_bytes())
    rows_data = [json.loads(p.read_text())["row"] for p in sorted((out / "runs").glob("run_*.json"))]
    page, _ = check_page(report.write_study_report(out, summary, rows_data, run_links={0: "runs.csv"}))
    links = {v for tag, k, v in page.refs if tag == "a"}
    assert {"runs/run_0002/motion_sequence.png", "runs.csv"} <= links
    assert "runs 0, 2 link to their walk's figures" in " ".join(" ".join(page.text).split())


_SHORT_SWING = {"step_time": 1.0, "settle_time": 0.5}  # the paper tests' walks: 1 s swings


def _short_walks(tmp_path, axes=("tangential", "normal")):
    """The paper's walk jobs on short settings (one cycle of 1 s swings), each into its own folder."""
    cfg = WalkConfig(cycles=1, **_SHORT_SWING)
    return [(axis, cfg.with_control(axis=axis), 0, str(tmp_path / f"walk-{axis}"), 1) for axis in axes]


def _short_paper(monkeypatch, control_time=1.0):
    """``run_paper`` on short experiments (``control_time``, then 0.5 s more) and short walks (``_SHORT_SWING``)."""
    monkeypatch.setattr(paper, "ExperimentConfig",
                        lambda: ExperimentConfig(control_time=control_time, measure_time=control_time + 0.5))
    monkeypatch.setattr(paper, "WalkConfig", lambda cycles: WalkConfig(cycles=cycles, **_SHORT_SWING))


def _recorded_walkers(monkeypatch) -> list:
    """The ``paper._Walker`` objects that ``run_paper`` makes from now on, in a list (they run as ever)."""
    walkers = []

    class Recorded(paper._Walker):
        def __init__(self, jobs):
            super().__init__(jobs)
            walkers.append(self)

    monkeypatch.setattr(paper, "_Walker", Recorded)
    return walkers


def test_paper_walks_in_their_own_process_equal_the_walks_run_here(tmp_path):
    """``paper._Walker`` runs the paper's walks in a spawned process beside the studies: the records and every
    file it writes are those of the same walks run in this process (``paper._walks``), to the byte (images: the
    same pixels)."""
    walker = paper._Walker(_short_walks(tmp_path / "there"))  # started first: both run at once
    try:
        here = paper._walks(_short_walks(tmp_path / "here"))
        there = walker.results()
    finally:
        walker.stop()
    assert walker.exitcode == 0
    assert set(here) == set(there) == {"tangential", "normal"}
    files = sorted(p.relative_to(tmp_path / "here") for p in (tmp_path / "here").rglob("*") if p.is_file())
    for axis in here:
        assert here[axis][0] == there[axis][0]  # the records
        assert there[axis][1] > 0.0  # its own time
        assert Path(f"walk-{axis}/timeseries.csv") in files and Path(f"walk-{axis}/walk.gif") in files
    assert files == sorted(p.relative_to(tmp_path / "there") for p in (tmp_path / "there").rglob("*") if p.is_file())
    for rel in files:
        a, b = tmp_path / "here" / rel, tmp_path / "there" / rel
        if rel.suffix == ".png":  # (their metadata may differ)
            assert np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b))), rel
        elif rel.suffix in (".csv", ".json"):
            assert a.read_bytes() == b.read_bytes(), rel


class _Unpicklable(Exception):
    """An exception that cannot be pickled, whatever pickling support is installed (Dask's tblib makes an
    exception with its own ``__init__`` rebuildable): it holds a lock."""

    def __init__(self, message):
        super().__init__(message)
        import threading

        self.lock = threading.Lock()


def _raise_unpicklable(*args, **kwargs):
    raise _Unpicklable("walk: cannot be rebuilt")


def test_paper_walker_raises_what_its_walks_raised_and_stops_at_once(tmp_path, monkeypatch):
    """An error in the walks' process comes back as the same exception, with its message and the child's
    traceback as a note; one that would not arrive whole comes back as a RuntimeError with its words. ``stop``
    ends a process still walking (an error or an interrupt in the studies) instead of waiting for it."""
    bad = [("normal", WalkConfig(robot="no-such-robot"), 0, str(tmp_path / "bad"), 1)]
    walker = paper._Walker(bad)
    try:
        with pytest.raises(ConfigError, match="no-such-robot") as info:
            walker.results()
    finally:
        walker.stop()
    assert any("walks' process" in note and "Traceback" in note for note in info.value.__notes__)
    with pytest.raises(RuntimeError, match="_Unpicklable: walk: cannot be rebuilt"):
        # in this process: the child's answer for an exception that does not unpickle (``_walks_to`` directly)
        import multiprocessing

        recv, send = multiprocessing.Pipe(duplex=False)
        monkeypatch.setattr(paper, "_walks", _raise_unpicklable)
        paper._walks_to([], send)
        kind, exc, tb = recv.recv()
        assert kind == "error" and "_raise_unpicklable" in tb
        raise exc
    long = [("normal", WalkConfig().with_control(axis="normal"), 0, str(tmp_path / "long"), 1)]  # a full walk
    walker = paper._Walker(long)
    walker.stop()
    walker.stop()  # a second stop does nothing
    assert walker.exitcode not in (None, 0)
    assert not (tmp_path / "long" / "walk.gif").exists()


def test_paper_stops_its_walker_when_a_study_fails(tmp_path, monkeypatch):
    """A parallel paper walks in a ``_Walker``; when a study raises, the walker is stopped before the error
    leaves ``run_paper``."""
    _short_paper(monkeypatch)
    walkers = _recorded_walkers(monkeypatch)

    def failing_study(cfg, **kwargs):
        raise ConfigError("the study failed")

    monkeypatch.setattr(paper, "run_study", failing_study)
    with pytest.raises(ConfigError, match="the study failed"):
        paper.run_paper(tmp_path / "p", runs=1, cycles=1, workers=2, scheduler="tcp://unused:8786", progress=False,
                        log=lambda *a: None)
    assert len(walkers) == 1 and walkers[0].exitcode is not None


def test_serial_paper_walks_here_without_a_process(tmp_path, monkeypatch):
    """``workers=0`` (serial) runs the paper's walks in this process, after the studies: no walker is started."""
    _short_paper(monkeypatch)

    def no_walker(jobs):
        raise AssertionError("a serial paper started a walker process")

    monkeypatch.setattr(paper, "_Walker", no_walker)
    data = paper.run_paper(tmp_path / "p", runs=1, cycles=1, workers=0, progress=False, log=lambda *a: None)
    for axis in ("tangential", "normal"):
        assert (tmp_path / "p" / f"walk-{axis}" / "timeseries.csv").exists()
        assert data["walks"][axis]["outcome"] and data["timings_s"][f"walk-{axis}"] > 0.0


def test_paper_writes_a_report_with_every_figure_beside_its_claim(tmp_path, monkeypatch):
    """``run_paper`` on short experiments and walks (2 terrains of 1 cycle): its report shows every figure that
    ``index.md`` does (both come from ``paper_sections``), each walk and study has its own report, and run 0 of
    each study links to the walk of its terrain."""
    _short_paper(monkeypatch, control_time=2.0)
    # both studies on one cluster (study.shared_cluster), started as ``workers`` asks and closed at the end: a
    # stand-in cluster, and the studies themselves run serially here
    made, asked = [], []

    class Cluster:
        scheduler_address = "tcp://shared-cluster:8786"

        def close(self):
            made.append("closed")

    monkeypatch.setattr(study, "_local_cluster", lambda workers: made.append(workers) or Cluster())
    real_study = paper.run_study

    def serial_study(cfg, *, workers, scheduler, **kwargs):
        asked.append((cfg.control.axis, workers, scheduler))
        return real_study(cfg, workers=0, **kwargs)

    monkeypatch.setattr(paper, "run_study", serial_study)
    walkers = _recorded_walkers(monkeypatch)  # a parallel paper walks in a process of its own
    out = tmp_path / "paper"
    data = paper.run_paper(out, runs=2, cycles=1, workers=2, progress=False, log=lambda *a: None)
    assert len(walkers) == 1 and walkers[0].exitcode == 0
    assert list(data["timings_s"]) == ["experiment-rns", "experiment-no-rns", "montecarlo-tangential",
                                       "montecarlo-normal", "walk-tangential", "walk-normal", "total"]
    assert made == [2, "closed"]
    assert asked == [("tangential", 2, Cluster.scheduler_address), ("normal", 2, Cluster.scheduler_address)]
    page, images = check_page(out / "report.html")
    index = (out / "index.md").read_text()
    shown = re.findall(r"!\[[^]]*\]\(([^)]+)\)", index)
    pngs = [p for p in shown if p.endswith(".png")]
    assert len(pngs) >= 10 and set(images) == set(pngs)  # an image's title is its file
    for rel in pngs:
        assert images[rel] == (out / rel).read_bytes()
    hrefs = [v for tag, k, v in page.refs if tag == "a"]
    for axis in ("tangential", "normal"):
        assert f"walk-{axis}/walk.gif" in hrefs and f"walk-{axis}/report.html" in hrefs
        assert f"montecarlo-{axis}/report.html" in hrefs
        sub, _ = check_page(out / f"montecarlo-{axis}" / "report.html")
        assert "../walk-{}/report.html".format(axis) in [v for tag, k, v in sub.refs]
        walk_page, walk_images = check_page(out / f"walk-{axis}" / "report.html")
        assert walk_images == _pngs(out / f"walk-{axis}")
    text = " ".join(" ".join(page.text).split())
    # the paper's numbers beside ours, from the same source as index.md
    for claim in ("50 of 50", "8 of 50", "about 0.5 N without, near zero with (hardware)",
                  "Claim (Fig. 6)", "reactionless control keeps F_y near zero"):
        assert claim in text and claim.split(" (")[0] in index
    peak = data["experiment"]["no-rns"]["peak_reaction"]["tangential"]
    assert f"{peak:.3g} N" in text and f"{peak:.3g} N" in index
    assert text.count("Per-run rows of the study") == 2 and "experiment no-rns" in text
    _versions_shown(page)
