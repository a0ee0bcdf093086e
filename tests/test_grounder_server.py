"""The grounder server: requests from several clients batched into one predict_batch call, a server
killed mid-request restarted with a clear error, and a benchmark run that gives the same records with it."""

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from grounding.base import BaseGrounder
from hifics_sim.bench import BenchConfig, Execution, read_results, run_benchmark
from hifics_sim.bench import runner as runner_module
from hifics_sim.bench.cli import build_parser
from hifics_sim.bench.served_grounder import GrounderServerError, ServedGrounder
from hifics_sim.bench.server import GrounderServer, grounder_servers

SMALL = (160, 120)
MARKER_ENV = "HIFICS_TEST_SERVER_DIR"
RECORDER = "test_grounder_server:BatchRecordingGrounder"


class BatchRecordingGrounder(BaseGrounder):
    """Masks the pixels whose red value is above the query's length; each predict_batch call appends its
    queries to batches-PID.jsonl. Query "hang" makes it write its pid to 'hanging' and sleep;
    "raise" makes it raise; "junk" makes it return masks that cannot cross a connection."""

    def predict(self, rgb, query, depth=None, camera=None):
        if query == "raise":
            raise KeyError("a query this grounder refuses")
        if query == "junk":
            return np.array([(lambda: None) for _ in range(rgb.shape[0] * rgb.shape[1])]).reshape(rgb.shape[:2])
        return rgb[..., 0] > len(query)

    def predict_batch(self, rgbs, queries, depths=None, cameras=None):
        folder = Path(os.environ[MARKER_ENV])
        with (folder / f"batches-{os.getpid()}.jsonl").open("a") as log:
            log.write(json.dumps(list(queries)) + "\n")
        if "hang" in queries:
            (folder / "hanging").write_text(str(os.getpid()))
            time.sleep(60)
        time.sleep(0.05)  # long enough for the other client's request to queue behind this batch
        return super().predict_batch(rgbs, queries, depths, cameras)


def batches(folder: Path, pid: int) -> list[list[str]]:
    return [json.loads(line) for line in (folder / f"batches-{pid}.jsonl").read_text().splitlines()]


def images(seed: int, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (12, 16, 3), dtype=np.uint8) for _ in range(count)]


@pytest.fixture
def markers(tmp_path, monkeypatch):
    monkeypatch.setenv(MARKER_ENV, str(tmp_path))  # before the server spawns: it copies the environment
    return tmp_path


def test_concurrent_requests_are_batched_and_each_gets_its_own_masks(markers):
    server = GrounderServer(RECORDER, batch_size=4, max_wait_s=0.2, timeout_s=30)
    server.start(60)
    local = BatchRecordingGrounder()
    replies, failures = {}, []
    try:
        assert server.handle.class_name == "BatchRecordingGrounder" and not server.uses_target_mask

        def client(views: int) -> None:
            # One image a request from one client, three from the other: batches must keep to 4 images.
            grounder = ServedGrounder(server.handle)
            try:
                for round_ in range(6):
                    rgbs = images(10 * views + round_, views)
                    queries = [f"{'q' * (round_ + 1)} {views}"] * views
                    replies[views, round_] = (grounder.predict_batch(rgbs, queries), local.predict_batch(rgbs, queries))
            except Exception as error:
                failures.append(error)

        threads = [threading.Thread(target=client, args=(views,)) for views in (1, 3)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(60)
        assert not failures and len(replies) == 12
        for served, expected in replies.values():
            assert len(served) == len(expected)
            assert all(np.array_equal(s, e) for s, e in zip(served, expected, strict=True))
        log = batches(markers, server.pid)
        assert sum(map(len, log)) == 6 * 1 + 6 * 3  # every image predicted once
        assert max(map(len, log)) <= 4
        assert any(len({query.split()[1] for query in batch}) == 2 for batch in log)  # both clients in one call

        # A batch that raises is retried request by request: the error reaches only the one that caused it.
        grounder, other, results = ServedGrounder(server.handle), ServedGrounder(server.handle), []
        for client in (grounder, other):  # both connected, so the first request waits for the second
            client.predict(images(0, 1)[0], "warm")
        thread = threading.Thread(target=lambda: results.append(other.predict(images(1, 1)[0], "ok")))
        thread.start()
        with pytest.raises(KeyError, match="a query this grounder refuses"):
            grounder.predict(images(2, 1)[0], "raise")
        thread.join(30)
        assert np.array_equal(results[0], local.predict(images(1, 1)[0], "ok"))
        assert sorted(batches(markers, server.pid)[-3]) == ["ok", "raise"]  # then each alone
    finally:
        server.stop()


def test_a_killed_server_fails_the_request_in_flight_and_is_restarted(markers):
    with grounder_servers([RECORDER, "oracle"], {}, max_wait_s=0.0, timeout_s=30) as served:
        assert set(served) == {RECORDER}  # the oracle needs each episode's target mask: it stays in the workers
        grounder, rgb = ServedGrounder(served[RECORDER]), images(3, 1)[0]
        assert np.array_equal(grounder.predict(rgb, "fine"), rgb[..., 0] > 4)
        errors = []

        def hang() -> None:
            try:
                grounder.predict(rgb, "hang")
            except Exception as error:
                errors.append(error)

        thread = threading.Thread(target=hang)
        thread.start()
        deadline = time.monotonic() + 30
        while not (markers / "hanging").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(int((markers / "hanging").read_text()), signal.SIGKILL)
        thread.join(60)
        [error] = errors
        assert isinstance(error, GrounderServerError)
        assert str(error) == (
            f"grounder server for {RECORDER!r} died (exit code -9); its episode failed; the server was restarted"
        )
        assert np.array_equal(grounder.predict(rgb, "after"), rgb[..., 0] > 5)  # the new server answers


def wait_for(path: Path, limit_s: float = 30.0) -> None:
    deadline = time.monotonic() + limit_s
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.02)


def test_a_hung_server_is_killed_and_restarted_and_requests_queued_behind_it_go_through(markers):
    # A 5 s deadline: short for a test, long enough for a restarted server to load on a busy machine.
    server = GrounderServer(RECORDER, max_wait_s=0.0, timeout_s=5.0)
    server.start(120)
    try:
        hung, queued, rgb = ServedGrounder(server.handle), ServedGrounder(server.handle), images(4, 1)[0]
        hung.predict(rgb, "warm")
        queued.predict(rgb, "warm")
        errors, answers = [], []

        def ask(grounder, query):
            try:
                answers.append(grounder.predict(rgb, query))
            except Exception as error:
                errors.append(error)

        threads = [threading.Thread(target=ask, args=(hung, "hang"))]
        threads[0].start()
        wait_for(markers / "hanging")
        old_pid = int((markers / "hanging").read_text())
        time.sleep(0.5)  # the next request waits behind the call that hangs
        threads.append(threading.Thread(target=ask, args=(queued, "queued")))
        threads[1].start()
        went, deadline = None, time.monotonic() + 60
        while went is None and time.monotonic() < deadline:  # the watchdog's round (grounder_servers runs it)
            went = server.restart_if_down()
            time.sleep(0.05)
        assert went == "missed its 5 s deadline (predict_batch hung) and was killed"
        for thread in threads:
            thread.join(60)
        assert len(errors) == 1, errors
        assert isinstance(errors[0], TimeoutError) and "gave no answer in 5 s" in str(errors[0])
        [mask] = answers  # sent again to the new server, within its own deadline
        assert np.array_equal(mask, rgb[..., 0] > len("queued"))
        assert queued_pid(markers) != old_pid
        assert np.array_equal(hung.predict(rgb, "after"), rgb[..., 0] > 5)  # every later request is answered
    finally:
        server.stop()


def queued_pid(folder: Path) -> int:
    [log] = [path for path in folder.glob("batches-*.jsonl") if "queued" in path.read_text()]
    return int(log.stem.split("-")[1])


def test_masks_that_cannot_be_sent_are_the_grounders_error_not_the_servers_end(markers):
    server = GrounderServer(RECORDER, max_wait_s=0.0, timeout_s=30)
    server.start(60)
    try:
        grounder, rgb = ServedGrounder(server.handle), images(5, 1)[0]
        with pytest.raises(ValueError, match=r"mask 0 returned by BatchRecordingGrounder.predict_batch .*dtype object"):
            grounder.predict(rgb, "junk")
        assert server.restart_if_down() is None  # alive and idle: nothing to restart
        assert np.array_equal(grounder.predict(rgb, "fine"), rgb[..., 0] > 4)
    finally:
        server.stop()


def test_execution_and_command_line_options():
    assert Execution().grounder_server is None and Execution().batch_size == 16 and Execution().max_wait_ms == 5
    with pytest.raises(ValueError, match="local backend only"):
        Execution(backend="ray", grounder_server=True)
    with pytest.raises(ValueError, match="batch_size"):
        Execution(batch_size=0)
    args = build_parser().parse_args(["--grounder-server", "on", "--batch-size", "4"])
    assert (args.grounder_server, args.batch_size) == ("on", 4)
    assert build_parser().parse_args([]).grounder_server == "auto"


def test_a_run_with_the_grounder_server_gives_the_same_records(tmp_path, monkeypatch):
    served = []

    def spy(names, *args, **kwargs):
        served.append(tuple(names))
        return grounder_servers(names, *args, **kwargs)

    monkeypatch.setattr(runner_module, "grounder_servers", spy)
    config = BenchConfig(
        grounders=("hifics-sim",),
        objects=("seen",),
        levels=(1,),
        categories=("fruit",),
        episodes_per_cell=2,
        image_size=SMALL,
    )
    records = {}
    for on in (True, False):
        run_benchmark(config, tmp_path / str(on), Execution(workers=2, grounder_server=on), progress=False)
        records[on] = sorted(
            (
                {k: v for k, v in r.items() if k != "timings"}
                for r in read_results(tmp_path / str(on) / "results.jsonl")
            ),
            key=lambda r: r["index"],
        )
    assert served == [("hifics-sim",), ()]
    assert len(records[True]) == 2 and all(r["error"] is None for r in records[True])
    assert records[True] == records[False]
