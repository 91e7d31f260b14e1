"""hightextures.py: the high-poly's textures a bake reads at its hits.

Two of them, each looked up at the hit's UV on the high-poly (its per-corner UVs
interpolated with Embree's barycentrics on the hit triangle), as the texture's sampler
reads it (`mesh.textures.Sampler`: bilinear and repeating, glTF's default, unless the
file asks for clamped or mirrored axes, nearest texels or a UV transform;
`shading.texture_at`), by the shading kernels of both tile paths
(`shading.add_texture_color`, `shading.mapped_normal`):

- the colour texture of the ``texture`` map: each face's material's base colour texture
  (glTF ``baseColorTexture`` times its linear ``baseColorFactor``, scaled once on load;
  a factor alone is a 1 x 1 texture of that colour; OBJ ``map_Kd``; FBX base colour or
  diffuse colour; USD UsdPreviewSurface diffuseColor), or ``--texture
  FILE`` for every face. An
  8/16-bit texture is read as sRGB-encoded (what colour textures are) and decoded to
  linear light on load, so bilinear filtering and the texel's mean are in linear light
  as a renderer filters an sRGB texture; the map stores sRGB again in PNG (codecs.COLOR).
  A float texture (EXR) is read as linear. Alpha is not baked. A face whose material has
  no texture reads black (a warning says how many).
- the tangent-space normal map of the high-poly (normal-map transfer): each material's
  ``normalTexture`` (glTF, with its ``scale``), ``map_Bump`` / ``norm`` (OBJ, ``-bm``),
  the FBX normal map or the USD UsdPreviewSurface normal,
  or ``--high-normal-map FILE``; ``off`` bakes without. Codes are linear, rgb = n * 0.5
  + 0.5, green up (``--high-normal-y-down``: down); the scale multiplies x and y, and
  each texel is renormalised on load. The normal the normal maps bake is then the map's
  vector decoded in the high-poly's own tangent frame: its corner normals (the bake's,
  `scenes.high_corner_normals`) and the file's tangents (glTF TANGENT, node transforms
  applied: what its renderers decode the map in) or, without them, MikkTSpace tangents
  from the normals and its UVs (`tangents.corner_tangents`, sliver triangles repaired as
  the low-poly's, `frames.corner_tangent_signs`, as the glTF spec asks of a file without
  TANGENT), B = sign * cross(N, T) per pixel. A flat map (0, 0, 1) decodes to the
  unmapped normal, so it bakes what the high-poly bakes without one.

All the textures of one kind live in one texel array with a table of their offsets,
sizes and samplers (`TextureSet`), and each high-poly face names its texture (-1: none),
so a high-poly of many materials is one lookup. The normal map's MikkTSpace frame is
built from the high-poly's untransformed UVs, as glTF renderers build it. Texture files
are read by `imagefile`'s checked reader (the header first; a decoded size the memory
cannot hold is refused before a pixel is decoded): a texture named by a mesh is as
hostile as one named on the command line. A reference that leaves the mesh's folder or
names a missing file is refused, naming both, when the bake needs it
(`textures.TextureRef.require`); a broken normal-map reference with ``--high-normal-map
auto`` is a warning, and those faces bake their geometric detail only.
"""

from __future__ import annotations

import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._numba import njit
from .errors import InputError
from .maps.kind import OBJECT_NORMAL, TANGENT_NORMAL, TEXTURE
from .mesh.meshio import MeshArrays
from .mesh.textures import Sampler, TextureRef

log = logging.getLogger("bakecli")

#: Bytes a texel of a texture costs while it is decoded and converted (its float32 RGB
#: and the float64 temporaries of one conversion), counted before it is decoded.
TEXTURE_BYTES_PER_TEXEL = 40


@dataclass(frozen=True)
class TextureSet:
    """Textures of one kind, for the kernels (`shading.texture_at`): `texels` (N, 3)
    float32, every image's rows top (v = 1) first, back to back; `table` (M, 5) int64
    each texture's first texel, width, height, filter (1: nearest) and UV set (0, or 1:
    TEXCOORD_1, `HighTextures.uv`'s second pair); `xform` (M, 10)
    float64 each texture's UV map: the affine (a, b, c, d, e, f) of
    `mesh.textures.Sampler.transform`, then the bounds (s_lo, s_hi, t_lo, t_hi) it is
    clamped to; `face` (F,) int32 each high-poly face's texture, -1 for none; `names`
    each texture's reference and `sampling` how it is read (for the records).

    Every texture is read repeating (`sampled_image`): a clamped axis by bounds at its
    edge texels' centres, a mirrored one as an image laid out mirrored twice over at
    half the UV. Textures that share an image and its mirroring share its texels."""

    texels: np.ndarray
    table: np.ndarray
    face: np.ndarray
    names: list[str] = field(default_factory=list)
    xform: np.ndarray = field(default_factory=lambda: np.array(
        [_xform_row(Sampler(), 1, 1)]))
    sampling: list[str] = field(default_factory=list)


def sampled_image(texels: np.ndarray, sampler: Sampler) -> np.ndarray:
    """(H', W', 3) the image as the repeating lookup reads it under `sampler`: a
    mirrored axis doubled (the image, then itself reversed: GL's mirrored repeat of the
    texel index over one period), else as it is. Written once into its final array
    (2 or 4 times the image's memory), no intermediate copy."""
    mx, my = (2 if wrap == "mirror" else 1 for wrap in sampler.wrap)
    if mx == my == 1:
        return texels
    h, w = texels.shape[:2]
    out = np.empty((h * my, w * mx) + texels.shape[2:], texels.dtype)
    out[:h, :w] = texels
    if mx == 2:
        out[:h, w:] = texels[:, ::-1]
    if my == 2:
        out[h:] = out[:h][::-1]
    return out


def _check_layout_memory(texels: np.ndarray, sampler: Sampler, name: str, mesh: str = ""
                         ) -> None:
    """Refuse (`InputError` naming the texture and `mesh`, the file that names it) a
    mirrored layout (`sampled_image`: two or four times the image) that the memory left
    cannot hold, before it is made: the decode's own check counted the image once."""
    from .imagefile import memory_problem

    copies = (2 if sampler.wrap[0] == "mirror" else 1) * (
        2 if sampler.wrap[1] == "mirror" else 1)
    if copies == 1:
        return
    need = copies * texels.nbytes
    why = memory_problem(need)
    if why:
        raise InputError(f"texture {name!r}: its mirrored repeat needs about "
                         f"{need / 2**30:.2f} GiB, the image laid out {copies} times over; "
                         f"{why}", mesh or None)


def _xform_row(sampler: Sampler, w: int, h: int) -> list[float]:
    """The `TextureSet.xform` row of `sampler` for a `sampled_image` of w x h: a
    mirrored axis reads its doubled image at half the UV (t from the top: t' = 0.5 +
    t / 2), a clamped axis is bounded to its edge texels' centres (bilinear there reads
    the edge texel, as GL's clamp-to-edge does beyond it)."""
    a, b, c, d, e, f = sampler.transform
    if sampler.wrap[0] == "mirror":
        a, b, c = a / 2, b / 2, c / 2
    if sampler.wrap[1] == "mirror":
        d, e, f = d / 2, e / 2, f / 2 + 0.5
    s_lo, s_hi = ((0.5 / w, 1 - 0.5 / w) if sampler.wrap[0] == "clamp"
                  else (-np.inf, np.inf))
    t_lo, t_hi = ((0.5 / h, 1 - 0.5 / h) if sampler.wrap[1] == "clamp"
                  else (-np.inf, np.inf))
    return [a, b, c, d, e, f, s_lo, s_hi, t_lo, t_hi]


def _table_row(first: int, w: int, h: int, sampler: Sampler, uv_set: int = 0) -> list[int]:
    return [first, w, h, int(sampler.filter == "nearest"), uv_set]


#: The set of a bake without such textures: one black texel, no face naming it.
NO_SET = TextureSet(np.zeros((1, 3), np.float32),
                    np.array([_table_row(0, 1, 1, Sampler())], np.int64),
                    np.full(1, -1, np.int32))


@dataclass(frozen=True)
class HighTextures:
    """The high-poly's textures as the kernels read them (see the module docstring).

    uv : (F, 3, 2) float32 the high-poly's UVs per face corner, v up; (F, 3, 4) with its
        TEXCOORD_1 after them where a colour texture is mapped with it.
    tangent : (F, 3, 4) float32 its tangent (xyz) and bitangent sign (w) per corner, the
        file's or MikkTSpace's (`_high_tangents`), for the normal map; (1, 3, 4) zeros
        without one.
    color, normal : the `TextureSet`s of the texture map and of the normal map.
    color_wanted, normal_wanted : the bake reads them.
    records : map name -> what its file records about the textures read.
    """

    uv: np.ndarray
    tangent: np.ndarray
    color: TextureSet
    normal: TextureSet
    color_wanted: bool
    normal_wanted: bool
    records: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def arrays(self) -> tuple:
        """The arrays the kernels take, in their order: uv, tangent, the colour set's
        texels, table, face, the normal set's texels, table, face, then the colour
        set's and the normal set's UV transforms."""
        return (self.uv, self.tangent, self.color.texels, self.color.table,
                self.color.face, self.normal.texels, self.normal.table, self.normal.face,
                self.color.xform, self.normal.xform)


NO_TEXTURES = HighTextures(np.zeros((1, 3, 2), np.float32), np.zeros((1, 3, 4), np.float32),
                           NO_SET, NO_SET, False, False)


def high_textures(high: MeshArrays, high_normals: np.ndarray, kinds, settings
                  ) -> HighTextures:
    """The textures of `high` (the high-poly as baked) that the bake's `kinds` read:
    the colour texture for a ``texture`` map, the normal map for the normal maps (unless
    ``--high-normal-map off``, or no material has one). `high_normals` (F, 3, 3) are the
    bake's corner normals of the high-poly. `InputError` naming the file for a texture
    that cannot be read, or a high-poly without the UVs a texture needs."""
    samples = {k.sample for k in kinds}
    color = _color_set(high, settings) if TEXTURE in samples else None
    normal = (_normal_set(high, settings)
              if samples & {OBJECT_NORMAL, TANGENT_NORMAL} else None)
    if color is None and normal is None:
        return NO_TEXTURES
    uv = _corner_uvs(high, color)
    tangent = np.zeros((1, 3, 4), np.float32)
    if normal is not None:
        tangent = _high_tangents(high, high_normals, settings.tangent_basis, settings.threads)
    records: dict[str, dict[str, Any]] = {}
    if color is not None:
        records["texture"] = {"texture_source": color.names,
                              "texture_filter": [f"{how}, linear light"
                                                 for how in color.sampling]}
    if normal is not None:
        note = {"high_normal_map": normal.names,
                "high_normal_map_filter": normal.sampling,
                "high_normal_map_convention": "tangent space, " + (
                    "the high-poly's own tangents (glTF TANGENT)" if file_tangents_used(high)
                    else "MikkTSpace of the high-poly") + ", per-pixel bitangent, green " + (
                    "down" if settings.high_normal_y_down else "up")}
        for kind in kinds:
            if kind.sample in (OBJECT_NORMAL, TANGENT_NORMAL):
                records[kind.name] = dict(note)
    return HighTextures(uv, tangent, color or NO_SET, normal or NO_SET,
                        color is not None, normal is not None, records)


def _corner_uvs(high: MeshArrays, color: TextureSet | None) -> np.ndarray:
    """(F, 3, 2 S) float32 the high-poly's UV sets per face corner, (s, t) of each set in
    turn: set 0 alone (zeros without UVs: only colour factors, a 1 x 1 texture, read
    the same at every UV), or sets 0 and 1 where a colour texture is mapped with
    TEXCOORD_1 (`TextureSet.table`'s last column)."""
    n = len(high.faces)
    first = (np.asarray(high.uvs, np.float32) if high.uvs is not None
             else np.zeros((len(high.positions), 2), np.float32))
    if color is not None and high.uvs1 is not None and (color.table[:, 4] == 1).any():
        first = np.concatenate([first, np.asarray(high.uvs1, np.float32)], axis=1)
    if high.uvs is None and first.shape[1] == 2:
        return np.zeros((n, 3, 2), np.float32)
    return np.take(first, high.faces, axis=0)


def check_texture_inputs(high: MeshArrays, kinds, settings) -> None:
    """The cheap checks of the textures a bake will read, before its long stages (the
    BVH): each named file's header (`imagefile.read_header`: missing, not an image, or
    declaring more pixels than the memory holds) and the references the texture map
    needs. `InputError` naming the file; the pixels are read by `high_textures`."""
    from .imagefile import check_decode_memory, read_header

    named = []
    samples = {k.sample for k in kinds}
    if TEXTURE in samples:
        if settings.texture:
            named.append(Path(settings.texture))
        else:
            for tex in high.material_textures.values():
                if tex.base_color is not None:
                    tex.base_color.require("base colour texture", uv_sets(high))
    if (samples & {OBJECT_NORMAL, TANGENT_NORMAL}
            and settings.high_normal_map not in ("auto", "off")):
        named.append(Path(settings.high_normal_map))
    for path in named:
        check_decode_memory(read_header(path), TEXTURE_BYTES_PER_TEXEL)


def _require_uvs(high: MeshArrays, what: str) -> None:
    if high.uvs is None:
        raise InputError(f"high-poly has no UVs, and its {what} is mapped with them",
                         high.path or None)


def _color_set(high: MeshArrays, settings) -> TextureSet:
    """The colour textures of the texture map (`--texture`, else the materials')."""
    if settings.texture:
        _require_uvs(high, "texture (--texture)")
        path = Path(settings.texture)
        texels = load_color_texture(path, str(path))
        return _one_texture_set(texels, len(high.faces), str(path))
    mats = {name: tex for name, tex in high.material_textures.items()
            if tex.base_color is not None or tex.base_color_factor is not None}
    if not mats:
        raise InputError("the texture map needs a colour texture, and the high-poly's "
                         "materials name none (glTF baseColorTexture or baseColorFactor, "
                         "OBJ map_Kd, FBX or USD base colour); give --texture FILE",
                         high.path or None)
    if any(tex.base_color is not None and tex.base_color.tex_coord == 0
           for tex in mats.values()):
        _require_uvs(high, "base colour texture")
    entries = {}
    for name, tex in mats.items():
        entries[name] = _color_entry(tex, uv_sets(high))
    return _material_set(high, entries, "base colour texture")


def uv_sets(high: MeshArrays) -> int:
    """How many UV sets a colour texture of `high` may be mapped with: 2 with a
    TEXCOORD_1 (`MeshArrays.uvs1`), else 1."""
    return 2 if high.uvs1 is not None else 1


def _color_entry(tex, sets: int) -> tuple[tuple, str, Any, Sampler, int]:
    """(key, name, load, sampler, UV set) of a material's base colour for
    `_material_set`: its texture times its ``baseColorFactor`` (linear; bilinear
    filtering commutes with the product, so the texels are scaled once on load), or the
    factor alone as a 1 x 1 texture (a glTF material without a texture is that colour
    everywhere). `sets`: the UV sets the high-poly has (`uv_sets`)."""
    factor = tex.base_color_factor
    scale = (None if factor is None or factor == (1.0, 1.0, 1.0)
             else np.asarray(factor, np.float32))
    ref = tex.base_color
    if ref is None:
        return (("factor", factor), f"baseColorFactor {list(factor)}",
                lambda: np.asarray(factor, np.float32).reshape(1, 1, 3), Sampler(), 0)
    ref.require("base colour texture", sets)

    def load() -> np.ndarray:
        with _texture_file(ref) as path:
            texels = load_color_texture(path, ref.reference)
        return texels if scale is None else texels * scale

    name = ref.reference if scale is None else f"{ref.reference} x {list(factor)}"
    return (_ref_key(ref) + (factor,)), name, load, ref.sampler, ref.tex_coord


def _normal_set(high: MeshArrays, settings) -> TextureSet | None:
    """The high-poly's normal maps (`--high-normal-map`), or None: none to apply."""
    choice = settings.high_normal_map
    if choice == "off":
        return None

    if choice != "auto":
        _require_uvs(high, "normal map (--high-normal-map)")
        texels = load_normal_texture(Path(choice), choice, 1.0, settings.high_normal_y_down)
        return _one_texture_set(texels, len(high.faces), choice)
    refs = {}
    for name, tex in high.material_textures.items():
        ref = tex.normal
        if ref is None:
            continue
        try:
            ref.require("normal map", normal_map=True)
        except InputError as exc:
            log.warning("%s; baking without it (--high-normal-map off silences this)", exc)
            continue
        refs[name] = ref
    if not refs:
        return None
    if high.uvs is None:
        log.warning("%s: the high-poly's materials name normal maps, and it has no UVs to "
                    "map them with; baking without them", high.path)
        return None

    entries = {name: (_ref_key(ref), ref.reference, _normal_loader(ref, settings),
                      ref.sampler, 0) for name, ref in refs.items()}
    return _material_set(high, entries, "normal map")


def _normal_loader(ref: TextureRef, settings):
    """A function that reads normal map `ref` (`load_normal_texture`)."""
    def load() -> np.ndarray:
        with _texture_file(ref) as path:
            return load_normal_texture(path, ref.reference, ref.scale,
                                       settings.high_normal_y_down)
    return load


def _ref_key(ref: TextureRef) -> tuple:
    """What makes two references one texture: the same bytes at the same scale."""
    return (ref.path, ref.offset, ref.length, id(ref.data) if ref.data else None, ref.scale)


def _one_texture_set(texels: np.ndarray, n_faces: int, name: str) -> TextureSet:
    """A texture named on the command line, read with the default `Sampler` (bilinear,
    repeat) by every face."""
    h, w = texels.shape[:2]
    sampler = Sampler()
    return TextureSet(np.ascontiguousarray(texels.reshape(-1, 3), np.float32),
                      np.array([_table_row(0, w, h, sampler)], np.int64),
                      np.zeros(n_faces, np.int32), [name],
                      np.array([_xform_row(sampler, w, h)]), [sampler.describe()])


def _material_set(high: MeshArrays,
                  entries: dict[str, tuple[tuple, str, Any, Sampler, int]], what: str
                  ) -> TextureSet:
    """One texture per distinct (key, sampler, UV set) of the materials in `entries`
    (material name -> (key of the image, name for the records, load() -> (h, w, 3)
    float32 texels, `Sampler`, UV set)), each image read once and laid out once per
    mirroring (`sampled_image`), each face naming its material's texture (-1 for the
    others)."""
    blocks, table, xform, names, sampling = [], [], [], [], []
    loaded: dict[tuple, np.ndarray] = {}
    laid_out: dict[tuple, tuple[int, int, int]] = {}  # (key, mirrors) -> first, w, h
    index_of: dict[tuple, int] = {}
    material_texture = np.full(len(high.material_names), -1, np.int32)
    first = 0
    for m, material in enumerate(high.material_names):
        if material not in entries:
            continue
        key, name, load, sampler, uv_set = entries[material]
        if key not in loaded:
            loaded[key] = load()
        layout = (key, tuple(wrap == "mirror" for wrap in sampler.wrap))
        if layout not in laid_out:
            _check_layout_memory(loaded[key], sampler, name, high.path)
            image = sampled_image(loaded[key], sampler)
            h, w = image.shape[:2]
            laid_out[layout] = (first, w, h)
            blocks.append(image.reshape(-1, 3))
            first += w * h
        if (key, sampler, uv_set) not in index_of:
            index_of[key, sampler, uv_set] = len(table)
            at, w, h = laid_out[layout]
            table.append(_table_row(at, w, h, sampler, uv_set))
            xform.append(_xform_row(sampler, w, h))
            names.append(name)
            sampling.append(sampler.describe() + (f", UV set {uv_set}" if uv_set else ""))
        material_texture[m] = index_of[key, sampler, uv_set]
    face = material_texture[high.face_material]
    missing = int((face < 0).sum())
    if missing:
        log.warning("%s: %d of the high-poly's %d faces have no %s (their materials name "
                    "none): they read %s", high.path or "high-poly", missing, len(face),
                    what, "black" if what.startswith("base") else "unmapped")
    texels = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)  # one: no copy
    return TextureSet(np.ascontiguousarray(texels, np.float32),
                      np.array(table, np.int64), np.ascontiguousarray(face, np.int32), names,
                      np.array(xform, np.float64), sampling)


class _texture_file:
    """A path to a texture's bytes: its file, or (embedded bytes, a slice of a glTF
    buffer) a temporary file holding them, removed afterwards."""

    def __init__(self, ref: TextureRef) -> None:
        self.ref = ref
        self.tmp: str | None = None

    def __enter__(self) -> Path:
        ref = self.ref
        if ref.data is None and ref.offset == 0 and ref.length < 0:
            return Path(ref.path)
        data = ref.data
        if data is None:
            with open(ref.path, "rb") as fh:
                fh.seek(ref.offset)
                data = fh.read(ref.length)
        fd, self.tmp = tempfile.mkstemp(prefix="bakecli-texture-", suffix=ref.suffix)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return Path(self.tmp)

    def __exit__(self, *exc) -> None:
        if self.tmp:
            os.unlink(self.tmp)


def _read_rgb(path: Path, name: str, decode) -> np.ndarray:
    """(H, W, 3) float32 of the image at `path`, each stored value turned into what it
    means by `decode` (values in [0, 1] for codes: code / max; floats as stored -> float64
    array of them), through a lookup table of every code for 8/16-bit images (fast, and
    no float64 copy of the image); grey images give three equal channels. Read by
    `_read_pixels`."""
    pixels, is_float = _read_pixels(path, name)
    rgb = _rgb(pixels)
    if is_float:
        return decode(rgb.astype(np.float64), True).astype(np.float32)
    return _code_table(pixels, decode)[rgb]


def _rgb(pixels: np.ndarray) -> np.ndarray:
    """(H, W, 3) the first three channels of an image, or a grey one's first three times
    (a grey + alpha image's alpha is not a colour)."""
    return pixels[..., :3] if pixels.shape[2] >= 3 else np.repeat(pixels[..., :1], 3,
                                                                  axis=2)


def _read_pixels(path: Path, name: str) -> tuple[np.ndarray, bool]:
    """(pixels (H, W, C) as stored, whether they are floats) of the texture at `path`,
    read by `imagefile.read_image` (the header and the memory checked first); its errors
    name `name`, the texture as the user or the mesh gave it."""
    from .imagefile import read_image

    try:
        pixels, _meta, is_float = read_image(path, work_per_texel=TEXTURE_BYTES_PER_TEXEL)
    except InputError as exc:
        if str(path) == name:
            raise
        raise InputError(f"texture {name!r}: {str(exc).split(': ', 1)[-1]}") from None
    return pixels, is_float


def _code_table(pixels: np.ndarray, decode) -> np.ndarray:
    """float32 `decode` of every code of an 8/16-bit image's type, code / max in [0, 1]."""
    top = np.iinfo(pixels.dtype).max
    return decode(np.arange(top + 1, dtype=np.float64) / top, False).astype(np.float32)


def load_color_texture(path: Path, name: str) -> np.ndarray:
    """A colour texture as (H, W, 3) float32 linear RGB: 8/16-bit codes sRGB-decoded,
    float pixels as they are (clipped to [0, 1]). `InputError` naming it."""
    from .maps.codecs import srgb_to_linear

    out = _read_rgb(path, name, lambda v, is_float: np.clip(v, 0.0, 1.0) if is_float
                    else srgb_to_linear(v))
    if not np.isfinite(out).all():
        raise InputError(f"texture {name!r} holds NaN or infinite values")
    return out


def load_normal_texture(path: Path, name: str, scale: float, y_down: bool) -> np.ndarray:
    """A tangent-space normal map as (H, W, 3) float32 unit vectors: codes c -> 2 c - 1
    (floats likewise: rgb = n * 0.5 + 0.5), x and y times `scale` (glTF's), green
    negated when `y_down`, renormalised; a zero vector becomes (0, 0, 1). 8/16-bit
    codes are decoded in one compiled pass (`_unit_normals`); float pixels by numpy."""
    pixels, is_float = _read_pixels(path, name)
    sx = np.float32(scale)
    sy = np.float32(-scale if y_down else scale)
    if not is_float:
        n = np.empty(pixels.shape[:2] + (3,), np.float32)
        table = _code_table(pixels, lambda v, _: v * 2.0 - 1.0)
        _unit_normals(np.ascontiguousarray(pixels), table, sx, sy, n)
        return n
    n = (_rgb(pixels).astype(np.float64) * 2.0 - 1.0).astype(np.float32)
    n[..., 0] *= sx
    n[..., 1] *= sy
    length = np.sqrt(np.einsum("...i,...i->...", n, n))[..., None]
    flat = ~(length > 1e-12)
    np.divide(n, length, out=n, where=~flat)
    n[flat[..., 0]] = (0.0, 0.0, 1.0)
    if not np.isfinite(n).all():
        raise InputError(f"normal map {name!r} holds NaN or infinite values")
    return n


@njit(cache=True, nogil=True)
def _unit_normals(codes, table, sx, sy, out):  # pragma: no cover
    """Fill `out` (H, W, 3) float32 with the unit vectors of normal-map `codes` (H, W, C)
    (8/16-bit; an image of fewer than 3 channels reads its first as x, y and z): each
    channel through `table` (2 c / max - 1 per code), x times `sx`, y times `sy`,
    normalised in float32; a vector of length <= 1e-12 becomes (0, 0, 1)."""
    h, w, c = codes.shape
    cy = 1 if c >= 3 else 0
    cz = 2 if c >= 3 else 0
    for i in range(h):
        for j in range(w):
            x = table[codes[i, j, 0]] * sx
            y = table[codes[i, j, cy]] * sy
            z = table[codes[i, j, cz]]
            length = np.sqrt(x * x + y * y + z * z)
            if length > 1e-12:
                out[i, j, 0] = x / length
                out[i, j, 1] = y / length
                out[i, j, 2] = z / length
            else:
                out[i, j, 0] = 0.0
                out[i, j, 1] = 0.0
                out[i, j, 2] = 1.0


def _high_tangents(high: MeshArrays, high_normals: np.ndarray, basis: str,
                   threads: int | None = None) -> np.ndarray:
    """(F, 3, 4) float32 the high-poly's tangent (xyz) and bitangent sign (w) per corner:
    the file's own (`MeshArrays.tangents`, glTF TANGENT: what a renderer of the high-poly
    decodes its normal map in, and what the glTF spec has it do), else MikkTSpace from
    its UVs and the bake's corner normals `high_normals` (`frames.corner_tangent_signs`,
    on `threads` worker threads; None = all cores)."""
    if file_tangents_used(high):
        return np.ascontiguousarray(np.take(high.tangents.astype(np.float32), high.faces,
                                            axis=0))
    from .frames import corner_tangent_signs

    tangent, sign = corner_tangent_signs(high, np.ascontiguousarray(high_normals,
                                                                    np.float32),
                                         basis, threads)
    return np.concatenate([tangent, sign], axis=2)


def file_tangents_used(high: MeshArrays) -> bool:
    """The high-poly's normal map is decoded in the file's tangents: it has one per
    vertex (and its normals, without which glTF ignores them)."""
    return (high.tangents is not None and high.normals is not None
            and len(high.tangents) == len(high.positions))
