"""The worker's side of a grounder server (``hifics_sim.bench.server``): ``ServedGrounder``, built from
the server's picklable ``ServerHandle``, connects on first use (a worker replaced by the supervisor
simply connects again), sends each request and raises the server's errors as in-worker runs would.
"""

from __future__ import annotations

import dataclasses
import pickle
import threading
import time
from collections.abc import Sequence
from multiprocessing.connection import Client, Connection
from typing import Any

import numpy as np

from grounding.base import check_batch, check_mask
from hifics_sim.bench.text import describe

RETRY_INTERVAL_S = 0.05


class GrounderServerError(RuntimeError):
    """The grounder server could not answer a request: it died, or cannot be reached."""


@dataclasses.dataclass(frozen=True)
class ServerHandle:
    """What a worker needs to reach a server: picklable, valid across the server's restarts."""

    grounder: str
    address: str
    authkey: bytes
    timeout_s: float  # the longest a request may wait for its reply
    class_name: str = ""  # the served grounder's class, so that mask errors name it


# The restarted server's greeting says why the previous one went: (DIED, exit code) or (HUNG, seconds).
DIED, HUNG = "died", "hung"


class ServedGrounder:
    """A grounder whose ``predict``/``predict_batch`` are answered by a ``GrounderServer``."""

    def __init__(self, handle: ServerHandle) -> None:
        self.handle = handle
        self._connection: Connection | None = None
        self._request_id = 0
        self._lock = threading.Lock()  # one request at a time on the connection

    def predict(self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera=None) -> np.ndarray:
        mask = self._request([rgb], [query], [depth], [camera])[0]
        return check_mask(mask, np.shape(rgb)[:2], f"mask returned by {self.handle.class_name}.predict")

    def predict_batch(
        self,
        rgbs: Sequence[np.ndarray],
        queries: Sequence[str],
        depths: Sequence[np.ndarray | None] | None = None,
        cameras: Sequence[Any] | None = None,
    ) -> list[np.ndarray]:
        depths, cameras = check_batch(rgbs, queries, depths, cameras)
        masks = self._request(list(rgbs), list(queries), list(depths), list(cameras))
        name = f"{self.handle.class_name}.predict_batch"
        return [
            check_mask(m, np.shape(r)[:2], f"mask {v} returned by {name}")
            for v, (m, r) in enumerate(zip(masks, rgbs, strict=True))
        ]

    def close(self) -> None:
        if self._connection is not None:
            self._connection.close()
            self._connection = None

    def _request(self, rgbs: list, queries: list, depths: list, cameras: list) -> list[np.ndarray]:
        with self._lock:
            deadline = time.monotonic() + self.handle.timeout_s
            connection = self._connect(deadline)
            reply = None
            while reply is None:
                self._request_id += 1
                try:
                    connection.send((self._request_id, rgbs, queries, depths, cameras))
                    while reply is None and connection.poll(max(0.0, deadline - time.monotonic())):
                        message = connection.recv()
                        if message[1] == self._request_id:  # an older id: the late answer to one that timed out
                            reply = message
                except (EOFError, OSError):
                    self.close()
                    connection, error = self._after_restart(deadline)
                    if error is not None:
                        raise error from None
                    # queued behind a call that hung, this request did not cause it: it goes again, on a new clock
                    deadline = time.monotonic() + self.handle.timeout_s
                    continue
                break
        if reply is None:
            raise TimeoutError(
                f"grounder server for {self.handle.grounder!r} gave no answer in {self.handle.timeout_s:g} s"
            )
        if reply[0] == "ok":
            return reply[2]
        raise _remote_error(*reply[2:])

    def _connect(self, deadline: float) -> Connection:
        """The connection to the server; one the server closed while this client was idle is replaced."""
        if self._connection is not None:
            try:
                while self._connection.poll(0):  # only a late answer, or the EOF of a server that died
                    self._connection.recv()
            except (EOFError, OSError):
                self.close()
        if self._connection is None:
            self._connection, _ = self._open(deadline)
        return self._connection

    def _open(self, deadline: float) -> tuple[Connection, tuple[str, float] | None]:
        """A new connection and why the server's previous process went (None: it never did)."""
        while True:
            try:
                connection = Client(self.handle.address, family="AF_UNIX", authkey=self.handle.authkey)
                if connection.poll(max(0.0, deadline - time.monotonic())):
                    return connection, connection.recv()
                connection.close()
            except (EOFError, OSError) as error:  # not listening yet (restarting), or closed at once
                last = error
            else:
                last = TimeoutError("it accepted the connection but sent no greeting")
            if time.monotonic() >= deadline:
                raise GrounderServerError(
                    f"cannot reach the grounder server for {self.handle.grounder!r} at {self.handle.address}: "
                    f"{describe(last)}"
                )
            time.sleep(RETRY_INTERVAL_S)

    def _after_restart(self, deadline: float) -> tuple[Connection | None, GrounderServerError | None]:
        """The connection to the restarted server, and the error of this request (None: send it again).

        The restarted server's greeting says why the old one went; waiting for it also means the episode
        is recorded only once a server is back. A request still within its deadline when the old server
        was killed for hanging was queued behind the call that hung, so it may go again.
        """
        name, lost_at = self.handle.grounder, time.monotonic()
        try:
            self._connection, previous = self._open(max(deadline, time.monotonic() + 60.0))
        except GrounderServerError as error:
            return None, GrounderServerError(f"grounder server for {name!r} died and did not come back ({error})")
        if previous is not None and previous[0] == HUNG and lost_at < deadline:
            return self._connection, None
        return self._connection, GrounderServerError(
            f"grounder server for {name!r} {went_message(previous)}; its episode failed; the server was restarted"
        )


def went_message(previous: tuple[str, float] | None) -> str:
    """How the greeting's reason reads in a message."""
    if previous is None:
        return "closed the connection"
    kind, value = previous
    if kind == HUNG:
        return f"missed its {value:g} s deadline (predict_batch hung) and was killed"
    return f"died (exit code {value:g})"


def _remote_error(pickled: bytes | None, description: str, traceback_text: str) -> BaseException:
    """The server's exception, raised again here so the episode's record names it as in-worker runs do."""
    try:
        error = pickle.loads(pickled) if pickled is not None else None
    except Exception:
        error = None
    if not isinstance(error, Exception):
        error = GrounderServerError(f"grounder server raised {description}")
    error.__cause__ = GrounderServerError(f"raised in the grounder server:\n{traceback_text}")  # for errors.log
    return error
