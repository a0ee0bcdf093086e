"""Run episodes on a pool of long-lived workers that a supervisor can kill and replace.

``concurrent.futures`` cannot stop a task that hangs, so the supervisor here hands one episode at
a time to each worker, watches a deadline per episode, and replaces a worker that dies or runs
past it; that episode is recorded as failed (``error`` set, ``error_type`` "timeout" or
"worker_died") and the run goes on. The episodes of one scene (``plan.scene_groups``: every
grounder and planner on it) go to one worker back to back, so its env builds the scene once; a
replacement worker takes over the rest of its predecessor's group. Two kinds of worker: a
spawned local process (``LocalWorker``) and a Ray actor (``RayWorker``).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import queue
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

from hifics_sim.bench.plan import Episode, scene_groups
from hifics_sim.bench.worker import (
    STOPPED_ERROR,
    TIMEOUT_ERROR,
    WORKER_DIED_ERROR,
    EpisodeRunner,
    error_record,
    worker_environment,
)

# Building the env (and, with 5 views, the views' IK) and loading a grounder precede a worker's
# first episode; they get their own, longer allowance than the per-episode timeout.
SETUP_TIMEOUT_S = 600.0
POLL_INTERVAL_S = 0.02


@dataclass(frozen=True)
class Event:
    """What a worker reports: ``started`` (setup done), ``done`` (record, files, details) or ``dead`` (message).

    ``files`` maps paths under the run's folder to the bytes the episode wrote there (its clip, its
    pictures); ``details`` is the traceback of an episode that raised (``EpisodeRunner.run``), else "".
    """

    kind: str
    record: dict[str, Any] | None = None
    files: dict[str, bytes] = field(default_factory=dict)
    details: str = ""
    message: str = ""


class Worker(Protocol):
    def submit(self, episode: Episode, video: bool, check_determinism: bool) -> None: ...

    def poll(self) -> Event | None: ...

    def kill(self) -> None: ...

    def close(self) -> None: ...


def supervise(
    episodes: Iterable[Episode],
    start_worker: Callable[[], Worker],
    workers: int,
    views: int,
    timeout_s: float,
    on_result: Callable[[dict[str, Any], dict[str, bytes], str], None],
    video_keys: frozenset = frozenset(),
    check_keys: frozenset = frozenset(),
    skip_reason: Callable[[Episode], str | None] = lambda episode: None,
) -> None:
    """Run every episode once, calling ``on_result(record, files, details)`` in the caller's process as each finishes.

    ``details`` is the full traceback of an episode that raised; "" otherwise, and for a timeout or
    a dead worker, whose record's message says all there is. The episodes in ``check_keys`` check
    their grounder's determinism. An episode for which ``skip_reason`` (asked as its turn comes)
    gives a message is not run: it is recorded as failed with that message (``STOPPED_ERROR``).
    """
    groups = deque(deque(group) for group in scene_groups(episodes))
    handles: list[Worker] = [start_worker() for _ in range(min(workers, len(groups)))]
    queued: list[deque[Episode]] = [deque() for _ in handles]  # slot -> the rest of the scene group it runs
    busy: dict[int, tuple[Episode, float, bool]] = {}  # slot -> (episode, deadline, started)
    try:
        while groups or any(queued) or busy:
            progressed = False
            for slot, handle in enumerate(handles):
                while slot not in busy and (queued[slot] or groups):
                    if not queued[slot]:
                        queued[slot] = groups.popleft()
                    episode = queued[slot].popleft()
                    reason = skip_reason(episode)
                    if reason is not None:
                        on_result(error_record(episode, views, reason, STOPPED_ERROR), {}, "")
                        progressed = True
                        continue
                    handle.submit(episode, episode.key in video_keys, episode.key in check_keys)
                    busy[slot] = (episode, time.monotonic() + SETUP_TIMEOUT_S, False)
            for slot, (episode, deadline, started) in list(busy.items()):
                event = handles[slot].poll()
                if event is not None and event.kind == "started":
                    busy[slot] = (episode, time.monotonic() + timeout_s, True)
                    progressed = True
                elif event is not None and event.kind == "done":
                    del busy[slot]
                    on_result(event.record, event.files, event.details)
                    progressed = True
                elif event is not None or time.monotonic() > deadline:
                    if event is not None:
                        message, error_type = event.message, WORKER_DIED_ERROR
                    elif started:
                        message, error_type = f"timed out after {timeout_s:g} s; worker killed", TIMEOUT_ERROR
                    else:
                        message = f"worker setup (env + grounder) took over {SETUP_TIMEOUT_S:g} s; worker killed"
                        error_type = TIMEOUT_ERROR
                    handles[slot].kill()
                    handles[slot] = start_worker()
                    del busy[slot]
                    on_result(error_record(episode, views, message, error_type), {}, "")
                    progressed = True
            if not progressed:
                time.sleep(POLL_INTERVAL_S)
    finally:
        for handle in handles:
            handle.close()


# -- local processes --------------------------------------------------------------------------


def _run_episodes(tasks: multiprocessing.Queue, events: multiprocessing.Queue, runner_kwargs: dict[str, Any]) -> None:
    runner = EpisodeRunner(**runner_kwargs)
    parent = multiprocessing.parent_process()
    try:
        while True:
            try:
                task = tasks.get(timeout=1.0)
            except queue.Empty:
                if parent.is_alive():
                    continue
                return  # the supervisor was killed (e.g. kill -9): do not linger as an orphan
            if task is None:
                return
            episode, video, check = task
            started = functools.partial(events.put, ("started",))
            record, files, details = runner.run(episode, video, started, check_determinism=check)
            events.put(("done", record, files, details))
    finally:
        runner.close()


class LocalWorker:
    """A spawned process holding its own env and grounders (spawn: no GL or torch state inherited).

    ``runner_kwargs`` holds ``EpisodeRunner``'s keyword arguments (``threads`` among them).
    """

    def __init__(self, runner_kwargs: dict[str, Any]) -> None:
        context = multiprocessing.get_context("spawn")
        self._tasks = context.Queue()
        self._events = context.Queue()
        threads = runner_kwargs.get("threads", 1)
        self._process = context.Process(
            target=_run_episodes, args=(self._tasks, self._events, runner_kwargs), daemon=True
        )
        # A spawned child copies os.environ at start, before it imports numpy or makes a GL context.
        extra = worker_environment(threads)
        os.environ.update(extra)
        try:
            self._process.start()
        finally:
            for name in extra:
                del os.environ[name]

    def submit(self, episode: Episode, video: bool, check_determinism: bool = False) -> None:
        self._tasks.put((episode, video, check_determinism))

    def poll(self) -> Event | None:
        try:
            message = self._events.get_nowait()
        except queue.Empty:
            if self._process.is_alive():
                return None
            try:  # a message may have been in flight when the process ended
                message = self._events.get(timeout=0.5)
            except queue.Empty:
                return Event("dead", message=f"worker process died (exit code {self._process.exitcode})")
        if message[0] == "started":
            return Event("started")
        return Event("done", record=message[1], files=message[2], details=message[3])

    def kill(self) -> None:
        self._process.kill()
        self._process.join(timeout=10)
        self._close_queues()

    def close(self) -> None:
        if self._process.is_alive():
            self._tasks.put(None)
            self._process.join(timeout=10)
        if self._process.is_alive():
            self.kill()
        self._close_queues()

    def _close_queues(self) -> None:
        for channel in (self._tasks, self._events):
            channel.close()
            channel.cancel_join_thread()


# -- Ray actors --------------------------------------------------------------------------------


class RayWorker:
    """An ``EpisodeRunner`` as a Ray actor (1 CPU), on any node of the cluster ``ray.init`` joined.

    ``runner_kwargs`` holds ``EpisodeRunner``'s keyword arguments (``threads`` among them).
    """

    def __init__(self, runner_kwargs: dict[str, Any]) -> None:
        import ray

        self._ray = ray
        actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(EpisodeRunner)
        runtime_env = {"env_vars": worker_environment(runner_kwargs.get("threads", 1))}
        self._actor = actor_class.options(runtime_env=runtime_env).remote(**runner_kwargs)
        self._prepare = self._run = None

    def submit(self, episode: Episode, video: bool, check_determinism: bool = False) -> None:
        # Actor calls run in order: ``prepare`` finishing marks the end of setup.
        self._prepare = self._actor.prepare.remote(episode.grounder)
        self._run = self._actor.run.remote(episode, video, check_determinism=check_determinism)

    def poll(self) -> Event | None:
        ray = self._ray
        if self._prepare is not None:
            if not ray.wait([self._prepare], timeout=0)[0]:
                return None
            prepare, self._prepare = self._prepare, None
            try:
                ray.get(prepare)
            except ray.exceptions.RayError as error:
                return Event("dead", message=f"Ray actor failed during setup: {str(error).strip().splitlines()[0]}")
            return Event("started")
        if not ray.wait([self._run], timeout=0)[0]:
            return None
        try:
            record, files, details = ray.get(self._run)
        except ray.exceptions.RayError as error:
            summary = str(error).strip().splitlines()[0]  # Ray appends pages of actor and node details
            return Event("dead", message=f"Ray actor died: {type(error).__name__}: {summary}")
        return Event("done", record=record, files=files, details=details)

    def kill(self) -> None:
        self._ray.kill(self._actor, no_restart=True)

    def close(self) -> None:
        self.kill()
