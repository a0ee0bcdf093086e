"""``hifics-sim pretrain-clip``: a small CLIP trained contrastively on the simulator's own renders.

No pretrained CLIP can be downloaded on the project's machines, so the offline default grounder
uses a backbone trained here. Pairs come from an exported data set (``hifics-sim
export-dataset``): for every object of every training scene, the image is the full wrist view
with everything but that object (a slightly dilated mask) painted the table's colour — the same
framing, scale and resolution the grounder later sees — and the caption names the object's
attributes (colour, shape, size, name or category, a coarse position on the table) in a random
subset and order, so the text tower learns partial descriptions too. With ``--views all`` on a
five-view export, each object comes once per view it is visible in (position words only in the top
view, whose image axes are the table's). Loss: open_clip's
``ClipLoss``; AdamW with warm-up and cosine decay; checkpoints for ``--resume``.

A second mode refines the text tower of a trained CLIP (``--init`` and ``--lock-image``: locked-image
tuning, as in LiT). Batches then hold whole scenes (``--batch-by scene``), so two instances of one
category meet in a batch and only their relative size, "smaller" or "larger", tells their captions
apart; and the captions are rendered as the benchmark's queries (``--captions queries``), with the
scene's relative size and the asset's synonyms (position is left out: ``query_caption``). Random batches
of objects never need those words (colour and name already separate almost every pair), so the first
mode's text tower learns to ignore them. The image tower, and so every cached image activation, stays as it was.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from grounding.sim_clip import SIM_CLIP_ARCH, SIM_CLIP_CONFIG, isolate_rgb

# Pretraining runs at half the deployed resolution (4x fewer tokens: it fits a 2-core CPU); open_clip
# interpolates the position embeddings when the weights are loaded at 320 px.
PRETRAIN_IMAGE_SIZE = 160
VIEW_CHOICES = ("top", "all")


@dataclass(frozen=True)
class ObjectView:
    scene_dir: Path
    index: int
    attributes: dict[str, str]
    bbox: tuple[int, int, int, int]
    nouns: tuple[str, ...] = ()  # the asset's ways to name it (ObjectAsset.nouns), for query captions
    category_nouns: tuple[str, ...] = ()  # and its category (ObjectAsset.category_nouns)
    view: str = "top"  # the wrist-camera view the image and mask come from

    @property
    def frame(self) -> tuple[Path, str]:
        """The image this view of the object is in: its scene and camera view."""
        return self.scene_dir, self.view


def coarse_position(bbox: tuple[int, int, int, int], width: int, height: int) -> str | None:
    """Where the object sits on the table as a person behind the robot says it (image left = left)."""
    cx = 0.5 * (bbox[0] + bbox[2]) / width
    cy = 0.5 * (bbox[1] + bbox[3]) / height
    lateral = "on the left" if cx < 1 / 3 else "on the right" if cx > 2 / 3 else None
    depth = "in the back" if cy < 1 / 3 else "in the front" if cy > 2 / 3 else None
    choices = [p for p in (lateral, depth) if p]
    return choices[0] if len(choices) == 1 else None


def caption(view: ObjectView, position: str | None, rng: np.random.Generator) -> str:
    """A random partial description of the object: a subset of its attributes in query word order."""
    attrs = view.attributes
    noun = attrs["name"] if rng.random() < 0.75 else attrs["category"]
    words = []
    for key in ("size", "color", "shape"):
        if key in attrs and rng.random() < (0.8 if key == "color" else 0.5):
            words.append(attrs[key])
    text = " ".join([*words, noun])
    if position and rng.random() < 0.5:
        text = f"{text} {position}"
    return f"a photo of the {text}"


def query_caption(view: ObjectView, rng: np.random.Generator) -> str:
    """A random partial description rendered as a benchmark query, with the scene's relative size.

    The noun is any of the asset's synonyms for its name or category. Size, when the object has it, is
    kept more often than the intrinsic modifiers: it is what separates it from the other instances of its
    category. Position is left out: the locked image tower's embedding of an isolated object barely says
    where the object lies, so position words cannot be matched, and keeping them teaches the text tower to
    ignore "left" and "right" (the two queries' cosine goes from 0.982 to 1.000), which the decoder reads.
    """
    from scenes.language import FRAMES, Phrasing, render_query

    attrs = view.attributes
    noun_key = "name" if rng.random() < 0.75 else "category"
    keep = {"color": 0.7, "shape": 0.4, "size": 0.8}
    chosen = {key: attrs[key] for key, p in keep.items() if key in attrs and rng.random() < p}
    chosen[noun_key] = attrs[noun_key]
    # Any of the asset's synonyms, as the benchmark's queries use them: a tower tuned on the name alone
    # lets the other nouns ("coca cola", "battery") drift.
    nouns = (view.nouns if noun_key == "name" else view.category_nouns) or (attrs[noun_key],)
    noun = nouns[int(rng.integers(len(nouns)))]
    # Seen frames only: the novel ones are kept out of everything a model trains on.
    frames = FRAMES["seen"]
    phrasing = Phrasing(template=frames[int(rng.integers(len(frames)))], noun=noun)
    return render_query(chosen, phrasing)


def scene_batch(scenes: list[np.ndarray], batch_size: int, rng: np.random.Generator) -> np.ndarray:
    """View indices of whole scenes, drawn at random until the next scene would overflow ``batch_size``."""
    batch: list[int] = []
    for s in rng.permutation(len(scenes)):
        if len(batch) + len(scenes[s]) > batch_size:
            break
        batch.extend(int(i) for i in scenes[s])
    return np.array(batch)


def load_views(data_dir: Path, split: str, views: str = "top") -> list[ObjectView]:
    """Every visible object of the scenes that the exported ``split`` uses.

    ``views``: ``"top"``, the top view's objects only; ``"all"``, each object in every view the scene
    was exported from (``export-dataset --views 5``) where it is visible.
    """
    from assets.catalog import get_asset
    from grounding.dataset import read_split

    if views not in VIEW_CHOICES:
        raise ValueError(f"views must be one of {VIEW_CHOICES}, not {views!r}")

    scene_dirs = sorted({(data_dir / record.rgb_path).parent for record in read_split(data_dir, split)})
    found = []
    for scene_dir in scene_dirs:
        scene_json = scene_dir / "scene.json"
        if not scene_json.is_file():
            raise ValueError(f"{scene_dir} has no scene.json: export it with hifics-sim export-dataset")
        scene = json.loads(scene_json.read_text())
        per_view = {"top": scene["objects"], **(scene.get("views", {}) if views == "all" else {})}
        for view, objects in per_view.items():
            for obj in objects:
                asset = get_asset(obj["variant"])
                found.append(
                    ObjectView(
                        scene_json.parent,
                        obj["index"],
                        obj["attributes"],
                        tuple(obj["bbox"]),
                        asset.nouns,
                        asset.category_nouns,
                        view,
                    )
                )
    return found


def isolate(view: ObjectView, size: int) -> np.ndarray:
    """The wrist view with everything but the object painted the table's median colour, resized."""
    from grounding.dataset import load_mask, load_rgb, view_suffix

    suffix = view_suffix(view.view)
    rgb = load_rgb(view.scene_dir / f"rgb{suffix}.png")
    return isolate_rgb(rgb, load_mask(view.scene_dir / f"mask_{view.index}{suffix}.png"), size)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=Path, help="exported data set (hifics-sim export-dataset)")
    parser.add_argument("--out", required=True, type=Path, help="output folder: clip.safetensors, state, log")
    parser.add_argument("--steps", type=int, default=300, help="optimiser steps (default 300)")
    parser.add_argument("--batch-size", type=int, default=48, help="pairs per step (default 48)")
    parser.add_argument("--lr", type=float, default=5e-4, help="peak AdamW learning rate (default 5e-4)")
    parser.add_argument("--warmup", type=int, default=20, help="warm-up steps (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--checkpoint-every", type=int, default=25, help="steps between checkpoints (default 25)")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument(
        "--image-size",
        type=int,
        default=PRETRAIN_IMAGE_SIZE,
        help=f"training resolution (default {PRETRAIN_IMAGE_SIZE})",
    )
    parser.add_argument("--init", type=Path, default=None, help="start from these CLIP weights (.safetensors)")
    parser.add_argument(
        "--lock-image", action="store_true", help="freeze the image tower (needs --init): tune the text tower only"
    )
    parser.add_argument(
        "--batch-by",
        choices=("object", "scene"),
        default="object",
        help="a batch is random objects, or whole scenes (same-category instances together); default object",
    )
    parser.add_argument(
        "--views",
        choices=VIEW_CHOICES,
        default="top",
        help="train on the top view's objects, or on every exported view of each object (--views 5 exports); "
        "default top",
    )
    parser.add_argument(
        "--captions",
        choices=("attributes", "queries"),
        default="attributes",
        help="'a photo of the ...' attribute captions, or benchmark-style queries with relative attributes",
    )


def run(args: argparse.Namespace) -> int:
    import open_clip
    import torch
    from open_clip.loss import ClipLoss
    from safetensors.torch import save_file
    from tqdm import tqdm

    from grounding.open_clip_glue import register_open_clip_config

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.lock_image and args.init is None:
        raise ValueError("--lock-image tunes the text tower of a trained CLIP: pass its weights with --init")
    if args.init is not None and not args.init.is_file():
        raise ValueError(f"--init {args.init} is not a file")
    args.out.mkdir(parents=True, exist_ok=True)
    state_path = args.out / "pretrain_state.pt"
    if state_path.exists() and not args.resume:
        raise ValueError(f"{state_path} exists: pass --resume to continue, or choose a new --out")
    train_views = load_views(args.data, "train", args.views)
    val_views = load_views(args.data, "val", args.views)
    if len(train_views) < args.batch_size:
        raise ValueError(f"{args.data} has {len(train_views)} training objects, fewer than --batch-size")
    size = args.image_size

    register_open_clip_config(SIM_CLIP_ARCH, SIM_CLIP_CONFIG)
    torch.manual_seed(args.seed)
    model = open_clip.create_model(SIM_CLIP_ARCH, force_image_size=size)
    if args.init is not None:
        from safetensors.torch import load_file

        weights = load_file(str(args.init))
        expected = model.visual.positional_embedding.shape
        found = weights.get("visual.positional_embedding", torch.empty(0)).shape
        if found != expected:
            raise ValueError(
                f"--init {args.init}: visual.positional_embedding has shape {tuple(found)}, but --image-size {size} "
                f"needs {tuple(expected)}; pass the --image-size those weights were stored at"
            )
        model.load_state_dict({k: v.float() for k, v in weights.items()})
    tokenizer = open_clip.get_tokenizer(SIM_CLIP_ARCH)
    preprocess = open_clip.get_model_preprocess_cfg(model)
    mean = torch.tensor(preprocess["mean"]).view(1, 3, 1, 1)
    std = torch.tensor(preprocess["std"]).view(1, 3, 1, 1)

    def to_input(images: np.ndarray) -> torch.Tensor:
        return (torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0 - mean) / std

    def image_inputs(views: list[ObjectView], desc: str) -> np.ndarray:
        return np.stack([isolate(v, size) for v in tqdm(views, desc=desc, unit="obj", disable=len(views) < 300)])

    @torch.no_grad()
    def locked_features(views: list[ObjectView], desc: str) -> torch.Tensor:
        # The frozen tower's normalised embeddings, computed once; chunked so no image stack is kept.
        chunks = [views[i : i + 64] for i in range(0, len(views), 64)]
        bar = tqdm(total=len(views), desc=desc, unit="obj")
        out = []
        for chunk in chunks:
            out.append(model.encode_image(to_input(np.stack([isolate(v, size) for v in chunk])), normalize=True))
            bar.update(len(chunk))
        bar.close()
        return torch.cat(out)

    print(f"pretrain-clip: {len(train_views)} training and {len(val_views)} validation objects; rendering inputs ...")
    if args.lock_image:
        model.eval()
        for parameter in model.visual.parameters():
            parameter.requires_grad_(False)
        features_path = args.out / "locked_image_features.pt"
        if features_path.is_file():  # written by an earlier start of this run: the tower has not changed
            saved = torch.load(features_path, weights_only=True)
            train_features, val_features = saved["train"], saved["val"]
        else:
            train_features = locked_features(train_views, "image tower (locked)")
            val_features = locked_features(val_views, "image tower, val")
            torch.save({"train": train_features, "val": val_features}, features_path.with_suffix(".tmp"))
            features_path.with_suffix(".tmp").replace(features_path)
        if (len(train_features), len(val_features)) != (len(train_views), len(val_views)):
            raise ValueError(f"{features_path} holds features of another data set: delete it, or choose a new --out")
        val_views_scored = val_views
    else:
        train_images = image_inputs(train_views, "isolate")
        val_views_scored = val_views[:256]
        val_images = image_inputs(val_views_scored, "isolate val")
    from grounding.dataset import load_rgb

    height, width = load_rgb(train_views[0].scene_dir / "rgb.png").shape[:2]
    # Position words name the table as seen from behind the robot; only the top view's image axes are the table's.
    positions = [coarse_position(v.bbox, width, height) if v.view == "top" else None for v in train_views]
    members_of: dict[tuple[Path, str], list[int]] = {}
    for i, view in enumerate(train_views):
        members_of.setdefault(view.frame, []).append(i)
    scenes = [np.array(members) for members in members_of.values()]
    largest = max(len(members) for members in scenes)
    if args.batch_by == "scene" and largest > args.batch_size:
        raise ValueError(f"--batch-by scene needs --batch-size >= {largest}, the most objects in one scene")

    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=args.lr, weight_decay=0.1)
    loss_fn = ClipLoss()
    rng = np.random.default_rng(args.seed)
    step, log = 0, []
    if args.resume and state_path.exists():
        state = torch.load(state_path, weights_only=False)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step, log = state["step"], state["log"]
        rng.bit_generator.state = state["rng"]

    def learning_rate(k: int) -> float:
        if k < args.warmup:
            return args.lr * (k + 1) / args.warmup
        progress = (k - args.warmup) / max(1, args.steps - args.warmup)
        return args.lr * 0.5 * (1 + math.cos(math.pi * progress))

    def save_state() -> None:
        state = {
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "step": step,
            "log": log,
            "rng": rng.bit_generator.state,
        }
        torch.save(state, state_path.with_suffix(".tmp"))
        state_path.with_suffix(".tmp").replace(state_path)

    start = time.perf_counter()
    if args.lock_image:
        model.transformer.train()
    else:
        model.train()
    bar = tqdm(total=args.steps, initial=step, desc="pretrain-clip", unit="step")
    while step < args.steps:
        if args.batch_by == "scene":
            batch = scene_batch(scenes, args.batch_size, rng)
        else:
            batch = rng.choice(len(train_views), size=args.batch_size, replace=False)
        if args.captions == "queries":
            texts = [query_caption(train_views[i], rng) for i in batch]
        else:
            texts = [caption(train_views[i], positions[i], rng) for i in batch]
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(step)
        if args.lock_image:
            image_features = train_features[batch]
            text_features = model.encode_text(tokenizer(texts), normalize=True)
            logit_scale = model.logit_scale.exp()
        else:
            image_features, text_features, logit_scale = model(to_input(train_images[batch]), tokenizer(texts))
        loss = loss_fn(image_features, text_features, logit_scale)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        log.append({"step": step, "loss": float(loss.detach())})
        bar.set_postfix(loss=f"{log[-1]['loss']:.3f}")
        bar.update(1)
        if step % args.checkpoint_every == 0 or step == args.steps:
            save_state()
    bar.close()

    model.eval()
    with torch.no_grad():
        if not args.lock_image:
            val_features = model.encode_image(to_input(val_images), normalize=True)
    accuracy = retrieval_accuracy(model, tokenizer, val_features, val_views_scored)
    same_category = same_category_accuracy(model, tokenizer, val_features, val_views_scored)
    weights = {name: tensor.detach().contiguous() for name, tensor in model.state_dict().items()}
    save_file(weights, str(args.out / "clip.safetensors"))
    report = {
        "arch": SIM_CLIP_ARCH,
        "config": SIM_CLIP_CONFIG,
        "pretrain_image_size": size,
        "init": str(args.init) if args.init else None,
        "lock_image": args.lock_image,
        "batch_by": args.batch_by,
        "captions": args.captions,
        "views": args.views,
        "steps": step,
        "batch_size": args.batch_size,
        "train_objects": len(train_views),
        "final_loss": log[-1]["loss"] if log else None,
        "val_image_to_text_top1": accuracy,
        "val_same_category_top1": same_category,
        "wall_time_s_this_run": time.perf_counter() - start,
    }
    (args.out / "pretrain_report.json").write_text(json.dumps(report, indent=1))
    (args.out / "pretrain_losses.json").write_text(json.dumps(log))
    print(json.dumps(report, indent=1))
    return 0


def retrieval_accuracy(model, tokenizer, image_features, views: list[ObjectView], chunk: int = 64) -> float:
    """Image -> text top-1 among the chunk's full captions (colour, shape, name): a sanity figure.

    ``image_features`` (len(views), embed_dim) are the views' normalised image embeddings.
    """
    import torch

    correct = total = 0
    with torch.no_grad():
        for start in range(0, len(views), chunk):
            part = views[start : start + chunk]
            texts = [
                f"a photo of the {v.attributes['color']} {v.attributes['shape']} {v.attributes['name']}" for v in part
            ]
            unique = sorted(set(texts))
            text_features = model.encode_text(tokenizer(unique), normalize=True)
            best = (image_features[start : start + len(part)] @ text_features.T).argmax(dim=1)
            correct += sum(unique[int(b)] == t for b, t in zip(best, texts, strict=True))
            total += len(part)
    return correct / max(1, total)


def same_category_accuracy(model, tokenizer, image_features, views: list[ObjectView]) -> float | None:
    """Image -> text top-1 among the instances of the object's own category in its scene.

    Each instance's text is the query naming all its attributes ("Pick the smaller red apple on the
    left."), so only the relative words can pick the right one: the figure the scene mode trains for.
    None when no scene has two instances of a category.
    """
    import torch

    from scenes.language import Phrasing, render_query

    groups: dict[tuple[Path, str], list[int]] = {}
    for i, view in enumerate(views):
        groups.setdefault((*view.frame, view.attributes["category"]), []).append(i)
    correct = total = 0
    with torch.no_grad():
        for members in groups.values():
            texts = []
            for i in members:
                attrs = {k: v for k, v in views[i].attributes.items() if k != "category"}
                texts.append(render_query(attrs, Phrasing("Pick the {}.", attrs["name"])))
            if len(members) < 2 or len(set(texts)) < len(texts):
                continue
            text_features = model.encode_text(tokenizer(texts), normalize=True)
            best = (image_features[members] @ text_features.T).argmax(dim=1)
            correct += int((best == torch.arange(len(members))).sum())
            total += len(members)
    return correct / total if total else None
