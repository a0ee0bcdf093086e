"""The report's page from synthetic records (no simulation): in a real browser (headless Chromium), with odd
addresses and with many episodes."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from assets import CATEGORIES
from hifics_sim.bench import BenchConfig, build_summary
from hifics_sim.bench.plan import episode_seed
from hifics_sim.bench.report import REPORT_FILE, write_report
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
    return config, sort_records(records, config)


def synthetic_report(out: Path, per_cell: int) -> list[dict]:
    """The report of ``synthetic_records(per_cell)`` in ``out``; returns the records."""
    config, records = synthetic_records(per_cell)
    summary = build_summary(records, config, {"config": config.to_json()})
    write_report(out, summary, records, table_markdown(summary))
    return records


def dump(out: Path, fragment: str) -> tuple[str, str]:
    """(the DOM once the page's scripts ran, Chromium's log) of the report in ``out`` opened at ``#fragment``."""
    url = (out / REPORT_FILE).resolve().as_uri()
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
