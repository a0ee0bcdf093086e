"""Small image-composition helpers for the pictures the CLI writes."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np


def label(image: np.ndarray, text: str, origin: tuple[int, int] = (8, 22), scale: float = 0.6) -> np.ndarray:
    """Draw ``text`` on a dark box so it reads on any background; returns a copy."""
    out = np.ascontiguousarray(image.copy())
    (width, height), baseline = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = origin
    cv2.rectangle(out, (x - 4, y - height - 4), (x + width + 4, y + baseline + 2), (20, 20, 20), -1)
    cv2.putText(out, text, origin, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def hstack_images(images: Sequence[np.ndarray], height: int | None = None) -> np.ndarray:
    """Place RGB images side by side, scaled to a common height."""
    height = height or max(image.shape[0] for image in images)
    scaled = [
        cv2.resize(image, (round(image.shape[1] * height / image.shape[0]), height), interpolation=cv2.INTER_AREA)
        if image.shape[0] != height
        else image
        for image in images
    ]
    return np.concatenate(scaled, axis=1)


def text_panel(lines: Sequence[str], width: int, line_height: int = 24, scale: float = 0.55) -> np.ndarray:
    """A dark panel with one line of text per entry (for captions under a figure)."""
    panel = np.full((line_height * len(lines) + 12, width, 3), 30, dtype=np.uint8)
    for row, line in enumerate(lines):
        cv2.putText(
            panel, line, (10, 20 + row * line_height), cv2.FONT_HERSHEY_SIMPLEX, scale, (235, 235, 235), 1, cv2.LINE_AA
        )
    return panel


def outline_mask(image: np.ndarray, mask: np.ndarray, color: tuple[int, int, int] = (0, 255, 0)) -> np.ndarray:
    """Draw the contour of a boolean mask on a copy of ``image``."""
    out = np.ascontiguousarray(image.copy())
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(out, contours, -1, color, 2)
    return out


MASK_TINT = (40, 120, 255)  # predicted masks: blue, beside the green outline of the true target


def tint_mask(image: np.ndarray, mask: np.ndarray, color: tuple[int, int, int] = MASK_TINT) -> np.ndarray:
    """A copy of ``image`` with the pixels of a boolean ``mask`` blended 55 % towards ``color``."""
    out = image.astype(np.float32)
    chosen = mask.astype(bool)
    out[chosen] = 0.45 * out[chosen] + 0.55 * np.asarray(color, dtype=np.float32)
    return out.astype(np.uint8)


def save_png(path: str, image: np.ndarray) -> None:
    """Write an RGB uint8 array as PNG, creating parent folders."""
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
