"""convert.py: object-space <-> tangent-space normal maps, for a given low-poly.

A normal map is only meaningful in the space it was baked in. `convert_normal_map`
re-expresses every texel of a map in the other space, using the low-poly's MikkTSpace
frame at that texel (bakecli.frames), exactly as a bake would have:

- object -> tangent: ``t = object_to_tangent(n, N, T, B)`` (the exact inverse of the
  MikkTSpace decode), green negated for DirectX (`y_down`);
- tangent -> object: ``n = normalize(t.x T + t.y B + t.z N)`` (the decode itself).

Which frame each texel uses
---------------------------
The low-poly's UVs are rasterised at the map's size with one sample at each texel
centre (the bake's ``--samples 1`` pattern). A covered texel uses the frame at its
centre. An uncovered texel within `radius` texels of a covered one (the bake's padding)
uses the frame of its nearest covered texel, the same texel the bake's padding copied
its value from, so padding stays consistent with its island. Texels farther away, and
texels whose vector is (near) zero (background, or rays that missed), get the target
space's background: (0, 0, 1) "no detail" in tangent space, (0, 0, 0) in object space.

The work runs over bands of rows (with a halo of `radius` rows for the nearest-texel
search), so memory stays bounded for 8K maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._numba import njit
from .errors import InputError
from .frames import LowFrames, low_frames
from .mapfile import BACKGROUNDS, NORMAL_MAP_OF_SPACE
from .mesh.meshio import MeshArrays
from .settings import BITANGENT_MODES, SPACES, default_padding
from .shading import encode_tangent, sample_frame

#: Rows converted per band (plus the padding halo above and below).
BAND_ROWS = 256
#: Bytes a texel `bakecli convert` needs beyond the decoded source map: the converted
#: vectors, the coverage and the encoded copy written (a 4096 EXR conversion peaked at
#: 48 bytes a texel with the source's): a source this would not fit for is refused
#: before it is decoded (`mapfile.read_map`).
CONVERT_BYTES_PER_TEXEL = 32
#: Input vectors shorter than this are "no normal" (a unit normal quantised to 8 bits
#: stays within 1% of length 1; PNG-encoded zero decodes to about 0.007).
MIN_LENGTH = 0.5


@dataclass
class ConvertReport:
    """Counts of what `convert_normal_map` did, in texels."""

    covered: int  # texel centre inside a UV triangle: converted with its own frame
    padded: int  # outside, within the radius: converted with the nearest covered frame
    empty: int  # of those, with no input normal (zero vector): set to the background
    outside: int  # farther from every island than the radius: set to the background
    radius: int  # padding radius used, texels

    def as_dict(self) -> dict[str, int]:
        return {"texels_covered": self.covered, "texels_padded": self.padded,
                "texels_empty": self.empty, "texels_outside": self.outside,
                "padding": self.radius}


def convert_normal_map(
    normals: np.ndarray,
    low: MeshArrays,
    to: str,
    *,
    y_down: bool = False,
    bitangent: str = "per-pixel",
    radius: int | None = None,
    frames: LowFrames | None = None,
    tile: int | None = None,
) -> tuple[np.ndarray, ConvertReport]:
    """Convert a normal map between object space and the low-poly's tangent space.

    Parameters
    ----------
    normals : (H, W, 3) float vectors, row 0 = top (v = 1): raw values (EXR) or
        decoded from PNG (``rgb * 2 - 1``); they are renormalised here.
    low : the low-poly the map belongs to, with the UVs it was baked on (for a bake that
        unwrapped, ``<low>_unwrapped.obj``) and the same normals.
    to : "tangent" (the input is object space) or "object" (the input is tangent space).
    y_down : the tangent-space side uses the DirectX convention (green = -V): the output
        when `to` is "tangent", the input when it is "object".
    bitangent : "per-pixel" or "per-vertex", as in `frames.LowFrames.frame_at`.
    radius : padding texels to convert around the islands; default the bake's default
        for this size (`settings.default_padding`).
    frames : precomputed `low_frames(low)` (saves the MikkTSpace pass when converting
        several maps).
    tile : the map is UDIM tile `tile` of a set (udim.py): the low-poly's UVs less the
        tile's offset, clipped at the map's borders (the faces of other tiles fall
        outside it); None: UVs outside [0, 1] wrap, as the bake's.

    Returns
    -------
    out : (H, W, 3) float32 unit vectors in the target space (background where none).
    report : `ConvertReport`.
    """
    if to not in SPACES:
        raise ValueError(f"to must be one of {SPACES}, got {to!r}")
    if bitangent not in BITANGENT_MODES:
        raise ValueError(f"bitangent must be per-pixel or per-vertex, got {bitangent!r}")
    from .padding import nearest_filled
    from .rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel

    normals = np.asarray(normals)
    if normals.ndim != 3 or normals.shape[2] < 3:
        raise InputError(f"a normal map needs 3 channels, got an array of shape "
                         f"{normals.shape}")
    h, w = normals.shape[:2]
    if frames is None:
        frames = low_frames(low)
    radius = default_padding((w, h)) if radius is None else int(radius)
    if radius < 0:
        raise InputError(f"padding radius {radius} must be >= 0")

    uv = low.uvs[low.faces]
    if tile is not None:
        from .udim import tile_offset

        uv = uv - np.asarray(tile_offset(tile), np.float64)
    index = TriangleIndex(uv_to_texel(uv, (w, h)), (w, h), wrap=tile is None)
    offsets = sample_offsets(1)  # the texel centre
    out = np.empty((h, w, 3), np.float32)
    out[:] = np.asarray(BACKGROUNDS[NORMAL_MAP_OF_SPACE[to]], np.float32)
    n_cov = n_pad = n_zero = 0
    for r0 in range(0, h, BAND_ROWS):
        r1 = min(h, r0 + BAND_ROWS)
        lo, hi = max(0, r0 - radius), min(h, r1 + radius)
        face_img, bary_img, _ = rasterize_tile(index, lo, hi, offsets)
        face_b, bary_b = face_img[0], bary_img[0]  # (rows, W), (rows, W, 2); rows from lo
        covered = face_b >= 0
        # covered texels of the band use their own centre's frame ...
        cr, cc = np.nonzero(covered[r0 - lo:r1 - lo])
        cr = cr + (r0 - lo)
        # ... padding texels that of the nearest covered texel (halo rows included)
        if radius > 0:
            pr, pc, (sr, sc) = nearest_filled(covered, radius, r0 - lo, r1 - lo)
        else:
            pr = pc = sr = sc = np.zeros(0, np.int64)
        dst_r = np.concatenate([cr, pr])
        dst_c = np.concatenate([cc, pc])
        src_r = np.concatenate([cr, sr])
        src_c = np.concatenate([cc, sc])
        n_cov += len(cr)
        n_pad += len(pr)
        if not len(dst_r):
            continue
        vin = np.ascontiguousarray(normals[dst_r + lo, dst_c, :3], np.float32)
        res = np.empty_like(vin)
        n_zero += _convert_kernel(
            np.ascontiguousarray(face_b[src_r, src_c]), np.ascontiguousarray(bary_b[src_r, src_c]),
            vin, frames.normal, frames.tangent, frames.sign, frames.bitangent,
            to == "tangent", bitangent == "per-vertex", y_down, MIN_LENGTH, res)
        out[dst_r + lo, dst_c] = res
    report = ConvertReport(n_cov, n_pad, n_zero, h * w - n_cov - n_pad, radius)
    return out, report


@njit(cache=True, nogil=True)
def _convert_kernel(face, bary, vin, frame_n, frame_t, frame_s, frame_b, to_tangent,
                    per_vertex_b, y_down, min_length, out):  # pragma: no cover - compiled
    """Per texel: the frame at (face, bary) as `frames.LowFrames.frame_at` builds it, then the
    exact inverse MikkTSpace transform (`shading.object_to_tangent`) or the decode
    (`shading.tangent_to_object`). Inputs shorter than `min_length` get the target's
    background. Returns how many did."""
    empty = 0
    for i in range(face.shape[0]):
        x, y, z = vin[i, 0], vin[i, 1], vin[i, 2]
        ln = math.sqrt(x * x + y * y + z * z)
        if ln < min_length:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
            out[i, 2] = 1.0 if to_tangent else 0.0
            empty += 1
            continue
        x /= ln
        y /= ln
        z /= ln
        f = face[i]
        b1 = bary[i, 0]
        b2 = bary[i, 1]
        n0, n1, n2, t0, t1, t2, q0, q1, q2 = sample_frame(
            frame_n, frame_t, frame_s, frame_b, f, 1.0 - b1 - b2, b1, b2, per_vertex_b)
        if to_tangent:
            o0, o1, o2 = encode_tangent(x, y, z, n0, n1, n2, t0, t1, t2, q0, q1, q2)
        else:  # the MikkTSpace decode: normalize(t.x T + t.y B + t.z N)
            ty = -y if y_down else y
            o0 = x * t0 + ty * q0 + z * n0
            o1 = x * t1 + ty * q1 + z * n1
            o2 = x * t2 + ty * q2 + z * n2
            lo = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
            if lo > 0.0:
                o0 /= lo
                o1 /= lo
                o2 /= lo
        if to_tangent and y_down:
            o1 = -o1
        out[i, 0] = o0
        out[i, 1] = o1
        out[i, 2] = o2
    return empty
