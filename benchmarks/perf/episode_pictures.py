"""What the report's episode pictures cost a worker: the same episodes with ``--save-episodes all`` and ``none``.

Two ``EpisodeRunner``s (one saving every episode's pictures, one saving none) run the same bench episodes
alternately, which goes first swapped per episode; prints the median episode time of each, the
difference, the pictures' bytes per episode, and checks that the records are the same (timings aside).

    python -m benchmarks.perf.episode_pictures
    python -m benchmarks.perf.episode_pictures --grounder hifics-sim --views 5 --episodes 10
"""

from __future__ import annotations

import argparse
import statistics
import time

from benchmarks.heldout import DEFAULT_GROUNDER
from hifics_sim.bench.plan import Episode, episode_seed
from hifics_sim.bench.worker import EpisodeRunner

CATEGORIES = ("fruit", "soda can", "food container", "spray bottle", "hardware")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grounder", default=DEFAULT_GROUNDER)
    parser.add_argument("--views", type=int, choices=(1, 5), default=1)
    parser.add_argument("--level", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    servers = {
        mode: EpisodeRunner(views=args.views, image_size=(640, 480), save_episodes=mode) for mode in ("all", "none")
    }
    seconds: dict[str, list[float]] = {mode: [] for mode in servers}
    sizes, same = [], True
    try:
        for server in servers.values():  # load the grounder and build the env outside the timing
            server.prepare(args.grounder)
        for k in range(args.episodes):
            category = CATEGORIES[k % len(CATEGORIES)]
            episode = Episode(args.grounder, "seen", args.level, category, k, episode_seed(0, args.level, category, k))
            records = {}
            for mode in ("all", "none") if k % 2 == 0 else ("none", "all"):
                start = time.perf_counter()
                record, files, details = servers[mode].run(episode)
                seconds[mode].append(time.perf_counter() - start)
                if details:
                    raise RuntimeError(details)
                records[mode] = {key: value for key, value in record.items() if key != "timings"}
                if mode == "all":
                    sizes.append(sum(len(content) for content in files.values()))
            same &= records["all"] == records["none"]
    finally:
        for server in servers.values():
            server.close()
    with_pictures, without = statistics.median(seconds["all"]), statistics.median(seconds["none"])
    print(f"{args.grounder}, level {args.level}, {args.views} view(s), {args.episodes} episodes (median seconds)")
    print(f"  --save-episodes none: {without:.3f} s")
    print(
        f"  --save-episodes all:  {with_pictures:.3f} s  (+{with_pictures - without:.3f} s, {with_pictures / without:.2f}x)"
    )
    print(f"  pictures per episode: {statistics.mean(sizes) / 1024:.0f} KiB")
    print(f"  records the same: {same}")


if __name__ == "__main__":
    main()
