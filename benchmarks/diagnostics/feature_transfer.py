"""How far an image feature carries a name from the seen object instances to ones it never saw.

Every object of an export's training scenes (seen objects, top view) gets an embedding; the mean per name,
and per category, is that label's centroid. Each object of another split is then labelled by its nearest
centroid (cosine), and the share labelled right is printed: val objects (seen instances in new scenes), the
novel-instance split's novel instances (by name and category), the novel-class split's novel classes (by
category: their names have no centroid). Feature sources:

- ``--clip FILE``: a project CLIP's image embedding of the isolated object (``grounding.sim_clip.isolate_rgb``,
  at the resolution the file's position embedding tells): what ``pretrain-clip`` trains the image tower on;
- ``--image-prior NAME --weights FILE``: the image prior's map of the whole wrist view at the HiFi-CS input
  size, averaged under the object's mask: what a HiFi-CS model with that prior reads.

    python -m benchmarks.diagnostics.feature_transfer --data data/hifics_v5 \\
        --clip grounding/checkpoints/clip.safetensors
    python -m benchmarks.diagnostics.feature_transfer --data data/hifics_v5 --image-prior mobilenet-v2-imagenet \\
        --weights mobilenet_v2-b0353104.pth
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import open_clip
import torch
import torch.nn.functional as F
from tqdm import tqdm

from grounding.clip_zeroshot import _load_sim_clip
from grounding.dataset import load_mask, load_rgb
from grounding.image_prior import ImagePrior, load_image_prior_weights
from grounding.open_clip_glue import register_open_clip_config
from grounding.sim_clip import SIM_CLIP_ARCH, SIM_CLIP_CONFIG
from grounding.training.pretrain_clip import ObjectView, isolate, load_views

INPUT_SIZE = 320  # the shipped HiFi-CS input
CHUNK = 32


def object_split(view: ObjectView) -> str:
    scene = json.loads((view.scene_dir / "scene.json").read_text())
    return next(o["split"] for o in scene["objects"] if o["index"] == view.index)


def clip_embedder(path: Path) -> Callable[[list[ObjectView]], torch.Tensor]:
    register_open_clip_config(SIM_CLIP_ARCH, SIM_CLIP_CONFIG)
    model = _load_sim_clip(path, "cpu").eval()
    size = model.visual.image_size[0]
    preprocess = open_clip.get_model_preprocess_cfg(model)
    mean = torch.tensor(preprocess["mean"]).view(1, 3, 1, 1)
    std = torch.tensor(preprocess["std"]).view(1, 3, 1, 1)

    @torch.no_grad()
    def embed(views: list[ObjectView]) -> torch.Tensor:
        images = torch.from_numpy(np.stack([isolate(v, size) for v in views])).permute(0, 3, 1, 2).float() / 255
        return model.encode_image((images - mean) / std, normalize=True)

    return embed


def prior_embedder(name: str, weights: Path) -> Callable[[list[ObjectView]], torch.Tensor]:
    # The prior takes CLIP-normalised input, as HiFi-CS gives it.
    mean, std = open_clip.OPENAI_DATASET_MEAN, open_clip.OPENAI_DATASET_STD
    prior = ImagePrior(name, mean, std)
    load_image_prior_weights(prior, weights)
    grid = (INPUT_SIZE // prior.spec.stride,) * 2

    @functools.lru_cache(maxsize=1)  # views come scene by scene: the objects of one scene share its map
    @torch.no_grad()
    def scene_map(scene_dir: Path) -> torch.Tensor:
        rgb = torch.from_numpy(load_rgb(scene_dir / "rgb.png")).permute(2, 0, 1)[None].float() / 255
        rgb = F.interpolate(rgb, size=(INPUT_SIZE, INPUT_SIZE), mode="bilinear", antialias=True)
        cells = prior((rgb - torch.tensor(mean).view(1, 3, 1, 1)) / torch.tensor(std).view(1, 3, 1, 1), grid)
        return cells[0, 1:].T.reshape(-1, *grid)

    @torch.no_grad()
    def embed(views: list[ObjectView]) -> torch.Tensor:
        out = []
        for view in views:
            feature_map = scene_map(view.scene_dir)
            mask = torch.from_numpy(load_mask(view.scene_dir / f"mask_{view.index}.png").astype(np.float32))
            weight = F.interpolate(mask[None, None], size=grid, mode="area")[0, 0]
            out.append((feature_map * weight).sum((1, 2)) / weight.sum().clamp_min(1e-6))
        return F.normalize(torch.stack(out), dim=1)

    return embed


def embed_all(embed: Callable[[list[ObjectView]], torch.Tensor], views: list[ObjectView], desc: str) -> torch.Tensor:
    chunks = [views[i : i + CHUNK] for i in range(0, len(views), CHUNK)]
    return torch.cat([embed(chunk) for chunk in tqdm(chunks, desc=desc, unit="chunk")])


def nearest_centroid_accuracy(
    train: torch.Tensor, train_labels: list[str], test: torch.Tensor, labels: list[str]
) -> float:
    names = sorted(set(train_labels))
    index = np.array([names.index(label) for label in train_labels])
    centroids = F.normalize(torch.stack([train[index == i].mean(0) for i in range(len(names))]), dim=1)
    best = (test @ centroids.T).argmax(dim=1)
    return float(np.mean([names[int(b)] == label for b, label in zip(best, labels, strict=True)]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", required=True, type=Path, help="a five-view or one-view export (export-dataset)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--clip", type=Path, help="a project CLIP state dict (pretrain-clip's clip.safetensors)")
    source.add_argument("--image-prior", help="an image prior (grounding.image_prior.IMAGE_PRIORS)")
    parser.add_argument("--weights", type=Path, help="the image prior's torchvision weights file")
    parser.add_argument("--train-objects", type=int, default=1500, help="training objects for the centroids")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    if args.image_prior and args.weights is None:
        parser.error("--image-prior needs --weights")
    torch.set_num_threads(args.threads)
    embed = clip_embedder(args.clip) if args.clip else prior_embedder(args.image_prior, args.weights)
    start = time.perf_counter()
    train = load_views(args.data, "train")[: args.train_objects]
    sets = {
        "seen (val)": load_views(args.data, "val"),
        "novel-instance": [
            v for v in load_views(args.data, "test_novel-instance") if object_split(v) == "novel-instance"
        ],
        "novel-class": [v for v in load_views(args.data, "test_novel-class") if object_split(v) == "novel-class"],
    }
    train_features = embed_all(embed, train, "train objects")
    figures: dict[str, object] = {"features": str(args.clip or args.image_prior), "train_objects": len(train)}
    for name, views in sets.items():
        features = embed_all(embed, views, name)
        figures[f"{name}: objects"] = len(views)
        for key in ("name", "category"):
            if key == "name" and name == "novel-class":
                continue  # a novel class has no centroid of its own
            train_labels = [v.attributes[key] for v in train]
            accuracy = nearest_centroid_accuracy(
                train_features, train_labels, features, [v.attributes[key] for v in views]
            )
            figures[f"{name}: {key} top-1"] = round(accuracy, 3)
    figures["wall_s"] = round(time.perf_counter() - start, 1)
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
