"""hifics-bench's language axis: phrasings as sets of cells, absent-target episodes scored apart."""

import json

import numpy as np
import pytest
from test_bench import SMALL, record

from hifics_sim.bench import BenchConfig, Execution, build_summary, plan_episodes, run_benchmark
from hifics_sim.bench.cli import build_parser, config_from_args
from hifics_sim.bench.console import console_summary
from hifics_sim.bench.plan import record_key
from hifics_sim.bench.tables import table_markdown


class AlwaysMaskGrounder:
    """A plug-in that never says "not there": a small square in the image's centre, whatever the query."""

    def predict(self, rgb, query, depth=None, camera=None):
        mask = np.zeros(rgb.shape[:2], bool)
        h, w = mask.shape
        mask[h // 2 - 4 : h // 2 + 4, w // 2 - 4 : w // 2 + 4] = True
        return mask


def test_phrasings_and_absent_episodes_in_the_plan():
    base = {"grounders": ("oracle",), "objects": ("seen",), "levels": (1,), "episodes_per_cell": 4}
    plain = plan_episodes(BenchConfig(**base))
    assert {(e.phrasing, e.target) for e in plain} == {("seen", "present")} and len(plain) == 4 * 5
    both = plan_episodes(BenchConfig(**base, phrasings=("seen", "novel"), absent_share=0.25))
    assert len(both) == 2 * (4 + 1) * 5 and len({e.key for e in both}) == len(both)
    absent = [e for e in both if e.target == "absent"]
    assert {e.index for e in absent} == {0} and {e.phrasing for e in absent} == {"seen", "novel"}
    # Same scenes: an absent or novel episode shares its scene key with the seen, present one.
    assert {e.scene_key for e in both} == {e.scene_key for e in plain}
    old = BenchConfig(**base).to_json()
    del old["phrasings"], old["absent_share"]  # a config.json written before the language axis
    assert BenchConfig.from_json(old) == BenchConfig(**base)
    with pytest.raises(ValueError, match="phrasings must be one or more of"):
        BenchConfig(**base, phrasings=("poetic",))
    with pytest.raises(ValueError, match=r"absent_share must be a number in \[0, 1\], got 2"):
        BenchConfig(**base, absent_share=2)
    args = build_parser().parse_args(["--phrasing", "seen", "novel", "--absent-share", "0.5"])
    assert config_from_args(args, ("oracle",)).phrasings == ("seen", "novel")
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--absent-share", "1.5"])


def test_absent_records_are_scored_apart_from_sa_and_ga():
    config = BenchConfig(grounders=("oracle",), objects=("seen",), levels=(1,), categories=("fruit",),
                         episodes_per_cell=2, phrasings=("seen", "novel"), absent_share=0.5)  # fmt: skip
    present = [record(1, "fruit", i, 100.0, 100.0, [1.0], [1]) for i in range(2)]
    novel = [{**record(1, "fruit", i, 50.0, 0.0, [0.1, 1.0], [1, 2]), "phrasing": "novel"} for i in range(2)]
    absent = [
        {**record(1, "fruit", 0, 0.0, 0.0, [1.0], [2]), "target_present": False, "no_target_correct": True,
         "false_grasp": False, "phrasing": phrasing}
        for phrasing in ("seen", "novel")
    ]  # fmt: skip
    absent[1].update(no_target_correct=False, false_grasp=True)
    assert len({record_key(r) for r in present + novel + absent}) == 6
    summary = build_summary(present + novel + absent, config, {"config": config.to_json()})
    section = summary["oracle"]
    assert section["overall"]["episodes"] == 4 and section["overall"]["sa"] == 75.0
    assert section["by_phrasing"]["seen"]["overall"]["sa"] == 100.0
    assert section["by_phrasing"]["novel"]["overall"]["ga"] == 0.0
    no_target = section["no_target"]
    assert (no_target["episodes"], no_target["no_target_accuracy"], no_target["false_grasp_rate"]) == (2, 50.0, 50.0)
    assert no_target["by_phrasing"]["seen"]["no_target_accuracy"] == 100.0
    table = table_markdown(summary)
    assert "**Phrasing.**" in table and "**Absent targets.**" in table
    assert "  absent targets: no-target accuracy 50.0  false-grasp rate 50.0  episodes 2" in console_summary(summary)
    # A run without the axis has neither table.
    plain = BenchConfig(grounders=("oracle",), objects=("seen",), levels=(1,), categories=("fruit",),
                        episodes_per_cell=2)  # fmt: skip
    plain_table = table_markdown(build_summary(present, plain, {"config": plain.to_json()}))
    assert "**Phrasing.**" not in plain_table and "**Absent targets.**" not in plain_table


def test_oracle_says_not_there_and_an_always_mask_grounder_never_does(tmp_path):
    config = BenchConfig(
        grounders=("oracle", "test_bench_language:AlwaysMaskGrounder"),
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=1,
        image_size=SMALL,
        phrasings=("novel",),
        absent_share=1.0,
    )
    summary = run_benchmark(config, tmp_path, Execution(workers=1), progress=False)
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert len(records) == 4 and all(r["error"] is None and r["phrasing"] == "novel" for r in records)
    absent = {r["grounder"]: r for r in records if r["target_present"] is False}
    assert absent["oracle"]["no_target_correct"] is True and absent["oracle"]["false_grasp"] is False
    assert summary["oracle"]["no_target"]["no_target_accuracy"] == 100.0
    always = summary["test_bench_language:AlwaysMaskGrounder"]["no_target"]
    assert always["no_target_accuracy"] == 0.0 and always["episodes"] == 1
    assert summary["oracle"]["overall"]["episodes"] == 1 and summary["oracle"]["overall"]["sa"] == 100.0


def test_position_frame_is_a_run_setting_recorded_and_given_to_every_worker(tmp_path):
    args = build_parser().parse_args(["--position-frame", "camera", "--views", "5"])
    config = config_from_args(args, ("oracle",))
    assert config.position_frame == "camera" and config.to_json()["position_frame"] == "camera"
    old = {key: value for key, value in config.to_json().items() if key != "position_frame"}
    assert BenchConfig.from_json(old).position_frame == "robot"  # a run made before the option
    with pytest.raises(ValueError, match="position_frame must be one of"):
        BenchConfig(grounders=("oracle",), position_frame="table")
    config = BenchConfig(
        grounders=("oracle",),
        objects=("seen",),
        levels=(2,),
        categories=("fruit",),
        episodes_per_cell=1,
        views=5,
        image_size=SMALL,
        position_frame="camera",
    )
    run_benchmark(config, tmp_path, Execution(workers=1, save_episodes="none"), progress=False)
    [line] = (tmp_path / "results.jsonl").read_text().splitlines()
    assert json.loads(line)["position_frame"] == "camera" and json.loads(line)["error"] is None
