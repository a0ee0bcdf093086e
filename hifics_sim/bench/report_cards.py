"""The report's episode browser: a card per episode, in scripts beside the page, and the small index the
page's filters use.

A long run's cards in the page itself made it too large to open (96,000 episodes: a 73.6 MB page). So the page
holds the filters and, per card, only which of their values it has (``card_index``); the cards are in
``report/cards/chunk-NNNN.js``, ``CHUNK_SIZE`` to a file, each a call ``hificsCards(number, [card HTML, ...])``.
report.js adds a chunk's ``<script src>`` when it is about to show one of its cards: a page opened from the
file system may not fetch a file, but it may load a script. It shows the first ``PAGE_SIZE`` cards that match
the filters, and ``PAGE_SIZE`` more per click on "Show more".
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from grasping.planners import DEFAULT_PLANNER
from hifics_sim.bench.episode_files import PICTURES_FOLDER, episode_stem, failed
from hifics_sim.bench.language import DEFAULT_PHRASING, is_absent, phrasing_of
from hifics_sim.bench.plan import NOMINAL_LABEL, record_key
from hifics_sim.bench.results import write_atomic
from hifics_sim.bench.text import html_attr, html_text

CARDS_FOLDER = "report/cards"
VIDEOS_FOLDER = "videos"
# 250 cards are about 250 kB: small enough that a filter whose first page of cards is spread over many
# chunks still loads little, and few enough files (400 for 100,000 episodes).
CHUNK_SIZE = 250
PAGE_SIZE = 100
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
        if record["no_target_correct"] is True:
            return "no target: right"
        return "no target: false grasp" if record["false_grasp"] else "no target: masked"
    if record["failure"] is not None:
        return record["failure"]
    return "grounding missed" if record["sa"] < 100 else "success"


def facets(record: dict[str, Any]) -> dict[str, str]:
    """The card's value of each filter."""
    planner = record["planner"]
    return {
        "grounder": record["grounder"] + ("" if planner == DEFAULT_PLANNER else f" + {planner}"),
        "split": record["split"],
        "level": str(record["level"]),
        "category": record["category"],
        "conditions": record["conditions"],
        "phrasing": phrasing_of(record),
        "target": "absent" if is_absent(record) else "present",
        "outcome": outcome(record),
    }


def episode_key(record: dict[str, Any]) -> str:
    """The episode's key (``record_key``: grounder, planner, conditions, split, level, category, index) as text."""
    return "|".join(str(part) for part in record_key(record))


class EpisodeFiles:
    """Which pictures and clips of a run exist: each folder listed once, not a file looked up per picture."""

    def __init__(self, out: Path) -> None:
        self._out, self._listed = Path(out), {}

    def has(self, folder: str, name: str) -> bool:
        if folder not in self._listed:
            try:
                self._listed[folder] = set(os.listdir(self._out / folder))
            except OSError:  # no such folder: nothing was saved
                self._listed[folder] = set()
        return name in self._listed[folder]


def episode_card(out: Path, record: dict[str, Any], files: EpisodeFiles | None = None) -> str:
    """One episode's card: what it was, its query ladder with each round's IoU (and picture), the grasp.
    ``files``: the run's pictures and clips (default: those in ``out``)."""
    files = files or EpisodeFiles(out)
    values = facets(record)
    stem = episode_stem(record)
    state = (
        "partial"
        if failed(record) and not is_absent(record) and record["ga"] == 100
        else "failed"
        if failed(record)
        else "ok"
    )
    data = " ".join(f'data-{facet}="{html_attr(value)}"' for facet, value in values.items())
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
        [f"#{record['index']}", f"seed {record['seed']}", html_text(which)]
        + ([] if values["conditions"] == NOMINAL_LABEL else [html_text(values["conditions"])])
        + ([] if values["phrasing"] == DEFAULT_PHRASING else [f"{values['phrasing']} phrasing"])
        + [scores, f'<span class="outcome">{html_text(values["outcome"])}</span>']
    )
    parts = [
        f'<article class="card {state}" data-episode="{html_attr(episode_key(record))}" {data}>',
        f"<h4>{html_text(title)}</h4>",
        f'<div class="facts">{facts}</div>',
    ]
    if record["error"] is not None:
        parts.append(f'<div class="detail">{html_text(record["error"])}</div>')
    rounds = []
    for index, (query, iou) in enumerate(zip(record["queries"], record["iou"], strict=False)):
        ious = iou if isinstance(iou, list) else [iou]
        correct = record["correct_round"]
        right = index == (correct[0] if isinstance(correct, list) else correct)
        picture = _picture(files, f"{stem}_r{index}.jpg", f"round {index}")
        iou_text = ", ".join(f"{value:.2f}" for value in ious)
        rounds.append(
            f'<li class="{"right" if right else ""}"><span><b>{index}.</b> {html_text(query["text"])} '
            f'<span class="iou">A={query["count"]} · IoU {iou_text}</span></span>{picture}</li>'
        )
    if rounds:
        # One view: the rounds side by side; five: one wide strip of views per round, stacked.
        layout = "rounds-across" if record["views"] == 1 else "rounds-down"
        parts.append(f'<ol class="{layout}">{"".join(rounds)}</ol>')
    grasp = _picture(files, f"{stem}_grasp.jpg", "grasp on the top view") + _picture(
        files, f"{stem}_lift.jpg", "after the grasp"
    )
    if grasp:
        parts.append(f'<div class="grasp">{grasp}</div>')
    if record["grasp_detail"]:
        parts.append(f'<div class="detail">grasp: {html_text(record["grasp_detail"])}</div>')
    if files.has(VIDEOS_FOLDER, f"{stem}.gif"):
        parts.append(f'<div class="detail"><a href="../{VIDEOS_FOLDER}/{html_attr(stem)}.gif">clip</a></div>')
    parts.append("</article>")
    return "".join(parts)


def _picture(files: EpisodeFiles, name: str, alt: str) -> str:
    if not files.has(PICTURES_FOLDER, name):
        return ""
    relative = PICTURES_FOLDER.split("/", 1)[1]  # the page is in report/, beside the pictures' folder
    return f'<img loading="lazy" alt="{html_attr(alt)}" src="{relative}/{html_attr(name)}">'


def chunk_name(number: int) -> str:
    """A chunk's file name under ``CARDS_FOLDER`` (report.js names it the same way)."""
    return f"chunk-{number:04d}.js"


def write_browser(
    out: Path, records: Sequence[dict[str, Any]], chunk_size: int = CHUNK_SIZE, page_size: int = PAGE_SIZE
) -> str:
    """Write the cards of ``records`` (sorted) into ``out/report/cards/`` in chunks of ``chunk_size``, failed
    episodes first, and remove the chunks an earlier report had beyond them; returns the browser's section
    of the page: the filters, an empty place for the cards, and the cards' index."""
    # Failed episodes first; within each group the run's order.
    ordered = [r for r in records if failed(r)] + [r for r in records if not failed(r)]
    folder, files = Path(out) / CARDS_FOLDER, EpisodeFiles(out)
    folder.mkdir(parents=True, exist_ok=True)
    names = set()
    for number, start in enumerate(range(0, len(ordered), chunk_size)):
        cards = ",\n".join(json.dumps(episode_card(out, r, files)) for r in ordered[start : start + chunk_size])
        write_atomic(folder / chunk_name(number), f"hificsCards({number}, [\n{cards}\n]);\n")
        names.add(chunk_name(number))
    for stale in folder.glob("chunk-*.js"):
        if stale.name not in names:
            stale.unlink()
    index, values = card_index(ordered)
    index |= {"chunk": chunk_size, "page": page_size, "folder": CARDS_FOLDER.split("/", 1)[1]}
    selects = []
    for (facet, title), listed in zip(FACETS, values, strict=True):
        options = "".join(f'<option value="{html_attr(v)}">{html_text(v)}</option>' for v in sorted(listed, key=str))
        selects.append(
            f'<label>{title}<select data-facet="{facet}"><option value="">all ({len(listed)})</option>'
            f"{options}</select></label>"
        )
    legend = (
        '<p class="legend">Pictures: the true target outlined<span class="swatch" style="background:#00ff00"></span>'
        'green, the predicted mask<span class="swatch" style="background:#2878ff"></span>tinted blue; the grasp '
        'on the top view<span class="swatch" style="background:#ffdc00"></span>yellow when it held,'
        '<span class="swatch" style="background:#ff3c3c"></span>red when not. Episodes without pictures were '
        "not saved (--save-episodes).</p>"
    )
    empty = "" if ordered else '<p class="none">No episodes yet.</p>'
    # In a script element's text only "</script" would end it early: every "<" is written as its JSON escape.
    data = json.dumps(index, separators=(",", ":")).replace("<", "\\u003c")
    return (
        '<section id="episodes" data-tab="episodes"><h2>Episodes</h2>'
        f'<div class="filters">{"".join(selects)}<span id="shown"></span></div>{legend}{empty}'
        '<noscript><p class="none">The cards are in cards/*.js beside this page: they need JavaScript.</p></noscript>'
        '<div class="cards" id="cards"></div><p class="more"><button type="button" id="more" hidden>Show more'
        f'</button></p><script type="application/json" id="card-index">{data}</script></section>'
    )


def card_index(ordered: Sequence[dict[str, Any]]) -> tuple[dict[str, Any], list[list[str]]]:
    """(index, values): the filters' values (per facet, in order of appearance) and, per card in ``ordered``,
    the number of its combination of them: few combinations recur over many cards, so the index stays small
    (a number per card)."""
    values: list[list[str]] = [[] for _ in FACETS]
    positions: list[dict[str, int]] = [{} for _ in FACETS]
    combos: dict[tuple[int, ...], int] = {}
    cards = []
    for record in ordered:
        combo, mine = [], facets(record)
        for f, value in enumerate(mine[facet] for facet, _ in FACETS):
            if value not in positions[f]:
                positions[f][value] = len(values[f])
                values[f].append(value)
            combo.append(positions[f][value])
        cards.append(combos.setdefault(tuple(combo), len(combos)))
    index = {"facets": [facet for facet, _ in FACETS], "values": values, "combos": list(combos), "cards": cards}
    return index, values
