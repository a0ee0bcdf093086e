"""hifics-bench when things go wrong: odd messages, bad packs, failing grounders, a full disk, a second
run on the same folder, foreign lines, hanging constructors, non-deterministic grounders, --resume alone."""

from __future__ import annotations

import dataclasses
import errno
import json
import multiprocessing
import re
import shutil
import subprocess
import time

import numpy as np
import pytest
from test_report_pages import chunk_cards

from hifics_sim.bench import BenchConfig, Execution, run_benchmark
from hifics_sim.bench.cli import main
from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.results import read_results, run_lock
from hifics_sim.bench.runner import prepare_output
from hifics_sim.bench.text import printable

CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
LONE_SURROGATE = b"/data/\xff.png".decode("utf-8", "surrogateescape")
ONE_CELL = ["--objects", "seen", "--levels", "1", "--categories", "fruit", "--image-size", "160", "120"]
ONE_CELL += ["--no-progress", "--workers", "1", "--protocol", "quick"]


class SurrogateMessageGrounder:
    """A plug-in whose every call raises with a lone surrogate in its message (a path read with surrogateescape)."""

    def predict(self, rgb, query, depth=None, camera=None):
        raise FileNotFoundError(f"cannot open {LONE_SURROGATE}")


class AlwaysRaisingGrounder:
    def predict(self, rgb, query, depth=None, camera=None):
        raise RuntimeError("broken on purpose")


class TerminalControlGrounder:
    """A plug-in whose message would clear the terminal's screen (ESC [2J), and a C1 CSI and a CR besides."""

    def predict(self, rgb, query, depth=None, camera=None):
        raise RuntimeError("gone\x1b[2J\x9b31m\rquiet")


class ServerlessGrounder:
    """Loads in the run's own process, and fails to in any other: a grounder server that cannot start."""

    def __init__(self):
        if multiprocessing.parent_process() is not None:
            raise RuntimeError("no model in a child process")

    def predict(self, rgb, query, depth=None, camera=None):
        return np.zeros(rgb.shape[:2], np.uint8)


class HangingConstructorGrounder:
    def __init__(self):
        time.sleep(60)

    def predict(self, rgb, query, depth=None, camera=None):
        return np.zeros(rgb.shape[:2], np.uint8)


class CoinFlipGrounder:
    """Answers with fresh random masks: identical input, different output."""

    def predict(self, rgb, query, depth=None, camera=None):
        return (np.random.default_rng().random(rgb.shape[:2]) > 0.5).astype(np.uint8)


def exit_code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_info:
        return exit_info.code


def test_a_message_with_a_lone_surrogate_is_logged_and_the_run_goes_on(tmp_path, capfd):
    out = tmp_path / "run"
    argv = ["--grounder", "test_bench_failures:SurrogateMessageGrounder", "oracle", *ONE_CELL]
    assert exit_code([*argv, "--episodes-per-cell", "1", "--out", str(out)]) == 1  # one grounder failed all
    err = capfd.readouterr().err
    assert "Traceback" not in err and "FileNotFoundError: cannot open /data/\\udcff.png" in err
    assert "cannot open /data/\\udcff.png" in (out / "errors.log").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["oracle"]["overall"]["sa"] == 100.0  # the grounder after it ran
    assert summary["test_bench_failures:SurrogateMessageGrounder"]["errors_by_type"] == {"FileNotFoundError": 1}
    # a resume with more episodes logs more of the same without crashing
    lines = (out / "results.jsonl").read_text().splitlines(keepends=True)
    (out / "results.jsonl").write_text(lines[0])
    assert exit_code(["--resume", "--out", str(out), "--no-progress"]) == 1
    assert len(read_results(out / "results.jsonl")) == 2


def test_printable_shows_control_characters_as_escapes_but_newlines_and_tabs():
    assert printable("a\x1b[2J\tb\nc\rd\x00\x7f\x9b") == "a\\x1b[2J\tb\nc\\x0dd\\x00\\x7f\\x9b"
    assert printable(LONE_SURROGATE) == "/data/\\udcff.png" and printable("héllo ✓") == "héllo ✓"


def test_terminal_control_characters_from_a_plug_in_reach_neither_the_console_nor_the_report(tmp_path, capfd):
    out = tmp_path / "run"
    argv = ["--grounder", "test_bench_failures:TerminalControlGrounder", *ONE_CELL, "--episodes-per-cell", "1"]
    assert exit_code([*argv, "--out", str(out)]) == 1
    captured = capfd.readouterr()
    console = captured.out + captured.err
    assert "RuntimeError: gone\\x1b[2J\\x9b31m\\x0dquiet" in console
    assert not CONTROL.search(console.replace("\n", "").replace("\t", ""))
    # the page, and its cards as the browser gets them (decoded: the scripts' JSON would hide a "\u001b")
    report = [(out / "report" / "index.html").read_text(), *(card for chunk in chunk_cards(out) for card in chunk)]
    assert "gone\\x1b[2J" in "".join(report)
    for text in [*report, (out / "table.md").read_text(), (out / "errors.log").read_text()]:
        assert not CONTROL.search(text.replace("\n", "").replace("\t", ""))


def test_a_pack_that_breaks_the_split_rules_fails_before_any_episode(tmp_path, capsys):
    from test_packs import BRICK, write_pack

    # "screwdriver" is a seen name: a novel-class object may not carry it.
    pack = write_pack(tmp_path / "pack", [{**BRICK, "name": "screwdriver", "nouns": ["screwdriver"]}], name="bad")
    out = tmp_path / "run"
    argv = ["--grounder", "oracle", *ONE_CELL, "--object-pack", str(pack), "--out", str(out)]
    assert exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "with the packs ['bad']" in err and "'screwdriver'" in err
    assert not (out / "results.jsonl").exists()


def test_max_errors_stops_a_grounder_and_resume_reruns_what_was_not_scored(tmp_path, capfd):
    out = tmp_path / "run"
    raising = "test_bench_failures:AlwaysRaisingGrounder"
    argv = ["--grounder", raising, "oracle", *ONE_CELL, "--episodes-per-cell", "4", "--out", str(out)]
    assert exit_code([*argv, "--max-errors", "2"]) == 1
    err = capfd.readouterr().err
    assert f"hifics-bench: stopping {raising}: 2 episodes in a row failed" in err
    assert err.splitlines()[-1].startswith(f"hifics-bench: FAILED: {raising} was stopped after errors in a row")
    summary = json.loads((out / "summary.json").read_text())
    assert summary[raising]["errors_by_type"] == {"RuntimeError": 2, "stopped": 2}
    assert summary["oracle"]["overall"]["errors"] == 0 and summary["oracle"]["overall"]["episodes"] == 4

    # --keep-failed keeps the stopped episodes; a plain --resume runs them (0: never stop)
    assert exit_code(["--resume", "--keep-failed", "--out", str(out), "--no-progress"]) == 1
    assert json.loads((out / "summary.json").read_text())[raising]["errors_by_type"] == {
        "RuntimeError": 2,
        "stopped": 2,
    }
    assert exit_code(["--resume", "--max-errors", "0", "--out", str(out), "--no-progress"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary[raising]["errors_by_type"] == {"RuntimeError": 4} and summary[raising]["overall"]["episodes"] == 4
    assert "failed all 4 of its episodes" in capfd.readouterr().err


@pytest.fixture()
def full_disk(tmp_path, monkeypatch):
    """(folder, make_room): a folder whose file system fills up after a few kB. A real 4 MB tmpfs, nearly
    full, where this process may mount one (root); else writes there fail by injection, as a full disk's would."""
    disk = tmp_path / "disk"
    disk.mkdir()
    command = ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(disk)]
    if shutil.which("mount") and subprocess.run(command, capture_output=True).returncode == 0:
        # Leave four 4 kB pages: the lock, config.json, execution.json and a few records.
        (disk / "filler").write_bytes(b"\0" * (4096 - 16) * 1024)
        yield disk, lambda: (disk / "filler").unlink()
        subprocess.run(["umount", str(disk)], check=False)
        return
    import hifics_sim.bench.runner as runner

    state = {"full": True, "syncs": 0}
    real_fsync = runner.os.fsync

    def fsync(fd):
        state["syncs"] += 1
        if state["full"] and state["syncs"] > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(runner.os, "fsync", fsync)
    yield disk, lambda: state.update(full=False)


def test_a_full_disk_ends_the_run_with_one_line_and_resume_completes_it(full_disk, capfd):
    disk, make_room = full_disk
    out = disk / "run"
    # No pictures: an episode's record is written after its pictures, and they would not fit in the space left.
    argv = ["--grounder", "oracle", *ONE_CELL, "--episodes-per-cell", "8", "--save-episodes", "none"]
    assert exit_code([*argv, "--out", str(out)]) == 3
    err = capfd.readouterr().err
    assert "Traceback" not in err
    assert err.splitlines()[-1].startswith(f"hifics-bench: error: cannot write the run's files in {str(out)!r}: ")
    assert "[Errno 28 ENOSPC]" in err.splitlines()[-1]
    kept = len(read_results(out / "results.jsonl", repair=False))
    assert 0 < kept < 8
    make_room()
    assert exit_code(["--resume", "--out", str(out), "--no-progress"]) == 0
    assert len(read_results(out / "results.jsonl")) == 8


def test_a_run_that_ended_before_its_first_episode_is_started_again_by_the_same_command(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--grounder", "test_bench_failures:ServerlessGrounder", *ONE_CELL, "--grounder-server", "on"]
    for _ in range(2):  # the second try gets as far as the first: the folder does not block it
        assert exit_code([*argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "grounder server for 'test_bench_failures:ServerlessGrounder' could not start" in err
        assert "already holds a run" not in err and (out / "config.json").is_file()
    assert read_results(out / "results.jsonl") == []


def test_a_folder_whose_run_has_no_episode_is_reused_for_its_config_only(tmp_path):
    config = BenchConfig(grounders=("oracle",), image_size=(160, 120))
    prepare_output(tmp_path, config, resume=False)
    (tmp_path / "results.jsonl").write_text('{"grounder": "ora')  # a first line cut by a kill: no episode
    assert prepare_output(tmp_path, config, resume=False) == [] and not (tmp_path / "results.jsonl").exists()
    with pytest.raises(BenchError, match=re.escape("has a different config (seed: 0 -> 3) and no episode yet")):
        prepare_output(tmp_path, dataclasses.replace(config, seed=3), resume=False)
    record = {"grounder": "oracle", "split": "seen", "level": 1, "category": "fruit", "index": 0, "seed": 1}
    record |= {"sa": 0.0, "ga": 0.0, "error": None, "failure": None, "iou": [], "queries": [], "timings": {}}
    (tmp_path / "results.jsonl").write_text(json.dumps(record) + "\n")
    with pytest.raises(BenchError, match="already holds a run; pass --resume"):
        prepare_output(tmp_path, config, resume=False)
    assert prepare_output(tmp_path, config, resume=True) == [EpisodeRecord.from_json(record).to_json()]


def test_a_full_disk_while_rebuilding_a_report_says_to_rebuild_it_again(tmp_path, capsys, monkeypatch):
    import hifics_sim.bench.runner as runner

    prepare_output(tmp_path, BenchConfig(grounders=("oracle",), image_size=(160, 120)), resume=False)
    (tmp_path / "results.jsonl").write_text("")

    def full(path, content):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(runner, "write_atomic", full)
    assert exit_code(["report", str(tmp_path)]) == 3
    [line] = capsys.readouterr().err.splitlines()
    assert "[Errno 28 ENOSPC]" in line and "--resume" not in line
    assert line.endswith(f"free some space or fix the folder, then run 'hifics-bench report {tmp_path}' again")


def test_a_second_run_on_the_same_folder_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    with run_lock(out):
        assert exit_code(["--grounder", "oracle", *ONE_CELL, "--out", str(out)]) == 2
    assert "another hifics-bench run (pid " in capsys.readouterr().err
    assert not (out / "config.json").exists()


GOOD_RECORD = {"grounder": "oracle", "split": "seen", "level": 1, "category": "fruit", "index": 0, "seed": 1}
GOOD_RECORD |= {"sa": 100.0, "ga": 0.0, "error": None, "failure": None, "iou": [1.0], "timings": {"episode_s": 1.0}}
GOOD_RECORD |= {"queries": [{"text": "the apple", "count": 1, "attributes": {"name": "apple"}}]}


@pytest.mark.parametrize(
    "line, problem",
    [
        ("{}", "it lacks the fields ['grounder'"),
        ("[1]", "it is a JSON list, not an object"),
        ({"sa": "x"}, "field 'sa' is \"x\", not a number in [0, 100]"),
        ({"sa": 1e6}, "field 'sa' is 1000000.0, not a number in [0, 100]"),
        ({"ga": float("nan")}, "field 'ga' is NaN, not a number in [0, 100]"),
        ({"sa": True}, "field 'sa' is true, not a number in [0, 100]"),
        ({"queries": [{}]}, "field 'queries' is [{}], not a list of {text: string, count: integer >= 0"),
        ({"queries": ["hello"]}, "field 'queries' is [\"hello\"], not a list of {text: string"),
        ({"iou": [1.5]}, "field 'iou' is [1.5], not a list of IoUs in [0, 1]"),
        ({"iou": [[0.5, None]]}, "field 'iou' is [[0.5, null]], not a list of IoUs"),
        ({"level": 0}, "field 'level' is 0, not an integer >= 1"),
        ({"timings": {"episode_s": -1}}, "field 'timings' is {\"episode_s\": -1}, not an object of durations"),
        ({"target_present": "no"}, "field 'target_present' is \"no\", not true or false"),
    ],
)
def test_a_foreign_line_in_results_is_named(tmp_path, line, problem):
    config = BenchConfig(grounders=("oracle",), image_size=(160, 120))
    prepare_output(tmp_path, config, resume=False)
    if isinstance(line, dict):
        line = json.dumps({**GOOD_RECORD, **line})
    (tmp_path / "results.jsonl").write_text(json.dumps(GOOD_RECORD) + "\n" + line + "\n")
    with pytest.raises(BenchError, match=re.escape(f"results.jsonl: line 2 is not an episode record: {problem}")):
        prepare_output(tmp_path, config, resume=True)


def test_report_on_a_record_with_malformed_fields_exits_2_naming_the_line(tmp_path, capsys):
    config = BenchConfig(grounders=("oracle",), image_size=(160, 120))
    prepare_output(tmp_path, config, resume=False)
    (tmp_path / "results.jsonl").write_text(json.dumps({**GOOD_RECORD, "queries": [{}]}) + "\n")
    assert exit_code(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "results.jsonl: line 1 is not an episode record: field 'queries' is [{}]" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_complete_last_record_without_its_newline_is_kept(tmp_path):
    path = tmp_path / "results.jsonl"
    first, second = json.dumps(GOOD_RECORD), json.dumps({**GOOD_RECORD, "index": 1})
    path.write_text(first + "\n" + second)  # joined by hand: no newline at the end
    assert [r["index"] for r in read_results(path, repair=False)] == [0, 1]
    assert path.read_text() == first + "\n" + second  # reading without repair leaves the file alone
    assert [r["index"] for r in read_results(path)] == [0, 1]
    assert path.read_text() == first + "\n" + second + "\n"  # so that the next append starts a line of its own
    path.write_text(first + "\n" + second[:-1])  # a torn write is still cut
    assert [r["index"] for r in read_results(path)] == [0]
    assert path.read_text() == first + "\n"


def test_a_grounder_whose_constructor_hangs_is_refused_after_the_timeout(tmp_path, capsys):
    start = time.monotonic()
    argv = ["--grounder", "test_bench_failures:HangingConstructorGrounder", *ONE_CELL, "--timeout", "2"]
    assert exit_code([*argv, "--out", str(tmp_path / "run")]) == 2
    assert time.monotonic() - start < 30
    assert "could not be loaded: loading it took over 2 s (--timeout)" in capsys.readouterr().err


def test_a_grounder_that_answers_identical_input_differently_is_flagged(tmp_path, capfd):
    out = tmp_path / "run"
    argv = ["--grounder", "test_bench_failures:CoinFlipGrounder", "oracle", *ONE_CELL, "--episodes-per-cell", "2"]
    exit_code([*argv, "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["test_bench_failures:CoinFlipGrounder"]["deterministic"] is False
    assert summary["oracle"]["deterministic"] is True
    err = capfd.readouterr().err
    assert "warning: test_bench_failures:CoinFlipGrounder gave different masks for the same input" in err
    checked = [r for r in read_results(out / "results.jsonl") if "deterministic" in r]
    assert sorted((r["grounder"], r["index"]) for r in checked) == [
        ("oracle", 0),
        ("test_bench_failures:CoinFlipGrounder", 0),
    ]


def test_resume_alone_continues_with_the_runs_own_options(tmp_path, capsys):
    out = tmp_path / "run"
    config = BenchConfig(
        grounders=("oracle",), objects=("seen",), levels=(1,), categories=("fruit",), episodes_per_cell=2,
        image_size=(160, 120), conditions=("lighting=dark",),
    )  # fmt: skip
    run_benchmark(config, out, Execution(workers=1), progress=False)
    clean = read_results(out / "results.jsonl")
    (out / "results.jsonl").write_text(json.dumps(clean[0]) + "\n")
    assert exit_code(["--resume", "--out", str(out), "--no-progress", "--workers", "1"]) == 0
    resumed = read_results(out / "results.jsonl")
    assert [r["seed"] for r in resumed] == [r["seed"] for r in clean] and resumed[1]["conditions"] == "lighting=dark"
    assert BenchConfig.from_json(json.loads((out / "config.json").read_text())) == config
    # an option given again must still match the run's
    assert exit_code(["--resume", "--seed", "3", "--out", str(out), "--no-progress"]) == 2
    assert "seed: 0 -> 3" in capsys.readouterr().err


class FillGrounder:
    """Takes a keyword argument, as a plug-in with --grounder-arg does: all-False or all-True masks."""

    def __init__(self, fill: bool = False):
        self.fill = fill

    def predict(self, rgb, query, depth=None, camera=None):
        return np.full(rgb.shape[:2], self.fill)


def test_the_original_command_plus_resume_continues_and_resume_alone_keeps_the_execution(tmp_path, capsys):
    from test_packs import BRICK, write_pack

    pack = write_pack(tmp_path / "pack", [BRICK])
    out, name = tmp_path / "run", "test_bench_failures:FillGrounder"
    argv = ["--grounder", name, *ONE_CELL, "--episodes-per-cell", "1", "--out", str(out)]
    argv += ["--grounder-arg", f"{name}:fill=false", "--object-pack", str(pack), "--timeout", "77", "--max-errors", "3"]
    assert exit_code(argv) == 0
    assert exit_code([*argv, "--resume"]) == 0  # the collected options replace the run's, not add to them
    assert "gives one key twice" not in capsys.readouterr().err
    assert exit_code(["--resume", "--out", str(out), "--no-progress"]) == 0
    execution = json.loads((out / "summary.json").read_text())["meta"]["execution"]
    assert (execution["timeout_s"], execution["max_errors"]) == (77.0, 3)  # not reset to the defaults
    assert json.loads((out / "execution.json").read_text())["timeout_s"] == 77.0
    assert exit_code(["--resume", "--out", str(out), "--no-progress", "--timeout", "55"]) == 0  # given again: wins
    assert json.loads((out / "summary.json").read_text())["meta"]["execution"]["timeout_s"] == 55.0


def test_a_grounder_arg_for_a_default_grounder_must_load_and_name_one(tmp_path, capsys):
    argv = [*ONE_CELL, "--grounder-arg", "hifics-sim:checkpoint=/nonexistent", "--out", str(tmp_path / "a")]
    assert exit_code(argv) == 2
    err = capsys.readouterr().err
    assert "default grounder 'hifics-sim' could not be loaded with its --grounder-arg" in err
    assert "skipping default grounder" not in err and not (tmp_path / "a").exists()
    assert exit_code([*ONE_CELL, "--grounder-arg", "nobody:x=1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "--grounder-arg names ['nobody'], not among the default grounders ['oracle', 'hifics-sim']" in err
