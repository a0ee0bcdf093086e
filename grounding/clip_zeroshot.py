"""``clip-zeroshot``: rank object proposals by CLIP image-text similarity (the OwlViT + SAM baseline's role).

Each proposal (from ``proposals``, by default the class-agnostic ``ObjectProposer``) becomes one
CLIP image, the query's noun phrase one text ("Please grab the red apple." -> "a photo of the red
apple"), and the score is their cosine similarity. Two ways to make the image, matching how the
CLIP was trained:

- ``"isolate"`` (the project's CLIP, ``hifics-sim-clip``): the full wrist view with everything but
  the proposal painted the table colour, resized to the resolution the CLIP was pretrained at,
  exactly as ``hifics-sim pretrain-clip`` made its training images (``grounding.sim_clip.isolate_rgb``).
- ``"crop"`` (real CLIP weights): a square crop around the proposal (10 % margin, padded with the
  image's median colour where it leaves the frame), resized to the model input: the close-up
  framing of the photos CLIP was trained on.

``ClipZeroShotGrounder.create()`` with no arguments loads the project's CLIP from
``grounding/checkpoints/clip.safetensors``; ``create(arch="ViT-B-16", pretrained="openai")`` (or a
local checkpoint path) uses real weights. Any open_clip model can also be passed in directly.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import open_clip
import torch
from safetensors.torch import load_file
from torch import nn

from grounding.base import Camera, Grounder, check_query, check_rgb
from grounding.open_clip_glue import create_clip, register_open_clip_config, set_torch_threads, weights_loaded_next
from grounding.proposals import ObjectProposer, ProposalSource, check_k, check_proposal_source
from grounding.registry import load_grounder
from grounding.sim_clip import SIM_CLIP_ARCH, SIM_CLIP_CONFIG, isolate_rgb

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "clip.safetensors"
INPUT_MODES = ("isolate", "crop")
CROP_MARGIN = 0.1
# Everything up to the first "the" is the request ("Could you hand me the ..."), trailing punctuation
# is not part of the object: covers every template of scenes.language and most typed requests.
_REQUEST = re.compile(r"^(?:.*?\bthe\s+)?(?P<phrase>.*?)[\s.?!]*$", re.IGNORECASE | re.DOTALL)


def noun_phrase(query: str) -> str:
    """The object description of a referring request: "Please grab the red apple." -> "red apple"."""
    check_query(query)
    phrase = _REQUEST.match(query.strip()).group("phrase").strip()
    return phrase or query.strip()


def square_crop(rgb: np.ndarray, mask: np.ndarray, size: int, margin: float = CROP_MARGIN) -> np.ndarray:
    """A size x size close-up of the mask's bounding box (``margin`` added per side, median-colour padding)."""
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        raise ValueError("cannot crop an empty mask")
    centre_r, centre_c = (rows.min() + rows.max()) / 2, (cols.min() + cols.max()) / 2
    half = (1 + 2 * margin) * max(rows.max() - rows.min() + 1, cols.max() - cols.min() + 1) / 2
    top, left = int(np.floor(centre_r - half)), int(np.floor(centre_c - half))
    side = int(np.ceil(2 * half))
    fill = np.median(rgb[::8, ::8].reshape(-1, 3), axis=0).astype(np.uint8)
    canvas = np.empty((side, side, 3), np.uint8)
    canvas[:] = fill
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + side, rgb.shape[0]), min(left + side, rgb.shape[1])
    canvas[r0 - top : r1 - top, c0 - left : c1 - left] = rgb[r0:r1, c0:c1]
    interpolation = cv2.INTER_AREA if side > size else cv2.INTER_CUBIC
    return cv2.resize(canvas, (size, size), interpolation=interpolation)


def _load_sim_clip(path: Path, device: str) -> nn.Module:
    """The project's CLIP from a ``pretrain-clip`` state dict, at the resolution it was trained at.

    Its position embedding tells the resolution (pretraining runs below the deployed 320 px); scoring
    at that resolution shows the model the inputs it learned from.
    """
    weights = load_file(str(path), device=device)
    positions = weights.get("visual.positional_embedding")
    if positions is None:
        raise ValueError(f"{path} is not a hifics-sim-clip state dict (no visual.positional_embedding)")
    grid = int(round((positions.shape[0] - 1) ** 0.5))
    size = grid * SIM_CLIP_CONFIG["vision_cfg"]["patch_size"]
    with weights_loaded_next():
        model = open_clip.create_model(SIM_CLIP_ARCH, force_image_size=size, device=device)
    model.load_state_dict(weights)
    return model


class ClipZeroShotGrounder(Grounder):
    """Scores proposals by CLIP similarity to the query; ``predict`` = the best, ``propose`` = ranked.

    ``model``: an open_clip CLIP (``encode_image``, ``encode_text``, a ViT ``visual`` with
    ``image_size``); ``tokenizer``: its open_clip tokenizer; ``input_mode``: ``"isolate"`` or
    ``"crop"`` (module docstring); ``proposals``: a ``ProposalSource`` or a registered name
    (default: the class-agnostic ``proposals``); ``prompt``: the text template for the noun phrase.
    """

    def __init__(
        self,
        model: nn.Module,
        tokenizer,
        input_mode: str = "isolate",
        proposals: ProposalSource | str | None = None,
        prompt: str = "a photo of the {}",
        num_threads: int | None = None,
    ) -> None:
        if not all(hasattr(model, name) for name in ("encode_image", "encode_text", "visual")):
            raise ValueError(f"model must be an open_clip CLIP model, got {type(model).__name__}")
        if input_mode not in INPUT_MODES:
            raise ValueError(f"input_mode must be one of {INPUT_MODES}, got {input_mode!r}")
        if not isinstance(prompt, str) or prompt.count("{}") != 1:
            raise ValueError(f"prompt must be a string with one '{{}}' for the noun phrase, got {prompt!r}")
        set_torch_threads(num_threads)
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.input_mode = input_mode
        self.prompt = prompt
        if proposals is None:
            proposals = ObjectProposer()
        elif isinstance(proposals, str):
            proposals = load_grounder(proposals)
        self.proposals = check_proposal_source(proposals)
        preprocess = open_clip.get_model_preprocess_cfg(model)
        size = model.visual.image_size
        self.input_size = int(size[0] if isinstance(size, (tuple, list)) else size)
        self._mean = torch.tensor(preprocess["mean"]).view(1, 3, 1, 1)
        self._std = torch.tensor(preprocess["std"]).view(1, 3, 1, 1)

    @classmethod
    def create(
        cls,
        arch: str = SIM_CLIP_ARCH,
        pretrained: str | Path | None = None,
        *,
        model_cfg: dict | None = None,
        input_mode: str | None = None,
        proposals: ProposalSource | str | None = None,
        device: str = "cpu",
        num_threads: int | None = None,
    ) -> ClipZeroShotGrounder:
        """The registry's ``clip-zeroshot``: the project's CLIP by default, or real open_clip weights.

        ``arch="hifics-sim-clip"`` (default): ``pretrained`` is the file written by
        ``hifics-sim pretrain-clip`` (default ``grounding/checkpoints/clip.safetensors``); input mode
        ``isolate``. Any other ``arch`` needs ``pretrained``: an open_clip tag or a local checkpoint
        (``model_cfg`` registers a custom config first); input mode ``crop``.
        """
        if arch == SIM_CLIP_ARCH:
            register_open_clip_config(SIM_CLIP_ARCH, SIM_CLIP_CONFIG)
            path = Path(pretrained) if pretrained is not None else DEFAULT_CHECKPOINT
            if not path.is_file():
                raise FileNotFoundError(
                    f"no project CLIP weights at {path}: train them with 'hifics-sim pretrain-clip --data DATA "
                    f"--out OUT' (DATA from 'hifics-sim export-dataset') and copy OUT/clip.safetensors to "
                    f"{DEFAULT_CHECKPOINT}, or pass pretrained=PATH; for real CLIP weights pass e.g. arch='ViT-B-16', "
                    "pretrained='openai' (or a local checkpoint file)"
                )
            model = _load_sim_clip(path, device)
            mode = input_mode or "isolate"
        else:
            if model_cfg is not None:
                register_open_clip_config(arch, model_cfg)
            if pretrained is None:
                raise ValueError(
                    f"arch {arch!r} needs pretrained=: an open_clip tag (e.g. 'openai') or a local checkpoint path"
                )
            pretrained = str(pretrained)
            quick_gelu = False
            if not Path(pretrained).is_file() and open_clip.get_model_config(arch) is not None:
                quick_gelu = bool(open_clip.get_pretrained_cfg(arch, pretrained).get("quick_gelu", False))
            model = create_clip(arch, pretrained, None, quick_gelu, device)
            mode = input_mode or "crop"
        return cls(model, open_clip.get_tokenizer(arch), mode, proposals, num_threads=num_threads)

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    def _images(self, rgb: np.ndarray, masks: Sequence[np.ndarray]) -> torch.Tensor:
        size = self.input_size
        if self.input_mode == "isolate":
            images = [isolate_rgb(rgb, mask, size) for mask in masks]
        else:
            images = [square_crop(rgb, mask, size) for mask in masks]
        batch = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float().div_(255.0)
        return ((batch - self._mean) / self._std).to(self.device)

    def score(self, rgb: np.ndarray, masks: Sequence[np.ndarray], query: str) -> np.ndarray:
        """Cosine similarity (len(masks),) between each masked object and the query's noun phrase."""
        rgb = check_rgb(rgb)
        text = self.prompt.format(noun_phrase(query))
        for i, mask in enumerate(masks):
            if np.shape(mask) != rgb.shape[:2] or not np.any(mask):
                raise ValueError(f"masks[{i}] must be a non-empty (H, W) mask of the image's shape {rgb.shape[:2]}")
        if not masks:
            return np.zeros(0)
        with torch.inference_mode():
            image_features = self.model.encode_image(self._images(rgb, masks), normalize=True)
            text_features = self.model.encode_text(self.tokenizer([text]).to(self.device), normalize=True)
            return (image_features @ text_features.T)[:, 0].float().cpu().numpy()

    def propose(
        self,
        rgb: np.ndarray,
        depth: np.ndarray | None = None,
        camera: Camera | None = None,
        k: int | None = None,
        query: str | None = None,
    ) -> list[np.ndarray]:
        """The source's proposals ranked by similarity to ``query`` (its own order when ``query`` is None)."""
        masks = self.proposals.propose(rgb, depth, camera, None, None)
        if query is not None and masks:
            order = np.argsort(-self.score(rgb, masks, query), kind="stable")
            masks = [masks[i] for i in order]
        return masks[: check_k(k, len(masks))]

    def predict(
        self, rgb: np.ndarray, query: str, depth: np.ndarray | None = None, camera: Camera | None = None
    ) -> np.ndarray:
        check_query(query)
        best = self.propose(rgb, depth, camera, k=1, query=query)
        return best[0] if best else np.zeros(check_rgb(rgb).shape[:2], bool)
