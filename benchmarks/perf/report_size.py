"""What ``hifics-bench report`` costs for a long run: synthetic records (no simulation) written as a run's folder,
then the report rebuilt in a fresh process; prints the page's size, the time and the peak memory.

The records are two grounders' over every object split, level and category, a third of "mine"'s failed;
the episodes that ``--save-episodes failures`` keeps get (empty) picture files, so the cards link what a run's
would. Figures: the whole ``hifics-bench report DIR`` (summary, tables, plots, page) and the page's part alone
(``write_report``): its seconds and the peak resident memory while it ran; the page's bytes, and those of the
card scripts beside it where there are any; with ``--browser``, how long headless Chromium takes to open the
page on its episodes tab.

    python -m benchmarks.perf.report_size --episodes 100000
    python -m benchmarks.perf.report_size --episodes 2000 --browser --keep /tmp/report-2000
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from assets import CATEGORIES, SPLITS
from hifics_sim.bench import BenchConfig
from hifics_sim.bench.episode_files import PICTURES_FOLDER, episode_stem, failed
from hifics_sim.bench.plan import episode_seed
from hifics_sim.bench.runner import prepare_output

BROWSER_TIMEOUT_S = 600
# Run in a fresh process, so that its memory is the report's alone: the peak (VmHWM) is reset just before the
# page is written, and read again after it (the whole command's peak is the larger of that and the one before).
_CHILD = """
import json, re, sys, time
from pathlib import Path
import hifics_sim.bench.runner as runner

def status(field):
    return int(re.search(field + r":\\s+(\\d+) kB", Path("/proc/self/status").read_text()).group(1)) / 1024

figures = {}
write_report = runner.write_report

def timed(*args, **kwargs):
    figures["before_page_mb"], figures["peak_before_page_mb"] = status("VmRSS"), status("VmHWM")
    Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
    start = time.perf_counter()
    result = write_report(*args, **kwargs)
    figures["page_s"], figures["page_peak_mb"] = time.perf_counter() - start, status("VmHWM")
    return result

runner.write_report = timed
start = time.perf_counter()
runner.rebuild_reports(Path(sys.argv[1]))
figures["total_s"] = time.perf_counter() - start
figures["total_peak_mb"] = max(figures["peak_before_page_mb"], status("VmHWM"))
print(json.dumps(figures))
"""


def synthetic_run(out: Path, episodes: int, pictures: bool) -> int:
    """A run's folder with ``episodes`` synthetic records in ``out``; returns how many picture files it got."""
    grounders = ("oracle", "mine")
    cells = len(grounders) * len(SPLITS) * 3 * len(CATEGORIES)
    per_cell = -(-episodes // cells)
    config = BenchConfig(grounders=grounders, objects=SPLITS, episodes_per_cell=per_cell, image_size=(160, 120))
    prepare_output(out, config, resume=False)
    rng = random.Random(0)
    folder = out / PICTURES_FOLDER
    folder.mkdir(parents=True, exist_ok=True)
    written = count = 0
    with (out / "results.jsonl").open("w") as results:
        for grounder in grounders:
            for split in SPLITS:
                for level in (1, 2, 3):
                    for category in CATEGORIES:
                        for index in range(per_cell):
                            if count == episodes:
                                break
                            record = _record(rng, grounder, split, level, category, index)
                            results.write(json.dumps(record, sort_keys=True) + "\n")
                            count += 1
                            if pictures and (failed(record) or index == 0):
                                stem = episode_stem(record)
                                names = [f"{stem}_r{k}.jpg" for k in range(len(record["queries"]))]
                                for name in [*names, f"{stem}_grasp.jpg", f"{stem}_lift.jpg"]:
                                    (folder / name).touch()
                                    written += 1
    return written


def _record(rng: random.Random, grounder: str, split: str, level: int, category: str, index: int) -> dict:
    rounds = rng.randint(1, 4)
    missed = grounder == "mine" and rng.random() < 0.2
    dropped = grounder == "mine" and not missed and rng.random() < 0.15
    ious = [round(rng.random(), 3) for _ in range(rounds)]
    return {
        "grounder": grounder,
        "split": split,
        "level": level,
        "category": category,
        "index": index,
        "seed": episode_seed(0, level, category, index),
        "views": 1,
        "queries": [
            {"text": f"the {'small ' * k}red {category} on the left", "count": k + 1, "attributes": {}}
            for k in range(rounds)
        ],
        "minimal_count": 1,
        "iou": ious,
        "correct_round": None if missed else rounds - 1,
        "sa": 0.0 if missed else 100.0,
        "ga": 0.0 if missed or dropped else 100.0,
        "failure": "missed" if missed else "dropped" if dropped else None,
        "grasp_detail": "closed on 0.031 m; lifted 0.12 m" if not missed else "no contact",
        "error": None,
        "error_type": None,
        "target_name": f"{category} {index % 7}",
        "target_variant": None,
        "timings": {"episode_s": 1.0, "predict_s": 0.1, "plan_s": 0.2, "reset_s": 0.3},
    }


def _browser_s(page: Path) -> float | None:
    """Seconds headless Chromium takes to give the page's DOM on its episodes tab (None: no Chromium; inf: it
    had not after ``BROWSER_TIMEOUT_S``)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        return None
    command = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom"]
    start = time.perf_counter()
    try:
        subprocess.run(
            [*command, f"{page.resolve().as_uri()}#tab=episodes"], capture_output=True, timeout=BROWSER_TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return float("inf")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100_000)
    parser.add_argument("--no-pictures", action="store_true", help="no picture files: cards without pictures")
    parser.add_argument("--browser", action="store_true", help="also time headless Chromium opening the page")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR", help="build the run here and keep it")
    args = parser.parse_args()
    out = args.keep or Path(tempfile.mkdtemp(prefix="report-size-"))
    try:
        start = time.perf_counter()
        pictures = synthetic_run(out, args.episodes, not args.no_pictures)
        print(f"synthetic run: {args.episodes} episodes, {pictures} picture files, {time.perf_counter() - start:.1f} s")
        child = subprocess.run([sys.executable, "-c", _CHILD, str(out)], capture_output=True, text=True, check=False)
        if child.returncode != 0:
            sys.exit(f"hifics-bench report failed:\n{child.stderr[-3000:]}")
        figures = json.loads(child.stdout.strip().splitlines()[-1])
        page = out / "report" / "index.html"
        chunks = sorted((out / "report" / "cards").glob("*.js")) if (out / "report" / "cards").is_dir() else []
        figures |= {
            "episodes": args.episodes,
            "page_mb": page.stat().st_size / 1e6,
            "chunks": len(chunks),
            "chunks_mb": sum(path.stat().st_size for path in chunks) / 1e6,
            "first_chunk_mb": chunks[0].stat().st_size / 1e6 if chunks else 0.0,
        }
        if args.browser:
            figures["browser_s"] = _browser_s(page)
        print(
            f"hifics-bench report: {figures['total_s']:.1f} s, peak RSS {figures['total_peak_mb']:.0f} MB; the page's "
            f"part {figures['page_s']:.1f} s, peak RSS {figures['page_peak_mb']:.0f} MB while it ran "
            f"({figures['before_page_mb']:.0f} MB as it began)"
        )
        print(
            f"report/index.html {figures['page_mb']:.2f} MB; {figures['chunks']} card scripts beside it, "
            f"{figures['chunks_mb']:.2f} MB in all, the first {figures['first_chunk_mb']:.3f} MB"
        )
        if figures.get("browser_s") == float("inf"):
            print(f"headless Chromium had not opened it on the episodes tab after {BROWSER_TIMEOUT_S} s")
            figures["browser_s"] = None
        elif figures.get("browser_s") is not None:
            print(f"headless Chromium opens it on the episodes tab in {figures['browser_s']:.1f} s")
        print(json.dumps(figures))
    finally:
        if args.keep is None:
            shutil.rmtree(out, ignore_errors=True)


if __name__ == "__main__":
    main()
