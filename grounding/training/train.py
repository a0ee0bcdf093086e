"""Train the HiFi-CS decoder on an exported dataset (``hifics-sim train-grounder``, parsed in ``train_cli``).

As in the paper: frozen CLIP, pixel-wise binary cross-entropy, AdamW, linear warm-up then cosine
decay. Optionally (``--dice-weight``) a per-sample soft Dice term is added, so that a small target
weighs as much as a large one; (``--text-lr``) the CLIP text tower is tuned by the same loss, its
embeddings then computed each step instead of read from the cache; (``--relation-pairs``) each batch holds
size and position queries beside their swapped twins (``grounding.training.relation_pairs``). CPU-friendly: the
frozen backbone's activations are cached once per image and the text embeddings once per unique text
(``grounding.training.features``), and the decoder trains on the cache.

Writes to ``--out``: ``train_state.pt`` (decoder, optimiser, RNG states, losses; every
``--save-every`` steps, for ``--resume``), ``hifics.safetensors`` (the model, see ``HiFiCS.save``),
``losses.json``, and ``eval_<split>.json`` for each evaluated split.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from grounding.hifics_config import HiFiCSConfig
from grounding.hifics_model import HiFiCS
from grounding.training.features import FeatureCache
from grounding.training.relation_pairs import RelationTwins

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
    # Relation twins per batch (grounding.training.relation_pairs): K queries with a size or position word,
    # each beside its twin, the same words with that one swapped, on the same image; the rest of the batch is
    # drawn as usual.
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
    (``pretrain-clip --lock-image``) keeps everything it learned about the image. Its blocks' MLPs may be
    narrower (``ff_dim``): the model's extra hidden units start with their random input weights and zero
    output weights, so the widened decoder starts from the source's masks exactly.
    """
    source = HiFiCS.load(path)
    same = ("arch", "open_clip_config", "extract_layers", "input_size", "reduce_dim", "n_heads")
    differ = [k for k in same if getattr(source.config, k) != getattr(model.config, k)]
    if source.config.ff_dim > model.config.ff_dim:
        differ.append("ff_dim (wider than this model's)")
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
        if key.startswith("blocks.") and wider is not None and key not in taken:
            taken[key] = _widen_mlp(key, value, wider)
    model.decoder.load_state_dict(taken, strict=False)
    return sorted(set(target) - set(taken))


def _widen_mlp(key: str, narrow: torch.Tensor, wide: torch.Tensor) -> torch.Tensor:
    """A block MLP tensor of the source's ``ff_dim`` placed inside the model's wider one (see init_decoder_from)."""
    hidden = narrow.shape[0]
    if key.endswith(("linear1.weight", "linear1.bias")) and wide.shape[1:] == narrow.shape[1:]:
        return torch.cat([narrow.to(wide.dtype), wide[hidden:]], 0)
    if key.endswith("linear2.weight") and wide.shape[0] == narrow.shape[0]:
        return torch.cat([narrow.to(wide.dtype), wide.new_zeros(wide.shape[0], wide.shape[1] - narrow.shape[1])], 1)
    raise ValueError(f"cannot widen decoder tensor {key} from {tuple(narrow.shape)} to {tuple(wide.shape)}")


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
