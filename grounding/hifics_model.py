"""HiFi-CS: a frozen open_clip ViT (image and text towers) with the hierarchical-FiLM decoder of ``film.py``.

``HiFiCS.from_open_clip`` builds it on any open_clip ViT: a built-in architecture name, one registered
with ``open_clip.add_model_config``, or a config dict (``model_cfg``, registered here). Weights come
from an open_clip tag (downloaded the normal open_clip way), a local checkpoint file, or nowhere
(random init, for tests and for training a backbone from scratch).

``HiFiCS.save`` writes one safetensors file: the decoder (and, on request, the backbone) with the
whole build recipe (``HiFiCSConfig``, ``hifics_config.py``) in the file's metadata, so ``HiFiCS.load``
rebuilds the model without network when the backbone is inside the file. The grounder around a model is
``grounding.hifics.HiFiCSGrounder``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import open_clip
import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import save_file
from torch import nn

from grounding.base import check_query, check_rgb
from grounding.film import HiFiCSDecoder
from grounding.hifics_config import METADATA_KEY, HiFiCSConfig
from grounding.image_prior import ImagePrior
from grounding.open_clip_glue import create_clip, register_open_clip_config, weights_loaded_next
from grounding.sentence_encoder import SentenceEncoder


class HiFiCS(nn.Module):
    """Frozen open_clip towers + trainable ``HiFiCSDecoder``; ``forward`` gives per-pixel logits."""

    def __init__(self, clip_model: nn.Module, tokenizer, config: HiFiCSConfig):
        super().__init__()
        visual = getattr(clip_model, "visual", None)
        if not isinstance(visual, open_clip.transformer.VisionTransformer):
            raise ValueError(f"HiFi-CS needs an open_clip ViT image tower; {config.arch!r} has {type(visual).__name__}")
        depth = len(visual.transformer.resblocks)
        layers = config.extract_layers
        if not layers or list(layers) != sorted(set(layers)) or layers[0] < 0 or layers[-1] >= depth:
            raise ValueError(
                f"extract_layers must be increasing 0-based block indices in [0, {depth - 1}] for {config.arch!r}, "
                f"got {layers}"
            )
        patch = visual.patch_size[0]
        if visual.patch_size[0] != visual.patch_size[1] or config.input_size % patch:
            raise ValueError(
                f"input_size must be a multiple of the patch size {visual.patch_size}, got {config.input_size}"
            )
        self.config = config
        self.clip = clip_model
        self.tokenizer = tokenizer
        for parameter in self.clip.parameters():
            parameter.requires_grad_(False)
        self.clip.eval()
        self.grid = (config.input_size // patch, config.input_size // patch)
        token_width = None
        if config.text_tokens:
            text_tower = getattr(clip_model, "transformer", None)
            if getattr(clip_model, "token_embedding", None) is None or text_tower is None:
                raise ValueError(f"text_tokens needs open_clip's CLIP text tower; {config.arch!r} has none")
            token_width = int(text_tower.width)
        self.sentence_encoder = SentenceEncoder(config.sentence_encoder) if config.sentence_encoder else None
        # Random weights until loaded: HiFiCS.load restores them from the checkpoint, train-grounder from
        # torchvision's file (image_prior.load_image_prior_weights).
        self.image_prior = ImagePrior(config.image_prior, config.mean, config.std) if config.image_prior else None
        if self.image_prior is not None and self.image_prior.spec.stride != patch:
            raise ValueError(
                f"image prior {config.image_prior!r}: the ViT's patch size must be the prior's stride "
                f"{self.image_prior.spec.stride}, so that its map lies on the patch grid; {config.arch!r} has {patch}"
            )
        text_dim = int(config.open_clip_config["embed_dim"])
        self.decoder = HiFiCSDecoder(
            vision_width=self.activation_width,
            text_dim=text_dim + (self.sentence_encoder.dim if self.sentence_encoder else 0),
            num_layers=len(layers),
            patch_size=patch,
            reduce_dim=config.reduce_dim,
            n_heads=config.n_heads,
            ff_dim=config.ff_dim,
            dropout=config.dropout,
            film_all_blocks=config.film_all_blocks,
            complex_upsample=config.complex_upsample,
            image_guided=config.image_guided,
            text_token_width=token_width,
            attention_dropout=config.attention_dropout,
        )
        self.register_buffer("mean", torch.tensor(config.mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(config.std).view(1, 3, 1, 1), persistent=False)

    @classmethod
    def from_open_clip(
        cls,
        arch: str,
        pretrained: str | None = None,
        extract_layers: Sequence[int] = (1, 3, 5, 7, 9),
        reduce_dim: int = 64,
        *,
        model_cfg: dict | None = None,
        input_size: int = 352,
        n_heads: int = 4,
        ff_dim: int = 2048,
        dropout: float = 0.1,
        seed: int = 0,
        device: str = "cpu",
        film_all_blocks: bool = True,
        complex_upsample: bool = False,
        image_guided: bool = False,
        text_tokens: bool = False,
        attention_dropout: float | None = None,
        sentence_encoder: str | None = None,
        image_prior: str | None = None,
    ) -> HiFiCS:
        """Build HiFi-CS on the open_clip ViT ``arch`` (``model_cfg`` registers a custom config first).

        ``pretrained``: an open_clip tag (e.g. ``"openai"``), a local checkpoint path, or None for a
        random-init backbone. ``seed`` fixes the decoder's (and a random backbone's) initial weights.
        For a local OpenAI checkpoint use a ``-quickgelu`` arch; with the ``openai`` tag QuickGELU is set
        automatically. ``sentence_encoder`` (a name of ``grounding.sentence_encoder.SENTENCE_ENCODERS``)
        appends that frozen pretrained encoder's embedding to the text embedding the decoder reads;
        ``image_prior`` (a name of ``grounding.image_prior.IMAGE_PRIORS``) appends that frozen CNN's features
        to every extracted block (its weights start random: load them with ``load_image_prior_weights``).
        """
        if model_cfg is not None:
            register_open_clip_config(arch, model_cfg)
        quick_gelu = False
        if pretrained is not None and not Path(pretrained).is_file():
            quick_gelu = bool(open_clip.get_pretrained_cfg(arch, pretrained).get("quick_gelu", False))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            clip_model = create_clip(arch, pretrained, input_size, quick_gelu, device)
            preprocess = open_clip.get_model_preprocess_cfg(clip_model)
            config = HiFiCSConfig(
                arch=arch,
                open_clip_config=open_clip.get_model_config(arch),
                pretrained=pretrained,
                quick_gelu=quick_gelu,
                extract_layers=tuple(int(i) for i in extract_layers),
                reduce_dim=reduce_dim,
                n_heads=n_heads,
                ff_dim=ff_dim,
                dropout=dropout,
                input_size=input_size,
                mean=tuple(float(v) for v in preprocess["mean"]),
                std=tuple(float(v) for v in preprocess["std"]),
                film_all_blocks=film_all_blocks,
                complex_upsample=complex_upsample,
                image_guided=image_guided,
                text_tokens=text_tokens,
                attention_dropout=attention_dropout,
                sentence_encoder=sentence_encoder,
                image_prior=image_prior,
            )
            model = cls(clip_model, open_clip.get_tokenizer(arch), config)
        return model.to(device)

    @property
    def device(self) -> torch.device:
        return self.mean.device

    @property
    def activation_width(self) -> int:
        """W of ``encode_image``'s activations: the ViT's width, plus the image prior's channels if any."""
        return int(self.clip.visual.transformer.width) + (self.image_prior.width if self.image_prior else 0)

    def train(self, mode: bool = True) -> HiFiCS:
        super().train(mode)
        self.clip.eval()  # the backbone stays frozen, dropout-free
        if self.image_prior is not None:
            self.image_prior.eval()
        return self

    def preprocess(self, rgbs: Sequence[np.ndarray]) -> torch.Tensor:
        """(B, 3, S, S) normalised model input from (H, W, 3) uint8 images of any size (aspect not kept)."""
        size = (self.config.input_size, self.config.input_size)
        batch = []
        for i, rgb in enumerate(rgbs):
            # A copy: images read by PIL are read-only arrays, which torch.from_numpy warns about.
            image = torch.from_numpy(np.array(check_rgb(rgb, f"rgbs[{i}]"))).to(self.device)
            image = image.permute(2, 0, 1)[None].float() / 255.0
            if image.shape[2:] != size:
                image = F.interpolate(image, size=size, mode="bilinear", align_corners=False, antialias=True)
            batch.append(image)
        return (torch.cat(batch) - self.mean) / self.std

    @torch.no_grad()
    def encode_image(self, images: torch.Tensor) -> torch.Tensor:
        """Activations (B, K, 1 + N, W) of the extract_layers blocks (class token first) for model input.

        With an image prior, each block's W channels are followed by the prior's (the same for every block).
        """
        out = self.clip.visual.forward_intermediates(
            images,
            indices=list(self.config.extract_layers),
            stop_early=True,
            intermediates_only=True,
            output_fmt="NLC",
            output_extra_tokens=True,
        )
        blocks = [
            torch.cat([prefix, tokens], dim=1)
            for prefix, tokens in zip(out["image_intermediates_prefix"], out["image_intermediates"], strict=True)
        ]
        if self.image_prior is not None:
            prior = self.image_prior(images, self.grid)
            blocks = [torch.cat([block, prior], dim=2) for block in blocks]
        return torch.stack(blocks, dim=1)

    @torch.no_grad()
    def encode_text(self, texts: Sequence[str]) -> torch.Tensor:
        """Text embeddings (B, embed_dim), unnormalised as in the public code; with a sentence encoder,
        (B, embed_dim + its dim): the CLIP embedding, then the sentence encoder's."""
        return self.text_embedding(texts)

    def text_embedding(self, texts: Sequence[str]) -> torch.Tensor:
        """``encode_text`` with autograd on: what a run that tunes the text tower (``text_parameters``) reads."""
        return self._with_sentence_embedding(texts, self.clip.encode_text(self._tokens(texts)).float())

    def text_parameters(self) -> list[nn.Parameter]:
        """The CLIP text tower's weights: every backbone parameter outside the image tower and the logit scale."""
        return [
            p
            for name, p in self.clip.named_parameters()
            if not name.startswith(("visual.", "logit_scale", "logit_bias"))
        ]

    def _with_sentence_embedding(self, texts: Sequence[str], embedding: torch.Tensor) -> torch.Tensor:
        if self.sentence_encoder is None:
            return embedding
        return torch.cat([embedding, self.sentence_encoder.encode(texts).to(embedding.device)], dim=1)

    def _tokens(self, texts: Sequence[str]) -> torch.Tensor:
        if isinstance(texts, str):
            raise ValueError("texts must be a sequence of strings, not one string")
        for i, text in enumerate(texts):
            check_query(text, f"texts[{i}]")
        return self.tokenizer(list(texts)).to(self.device)

    @torch.no_grad()
    def encode_text_states(self, texts: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        """The text tower's final token states (B, L, W) float32 and which are real tokens (B, L) bool."""
        return self._encode_text_and_states(texts)[1]

    @torch.no_grad()
    def _encode_text_and_states(self, texts: Sequence[str]) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """``encode_text`` and ``encode_text_states`` from one pass of the text tower."""
        tokens = self._tokens(texts)
        # The token states are the output of the tower's last layer norm, just before open_clip pools them.
        captured: list[torch.Tensor] = []
        hook = self.clip.ln_final.register_forward_hook(lambda _module, _inputs, output: captured.append(output))
        try:
            embedding = self.clip.encode_text(tokens)
        finally:
            hook.remove()
        embedding = self._with_sentence_embedding(texts, embedding.float())
        return embedding, (captured[0].float(), tokens != 0)  # open_clip's tokenizer pads with 0

    def decode(
        self,
        activations: torch.Tensor,
        text: torch.Tensor,
        images: torch.Tensor | None = None,
        text_states: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> torch.Tensor:
        """Logits (B, 1, S, S) from ``encode_image`` activations and ``encode_text`` embeddings.

        ``images`` (the ``preprocess`` output the activations came from) is needed by, and only used
        by, an ``image_guided`` decoder; ``text_states`` (``encode_text_states``) by a ``text_tokens`` one.
        """
        if self.config.image_guided and images is None:
            raise ValueError("this model's decoder is image_guided: pass the preprocessed images to decode")
        if self.config.text_tokens and text_states is None:
            raise ValueError("this model's decoder reads text tokens: pass encode_text_states(texts) to decode")
        guide = images.float() if self.config.image_guided else None
        states = (text_states[0].float(), text_states[1]) if self.config.text_tokens else None
        return self.decoder(activations.float(), text.float(), self.grid, guide, states)

    def forward(self, images: torch.Tensor, texts: Sequence[str]) -> torch.Tensor:
        return self.decode_texts(self.encode_image(images), images, texts)

    def decode_texts(self, activations: torch.Tensor, images: torch.Tensor, texts: Sequence[str]) -> torch.Tensor:
        """``forward`` from the images' ``encode_image`` activations: the text tower, then the decoder."""
        if self.config.text_tokens:
            text, states = self._encode_text_and_states(texts)
        else:
            text, states = self.encode_text(texts), None
        return self.decode(activations, text, images, states)

    def backbone_fingerprint(self) -> str:
        """A digest of the frozen backbone's weights and of what is extracted (keys training runs)."""
        return self._weights_digest(lambda key: True, extracted=True)

    def image_fingerprint(self) -> str:
        """A digest of the image tower and of what is extracted: keys a feature cache's image activations."""
        return self._weights_digest(lambda key: key.startswith("visual."), extracted=True)

    def text_fingerprint(self) -> str:
        """A digest of the text tower (every backbone weight outside ``visual.``, and the sentence encoder's
        name and package version if any): keys cached text features."""
        digest = self._weights_digest(lambda key: not key.startswith("visual."), extracted=False)
        if self.sentence_encoder is None:
            return digest
        encoder = f"{self.sentence_encoder.name}=={self.sentence_encoder.version}"
        return hashlib.blake2b(f"{digest}+{encoder}".encode(), digest_size=16).hexdigest()

    def _weights_digest(self, include: Callable[[str], bool], extracted: bool) -> str:
        digest = hashlib.blake2b(digest_size=16)
        if extracted:
            digest.update(json.dumps([self.config.extract_layers, self.config.input_size]).encode())
        weights = dict(self.clip.state_dict())
        if self.image_prior is not None:  # an image prior counts as part of the image tower
            weights.update({f"visual.prior.{k}": v for k, v in self.image_prior.state_dict().items()})
        for key, tensor in sorted(weights.items()):
            if include(key):
                digest.update(key.encode())
                digest.update(tensor.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
        return digest.hexdigest()

    def save(self, path: str | Path, include_backbone: bool = False, half: bool = False) -> Path:
        """Write a ``.safetensors`` checkpoint: decoder weights (+ backbone) and the config as metadata.

        ``half`` stores float16 weights (loaded back as float32). Without ``include_backbone`` the file
        refers to ``config.pretrained`` for the backbone, so a random-init backbone must be included.
        """
        path = Path(path)
        if path.suffix != ".safetensors":
            raise ValueError(f"checkpoint path must end in .safetensors, got {path}")
        if not include_backbone and self.config.pretrained is None:
            raise ValueError("this model's backbone is randomly initialised: save it with include_backbone=True")
        tensors = {f"decoder.{k}": v for k, v in self.decoder.state_dict().items()}
        if self.image_prior is not None:  # always: a few MB, and the file then needs no weights file to load
            tensors.update({f"image_prior.{k}": v for k, v in self.image_prior.state_dict().items()})
        if include_backbone:
            tensors.update({f"clip.{k}": v for k, v in self.clip.state_dict().items()})
        dtype = torch.float16 if half else torch.float32
        tensors = {
            k: v.detach().to("cpu", dtype if v.is_floating_point() else v.dtype).contiguous()
            for k, v in tensors.items()
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(".tmp")
        save_file(tensors, str(temporary), metadata={METADATA_KEY: self.config.to_json()})
        os.replace(temporary, path)
        return path

    @classmethod
    def load(cls, path: str | Path, pretrained: str | None = None, device: str = "cpu") -> HiFiCS:
        """Rebuild a model saved by ``save``; ``pretrained`` overrides the recorded backbone source.

        Needs no network when the backbone is in the file or ``pretrained`` is a local file.
        """
        path = Path(path)
        if not path.is_file():
            # "no checkpoint at DIR" reads as "the folder lacks one": say what the path is instead
            what = "is a folder, not a .safetensors file" if path.is_dir() else "does not exist"
            raise FileNotFoundError(f"HiFiCS checkpoint {str(path)!r} {what}")
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata() or {}
            if METADATA_KEY not in metadata:
                raise ValueError(f"{path} is not a HiFiCS checkpoint (no {METADATA_KEY!r} metadata)")
            tensors = {key: handle.get_tensor(key).float() for key in handle.keys()}
        config = HiFiCSConfig.from_json(metadata[METADATA_KEY])
        register_open_clip_config(config.arch, config.open_clip_config)
        backbone = {k.removeprefix("clip."): v for k, v in tensors.items() if k.startswith("clip.")}
        if backbone and pretrained is not None:
            raise ValueError(f"{path} holds its backbone weights; pretrained={pretrained!r} would be ignored")
        source = None if backbone else (pretrained or config.pretrained)
        if not backbone and source is None:
            raise ValueError(f"{path} holds no backbone weights and records no source: pass pretrained=TAG_OR_PATH")
        with weights_loaded_next() if backbone else contextlib.nullcontext():
            clip_model = create_clip(config.arch, source, config.input_size, config.quick_gelu, "cpu")
        if backbone:
            clip_model.load_state_dict(backbone)
        model = cls(clip_model, open_clip.get_tokenizer(config.arch), config)
        model.decoder.load_state_dict(
            {k.removeprefix("decoder."): v for k, v in tensors.items() if k.startswith("decoder.")}
        )
        if model.image_prior is not None:
            model.image_prior.load_state_dict(
                {k.removeprefix("image_prior."): v for k, v in tensors.items() if k.startswith("image_prior.")}
            )
        return model.to(device)
