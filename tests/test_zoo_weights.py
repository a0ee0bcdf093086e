"""Where the zoo's weights come from, and what a load says when they are not there: a checkpoint that looks
like a path is refused as a path (never "hf download /tmp/..."); a hub id is read from the Hugging Face cache
without a request; an uncached one with no reachable hub fails at once, in one line, without the hub's ~30 s
of retries; ``benchmarks/perf/perf.py`` skips a zoo grounder whose weights are not cached."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from grounding import load_grounder
from grounding.zoo import hf

transformers = pytest.importorskip(
    "transformers", reason="the zoo grounders need transformers: pip install -e '.[zoo]'"
)
import huggingface_hub.constants  # noqa: E402  (a dependency of transformers)

from grounding.zoo.clipseg import CLIPSeg  # noqa: E402
from grounding.zoo.florence2 import Florence2  # noqa: E402
from grounding.zoo.grounded_sam import GroundedSAM  # noqa: E402
from grounding.zoo.owlv2_sam import OWLv2SAM  # noqa: E402

UNREACHABLE = "http://127.0.0.1:9"  # the discard port: nothing listens, a connection is refused at once
SLOTS = [
    (GroundedSAM, "grounded-sam", "detector"),
    (GroundedSAM, "grounded-sam", "segmenter"),
    (OWLv2SAM, "owlv2-sam", "detector"),
    (OWLv2SAM, "owlv2-sam", "segmenter"),
    (CLIPSeg, "clipseg", "checkpoint"),
    (Florence2, "florence2", "checkpoint"),
]


@pytest.fixture
def folders(dino_dir, owl_dir, sam_dir, clipseg_dir, florence2_dir):
    """Good checkpoints for every slot of each zoo grounder, by grounder name."""
    return {
        "grounded-sam": {"detector": dino_dir, "segmenter": sam_dir},
        "owlv2-sam": {"detector": owl_dir, "segmenter": sam_dir},
        "clipseg": {"checkpoint": clipseg_dir},
        "florence2": {"checkpoint": florence2_dir, "max_new_tokens": 8, "num_beams": 1},
    }


@pytest.fixture
def no_hub(tmp_path, monkeypatch):
    """No network and no HF_HUB_OFFLINE: the hub endpoint refuses connections; an empty cache."""
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.delenv("TRANSFORMERS_OFFLINE", raising=False)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)  # read once, at import
    monkeypatch.setenv("HF_ENDPOINT", UNREACHABLE)
    monkeypatch.setattr(huggingface_hub.constants, "ENDPOINT", UNREACHABLE)
    cache = tmp_path / "hub"
    cache.mkdir()
    monkeypatch.setenv("HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(cache))
    hf._probe.cache_clear()
    yield cache
    hf._probe.cache_clear()


def _cache(cache: Path, repo_id: str, folder: str) -> Path:
    """``folder`` as the cached snapshot of ``repo_id``'s main revision, laid out as ``hf download`` does."""
    repo = cache / ("models--" + repo_id.replace("/", "--"))
    commit = "0123456789abcdef0123456789abcdef01234567"
    shutil.copytree(folder, repo / "snapshots" / commit)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(commit)
    return repo / "snapshots" / commit


@pytest.mark.parametrize(("cls", "name", "slot"), SLOTS)
@pytest.mark.parametrize("kind", ["missing", "file", "dot-relative", "home", "bare-file"])
def test_a_local_path_that_is_no_folder_is_said_to_be_so(cls, name, slot, kind, folders, tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "weights.bin").write_bytes(b"not a model")
    path, problem = {
        "missing": (str(tmp_path / "nope"), "does not exist"),
        "file": (str(tmp_path / "weights.bin"), "is a file, not a folder"),
        "dot-relative": ("./nope", "does not exist"),
        "home": ("~/nope", "does not exist"),
        "bare-file": ("weights.bin", "is a file, not a folder"),  # no ./, but on disk: a path
    }[kind]
    with pytest.raises(hf.WeightsUnavailableError) as caught:
        cls(**folders[name] | {slot: path}, device="cpu")
    message = str(caught.value)
    assert message == (
        f"grounder '{name}': {slot} '{path}' {problem}; give a folder written by save_pretrained "
        "(model and processor) or a hub id"
    )
    assert "hf download" not in message


def test_hifics_bench_says_a_missing_checkpoint_folder_does_not_exist(tmp_path, capsys):
    from hifics_sim.bench.cli import main

    missing = tmp_path / "nope"
    with pytest.raises(SystemExit) as exit_info:
        main(["--grounder", "clipseg", "--grounder-arg", f"clipseg:checkpoint={missing}", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert exit_info.value.code == 2 and "\n" not in err and "hf download" not in err
    assert err.endswith(
        f"checkpoint '{missing}' does not exist; give a folder written by save_pretrained (model and processor) or a hub id"
    )


@pytest.mark.parametrize("grounder", ["hifics-sim", "hifics"])
def test_a_hifics_checkpoint_path_is_said_to_be_a_folder_or_missing(grounder, tmp_path):
    with pytest.raises(FileNotFoundError) as caught:
        load_grounder(grounder, checkpoint=str(tmp_path))
    assert str(caught.value) == f"HiFiCS checkpoint '{tmp_path}' is a folder, not a .safetensors file"
    with pytest.raises(FileNotFoundError) as caught:
        load_grounder(grounder, checkpoint=str(tmp_path / "model.safetensors"))
    assert str(caught.value) == f"HiFiCS checkpoint '{tmp_path / 'model.safetensors'}' does not exist"


@pytest.mark.parametrize(("cls", "slot"), [(CLIPSeg, "checkpoint"), (GroundedSAM, "detector")])
def test_an_uncached_hub_id_with_no_hub_fails_at_once_in_one_line(cls, slot, no_hub, capfd):
    # the model classes load lazily (seconds): outside the time measured
    for attribute in ("CLIPSegForImageSegmentation", "CLIPSegProcessor", "AutoProcessor"):
        getattr(transformers, attribute)
    missing = "hifics-sim-tests/not-cached"
    start = time.perf_counter()
    with pytest.raises(hf.WeightsUnavailableError) as caught:
        cls(**{slot: missing}, device="cpu")
    elapsed = time.perf_counter() - start
    message = str(caught.value)
    assert elapsed < 3.0, f"the failing load took {elapsed:.1f} s"
    assert "\n" not in message and f"{slot} '{missing}' is not in the Hugging Face cache ({no_hub})" in message
    assert UNREACHABLE in message and f"hf download {missing}" in message
    assert "Retrying" not in capfd.readouterr().err  # the hub was asked once, by the probe, without retries


def test_a_cached_hub_id_loads_from_its_snapshot_without_the_hub(clipseg_dir, no_hub, capfd):
    snapshot = _cache(no_hub, "hifics-sim-tests/clipseg", clipseg_dir)
    assert hf.cached_snapshot("hifics-sim-tests/clipseg") == str(snapshot)
    start = time.perf_counter()
    grounder = CLIPSeg(checkpoint="hifics-sim-tests/clipseg", device="cpu")
    elapsed = time.perf_counter() - start
    assert elapsed < 10.0, f"loading from the cache took {elapsed:.1f} s"
    assert "Retrying" not in capfd.readouterr().err
    assert grounder.predict(np.zeros((48, 64, 3), np.uint8), "the red apple").shape == (48, 64)


def test_a_partly_cached_hub_id_with_no_hub_says_so(clipseg_dir, no_hub):
    snapshot = _cache(no_hub, "hifics-sim-tests/clipseg", clipseg_dir)
    (snapshot / "model.safetensors").unlink()  # as after `hf download ID config.json`
    with pytest.raises(hf.WeightsUnavailableError, match="is only partly in the Hugging Face cache"):
        CLIPSeg(checkpoint="hifics-sim-tests/clipseg", device="cpu")


def test_uncached_checkpoints_name_the_zoo_weights_missing_here(clipseg_dir, no_hub):
    from grounding.models import uncached_checkpoints

    assert uncached_checkpoints("clipseg") == ("checkpoint CIDAS/clipseg-rd64-refined",)
    assert uncached_checkpoints("grounded-sam") == (
        "detector IDEA-Research/grounding-dino-tiny",
        "segmenter facebook/sam-vit-base",
    )
    assert uncached_checkpoints("hifics-sim") == uncached_checkpoints("hifics") == uncached_checkpoints("oracle") == ()
    _cache(no_hub, "CIDAS/clipseg-rd64-refined", clipseg_dir)
    assert uncached_checkpoints("clipseg") == ()


def test_perf_skips_the_zoo_grounders_whose_weights_are_not_cached(no_hub, capsys):
    from benchmarks.perf.perf import predict_times

    h, w = 48, 64
    obs = {"rgb": np.zeros((h, w, 3), np.uint8), "depth": np.ones((h, w), np.float32), "query": "the apple"}
    obs |= {"intrinsics": np.eye(3), "camera_pose": np.eye(4)}
    times = predict_times(obs, {"target_mask": np.zeros((h, w), bool)}, repeats=1, names=("oracle", "clipseg"))
    assert isinstance(times["oracle"], float) and times["clipseg"] == "skipped: weights not cached"
    assert capsys.readouterr().out.splitlines() == [
        "perf: skipping clipseg: not in the Hugging Face cache: checkpoint CIDAS/clipseg-rd64-refined (hf download ID)"
    ]
