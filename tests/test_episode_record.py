"""EpisodeRecord: a results.jsonl line typed, its fields checked, what records of earlier versions lack
filled in once, and the records a worker makes."""

import json

import pytest

from hifics_sim.bench.plan import Episode
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.results import read_results

# A record as version 1 wrote it: no planner, conditions, phrasing, target or language fields.
VERSION_1 = {"grounder": "oracle", "split": "seen", "level": 2, "category": "fruit", "index": 3, "seed": 11}
VERSION_1 |= {"sa": 75.0, "ga": 100.0, "error": None, "failure": None, "iou": [0.2, 0.9], "timings": {"episode_s": 2.0}}
VERSION_1 |= {"queries": [{"text": "the apple", "count": 1, "attributes": {"name": "apple"}}]}


def test_an_old_record_gets_the_defaults_of_its_time_once():
    record = EpisodeRecord.from_json(VERSION_1)
    assert (record.planner, record.conditions, record.phrasing, record.target_present) == (
        "antipodal",
        "nominal",
        "seen",
        True,
    )
    assert record.key == ("oracle", "antipodal", "nominal", "seen", 2, "fruit", 3, "seen", "present")
    again = EpisodeRecord.from_json(record.to_json())
    assert again == record and "deterministic" not in record.to_json()  # only where it was checked


def test_read_results_gives_every_line_as_the_record_reads_it(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(VERSION_1) + "\n" + json.dumps({**VERSION_1, "conditions": {"lighting": "dark"}}) + "\n")
    first, second = read_results(path)
    assert first == EpisodeRecord.from_json(VERSION_1).to_json() and first["planner"] == "antipodal"
    assert second["conditions"] == '{"lighting": "dark"}'  # the conditions' first form, as one label


def test_the_records_a_worker_makes():
    episode = Episode("oracle", "seen", 1, "fruit", 0, 5, phrasing="novel", target="absent")
    error = EpisodeRecord.error_record(episode, 5, "RuntimeError: line one\n  line two\x1b[2J", "RuntimeError")
    assert error.error == "RuntimeError: line one line two\\x1b[2J" and error.failure == "error"
    assert (error.sa, error.ga, error.views, error.phrasing, error.target_present) == (0.0, 0.0, 5, "novel", False)
    info = {
        "target_name": "apple", "target_variant": "apple_2", "queries": [], "minimal_count": 1, "iou": [0.0],
        "correct_round": None, "sa": None, "ga": None, "grasp_detail": "", "position_frame": "robot",
        "target_present": False, "no_target_correct": True, "false_grasp": False,
    }  # fmt: skip
    record = EpisodeRecord.from_info(episode, 1, info, None, {"episode_s": 0.5}, deterministic=True)
    assert (record.sa, record.ga, record.no_target_correct) == (0.0, 0.0, True)  # scored apart: 0 for arithmetic
    assert record.to_json()["deterministic"] is True
    with pytest.raises(ValueError, match="field 'sa' is 101, not a number in"):
        EpisodeRecord.from_json({**record.to_json(), "sa": 101})
