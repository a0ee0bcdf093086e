"""The project's small CLIP (``hifics-sim-clip``): its open_clip architecture and the input it scores.

``hifics-sim pretrain-clip`` (``grounding.training.pretrain_clip``) trains it; ``clip-zeroshot`` scores object
proposals with it, each made into an image exactly as the training images were (``isolate_rgb``).
"""

from __future__ import annotations

import numpy as np

SIM_CLIP_ARCH = "hifics-sim-clip"
# A 4-block ViT at 320 px (20 x 20 patches of 16 px) and a 4-block text tower: ~50 ms per
# grounding on a 2-core CPU with the HiFi-CS decoder, small enough to train here.
SIM_CLIP_CONFIG = {
    "embed_dim": 128,
    "vision_cfg": {"image_size": 320, "layers": 4, "width": 192, "head_width": 64, "patch_size": 16, "mlp_ratio": 4.0},
    "text_cfg": {"context_length": 32, "vocab_size": 49408, "width": 128, "heads": 2, "layers": 4},
}
MASK_DILATION_PX = 4


def isolate_rgb(rgb: np.ndarray, mask: np.ndarray, size: int) -> np.ndarray:
    """``rgb`` (H, W, 3) with everything but ``mask`` (slightly dilated) painted the median colour, at size x size.

    The pretraining input, and what ``clip-zeroshot`` scores for each proposal with this CLIP.
    """
    import cv2

    kernel = np.ones((2 * MASK_DILATION_PX + 1,) * 2, np.uint8)
    keep = cv2.dilate(mask.astype(np.uint8), kernel) > 0
    background = np.median(rgb[::8, ::8].reshape(-1, 3), axis=0).astype(np.uint8)
    image = np.where(keep[..., None], rgb, background)
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
