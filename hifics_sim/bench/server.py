"""One process per model, answering every worker's grounding requests in dynamic batches.

With a model on a GPU, N simulator workers that each load it hold N copies in GPU memory and never
batch across episodes. A ``GrounderServer`` is a spawned process that loads the grounder once and
listens on a Unix socket (``multiprocessing.connection``, with a random authkey); a worker's agent
holds a ``ServedGrounder`` (``hifics_sim.bench.served_grounder``) built from the server's picklable
``ServerHandle``, which connects on first use, so a worker replaced by the supervisor simply connects
again.

Batching rule: the first waiting request opens a batch; requests that arrive within ``max_wait_s``
join it while it stays at most ``batch_size`` images, and the wait ends early once every connected
client has a request in it (a client waits for its reply, so none can come again). A batch is ONE
``predict_batch`` call; a request larger than ``batch_size`` runs alone. A batch that raises is run
again one request at a time, so the error reaches only the episode that caused it.

A server that dies is restarted by the watchdog thread of ``grounder_servers`` (in the supervisor's
process); a request in flight then raises ``GrounderServerError`` in its worker, so that episode is
recorded as an error, and the next request goes to the new server. A server whose ``predict_batch`` call
runs past the request deadline (``timeout_s``: the grounder hangs) is killed and restarted the same way;
the requests queued behind that call, whose own deadlines have not passed, are sent again to the new
server rather than failed. Masks are checked in the server (``check_mask``) before they are sent, so
a grounder that returns something that is no mask gets the error in its own episode, not a dead server.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import pickle
import queue
import shutil
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from multiprocessing.connection import Connection, Listener
from typing import Any

import numpy as np

from grounding.base import check_mask, grounder_name, uses_ground_truth
from hifics_sim.bench.errors import BenchError
from hifics_sim.bench.served_grounder import (  # the client side, ServedGrounder and its handle
    DIED,
    HUNG,
    ServerHandle,
    went_message,
)
from hifics_sim.bench.text import describe, format_traceback, printable

DEFAULT_BATCH_SIZE = 16
DEFAULT_MAX_WAIT_S = 0.005
WATCH_INTERVAL_S = 0.2


# -- the server process ----------------------------------------------------------------------


@dataclasses.dataclass
class _Request:
    connection: Connection
    request_id: int
    rgbs: list
    queries: list
    depths: list
    cameras: list


def _accept(listener: Listener, inbox: queue.Queue, clients: set, previous: tuple[str, float] | None) -> None:
    while True:
        try:
            connection = listener.accept()
            connection.send(previous)
        except Exception:  # a client that died during the handshake
            continue
        clients.add(connection)
        threading.Thread(target=_read, args=(connection, inbox, clients), daemon=True).start()


def _read(connection: Connection, inbox: queue.Queue, clients: set) -> None:
    try:
        while True:
            inbox.put(_Request(connection, *connection.recv()))
    except Exception:  # the worker closed its end or died
        pass
    finally:
        clients.discard(connection)


def _serve(
    grounder: str,
    load_kwargs: dict[str, Any],
    address: str,
    authkey: bytes,
    batch_size: int,
    max_wait_s: float,
    threads: int,
    previous: tuple[str, float] | None,
    busy_since: Any,
    ready: Connection,
) -> None:
    from grounding import load_grounder

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the supervisor stops this
    with contextlib.suppress(FileNotFoundError):
        os.unlink(address)  # left by the process this one replaces
    listener = Listener(address, family="AF_UNIX", authkey=authkey)
    inbox: queue.Queue = queue.Queue()
    clients: set = set()  # the live connections: a batch stops waiting once each has a request in it
    # Listening before loading: requests sent while a restarted server loads wait for it.
    threading.Thread(target=_accept, args=(listener, inbox, clients, previous), daemon=True).start()
    model, load_error = None, None
    try:
        model = load_grounder(grounder, **load_kwargs)
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(threads)
        status = ("ready", grounder_name(model), uses_ground_truth(model))
    except Exception as error:
        load_error = (None, f"grounder {grounder!r} failed to load: {describe(error)}", format_traceback())
        status = ("failed", load_error[1])
    with contextlib.suppress(OSError):
        ready.send(status)
    parent = multiprocessing.parent_process()
    leftover = None
    while True:
        if leftover is None:
            try:
                leftover = inbox.get(timeout=1.0)
            except queue.Empty:
                if parent.is_alive():
                    continue
                return  # the supervisor was killed: do not linger as an orphan
        batch, leftover = _gather(leftover, inbox, batch_size, max_wait_s, clients)
        if model is None:
            for request in batch:
                _reply(request, ("error", request.request_id, *load_error))
        else:
            _answer(model, batch, busy_since)


def _gather(first: _Request, inbox: queue.Queue, batch_size: int, max_wait_s: float, clients: set):
    """(batch, the request that did not fit or None), by the batching rule of the module docstring."""
    batch, images = [first], len(first.rgbs)
    deadline = time.monotonic() + max_wait_s
    while images < batch_size and len(batch) < len(clients):
        try:
            request = inbox.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            break
        if images + len(request.rgbs) > batch_size:
            return batch, request
        batch.append(request)
        images += len(request.rgbs)
    return batch, None


def _answer(model: Any, batch: list[_Request], busy_since: Any) -> None:
    """One ``predict_batch`` call for every image of ``batch``; each request gets its own masks back.

    ``busy_since`` (a shared double) holds the call's start while it runs, for the watchdog's deadline.
    """
    rgbs = [r for q in batch for r in q.rgbs]
    name = f"{grounder_name(model)}.predict_batch"
    try:
        busy_since.value = time.monotonic()
        try:
            masks = model.predict_batch(
                rgbs,
                [t for q in batch for t in q.queries],
                [d for q in batch for d in q.depths],
                [c for q in batch for c in q.cameras],
            )
        finally:
            busy_since.value = 0.0
        masks = list(masks)
        if len(masks) != len(rgbs):
            raise ValueError(f"{name} returned {len(masks)} masks for {len(rgbs)} images")
        # Checked here, not only in the worker: only a bool array is sure to cross the connection.
        masks = [
            check_mask(m, np.shape(r)[:2], f"mask {v} returned by {name}")
            for v, (m, r) in enumerate(zip(masks, rgbs, strict=True))
        ]
    except Exception as error:
        if len(batch) > 1:
            for request in batch:
                _answer(model, [request], busy_since)
            return
        try:
            pickled = pickle.dumps(error)
        except Exception:
            pickled = None
        _reply(batch[0], ("error", batch[0].request_id, pickled, describe(error), format_traceback()))
        return
    start = 0
    for request in batch:
        _reply(request, ("ok", request.request_id, masks[start : start + len(request.rgbs)]))
        start += len(request.rgbs)


def _reply(request: _Request, message: tuple) -> None:
    try:
        request.connection.send(message)
    except OSError:  # its worker is gone (killed by the supervisor, say)
        pass
    except Exception as error:  # a reply that does not pickle: the request's own error, not the server's end
        with contextlib.suppress(OSError):
            request.connection.send(
                ("error", request.request_id, None, f"its reply cannot be sent: {describe(error)}", format_traceback())
            )


# -- the supervisor's side --------------------------------------------------------------------


class GrounderServer:
    """A spawned process serving grounder ``grounder`` (``load_grounder(grounder, **load_kwargs)``)."""

    def __init__(
        self,
        grounder: str,
        load_kwargs: Mapping[str, Any] | None = None,
        batch_size: int = DEFAULT_BATCH_SIZE,
        max_wait_s: float = DEFAULT_MAX_WAIT_S,
        threads: int = 1,
        timeout_s: float = 300.0,
    ) -> None:
        self._context = multiprocessing.get_context("spawn")  # no GL or CUDA state inherited
        self._folder = tempfile.mkdtemp(prefix="hifics-grounder-")
        self._args = (grounder, dict(load_kwargs or {}), os.path.join(self._folder, "socket"), os.urandom(32))
        self._args += (batch_size, max_wait_s, threads)
        self.handle = ServerHandle(grounder, self._args[2], self._args[3], timeout_s)
        self.uses_target_mask = False
        self._process = self._ready = None
        # The start of the predict_batch call in progress (time.monotonic, 0.0: none), set by the process.
        self._busy_since = self._context.Value("d", 0.0, lock=False)

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def start(self, load_timeout_s: float | None = None) -> None:
        """Start the process and wait until it has loaded the grounder.

        Raises:
            RuntimeError: loading failed, or the process died while loading.
            TimeoutError: loading took over ``load_timeout_s``.
        """
        self._spawn(None)
        if not self._ready.poll(load_timeout_s):
            raise TimeoutError(f"loading took over {load_timeout_s:g} s")
        try:
            status = self._ready.recv()
        except EOFError:
            self._process.join(timeout=5)
            raise RuntimeError(f"the server process died while loading (exit code {self._process.exitcode})") from None
        if status[0] == "failed":
            raise RuntimeError(status[1])
        self.handle = dataclasses.replace(self.handle, class_name=status[1])
        self.uses_target_mask = status[2]

    def restart_if_down(self) -> str | None:
        """Start a new process if the old one died, or kill and replace it if its ``predict_batch`` call has
        run past the request deadline (it hangs: every later request would time out behind it).

        Returns:
            What happened to the old process, as a message ends ("died (exit code -9)"), or None when it
            is alive and within its deadline.
        """
        if self._process.is_alive():
            started = self._busy_since.value
            if not (started and time.monotonic() - started > self.handle.timeout_s):
                return None
            self._process.kill()
            self._process.join(timeout=10)
            previous = (HUNG, self.handle.timeout_s)
        else:
            previous = (DIED, self._process.exitcode)
        self._busy_since.value = 0.0
        self._spawn(previous)
        return went_message(previous)

    def stop(self) -> None:
        if self._process is not None and self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=10)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(timeout=10)
        if self._ready is not None:
            self._ready.close()
        shutil.rmtree(self._folder, ignore_errors=True)

    def _spawn(self, previous: tuple[str, float] | None) -> None:
        if self._ready is not None:
            self._ready.close()
        self._ready, writer = self._context.Pipe(duplex=False)
        self._process = self._context.Process(
            target=_serve,
            args=(*self._args, previous, self._busy_since, writer),
            name=f"grounder server {self._args[0]}",
            daemon=True,
        )
        self._process.start()
        writer.close()  # so that the process dying shows here as EOF


def _watch(servers: Mapping[str, GrounderServer], stopping: threading.Event) -> None:
    while not stopping.wait(WATCH_INTERVAL_S):
        for name, server in servers.items():
            try:
                went = server.restart_if_down()
                news = None if went is None else f"{went}; restarted it"
            except Exception as error:  # tried again at the next tick
                news = f"could not be restarted: {describe(error)}"
            if news is not None:
                print(printable(f"hifics-bench: grounder server for {name!r} {news}"), file=sys.stderr)


@contextlib.contextmanager
def grounder_servers(
    grounders: Sequence[str],
    load_kwargs: Mapping[str, Mapping[str, Any]],
    batch_size: int = DEFAULT_BATCH_SIZE,
    max_wait_s: float = DEFAULT_MAX_WAIT_S,
    threads: int = 1,
    timeout_s: float = 300.0,
) -> Iterator[dict[str, ServerHandle]]:
    """Serve each of ``grounders`` from its own process while the block runs; yields their handles.

    A grounder with ``uses_target_mask`` (the oracle: privileged per-episode data, no model) is not
    served and has no handle. ``timeout_s`` bounds loading each one and every request. Servers that
    die, or hang in a call past ``timeout_s``, are restarted; all are stopped when the block ends, however
    it ends.

    Raises:
        BenchError: a server could not load its grounder.
    """
    servers: dict[str, GrounderServer] = {}
    stopping = threading.Event()
    watchdog = threading.Thread(target=_watch, args=(servers, stopping), name="grounder servers", daemon=True)
    try:
        for name in grounders:
            server = servers[name] = GrounderServer(
                name, load_kwargs.get(name), batch_size, max_wait_s, threads, timeout_s
            )
            try:
                server.start(timeout_s)
            except Exception as error:
                raise BenchError(f"grounder server for {name!r} could not start: {describe(error)}") from error
            if server.uses_target_mask:
                del servers[name]
                server.stop()
        if servers:
            watchdog.start()
        yield {name: server.handle for name, server in servers.items()}
    finally:
        stopping.set()
        if watchdog.is_alive():
            watchdog.join()
        for server in servers.values():
            server.stop()
