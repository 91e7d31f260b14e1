"""raydebug.py: what --debug-rays records per texel, and the one table that says it.

Two maps, written beside the bake's maps whatever --format says (names: outnames.py):

- ``<low stem>_rays.png``, 8-bit RGB: each texel's code (`debug_codes`) in its colour
  (`CODES`). Red and yellow show where --front / --rear or the cage are too short;
  magenta where rays start inside the high-poly.
- ``<low stem>_raylength.exr``, float32: the mean reach of the texel's rays in object
  units (front + rear, or the cage distance + rear), 0 where no UV covers the texel,
  recorded by the tiles as they trace (`tiles.mean_reach`).

The codes are 0 (no UV), 1 (all hit), 2 (some missed), 3 (all missed), plus 4 when a hit
was on a back face: 4 and 7 cannot happen (a back-face hit is a hit).
"""

from __future__ import annotations

import numpy as np

#: code -> (name in --json and the map's metadata, colour name, 8-bit RGB, meaning).
CODES = {
    0: ("no_uv", "black", (0, 0, 0), "no UV"),
    1: ("all_hit", "green", (0, 200, 0), "all rays hit"),
    2: ("some_missed", "yellow", (255, 220, 0), "some rays missed"),
    3: ("all_missed", "red", (255, 0, 0), "all rays missed"),
    5: ("all_hit_backface", "magenta", (255, 0, 255), "all hit, some on back faces"),
    6: ("some_missed_backface", "purple", (128, 0, 255), "some missed, some on back faces"),
}
#: What each code means, by name (the JSON summary's keys).
DEBUG_CODES = {code: name for code, (name, _, _, _) in CODES.items()}
#: (8, 3) uint8 colour of each code; the codes that cannot happen get 0's and 3's.
DEBUG_RAY_COLOURS = np.array(
    [CODES.get(c, CODES[{4: 0, 7: 3}.get(c, 0)])[2] for c in range(8)], np.uint8)
#: The colour legend stored in the rays map's metadata.
DEBUG_RAY_LEGEND = "; ".join(f"{colour}: {meaning}" for _, colour, _, meaning in CODES.values())


def debug_codes(texel: np.ndarray, ok: np.ndarray, back: np.ndarray, n_tex: int
                ) -> np.ndarray:
    """(n_tex,) uint8 code per texel of a tile (see `CODES`) from its samples: texel (n,)
    the texel of each ray, ok (n,) bool its hit, back (n,) bool a hit on a back face."""
    n_ok = np.bincount(texel[ok], minlength=n_tex)
    n_all = np.bincount(texel, minlength=n_tex)
    n_back = np.bincount(texel[ok & back], minlength=n_tex)
    code = np.zeros(n_tex, np.uint8)
    code[n_all > 0] = 2
    code[(n_all > 0) & (n_ok == n_all)] = 1
    code[(n_all > 0) & (n_ok == 0)] = 3
    code[n_back > 0] += 4
    return code


def debug_counts(codes: np.ndarray) -> dict[str, int]:
    """Texels per debug code, by name (codes that do not occur are left out)."""
    n = np.bincount(codes.ravel(), minlength=8)
    return {name: int(n[c]) for c, name in DEBUG_CODES.items() if n[c]}
