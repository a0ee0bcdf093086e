"""How varied the requests are, and that the novel phrasing stays out of training exports.

Samples held-out scenes (``benchmarks.heldout``; levels 1-3 in turn, seen objects, settled by physics
as the env does) and words each target's ladder and an absent-target request in both phrasings
(``scenes.language``: ``seen``, ``novel``). Prints the distinct request frames that occur per
phrasing, the noun-phrase styles, and example requests. Then exports a small data set with
``export-dataset`` (the code path users run) and checks its train and val queries: how many are in
a novel frame, and how many hold a novel frame's or a novel synonym's words (both must be 0).

    python -m benchmarks.diagnostics.language_coverage                  # 500 scenes, 8 exported per level
    python -m benchmarks.diagnostics.language_coverage --scenes 100 --export-scenes 3
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
from collections import Counter
from pathlib import Path

from benchmarks.heldout import SEEDS_PER_LEVEL, held_out_seed
from hifics_sim.robot import CameraConfig, SceneConfig
from hifics_sim.world import TabletopWorld
from scenes import LEVELS, query_ladder, sample_scene
from scenes.absent import absent_query
from scenes.language import FRAMES, PHRASINGS, VALUE_WORDS, frame_of, value_words

SMALL = (160, 120)


def novel_phrases() -> list[str]:
    """Every novel synonym, and the appositive's mark (", the "): text a seen query never holds."""
    words = {
        word
        for key, table in VALUE_WORDS["novel"].items()
        for value, novel in table.items()
        for word in novel
        if word not in value_words(key, value, "seen")
    }
    return sorted(words) + [", the "]


def holds_phrase(text: str, phrase: str) -> bool:
    if phrase.startswith(","):
        return phrase in text
    return re.search(rf"(?<![\w-]){re.escape(phrase)}(?![\w-])", text) is not None


def scene_requests(count: int) -> dict:
    world = TabletopWorld(SceneConfig(camera=CameraConfig(width=SMALL[0], height=SMALL[1])))
    frames = {phrasing: Counter() for phrasing in PHRASINGS}
    absent_frames = {phrasing: Counter() for phrasing in PHRASINGS}
    examples = {phrasing: [] for phrasing in PHRASINGS}
    for k in range(count):
        level = LEVELS[k % len(LEVELS)]
        scene = sample_scene(level, held_out_seed(level, k // len(LEVELS)), world=world)
        for phrasing in PHRASINGS:
            ladder = scene.ladder if phrasing == "seen" else query_ladder(scene, phrasing=phrasing)
            frames[phrasing][frame_of(ladder[0].text)] += 1
            absent = absent_query(scene, world.assets, phrasing)
            absent_frames[phrasing][frame_of(absent.text)] += 1
            if len(examples[phrasing]) < 4:
                examples[phrasing].append({"ladder": [q.text for q in ladder], "absent": absent.text})
    world.close()
    return {
        "scenes": count,
        "distinct_frames": {phrasing: len(frames[phrasing]) for phrasing in PHRASINGS},
        "distinct_frames_all": len(set(frames["seen"]) | set(frames["novel"])),
        "frames_defined": {phrasing: len(FRAMES[phrasing]) for phrasing in PHRASINGS},
        "absent_distinct_frames": {phrasing: len(absent_frames[phrasing]) for phrasing in PHRASINGS},
        "unmatched_frames": sum(frames[p][None] + absent_frames[p][None] for p in PHRASINGS),
        "examples": examples,
    }


def export_check(scenes_per_level: int) -> dict:
    from grounding import dataset
    from hifics_sim.export import export_dataset

    phrases = novel_phrases()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        export_dataset(out, list(LEVELS), scenes_per_level, image_size=SMALL)
        figures = {}
        for split in ("train", "val"):
            texts = [record.text for record in dataset.read_split(out, split)]
            in_frames = Counter(frame_of(text) for text in texts)
            figures[split] = {
                "queries": len(texts),
                "distinct_frames": len(in_frames),
                "in_a_novel_frame": sum(n for frame, n in in_frames.items() if frame in FRAMES["novel"]),
                "in_no_known_frame": in_frames[None],
                "holding_a_novel_synonym": sum(any(holds_phrase(t, p) for p in phrases) for t in texts),
            }
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=500, help="held-out scenes, levels 1-3 in turn (default 500)")
    parser.add_argument("--export-scenes", type=int, default=8, help="scenes per level to export (default 8)")
    args = parser.parse_args()
    if not 1 <= args.scenes <= SEEDS_PER_LEVEL * len(LEVELS) or args.export_scenes < 3:
        parser.error(
            f"need 1 <= --scenes <= {SEEDS_PER_LEVEL * len(LEVELS)} and --export-scenes >= 3 (train, val, test)"
        )
    start = time.perf_counter()
    figures = {"held_out": scene_requests(args.scenes), "export": export_check(args.export_scenes)}
    figures["wall_s"] = round(time.perf_counter() - start, 1)
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
