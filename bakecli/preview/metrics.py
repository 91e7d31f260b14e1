"""metrics.py: how close a preview's render is to the high-poly's (PSNR, mean error)."""

from __future__ import annotations

import math

import numpy as np


def similarity(image: np.ndarray, mask: np.ndarray, reference: np.ndarray,
               ref_mask: np.ndarray) -> dict[str, float | int | None]:
    """How close `image` is to `reference`, over the pixels where either shows the object.

    image, reference : (H, W, 3) uint8 sRGB (what is written and seen). mask, ref_mask :
    (H, W) bool. Returns {"psnr_db": 10 log10(1 / MSE) with values in [0, 1] (None when
    the images are equal there), "mean_error": mean absolute difference per channel in
    8-bit levels (0..255), "pixels": how many pixels were compared}.
    """
    sel = mask | ref_mask
    count = int(sel.sum())
    if count == 0:
        return {"psnr_db": None, "mean_error": 0.0, "pixels": 0}
    a = image[sel].astype(np.float64)
    b = reference[sel].astype(np.float64)
    diff = a - b
    mse = float(np.mean((diff / 255.0) ** 2))
    psnr = None if mse == 0 else 10.0 * math.log10(1.0 / mse)
    return {"psnr_db": psnr, "mean_error": float(np.mean(np.abs(diff))), "pixels": count}
