"""color.py: a preview's colours as 8-bit sRGB codes and back.

A preview is a picture for people, not a map: it is the only image bakecli writes
sRGB-encoded.
"""

from __future__ import annotations

import numpy as np


def to_srgb8(color: np.ndarray) -> np.ndarray:
    """Linear colours in [0, 1] (clipped) -> 8-bit sRGB codes (IEC 61966-2-1 curve)."""
    c = np.clip(np.asarray(color, np.float64), 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.rint(s * 255.0).astype(np.uint8)


def srgb8_to_linear(code: np.ndarray) -> np.ndarray:
    """The inverse of `to_srgb8` for codes 0..255 (float64 linear values)."""
    s = np.asarray(code, np.float64) / 255.0
    return np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)
