"""Worker side of a run: one env and one grounder per name per process, an episode in, a record out.

A record is the JSON-ready line results.jsonl holds for one finished episode. ``EpisodeRunner`` is
what a local worker process or a Ray actor runs; an exception inside an episode becomes an error
record (its one-line message and type; the full traceback travels beside it, for errors.log) and
the server stays usable.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Callable
from typing import Any

from hifics_sim.bench.plan import Episode
from hifics_sim.bench.record import EpisodeRecord
from hifics_sim.bench.text import describe, format_traceback

# ``error_type`` of the failures that are not an exception raised inside the episode: past the
# timeout, a dead worker, and an episode not run because its grounder was stopped (``--max-errors``).
TIMEOUT_ERROR, WORKER_DIED_ERROR, STOPPED_ERROR = "timeout", "worker_died", "stopped"


def grounder_load_kwargs(grounder: str, grounder_args: tuple[tuple[str, str, str], ...], device: str) -> dict[str, Any]:
    """The keyword arguments ``load_grounder(grounder, ...)`` gets in a run: its ``--grounder-arg`` values
    (``BenchConfig.grounder_args``), and ``device`` when its factory takes one and no argument set it."""
    from grounding.registry import accepts_keyword, grounder_factory

    kwargs = {key: json.loads(value) for name, key, value in grounder_args if name == grounder}
    if "device" not in kwargs and accepts_keyword(grounder_factory(grounder), "device"):
        kwargs["device"] = device
    return kwargs


def worker_environment(threads: int) -> dict[str, str]:
    """Thread limits a worker process must start with, leaving any the user set alone.

    Mesa's llvmpipe renderer gets ``threads``. BLAS gets 1: the pipeline's numpy work is many small
    arrays, where OpenBLAS's extra threads only spin (measured: a lone worker burnt 1.33 cores for
    the wall time 1 core gives, and two workers then shared 2 cores with that waste).
    """
    limits = {
        "LP_NUM_THREADS": str(threads),
        "OPENBLAS_NUM_THREADS": "1",
        "OMP_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
    }
    return {name: value for name, value in limits.items() if name not in os.environ}


def error_record(episode: Episode, views: int, message: str, error_type: str) -> dict[str, Any]:
    """The results.jsonl object of an episode that did not finish (``EpisodeRecord.error_record``): scored
    SA = GA = 0, the reason on one line in ``error``; ``error_type`` is the exception's class name,
    ``TIMEOUT_ERROR``, ``WORKER_DIED_ERROR`` or ``STOPPED_ERROR``."""
    return EpisodeRecord.error_record(episode, views, message, error_type).to_json()


class EpisodeRunner:
    """Runs episodes in this process, reusing the env (compiled model, renderer) and loaded grounders.

    ``threads`` caps torch's threads so that N workers on N cores do not oversubscribe them; the
    process should also start with ``worker_environment(threads)`` (read as libraries load).
    ``reuse_scenes``: the env restores its last episode's scene for a next episode on the same one
    (``HiFiCSGraspEnv(reuse_scenes=...)``); the records are the same either way.
    ``served`` maps a grounder to the ``ServerHandle`` of the process that serves it
    (``hifics_sim.bench.server``): such a grounder is asked there, not loaded here.
    ``position_frame`` is the env's (the frame of position words); ``save_episodes`` says whose pictures
    the report gets (``episode_files.SAVE_EPISODES``);
    ``clips_of_failures_only``: a clip recorded for an episode that did not fail is dropped.
    """

    def __init__(
        self,
        views: int,
        image_size: tuple[int, int],
        threads: int = 1,
        object_packs: tuple[str, ...] = (),
        grounder_args: tuple[tuple[str, str, str], ...] = (),
        device: str = "cpu",
        reuse_scenes: bool = True,
        served: dict[str, Any] | None = None,
        save_episodes: str = "none",
        clips_of_failures_only: bool = False,
        position_frame: str = "robot",
    ) -> None:
        from hifics_sim.bench.episode_files import SAVE_EPISODES

        if save_episodes not in SAVE_EPISODES:
            raise ValueError(f"save_episodes must be one of {SAVE_EPISODES}, got {save_episodes!r}")
        self.position_frame = position_frame
        self.save_episodes = save_episodes
        self.clips_of_failures_only = clips_of_failures_only
        self.views = views
        self.served = dict(served or {})
        self.grounder_args = tuple(grounder_args)
        self.device = device
        self.reuse_scenes = reuse_scenes
        self.image_size = tuple(image_size)
        self.threads = threads
        self.object_packs = tuple(object_packs)  # exactly the run's packs, never $HIFICS_OBJECT_PACKS
        self._env = None
        self._grounders: dict[str, Any] = {}
        self._planners: dict[str, Any] = {}
        self._overview = None  # the renderer of the episodes' "after the grasp" pictures, made on first use
        self._load_errors: dict[str, tuple[str, str, str]] = {}  # grounder -> (message, type, traceback)

    def prepare(self, grounder: str) -> None:
        """Build the env and load ``grounder`` if not done yet; a load failure is kept for ``run`` to report."""
        if grounder in self._grounders or grounder in self._load_errors:
            return
        try:
            self._load(grounder)
        except Exception as error:
            message = f"grounder {grounder!r} failed to load: {describe(error)}"
            self._load_errors[grounder] = (message, type(error).__name__, format_traceback())

    def run(
        self,
        episode: Episode,
        video: bool = False,
        started: Callable[[], None] | None = None,
        check_determinism: bool = False,
    ):
        """(record, files, details) for ``episode``; ``files`` maps paths under the run's folder to their
        bytes: the clip (GIF) when ``video``, the report's pictures when ``save_episodes`` keeps them.

        ``details`` is the full traceback when the episode (or loading its grounder) raised, else "".

        ``started`` is called once setup is over and the episode proper begins (the supervisor's
        per-episode timeout starts there). With ``check_determinism`` the first grounding round is
        predicted twice and the record's ``deterministic`` says whether the masks were equal.
        """
        self.prepare(episode.grounder)
        if episode.grounder in self._load_errors:
            message, error_type, details = self._load_errors[episode.grounder]
            return error_record(episode, self.views, message, error_type), {}, details
        if started is not None:
            started()
        try:
            record, files = self._episode(episode, video, check_determinism)
        except Exception as error:
            return error_record(episode, self.views, describe(error), type(error).__name__), {}, format_traceback()
        return record, files, ""

    def close(self) -> None:
        if self._overview is not None:
            self._overview.close()
            self._overview = None
        if self._env is not None:
            self._env.close()
            self._env = None

    def _load(self, grounder: str) -> None:
        from grounding import load_grounder
        from hifics_sim.env import HiFiCSGraspEnv

        if self._env is None:
            self._env = HiFiCSGraspEnv(
                level=1,
                views=self.views,
                image_size=self.image_size,
                object_packs=list(self.object_packs),
                position_frame=self.position_frame,
            )
        if grounder in self.served:
            from hifics_sim.bench.served_grounder import ServedGrounder

            self._grounders[grounder] = ServedGrounder(self.served[grounder])
        else:
            self._grounders[grounder] = load_grounder(
                grounder, **grounder_load_kwargs(grounder, self.grounder_args, self.device)
            )
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(self.threads)

    def _episode(self, episode: Episode, video: bool, check_determinism: bool = False):
        from hifics_sim.agent import RGSAgent
        from hifics_sim.bench.episode_files import episode_stem, failed, should_save
        from hifics_sim.bench.episode_pictures import PICTURE_SIZES, EpisodePictures
        from hifics_sim.bench.video import EpisodeVideo
        from hifics_sim.rendering import CameraRenderer
        from hifics_sim.rollout import run_episode

        env = self._env
        env.reuse_scenes = self.reuse_scenes  # _load builds the env with its default: the server says here
        if episode.planner not in self._planners:
            from grasping.planners import load_grasp_planner

            self._planners[episode.planner] = load_grasp_planner(episode.planner)
        # The planner's seed is the episode's, so the grasp does not depend on what ran before.
        agent = RGSAgent(self._grounders[episode.grounder], planner=self._planners[episode.planner], seed=episode.seed)
        video_recorder = EpisodeVideo(env) if video else None
        pictures = EpisodePictures(self.views) if self.save_episodes != "none" else None
        recorders = [r for r in (video_recorder, pictures) if r is not None]
        clip = None
        with video_recorder if video_recorder is not None else contextlib.nullcontext():
            rollout = run_episode(
                env, agent, episode.seed, episode.reset_options(), recorders, check_determinism=check_determinism
            )
            if video_recorder is not None:
                clip = video_recorder.finish(rollout.info)
        info, deterministic = rollout.info, rollout.deterministic
        timings = {
            **info["timings"].as_dict(),
            "predict_s": rollout.predict_s,
            "plan_s": rollout.plan_s,
            "episode_s": rollout.episode_s,
        }
        record = EpisodeRecord.from_info(episode, self.views, info, agent.failure(info), timings, deterministic)
        record = record.to_json()
        files = {}
        if clip is not None and not (self.clips_of_failures_only and not failed(record)):
            files[f"videos/{episode_stem(record)}.gif"] = clip
        if pictures is not None and should_save(record, self.save_episodes):
            if self._overview is None:
                self._overview = CameraRenderer(env.world.model, *PICTURE_SIZES[self.views].scene)
            files.update(pictures.files(episode_stem(record), record, self._overview, env.world.data))
        return record, files
