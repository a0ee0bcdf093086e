"""Every registered grounder, and a general hybrid, runs an episode through ``hifics-bench`` in one run: the
zoo on tiny random-weight models (tests/zoo_models.py), ``hifics`` on the shipped checkpoint, the rest as
registered. A grounder registered later fails here until it is given its arguments below."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from grounding import available_grounders
from grounding.hifics import DEFAULT_CHECKPOINT
from hifics_sim.bench.worker import grounder_load_kwargs

HYBRID = "hybrid:grounded-sam+hifics-sim"


def _registered_in_a_fresh_process() -> list[str]:
    """The grounders a new hifics-bench knows: other tests register names of their own in this process,
    which the run's worker processes never see."""
    code = "from grounding import available_grounders; print(' '.join(available_grounders()))"
    names = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert set(names) <= set(available_grounders())
    return names


def test_the_device_goes_only_to_factories_that_name_one():
    assert grounder_load_kwargs("proposals", (), "cuda") == {}  # ObjectProposer's **overrides are config fields
    assert grounder_load_kwargs("oracle", (), "cuda") == {}
    assert grounder_load_kwargs("clipseg", (), "cuda") == {"device": "cuda"}
    assert grounder_load_kwargs("hybrid:proposals+hifics-sim", (), "cpu") == {"device": "cpu"}
    set_by_hand = (("hifics-sim", "device", '"cpu"'),)
    assert grounder_load_kwargs("hifics-sim", set_by_hand, "cuda") == {"device": "cpu"}


def test_a_hybrid_passes_the_device_only_to_the_part_that_takes_one():
    from grounding import load_grounder

    hybrid = load_grounder("hybrid:proposals+hifics-sim", device="cpu")  # proposals refused it before
    assert type(hybrid.proposals).__name__ == "ObjectProposer"


# slow: 11 grounders, each loaded in the run and in its worker: ~50 s on 2 cores (CI's slow set runs it)
@pytest.mark.slow
def test_every_registered_grounder_runs_an_episode_in_one_bench_run(
    dino_dir, owl_dir, sam_dir, clipseg_dir, florence2_dir, tmp_path
):
    pytest.importorskip("transformers", reason="the zoo grounders need transformers: pip install -e '.[zoo]'")
    from hifics_sim.bench.cli import main

    arguments = {
        "hifics": {"checkpoint": str(DEFAULT_CHECKPOINT)},
        "grounded-sam": {"detector": dino_dir, "segmenter": sam_dir},
        "owlv2-sam": {"detector": owl_dir, "segmenter": sam_dir},
        "clipseg": {"checkpoint": clipseg_dir},
        "florence2": {"checkpoint": florence2_dir, "max_new_tokens": 32, "num_beams": 1},
        HYBRID: {"proposals_kwargs": {"detector": dino_dir, "segmenter": sam_dir}},
    }
    names = [*_registered_in_a_fresh_process(), HYBRID]
    assert set(arguments) <= set(names)
    out = tmp_path / "run"
    argv = ["--grounder", *names, "--device", "cpu", "--grounder-arg"]
    argv += [f"{name}:{key}={json.dumps(value)}" for name, kwargs in arguments.items() for key, value in kwargs.items()]
    argv += ["--objects", "seen", "--levels", "1", "--categories", "fruit", "--episodes-per-cell", "1"]
    argv += ["--image-size", "160", "120", "--workers", "1", "--no-progress", "--protocol", "quick", "--out", str(out)]
    assert main(argv) in (0, 1)  # random weights may fail to ground (exit 1), never to run

    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(r["grounder"] for r in records) == sorted(names)  # one episode each
    assert all(r["error"] is None for r in records), {r["grounder"]: r["error"] for r in records if r["error"]}
    config = json.loads((out / "config.json").read_text())
    assert config["device"] == "cpu" and ["grounded-sam", "detector", json.dumps(dino_dir)] in config["grounder_args"]
