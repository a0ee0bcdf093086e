"""Train the HiFi-CS decoder on an exported dataset: the command line (``hifics-sim train-grounder``).

Parses the options into a ``TrainSettings`` and a ``HiFiCS`` model, builds the feature cache (and the relation
twins with ``--relation-pairs``), trains with ``train_decoder``, writes the model and evaluates it on
``--eval-splits``. What each output file holds: ``grounding.training.train``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from grounding.dataset import available_splits, read_split
from grounding.evaluate import evaluate_grounder, write_report
from grounding.hifics import HiFiCS, HiFiCSGrounder
from grounding.image_prior import load_image_prior_weights
from grounding.training.features import build_feature_cache
from grounding.training.relation_pairs import relation_twins
from grounding.training.train import MODEL_FILE, STATE_FILE, TrainSettings, init_decoder_from, train_decoder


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
        "with that word swapped, on the same image (grounding.training.relation_pairs); default %(default)s",
    )
    parser.add_argument(
        "--init-decoder",
        type=Path,
        default=None,
        help="HiFiCS checkpoint on the same backbone whose decoder tensors of equal name and shape start this run; "
        "a narrower --ff-dim is widened (the new MLP units start with zero output weights)",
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
    parser.add_argument(
        "--cache",
        type=Path,
        default=None,
        help="feature cache directory: new, empty or a cache; a stale cache is rebuilt beside it and swapped in, a "
        "folder of other files is refused (default: OUT/cache/SPLIT)",
    )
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
