"""``report.html``: one self-contained page per walk, study and ``paper`` run, to open offline and share.

Each page holds its figures (the PNGs the command wrote, embedded as base64 ``data:`` URIs), the resolved
configuration, the outcome table, each figure beside the claim it tests, a study's per-run rows (linked to a
run's walk figures where they exist), and the software versions. Plain HTML with inline CSS: no script, no
network. Other files (``walk.gif``, ``animation.html``, the logs) are relative links, checked to exist.

The pages are a handful of tables and figures assembled from data, so they are built by small Python functions
over :func:`html.escape` rather than from a Jinja2 template: no template language to learn beside the data
code, every value escaped at one place, and no dependency beyond the standard library.

* :func:`write_walk_report` reads a walk folder (``summary.json`` and the figures; planar or spatial);
* :func:`write_study_report` a study's summary and rows (and draws ``runs.png``, its runs at a glance);
* :func:`write_paper_report` the sections that :mod:`reactionless.paper` also renders as ``index.md``, so the
  paper's numbers and claims are written once, in :func:`reactionless.paper.paper_sections`.
"""

from __future__ import annotations

import base64
import html
import json
import platform
import re
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterable

__all__ = ["write_walk_report", "write_study_report", "write_paper_report", "software_versions", "render_page"]

REPORT = "report.html"

# A walk's figures, in the order shown, each with what it shows and the paper's claim it tests. ``{name}`` fields
# come from the walk's summary (its record), so every number on the page is the run's own.
WALK_FIGURES = {
    "motion_sequence.png": (
        "Motion sequence (paper Figs. 8, 11)",
        "Claim: the robot walks over rough terrain by alternating its grippers, each gripping a stride ahead. "
        "This walk: {outcome_text} after {steps_completed} of {steps_planned} steps; the base centre moved "
        "{mean_base_dx_mm} mm per step on average (largest backward excursion within a step {max_base_backward_mm} "
        "mm: the paper's case 1, tangential axis, moves the base against the walk)."),
    "motion_3d.png": (
        "The walk in 3-D",
        "Claim: a spatial robot walks over the 3-D terrain the same way, alternating its grippers. This walk: "
        "{outcome_text} after {steps_completed} of {steps_planned} steps."),
    "reactions.png": (
        "Reaction on the supporting gripper (paper Figs. 9, 12)",
        "Claim: reactionless control keeps the reaction along its axis ({axis}) near zero; the other components "
        "are free. This walk: peak rigid-grip reaction along the axis {peak_axis}{spring_text}."),
    "reactions_rigid.png": (
        "Rigid-grip reaction (inverse dynamics)",
        "The force a rigidly held gripper would feel, the quantity reactionless control acts on. Peaks: "
        "tangential {peak_rigid_tangential} N, normal {peak_rigid_normal} N, moment {peak_rigid_moment} N m."),
    "manipulability.png": (
        "Manipulability (paper Figs. 10, 13)",
        "Claim: a walk diverges where the algorithmic manipulability w falls towards zero (an algorithmic "
        "singularity of eq. 13). This walk: min w {min_w}; {outcome_text}{reason_text}."),
    "terrain.png": ("Terrain", "The random terrain of this walk (seed {seed})."),
}
LINKED = {"walk.gif": "the walk as an animated GIF (for slides)",
          "animation.html": "interactive 3-D animation (rotate, zoom, scrub; opens offline)",
          "summary.json": "summary.json (everything on this page, as data)",
          "timeseries.csv": "the time series (CSV)", "timeseries.parquet": "the time series (Parquet)",
          "runs.csv": "one row per run (CSV)",
          "index.md": "index.md (this page's comparison, in Markdown)",
          "paper.json": "paper.json (the numbers of this page, as data)"}

CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1d1d1f; margin: 0; background: #f6f6f4; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 28px 48px; background: #fff; }
h1 { font-size: 1.6em; margin: 0 0 4px; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ddd; padding-bottom: 3px; }
h3 { margin-top: 1.4em; } .sub { color: #555; margin: 0 0 1em; }
.outcome { display: inline-block; padding: 1px 9px; border-radius: 10px; font-weight: 600; font-size: 0.9em; }
.completed { background: #dff3e1; color: #1c6b2a; } .diverged { background: #fbe0de; color: #9b1c1c; }
.target_not_reached { background: #fff0cc; color: #7a5a00; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 0.9em; }
th, td { border: 1px solid #d8d8d8; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f0f0ee; } tr:nth-child(even) td { background: #fafaf8; }
td.long { min-width: 18em; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.wide { overflow-x: auto; max-width: 100%; }
.claim { display: flex; gap: 18px; align-items: flex-start; margin: 14px 0 22px; flex-wrap: wrap; }
.claim .figs { flex: 1 1 560px; min-width: 0; } .claim .figs img { max-width: 100%; max-height: 620px; width: auto;
  height: auto; display: block; margin-bottom: 8px; border: 1px solid #e4e4e4; }
.claim .figs.many { display: flex; flex-wrap: wrap; gap: 8px; align-items: flex-start; }
.claim .figs.many img { flex: 0 1 calc(50% - 8px); max-width: calc(50% - 8px); box-sizing: border-box; min-width: 0; object-fit: contain; }
.claim .text { flex: 0 1 360px; background: #f7f9fc; border-left: 3px solid #4a78b5; padding: 8px 12px; }
.claim .text h3 { margin: 0 0 6px; font-size: 1em; }
.missing { color: #9b1c1c; font-style: italic; }
details { margin: 8px 0 14px; } summary { cursor: pointer; color: #234f8c; }
code { background: #f0f0ee; padding: 0 3px; border-radius: 3px; font-size: 0.92em; }
ul.links li { margin: 2px 0; } footer { margin-top: 2.5em; color: #666; font-size: 0.85em; }
"""


# ---------------------------------------------------------------------------- small builders
def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _inline(text: str) -> str:
    """A sentence with Markdown's inline code (```x```) as HTML, everything else escaped."""
    return re.sub(r"`([^`]+)`", lambda m: f"<code>{m.group(1)}</code>", _esc(text))


def _num(x: Any) -> str:
    """A value as a table cell shows it: floats to 4 significant digits, lists and mappings compactly."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, float):
        return f"{x:.4g}"
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_num(v) for v in x) + "]"
    if isinstance(x, dict):
        return json.dumps(x, default=str)
    return str(x)


def _cell(x: Any, *, html_ok: bool = False) -> str:
    numeric = isinstance(x, (int, float)) and not isinstance(x, bool)
    body = x if html_ok else _esc(_num(x))
    if numeric:
        return f'<td class="num">{body}</td>'
    return f'<td class="long">{body}</td>' if len(str(x)) > 60 else f"<td>{body}</td>"


def _table(header: list[str], rows: Iterable[list[Any]], *, html_cols: Iterable[int] = ()) -> str:
    html_cols = set(html_cols)
    head = "".join(f"<th>{_inline(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(_cell(v, html_ok=j in html_cols) for j, v in enumerate(r)) + "</tr>"
                   for r in rows)
    return f'<div class="wide"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _flatten(d: dict, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out += _flatten(v, key + ".")
        else:
            out.append((key, v))
    return out


def _kv_table(d: dict, header=("setting", "value"), *, per_row: int = 3) -> str:
    """Keys and values (nested mappings flattened to ``a.b``), ``per_row`` pairs to a row, filled column-wise."""
    items = _flatten(d)
    n = -(-len(items) // per_row) if items else 0
    columns = [items[k * n:(k + 1) * n] for k in range(per_row)]
    rows = [[x for col in columns for x in (col[i] if i < len(col) else ("", ""))] for i in range(n)]
    return _table(list(header) * per_row, rows)


def _outcome(value: str) -> str:
    return f'<span class="outcome {_esc(value)}">{_esc(str(value).replace("_", " "))}</span>'


def _image(folder: Path, rel: str, alt: str) -> str:
    """The PNG ``folder/rel`` embedded as a data URI; a note if it was not written."""
    path = folder / rel
    if not path.is_file():
        return f'<p class="missing">{_esc(rel)}: not written</p>'
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{_esc(alt)}" title="{_esc(rel)}">'


def _media(folder: Path, rel: str, alt: str) -> str:
    """A figure: PNGs embedded, anything else (a GIF, a page) linked if it exists."""
    if rel.lower().endswith(".png"):
        return _image(folder, rel, alt)
    if (folder / rel).is_file():
        return f'<p><a href="{_esc(rel)}">{_esc(alt)}</a> (<code>{_esc(rel)}</code>)</p>'
    return f'<p class="missing">{_esc(rel)}: not written</p>'


def _claim(folder: Path, title: str, text_html: str, figures: list[tuple[str, str]]) -> str:
    """Figures with the claim they test beside them (just the figures when there is no claim)."""
    figs = "".join(_media(folder, rel, alt) for rel, alt in figures)
    many = " many" if len(figures) > 1 else ""
    if not (title or text_html):
        return f'<div class="claim"><div class="figs{many}">{figs}</div></div>'
    head = f"<h3>{_esc(title)}</h3>" if title else ""
    return (f'<div class="claim"><div class="figs{many}">{figs}</div>'
            f'<div class="text">{head}<p>{text_html}</p></div></div>')


def _links(folder: Path, names: Iterable[str]) -> str:
    items = [f'<li><a href="{_esc(n)}">{_esc(LINKED.get(n, n))}</a></li>' for n in names if (folder / n).is_file()]
    return f'<ul class="links">{"".join(items)}</ul>' if items else ""


def software_versions() -> dict[str, str]:
    """The versions this run used: Python, the numerical libraries, this package, the platform."""
    import importlib.metadata as md

    import numpy
    import pinocchio

    from . import __version__

    out = {"reactionless": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
           "pinocchio": pinocchio.__version__}
    for name in ("scipy", "matplotlib", "meshcat"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    out["platform"] = platform.platform()
    return out


def render_page(title: str, subtitle_html: str, body: str) -> str:
    """A whole page: title, body, and a footer with the software versions and the time it was made."""
    versions = _table(["software", "version"], list(software_versions().items()))
    made = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">\n<title>{_esc(title)}</title>\n'
            f"<style>{CSS}</style>\n</head>\n<body>\n<main>\n<h1>{_esc(title)}</h1>\n"
            f'<p class="sub">{subtitle_html}</p>\n{body}\n<h2>Software</h2>\n{versions}\n'
            f"<footer>Made by <code>reactionless</code> on {made}. Self-contained: the figures are in this file; "
            f"linked files sit beside it.</footer>\n</main>\n</body>\n</html>\n")


def _write(folder: Path, text: str) -> Path:
    path = folder / REPORT
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------- a walk
def _walk_fields(s: dict) -> dict[str, str]:
    g = lambda key: s.get(key)  # noqa: E731
    mm = lambda v: "-" if v is None else f"{1000 * v:.3g}"  # noqa: E731
    peak_axis = g("peak_axis_reaction") if "peak_axis_reaction" in s else g("peak_reaction_axis")
    return {
        "outcome_text": str(s["outcome"]).replace("_", " "), "steps_completed": str(s["steps_completed"]),
        "steps_planned": str(s["steps_planned"]), "axis": _num(s["axis"]), "seed": str(s.get("seed")),
        "mean_base_dx_mm": mm(g("mean_base_dx_m")), "max_base_backward_mm": mm(g("max_base_backward_m")),
        "peak_axis": _num(peak_axis), "min_w": _num(g("min_w")),
        "peak_rigid_tangential": _num(g("peak_rigid_tangential")), "peak_rigid_normal": _num(g("peak_rigid_normal")),
        "peak_rigid_moment": _num(g("peak_rigid_moment")),
        "reason_text": f" ({s['reason']})" if s.get("reason") else "",
        # the spring's force is 0 in a rigid grip's log: said only for a spring grip's walk
        "spring_text": (f"; the spring-damper force (eq. 24) peaks at {_num(g('peak_spring_tangential'))} N "
                        f"tangential, {_num(g('peak_spring_normal'))} N normal"
                        if g("peak_spring_normal") or g("peak_spring_tangential") else ""),
    }


def _steps_table(steps: list[dict]) -> str:
    if not steps:
        return "<p>No step ran.</p>"
    cols = list(dict.fromkeys(k for st in steps for k in st))
    rows = [[_outcome(st[c]) if c == "outcome" and c in st else _esc(_num(st.get(c))) for c in cols] for st in steps]
    return _table(cols, rows, html_cols=range(len(cols)))


def walk_report_html(folder: str | Path, *, title: str | None = None, back: str | None = None) -> str:
    """The report page of the walk written in ``folder`` (its ``summary.json`` and figures)."""
    folder = Path(folder)
    s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    config = s.get("config", {})
    robot = s.get("robot") or config.get("robot", "")
    fields = _walk_fields(s)
    title = title or f"Walk: {robot}, axis {_num(s['axis'])}, seed {s.get('seed')}"
    sub = (f"{_outcome(s['outcome'])} after {_esc(s['steps_completed'])} of {_esc(s['steps_planned'])} steps"
           + (f": {_esc(s['reason'])}" if s.get("reason") else "") + ". Made by <code>reactionless walk</code>.")
    parts = []
    if back:
        parts.append(f'<p><a href="{_esc(back)}">back</a></p>')
    record = {k: v for k, v in s.items() if k not in ("config", "steps")}
    parts += ["<h2>Outcome</h2>", _kv_table(record, ("quantity", "value")),
              "<h3>Steps</h3>", _steps_table(s.get("steps", []))]
    parts.append("<h2>Figures and the claims they test</h2>")
    shown = [name for name in WALK_FIGURES if (folder / name).is_file()]
    if not shown:
        parts.append("<p>No figures were written (<code>--no-figures</code>).</p>")
    for name in shown:
        head, text = WALK_FIGURES[name]
        parts.append(_claim(folder, head, _esc(text.format(**fields)), [(name, head)]))
    links = _links(folder, ["animation.html", "walk.gif", "summary.json", "timeseries.parquet", "timeseries.csv"])
    if links:
        parts += ["<h2>Files</h2>", links]
    parts += ["<h2>Configuration (resolved)</h2>", _kv_table(config)]
    return render_page(title, sub, "\n".join(parts))


def write_walk_report(folder: str | Path, **kw) -> Path:
    """Write ``folder/report.html`` for the walk written there (see :func:`walk_report_html`)."""
    return _write(Path(folder), walk_report_html(folder, **kw))


# ---------------------------------------------------------------------------- a study
ROW_COLUMNS = ("run", "outcome", "steps_completed", "steps_planned", "min_w", "peak_axis_reaction",
               "peak_reaction_axis", "mean_base_dx_m", "max_base_backward_m", "t_end_s", "reason")


def _run_link(folder: Path, run: int, run_links: dict | None) -> str | None:
    """Where run ``run``'s walk figures are: given, or a ``runs/run_NNNN/`` folder with a report or figures."""
    if run_links and run in run_links:
        return run_links[run]
    own = folder / "runs" / f"run_{run:04d}"
    for name in (REPORT, "motion_sequence.png", "motion_3d.png"):
        if (own / name).is_file():
            return f"runs/run_{run:04d}/{name}"
    return None


def _runs_table(folder: Path, rows: list[dict], run_links: dict | None) -> str:
    if not rows:
        return "<p>No runs.</p>"
    cols = [c for c in ROW_COLUMNS if c in rows[0]]
    cols += [c for c in rows[0] if c not in cols and c not in ("seed", "axis", "controller")]
    out = []
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c)
            if c == "outcome":
                cells.append(_outcome(v))
            elif c == "run":
                link = _run_link(folder, v, run_links) if isinstance(v, int) else None
                cells.append(f'<a href="{_esc(link)}">{_esc(v)}</a>' if link else _esc(v))
            else:
                cells.append(_esc(_num(v)))
        out.append(cells)
    return _table(cols, out, html_cols=range(len(cols)))


def study_report_html(folder: str | Path, summary: dict, rows: list[dict], *, run_links: dict | None = None,
                      title: str | None = None, figure: str | None = None) -> str:
    """The report page of a study written in ``folder``: ``summary`` (``StudyResult.summary()``) and its rows."""
    folder = Path(folder)
    settings = summary.get("settings", {})
    counts = summary.get("outcomes", {})
    robot = settings.get("robot", "")
    title = title or f"Monte Carlo study: {robot}, axis {_num(summary.get('axis'))}, {summary.get('runs')} terrains"
    sub = (", ".join(f"{_outcome(k)} {v}" for k, v in counts.items())
           + f"; seed {_esc(summary.get('seed'))}, study key <code>{_esc(summary.get('study_key'))}</code>. "
           "Made by <code>reactionless montecarlo</code>.")
    parts = ["<h2>Outcomes</h2>", _table(["outcome", "runs"], [[k.replace("_", " "), v] for k, v in counts.items()]),
             _kv_table({k: v for k, v in summary.items() if k not in ("settings", "outcomes")}, ("quantity", "value"))]
    if figure:
        parts += ["<h2>Figure and the claim it tests</h2>", _claim(
            folder, "The runs at a glance",
            "Claim (paper section 5): the walks that diverge are those whose algorithmic manipulability w "
            "falls towards zero (an algorithmic singularity of eq. 13); the reactionless axis decides how many "
            "do. Each run: the steps it completed and its smallest w, coloured by outcome.",
            [(figure, "steps completed and min w per run")])]
    linked = [r["run"] for r in rows if isinstance(r.get("run"), int) and _run_link(folder, r["run"], run_links)]
    note = (f"runs {', '.join(map(str, linked))} link to their walk's figures" if linked else
            "a study draws no figures of its runs; run 0's terrain is the one <code>reactionless walk --seed "
            f"{_esc(summary.get('seed'))}</code> walks")
    parts += ["<h2>Runs</h2>",
              f"<p>One row per terrain (run <i>i</i> walks terrain <code>(seed, i)</code>); {note}.</p>",
              _runs_table(folder, rows, run_links)]
    links = _links(folder, ["runs.csv", "summary.json"])
    if links:
        parts += ["<h2>Files</h2>", links]
    parts += ["<h2>Configuration (resolved)</h2>", _kv_table(settings)]
    return render_page(title, sub, "\n".join(parts))


def write_study_report(folder: str | Path, summary: dict, rows: list[dict], *, run_links: dict | None = None,
                       figure: bool = True, **kw) -> Path:
    """Write ``folder/report.html`` for a study; with ``figure``, first draw ``folder/runs.png`` (matplotlib)."""
    folder = Path(folder)
    name = None
    if figure and rows:
        from . import plotting

        plotting.study_runs(rows, folder / "runs.png")
        name = "runs.png"
    return _write(folder, study_report_html(folder, summary, rows, run_links=run_links, figure=name, **kw))


# ---------------------------------------------------------------------------- the paper
def _section_html(folder: Path, section: dict) -> str:
    level = min(max(int(section.get("level", 2)), 2), 4)
    out = [f"<h{level}>{_inline(section['title'])}</h{level}>"]
    for block in section["blocks"]:
        if "table" in block:
            header, *rows = block["table"]
            out.append(_table(header, rows))
        elif "figures" in block:  # the claim beside its figures: the Markdown's trailing "Test:" is the layout here
            claim = re.sub(r"\s*Test:\s*$", "", block.get("claim") or "")
            m = re.match(r"Claim( \([^)]*\))?:\s*", claim)
            head = ("Claim" + (m.group(1) or "")) if m else ("Claim" if claim else "")
            out.append(_claim(folder, head, _inline(claim[m.end():] if m else claim), block["figures"]))
        else:
            out.append(f"<p>{_inline(block['text'])}</p>")
    return "\n".join(out)


def paper_report_html(folder: str | Path, sections: list[dict], data: dict, *,
                      studies: dict[str, list[dict]] | None = None, run_links: dict | None = None) -> str:
    """The report page of ``reactionless paper`` in ``folder``.

    ``sections``: :func:`reactionless.paper.paper_sections` (the same that ``index.md`` shows); ``data``: what
    ``paper.json`` holds; ``studies``: each axis's per-run rows; ``run_links``: per axis, run -> link.
    """
    folder = Path(folder)
    head, *rest = sections
    parts = []
    pages = [p for p in sorted(folder.glob(f"*/{REPORT}"))]
    if pages:
        parts.append("<p>Each part's own report: " + ", ".join(
            f'<a href="{_esc(p.relative_to(folder).as_posix())}">{_esc(p.parent.name)}</a>' for p in pages) + ".</p>")
    parts += [_section_html(folder, s) for s in rest]
    sub = " ".join(_inline(b["text"]) for b in head["blocks"] if "text" in b)
    for axis, rows in (studies or {}).items():
        parts.append(f"<details><summary>Per-run rows of the study, axis {_esc(axis)} ({len(rows)} runs)</summary>"
                     + _runs_table(folder, rows, (run_links or {}).get(axis)) + "</details>")
    parts.append("<h2>Configuration (resolved)</h2>")
    for tag, s in data.get("experiment", {}).items():
        parts.append(f"<details><summary>experiment {_esc(tag)}</summary>{_kv_table(s.get('config', {}))}</details>")
    for axis, s in data.get("montecarlo", {}).items():
        parts.append(f"<details><summary>study and walk, axis {_esc(axis)} (seed {_esc(s.get('seed'))}, "
                     f"{_esc(s.get('runs'))} runs)</summary>{_kv_table(s.get('settings', {}))}</details>")
    parts += ["<h2>Files</h2>", _links(folder, ["index.md", "paper.json"])]
    return render_page(head["title"], sub, "\n".join(parts))


def write_paper_report(folder: str | Path, sections: list[dict], data: dict, **kw) -> Path:
    """Write ``folder/report.html`` for ``reactionless paper`` (see :func:`paper_report_html`)."""
    return _write(Path(folder), paper_report_html(folder, sections, data, **kw))
