"""A run's folder -> report/index.html: the tables, the plots and one card per episode, in one page.

The page is self-contained: its style, script and plots are inside it; the episode pictures the
workers drew (``episode_pictures``) and the clips are beside it, linked by relative paths, so the
folder can be moved and opened from the file system, with no network. Built from summary.json's
figures, results.jsonl's records and the files on disk alone: ``hifics-bench report DIR`` rebuilds it.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.episode_files import PICTURES_FOLDER, episode_stem, failed
from hifics_sim.bench.language import DEFAULT_PHRASING, is_absent, phrasing_of
from hifics_sim.bench.plan import NOMINAL_LABEL, record_key
from hifics_sim.bench.results import write_atomic
from hifics_sim.bench.text import printable

REPORT_FOLDER = "report"
REPORT_FILE = f"{REPORT_FOLDER}/index.html"
TABS = (("overview", "Overview"), ("failures", "Failures"), ("episodes", "Episodes"), ("run", "Run"))
# The browser's filters: (data attribute, label); a card's value for each comes from ``facets``.
FACETS = (
    ("grounder", "Grounder"),
    ("split", "Objects"),
    ("level", "Level"),
    ("category", "Category"),
    ("conditions", "Conditions"),
    ("phrasing", "Phrasing"),
    ("target", "Target"),
    ("outcome", "Outcome"),
)


def outcome(record: dict[str, Any]) -> str:
    """What became of an episode, as the browser's outcome filter names it: ``error``, the grasp's failure
    reason, ``grounding missed`` (lifted, but the minimal query's mask was not right) or ``success``; for an
    absent target ``no target: right`` (an empty mask), ``no target: false grasp`` or ``no target: masked``."""
    if record["error"] is not None:
        return "error"
    if is_absent(record):
        if record.get("no_target_correct") is True:
            return "no target: right"
        return "no target: false grasp" if record.get("false_grasp") else "no target: masked"
    if record["failure"] is not None:
        return record["failure"]
    return "grounding missed" if record["sa"] < 100 else "success"


def facets(record: dict[str, Any]) -> dict[str, str]:
    """The card's value of each filter."""
    planner = record.get("planner", DEFAULT_PLANNER)
    return {
        "grounder": record["grounder"] + ("" if planner == DEFAULT_PLANNER else f" + {planner}"),
        "split": record["split"],
        "level": str(record["level"]),
        "category": record["category"],
        "conditions": record.get("conditions", NOMINAL_LABEL),
        "phrasing": phrasing_of(record),
        "target": "absent" if is_absent(record) else "present",
        "outcome": outcome(record),
    }


def episode_key(record: dict[str, Any]) -> str:
    """The episode's key (``record_key``: grounder, planner, conditions, split, level, category, index) as text."""
    return "|".join(str(part) for part in record_key(record))


def write_report(out: Path, summary: dict[str, Any], records: Sequence[dict[str, Any]], table: str) -> Path:
    """Write ``out/report/index.html`` from the run's summary, (sorted) records and table.md's text
    (``tables.table_markdown``); returns its path."""
    path = Path(out) / REPORT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, report_html(Path(out), summary, records, table))
    return path


def report_html(out: Path, summary: dict[str, Any], records: Sequence[dict[str, Any]], table: str) -> str:
    """The page's text; ``out`` is the run's folder, where the plots, pictures and clips are looked up, and
    ``table`` table.md's text, whose tables the page shows (its failures in a tab of their own)."""
    tables, _, failures = table.partition("\n## Failures\n")
    config = summary["meta"]["config"]
    meta = summary["meta"]
    subtitle = (
        f"{len(records)} episodes · {', '.join(config['grounders'])} · {config['protocol']} protocol, "
        f"{config['views']} view(s), {config['episodes_per_cell']} per cell · seed {config['seed']} · "
        f"commit {meta.get('git_commit') or 'unknown'}"
    )
    body = [
        '<header class="top"><h1>hifics-bench report</h1>',
        f"<p>{_text(subtitle)}</p></header>",
        '<nav class="tabs">'
        + "".join(f'<a href="#tab={tab}" data-tab="{tab}">{title}</a>' for tab, title in TABS)
        + "</nav>",
        "<main>",
        _overview(out, tables),
        _failures(failures),
        _browser(out, records),
        _run_section(summary),
        "</main>",
        f"<script>{_asset('report.js')}</script>",
    ]
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>hifics-bench report: {_text(', '.join(config['grounders']))}</title>",
            f"<style>{_asset('report.css')}</style></head>",
            "<body>",
            *body,
            "</body></html>",
            "",
        ]
    )


def _overview(out: Path, tables: str) -> str:
    """table.md's summary tables, the plots, then its per-split tables, each split folded."""
    head, *splits = tables.split("\n## Objects: ")
    plots = sorted((out / "plots").glob("*.png"), key=_plot_order)
    figures = "".join(
        f'<figure class="plot"><img alt="{_text(plot.stem)}" src="data:image/png;base64,'
        f'{base64.b64encode(plot.read_bytes()).decode()}"><figcaption>plots/{_text(plot.name)}</figcaption></figure>'
        for plot in plots
    )
    folded = "".join(
        f'<details class="split"{" open" if index == 0 else ""}><summary>Objects: {_text(part.split(chr(10), 1)[0])}: '
        f'Table 5 and Table 3 layouts</summary><div class="md">{markdown_html(part.split(chr(10), 1)[1])}</div></details>'
        for index, part in enumerate(splits)
    )
    return (
        f'<section id="overview" data-tab="overview"><h2>Overview</h2><div class="md">{markdown_html(head)}</div>'
        f"<h3>Plots</h3>{figures or '<p>No plots.</p>'}<h3>Per object split</h3>{folded}</section>"
    )


def _plot_order(path: Path) -> tuple[int, str]:
    order = ("splits", "robustness", "sa_ga", "iou_by_count")
    return next((i for i, prefix in enumerate(order) if path.stem.startswith(prefix)), len(order)), path.stem


def _failures(failures: str) -> str:
    content = markdown_html(failures) if failures else "<p>No episode failed.</p>"
    return f'<section id="failures" data-tab="failures"><h2>Failures</h2><div class="md">{content}</div></section>'


def _browser(out: Path, records: Sequence[dict[str, Any]]) -> str:
    # Failed episodes first; within each group the run's order (the records come sorted).
    ordered = [r for r in records if failed(r)] + [r for r in records if not failed(r)]
    values = {facet: [] for facet, _ in FACETS}
    for record in ordered:
        for facet, value in facets(record).items():
            if value not in values[facet]:
                values[facet].append(value)
    selects = []
    for facet, title in FACETS:
        options = "".join(f'<option value="{_attr(v)}">{_text(v)}</option>' for v in sorted(values[facet], key=str))
        selects.append(
            f'<label>{title}<select data-facet="{facet}"><option value="">all ({len(values[facet])})</option>'
            f"{options}</select></label>"
        )
    legend = (
        '<p class="legend">Pictures: the true target outlined<span class="swatch" style="background:#00ff00"></span>'
        'green, the predicted mask<span class="swatch" style="background:#2878ff"></span>tinted blue; the grasp '
        'on the top view<span class="swatch" style="background:#ffdc00"></span>yellow when it held,'
        '<span class="swatch" style="background:#ff3c3c"></span>red when not. Episodes without pictures were '
        "not saved (--save-episodes).</p>"
    )
    cards = "\n".join(episode_card(out, record) for record in ordered) or '<p class="none">No episodes yet.</p>'
    return (
        '<section id="episodes" data-tab="episodes"><h2>Episodes</h2>'
        f'<div class="filters">{"".join(selects)}<span id="shown"></span></div>{legend}'
        f'<div class="cards">{cards}</div></section>'
    )


def episode_card(out: Path, record: dict[str, Any]) -> str:
    """One episode's card: what it was, its query ladder with each round's IoU (and picture), the grasp."""
    values = facets(record)
    stem = episode_stem(record)
    state = (
        "partial"
        if failed(record) and not is_absent(record) and record["ga"] == 100
        else "failed"
        if failed(record)
        else "ok"
    )
    data = " ".join(f'data-{facet}="{_attr(value)}"' for facet, value in values.items())
    title = f"{values['grounder']} · {record['split']} · level {record['level']} · {record['category']}"
    which = (
        f"request made from the {record['target_name'] or '?'}"
        if is_absent(record)
        else f"target {record['target_name'] or '?'}"
    )
    scores = (
        "asked for an object that is not there"
        if is_absent(record)
        else f"SA {record['sa']:.0f} · GA {record['ga']:.0f}"
    )
    facts = " · ".join(
        [f"#{record['index']}", f"seed {record['seed']}", _text(which)]
        + ([] if values["conditions"] == NOMINAL_LABEL else [_text(values["conditions"])])
        + ([] if values["phrasing"] == DEFAULT_PHRASING else [f"{values['phrasing']} phrasing"])
        + [scores, f'<span class="outcome">{_text(values["outcome"])}</span>']
    )
    parts = [
        f'<article class="card {state}" data-episode="{_attr(episode_key(record))}" {data}>',
        f"<h4>{_text(title)}</h4>",
        f'<div class="facts">{facts}</div>',
    ]
    if record["error"] is not None:
        parts.append(f'<div class="detail">{_text(record["error"])}</div>')
    rounds = []
    for index, (query, iou) in enumerate(zip(record["queries"], record["iou"], strict=False)):
        ious = iou if isinstance(iou, list) else [iou]
        correct = record["correct_round"]
        right = index == (correct[0] if isinstance(correct, list) else correct)
        picture = _picture(out, f"{stem}_r{index}.jpg", f"round {index}")
        iou_text = ", ".join(f"{value:.2f}" for value in ious)
        rounds.append(
            f'<li class="{"right" if right else ""}"><span><b>{index}.</b> {_text(query["text"])} '
            f'<span class="iou">A={query["count"]} · IoU {iou_text}</span></span>{picture}</li>'
        )
    if rounds:
        # One view: the rounds side by side; five: one wide strip of views per round, stacked.
        layout = "rounds-across" if record.get("views", 1) == 1 else "rounds-down"
        parts.append(f'<ol class="{layout}">{"".join(rounds)}</ol>')
    grasp = _picture(out, f"{stem}_grasp.jpg", "grasp on the top view") + _picture(
        out, f"{stem}_lift.jpg", "after the grasp"
    )
    if grasp:
        parts.append(f'<div class="grasp">{grasp}</div>')
    if record.get("grasp_detail"):
        parts.append(f'<div class="detail">grasp: {_text(record["grasp_detail"])}</div>')
    if (out / "videos" / f"{stem}.gif").is_file():
        parts.append(f'<div class="detail"><a href="../videos/{_attr(stem)}.gif">clip</a></div>')
    parts.append("</article>")
    return "".join(parts)


def _picture(out: Path, name: str, alt: str) -> str:
    if not (out / PICTURES_FOLDER / name).is_file():
        return ""
    relative = PICTURES_FOLDER.removeprefix(f"{REPORT_FOLDER}/")
    return f'<img loading="lazy" alt="{_attr(alt)}" src="{relative}/{_attr(name)}">'


def _run_section(summary: dict[str, Any]) -> str:
    meta = summary["meta"]
    packs = meta.get("object_packs") or []
    pack_rows = "".join(
        f"<tr><td>{_text(str(pack.get('name', '?')))}</td><td>{_text(str(pack.get('license', '?')))}</td>"
        f"<td>{_text(str(pack.get('attribution', '')))}</td></tr>"
        for pack in packs
    )
    packs_html = (
        f'<table class="plain"><tr><th>Pack</th><th>Licence</th><th>Attribution</th></tr>{pack_rows}</table>'
        if packs
        else "<p>The built-in catalog only (no object packs).</p>"
    )
    shown = {key: meta[key] for key in ("config", "execution", "versions", "machine", "git_commit") if key in meta}
    return (
        '<section id="run" data-tab="run"><h2>Run</h2><h3>Object packs</h3>'
        f"{packs_html}<h3>Config, execution and versions</h3>"
        f'<pre class="config">{_text(json.dumps(shown, indent=2))}</pre></section>'
    )


# A code span: a run of backticks, then anything up to a run of the same length (CommonMark).
_CODE_SPAN = re.compile(r"(?<!`)(`+)(?!`)(.+?)(?<!`)\1(?!`)")


def markdown_html(markdown: str) -> str:
    """The markdown tables.py writes (headings, paragraphs, pipe tables; **bold** and `code`) as HTML."""
    blocks, table = [], []

    def flush_table() -> None:
        if table:
            head, rows = table[0], table[2:]
            cells = "".join(f"<th>{_inline(c)}</th>" for c in head)
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in rows)
            blocks.append(f'<div class="tablewrap"><table><tr>{cells}</tr>{body}</table></div>')
            table.clear()

    for line in markdown.splitlines():
        if line.startswith("|"):
            # A cell ends at a | that no backslash escapes (tables.code escapes those in names).
            cells = re.split(r"(?<!\\)\|", line.strip().removeprefix("|").removesuffix("|"))
            table.append([cell.strip().replace("\\|", "|") for cell in cells])
            continue
        flush_table()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            tag = "h2" if level == 1 else "h3"
            if level > 1:  # the page has its own title: table.md's "# hifics-bench results" is left out
                blocks.append(f"<{tag}>{_inline(line.lstrip('#').strip())}</{tag}>")
        elif line.strip():
            blocks.append(f"<p>{_inline(line)}</p>")
    flush_table()
    return "\n".join(blocks)


# Every text the page shows passes one of these three: each escapes it for HTML and makes it printable, since
# grounder names and messages come from plug-ins.
def _inline(text: str) -> str:
    codes: list[str] = []

    def stash(span: re.Match) -> str:  # code spans set aside first: a name's own ** or ` stays as it is
        content = span.group(2)
        if content.startswith(" ") and content.endswith(" ") and content.strip():
            content = content[1:-1]  # CommonMark: the padding around a fence's content (tables.code adds it)
        codes.append(f"<code>{html.escape(content, quote=False)}</code>")
        return f"\0{len(codes) - 1}\0"  # printable() leaves no NUL in the text: a safe placeholder

    escaped = html.escape(_CODE_SPAN.sub(stash, printable(text)), quote=False)
    escaped = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)
    return re.sub(r"\0(\d+)\0", lambda match: codes[int(match.group(1))], escaped)


def _text(text: str) -> str:
    return html.escape(printable(text), quote=False)


def _attr(text: str) -> str:
    return html.escape(printable(text), quote=True)


def _asset(name: str) -> str:
    return resources.files("hifics_sim.bench").joinpath("report_assets", name).read_text()
