"""heightmap.py: tangent-space normal maps from height maps, and reading height maps.

The recipe is D3DXComputeNormalMap's: the surface z = h(x, y) over the texture has the
tangents T_x = (1, 0, dh/dx) and T_y = (0, 1, dh/dy), and its normal is

    n = normalize(T_x x T_y) = normalize(-dh/dx, -dh/dy, 1)

in the tangent frame of the UV square (+X = +U, +Y = +V, +Z out of the surface), which is
what a tangent-space normal map holds.

Units and directions (the project's conventions):
- Row 0 of an image is the top of the texture (v = 1); column 0 is u = 0. +Y of the normal
  follows +V, i.e. points *up* the image, so dh/dy is the row above minus the row below.
- A map of W x H texels spans ``extent = (width, height)`` object units (default the 1 x 1
  UV square), so one texel is dx = width / W by dy = height / H object units.
- Heights are object units times ``strength`` (a float height map holds object units; an
  8/16-bit map reads as 0..1 unless it stores its range, see `read_height_map`).
"""

from __future__ import annotations

import os

import numpy as np

from .errors import InputError
from .mapfile import MapFile, read_map
from .settings import HEIGHT_METHODS as METHODS
from .settings import WRAP_DEFAULT

#: Smallest texel and largest map extent (object units) `height_to_normal` accepts: a
#: texel of 1e-300 made every slope overflow to inf and the normals NaN.
MIN_TEXEL = 1e-30
MAX_EXTENT = 1e30


def height_to_normal(
    height: np.ndarray,
    *,
    strength: float = 1.0,
    extent: tuple[float, float] = (1.0, 1.0),
    wrap: bool = WRAP_DEFAULT,
    method: str = "central",
    y_down: bool = False,
    bordered: bool = False,
) -> np.ndarray:
    """Tangent-space unit normals of the height field `height`, by finite differences.

    Parameters
    ----------
    height : (H, W) float
        Heights, row 0 = top of the texture (v = 1). Multiplied by `strength` first.
    strength : float
        Scale of the heights (the D3DX "amplitude"); 0 gives a flat map (0, 0, 1).
    extent : (float, float)
        (width, height) of the area the map covers, object units; dx = extent[0] / W,
        dy = extent[1] / H.
    wrap : bool
        Neighbours of border texels from the opposite border (a tiling texture, and the
        repeat addressing engines sample with: the default, `settings.WRAP_DEFAULT`); if
        False (clamp) the edge texel is repeated, so a border derivative is one-sided and halved:
        (h[1] - h[0]) / (2 dx).
    method : "central" or "sobel"
        central: dh/dx = (h[x+1] - h[x-1]) / (2 dx), dh/dy = (h[row-1] - h[row+1]) / (2 dy)
        (row - 1 is the row above, +V). sobel: the 3 x 3 Sobel kernel divided by 8 dx
        (resp. 8 dy), the same derivative scale as central differences smoothed across by
        (1, 2, 1) / 4.
    y_down : bool
        DirectX convention: flip the green (Y) component.
    bordered : bool
        `height` is (H + 2, W + 2): the map with a border of one texel around it, its
        neighbours' texels (a UDIM tile's, `udim.with_neighbours`); `wrap` is then
        unused, and the normals are the inner (H, W).

    Returns
    -------
    (H, W, 3) float32
        Unit normals (x, y, z), z > 0.
    """
    h = np.asarray(height, dtype=np.float64)
    if bordered:
        if h.ndim != 2 or min(h.shape) < 3:
            raise InputError(f"a bordered height map must be at least 3x3, got shape "
                             f"{h.shape}")
        inner, h = h, h[1:-1, 1:-1]
    if h.ndim != 2 or h.size == 0:
        raise InputError(f"height map must be a non-empty (H, W) array, got shape {h.shape}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    ex, ey = (float(e) for e in extent)
    if not (ex > 0 and ey > 0 and np.isfinite(ex) and np.isfinite(ey)):
        raise InputError(f"extent {extent!r} must be two positive sizes in object units")
    rows, cols = h.shape
    dx, dy = ex / cols, ey / rows
    if not (MIN_TEXEL <= min(dx, dy) and max(ex, ey) <= MAX_EXTENT):
        raise InputError(f"extent {ex:g}x{ey:g} cannot encode slopes: a texel must be at "
                         f"least {MIN_TEXEL:g} and the map at most {MAX_EXTENT:g} object "
                         f"units across (here {min(dx, dy):g})")
    p = (inner if bordered else np.pad(h, 1, mode="wrap" if wrap else "edge")) * float(
        strength)
    # p[1 + i, 1 + j] is texel (i, j); these are its neighbours
    right, left = p[1:-1, 2:], p[1:-1, :-2]
    above, below = p[:-2, 1:-1], p[2:, 1:-1]
    if method == "central":
        dhdx = (right - left) / (2.0 * dx)
        dhdy = (above - below) / (2.0 * dy)
    else:
        # Sobel: (1, 2, 1) weights across the difference direction, total 4, times the
        # central difference's 2 texels: 8 texels of denominator
        gx = (p[:-2, 2:] + 2.0 * right + p[2:, 2:]) - (p[:-2, :-2] + 2.0 * left + p[2:, :-2])
        gy = (p[:-2, :-2] + 2.0 * above + p[:-2, 2:]) - (p[2:, :-2] + 2.0 * below + p[2:, 2:])
        dhdx = gx / (8.0 * dx)
        dhdy = gy / (8.0 * dy)
    n = np.stack([-dhdx, -dhdy, np.ones_like(dhdx)], axis=-1)
    if not np.isfinite(n).all():  # heights x strength near float64's limit
        raise InputError("the slopes overflow (heights x --strength too large for the "
                         "extent); scale the heights down")
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    steep = ~np.isfinite(length[..., 0])
    if steep.any():  # squares overflowed: divide those by their largest component first
        n[steep] /= np.abs(n[steep]).max(axis=-1, keepdims=True)
        length[steep] = np.linalg.norm(n[steep], axis=-1, keepdims=True)
    n /= length
    if y_down:
        n[..., 1] = -n[..., 1]
    return n.astype(np.float32)


#: Bytes a texel `height_to_normal` needs (float64 heights, padded copy, slopes,
#: normals and their lengths; a 4096 map peaked at 95 bytes a texel with its decoding):
#: height2normal refuses a height map this would not fit for, before decoding it.
NORMALS_BYTES_PER_TEXEL = 96


def read_height_map(path: str | os.PathLike, *,
                    height_range: tuple[float, float] | None = None,
                    work_per_texel: int = 0) -> tuple[np.ndarray, MapFile]:
    """Read a height map with `mapfile.read_map`: ((H, W) float32 heights, the `MapFile`).

    - EXR (float): the raw values, object units.
    - 8/16-bit PNG: codes / (2^bits - 1), i.e. 0..1 (`MapFile.units` "normalised"). If
      the file carries the metadata ``bakecli:height_range`` = [lo, hi] (a height PNG
      written by ``bakecli bake``), or else `height_range` is given, the 0..1 values are
      mapped back to lo + v * (hi - lo) object units, undoing the bake's normalisation.

    Only the first channel is read (R, or Y of a one-channel file). Row 0 is the top of
    the texture (v = 1). `work_per_texel`: bytes a texel the caller needs beyond the map
    (`mapfile.read_map`). Raises `InputError` naming the file when it is missing,
    unreadable, too large for the memory, not a height map or holds non-finite values.
    """
    m = read_map(path, kind="height", height_range=height_range,
                 work_per_texel=work_per_texel)
    height = m.values
    if not np.isfinite(height).all():
        bad = int((~np.isfinite(height)).sum())
        raise InputError(f"height map has {bad} NaN or infinite texels", path)
    return height, m
