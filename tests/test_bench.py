"""hifics-bench: episode seeds, reports from known records, errors, a parallel run, crash/timeout, resume, Ray."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from assets import SPLITS
from grounding.oracle import OracleGrounder
from hifics_sim.bench import BenchConfig, Execution, build_summary, episode_seed, plan_episodes, run_benchmark
from hifics_sim.bench.cli import main
from hifics_sim.bench.episode_files import episode_stem
from hifics_sim.bench.plan import SUITES, Episode
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.runner import prepare_output, read_results
from hifics_sim.bench.tables import split_table, table3, table5, table_markdown
from hifics_sim.bench.worker import EpisodeRunner

SMALL = (160, 120)
MARKER_ENV = "HIFICS_TEST_FLAKY_DIR"


class FlakyGrounder(OracleGrounder):
    """The oracle, except that its first call kills the worker process and its second hangs."""

    def predict(self, rgb, query, depth=None, camera=None, *, target_mask=None):
        folder = Path(os.environ[MARKER_ENV])
        calls = len(list(folder.iterdir()))
        (folder / f"call-{calls}").touch()
        if calls == 0:
            os._exit(3)
        if calls == 1:
            time.sleep(120)
        return super().predict(rgb, query, depth, camera, target_mask=target_mask)


class RaisingGrounder:
    """A plug-in (predict only) whose every call raises, with a message over two lines."""

    def predict(self, rgb, query, depth=None, camera=None):
        raise RuntimeError("grounder exploded\nsecond line of the message")


class NaNMaskGrounder:
    """A plug-in (predict only) that returns a float mask full of NaN."""

    def predict(self, rgb, query, depth=None, camera=None):
        return np.full(rgb.shape[:2], np.nan)


THREAD_VARIABLES = ("LP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class EnvironmentReportingGrounder(OracleGrounder):
    """The oracle, writing the thread limits its worker process started with to a file."""

    def predict(self, rgb, query, depth=None, camera=None, *, target_mask=None):
        seen = {name: os.environ.get(name) for name in THREAD_VARIABLES}
        (Path(os.environ[MARKER_ENV]) / "environment.json").write_text(json.dumps(seen))
        return super().predict(rgb, query, depth, camera, target_mask=target_mask)


def record(
    level,
    category,
    index,
    sa,
    ga,
    ious,
    counts,
    failure=None,
    error=None,
    error_type=None,
    grounder="oracle",
    split="seen",
):
    return EpisodeRecord.from_json(
        {
            "grounder": grounder,
            "split": split,
            "level": level,
            "category": category,
            "index": index,
            "seed": episode_seed(0, level, category, index),
            "views": 1,
            "queries": [{"text": f"q{c}", "count": c, "attributes": {}} for c in counts],
            "iou": ious,
            "sa": sa,
            "ga": ga,
            "failure": "error" if error else failure,
            "error": error,
            "error_type": error_type,
            "timings": {} if error else {"episode_s": 1.0},
        }
    ).to_json()


def means(scores):
    """A scores() dict without its intervals."""
    return {key: value for key, value in scores.items() if not key.endswith("_ci")}


def strip_timings(value):
    """A summary or record without anything measured in seconds (or the run's execution facts)."""
    if isinstance(value, dict):
        return {k: strip_timings(v) for k, v in value.items() if k not in ("timings", "execution")}
    return value


def test_episode_seeds_are_shared_by_grounders_and_stable():
    config = BenchConfig(grounders=("oracle", "other"), episodes_per_cell=2)
    episodes = plan_episodes(config)
    assert len(episodes) == 2 * 3 * 3 * 5 * 2  # grounders x object splits x levels x categories x episodes
    by_grounder = {g: {e.key[3:7]: e.seed for e in episodes if e.grounder == g} for g in config.grounders}
    assert by_grounder["oracle"] == by_grounder["other"]
    assert {e.conditions for e in episodes} == {"nominal"}
    # every (level, category, index) its own seed, shared by the splits (whose scenes differ all the same)
    assert len(set(by_grounder["oracle"].values())) == 30
    assert {split for split, *_ in by_grounder["oracle"]} == set(SPLITS)
    assert all(0 <= seed < 2**31 for seed in by_grounder["oracle"].values())
    # a run over a subset replays exactly those episodes of the full protocol; another run seed does not
    subset = plan_episodes(
        BenchConfig(
            grounders=("oracle",), objects=("novel-class",), levels=(2,), categories=("hardware",), episodes_per_cell=2
        )
    )
    assert [e.seed for e in subset] == [by_grounder["oracle"][("novel-class", 2, "hardware", i)] for i in range(2)]
    assert episode_seed(1, 2, "hardware", 0) != episode_seed(0, 2, "hardware", 0)
    # every condition set of a suite meets the same scenes
    suite = plan_episodes(BenchConfig(grounders=("oracle",), conditions=SUITES["robustness"], levels=(1,)))
    by_conditions = {c: [e.seed for e in suite if e.conditions == c] for c in SUITES["robustness"]}
    assert len(by_conditions) == 7 and len({tuple(seeds) for seeds in by_conditions.values()}) == 1
    assert SUITES["robustness"][1:3] == ("lighting=dark", "lighting=bright")
    with pytest.raises(ValueError, match="lighting"):
        BenchConfig(grounders=("oracle",), conditions=("lighting=dusk",))
    with pytest.raises(ValueError, match=r"must be written 'lighting=dark,depth_noise=d455'"):
        BenchConfig(grounders=("oracle",), conditions=("depth_noise=d455,lighting=dark",))


def test_summary_and_tables_from_known_records():
    config = BenchConfig(grounders=("oracle",), levels=(1, 2), categories=("fruit", "soda can"), episodes_per_cell=2)
    records = [
        record(1, "fruit", 0, 100.0, 100.0, [1.0], [1]),
        record(1, "fruit", 1, 75.0, 0.0, [0.2, 0.9], [1, 2], failure="missed"),
        record(2, "soda can", 0, 0.0, 0.0, [0.1, 0.3, 0.4, 0.45], [2, 3, 4, 5], failure="slipped"),
        record(2, "fruit", 0, 0.0, 0.0, [], [], error="worker process died (exit code 3)", error_type="worker_died"),
        record(1, "fruit", 0, 50.0, 100.0, [0.3, 0.8], [1, 2], split="novel-class"),
    ]
    summary = build_summary(records, config, {"config": config.to_json()})
    shuffled = records[::-1]
    random.Random(0).shuffle(shuffled)
    assert build_summary(shuffled, config, {"config": config.to_json()}) == summary  # order-free

    # all episodes together, then the same figures per object split (none for a split without episodes)
    assert means(summary["oracle"]["overall"]) == pytest.approx(
        {"sa": 45.0, "ga": 40.0, "miou": 4.45 / 9, "episodes": 5, "errors": 1}
    )
    assert set(summary["oracle"]["by_split"]) == {"seen", "novel-class"}
    assert means(summary["oracle"]["by_split"]["novel-class"]["overall"]) == pytest.approx(
        {"sa": 50.0, "ga": 100.0, "miou": 0.55, "episodes": 1, "errors": 0}
    )
    oracle = summary["oracle"]["by_split"]["seen"]
    assert means(oracle["overall"]) == pytest.approx(
        {"sa": 43.75, "ga": 25.0, "miou": 3.35 / 7, "episodes": 4, "errors": 1}
    )
    # each figure's 95 % interval beside it: a bootstrap for SA and mIoU, Wilson's for GA (1 success in 4)
    assert oracle["overall"]["sa_ci"] == [0.0, 87.5] and oracle["overall"]["miou_ci"] == pytest.approx([0.3125, 1.0])
    assert oracle["overall"]["ga_ci"] == pytest.approx([4.5587, 69.9358], abs=1e-4)
    assert summary["comparisons"] == []  # one grounder: nothing to compare
    assert oracle["by_cell"]["1"]["fruit"]["sa"] == 87.5 and oracle["by_cell"]["1"]["fruit"]["ga"] == 50.0
    assert oracle["by_level"]["2"]["miou"] == pytest.approx(0.3125)
    assert oracle["by_category"]["fruit"]["sa"] == pytest.approx(175 / 3)
    # A = 5 is binned with A = 4
    groups = oracle["by_attribute_count"]
    assert {a: g["n"] for a, g in groups.items()} == {"1": 2, "2": 2, "3": 1, "4": 2}
    assert [groups[a]["miou"] for a in "1234"] == pytest.approx([0.6, 0.5, 0.3, 0.425])
    assert oracle["precision"]["P@50"] == pytest.approx(2 / 7) and oracle["precision"]["P@90"] == pytest.approx(2 / 7)
    assert oracle["failures"] == {"error": 1, "missed": 1, "none": 1, "slipped": 1}
    assert oracle["errors_by_type"] == {"worker_died": 1}

    rows = split_table(summary).splitlines()
    header = "| Method | seen Ov-SA | seen Ov-GA | seen mIoU | novel-instance Ov-SA | novel-instance Ov-GA | "
    header += "novel-instance mIoU | novel-class Ov-SA | novel-class Ov-GA | novel-class mIoU | all Ov-SA | all Ov-GA |"
    assert header + " all mIoU |" in rows
    split_cells = "| 43.8 ± 43.8 | 25.0 ± 32.7 | 47.9 ± 34.4 | – | – | – | 50.0 ± 0.0 | 100.0 ± 39.7 | 55.0 ± 0.0 |"
    assert f"| `oracle` {split_cells} 45.0 ± 35.0 | 40.0 ± 32.6 | 49.4 ± 21.4 |" in rows  # then every split together
    assert (
        "`oracle`: 1 episode(s) crashed or timed out (scored SA = GA = 0): worker_died 1; tracebacks in errors.log."
        in rows
    )
    rows = table5(summary, "seen").splitlines()
    assert "| Method | Level | Fruit SA | Fruit GA | Soda SA | Soda GA | Ov-SA | Ov-GA |" in rows
    # cells plain, the Ov row and columns with half-widths
    assert "| `oracle` | 1 | 87.5 | 50.0 | – | – | 87.5 ± 12.5 | 50.0 ± 40.5 |" in rows
    assert "| `oracle` | 2 | 0.0 | 0.0 | 0.0 | 0.0 | 0.0 ± 0.0 | 0.0 ± 32.9 |" in rows
    assert "| `oracle` | Ov | 58.3 ± 50.0 | 33.3 ± 36.5 | 0.0 ± 0.0 | 0.0 ± 39.7 | 43.8 ± 43.8 | 25.0 ± 32.7 |" in rows
    assert (
        "| `oracle` | 47.86 | 60.00 (2) | 50.00 (2) | 30.00 (1) | 42.50 (2) | 28.57 | 28.57 | 28.57 | 28.57 | 28.57 |"
        in (table3(summary, "seen").splitlines())
    )


def test_condition_sets_are_scored_against_nominal_on_the_same_scenes():
    labels = ("nominal", "lighting=dark")
    config = BenchConfig(
        grounders=("oracle",), objects=("seen",), levels=(1,), categories=("fruit",), conditions=labels
    )
    records = []
    for index in range(20):
        nominal = record(1, "fruit", index, 100.0, 100.0, [1.0], [1])
        # in the dark, every other episode needs one more attribute and every fourth grasp fails
        dark = record(1, "fruit", index, 75.0 if index % 2 else 100.0, 0.0 if index % 4 == 0 else 100.0, [0.9], [1])
        records += [nominal, {**dark, "conditions": "lighting=dark"}]
    summary = build_summary(records, config, {"config": config.to_json()})
    figures = summary["oracle"]["by_conditions"]
    assert set(figures) == set(labels) and "vs_nominal" not in figures["nominal"]
    assert figures["lighting=dark"]["overall"]["sa"] == pytest.approx(87.5)
    paired = figures["lighting=dark"]["vs_nominal"]
    assert paired["episodes"] == 20
    assert paired["sa"]["diff"] == pytest.approx(-12.5) and paired["sa"]["ci"][1] < 0 and paired["sa"]["p"] < 0.01
    assert paired["ga"]["diff"] == pytest.approx(-25.0)
    table = table_markdown(summary)
    assert "**Robustness.**" in table
    assert "| `oracle` | lighting=dark | 20 | 87.5 ±" in table


def test_resume_refuses_a_run_made_on_another_catalog(tmp_path):
    config = BenchConfig(grounders=("oracle",), image_size=SMALL)
    assert len(config.catalog) == 12 and config.to_json()["catalog"] == config.catalog
    prepare_output(tmp_path, config, resume=False)
    saved = json.loads((tmp_path / "config.json").read_text())
    (tmp_path / "config.json").write_text(json.dumps({**saved, "catalog": "0123456789ab"}))
    with pytest.raises(ValueError, match=r"different config \(catalog: '0123456789ab' -> '[0-9a-f]{12}'\)"):
        prepare_output(tmp_path, config, resume=True)
    # a folder made before object splits existed is refused with the keys it lacks
    (tmp_path / "config.json").write_text(
        json.dumps({k: v for k, v in saved.items() if k not in ("catalog", "objects")})
    )
    with pytest.raises(ValueError, match=r"missing \['catalog', 'objects'\].*earlier version"):
        prepare_output(tmp_path, config, resume=True)


def test_read_results_drops_a_line_cut_by_a_kill(tmp_path):
    path = tmp_path / "results.jsonl"
    first = json.dumps(record(1, "fruit", 0, 100.0, 100.0, [1.0], [1]))
    path.write_text(first + "\n" + first[:25])
    assert len(read_results(path)) == 1
    assert path.read_text() == first + "\n"  # the partial line is gone, so the next append starts clean


def run_cli(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


def test_clear_errors(tmp_path, capsys):
    out = str(tmp_path / "run")
    assert "unknown grounder 'nope'" in run_cli(["--grounder", "nope", "--out", out], capsys)
    assert "level must be 1, 2 or 3, got 4" in run_cli(["--levels", "4", "--out", out], capsys)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert "cannot write to the output folder" in run_cli(["--grounder", "oracle", "--out", str(blocker / "x")], capsys)

    prepare_output(Path(out), BenchConfig(grounders=("oracle",), image_size=SMALL), resume=False)
    record = {"grounder": "oracle", "split": "seen", "level": 1, "category": "fruit", "index": 0, "seed": 1}
    record |= {"sa": 0.0, "ga": 0.0, "error": None, "failure": None, "iou": [], "queries": [], "timings": {}}
    (Path(out) / "results.jsonl").write_text(json.dumps(record) + "\n")  # a run with an episode: not to overwrite
    common = ["--grounder", "oracle", "--image-size", "160", "120", "--protocol", "quick", "--out", out]
    assert "already holds a run; pass --resume" in run_cli(common, capsys)
    message = run_cli([*common, "--resume", "--seed", "3", "--episodes-per-cell", "1"], capsys)
    assert "different config" in message and "episodes_per_cell: 4 -> 1" in message and "seed: 0 -> 3" in message
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    assert "not empty" in run_cli(["--grounder", "oracle", "--out", str(tmp_path / "other")], capsys)


def test_parallel_run_writes_results_reports_and_clips(tmp_path):
    # a registered name and the same class as a plug-in: two grounders, one scene (so one of the two workers)
    config = BenchConfig(
        grounders=("oracle", "grounding.oracle:OracleGrounder"),
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    summary = run_benchmark(config, tmp_path, Execution(workers=2, video=1), progress=False)
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    assert len(records) == 2 and {r["grounder"] for r in records} == set(config.grounders)
    assert all(EpisodeRecord.from_json(r).to_json() == r for r in records)  # every line round-trips
    assert {r["seed"] for r in records} == {episode_seed(0, 1, "fruit", 0)}
    first, second = (strip_timings({k: v for k, v in r.items() if k != "grounder"}) for r in records)
    assert first == second  # same scene, same masks, same grasp: the second on the scene restored
    assert records[0]["sa"] == 100.0 and records[0]["iou"] == [1.0] and records[0]["error"] is None
    assert set(records[0]["timings"]) >= {"reset_s", "grasp_s", "predict_s", "episode_s"}

    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert summary["meta"]["config"] == config.to_json() and summary["meta"]["execution"]["workers"] == 2
    assert summary["oracle"]["overall"]["episodes"] == 1
    # the same grounder twice: the paired comparison finds no difference
    [comparison] = summary["comparisons"]
    assert comparison["overall"]["episodes"] == 1 and comparison["overall"]["sa"] == {
        "diff": 0.0,
        "ci": [0.0, 0.0],
        "p": 1.0,
    }
    table = (tmp_path / "table.md").read_text()
    assert "`oracle`" in table and "`grounding.oracle:OracleGrounder`" in table and "Table 3" in table
    for name in ("splits.png", "sa_ga_seen.png", "iou_by_count.png"):
        assert Image.open(tmp_path / "plots" / name).size[0] > 300
    clips = sorted((tmp_path / "videos").iterdir())
    assert [c.name for c in clips] == [f"{episode_stem(r)}.gif" for r in sorted(records, key=lambda r: r["grounder"])]
    assert (
        clips[0].name.startswith("grounding_oracle_OracleGrounder_") and clips[1].name == "oracle_seen_L1_fruit_0.gif"
    )
    frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(clips[1]))]
    assert len(frames) > 20 and frames[0].shape[1] == 640
    assert not np.array_equal(frames[len(frames) // 2], frames[-1])  # the arm moves during the grasp


def test_a_crashed_or_hung_worker_fails_its_episode_and_the_run_goes_on(tmp_path, monkeypatch):
    markers = tmp_path / "markers"
    markers.mkdir()
    monkeypatch.setenv(MARKER_ENV, str(markers))
    config = BenchConfig(
        grounders=("test_bench:FlakyGrounder",),
        objects=("seen",),
        levels=(1,),
        categories=("fruit", "soda can", "food container"),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    summary = run_benchmark(config, tmp_path / "run", Execution(workers=1, timeout_s=8), progress=False)
    by_category = {r["category"]: r for r in read_results(tmp_path / "run" / "results.jsonl")}
    assert "worker process died (exit code 3)" in by_category["fruit"]["error"]
    assert "timed out after 8 s" in by_category["soda can"]["error"]
    assert by_category["fruit"]["error_type"] == "worker_died" and by_category["soda can"]["error_type"] == "timeout"
    for category in ("fruit", "soda can"):
        assert by_category[category]["sa"] == 0.0 and by_category[category]["failure"] == "error"
    assert by_category["food container"]["error"] is None and by_category["food container"]["sa"] == 100.0
    assert by_category["food container"]["error_type"] is None
    assert summary["test_bench:FlakyGrounder"]["overall"]["errors"] == 2
    assert summary["test_bench:FlakyGrounder"]["errors_by_type"] == {"timeout": 1, "worker_died": 1}
    log = (tmp_path / "run" / "errors.log").read_text()
    assert "level 1 fruit #0" in log and "worker process died (exit code 3)" in log and "timed out after 8 s" in log
    # A timeout and a dead worker are no scores of the grounder's: --resume runs those two episodes again.
    resumed = run_benchmark(config, tmp_path / "run", Execution(workers=1, timeout_s=8), resume=True, progress=False)
    assert resumed["test_bench:FlakyGrounder"]["overall"]["errors"] == 0
    assert resumed["test_bench:FlakyGrounder"]["overall"]["episodes"] == 3


def test_failed_episodes_print_one_line_each_and_log_their_tracebacks(tmp_path, capfd):
    raising, nan_mask = "test_bench:RaisingGrounder", "test_bench:NaNMaskGrounder"
    out = tmp_path / "run"
    args = ["--grounder", raising, nan_mask, "--objects", "seen", "--levels", "1", "--categories", "fruit"]
    args += ["--protocol", "quick"]
    args += ["--episodes-per-cell", "2"]
    args += ["--image-size", "160", "120", "--workers", "2", "--no-progress", "--out", str(out)]
    assert main(args) == 1  # every episode of a grounder failed: the run fails, its reports are written
    console = capfd.readouterr()
    assert "Traceback" not in console.out + console.err
    assert console.err.splitlines()[-1].startswith(f"hifics-bench: FAILED: {raising} failed all 2 of its episodes;")
    failed = [line for line in console.err.splitlines() if line.startswith("hifics-bench: episode failed: ")]
    assert len(failed) == 4
    seeds = [episode_seed(0, 1, "fruit", index) for index in range(2)]
    for grounder in (raising, nan_mask):
        for index, seed in enumerate(seeds):
            assert sum(f"{grounder} seen level 1 fruit #{index} seed {seed}: " in line for line in failed) == 1
    assert sum(line.endswith("RuntimeError: grounder exploded second line of the message") for line in failed) == 2
    assert "errors 2 (RuntimeError 2)" in console.out and "errors 2 (ValueError 2)" in console.out

    records = {(r["grounder"], r["index"]): r for r in read_results(out / "results.jsonl")}
    assert {r["error_type"] for k, r in records.items() if k[0] == raising} == {"RuntimeError"}
    nan_record = records[(nan_mask, 0)]
    assert nan_record["failure"] == "error" and nan_record["error_type"] == "ValueError" and nan_record["sa"] == 0.0
    assert nan_record["error"].startswith(
        "ValueError: mask returned by NaNMaskGrounder.predict (float64) holds 19200 NaN"
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary[raising]["errors_by_type"] == {"RuntimeError": 2}
    assert summary[nan_mask]["errors_by_type"] == {"ValueError": 2}
    assert "crashed or timed out (scored SA = GA = 0): ValueError 2" in (out / "table.md").read_text()

    log = (out / "errors.log").read_text()
    assert log.count("Traceback (most recent call last)") == 4
    assert log.count('raise RuntimeError("grounder exploded') == 2 and "second line of the message" in log
    assert log.count("ValueError: mask returned by NaNMaskGrounder.predict") == 2

    # --resume appends to errors.log: drop the last record, and only that episode runs again
    lines = (out / "results.jsonl").read_text().splitlines(keepends=True)
    (out / "results.jsonl").write_text("".join(lines[:-1]))
    assert main([*args, "--resume"]) == 1
    assert capfd.readouterr().err.count("hifics-bench: episode failed: ") == 1
    resumed_log = (out / "errors.log").read_text()
    assert resumed_log.startswith(log) and resumed_log.count("Traceback (most recent call last)") == 5


def test_a_grounder_that_fails_to_load_in_the_worker_fails_each_episode_with_its_traceback():
    server = EpisodeRunner(views=1, image_size=SMALL)
    try:
        for index in range(2):
            episode = Episode("no_such_module:Grounder", "seen", 1, "fruit", index, episode_seed(0, 1, "fruit", index))
            record, files, details = server.run(episode)
            assert record["error"].startswith("grounder 'no_such_module:Grounder' failed to load: ValueError: cannot")
            assert record["error_type"] == "ValueError" and record["failure"] == "error" and files == {}
            assert details.startswith("Traceback (most recent call last)") and "ModuleNotFoundError" in details
    finally:
        server.close()


def test_workers_start_with_thread_limits_and_keep_the_users(tmp_path, monkeypatch):
    monkeypatch.setenv(MARKER_ENV, str(tmp_path))
    for name in THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    config = BenchConfig(
        grounders=("test_bench:EnvironmentReportingGrounder",),
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    run_benchmark(config, tmp_path / "run", Execution(workers=1), progress=False)
    seen = json.loads((tmp_path / "environment.json").read_text())
    threads = str(os.cpu_count() or 1)
    assert seen == {
        "LP_NUM_THREADS": threads,
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "3",
    }
    assert {name: os.environ.get(name) for name in THREAD_VARIABLES} == {
        "LP_NUM_THREADS": None,
        "OPENBLAS_NUM_THREADS": None,
        "OMP_NUM_THREADS": None,
        "MKL_NUM_THREADS": "3",
    }


def child_pids(pid):
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return children


def running(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_resume_after_kill_equals_a_clean_run(tmp_path):
    args = ["--grounder", "oracle", "--objects", "seen", "novel-instance", "--levels", "1", "--protocol", "quick"]
    args += ["--categories", "fruit", "soda can", "--episodes-per-cell", "1"]  # 2 splits x 2 cells
    args += ["--image-size", "160", "120", "--no-progress"]
    clean, crashed = tmp_path / "clean", tmp_path / "crashed"
    assert main([*args, "--workers", "2", "--out", str(clean)]) == 0

    command = [sys.executable, "-m", "hifics_sim.bench.cli", *args, "--workers", "1", "--out", str(crashed)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = crashed / "results.jsonl"
    deadline = time.monotonic() + 120
    while not (results.exists() and results.read_text().count("\n") >= 1):
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    workers = child_pids(process.pid)
    process.send_signal(signal.SIGKILL)
    process.wait()
    done_before = len(read_results(results))
    assert 1 <= done_before < 4 and not (crashed / "summary.json").exists()
    deadline = time.monotonic() + 30
    while any(map(running, workers)):
        assert time.monotonic() < deadline, "worker processes outlived the killed supervisor"
        time.sleep(0.2)

    assert main([*args, "--workers", "1", "--out", str(crashed), "--resume"]) == 0
    resumed_records = read_results(results)
    assert len(resumed_records) == 4
    key = lambda r: (r["split"], r["level"], r["category"], r["index"])  # noqa: E731
    assert sorted(map(strip_timings, resumed_records), key=key) == sorted(
        map(strip_timings, read_results(clean / "results.jsonl")), key=key
    )
    summaries = [json.loads((folder / "summary.json").read_text()) for folder in (clean, crashed)]
    assert strip_timings(summaries[0]) == strip_timings(summaries[1])
    assert (clean / "table.md").read_text() == (crashed / "table.md").read_text()


@pytest.mark.slow
def test_ray_backend_matches_the_local_backend(tmp_path):
    ray = pytest.importorskip("ray")
    config = BenchConfig(
        grounders=("oracle",),
        objects=("novel-class",),
        levels=(2,),
        categories=("spray bottle", "hardware"),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        ray_summary = run_benchmark(config, tmp_path / "ray", Execution(backend="ray"), progress=False)
    finally:
        ray.shutdown()
    local_summary = run_benchmark(config, tmp_path / "local", Execution(workers=2), progress=False)
    assert ray_summary["meta"]["execution"]["backend"] == "ray" and ray_summary["meta"]["execution"]["workers"] == 2
    assert strip_timings(ray_summary) == strip_timings(local_summary)
    key = lambda r: r["category"]  # noqa: E731
    ray_records, local_records = (
        sorted(map(strip_timings, read_results(tmp_path / name / "results.jsonl")), key=key)
        for name in ("ray", "local")
    )
    assert ray_records == local_records and len(ray_records) == 2


def test_every_grounder_runs_with_each_grasp_planner_on_the_same_scenes(tmp_path, capsys):
    planners = ("antipodal", "tests.test_grasp_planners:FixedWidthSampler")
    config = BenchConfig(
        grounders=("oracle",),
        grasp_planners=planners,
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    summary = run_benchmark(config, tmp_path, Execution(workers=1), progress=False)
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert sorted(r["planner"] for r in records) == sorted(planners)
    assert len({r["seed"] for r in records}) == 1  # the same scene for both planners
    labels = [f"oracle + {planner}" for planner in planners]
    assert [name for name in summary if name not in ("meta", "comparisons")] == labels
    assert [(c["a"], c["b"]) for c in summary["comparisons"]] == [tuple(labels)]
    assert json.loads((tmp_path / "config.json").read_text())["grasp_planners"] == list(planners)
    assert f"Grasp planners: {', '.join(planners)}." in (tmp_path / "table.md").read_text()
    # one planner: results keep the grounder's name, and the planner is in the config
    single = BenchConfig(grounders=("oracle",), grasp_planners=(planners[1],), image_size=SMALL)
    assert single.agents == ("oracle",)
    # resuming with other planners is refused, naming the key
    with pytest.raises(ValueError, match=r"grasp_planners: \['antipodal', 'tests.test_grasp_planners:Fixed"):
        prepare_output(tmp_path, BenchConfig(**{**config.__dict__, "grasp_planners": ("antipodal",)}), resume=True)
    message = run_cli(["--grounder", "oracle", "--grasp-planner", "nope", "--out", str(tmp_path / "x")], capsys)
    assert "grasp planner 'nope' could not be loaded: unknown grasp planner 'nope'" in message
