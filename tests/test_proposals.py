"""Object proposals on rendered scenes, the clip-zeroshot scorer and the hybrid (GroundedSAM + HiFi-CS) rule."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import open_clip
import pytest
import torch
from safetensors.torch import save_file

import grounding
from grounding import clip_zeroshot
from grounding.base import Grounder
from grounding.clip_zeroshot import ClipZeroShotGrounder, noun_phrase, square_crop
from grounding.hifics import HiFiCS, HiFiCSGrounder, register_open_clip_config
from grounding.hybrid import HybridGrounder, best_overlap
from grounding.metrics import mask_iou
from grounding.proposals import ObjectProposer, ProposalConfig, fit_plane_ransac
from grounding.sim_clip import SIM_CLIP_ARCH, SIM_CLIP_CONFIG
from hifics_sim.world import TabletopWorld
from scenes import sample_scene
from scenes.language import FRAMES
from scenes.placement import yaw_quaternion

TINY_ARCH = "proposals-test-tiny"
TINY_CFG = {
    "embed_dim": 32,
    "vision_cfg": {"image_size": 64, "layers": 2, "width": 32, "patch_size": 16, "head_width": 16},
    "text_cfg": {"context_length": 16, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 2},
}
# Objects placed in contact: (variant, x, y); the boxes are flush along their long sides.
TOUCHING = {
    "boxes": [("container_blue_long", 0.45, 0.0), ("container_red", 0.45, 0.0761)],
    "cans": [("coke_can", 0.40, 0.0), ("pepsi_can", 0.40, 0.0665), ("sprite_can", 0.4576, 0.033)],
    "fruit": [("apple_red_large", 0.5, -0.1), ("orange", 0.5, -0.0267)],
}


def _frame_data(world, target=None):
    frame = world.render_wrist()
    camera = {"intrinsics": frame.intrinsics, "pose": frame.camera_pose}
    return {"rgb": frame.rgb, "depth": frame.depth, "camera": camera, "seg": frame.segmentation, "target": target}


@pytest.fixture(scope="module")
def frames():
    world = TabletopWorld()
    data = {}
    for seed in (3_000_000, 3_000_001):
        scene = sample_scene(3, seed, world=world)
        data[seed] = _frame_data(world, scene.target)
    by_variant = {asset.variant: asset for asset in world.assets}
    for name, items in TOUCHING.items():
        assets = [by_variant[variant] for variant, _, _ in items]
        xy = np.array([[x, y] for _, x, y in items])
        layout = world.settle_layout(assets, xy, np.array([yaw_quaternion(0.0)] * len(items)))
        assert layout.stable
        data[name] = _frame_data(world)
    return data


@pytest.fixture(scope="module")
def proposer():
    return ObjectProposer()


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def _objects(seg):
    return [int(o) for o in np.unique(seg) if o >= 0]


def _best_iou(masks, mask):
    return max((mask_iou(m, mask) for m in masks), default=0.0)


@pytest.mark.parametrize("use_camera", [True, False])
def test_every_object_of_level3_scenes_is_proposed(frames, proposer, use_camera):
    for seed in (3_000_000, 3_000_001):
        f = frames[seed]
        masks = proposer.propose(f["rgb"], f["depth"], f["camera"] if use_camera else None)
        objects = _objects(f["seg"])
        ious = [_best_iou(masks, f["seg"] == o) for o in objects]
        assert min(ious) >= 0.5, (seed, use_camera, np.round(ious, 2))
        assert np.mean(ious) >= 0.95
        assert _best_iou(masks, f["seg"] == f["target"]) >= 0.8
        # No proposal for the bare table, no flood of fragments.
        assert len(objects) <= len(masks) <= len(objects) + 4
        for mask in masks:
            assert mask.shape == f["depth"].shape and mask.dtype == np.bool_


@pytest.mark.parametrize("name", sorted(TOUCHING))
def test_touching_objects_are_split(frames, proposer, name):
    f = frames[name]
    masks = proposer.propose(f["rgb"], f["depth"], f["camera"])
    objects = _objects(f["seg"])
    assert len(objects) == len(TOUCHING[name])
    for obj in objects:
        assert _best_iou(masks, f["seg"] == obj) >= 0.5, (name, obj)
    # The unsplit component stays on offer, ranked after its parts.
    union = f["seg"] >= 0
    ranks = [i for i, m in enumerate(masks) if mask_iou(m, union) >= 0.9]
    assert ranks and ranks[0] >= len(objects)


def test_ranking_k_predict_and_determinism(frames, proposer):
    f = frames[3_000_000]
    masks, scores = proposer.propose_scored(f["rgb"], f["depth"], f["camera"])
    ranked = proposer.propose(f["rgb"], f["depth"], f["camera"])
    order = np.argsort(-np.asarray(scores), kind="stable")
    assert all(np.array_equal(ranked[i], masks[j]) for i, j in enumerate(order))
    top3 = proposer.propose(f["rgb"], f["depth"], f["camera"], k=3, query="ignored: class-agnostic")
    assert len(top3) == 3 and all(np.array_equal(a, b) for a, b in zip(top3, ranked[:3], strict=True))
    assert np.array_equal(proposer.predict(f["rgb"], "anything", f["depth"], f["camera"]), ranked[0])
    again = ObjectProposer().propose(f["rgb"], f["depth"], f["camera"])
    assert all(np.array_equal(a, b) for a, b in zip(again, ranked, strict=True))
    empty_table = np.full_like(f["depth"], float(f["depth"].max()))
    assert proposer.propose(f["rgb"], empty_table, f["camera"]) == []
    assert not proposer.predict(f["rgb"], "anything", empty_table, f["camera"]).any()


def test_bad_input_raises_value_errors(frames, proposer):
    f = frames[3_000_000]
    rgb, depth, camera = f["rgb"], f["depth"], f["camera"]
    with pytest.raises(ValueError, match="need depth"):
        proposer.propose(rgb)
    with pytest.raises(ValueError, match="depth must have the image's shape"):
        proposer.propose(rgb, depth[:-1], camera)
    with pytest.raises(ValueError, match="depth must be float32 or float64"):
        proposer.propose(rgb, (depth * 1000).astype(np.uint16), camera)
    with pytest.raises(ValueError, match="rgb must be uint8"):
        proposer.propose(rgb.astype(np.float32), depth, camera)
    with pytest.raises(ValueError, match="camera must map 'intrinsics' and 'pose'"):
        proposer.propose(rgb, depth, {"K": camera["intrinsics"]})
    with pytest.raises(ValueError, match="k must be a positive int"):
        proposer.propose(rgb, depth, camera, k=0)
    with pytest.raises(ValueError, match="ProposalConfig.cell must be > 0"):
        ProposalConfig(cell=0.0)
    with pytest.raises(ValueError, match="neck_ratios"):
        ObjectProposer(neck_ratios=(1.5,))
    with pytest.raises(ValueError, match=r"unknown ProposalConfig fields \['cells'\]"):
        ObjectProposer(cells=0.01)


def test_ransac_finds_the_dominant_plane():
    rng = np.random.default_rng(4)
    normal = np.array([0.1, -0.2, 1.0]) / np.linalg.norm([0.1, -0.2, 1.0])
    basis = np.linalg.svd(normal[None])[2][1:]
    plane = rng.uniform(-0.3, 0.3, (3000, 2)) @ basis + 0.5 * normal
    clutter = rng.uniform(-0.3, 0.3, (1000, 3))
    found, offset = fit_plane_ransac(np.vstack([plane, clutter]), 200, 0.003, rng)
    assert abs(abs(found @ normal) - 1) < 1e-6 and abs(abs(offset) - 0.5) < 1e-4


def test_registry_and_import_stay_light():
    assert {"proposals", "clip-zeroshot", "hybrid"} <= set(grounding.available_grounders())
    assert isinstance(grounding.load_grounder("proposals", min_pixels=100), ObjectProposer)
    code = "import sys, grounding.proposals, grounding.hybrid; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=str(Path(__file__).parents[1]))


def _tiny_clip(seed: int = 0):
    register_open_clip_config(TINY_ARCH, TINY_CFG)
    torch.manual_seed(seed)
    return open_clip.create_model(TINY_ARCH).eval(), open_clip.get_tokenizer(TINY_ARCH)


@pytest.mark.parametrize("input_mode", ["isolate", "crop"])
def test_clip_zeroshot_scores_and_ranks_proposals(frames, input_mode):
    f = frames[3_000_000]
    model, tokenizer = _tiny_clip()
    grounder = ClipZeroShotGrounder(model, tokenizer, input_mode=input_mode, proposals="proposals")
    query = "Please grab the red apple."
    masks = ObjectProposer().propose(f["rgb"], f["depth"], f["camera"])
    scores = grounder.score(f["rgb"], masks, query)
    with torch.inference_mode():  # the same cosine similarity, computed by hand for one proposal
        image = grounder._images(f["rgb"], masks[:1])
        expected = torch.nn.functional.cosine_similarity(
            model.encode_image(image), model.encode_text(tokenizer(["a photo of the red apple"])), dim=-1
        )
    assert scores.shape == (len(masks),) and np.all(np.abs(scores) <= 1 + 1e-5)
    assert scores[0] == pytest.approx(float(expected[0]), abs=1e-5)
    ranked = grounder.propose(f["rgb"], f["depth"], f["camera"], query=query)
    order = np.argsort(-scores, kind="stable")
    assert all(np.array_equal(ranked[i], masks[j]) for i, j in enumerate(order))
    assert np.array_equal(grounder.predict(f["rgb"], query, f["depth"], f["camera"]), ranked[0])
    assert len(grounder.propose(f["rgb"], f["depth"], f["camera"], k=2, query=query)) == 2
    unranked = grounder.propose(f["rgb"], f["depth"], f["camera"])  # no query: the source's order
    assert all(np.array_equal(a, b) for a, b in zip(unranked, masks, strict=True))


def test_clip_zeroshot_inputs():
    rgb = np.full((48, 64, 3), 100, np.uint8)  # the median colour, used for padding
    rgb[30:, :20] = 90
    mask = np.zeros((48, 64), bool)
    mask[40:48, 0:4] = True  # at the corner: the square crop leaves the frame on the left
    rgb[mask] = (250, 0, 0)
    crop = square_crop(rgb, mask, 32)
    assert crop.shape == (32, 32, 3) and 0.25 < (crop[..., 0] > 200).mean() < 0.4
    assert tuple(crop[16, 0]) == (100, 100, 100) and tuple(crop[0, -1]) == (90, 90, 90)
    # The request-then-noun-phrase frames; frames that say more after it ("... for me.") keep that.
    for template in (f for f in FRAMES["seen"] if f.rstrip(".?!").endswith("the {}") and f.count("the") == 1):
        assert noun_phrase(template.format("small red apple on the left")) == "small red apple on the left"
    assert noun_phrase("red apple") == "red apple"
    with pytest.raises(ValueError, match="query must be a non-empty string"):
        noun_phrase("  ")


def test_clip_zeroshot_loading(tmp_path, monkeypatch):
    monkeypatch.setattr(clip_zeroshot, "DEFAULT_CHECKPOINT", tmp_path / "missing" / "clip.safetensors")
    with pytest.raises(FileNotFoundError, match="hifics-sim pretrain-clip"):
        grounding.load_grounder("clip-zeroshot")
    # The project's CLIP, pretrained at a lower resolution than deployed: scored at the file's resolution.
    register_open_clip_config(SIM_CLIP_ARCH, SIM_CLIP_CONFIG)
    sim = open_clip.create_model(SIM_CLIP_ARCH, force_image_size=64)
    save_file({k: v.contiguous() for k, v in sim.state_dict().items()}, str(tmp_path / "clip.safetensors"))
    grounder = grounding.load_grounder("clip-zeroshot", pretrained=tmp_path / "clip.safetensors")
    assert (grounder.input_size, grounder.input_mode) == (64, "isolate")
    # Real CLIP weights the open_clip way: a local checkpoint file, tight crops.
    model, _ = _tiny_clip(seed=1)
    torch.save(model.state_dict(), tmp_path / "tiny.pt")
    real = grounding.load_grounder("clip-zeroshot", arch=TINY_ARCH, pretrained=str(tmp_path / "tiny.pt"))
    assert real.input_mode == "crop"
    assert all(
        torch.equal(a, b) for a, b in zip(real.model.state_dict().values(), model.state_dict().values(), strict=True)
    )
    with pytest.raises(ValueError, match="needs pretrained="):
        grounding.load_grounder("clip-zeroshot", arch=TINY_ARCH)
    with pytest.raises(ValueError, match="input_mode must be one of"):
        ClipZeroShotGrounder(model, open_clip.get_tokenizer(TINY_ARCH), input_mode="whole")


class _BlobGrounder(Grounder):
    """A referring segmenter with HiFi-CS's failure mode: the right object, but a coarse, shifted blob."""

    def __init__(self, mask: np.ndarray):
        self.mask = cv2.dilate(np.roll(mask, 6, axis=1).astype(np.uint8), np.ones((9, 9), np.uint8)) > 0

    def predict(self, rgb, query, depth=None, camera=None):
        return self.mask.copy()


def test_hybrid_keeps_the_proposal_the_grounder_points_at(frames):
    f = frames[3_000_001]
    target = f["seg"] == f["target"]
    blob = _BlobGrounder(target)
    hybrid = grounding.load_grounder("hybrid", proposals="proposals", grounder=blob, top_k=50)
    mask = hybrid.predict(f["rgb"], "the target", f["depth"], f["camera"])
    assert mask_iou(mask, target) > max(0.9, mask_iou(blob.mask, target))
    # With a real (random-weight) HiFi-CS and clip-zeroshot ranking: the rule picks among the top 3.
    torch.manual_seed(0)
    hifics = HiFiCS.from_open_clip(TINY_ARCH, None, (0, 1), 16, model_cfg=TINY_CFG, input_size=64, n_heads=2, ff_dim=64)
    model, tokenizer = _tiny_clip()
    source = ClipZeroShotGrounder(model, tokenizer)
    hybrid = HybridGrounder(source, HiFiCSGrounder(hifics, threshold=0.5), top_k=3)
    query = "Grab the red apple."
    top3 = source.propose(f["rgb"], f["depth"], f["camera"], k=3, query=query)
    reference = hybrid.grounder.predict(f["rgb"], query)
    chosen = hybrid.predict(f["rgb"], query, f["depth"], f["camera"])
    assert np.array_equal(chosen, top3[best_overlap(top3, reference)])
    batch = hybrid.predict_batch([f["rgb"]] * 2, [query] * 2, [f["depth"]] * 2, [f["camera"]] * 2)
    assert all(np.array_equal(m, chosen) for m in batch)


def test_hybrid_rule_and_errors():
    a, b = np.zeros((4, 4), bool), np.zeros((4, 4), bool)
    a[:2], b[1:] = True, True
    reference = np.zeros((4, 4), bool)
    reference[3] = True
    assert best_overlap([a, b], reference) == 1
    assert best_overlap([a, b], np.zeros((4, 4), bool)) == 0  # no overlap: the best-ranked candidate
    assert best_overlap([], reference) == -1
    with pytest.raises(ValueError, match="top_k must be a positive int"):
        HybridGrounder(ObjectProposer(), _BlobGrounder(a), top_k=0)
    with pytest.raises(ValueError, match="proposals must have a propose"):
        HybridGrounder(_BlobGrounder(a), _BlobGrounder(a))
    with pytest.raises(ValueError, match="grounder must be a Grounder"):
        HybridGrounder(ObjectProposer(), object())
    with pytest.raises(ValueError, match="proposals_kwargs only apply"):
        HybridGrounder.create(ObjectProposer(), _BlobGrounder(a), proposals_kwargs={"min_pixels": 5})
