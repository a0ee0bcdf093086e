"""``HiFiCSConfig``: everything needed to rebuild a HiFi-CS model, stored in its checkpoint's metadata."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields

METADATA_KEY = "hifics_config"  # the safetensors metadata entry holding the config's JSON


@dataclass(frozen=True)
class HiFiCSConfig:
    """Everything needed to rebuild a HiFiCS model (stored in its checkpoint)."""

    arch: str  # open_clip model name
    open_clip_config: dict  # the open_clip model config registered under ``arch``
    pretrained: str | None  # open_clip tag or checkpoint path of the backbone; None = random init
    quick_gelu: bool  # forced QuickGELU (OpenAI weights on a non-quickgelu config)
    extract_layers: tuple[int, ...]  # 0-based vision block indices, increasing (the public code's indexing)
    reduce_dim: int  # D
    n_heads: int
    ff_dim: int
    dropout: float
    input_size: int  # square model input, a multiple of the patch size
    mean: tuple[float, float, float]  # CLIP normalisation
    std: tuple[float, float, float]
    film_all_blocks: bool = True  # False: the ablation with FiLM before the first block only
    complex_upsample: bool = False  # CLIPSeg's two-stage transposed convolution instead of one
    image_guided: bool = False  # refine complex_upsample's first stage with the input image's pixels
    text_tokens: bool = False  # the FiLM condition also reads the text tower's token states (film.TextTokenPool)
    attention_dropout: float | None = None  # dropout on the decoder's attention probabilities; None: ``dropout``
    sentence_encoder: str | None = None  # a pretrained sentence encoder appended to the text embedding
    image_prior: str | None = None  # a frozen ImageNet CNN whose features join every block's (image_prior.py)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> HiFiCSConfig:
        data = json.loads(text)
        expected = {f.name for f in fields(cls)}
        # checkpoints written before these options existed
        data.setdefault("film_all_blocks", True)
        data.setdefault("complex_upsample", False)
        data.setdefault("image_guided", False)
        data.setdefault("text_tokens", False)
        data.setdefault("attention_dropout", None)
        data.setdefault("sentence_encoder", None)
        data.setdefault("image_prior", None)
        if set(data) != expected:
            raise ValueError(f"HiFiCS config keys {sorted(data)} differ from the expected {sorted(expected)}")
        for key in ("extract_layers", "mean", "std"):
            data[key] = tuple(data[key])
        return cls(**data)
