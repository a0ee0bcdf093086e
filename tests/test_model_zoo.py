"""Other people's models in the benchmark: views in one call, grounder arguments and the device from the
command line (recorded, pinned on --resume), the general hybrid, and ``hifics-sim models``."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from grounding import load_grounder
from grounding.base import Grounder
from hifics_sim.agent import RGSAgent
from hifics_sim.bench.cli import main as bench_main
from hifics_sim.cli import main as sim_main
from hifics_sim.env import HiFiCSGraspEnv

MARKER_ENV = "HIFICS_TEST_ZOO_DIR"


class CountingGrounder(Grounder):
    """Empty masks; counts its calls and the images each call held."""

    def __init__(self) -> None:
        self.batches: list[int] = []
        self.singles = 0

    def predict(self, rgb, query, depth=None, camera=None):
        self.singles += 1
        return np.zeros(rgb.shape[:2], bool)

    def predict_batch(self, rgbs, queries, depths=None, cameras=None):
        self.batches.append(len(rgbs))
        assert len(set(queries)) == 1 and all(c["intrinsics"].shape == (3, 3) for c in cameras)
        return [np.zeros(rgb.shape[:2], bool) for rgb in rgbs]


class KwargsGrounder(Grounder):
    """Writes the keyword arguments it was built with to a file, then answers with empty masks."""

    def __init__(self, fill: bool = False, device: str = "cpu") -> None:
        (Path(os.environ[MARKER_ENV]) / f"kwargs-{os.getpid()}.json").write_text(
            json.dumps({"fill": fill, "device": device})
        )

    def predict(self, rgb, query, depth=None, camera=None):
        return np.zeros(rgb.shape[:2], bool)


def test_the_five_views_of_a_round_go_to_the_grounder_in_one_call():
    env = HiFiCSGraspEnv(level=1, views=5, image_size=(160, 120))
    try:
        grounder = CountingGrounder()
        agent = RGSAgent(grounder)
        obs, info = env.reset(seed=3)
        rounds, done = 0, False
        while not done:
            rounds += obs["phase"] == 0
            obs, _, done, _, info = env.step(agent.act(obs, info))
    finally:
        env.close()
    assert rounds >= 1 and grounder.batches == [5] * rounds  # one call per round, all five views in it
    assert grounder.singles == 0


def test_the_oracle_gets_every_views_target_mask_in_its_one_call():
    env = HiFiCSGraspEnv(level=1, views=5, image_size=(160, 120))
    try:
        obs, info = env.reset(seed=3)
        action = RGSAgent(load_grounder("oracle")).act(obs, info)
        assert np.array_equal(action["mask"].astype(bool), np.asarray(info["target_mask"], bool))
    finally:
        env.close()


def test_the_general_hybrid_is_named_by_its_two_parts():
    from grounding.hybrid import HybridGrounder
    from grounding.proposals import ObjectProposer

    hybrid = load_grounder("hybrid:proposals+hifics-sim", top_k=2)
    assert isinstance(hybrid, HybridGrounder) and isinstance(hybrid.proposals, ObjectProposer)
    assert hybrid.top_k == 2 and type(hybrid.grounder).__name__ == "HiFiCSGrounder"
    with pytest.raises(ValueError, match=r"'hybrid:DETECTOR\+GROUNDER'"):
        load_grounder("hybrid:grounded-sam")


def test_grounder_args_and_the_device_reach_the_grounder_and_are_pinned(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(MARKER_ENV, str(tmp_path))
    name = "test_model_zoo:KwargsGrounder"
    out = tmp_path / "run"
    argv = ["--grounder", name, "--grounder-arg", f"{name}:fill=true", "--device", "cpu", "--out", str(out)]
    argv += ["--objects", "seen", "--levels", "1", "--categories", "fruit", "--episodes-per-cell", "1"]
    argv += ["--image-size", "160", "120", "--workers", "1", "--no-progress", "--protocol", "quick"]
    bench_main(argv)
    seen = [json.loads(p.read_text()) for p in tmp_path.glob("kwargs-*.json")]
    assert len(seen) == 2 and all(kwargs == {"fill": True, "device": "cpu"} for kwargs in seen)  # main + worker
    config = json.loads((out / "config.json").read_text())
    assert config["grounder_args"] == [[name, "fill", "true"]] and config["device"] == "cpu"

    with pytest.raises(SystemExit) as exit_info:
        bench_main(["--resume", "--out", str(out), "--no-progress", "--grounder-arg", f"{name}:fill=false"])
    assert exit_info.value.code == 2 and "grounder_args" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_main([*argv[:2], "--grounder-arg", "other:fill=true", "--out", str(tmp_path / "b")])
    assert "--grounder-arg names ['other'], not among --grounder" in capsys.readouterr().err


def test_models_lists_every_grounder_with_its_checkpoints_and_size(capsys):
    from grounding import available_grounders

    assert sim_main(["models"]) == 0
    table = capsys.readouterr().out
    rows = {line.split("|")[1].strip(): line for line in table.splitlines()[2:]}
    assert set(rows) == set(available_grounders())
    assert "hifics-sim.safetensors (here)" in rows["hifics-sim"] and "9.59 M" in rows["hifics-sim"]
    assert "detector=IDEA-Research/grounding-dino-tiny" in rows["grounded-sam"] and "[zoo]" in rows["grounded-sam"]
    assert "Apache-2.0" in rows["grounded-sam"] and "GB" in rows["grounded-sam"]
