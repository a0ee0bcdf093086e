"""The run's report: report/index.html with a card per episode, its pictures, the failure breakdown, the
plots' fixes, and the page in a real browser (headless Chromium)."""

import html
import io
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.container import BarContainer
from PIL import Image
from test_report_pages import chunk_cards

from hifics_sim.bench import BenchConfig, Execution, build_summary, run_benchmark
from hifics_sim.bench.cli import main
from hifics_sim.bench.episode_files import episode_stem, failed
from hifics_sim.bench.episode_pictures import PICTURE_SIZES, pictured_rounds
from hifics_sim.bench.plan import Episode, episode_seed
from hifics_sim.bench.plots import plot_iou_by_count, plot_robustness, plot_sa_ga, plot_splits
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.report import REPORT_FILE, markdown_html
from hifics_sim.bench.report_cards import episode_card, episode_key, facets, outcome
from hifics_sim.bench.runner import prepare_output
from hifics_sim.bench.tables import failure_table, table_markdown
from hifics_sim.bench.worker import EpisodeRunner

SMALL = (160, 120)
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
NO_CHROMIUM = "needs headless Chromium: apt-get install -y chromium (Debian; .ci/run installs it)"


class WholeImageGrounder:
    """A plug-in that answers every query with the whole image: never right, so every episode fails."""

    def predict(self, rgb, query, depth=None, camera=None):
        return np.ones(rgb.shape[:2], dtype=bool)


CONFIG = BenchConfig(
    grounders=("oracle", "test_report:WholeImageGrounder"),
    objects=("seen",),
    levels=(1,),
    categories=("fruit", "soda can"),
    episodes_per_cell=2,
    image_size=SMALL,
)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One small run (8 episodes, half of them failed) with its report, pictures and the failures' clips."""
    out = tmp_path_factory.mktemp("run")
    run_benchmark(CONFIG, out, Execution(workers=2, video="failures"), progress=False)
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    return out, records


def cards(page: str) -> list[str]:
    return [html.unescape(key) for key in re.findall(r'<article class="card[^"]*" data-episode="([^"]*)"', page)]


def test_the_report_has_a_card_per_episode_failed_first_with_pictures_of_those_it_saved(run):
    out, records = run
    page = (out / REPORT_FILE).read_text() + "".join(card for chunk in chunk_cards(out) for card in chunk)
    keys = cards(page)
    assert len(keys) == len(records) == 8 and set(keys) == {episode_key(r) for r in records}
    by_key = {episode_key(r): r for r in records}
    outcomes = [failed(by_key[key]) for key in keys]
    assert outcomes == sorted(outcomes, reverse=True) and outcomes.count(True) >= 4  # failed first
    # No network: nothing is fetched from anywhere but the report's own folder.
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page) and "@import" not in page
    pictures = out / "report" / "episodes"
    for record in records:
        stem_files = list(pictures.glob(f"*_L1_{record['category'].replace(' ', '_')}_{record['index']}_r0.jpg"))
        assert stem_files, record["category"]
    # --save-episodes failures: failed episodes and each cell's first; an oracle success with index 1 has none.
    oracle_second = [r for r in records if r["grounder"] == "oracle" and r["index"] == 1 and not failed(r)]
    for record in oracle_second:
        assert not (pictures / f"oracle_seen_L1_{record['category'].replace(' ', '_')}_1_r0.jpg").exists()
    round_picture = Image.open(next(pictures.glob("test_report_WholeImageGrounder_*_r0.jpg")))
    assert round_picture.format == "JPEG" and round_picture.size == (240, 180)
    assert Image.open(next(pictures.glob("*_lift.jpg"))).size == (320, 240)
    # --video failures: clips of the failed episodes only, linked from their cards
    clips = sorted(path.name for path in (out / "videos").iterdir())
    whole = [r for r in records if r["grounder"] == "test_report:WholeImageGrounder"]
    failed_stems = {f"{episode_stem(r)}.gif" for r in whole}
    assert len(failed_stems) == 4 and failed_stems <= set(clips)
    assert all(name.startswith("test_report_WholeImageGrounder_") or "oracle" in name for name in clips)
    assert f'href="../videos/{episode_stem(whole[0])}.gif"' in page
    table = (out / "table.md").read_text()
    assert "## Failures" in table and "**Failures of `test_report:WholeImageGrounder`.**" in table


def test_report_rebuilds_the_same_page_from_the_results(run, capsys):
    out, _ = run
    before = (out / REPORT_FILE).read_bytes(), chunk_cards(out)
    (out / REPORT_FILE).unlink()
    shutil.rmtree(out / "report" / "cards")
    assert main(["report", str(out)]) == 0
    assert "report: file://" in capsys.readouterr().out
    assert ((out / REPORT_FILE).read_bytes(), chunk_cards(out)) == before


def test_report_of_a_folder_without_a_run_says_so(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["report", str(tmp_path)])
    assert exit_info.value.code == 2
    assert "holds no benchmark run (no config.json and results.jsonl)" in capsys.readouterr().err


def test_a_worker_draws_an_episodes_pictures_only_when_asked():
    episode = Episode("oracle", "seen", 1, "fruit", 0, episode_seed(0, 1, "fruit", 0))
    for mode, expected in (("all", {"r0", "grasp", "lift"}), ("none", set())):
        server = EpisodeRunner(views=1, image_size=SMALL, save_episodes=mode)
        try:
            record, files, _ = server.run(episode)
        finally:
            server.close()
        assert record["error"] is None
        assert {Path(name).stem.rsplit("_", 1)[1] for name in files} == expected
        for content in files.values():
            assert Image.open(io.BytesIO(content)).format == "JPEG"
    with pytest.raises(ValueError, match="save_episodes must be one of"):
        EpisodeRunner(views=1, image_size=SMALL, save_episodes="some")


def test_the_page_loads_in_chromium_without_errors_and_its_filters_narrow_the_cards(run, tmp_path):
    if CHROMIUM is None:
        pytest.skip(NO_CHROMIUM)
    out, records = run
    url = (out / REPORT_FILE).resolve().as_uri()

    def dump(fragment: str) -> tuple[str, str]:
        result = subprocess.run(
            [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr", "--v=0"]
            + ["--virtual-time-budget=3000", "--dump-dom", f"{url}#{fragment}"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 0, result.stderr[-2000:]
        return result.stdout, result.stderr

    dom, log = dump("tab=episodes")
    assert ":CONSOLE" not in log, [line for line in log.splitlines() if ":CONSOLE" in line]
    assert len(cards(dom)) == len(records) and f'data-shown="{len(records)}"' in dom
    dom, _ = dump("tab=episodes&grounder=oracle&category=fruit")
    shown = [card for card in re.findall(r"<article [^>]*>", dom) if " hidden" not in card]
    assert len(shown) == 2 and all(
        'data-grounder="oracle"' in card and 'data-category="fruit"' in card for card in shown
    )
    assert 'data-shown="2"' in dom
    screenshot = tmp_path / "report.png"
    subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,900"]
        + ["--virtual-time-budget=3000", f"--screenshot={screenshot}", f"{url}#tab=episodes"],
        capture_output=True,
        timeout=120,
        check=True,
    )
    pixels = np.asarray(Image.open(screenshot).convert("L"), dtype=float)
    assert pixels.std() > 20  # not blank: text, cards and pictures


# -- plots and tables from known records ------------------------------------------------------


def record(grounder, category, index, sa, ga, ious, counts, failure=None, conditions=None):
    values = {
        "grounder": grounder,
        "split": "seen",
        "level": 1,
        "category": category,
        "index": index,
        "seed": episode_seed(0, 1, category, index),
        "views": 1,
        "queries": [{"text": f"q{c}", "count": c, "attributes": {}} for c in counts],
        "iou": ious,
        "sa": sa,
        "ga": ga,
        "failure": failure,
        "error": None,
        "error_type": None,
        "timings": {"episode_s": 1.0},
        "correct_round": 0 if sa == 100 else None,
        "target_name": "apple",
    }
    return EpisodeRecord.from_json(values if conditions is None else {**values, "conditions": conditions}).to_json()


def known_summary(conditions=("nominal",)):
    config = BenchConfig(
        grounders=("oracle", "mine"), objects=("seen",), levels=(1,), categories=("fruit",), conditions=conditions
    )
    records = []
    for label in conditions:
        for index in range(4):
            records.append(record("oracle", "fruit", index, 100.0, 100.0, [1.0], [1], conditions=label))
            # "mine" never grounds: SA 0, GA 0 (missed), its queries of one and two attributes only
            records.append(record("mine", "fruit", index, 0.0, 0.0, [0.1, 0.2], [1, 2], "missed", conditions=label))
    return build_summary(records, config, {"config": config.to_json()})


def test_plots_keep_the_oracle_as_a_line_mark_zeros_and_fit_their_titles():
    summary = known_summary()
    figure = plot_sa_ga(summary, "seen")
    assert [axis.get_title() for axis in figure.axes] == ["mine: SA", "mine: GA"]  # no oracle panel
    assert any(line.get_label() == "oracle (Ov)" for line in figure.axes[0].collections)
    assert "0" in [text.get_text() for text in figure.axes[0].texts]  # mine's bars at 0 are marked
    figure.canvas.draw()
    frame = figure.bbox
    for text in figure.texts:  # the title, wrapped, within the figure
        box = text.get_window_extent()
        assert box.x0 >= frame.x0 and box.x1 <= frame.x1, text.get_text()
    figure = plot_iou_by_count(summary)
    [axis] = figure.axes
    assert [label.get_text() for label in axis.get_xticklabels()] == ["A=1", "A=2"]  # no empty bins
    bars = [c for c in axis.containers if isinstance(c, BarContainer)]
    assert len(bars) == 1 and axis.get_title() == "seen objects"  # mine's bars; the oracle is a line
    [legend] = plot_splits(summary).legends
    assert [text.get_text() for text in legend.get_texts()] == ["oracle", "mine"]  # one entry per grounder


def test_a_robustness_run_gets_a_plot_of_what_each_condition_costs():
    summary = known_summary(conditions=("nominal", "lighting=dark"))
    figure = plot_robustness(summary)
    assert [label.get_text() for label in figure.axes[0].get_yticklabels()] == ["lighting=dark"]
    assert "condition sets pooled" in plot_splits(summary).texts[0].get_text()


def test_the_failure_table_counts_reasons_per_cell():
    summary = known_summary()
    assert failure_table(summary, "oracle") is None
    table = failure_table(summary, "mine")
    assert "| Objects | Level | Category | Episodes | missed | SA < 100 |" in table
    assert "| seen | 1 | Fruit | 4 | 4 | 4 |" in table and "| **all** |  |  | **4** | **4** | **4** |" in table


def test_an_absent_target_episode_fails_only_with_a_mask_and_says_how_it_ended():
    absent = {**record("mine", "fruit", 0, 0.0, 0.0, [0.0], [1]), "target_present": False}
    right = {**absent, "no_target_correct": True, "false_grasp": False}
    grasped = {**absent, "no_target_correct": False, "false_grasp": True}
    assert not failed(right) and outcome(right) == "no target: right"
    assert failed(grasped) and outcome(grasped) == "no target: false grasp"
    assert facets(grasped)["target"] == "absent" and facets(right)["phrasing"] == "seen"
    card = episode_card(Path("/nonexistent"), grasped)
    assert "request made from the apple" in card and "SA 0" not in card and 'class="card failed"' in card


def test_five_view_episodes_picture_the_minimal_the_grounding_and_the_last_round():
    assert pictured_rounds(4, 2, views=1) == [0, 1, 2, 3]
    assert pictured_rounds(5, 2, views=5) == [0, 2, 4] and pictured_rounds(5, None, views=5) == [0, 4]
    assert pictured_rounds(1, 0, views=5) == [0]
    assert PICTURE_SIZES[5].view[0] * 5 <= 800  # a round's five views stay one card wide


def test_a_pipe_or_backtick_in_a_plug_ins_name_stays_in_its_table_cell():
    names = ("oracle", "pkg:Odd|Name", "pkg:Tick`Name")
    config = BenchConfig(grounders=names, objects=("seen",), levels=(1,), categories=("fruit",))
    records = [record(name, "fruit", i, 0.0, 0.0, [0.1], [1], "missed") for name in names for i in range(2)]
    table = table_markdown(build_summary(records, config, {"config": config.to_json()}))
    for block in re.split(r"\n(?!\|)", table):  # each table: its header, rule and rows, as many cells each
        rows = [line for line in block.splitlines() if line.startswith("|")]
        assert len({len(re.split(r"(?<!\\)\|", row)) for row in rows}) <= 1, block
    assert "| `pkg:Odd\\|Name` | 1 |" in table and "| `` pkg:Tick`Name `` | 1 |" in table
    assert "**Failures of `pkg:Odd|Name`.**" in table  # no table there: the backslash would show
    page = markdown_html(table)
    assert "<td><code>pkg:Odd|Name</code></td>" in page and "<td><code>pkg:Tick`Name</code></td>" in page
    assert "<strong>Failures of <code>pkg:Odd|Name</code>.</strong>" in page


def test_a_run_without_episodes_gets_a_page_saying_so(tmp_path, capsys):
    prepare_output(tmp_path, CONFIG, resume=False)
    (tmp_path / "results.jsonl").write_text("")  # e.g. interrupted before its first episode ended
    assert main(["report", str(tmp_path)]) == 0
    page = (tmp_path / REPORT_FILE).read_text()
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "No episodes yet." in page and "0 episodes" in page and "No plots." in page
    assert "No episode has finished yet" in (tmp_path / "table.md").read_text()
    assert json.loads((tmp_path / "summary.json").read_text())["meta"]["config"] == CONFIG.to_json()
