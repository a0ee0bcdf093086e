"""A run's folder -> report/index.html: the tables, the plots and one card per episode.

The page holds its style, script and plots; the episode cards are in scripts beside it, loaded as they are
shown (``report_cards``), and the episode pictures the workers drew (``episode_pictures``) and the clips
beside those, linked by relative paths, so the folder can be moved and opened from the file system, with no
network. Built from summary.json's figures, results.jsonl's records and the files on disk alone:
``hifics-bench report DIR`` rebuilds it.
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

from hifics_sim.bench.report_cards import CHUNK_SIZE, PAGE_SIZE, write_browser
from hifics_sim.bench.results import write_atomic
from hifics_sim.bench.text import html_text, printable

REPORT_FOLDER = "report"
REPORT_FILE = f"{REPORT_FOLDER}/index.html"
TABS = (("overview", "Overview"), ("failures", "Failures"), ("episodes", "Episodes"), ("run", "Run"))


def write_report(
    out: Path,
    summary: dict[str, Any],
    records: Sequence[dict[str, Any]],
    table: str,
    chunk_size: int = CHUNK_SIZE,
    page_size: int = PAGE_SIZE,
) -> Path:
    """Write ``out/report/index.html`` and its cards (``report_cards.write_browser``: ``chunk_size`` to a
    script, ``page_size`` shown at a time) from the run's summary, (sorted) records and table.md's text
    (``tables.table_markdown``); returns the page's path."""
    path = Path(out) / REPORT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    browser = write_browser(Path(out), records, chunk_size, page_size)  # the cards first, then the page
    write_atomic(path, report_html(Path(out), summary, len(records), table, browser))
    return path


def report_html(out: Path, summary: dict[str, Any], episodes: int, table: str, browser: str) -> str:
    """The page's text; ``out`` is the run's folder, where the plots are looked up, ``table`` table.md's text,
    whose tables the page shows (its failures in a tab of their own), ``browser`` the episodes' section."""
    tables, _, failures = table.partition("\n## Failures\n")
    config = summary["meta"]["config"]
    meta = summary["meta"]
    subtitle = (
        f"{episodes} episodes · {', '.join(config['grounders'])} · {config['protocol']} protocol, "
        f"{config['views']} view(s), {config['episodes_per_cell']} per cell · seed {config['seed']} · "
        f"commit {meta.get('git_commit') or 'unknown'}"
    )
    body = [
        '<header class="top"><h1>hifics-bench report</h1>',
        f"<p>{html_text(subtitle)}</p></header>",
        '<nav class="tabs">'
        + "".join(f'<a href="#tab={tab}" data-tab="{tab}">{title}</a>' for tab, title in TABS)
        + "</nav>",
        "<main>",
        _overview(out, tables),
        _failures(failures),
        browser,
        _run_section(summary),
        "</main>",
        f"<script>{_asset('report.js')}</script>",
    ]
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>hifics-bench report: {html_text(', '.join(config['grounders']))}</title>",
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
        f'<figure class="plot"><img alt="{html_text(plot.stem)}" src="data:image/png;base64,'
        f'{base64.b64encode(plot.read_bytes()).decode()}"><figcaption>plots/{html_text(plot.name)}</figcaption></figure>'
        for plot in plots
    )
    folded = "".join(
        f'<details class="split"{" open" if index == 0 else ""}><summary>Objects: {html_text(part.split(chr(10), 1)[0])}: '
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


def _run_section(summary: dict[str, Any]) -> str:
    meta = summary["meta"]
    packs = meta.get("object_packs") or []
    pack_rows = "".join(
        f"<tr><td>{html_text(str(pack.get('name', '?')))}</td><td>{html_text(str(pack.get('license', '?')))}</td>"
        f"<td>{html_text(str(pack.get('attribution', '')))}</td></tr>"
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
        f'<pre class="config">{html_text(json.dumps(shown, indent=2))}</pre></section>'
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


# Every text the page shows passes this or text.html_text and html_attr: each escapes it for HTML and makes it
# printable, since grounder names and messages come from plug-ins.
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


def _asset(name: str) -> str:
    return resources.files("hifics_sim.bench").joinpath("report_assets", name).read_text()
