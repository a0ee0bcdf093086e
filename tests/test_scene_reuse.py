"""A scene built once, run by every grounder and planner: the env's restore replays a fresh build bit
for bit, the bench runs a scene's episodes back to back on one worker, and its records do not change."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pytest

from grounding import load_grounder
from hifics_sim.agent import RGSAgent
from hifics_sim.bench import BenchConfig, Execution, plan_episodes, run_benchmark
from hifics_sim.bench.plan import Episode, record_key, scene_groups
from hifics_sim.bench.pool import Event, supervise
from hifics_sim.bench.results import read_results
from hifics_sim.bench.worker import STOPPED_ERROR, WORKER_DIED_ERROR
from hifics_sim.env import HiFiCSGraspEnv

SMALL = (160, 120)
CONDITIONS = {"lighting": "dark", "depth_noise": "d455"}  # lights in the model, noise streams in the images


class BrightPixelsGrounder:
    """A plug-in whose mask is the brightest tenth of the image: deterministic, and it reads the pixels."""

    def predict(self, rgb, query, depth=None, camera=None):
        luminance = rgb.astype(np.float32).mean(axis=2)
        return (luminance >= np.percentile(luminance, 90)).astype(np.uint8)


def assert_identical(a, b, path="") -> None:
    """Equal values, and arrays equal in dtype, shape and every element."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray), path
        assert a.dtype == b.dtype and np.array_equal(a, b), path
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for key in a:
            assert_identical(a[key], b[key], f"{path}.{key}")
    else:
        assert a == b, path  # Timings compare equal whatever their clocks say


@pytest.fixture(scope="module", params=[1, 5], ids=["1 view", "5 views"])
def env(request):
    environment = HiFiCSGraspEnv(level=2, views=request.param, image_size=SMALL)
    yield environment
    environment.close()


def test_a_repeated_reset_equals_a_fresh_build(env):
    built = env.reset(seed=7)
    restored = env.reset(seed=7)
    assert restored[1]["timings"].reset_s < built[1]["timings"].reset_s / 10  # no sampling, settling, rendering
    env.reset(seed=8)
    rebuilt = env.reset(seed=7)  # after another seed: a fresh build
    for other in (restored, rebuilt):
        assert_identical(built[0], other[0])
        assert_identical(built[1], other[1])
    # every option is part of the scene's key
    assert env.reset(seed=7, options={"level": 1})[1]["level"] == 1
    category = "hardware" if built[1]["target_category"] != "hardware" else "fruit"
    assert env.reset(seed=7, options={"target_category": category})[1]["target_category"] == category
    assert env.reset(seed=7, options={"conditions": CONDITIONS})[1]["conditions"] == {
        **rebuilt[1]["conditions"],
        **CONDITIONS,
    }
    assert not np.array_equal(env.reset(seed=7, options={"objects": "novel-class"})[0]["rgb"], built[0]["rgb"])


def oracle_episode(env, seed, options):
    """The episode's outcome and the simulation state after its grasp."""
    obs, info = env.reset(seed=seed, options=options)
    agent = RGSAgent(load_grounder("oracle"), seed=seed)
    done = False
    while not done:
        obs, _, done, _, info = env.step(agent.act(obs, info))
    outcome = {key: info[key] for key in ("sa", "ga", "failure", "iou", "grasp_detail", "correct_round")}
    data = env.world.data
    return outcome, (data.time, data.qpos.copy(), data.qvel.copy(), data.tree_asleep.copy())


@pytest.mark.parametrize("options", [{}, {"conditions": CONDITIONS}], ids=["nominal", "conditions"])
def test_an_episode_on_a_restored_scene_replays_a_fresh_one(env, options):
    fresh = oracle_episode(env, 3, options)
    restored = oracle_episode(env, 3, options)  # the grasp moved everything: the restore undoes it
    env.reuse_scenes = False
    try:
        rebuilt = oracle_episode(env, 3, options)
    finally:
        env.reuse_scenes = True
    assert fresh[0]["sa"] is not None and fresh[0]["failure"] != "no_grasp"  # a grasp was executed
    for other in (restored, rebuilt):
        assert other[0] == fresh[0]
        assert other[1][0] == fresh[1][0]
        for after, expected in zip(other[1][1:], fresh[1][1:], strict=True):
            assert np.array_equal(after, expected)


def test_the_world_restores_a_saved_scene_whatever_ran_in_between(env):
    options = {"conditions": {"background": "random", "camera_jitter": "uncalibrated"}}
    obs, _ = env.reset(seed=5, options=options)
    saved = env.world.save_scene()
    env.reset(seed=6)  # other objects, the nominal table, lights and camera mount
    env.world.restore_scene(saved)
    frame = env.world.render_observation(0)
    top = (lambda image: image) if env.views == 1 else (lambda image: image[0])
    assert np.array_equal(frame.rgb, top(obs["rgb"])) and np.array_equal(frame.depth, top(obs["depth"]))
    assert np.array_equal(env.world.data.qpos, saved.data.qpos)
    assert np.array_equal(env.world.data.body_awake, saved.data.body_awake)


def test_without_reuse_nothing_is_kept():
    environment = HiFiCSGraspEnv(level=1, image_size=SMALL, reuse_scenes=False)
    try:
        first = environment.reset(seed=2)
        second = environment.reset(seed=2)
        assert environment._scene_cache.kept is None
        assert_identical(first[0], second[0])
        assert_identical(first[1], second[1])
    finally:
        environment.close()


# -- the bench ----------------------------------------------------------------------------------


def small_config(**changes) -> BenchConfig:
    settings = dict(
        grounders=("oracle", "test_scene_reuse:BrightPixelsGrounder"),
        grasp_planners=("antipodal", "tests.test_grasp_planners:FixedWidthSampler"),
        objects=("seen",),
        levels=(2,),
        categories=("fruit",),
        conditions=("nominal", "lighting=dark,depth_noise=d455"),
        episodes_per_cell=1,
        image_size=SMALL,
    )
    return BenchConfig(**{**settings, **changes})


def test_scene_groups_hold_every_agent_of_a_scene_in_plan_order():
    config = small_config(grounders=("a", "b"), grasp_planners=("p", "q"), categories=("fruit", "soda can"))
    config = BenchConfig(**{**config.__dict__, "episodes_per_cell": 2})
    episodes = plan_episodes(config)
    groups = scene_groups(episodes)
    assert sorted(e.key for group in groups for e in group) == sorted(e.key for e in episodes)
    assert len(groups) == 2 * 2 * 2  # indices x condition sets x categories
    for group in groups:
        assert len({e.scene_key for e in group}) == 1
        assert [(e.grounder, e.planner) for e in group] == [("a", "p"), ("a", "q"), ("b", "p"), ("b", "q")]
    # the first agent's order: index-major, so a partial run still covers every cell evenly
    assert [group[0] for group in groups] == [e for e in episodes if (e.grounder, e.planner) == ("a", "p")]
    assert scene_groups([]) == []


@dataclass
class FakeWorker:
    """Runs nothing: reports an episode started, then done, or dead for the episodes in ``dies_on``."""

    number: int
    log: list
    dies_on: frozenset
    events: deque = field(default_factory=deque)

    def submit(self, episode: Episode, video: bool, check_determinism: bool) -> None:
        self.log.append((self.number, episode.key, video, check_determinism))
        if episode.key in self.dies_on:
            self.events.extend([Event("started"), Event("dead", message="worker process died (exit code 3)")])
            return
        fields_ = ("grounder", "planner", "conditions", "split", "level", "category", "index", "phrasing")
        record = {**{name: getattr(episode, name) for name in fields_}, "error_type": None}
        record["target_present"] = episode.target == "present"
        self.events.extend([Event("started"), Event("done", record=record)])

    def poll(self) -> Event | None:
        return self.events.popleft() if self.events else None

    def kill(self) -> None:
        self.events.clear()

    def close(self) -> None:
        pass


def test_a_scene_group_runs_back_to_back_on_one_worker_and_outlives_it():
    config = small_config(grounders=("a", "b"), grasp_planners=("p", "q"))
    episodes = plan_episodes(config)
    nominal, dark = scene_groups(episodes)
    log, started, outcomes = [], [], {}

    def start_worker():
        # the second episode of the nominal scene loses its worker
        started.append(FakeWorker(len(started), log, frozenset({nominal[1].key})))
        return started[-1]

    supervise(
        episodes,
        start_worker,
        workers=2,
        views=1,
        timeout_s=60.0,
        on_result=lambda record, clip, details: outcomes.update({record_key(record): record["error_type"]}),
        video_keys=frozenset({dark[1].key}),
        check_keys=frozenset({nominal[0].key}),
        skip_reason=lambda e: "stopped" if (e.grounder, e.conditions) == ("b", dark[0].conditions) else None,
    )
    ran = {key: number for number, key, _, _ in log}
    assert [ran[e.key] for e in nominal] == [0, 0, 2, 2]  # the rest of the group on the replacement
    assert [ran.get(e.key) for e in dark] == [1, 1, None, None]  # b's were skipped, one at a time
    assert [key for number, key, _, _ in log if number == 1] == [e.key for e in dark[:2]]
    assert sorted(outcomes) == sorted(e.key for e in episodes)
    assert outcomes[nominal[1].key] == WORKER_DIED_ERROR
    assert [outcomes[e.key] for e in dark] == [None, None, STOPPED_ERROR, STOPPED_ERROR]
    assert {(key, video, check) for _, key, video, check in log if video or check} == {
        (dark[1].key, True, False),
        (nominal[0].key, False, True),
    }
    # one scene: one worker, however many slots
    log.clear()
    started.clear()
    supervise(dark, start_worker, 2, 1, 60.0, lambda record, clip, details: None)
    assert [number for number, *_ in log] == [0, 0, 0, 0] and len(started) == 1


def test_records_are_the_same_with_scene_reuse_on_and_off(tmp_path):
    config = small_config()
    runs = {}
    for reuse in (True, False):
        out = tmp_path / ("on" if reuse else "off")
        run_benchmark(config, out, Execution(workers=1, reuse_scenes=reuse), progress=False)
        runs[reuse] = read_results(out / "results.jsonl")
    assert len(runs[True]) == len(runs[False]) == 2 * 4  # scenes x (grounder, planner)
    for on, off in zip(*(sorted(runs[r], key=record_key) for r in (True, False)), strict=True):
        assert {k: v for k, v in on.items() if k != "timings"} == {k: v for k, v in off.items() if k != "timings"}
        assert on["error"] is None
    # with reuse, a scene's episodes run back to back: the first builds it, the other three restore it
    resets: dict[tuple[int, str], list[float]] = {}
    for record in runs[True]:
        resets.setdefault((record["seed"], record["conditions"]), []).append(record["timings"]["reset_s"])
    assert [(r["seed"], r["conditions"]) for r in runs[True]] == [scene for scene in resets for _ in range(4)]
    for seconds in resets.values():
        assert max(seconds[1:]) < seconds[0] / 10
    with pytest.raises(ValueError, match="reuse_scenes must be True or False"):
        Execution(reuse_scenes="yes")
