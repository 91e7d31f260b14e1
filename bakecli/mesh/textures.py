"""textures.py: where a mesh file's material textures are (glTF, OBJ's MTL), found on load.

A mesh file names the textures of its materials; the bake reads the high-poly's base
colour texture (``texture`` map kind) and its tangent-space normal map (normal-map
transfer). This module only finds them, when the mesh loads: a `TextureRef` says where a
texture's bytes are (a file beside the mesh, or bytes embedded in it) and never reads
pixels. The pixels are read when a bake needs them, through `imagefile`'s checked
reader (header first, decoded size against the memory left), so an image bomb named by
a mesh is refused as one named on the command line is.

Textures are hostile input too: a reference that leaves the mesh's own folder
(``../../etc/passwd``, an absolute path, a ``file://`` URI), or that names a file that
does not exist, gets a `TextureRef` whose ``problem`` says so. Loading the mesh never
fails for it (a bake of normals does not read textures); a bake that needs the texture
is refused with that line (`TextureRef.require`).

Conventions: glTF ``baseColorTexture`` is sRGB-encoded colour, ``normalTexture`` a
tangent-space normal map in linear rgb = n * 0.5 + 0.5 with +Y up (glTF 2.0); OBJ's
``map_Kd`` is sRGB colour, ``map_Bump`` / ``bump`` / ``norm`` are taken as tangent-space
normal maps (what exporters that write them as normal maps, Blender's included, mean)
with ``-bm`` as the normal scale; a glTF material's ``baseColorFactor`` is kept as its
linear RGB (`MaterialTextures.base_color_factor`).

Also here, the two readers the loader and `dependencies` share: `gltf_json` (a glTF or
GLB file's JSON) and `obj_material_library` (an OBJ's material library and the textures
its materials name).
"""

from __future__ import annotations

import base64
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

from ..errors import InputError

#: glTF sampler wrap codes (``wrapS`` / ``wrapT``) -> bakecli's names.
GLTF_WRAPS = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
#: glTF ``magFilter`` NEAREST.
GLTF_NEAREST = 9728
#: The identity of `Sampler.transform`.
IDENTITY_UV = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
#: Largest magnitude of a `Sampler.transform` coefficient a bake reads with: with the
#: mesh's UVs within `meshio.MAX_UV` (1e6) the transformed UV stays below 1e13, where
#: float64 still has a fraction and the lookup's integer texel index cannot overflow
#: (past 2^63 it read garbage: texture map values of 1e41, inf, NaN).
MAX_UV_TRANSFORM = 1e7
#: The largest normal-map scale used (glTF ``normalTexture.scale``, MTL ``-bm``): a
#: scale past it (1e39 is infinite in float32) would bake every texel as the unmapped
#: normal; such a map is refused, naming its scale.
MAX_NORMAL_SCALE = 1e6


@dataclass(frozen=True)
class Sampler:
    """How a texture is read at a UV, as the file asks renderers to read it.

    wrap : (s, t) each "repeat" (the default), "clamp" (to the edge texel) or "mirror"
        (mirrored repeat), per texel index as GL wraps them (glTF ``wrapS`` /
        ``wrapT``; USD UsdUVTexture ``wrapS`` / ``wrapT``; MTL ``-clamp on`` clamps
        both).
    filter : "linear" (bilinear, the default) or "nearest" (glTF ``magFilter``
        NEAREST: the texel the UV lies in). Minification filters are not applied: a
        bake reads a texture about at its own density.
    transform : (a, b, c, d, e, f), the UV the texture is read at from the mesh's UV
        (s, t), both in bakecli's convention (v up): ``(a s + b t + c, d s + e t + f)``;
        glTF ``KHR_texture_transform`` (offset, rotation, scale, composed in glTF's v-down
        space as its reference viewer does) or MTL ``-s`` / ``-o`` (uv * s + o, as
        Blender's importer maps them). The identity by default.
    """

    wrap: tuple[str, str] = ("repeat", "repeat")
    filter: str = "linear"
    transform: tuple[float, ...] = IDENTITY_UV

    def describe(self) -> str:
        """The words the map records of it: "bilinear, repeat", "nearest, clamp/repeat,
        uv transform [a, b, c, d, e, f]"."""
        wrap = self.wrap[0] if self.wrap[0] == self.wrap[1] else "/".join(self.wrap)
        words = ["bilinear" if self.filter == "linear" else "nearest", wrap]
        if self.transform != IDENTITY_UV:
            words.append("uv transform " + str([round(x, 9) for x in self.transform]))
        return ", ".join(words)


@dataclass(frozen=True)
class TextureRef:
    """One texture a mesh file names.

    mesh : the mesh file that names it (messages name it); reference : the name as the
    file gives it (a URI, an MTL file name, "image 2 (embedded)").
    path : the texture file, inside the mesh's folder, or None (embedded, or a problem).
    data : the texture's bytes, for a texture embedded in the mesh file (a GLB buffer
    view, a data: URI), or None. offset, length : with `path`, the texture's bytes
    within that file (a glTF image in a buffer view of an external buffer), else 0, -1.
    problem : why it cannot be read (outside the mesh's folder, missing), or None.
    tex_coord : the UV set it is mapped with (glTF ``texCoord``: 0, or 1 for a colour
        texture of a mesh with TEXCOORD_1; -1 for a malformed one).
    scale : a normal map's scale (glTF ``normalTexture.scale``, MTL ``-bm``), else 1.
    sampler : how it is read (`Sampler`: wrap, filter, UV transform).
    """

    mesh: str
    reference: str
    path: str | None = None
    data: bytes | None = field(default=None, repr=False)
    offset: int = 0
    length: int = -1
    problem: str | None = None
    tex_coord: int = 0
    scale: float = 1.0
    sampler: Sampler = field(default_factory=Sampler)

    def require(self, what: str, uv_sets: int = 1, normal_map: bool = False) -> None:
        """Raise `InputError` naming the mesh file when this texture cannot be read, is
        mapped with a UV set outside the first `uv_sets` (the sets this use of it can
        read: a colour texture TEXCOORD_0 and, where the mesh has it, TEXCOORD_1; a
        normal map the first, whose tangents the bake builds), with a UV transform past
        `MAX_UV_TRANSFORM` or, as a `normal_map`, a scale past `MAX_NORMAL_SCALE`;
        `what` ("base colour texture") words it."""
        if self.problem:
            raise InputError(f"its {what} {self.reference!r} cannot be used: "
                             f"{self.problem}", self.mesh)
        if not 0 <= self.tex_coord < uv_sets:
            readable = "TEXCOORD_0" if uv_sets == 1 else "TEXCOORD_0 and TEXCOORD_1"
            raise InputError(f"its {what} {self.reference!r} is mapped with UV set "
                             f"{self.tex_coord}; bakecli reads {readable} here",
                             self.mesh)
        if not all(abs(x) <= MAX_UV_TRANSFORM for x in self.sampler.transform):
            raise InputError(f"its {what} {self.reference!r} cannot be used: its UV "
                             f"transform {[float(f'{x:.6g}') for x in self.sampler.transform]}"
                             f" goes past {MAX_UV_TRANSFORM:g} (KHR_texture_transform or "
                             "MTL -s / -o out of range)", self.mesh)
        if normal_map and not abs(self.scale) <= MAX_NORMAL_SCALE:
            raise InputError(f"its {what} {self.reference!r} cannot be used: its scale "
                             f"{self.scale:g} goes past {MAX_NORMAL_SCALE:g}", self.mesh)

    @property
    def suffix(self) -> str:
        """The image file's extension (".png", ".jpg"), for a temp file of embedded
        bytes: from the MIME type or the reference."""
        ref = self.reference.lower()
        for mime, ext in (("image/png", ".png"), ("image/jpeg", ".jpg"),
                          ("image/webp", ".webp")):
            if mime in ref:
                return ext
        return Path(self.path or ref.split("(")[0].strip()).suffix or ".png"


@dataclass(frozen=True)
class MaterialTextures:
    """The textures of one material that the bake reads: its base colour (sRGB) and its
    tangent-space normal map, each a `TextureRef` or None; and `base_color_factor`, the
    linear RGB its base colour is multiplied by (glTF ``baseColorFactor``, whose alpha
    is not baked), or None for none given."""

    base_color: TextureRef | None = None
    normal: TextureRef | None = None
    base_color_factor: tuple[float, float, float] | None = None


def inside_folder(folder: Path, name: str) -> tuple[str | None, str | None]:
    """(path, None) for a file `name` relative to `folder` that exists and stays inside
    it (symbolic links resolved), else (None, why not)."""
    if not name:
        return None, "it names no file"
    if name.startswith("file:") or os.path.isabs(name) or re.match(r"^[A-Za-z]:[\\/]", name):
        return None, "an absolute path (a texture must lie in the mesh's folder)"
    base = folder.resolve()
    target = (base / name.replace("\\", "/")).resolve()
    if target != base and base not in target.parents:
        return None, "a path outside the mesh's folder"
    if not target.is_file():
        return None, "no such file beside the mesh"
    return str(target), None


# ------------------------------------------------------------------------------- glTF

def gltf_json(data: bytes) -> tuple[object, int]:
    """(the parsed JSON, its chunk's length for a GLB, else 0) of a glTF or GLB file's
    bytes (a UTF-8 byte order mark already cut off). Raises ValueError, struct.error or
    RecursionError for what is not one."""
    import json
    import struct

    if data[:4] == b"glTF":
        length, kind = struct.unpack_from("<I4s", data, 12)
        if kind != b"JSON":
            raise ValueError("its first chunk is not JSON")
        return json.loads(data[20: 20 + length]), length
    return json.loads(data), 0


def gltf_material_textures(doc: dict, mesh_path: Path, glb_bin: bytes | None
                           ) -> list[MaterialTextures]:
    """The textures of each material of glTF document `doc` (index order): its
    ``pbrMetallicRoughness.baseColorTexture`` and ``normalTexture`` as `TextureRef`s.
    `glb_bin` is a GLB's BIN chunk (buffer 0 without a URI), or None. Malformed
    entries give a `TextureRef` with a problem, never an exception."""
    out = []
    materials = doc.get("materials", [])
    for mat in materials if isinstance(materials, list) else []:
        if not isinstance(mat, dict):
            out.append(MaterialTextures())
            continue
        pbr = mat.get("pbrMetallicRoughness", {})
        base = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
        out.append(MaterialTextures(
            _gltf_texture(doc, base, mesh_path, glb_bin),
            _gltf_texture(doc, mat.get("normalTexture"), mesh_path, glb_bin),
            _gltf_color_factor(pbr.get("baseColorFactor") if isinstance(pbr, dict)
                               else None)))
    return out


def _gltf_color_factor(value) -> tuple[float, float, float] | None:
    """A ``baseColorFactor`` ([r, g, b, a], linear, each in [0, 1], clamped) as its
    linear RGB, white included, or None when absent or malformed."""
    if not isinstance(value, list) or len(value) != 4 or not all(map(_is_number, value)):
        return None
    r, g, b = (min(1.0, max(0.0, float(x))) for x in value[:3])
    return (r, g, b)


def _gltf_texture(doc: dict, info, mesh_path: Path, glb_bin: bytes | None
                  ) -> TextureRef | None:
    """A glTF textureInfo (``{"index": i, "texCoord": k, "scale": s}``, with its
    texture's sampler and its ``KHR_texture_transform``) as a `TextureRef`, or None when
    there is none."""
    if not isinstance(info, dict) or "index" not in info:
        return None
    mesh = str(mesh_path)
    transform, tex_coord = _gltf_uv_transform(info)
    scale = info.get("scale", 1.0)
    scale = float(scale) if _is_number(scale) else 1.0
    common = {"tex_coord": tex_coord, "scale": scale}
    ref = f"texture {info['index']}"
    try:
        texture = doc["textures"][_gltf_index(info["index"])]
        common["sampler"] = _gltf_sampler(doc, texture, transform)
        source, problem = _gltf_image_source(texture)
        if problem:
            return TextureRef(mesh, ref, problem=problem, **common)
        image = doc["images"][_gltf_index(source)]
    except (KeyError, IndexError, TypeError):
        return TextureRef(mesh, ref, problem="the file's textures or images do not hold it",
                          **common)
    if not isinstance(image, dict):
        return TextureRef(mesh, ref, problem="its image is not an object",
                          **common)
    mime = image.get("mimeType", "")
    if "uri" in image and isinstance(image["uri"], str):
        uri = image["uri"]
        if uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            try:
                data = (base64.b64decode(payload, validate=False) if ";base64" in head
                        else unquote(payload).encode("latin-1"))
            except (ValueError, UnicodeEncodeError):
                return TextureRef(mesh, f"image {source} (data URI)",
                                  problem="its data URI does not decode", **common)
            return TextureRef(mesh, f"image {source} ({head[5:].split(';')[0]}, embedded)",
                              data=data, **common)
        path, problem = inside_folder(mesh_path.parent, unquote(uri))
        return TextureRef(mesh, uri, path=path, problem=problem, **common)
    view = image.get("bufferView")
    try:
        bv = doc["bufferViews"][view]
        start, length = int(bv.get("byteOffset", 0)), int(bv["byteLength"])
        buffer = doc["buffers"][bv["buffer"]]
    except (KeyError, IndexError, TypeError, ValueError):
        return TextureRef(mesh, f"image {source}", problem="it names no image data",
                          **common)
    ref = f"image {source} ({mime or 'image'}, embedded)"
    uri = buffer.get("uri") if isinstance(buffer, dict) else None
    if uri is None:
        if glb_bin is None or start + length > len(glb_bin):
            return TextureRef(mesh, ref, problem="its buffer view lies outside the "
                              "file's binary chunk", **common)
        return TextureRef(mesh, ref, data=glb_bin[start: start + length],
                          **common)
    if not isinstance(uri, str) or uri.startswith("data:"):
        return TextureRef(mesh, ref, problem="an image in a data-URI buffer, which "
                          "bakecli does not read", **common)
    path, problem = inside_folder(mesh_path.parent, unquote(uri))
    return TextureRef(mesh, ref, path=path, offset=start, length=length, problem=problem,
                      **common)


def _is_number(x) -> bool:
    import math

    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _numbers(value, n: int, default: tuple[float, ...]) -> tuple[float, ...]:
    """`value` as n finite numbers, or `default` when it is not that."""
    if isinstance(value, list) and len(value) == n and all(map(_is_number, value)):
        return tuple(float(x) for x in value)
    return default


def _gltf_uv_transform(info: dict) -> tuple[tuple[float, ...], int]:
    """(`Sampler.transform`, UV set) of a textureInfo: its ``KHR_texture_transform``
    (offset, rotation, scale; its ``texCoord`` overrides the textureInfo's) composed as
    the glTF reference viewer does, uv' = T R S uv in glTF's space (v down, origin top
    left) with R = [[cos r, sin r], [-sin r, cos r]], then turned into bakecli's (v up:
    t = 1 - v on both sides). A malformed entry (-1 as its UV set) is refused on use."""
    import math

    tex_coord = info.get("texCoord", 0)
    ext = info.get("extensions", {})
    tt = ext.get("KHR_texture_transform") if isinstance(ext, dict) else None
    if not isinstance(tt, dict):
        return IDENTITY_UV, tex_coord if isinstance(tex_coord, int) else -1
    tex_coord = tt.get("texCoord", tex_coord)
    ox, oy = _numbers(tt.get("offset"), 2, (0.0, 0.0))
    sx, sy = _numbers(tt.get("scale"), 2, (1.0, 1.0))
    r = tt.get("rotation", 0.0)
    r = float(r) if _is_number(r) else 0.0
    c, s = math.cos(r), math.sin(r)
    a, b, d, e = c * sx, s * sy, -s * sx, c * sy  # glTF: u' = a u + b v + ox, v' = d u + e v + oy
    # bakecli's (s, t) = (u, 1 - v): s' = a s - b t + (b + ox), t' = -d s + e t + (1 - e - oy)
    transform = (a, -b, b + ox, -d, e, 1.0 - e - oy)
    return transform, tex_coord if isinstance(tex_coord, int) else -1


#: Texture extensions whose image is in a format the image reader decodes (WebP), and
#: those it does not (KTX2 / Basis Universal, DDS), named in the refusal.
_GLTF_IMAGE_EXTENSIONS = ("EXT_texture_webp",)
_GLTF_UNREAD_IMAGE_EXTENSIONS = {"KHR_texture_basisu": "KTX2 (Basis Universal)",
                                 "MSFT_texture_dds": "DDS"}


def _gltf_index(value) -> int:
    """`value` as an index into a glTF array: a whole number >= 0 (not a bool), else
    IndexError (Python would read -1 as the last entry)."""
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise IndexError(value)
    return value


def _gltf_image_source(texture: dict) -> tuple[object, str | None]:
    """(the image index a glTF texture reads, None) or (None, why it cannot be read): an
    ``EXT_texture_webp`` source comes first (a file using it may hold a PNG fallback
    as ``source`` or none); a texture whose only image is in a compressed GPU format
    (``KHR_texture_basisu``'s KTX2) is refused by name."""
    if not isinstance(texture, dict):
        return None, "the file's texture entry is not an object"
    ext = texture.get("extensions", {})
    ext = ext if isinstance(ext, dict) else {}
    for name in _GLTF_IMAGE_EXTENSIONS:
        if isinstance(ext.get(name), dict) and "source" in ext[name]:
            return ext[name]["source"], None
    if "source" not in texture:
        for name, what in _GLTF_UNREAD_IMAGE_EXTENSIONS.items():
            if name in ext:
                return None, (f"its image is {what} ({name}), which bakecli cannot "
                              "decode; export the texture as PNG or JPEG")
    return texture["source"], None


def _gltf_sampler(doc: dict, texture: dict, transform: tuple[float, ...]) -> Sampler:
    """The `Sampler` of a glTF texture: its sampler's ``wrapS`` / ``wrapT`` and
    ``magFilter`` (the defaults, repeat and linear, for none or unknown codes)."""
    sampler = {}
    samplers = doc.get("samplers", [])
    try:
        index = _gltf_index(texture.get("sampler") if isinstance(texture, dict) else None)
        if isinstance(samplers, list) and isinstance(samplers[index], dict):
            sampler = samplers[index]
    except IndexError:
        pass  # none, or not an index of the file's samplers: the defaults
    wrap = tuple(GLTF_WRAPS.get(_gltf_code(sampler.get(axis)), "repeat")
                 for axis in ("wrapS", "wrapT"))
    filt = "nearest" if _gltf_code(sampler.get("magFilter")) == GLTF_NEAREST else "linear"
    return Sampler(wrap, filt, transform)


def _gltf_code(value) -> int | None:
    """A glTF enum value (a whole number, also written as 33071.0) as an int, else None."""
    return int(value) if _is_number(value) and float(value).is_integer() else None


# -------------------------------------------------------------------------------- MTL

#: MTL statements naming the maps bakecli reads: the diffuse colour, and the normal map.
_MTL_COLOR = ("map_kd",)
_MTL_NORMAL = ("norm", "map_bump", "bump", "map_normal")


def mtl_path(obj_text: str, obj_path: Path) -> Path | None:
    """The material library an OBJ's ``mtllib`` line names, when it is a file inside the
    OBJ's folder (else None: no library, or one bakecli does not read)."""
    m = re.search(r"^[ \t]*mtllib[ \t]+([^\r\n]+)", obj_text, re.M)
    if m is None:
        return None
    path, _ = inside_folder(obj_path.parent, m.group(1).strip())
    return Path(path) if path else None


def mtl_material_names(mtl: Path) -> list[str]:
    """The distinct material names of an MTL file's ``newmtl`` lines, in file order."""
    names: dict[str, None] = {}
    for line in _mtl_lines(mtl):
        words = line.split(None, 1)
        if len(words) == 2 and words[0].lower() == "newmtl":
            names.setdefault(words[1].strip(), None)
    return list(names)


def mtl_textures(mtl: Path) -> dict[str, MaterialTextures]:
    """The textures of each material of an MTL file: ``map_Kd`` (sRGB colour) and the
    normal map (``norm``, ``map_Bump``, ``bump``; ``-bm`` its scale; ``-clamp``, ``-s``
    and ``-o`` its `Sampler`), each a file inside the MTL's folder (a `TextureRef` with
    a problem when it is not)."""
    out: dict[str, dict] = {}
    current = None
    for line in _mtl_lines(mtl):
        words = line.split()
        if not words:
            continue
        key = words[0].lower()
        if key == "newmtl":
            current = out.setdefault(" ".join(words[1:]), {})
        elif current is not None and key in _MTL_COLOR + _MTL_NORMAL and len(words) > 1:
            name, scale, sampler = _mtl_map_file(words[1:])
            path, problem = inside_folder(mtl.parent, name)
            ref = TextureRef(str(mtl), name, path=path, problem=problem, scale=scale,
                             sampler=sampler)
            slot = "base_color" if key in _MTL_COLOR else "normal"
            current.setdefault(slot, ref)
    return {name: MaterialTextures(**slots) for name, slots in out.items()}


#: MTL map options and how many values follow each (the file name comes after them);
#: -o, -s and -t take one to three numbers.
_MTL_OPTIONS = {"-blendu": 1, "-blendv": 1, "-boost": 1, "-mm": 2, "-o": 3, "-s": 3,
                "-t": 3, "-texres": 1, "-clamp": 1, "-bm": 1, "-imfchan": 1, "-type": 1,
                "-cc": 1}
_MTL_UP_TO_THREE = ("-o", "-s", "-t")


def _mtl_map_file(words: list[str]) -> tuple[str, float, Sampler]:
    """(file name, -bm scale, `Sampler`) of a map statement's words after its keyword:
    options read or skipped, the rest joined (names with spaces). The sampler clamps
    for ``-clamp on`` and maps uv to uv * s + o for ``-s`` / ``-o`` (u and v; w is a 3D
    texture's)."""
    scale, clamp, i = 1.0, False, 0
    offset, size = [0.0, 0.0], [1.0, 1.0]
    while i < len(words) and words[i].lower() in _MTL_OPTIONS:
        option = words[i].lower()
        values = _MTL_OPTIONS[option]
        if option in _MTL_UP_TO_THREE:
            values = 0
            while values < 3 and i + 1 + values < len(words) - 1 and _is_float(
                    words[i + 1 + values]):
                values += 1
            numbers = [float(w) for w in words[i + 1: i + 1 + values]]
            if option == "-o":
                offset[:len(numbers[:2])] = numbers[:2]
            elif option == "-s":
                size[:len(numbers[:2])] = numbers[:2]
        elif option == "-bm" and i + 1 < len(words) and _is_float(words[i + 1]):
            scale = float(words[i + 1])
        elif option == "-clamp" and i + 1 < len(words):
            clamp = words[i + 1].lower() == "on"
        i += 1 + values
    wrap = "clamp" if clamp else "repeat"
    transform = (size[0], 0.0, offset[0], 0.0, size[1], offset[1])
    return " ".join(words[i:]), scale, Sampler((wrap, wrap), "linear", transform)


def _is_float(word: str) -> bool:
    """`word` is a finite number."""
    try:
        return _is_number(float(word))
    except ValueError:
        return False


def _mtl_lines(mtl: Path) -> list[str]:
    """The lines of an MTL file (at most 16 MiB: it is text a tool writes), decoded
    leniently; [] when it cannot be read."""
    try:
        with open(mtl, "rb") as fh:
            data = fh.read(16 * 2**20)
    except OSError:
        return []
    return data.decode("utf-8", "replace").splitlines()


def obj_material_library(p: Path) -> tuple[Path | None, dict[str, MaterialTextures]]:
    """(the material library an OBJ's ``mtllib`` names inside its folder, or None; the
    textures of its materials)."""
    with open(p, "rb") as fh:
        head = fh.read(1 << 20).decode("utf-8", "replace")  # mtllib comes first
    mtl = mtl_path(head, p)
    return mtl, (mtl_textures(mtl) if mtl is not None else {})
