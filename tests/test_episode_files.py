"""The files beside an episode's record: their names (one per episode, whatever the grounder is called) and
how they are written (whole or not at all)."""

from __future__ import annotations

import errno
import pathlib
import re

import pytest

from hifics_sim.bench import BenchConfig, Execution, run_benchmark
from hifics_sim.bench.episode_files import PICTURES_FOLDER, episode_stem
from hifics_sim.bench.errors import OutputWriteError
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.report_cards import episode_card
from hifics_sim.bench.results import read_results, write_atomic


def synthetic_record(grounder: str, **extra) -> dict:
    """A finished, failed one-round episode's record (no simulation)."""
    values = {
        "grounder": grounder,
        "split": "seen",
        "level": 1,
        "category": "soda can",
        "index": 0,
        "seed": 7,
        "views": 1,
        "queries": [{"text": "the can", "count": 1, "attributes": {}}],
        "iou": [0.2],
        "sa": 0.0,
        "ga": 0.0,
        "failure": "missed",
        "error": None,
        "error_type": None,
        "timings": {"episode_s": 1.0},
        "correct_round": None,
        "target_name": "cola can",
    }
    # as read_results gives a record: its fields checked, what it leaves out filled in
    return EpisodeRecord.from_json({**values, **extra}).to_json()


def test_names_that_differ_only_in_punctuation_get_their_own_files(tmp_path):
    records = [synthetic_record("pkg_mod:Cls"), synthetic_record("pkg.mod:Cls"), synthetic_record("pkg_mod_Cls")]
    records += [synthetic_record("a_b"), synthetic_record("a", planner="b"), synthetic_record("a", conditions="b")]
    stems = [episode_stem(r) for r in records]
    assert len(set(stems)) == len(stems), stems
    assert stems[2] == "pkg_mod_Cls_seen_L1_soda_can_0" and stems[3] == "a_b_seen_L1_soda_can_0"  # plain: as is
    assert re.fullmatch(r"pkg_mod_Cls_[0-9a-f]{8}_seen_L1_soda_can_0", stems[0])  # readable, then the hash
    # a plain name that looks like a hashed one is hashed too, so it cannot take another's name
    assert episode_stem(synthetic_record(stems[0].removesuffix("_seen_L1_soda_can_0"))) != stems[0]
    pictures = tmp_path / PICTURES_FOLDER
    pictures.mkdir(parents=True)
    for stem in stems[:2]:
        (pictures / f"{stem}_r0.jpg").write_bytes(b"jpeg")
    sources = [re.findall(r'src="([^"]+)"', episode_card(tmp_path, r)) for r in records[:2]]
    assert sources == [[f"episodes/{stem}_r0.jpg"] for stem in stems[:2]]


def test_a_full_disk_mid_picture_leaves_no_torn_picture_and_no_record(tmp_path, monkeypatch):
    out = tmp_path / "run"
    config = BenchConfig(
        grounders=("oracle",),
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=1,
        image_size=(160, 120),
    )
    real_write_bytes = pathlib.Path.write_bytes

    def half_then_full(path, data):  # the lift picture: half its bytes reach the disk, then it is full
        if "_lift.jpg" not in path.name:
            return real_write_bytes(path, data)
        real_write_bytes(path, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pathlib.Path, "write_bytes", half_then_full)
    with pytest.raises(OutputWriteError, match="ENOSPC"):
        run_benchmark(config, out, Execution(workers=1, save_episodes="all"), progress=False)
    left = sorted(path.name for path in (out / PICTURES_FOLDER).iterdir())
    assert not [name for name in left if "_lift" in name], left  # neither a torn picture nor its .partial
    # Its record waits for its files: the episode is missing, so --resume runs it again and draws it whole.
    assert read_results(out / "results.jsonl") == []
    old = out / PICTURES_FOLDER / "old_lift.jpg"  # a file already there (an earlier try's) is kept whole
    real_write_bytes(old, b"whole")
    with pytest.raises(OSError):
        write_atomic(old, b"torn picture")
    assert old.read_bytes() == b"whole" and not old.with_name("old_lift.jpg.partial").exists()
