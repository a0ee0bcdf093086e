"""The report's page from synthetic records (no simulation): in a real browser (headless Chromium), with odd
addresses and with many episodes."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from assets import CATEGORIES
from hifics_sim.bench import BenchConfig, build_summary
from hifics_sim.bench.episode_files import failed
from hifics_sim.bench.plan import episode_seed
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.report import REPORT_FILE, write_report
from hifics_sim.bench.report_cards import CARDS_FOLDER, episode_key
from hifics_sim.bench.summary import sort_records
from hifics_sim.bench.tables import table_markdown

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NO_CHROMIUM = "needs headless Chromium: apt-get install -y chromium (Debian; .ci/run installs it)"
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)


def synthetic_records(per_cell: int) -> tuple[BenchConfig, list[dict]]:
    """(config, records): two grounders, three levels, every category, ``per_cell`` episodes per cell; "mine"
    fails every third episode (missed) and every fifth (slipped)."""
    config = BenchConfig(grounders=("oracle", "mine"), objects=("seen",), episodes_per_cell=per_cell)
    records = []
    for grounder in config.grounders:
        for level in (1, 2, 3):
            for category in CATEGORIES:
                for index in range(per_cell):
                    missed = grounder == "mine" and index % 3 == 0
                    slipped = grounder == "mine" and index % 5 == 1
                    sa, ga = (0.0 if missed else 100.0), (0.0 if missed or slipped else 100.0)
                    records.append(
                        as_read(
                            {
                                "grounder": grounder,
                                "split": "seen",
                                "level": level,
                                "category": category,
                                "index": index,
                                "seed": episode_seed(0, level, category, index),
                                "views": 1,
                                "queries": [{"text": f"the {category}", "count": 1, "attributes": {}}],
                                "iou": [0.1 if missed else 0.9],
                                "sa": sa,
                                "ga": ga,
                                "failure": "missed" if missed else "slipped" if slipped else None,
                                "error": None,
                                "error_type": None,
                                "timings": {"episode_s": 1.0},
                                "correct_round": None if missed else 0,
                                "target_name": category,
                            }
                        )
                    )
    return config, sort_records(records, config)


def as_read(values: dict) -> dict:
    """A record as read_results gives it: its fields checked, what it leaves out filled in."""
    return EpisodeRecord.from_json(values).to_json()


def synthetic_report(out: Path, per_cell: int, **paging) -> list[dict]:
    """The report of ``synthetic_records(per_cell)`` in ``out`` (``paging``: ``write_report``'s chunk and page
    sizes); returns the records."""
    config, records = synthetic_records(per_cell)
    summary = build_summary(records, config, {"config": config.to_json()})
    write_report(out, summary, records, table_markdown(summary), **paging)
    return records


def chunk_cards(out: Path) -> list[list[str]]:
    """Each card script's cards (their HTML), in the scripts' order."""
    chunks = []
    for path in sorted((out / CARDS_FOLDER).glob("chunk-*.js")):
        call = re.fullmatch(r"hificsCards\((\d+), (.*)\);\n", path.read_text(), re.DOTALL)
        assert call and int(call.group(1)) == len(chunks), path
        chunks.append(json.loads(call.group(2)))
    return chunks


def card_keys(text: str) -> list[str]:
    return [html.unescape(key) for key in re.findall(r'<article class="card[^"]*" data-episode="([^"]*)"', text)]


def dump(out: Path, fragment: str, page: str = "index.html") -> tuple[str, str]:
    """(the DOM once the page's scripts ran, Chromium's log) of the report in ``out`` opened at ``#fragment``."""
    url = (out / "report" / page).resolve().as_uri()
    result = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0"]
        + ["--virtual-time-budget=5000", "--dump-dom", f"{url}#{fragment}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout, result.stderr


def console(log: str) -> list[str]:
    return [line for line in log.splitlines() if ":CONSOLE" in line]


@needs_chromium
def test_an_address_that_does_not_decode_leaves_the_script_working(tmp_path):
    synthetic_report(tmp_path, per_cell=2)
    dom, log = dump(tmp_path, "tab=episodes&outcome=%E0%A4%A&grounder=mine&%ZZ=1")
    assert not console(log), console(log)  # no uncaught error
    assert re.search(r'<a href="#tab=episodes" data-tab="episodes" class="active"', dom)  # the tabs work
    assert re.search(r'<section id="overview" data-tab="overview" hidden', dom)
    assert 'data-shown="30"' in dom  # mine's 30 episodes: the good parts applied, the bad one left out


def test_a_long_runs_cards_are_in_scripts_beside_the_page_loaded_as_they_are_shown(tmp_path):
    records = synthetic_report(tmp_path, per_cell=10, chunk_size=50, page_size=40)  # 300 episodes
    chunks = chunk_cards(tmp_path)
    assert [len(chunk) for chunk in chunks] == [50] * 6
    keys = [key for chunk in chunks for key in card_keys("".join(chunk))]
    by_key = {episode_key(r): r for r in records}
    assert sorted(keys) == sorted(by_key) and [failed(by_key[k]) for k in keys] == sorted(
        (failed(r) for r in records), reverse=True
    )  # every episode once, failed ones first
    page = (tmp_path / REPORT_FILE).read_text()
    assert "<article" not in page  # the page holds the filters and the index, no card
    index = json.loads(re.search(r'<script type="application/json" id="card-index">(.*?)</script>', page).group(1))
    assert len(index["cards"]) == 300 and index["chunk"] == 50 and index["page"] == 40 and index["folder"] == "cards"
    # a number per card, of its combination of filter values: oracle's 15 cells, mine's with three outcomes each
    assert len(index["combos"]) == 15 + 45
    if CHROMIUM is None:
        pytest.skip(NO_CHROMIUM)
    dom, log = dump(tmp_path, "tab=episodes")
    assert not console(log), console(log)
    assert card_keys(dom) == keys[:40] and 'data-shown="300"' in dom and 'data-rendered="40"' in dom
    assert 'src="cards/chunk-0000.js"' in dom and "chunk-0001" not in dom  # the first chunk alone
    assert re.search(r'<button type="button" id="more">Show 40 more \(260 not shown\)</button>', dom)
    # oracle's cards come after mine's failures: a filter loads the chunks its first cards are in
    dom, _ = dump(tmp_path, "tab=episodes&grounder=oracle")
    oracle = [key for key in keys if key.startswith("oracle|")]
    assert card_keys(dom) == oracle[:40] and 'data-shown="150"' in dom and "chunk-0000" not in dom
    # two clicks on "Show more": 120 cards, from the first three chunks
    clicks = "<script>[400, 800].forEach(function (t) { setTimeout(function () { more.click(); }, t); });</script>"
    (tmp_path / "report" / "more.html").write_text(page.replace("</body>", clicks + "</body>"))
    dom, _ = dump(tmp_path, "tab=episodes", page="more.html")
    assert card_keys(dom) == keys[:120] and "chunk-0002" in dom and "chunk-0003" not in dom
    # a smaller report in the same folder leaves none of the earlier chunks behind
    synthetic_report(tmp_path, per_cell=2, chunk_size=50)
    assert [len(chunk) for chunk in chunk_cards(tmp_path)] == [50, 10]
