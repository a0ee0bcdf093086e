"""Train the HiFi-CS decoder on an exported dataset (``hifics-sim train-grounder``).

As in the paper: frozen CLIP, pixel-wise binary cross-entropy, AdamW, linear warm-up then cosine
decay. Optionally (``--dice-weight``) a per-sample soft Dice term is added, so that a small target
weighs as much as a large one; (``--text-lr``) the CLIP text tower is tuned by the same loss, its
embeddings then computed each step instead of read from the cache; (``--relation-pairs``) each batch holds
size and position queries beside their swapped twins (``grounding.relation_pairs``). CPU-friendly: the
frozen backbone's activations are cached once per image and the text embeddings once per unique text
(``grounding.features``), and the decoder trains on the cache.

Writes to ``--out``: ``train_state.pt`` (decoder, optimiser, RNG states, losses; every
``--save-every`` steps, for ``--resume``), ``hifics.safetensors`` (the model, see ``HiFiCS.save``),
``losses.json``, and ``eval_<split>.json`` for each evaluated split.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from grounding.dataset import available_splits, read_split
from grounding.evaluate import evaluate_grounder, write_report
from grounding.features import FeatureCache, build_feature_cache
from grounding.hifics import HiFiCS, HiFiCSConfig, HiFiCSGrounder
from grounding.image_prior import load_image_prior_weights
from grounding.relation_pairs import RelationTwins, relation_twins

STATE_FILE = "train_state.pt"
MODEL_FILE = "hifics.safetensors"


@dataclass(frozen=True)
class TrainSettings:
    steps: int = 2000
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-2
    warmup: int = 100
    seed: int = 0
    save_every: int = 200
    dice_weight: float = 0.0
    # The share of training samples whose CLIP image channels are zeroed, so that the decoder learns to find
    # the object from an image prior's channels alone (they carry across instances; the CLIP's do not).
    clip_image_dropout: float = 0.0
    # Peak learning rate of the CLIP text tower, tuned end to end by the decoder's loss (0: frozen, the paper's
    # setting). The decoder reads the text through the tower's pooled embedding only, and a tower tuned on
    # captions of single objects barely separates "smaller" from "larger" or "left" from "right" in it.
    text_lr: float = 0.0
    # Relation twins per batch (grounding.relation_pairs): K queries with a size or position word, each beside
    # its twin, the same words with that one swapped, on the same image; the rest of the batch is drawn as usual.
    relation_pairs: int = 0

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "save_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.clip_image_dropout < 1.0:
            raise ValueError(f"clip_image_dropout must be in [0, 1), got {self.clip_image_dropout}")
        if self.text_lr < 0:
            raise ValueError(f"text_lr must be >= 0, got {self.text_lr}")
        if not 0 <= 2 * self.relation_pairs <= self.batch_size:
            raise ValueError(
                f"relation_pairs must be in [0, batch_size / 2] (each pair is two samples), got {self.relation_pairs}"
            )
        if self.warmup < 0 or self.lr <= 0 or self.weight_decay < 0 or self.dice_weight < 0:
            raise ValueError(
                "need warmup >= 0, lr > 0, weight_decay >= 0, dice_weight >= 0; got "
                f"{self.warmup}, {self.lr}, {self.weight_decay}, {self.dice_weight}"
            )


def segmentation_loss(logits: torch.Tensor, targets: torch.Tensor, dice_weight: float = 0.0) -> torch.Tensor:
    """Mean pixel BCE of ``logits`` (B, 1, S, S) against soft ``targets`` in [0, 1], plus ``dice_weight``
    times the batch mean of each sample's soft Dice loss.

    BCE averages over pixels, so a target of a few hundred pixels barely moves it; the Dice term is
    normalised per sample by the target's and prediction's areas, so small objects count fully.
    """
    bce = F.binary_cross_entropy_with_logits(logits, targets)
    if dice_weight == 0.0:
        return bce
    probabilities = torch.sigmoid(logits).flatten(1)
    flat_targets = targets.flatten(1)
    overlap = (probabilities * flat_targets).sum(1)
    dice = 1.0 - (2.0 * overlap + 1.0) / (probabilities.sum(1) + flat_targets.sum(1) + 1.0)
    return bce + dice_weight * dice.mean()


def learning_rate(step: int, settings: TrainSettings) -> float:
    """Linear warm-up to ``lr`` over ``warmup`` steps, then cosine decay to 0 at ``steps``."""
    if step < settings.warmup:
        return settings.lr * (step + 1) / (settings.warmup + 1)
    progress = (step - settings.warmup) / max(1, settings.steps - settings.warmup)
    return settings.lr * 0.5 * (1.0 + math.cos(math.pi * min(1.0, progress)))


def _save_state(path: Path, state: dict) -> None:
    temporary = path.with_suffix(".tmp")
    torch.save(state, temporary)
    os.replace(temporary, path)


def train_decoder(
    model: HiFiCS,
    cache: FeatureCache,
    settings: TrainSettings,
    state_path: str | Path,
    resume: bool = False,
    progress: bool = True,
    twins: RelationTwins | None = None,
) -> list[float]:
    """Train ``model.decoder`` on ``cache`` up to ``settings.steps``; returns the loss of every step so far.

    ``twins`` (``relation_twins`` of the cache's records, in order) is needed by ``settings.relation_pairs``.

    With ``resume`` the run continues from ``state_path`` (same model, backbone and settings, except
    that ``steps`` may grow), reproducing the uninterrupted run exactly on the same machine.
    """
    state_path = Path(state_path)
    if settings.clip_image_dropout and model.image_prior is None:
        raise ValueError(
            "clip_image_dropout needs a model with an image prior: without one it zeroes every image feature"
        )
    pairs = settings.relation_pairs
    if pairs and (twins is None or len(twins.record) != len(cache) or len(twins.twinned) < pairs):
        raise ValueError(
            f"relation_pairs {pairs} needs the relation twins of the cache's {len(cache)} records, with at least "
            f"{pairs} records that have a twin"
        )
    twinned = twins.twinned if pairs else None
    clip_width = int(model.clip.visual.transformer.width)
    fingerprint = model.backbone_fingerprint()
    groups = [{"params": list(model.decoder.parameters()), "peak_lr": settings.lr}]
    text_parameters = model.text_parameters() if settings.text_lr else []
    if text_parameters:
        if model.config.text_tokens or cache.text_strings is None:
            raise ValueError("text_lr needs a cache built by build_feature_cache and a decoder without text_tokens")
        for parameter in text_parameters:
            parameter.requires_grad_(True)
        # No decay on the text tower: it would shrink every token embedding the seen queries never use.
        groups.append({"params": text_parameters, "peak_lr": settings.text_lr, "weight_decay": 0.0})
    optimizer = torch.optim.AdamW(groups, lr=settings.lr, weight_decay=settings.weight_decay)
    rng = np.random.default_rng(settings.seed)
    step, losses = 0, []
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(settings.seed)
        if resume:
            state = torch.load(state_path, map_location="cpu", weights_only=True)
            _check_resumable(state, model, fingerprint, settings)
            model.decoder.load_state_dict(state["decoder"])
            if text_parameters:
                for parameter, saved in zip(text_parameters, state["text_tower"], strict=True):
                    parameter.data.copy_(saved)
            optimizer.load_state_dict(state["optimizer"])
            rng.bit_generator.state = state["numpy_rng"]
            torch.set_rng_state(state["torch_rng"])
            step, losses = state["step"], list(state["losses"])
        model.train()
        bar = tqdm(total=settings.steps, initial=step, desc="training decoder", disable=not progress)
        while step < settings.steps:
            lr = learning_rate(step, settings)
            for group in optimizer.param_groups:
                group["lr"] = lr * group["peak_lr"] / settings.lr
            if pairs:
                first = rng.choice(twinned, size=pairs, replace=False)
                rest = rng.choice(len(cache), size=min(settings.batch_size, len(cache)) - 2 * pairs, replace=False)
                indices = np.concatenate([first, twins.record[first], rest])
            else:
                indices = rng.choice(len(cache), size=min(settings.batch_size, len(cache)), replace=False)
            batch = cache.batch(
                indices, model.device, with_inputs=model.config.image_guided, with_text_states=model.config.text_tokens
            )
            activations = batch.activations
            if settings.clip_image_dropout:  # drawn only then: runs without it keep their batch order
                dropped = torch.from_numpy(rng.random(len(indices)) < settings.clip_image_dropout)
                activations = activations.clone()
                activations[dropped, :, :, :clip_width] = 0
            texts = batch.texts
            if text_parameters:
                strings = [cache.text_strings[i] for i in cache.text_of[indices]]
                if pairs:  # the twins' slots hold a record of the twin's object: their text is the swapped query
                    strings[pairs : 2 * pairs] = [twins.text[i] for i in first]
                texts = model.text_embedding(strings)
            elif pairs:
                texts = texts.clone()
                texts[pairs : 2 * pairs] = model.encode_text([twins.text[i] for i in first]).to(texts.dtype)
            logits = model.decode(activations, texts, batch.inputs, batch.text_states)
            loss = segmentation_loss(logits, batch.targets, settings.dice_weight)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"the loss became {loss.item()} at step {step}; lower --lr")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            step += 1
            losses.append(loss.item())
            bar.set_postfix(loss=f"{losses[-1]:.4f}", lr=f"{lr:.2e}")
            bar.update()
            if step % settings.save_every == 0 or step == settings.steps:
                state = {
                    "step": step,
                    "decoder": model.decoder.state_dict(),
                    "text_tower": [p.detach().clone() for p in text_parameters],
                    "optimizer": optimizer.state_dict(),
                    "numpy_rng": rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(),
                    "losses": losses,
                    "config": model.config.to_json(),
                    "fingerprint": fingerprint,
                    "settings": asdict(settings),
                }
                _save_state(state_path, state)
        bar.close()
    for parameter in text_parameters:
        parameter.requires_grad_(False)
    model.eval()
    return losses


def init_decoder_from(model: HiFiCS, path: str | Path) -> list[str]:
    """Copy into ``model.decoder`` every tensor of the HiFiCS checkpoint ``path`` with its name and shape.

    For warm-starting a decoder variant (e.g. ``image_guided``) from a trained one on the same backbone;
    returns the names of the decoder tensors left at their initial values. The checkpoint must have been
    trained on the same image tower (weights equal up to float16 rounding, extracted blocks, input size) and
    decoder width. Its text tower may differ: a decoder moved onto a text tower tuned on that image tower
    (``pretrain-clip --lock-image``) keeps everything it learned about the image.
    """
    source = HiFiCS.load(path)
    same = ("arch", "open_clip_config", "extract_layers", "input_size", "reduce_dim", "n_heads", "ff_dim")
    differ = [k for k in same if getattr(source.config, k) != getattr(model.config, k)]
    if differ:
        raise ValueError(f"cannot initialise from {path}: its {', '.join(differ)} differ from this model's")
    # A checkpoint saved with --half holds the backbone rounded to float16: equal up to that rounding.
    ours = model.clip.state_dict()
    if any(
        not torch.allclose(v.float(), ours[k].float(), rtol=1e-3, atol=1e-5)
        for k, v in source.clip.state_dict().items()
        if k.startswith("visual.")
    ):
        raise ValueError(f"cannot initialise from {path}: its image tower's weights differ from this model's")
    target = model.decoder.state_dict()
    taken = {k: v for k, v in source.decoder.state_dict().items() if k in target and v.shape == target[k].shape}
    # A decoder whose text condition gained a sentence embedding, or whose activations gained an image prior's
    # channels: its FiLM maps (or block projections) keep the source's columns and start at zero on the new
    # ones, so training starts from the source model's masks exactly.
    for key, value in source.decoder.state_dict().items():
        wider = target.get(key)
        widened = key.startswith(("films.", "reduces.")) and key.endswith(".weight")
        if widened and wider is not None and key not in taken:
            if wider.shape[0] == value.shape[0] and wider.shape[1] > value.shape[1]:
                taken[key] = torch.cat([value, value.new_zeros(value.shape[0], wider.shape[1] - value.shape[1])], 1)
    model.decoder.load_state_dict(taken, strict=False)
    return sorted(set(target) - set(taken))


def _check_resumable(state: dict, model: HiFiCS, fingerprint: str, settings: TrainSettings) -> None:
    # Normalised through from_json: a run saved before a config option existed has its default.
    if HiFiCSConfig.from_json(state["config"]) != model.config:
        raise ValueError(
            f"cannot resume: the saved run's model config differs:\n{state['config']}\nvs\n{model.config.to_json()}"
        )
    if state["fingerprint"] != fingerprint:
        raise ValueError("cannot resume: the backbone's weights differ from the saved run's")
    # A run saved before a setting existed trained with that setting's default.
    saved_settings = {**asdict(TrainSettings()), **state["settings"]}
    saved = {k: v for k, v in saved_settings.items() if k not in ("steps", "save_every")}
    given = {k: v for k, v in asdict(settings).items() if k not in ("steps", "save_every")}
    if saved != given:
        raise ValueError(f"cannot resume: training settings differ from the saved run's: {saved} vs {given}")
    if settings.steps < state["step"]:
        raise ValueError(f"cannot resume: --steps {settings.steps} is below the saved step {state['step']}")


def _layers(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated block indices like 1,3,5,7,9, got {text!r}"
        ) from error


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hifics-sim train-grounder``."""
    parser.add_argument(
        "--data", required=True, type=Path, help="exported dataset directory (train.json, val.json, ...)"
    )
    parser.add_argument("--out", required=True, type=Path, help="output directory for checkpoints, model and reports")
    parser.add_argument("--arch", default="ViT-B-16", help="open_clip architecture name (default: ViT-B-16)")
    parser.add_argument(
        "--pretrained",
        default=None,
        help="open_clip tag (e.g. openai; downloads when online) or local checkpoint path; omit for a random backbone",
    )
    parser.add_argument("--model-config", type=Path, default=None, help="open_clip config JSON registered as --arch")
    parser.add_argument(
        "--extract-layers", type=_layers, default=(1, 3, 5, 7, 9), help="0-based vision blocks (1,3,5,7,9)"
    )
    parser.add_argument("--reduce-dim", type=int, default=64, help="decoder width D (paper: 64 or 128)")
    parser.add_argument("--input-size", type=int, default=352, help="square model input in pixels (paper: 352)")
    parser.add_argument("--heads", type=int, default=4, help="attention heads per decoder block (default 4)")
    parser.add_argument("--ff-dim", type=int, default=2048, help="decoder block MLP width (default 2048)")
    parser.add_argument("--dropout", type=float, default=0.1, help="decoder dropout (default 0.1)")
    parser.add_argument(
        "--attention-dropout",
        type=float,
        default=None,
        help="dropout on the decoder's attention probabilities (default: --dropout); 0 trains about 1.7x faster "
        "on a CPU, because attention then runs fused",
    )
    parser.add_argument(
        "--film",
        choices=("every", "first"),
        default="every",
        help="FiLM before every decoder block (HiFi-CS, default) or only the first (ablation)",
    )
    parser.add_argument(
        "--complex-upsample",
        action="store_true",
        help="CLIPSeg's two-stage transposed-conv upsampling (finer mask edges) instead of one transposed conv",
    )
    parser.add_argument(
        "--image-guided-upsample",
        action="store_true",
        help="refine --complex-upsample's first stage with the input image, for mask edges at pixel precision",
    )
    parser.add_argument(
        "--text-tokens",
        action="store_true",
        help="condition FiLM also on the text tower's token states (attention-pooled), not only its pooled embedding",
    )
    parser.add_argument(
        "--sentence-encoder",
        default=None,
        help="append this frozen pretrained sentence encoder's embedding to the text embedding "
        "(grounding.sentence_encoder: all-minilm-l6-v2)",
    )
    parser.add_argument(
        "--image-prior",
        default=None,
        help="append this frozen ImageNet CNN's features to every extracted block "
        "(grounding.image_prior: mobilenet-v2-imagenet); needs --image-prior-weights",
    )
    parser.add_argument(
        "--image-prior-weights",
        type=Path,
        default=None,
        help="the --image-prior's torchvision ImageNet weights file (e.g. mobilenet_v2-b0353104.pth)",
    )
    parser.add_argument(
        "--clip-image-dropout",
        type=float,
        default=TrainSettings.clip_image_dropout,
        help="share of training samples whose CLIP image channels are zeroed, so the decoder learns to ground "
        "from the --image-prior's alone (default: %(default)s)",
    )
    parser.add_argument(
        "--text-lr",
        type=float,
        default=TrainSettings.text_lr,
        help="peak learning rate of the CLIP text tower, tuned end to end by the segmentation loss (default: "
        "%(default)s, frozen as in the paper); its embeddings are then computed each step, not read from the cache",
    )
    parser.add_argument(
        "--relation-pairs",
        type=int,
        default=TrainSettings.relation_pairs,
        help="K: every batch holds K queries with a size or position word, each beside its twin, the same query "
        "with that word swapped, on the same image (grounding.relation_pairs); default %(default)s",
    )
    parser.add_argument(
        "--init-decoder",
        type=Path,
        default=None,
        help="HiFiCS checkpoint on the same backbone whose decoder tensors of equal name and shape start this run",
    )
    parser.add_argument(
        "--steps", type=int, default=TrainSettings.steps, help="optimiser steps in total (default: %(default)s)"
    )
    parser.add_argument(
        "--batch-size", type=int, default=TrainSettings.batch_size, help="samples per step (default: %(default)s)"
    )
    parser.add_argument(
        "--lr", type=float, default=TrainSettings.lr, help="peak learning rate (AdamW) (default: %(default)s)"
    )
    parser.add_argument(
        "--weight-decay",
        type=float,
        default=TrainSettings.weight_decay,
        help="AdamW weight decay (default: %(default)s)",
    )
    parser.add_argument(
        "--warmup",
        type=int,
        default=TrainSettings.warmup,
        help="linear warm-up steps before the cosine (default: %(default)s)",
    )
    parser.add_argument(
        "--dice-weight",
        type=float,
        default=TrainSettings.dice_weight,
        help="weight of a per-sample soft Dice loss added to the pixel BCE; 0 = BCE only (default: %(default)s)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the decoder init and the batch order (default: %(default)s)"
    )
    parser.add_argument(
        "--save-every",
        type=int,
        default=TrainSettings.save_every,
        help="steps between checkpoints (default: %(default)s)",
    )
    parser.add_argument("--train-split", default="train", help="split to train on (default: train)")
    parser.add_argument("--eval-splits", default="val,test", help="comma-separated splits evaluated after training")
    parser.add_argument("--cache", type=Path, default=None, help="feature cache directory (default: OUT/cache/SPLIT)")
    parser.add_argument("--resume", action="store_true", help="continue the run saved in OUT/train_state.pt")
    parser.add_argument("--include-backbone", action="store_true", help="store the backbone in the model file too")
    parser.add_argument("--half", action="store_true", help="store the model file's weights as float16")
    parser.add_argument("--device", default="cpu", help="torch device (default: cpu)")
    parser.add_argument(
        "--batch-size-eval",
        type=int,
        default=8,
        help="images per forward pass when caching/evaluating (default: %(default)s)",
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def run(args: argparse.Namespace) -> int:
    """Run ``train-grounder`` with parsed ``args``; returns the exit status."""
    out: Path = args.out
    state_path = out / STATE_FILE
    if args.resume and not state_path.is_file():
        raise ValueError(f"--resume: no {STATE_FILE} in {out}")
    if not args.resume and state_path.exists():
        raise ValueError(f"{out} already holds a training run; pass --resume to continue it or choose another --out")
    if (args.image_prior is None) != (args.image_prior_weights is None):
        raise ValueError("--image-prior and --image-prior-weights go together: the prior's weights file is needed")
    model_cfg = json.loads(args.model_config.read_text()) if args.model_config else None
    settings = TrainSettings(
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        weight_decay=args.weight_decay,
        warmup=args.warmup,
        seed=args.seed,
        save_every=args.save_every,
        dice_weight=args.dice_weight,
        clip_image_dropout=args.clip_image_dropout,
        text_lr=args.text_lr,
        relation_pairs=args.relation_pairs,
    )
    model = HiFiCS.from_open_clip(
        args.arch,
        args.pretrained,
        args.extract_layers,
        args.reduce_dim,
        model_cfg=model_cfg,
        input_size=args.input_size,
        n_heads=args.heads,
        ff_dim=args.ff_dim,
        dropout=args.dropout,
        seed=args.seed,
        device=args.device,
        film_all_blocks=args.film == "every",
        complex_upsample=args.complex_upsample,
        image_guided=args.image_guided_upsample,
        text_tokens=args.text_tokens,
        attention_dropout=args.attention_dropout,
        sentence_encoder=args.sentence_encoder,
        image_prior=args.image_prior,
    )
    if model.image_prior is not None:
        load_image_prior_weights(model.image_prior, args.image_prior_weights)
    if args.init_decoder is not None and not args.resume:
        fresh = init_decoder_from(model, args.init_decoder)
        print(f"decoder initialised from {args.init_decoder}; newly initialised: {', '.join(fresh) or 'none'}")
    progress = not args.no_progress
    trainable = sum(p.numel() for p in model.decoder.parameters())
    print(f"HiFi-CS on {args.arch} (pretrained={args.pretrained}): {trainable:,} trainable decoder parameters")
    if args.pretrained is None:
        print("note: no --pretrained given, the frozen backbone is randomly initialised")
    out.mkdir(parents=True, exist_ok=True)
    cache_dir = args.cache or out / "cache" / args.train_split
    cache = build_feature_cache(model, args.data, args.train_split, cache_dir, args.batch_size_eval, progress)
    twins = relation_twins(read_split(args.data, args.train_split)) if settings.relation_pairs else None
    if twins is not None:
        print(f"relation twins: {len(twins.twinned):,} of {len(cache):,} training queries have one")
    losses = train_decoder(model, cache, settings, state_path, resume=args.resume, progress=progress, twins=twins)
    (out / "losses.json").write_text(json.dumps(losses))
    model_path = model.save(
        out / MODEL_FILE, include_backbone=args.include_backbone or args.pretrained is None, half=args.half
    )
    print(f"step {len(losses)}: loss {losses[-1]:.4f}; model written to {model_path}")

    grounder = HiFiCSGrounder(model)
    present = set(available_splits(args.data))
    for split in filter(None, args.eval_splits.split(",")):
        if split not in present:
            print(f"no split {split!r} in {args.data}; not evaluated")
            continue
        report = evaluate_grounder(grounder, args.data, split, args.batch_size_eval, progress=progress)
        write_report(report, out / f"eval_{split}.json")
        print(f"[{split}] {report.scores.format()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="train-grounder", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
