"""Texture painters: product labels and fruit skins, drawn with numpy and cv2 (deterministic).

A painter is a frozen description; ``paint(rng)`` returns an RGB uint8 image whose rows run from
the top of the texture (v = 1) down, as PNG files and MuJoCo expect.  The base colour covers most
of every texture, so an object's dominant colour stays its colour word.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

RGB = tuple[float, float, float]
LABEL_SIZE = (256, 128)  # width (around a can), height: about square texels on a 6.6 x 12 cm can
SKIN_SIZE = (128, 64)  # around and pole to pole of a fruit
FONT = cv2.FONT_HERSHEY_DUPLEX


def _to_pixel(color: RGB) -> np.ndarray:
    return np.clip(np.asarray(color[:3]) * 255.0, 0, 255)


def _periodic_noise(rng: np.random.Generator, size: tuple[int, int], blur: float) -> np.ndarray:
    """Smooth noise in [-1, 1] of (height, width) that wraps around in u, so a fruit shows no seam."""
    width, height = size
    noise = rng.standard_normal((height, width)).astype(np.float32)
    pad = int(3 * blur) + 1
    wrapped = np.pad(noise, ((0, 0), (pad, pad)), mode="wrap")
    smooth = cv2.GaussianBlur(wrapped, (0, 0), blur, borderType=cv2.BORDER_REFLECT)[:, pad:-pad]
    return smooth / max(float(np.abs(smooth).max()), 1e-6)


@dataclass(frozen=True)
class Band:
    """A full-width horizontal stripe: centre height and thickness as fractions of the texture."""

    center: float
    width: float
    color: RGB


@dataclass(frozen=True)
class Label:
    """A printed label: base colour, stripes, and a brand word written ``repeats`` times across.

    Cylindrical parts repeat the word twice so that it reads from every side; box faces show it once.
    ``panel`` puts the word on a rounded sticker of that colour (a cleaner's label) instead of the base.
    """

    base: RGB
    text: str
    text_color: RGB
    bands: tuple[Band, ...] = ()
    repeats: int = 2
    text_height: float = 0.3  # fraction of the texture height
    text_center: float = 0.5  # height of the word's centre, fraction of the texture height
    panel: RGB | None = None
    size: tuple[int, int] = LABEL_SIZE

    def paint(self, rng: np.random.Generator) -> np.ndarray:
        width, height = self.size
        image = np.empty((height, width, 3), np.uint8)  # cv2 writes text into 8-bit images only
        image[:] = np.round(_to_pixel(self.base))
        for band in self.bands:
            top = round((1.0 - band.center - band.width / 2) * height)
            bottom = round((1.0 - band.center + band.width / 2) * height)
            image[max(top, 0) : max(bottom, 0)] = np.round(_to_pixel(band.color))
        cell = width / self.repeats
        scale = cv2.getFontScaleFromHeight(FONT, max(round(self.text_height * height), 4), 2)
        (text_w, text_h), _ = cv2.getTextSize(self.text, FONT, scale, 2)
        scale *= min(1.0, 0.85 * cell / max(text_w, 1))  # long words shrink to fit their cell
        (text_w, text_h), _ = cv2.getTextSize(self.text, FONT, scale, 2)
        thickness = max(1, round(scale * 1.6))
        centre_y = (1.0 - self.text_center) * height
        for k in range(self.repeats):
            centre_x = (k + 0.5) * cell
            if self.panel is not None:
                cv2.rectangle(
                    image,
                    (round(centre_x - text_w / 2 - 0.08 * cell), round(centre_y - text_h)),
                    (round(centre_x + text_w / 2 + 0.08 * cell), round(centre_y + text_h)),
                    tuple(float(c) for c in _to_pixel(self.panel)),
                    -1,
                    cv2.LINE_AA,
                )
            origin = (round(centre_x - text_w / 2), round(centre_y + text_h / 2))
            color = tuple(float(c) for c in _to_pixel(self.text_color))
            cv2.putText(image, self.text, origin, FONT, scale, color, thickness, cv2.LINE_AA)
        return image


@dataclass(frozen=True)
class Skin:
    """A natural surface: base colour with smooth mottling, an optional blush, and speckles
    (an apple's lenticels, a banana's spots, an orange's pores, a kiwi's fuzz)."""

    base: RGB
    mottle: float = 0.08  # relative brightness variation
    blush: RGB | None = None
    blush_amount: float = 0.0  # largest blend towards the blush colour
    speckle: RGB | None = None
    speckles: int = 0
    stripes: float = 0.0  # vertical streaks (apples), relative strength
    size: tuple[int, int] = SKIN_SIZE

    def paint(self, rng: np.random.Generator) -> np.ndarray:
        width, height = self.size
        image = np.empty((height, width, 3), np.float32)
        image[:] = _to_pixel(self.base)
        image *= (1.0 + self.mottle * _periodic_noise(rng, self.size, 4.0))[..., None]
        if self.stripes:
            streaks = _periodic_noise(rng, (width, 1), 1.0)[0]
            image *= (1.0 + self.stripes * streaks)[None, :, None]
        if self.blush is not None:
            mask = np.clip(_periodic_noise(rng, self.size, 10.0), 0.0, 1.0) * self.blush_amount
            image = image * (1.0 - mask[..., None]) + _to_pixel(self.blush) * mask[..., None]
        if self.speckle is not None and self.speckles:
            color = tuple(float(c) for c in _to_pixel(self.speckle))
            xs = rng.integers(0, width, self.speckles)
            # Fewer speckles near the poles, where a texel covers less skin.
            ys = (np.arccos(rng.uniform(-1.0, 1.0, self.speckles)) / np.pi * (height - 1)).astype(int)
            for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
                cv2.circle(image, (x, y), 0, color, -1)
        return np.clip(image, 0, 255).astype(np.uint8)


Painter = Label | Skin
