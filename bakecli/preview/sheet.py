"""sheet.py: a contact sheet of preview panels, side by side under label bars."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .color import to_srgb8
from .font import bitmap_text
from .light import BACKDROP

#: Height of a panel's label bar in a sheet, pixels.
LABEL_HEIGHT = 20


def compose_sheet(panels: list[tuple[str, np.ndarray]], *, columns: int | None = None
                  ) -> np.ndarray:
    """Panels side by side, each under a label bar: (rows * (LABEL_HEIGHT + H),
    columns * W, 3) uint8. panels : (label, (H, W, 3) uint8) of one size. Up to 3 panels
    go in one row; more fill rows of 3 (or `columns`)."""
    if not panels:
        raise InputError("nothing to put on the sheet")
    h, w = panels[0][1].shape[:2]
    cols = columns or (len(panels) if len(panels) <= 3 else 3)
    rows = -(-len(panels) // cols)
    cell_h = h + LABEL_HEIGHT
    bar = to_srgb8(np.asarray(BACKDROP, np.float32) * 0.5)
    sheet = np.tile(bar, (rows * cell_h, cols * w, 1))
    for k, (label, img) in enumerate(panels):
        r, c = divmod(k, cols)
        y0, x0 = r * cell_h, c * w
        strip = sheet[y0:y0 + LABEL_HEIGHT, x0:x0 + w]
        strip[:] = draw_label(label, w, LABEL_HEIGHT, background=bar)
        sheet[y0 + LABEL_HEIGHT:y0 + cell_h, x0:x0 + w] = img
    return sheet


def draw_label(text: str, width: int, height: int, *,
               background: np.ndarray | None = None) -> np.ndarray:
    """A (height, width, 3) uint8 strip with `text` in light grey at its left.

    Uses OpenImageIO's render_text with its bundled DroidSans font when that works,
    else the built-in 5 x 7 bitmap font (`bitmap_text`), so a sheet never needs a font
    file from the system.
    """
    bg = np.zeros(3, np.uint8) if background is None else np.asarray(background, np.uint8)
    strip = np.tile(bg, (height, width, 1)).astype(np.float64)
    ink = np.array([222, 222, 222], np.float64)
    cover = _oiio_text(text, width, height)
    if cover is None:
        cover = bitmap_text(text, width, height)
    a = cover[..., None]
    return np.rint(strip * (1.0 - a) + ink * a).astype(np.uint8)


def _oiio_text(text: str, width: int, height: int) -> np.ndarray | None:
    """(height, width) float coverage of `text` drawn by OIIO, or None if it cannot."""
    try:
        import OpenImageIO as oiio

        buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 1, oiio.FLOAT))
        size = max(8, height - 7)
        ok = oiio.ImageBufAlgo.render_text(buf, 6, height - 6, text, size, "DroidSans",
                                           (1.0,))
        if not ok:
            return None
        cover = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(height, width)
    except Exception:  # no OIIO text support in this build: use the bitmap font
        return None
    return np.clip(cover, 0.0, 1.0) if text.strip() == "" or cover.max() > 0 else None
