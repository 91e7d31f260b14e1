"""meshio.py: load meshes from files into plain arrays, and write the baked low-poly.

A mesh is loaded without merging or reordering vertices (trimesh ``process=False``): a
UV seam or a hard edge is a split vertex, and merging it would destroy the UVs and
normals the engine will use. PLY and OBJ are read by `meshread` with numpy alone (the
arrays trimesh gave, bit for bit, without the ~0.6 s import of trimesh); the files it
declines and the other formats are loaded by trimesh (`_load_with_trimesh`).

Scenes (glTF, FBX, USD, OBJ with several ``usemtl`` materials) are flattened with their
node transforms applied; each node becomes a *part* whose name is kept for bake groups.
A file with a single mesh is one part named after the file stem (see
`_single_part_name`). FBX and USD are read by their own libraries (`fbx.py`, ufbx;
`usd.py`, usd-core), their polygons triangulated and corners welded by `polygons.py`.

Coordinates are the file's object space, unchanged (no axis conversion) for OBJ, PLY,
STL, OFF and glTF: whatever is up in the file is up in the maps. FBX and USD files
declare their axes and units, which DCCs set differently (Blender's FBX: Y up in
centimetres; its USD: Z up in metres): they are converted to right-handed +Y up metres
(docs/conventions/mesh-formats.md).

Besides the geometry a mesh keeps what the colour and texture map kinds read from the
high-poly: vertex colours (PLY ``red green blue [alpha]``, OBJ ``v x y z r g b``, glTF
COLOR_0), each face's material (OBJ ``usemtl``, glTF, FBX and USD materials by name),
where each material's textures are (`textures.py`: glTF ``baseColorTexture`` /
``normalTexture``, the MTL's ``map_Kd`` / ``map_Bump``; FBX's and USD's found by
`fbx.py` and `usd.py`; never read here), and a glTF's TANGENT and TEXCOORD_1 (which
trimesh drops: `_keep_gltf_attributes`), for the normal map and the textures.

What is refused and what is tolerated (a build farm is fed whatever artists export):

- refused with `InputError` naming the file: a missing file, a directory or other
  non-regular file (a FIFO would block the read forever), an unreadable or empty file, an
  unknown extension, a file the format's reader rejects (corrupt PLY header, GLB with a
  bad header, binary garbage in an OBJ), an OBJ with a truncated line (a face with fewer
  than 3 corners, a vertex with fewer than 3 coordinates) or a face index past the
  vertices, a mesh without triangles (only points, only lines, or nothing), and NaN or
  infinite positions, normals or UVs (the message counts the bad vertices);
- tolerated: polygons with more than 3 corners (triangulated on load in trimesh's
  order, as a fan, which is exact for the convex quads and n-gons exporters write); degenerate
  (zero-area) triangles and zero-area UV triangles, which own no texels, so they bake
  nothing and harm nothing. UVs outside [0, 1] and overlapping UV islands are warnings
  raised by the pipeline, not here.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..errors import one_line as _one_line
from .meshread import ply_header, strips_to_triangles
from .textures import MaterialTextures

log = logging.getLogger("bakecli")

#: Extensions of the mesh files bakecli reads (lower case, with the dot).
MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".gltf", ".glb", ".off", ".fbx", ".usd", ".usda",
                   ".usdc", ".usdz")
#: The scene formats read by their own libraries (`fbx.py`, `usd.py`), not trimesh.
SCENE_EXTENSIONS = (".fbx", ".usd", ".usda", ".usdc", ".usdz")


@dataclass
class MeshArrays:
    """A triangle mesh as arrays.

    Attributes
    ----------
    positions : (V, 3) float64, object units.
    faces : (F, 3) int64, counter-clockwise seen from outside.
    normals : (V, 3) float64 unit vectors, or None when the file has none.
    uvs : (V, 2) float64, u right and v up, or None when the file has none.
    face_part : (F,) int32, index into `part_names` of the part each face came from.
    part_names : names of the parts (scene nodes or objects), in file order.
    path : the file it came from ("" when built in memory).
    colors : (V, 4) float64 RGBA vertex colours, the file's values scaled to [0, 1]
        (8/16-bit codes over their maximum, floats as stored; alpha 1 where the file
        has none), or None when the file has none.
    face_material : (F,) int32, index into `material_names` of each face's material.
    material_names : the materials' names ("" for faces without a material); one entry
        per name, so equal names are one material.
    material_textures : the textures the file names for each material (by name): see
        `textures.MaterialTextures`; found on load, read only by a bake that needs them.
    color_space : what `colors` are: "sRGB" (encoded, as PLY and OBJ colours are by
        convention, and FBX's) or "linear" (glTF COLOR_0 and USD displayColor, by their
        specifications).
    sources : the other files it came from, path -> "geometry" (a glTF's buffers, a USD
        file's layers, the other files of a combined mesh) or "material" (an OBJ's
        material library, the textures a library or a glTF's materials name); found on
        load (`dependencies.side_files`), for --depfile and the outputs that may not
        overwrite them.
    uvs1 : (V, 2) float64 a second UV set (glTF TEXCOORD_1), v up, or None; read by
        the textures a glTF material maps with ``texCoord`` 1.
    tangents : (V, 4) float64 the file's tangents (glTF TANGENT: xyz along +u, w the
        bitangent sign, bitangent = w cross(normal, xyz)), node transforms applied, or
        None; kept only beside the file's normals (glTF ignores TANGENT without NORMAL).
        The high-poly's normal map is decoded in them (hightextures.py).
    """

    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    face_part: np.ndarray = field(default=None)  # type: ignore[assignment]
    part_names: list[str] = field(default_factory=lambda: ["mesh"])
    path: str = ""
    colors: np.ndarray | None = None
    face_material: np.ndarray = field(default=None)  # type: ignore[assignment]
    material_names: list[str] = field(default_factory=lambda: [""])
    material_textures: dict[str, MaterialTextures] = field(default_factory=dict)
    color_space: str = "sRGB"
    sources: dict[str, str] = field(default_factory=dict)
    tangents: np.ndarray | None = None
    uvs1: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int64)
        if self.face_part is None:
            self.face_part = np.zeros(len(self.faces), dtype=np.int32)
        if self.face_material is None:
            self.face_material = np.zeros(len(self.faces), dtype=np.int32)
        self.face_material = np.ascontiguousarray(self.face_material, dtype=np.int32)
        if self.normals is not None:
            self.normals = np.ascontiguousarray(self.normals, dtype=np.float64)
        if self.uvs is not None:
            self.uvs = np.ascontiguousarray(self.uvs, dtype=np.float64)
        if self.colors is not None:
            self.colors = np.ascontiguousarray(self.colors, dtype=np.float64)
        if self.tangents is not None:
            self.tangents = np.ascontiguousarray(self.tangents, dtype=np.float64)
        if self.uvs1 is not None:
            self.uvs1 = np.ascontiguousarray(self.uvs1, dtype=np.float64)

    @property
    def name(self) -> str:
        """The file stem, or "mesh" for an in-memory mesh."""
        return Path(self.path).stem if self.path else "mesh"

    def subset(self, face_mask: np.ndarray) -> MeshArrays:
        """The faces selected by `face_mask`, keeping every vertex (indices unchanged)."""
        return MeshArrays(
            self.positions, self.faces[face_mask], self.normals, self.uvs,
            self.face_part[face_mask], list(self.part_names), self.path, self.colors,
            self.face_material[face_mask], list(self.material_names),
            dict(self.material_textures), self.color_space, dict(self.sources),
            self.tangents, self.uvs1,
        )


def load_mesh(path: str | os.PathLike, *, role: str = "mesh", uv_set: str | None = None
              ) -> MeshArrays:
    """Load a mesh file (OBJ, PLY, STL, glTF/GLB, OFF, FBX, USD) into `MeshArrays`.

    Raises `InputError` naming the file for a missing, unreadable, unknown, corrupt or
    empty file, for a file with only points or lines, and for non-finite values (see the
    module docstring for the full list). PLY and OBJ are read by `meshread` (numpy only,
    the arrays trimesh gave, without importing trimesh); what it declines, and every
    other format, is loaded by trimesh, whose polygons are triangulated on load.
    `role` ("low-poly", "high-poly", "cage") only words the messages. `uv_set`: the UV
    set to read of an FBX or USD file (its name; None: the first); other formats have
    one.
    """
    p = Path(path)
    _check_readable(p, role)
    if uv_set is not None and p.suffix.lower() not in SCENE_EXTENSIONS:
        raise InputError(f"{role}: a UV set ({uv_set!r}) can be chosen in FBX and USD "
                         f"files only; {p.suffix or 'this file'} has one", p)
    data, scan = _check_obj_text(p, role) if p.suffix.lower() == ".obj" else (None, None)
    parts = (_read_scene(p, role, uv_set) if p.suffix.lower() in SCENE_EXTENSIONS
             else _read_direct(p, role, data=data, scan=scan))
    if parts is None:
        parts = _load_with_trimesh(p, role)
    if not parts:
        raise InputError(f"{role} has no triangles (only points, lines or nothing)", p)
    if len(parts) == 1:
        parts = [(_single_part_name(parts[0][0], p), parts[0][1])]
    mesh = _concatenate(parts, str(p))
    if len(mesh.faces) == 0:
        raise InputError(f"{role} has no triangles (only points, lines or nothing)", p)
    if mesh.uvs is None:
        _refuse_dropped_uvs(p, parts, role, data, no_vt=scan is not None and scan.vt is None)
    _check_declared_counts(p, mesh, role)
    validate_mesh(mesh, role)
    from .dependencies import side_files

    mesh.sources = side_files(p, mesh.material_textures)
    return mesh


def _read_direct(p: Path, role: str = "mesh", strict: bool = False,
                 data: bytes | None = None, scan=None) -> list[tuple[str, MeshArrays]] | None:
    """The parts of a PLY or OBJ read by `meshread`, or None when it declines the file
    (or the format is another): then trimesh loads it, and words what is wrong.
    `strict` (for tests): raise what meshread raised instead. `data`, `scan`: the OBJ's
    bytes and compiled scan (`meshread.ObjScan`), when `_check_obj_text` made them."""
    from . import meshread

    ext = p.suffix.lower()
    if ext not in (".ply", ".obj"):
        return None
    try:
        parts = meshread.read_obj(p, data, scan) if ext == ".obj" else meshread.read_ply(p)
    except meshread.Invalid as exc:  # wrong in a way trimesh would not say
        raise InputError(f"cannot read {role}: {exc}", p) from None
    except Exception as exc:  # Unsupported, or any surprise: trimesh loads it
        if strict:
            raise
        log.debug("%s: read by trimesh (%s: %s)", p, type(exc).__name__, exc)
        return None
    textures = _obj_textures(p) if p.suffix.lower() == ".obj" else {}
    return [(part.name, MeshArrays(part.positions, part.faces, part.normals, part.uvs,
                                   None, [part.name], str(p), part.colors, None,
                                   [part.material], _textures_of(textures, part.material)))
            for part in parts]


def _obj_textures(p: Path) -> dict[str, MaterialTextures]:
    """The textures of an OBJ's materials, from the material library its ``mtllib``
    names inside its folder ({} without one)."""
    from .textures import obj_material_library

    return obj_material_library(p)[1]


def _textures_of(textures: dict[str, MaterialTextures], material: str
                 ) -> dict[str, MaterialTextures]:
    """{material: its textures} when `textures` has any for it, else {}."""
    return {material: textures[material]} if material in textures else {}


def _read_scene(p: Path, role: str, uv_set: str | None) -> list[tuple[str, MeshArrays]]:
    """The parts of an FBX or USD file (`fbx.py`, `usd.py`): world space, +Y up, metres;
    each part's colours (FBX's as stored: sRGB, as Blender and Maya write them; USD's
    displayColor linear, as USD defines it) and materials."""
    fbx = p.suffix.lower() == ".fbx"
    if fbx:
        from .fbx import read_fbx as read
    else:
        from .usd import read_usd as read
    parts = []
    for part in read(p, role, uv_set):
        extra: dict = {}
        if part.colors is not None:
            extra["colors"] = np.clip(part.colors, 0.0, 1.0)
            extra["color_space"] = "sRGB" if fbx else "linear"
        if part.face_material is not None:
            extra["face_material"] = part.face_material
            extra["material_names"] = list(part.material_names)
        if part.material_textures:
            extra["material_textures"] = dict(part.material_textures)
        parts.append((part.name, MeshArrays(part.positions, part.faces, part.normals,
                                            part.uvs, None, [part.name], str(p), **extra)))
    return parts


def _load_with_trimesh(p: Path, role: str) -> list[tuple[str, MeshArrays]]:
    """The parts of any mesh file as trimesh loads it (``process=False``; glTF
    primitives given the materials that keep their UVs; PLY tristrips read when trimesh
    finds no faces): (name, MeshArrays) each, with the file's normals and UVs."""
    try:
        import trimesh

        gltf = _gltf_source(p, role) if p.suffix.lower() in (".glb", ".gltf") else None
        if gltf is None:
            loaded = trimesh.load(str(p), process=False, force=None)
        else:
            loaded = trimesh.load(gltf.file, file_type=p.suffix.lower()[1:], process=False,
                                  force=None,
                                  resolver=trimesh.resolvers.FilePathResolver(str(p)))
    except InputError:
        raise
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise InputError(f"cannot read {role}: {_corrupt_reason(p, exc)}", p) from None
    parts = _flatten(loaded, p, role)
    if not parts and p.suffix.lower() == ".ply":
        parts = _ply_tristrips(p, role)
    materials = gltf.materials if gltf is not None else GltfMaterials([], [])
    out = []
    for name, tm in parts:
        material = materials.name_of(tm)
        textures = dict(materials.textures_of(material))
        normals = _file_normals(tm)
        out.append((name, MeshArrays(np.asarray(tm.vertices), np.asarray(tm.faces),
                                     normals, _file_uvs(tm), None, [name], str(p),
                                     _file_colors(tm), None, [material], textures,
                                     "linear" if gltf is not None else "sRGB",
                                     tangents=_file_tangents(tm) if normals is not None
                                     else None, uvs1=_file_uvs1(tm))))
    return out


def _ply_tristrips(p: Path, role: str) -> list:
    """The parts of a PLY whose triangles are an ``element tristrips`` (as published
    scans are), or [] when it has none: [(stem, trimesh.Trimesh)].

    Each strip is a list of vertex indices, -1 restarting it; triangle k of a run
    (k = 0, 1, ...) is (v[k], v[k+1], v[k+2]) for even k and (v[k+1], v[k], v[k+2]) for
    odd k, which keeps the winding of a strip consistent. Triangles with a repeated
    index (the degenerate joins strips use) are dropped: they have no area. Read with
    trimesh's own PLY element parser (ASCII and binary), which ignores tristrips when it
    builds a mesh.
    """
    import trimesh
    from trimesh.exchange import ply

    with open(p, "rb") as fh:
        head = fh.read(1 << 16)
    if all(e.name != "tristrips" for e in ply_header(head).elements):
        return []
    try:
        with open(p, "rb") as fh:
            elements, is_ascii, _ = ply._parse_header(fh)
            (ply._ply_ascii if is_ascii else ply._ply_binary)(elements, fh)
        strips = elements.pop("tristrips")
        kwargs = ply._elements_to_kwargs(elements, fix_texture=False, image=None)
        faces = strips_to_triangles(_strip_lists(strips["data"]))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"cannot read {role}: {_corrupt_reason(p, exc)}", p) from None
    n = len(kwargs.get("vertices", []))
    if faces.size and (faces.min() < 0 or faces.max() >= n):
        raise InputError(f"{role} has strip indices outside its {n} vertices", p)
    kwargs.pop("faces", None)
    tm = trimesh.Trimesh(faces=faces, process=False, **kwargs)
    return [(p.stem, tm)] if len(faces) else []


def _strip_lists(data) -> list[np.ndarray]:
    """The index lists of a parsed ``tristrips`` element, whatever shape trimesh's
    parser gave them (a dict of rows, a structured array of (count, indices))."""
    column = data["vertex_indices"]
    if getattr(column, "dtype", None) is not None and column.dtype.names:
        column = column[column.dtype.names[-1]]  # (count, indices): the indices
    return [np.asarray(row, dtype=np.int64).ravel() for row in column]


#: glTF extensions a file may require that change nothing bakecli reads (materials,
#: textures, lights: the bake reads positions, normals, UVs, colours, indices and the
#: core material textures). Any other
#: required extension is refused by name (the glTF rule for a loader that lacks one):
#: trimesh reads no Draco or meshopt compression and no quantized attributes, and baked
#: on with what it could not decode.
GLTF_HARMLESS_EXTENSIONS = ("KHR_materials_", "KHR_texture_", "EXT_texture_",
                            "KHR_lights_punctual", "KHR_xmp_json_ld")
#: Mesh compressions, named as such in the message.
_GLTF_COMPRESSIONS = ("KHR_draco_mesh_compression", "EXT_meshopt_compression",
                      "KHR_meshopt_compression")


def _gltf_source(p: Path, role: str) -> GltfSource:
    """The file object trimesh loads glTF/GLB `p` from, after the checks trimesh does
    not make; `InputError` naming the file for what it would read wrong or word badly.

    - the JSON (a .gltf file, a GLB's JSON chunk) must parse and be an object (random
      bytes named .gltf were "FileNotFoundError: model.gltf");
    - an extension in ``extensionsRequired`` outside `GLTF_HARMLESS_EXTENSIONS`
      (Draco, meshopt) is refused by name (trimesh baked the undecoded data);
    - a sparse accessor a primitive reads (its attributes or indices) is refused:
      trimesh ignores the substitution and baked the base values;
    - the materials tagged, and primitives given one (`_tag_gltf_materials`).
    Returns a `GltfSource`: the bytes trimesh loads, and the file's materials.
    """
    import io
    import json
    import struct

    data = p.read_bytes()
    glb = data[:4] == b"glTF"
    fmt = "GLB" if glb else "glTF"
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark, which trimesh refused
        data = data[3:]
    from .textures import gltf_json

    try:
        doc, length = gltf_json(data)
    except (ValueError, struct.error, RecursionError) as exc:  # UnicodeDecodeError too
        raise InputError(f"cannot read {role}: not a valid {fmt} file (not JSON: "
                         f"{_one_line(exc)[:120]})", p) from None
    if not isinstance(doc, dict):
        raise InputError(f"cannot read {role}: not a valid {fmt} file (its JSON is a "
                         f"{type(doc).__name__}, not an object)", p)
    problem = _gltf_problem(doc)
    if problem:
        raise InputError(f"cannot read {role}: {problem}", p)
    glb_bin = _glb_binary_chunk(data, 20 + length) if glb else None
    materials = _tag_gltf_materials(doc, p, glb_bin)
    if not _keep_gltf_attributes(doc) and materials is None:
        return GltfSource(io.BytesIO(data), GltfMaterials([], []))
    materials = materials or GltfMaterials([], [])
    text = json.dumps(doc).encode()
    if not glb:
        return GltfSource(io.BytesIO(text), materials)
    text += b" " * (-len(text) % 4)  # chunks are 4-byte aligned, JSON padded with spaces
    rest = data[20 + length:]
    head = struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + len(rest))
    return GltfSource(io.BytesIO(head + struct.pack("<I4s", len(text), b"JSON") + text
                                 + rest), materials)


@dataclass(frozen=True)
class GltfMaterials:
    """A glTF file's materials as the load keeps them: `names` by index (the file's, or
    "material_<i>" for an unnamed one) and their `textures` (`textures.MaterialTextures`).
    trimesh loads each material under a tag naming its index (`_tag_gltf_materials`),
    which `name_of` reads back from a loaded primitive."""

    names: list[str]
    textures: list[MaterialTextures]

    def name_of(self, tm) -> str:
        """The material name of a primitive trimesh loaded, "" for none."""
        material = getattr(getattr(tm, "visual", None), "material", None)
        tag = str(getattr(material, "name", "") or "")
        if tag.startswith(_MATERIAL_TAG) and tag[len(_MATERIAL_TAG):].isdigit():
            index = int(tag[len(_MATERIAL_TAG):])
            if index < len(self.names):
                return self.names[index]
        return ""

    def textures_of(self, name: str) -> dict[str, MaterialTextures]:
        """{name: its textures} for a material of the file with any, else {}."""
        for n, tex in zip(self.names, self.textures, strict=True):
            if n == name and (tex.base_color or tex.normal or tex.base_color_factor):
                return {name: tex}
        return {}


@dataclass(frozen=True)
class GltfSource:
    """What trimesh loads a glTF/GLB from (`file`), and the file's `materials`."""

    file: object
    materials: GltfMaterials


#: The name a glTF material is loaded under: this and its index (`GltfMaterials`).
_MATERIAL_TAG = "bakecli-material-"


def _glb_binary_chunk(data: bytes, at: int) -> bytes | None:
    """The BIN chunk of GLB `data` whose second chunk starts at byte `at`, or None."""
    import struct

    if len(data) < at + 8:
        return None
    size, kind = struct.unpack_from("<I4s", data, at)
    return data[at + 8: at + 8 + size] if kind == b"BIN\0" else None


def _tag_gltf_materials(doc: dict, p: Path, glb_bin: bytes | None) -> GltfMaterials | None:
    """Prepare glTF document `doc` (in place) for trimesh so that what bakecli reads
    survives its load, and return its materials; None when nothing needed changing.

    - every primitive with TEXCOORD_0 or COLOR_0 gets a material: trimesh keeps a
      primitive's UVs only when it has one (a glTF without materials is valid), and
      keeps COLOR_0 as stored (not cut to 8 bits) only beside one; the missing ones are
      one default material ({"name": "bakecli-default"}), the geometry untouched;
    - each material is renamed `_MATERIAL_TAG` + its index, so a loaded primitive's
      material names the file's material even where names repeat or are missing.
    """
    from .textures import gltf_material_textures

    try:
        materials = doc.get("materials", [])
        if not isinstance(materials, list) or not all(isinstance(m, dict)
                                                      for m in materials):
            return None  # trimesh reports what is wrong with the file
        names = [m["name"] if isinstance(m.get("name"), str) and m["name"] else
                 f"material_{i}" for i, m in enumerate(materials)]
        textures = gltf_material_textures(doc, p, glb_bin)
        prims = [prim for mesh in doc.get("meshes", []) for prim in mesh.get("primitives", [])
                 if {"TEXCOORD_0", "COLOR_0"} & set(prim.get("attributes", {}))
                 and "material" not in prim]
    except (AttributeError, TypeError):
        return None
    if not prims and not materials:
        return None
    for i, m in enumerate(materials):
        m["name"] = f"{_MATERIAL_TAG}{i}"
    if prims:
        materials.append({"name": "bakecli-default"})
        doc["materials"] = materials
        for prim in prims:
            prim["material"] = len(materials) - 1
    return GltfMaterials(names, textures)


def _keep_gltf_attributes(doc: dict) -> bool:
    """Rename what trimesh would drop of each triangle primitive (`doc` in place) to a
    name it keeps as a custom vertex attribute (one starting with "_"): TANGENT (only
    beside NORMAL: glTF ignores tangents without normals) to `_GLTF_TANGENT`, TEXCOORD_1
    to `_GLTF_TEXCOORD_1`. True if any was."""
    kept = False
    try:
        for mesh in doc.get("meshes", []):
            for prim in mesh.get("primitives", []):
                attrs = prim.get("attributes", {})
                if prim.get("mode", 4) != 4:
                    continue
                if "TANGENT" in attrs and "NORMAL" in attrs and _GLTF_TANGENT not in attrs:
                    attrs[_GLTF_TANGENT] = attrs.pop("TANGENT")
                    kept = True
                if "TEXCOORD_1" in attrs and _GLTF_TEXCOORD_1 not in attrs:
                    attrs[_GLTF_TEXCOORD_1] = attrs.pop("TEXCOORD_1")
                    kept = True
    except (AttributeError, TypeError):
        return kept  # trimesh reports what is wrong with the file
    return kept


def _gltf_problem(doc: dict) -> str | None:
    """What in glTF document `doc` bakecli would read wrong (`_gltf_source`), or None.
    Malformed parts (a list where an object belongs) are left to trimesh to word."""
    required = doc.get("extensionsRequired", [])
    for name in required if isinstance(required, list) else []:
        if not isinstance(name, str) or name.startswith(GLTF_HARMLESS_EXTENSIONS):
            continue
        what = "a mesh compression, " if name in _GLTF_COMPRESSIONS else ""
        return (f"it requires the glTF extension {name!r} ({what}which bakecli cannot "
                "decode); export it without")
    problem = _gltf_structure_problem(doc)
    if problem:
        return f"not a valid glTF file ({problem})"
    accessors = doc.get("accessors", [])
    meshes = doc.get("meshes", [])
    for m, mesh in enumerate(meshes):
        prims = mesh.get("primitives", []) if isinstance(mesh, dict) else []
        for prim in prims if isinstance(prims, list) else []:
            if not isinstance(prim, dict):
                continue
            attributes = prim.get("attributes", {})
            used = list(attributes.items()) if isinstance(attributes, dict) else []
            used.append(("indices", prim.get("indices")))
            for semantic, index in used:
                if (isinstance(index, int) and 0 <= index < len(accessors)
                        and isinstance(accessors[index], dict)
                        and "sparse" in accessors[index]):
                    return (f"accessor {index} ({semantic} of mesh {m}) is sparse, which "
                            "bakecli does not read; export it without sparse accessors")
    return None


#: componentType -> name, and type -> components, of a glTF accessor.
_GLTF_COMPONENT_TYPES = {5120: "BYTE", 5121: "UNSIGNED_BYTE", 5122: "SHORT",
                         5123: "UNSIGNED_SHORT", 5125: "UNSIGNED_INT", 5126: "FLOAT"}
_GLTF_TYPES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _gltf_structure_problem(doc: dict) -> str | None:
    """The first field of `doc` that the glTF 2.0 schema requires and trimesh indexes
    without a check (it raised "KeyError: 'byteLength'", "'int' object is not
    subscriptable"), missing or of the wrong type: the top-level arrays, the meshes'
    primitives and attributes, the nodes' mesh, the accessors', buffer views' and
    buffers' indices, counts and lengths. None when they are in order."""
    def whole(value, lo: int = 0) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and value >= lo

    def ref(value, table: str) -> bool:
        return whole(value) and value < len(doc.get(table, []))

    for table in ("accessors", "bufferViews", "buffers", "meshes", "nodes", "scenes"):
        items = doc.get(table, [])
        if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
            return f"{table!r} must be a list of objects"
    for i, buffer in enumerate(doc.get("buffers", [])):
        if not whole(buffer.get("byteLength"), 1):
            return f"buffer {i}: 'byteLength' must be a whole number of at least 1"
        if "uri" in buffer and not isinstance(buffer["uri"], str):
            return f"buffer {i}: 'uri' must be a string"
    for i, view in enumerate(doc.get("bufferViews", [])):
        if not ref(view.get("buffer"), "buffers"):
            return f"buffer view {i}: 'buffer' must name one of the file's buffers"
        if not whole(view.get("byteLength"), 1) or not whole(view.get("byteOffset", 0)):
            return f"buffer view {i}: 'byteLength' and 'byteOffset' must be whole numbers"
        if "byteStride" in view and not whole(view["byteStride"], 4):
            return f"buffer view {i}: 'byteStride' must be a whole number of at least 4"
    for i, acc in enumerate(doc.get("accessors", [])):
        if "bufferView" in acc and not ref(acc["bufferView"], "bufferViews"):
            return f"accessor {i}: 'bufferView' must name one of the file's buffer views"
        kind, shape = acc.get("componentType"), acc.get("type")
        if not (whole(kind) and kind in _GLTF_COMPONENT_TYPES):
            return f"accessor {i}: 'componentType' {kind!r} is not one of glTF's"
        if not (isinstance(shape, str) and shape in _GLTF_TYPES):
            return f"accessor {i}: 'type' {shape!r} is not one of glTF's"
        if not whole(acc.get("count"), 1) or not whole(acc.get("byteOffset", 0)):
            return f"accessor {i}: 'count' and 'byteOffset' must be whole numbers"
    for m, mesh in enumerate(doc.get("meshes", [])):
        prims = mesh.get("primitives")
        if not isinstance(prims, list) or not prims or not all(isinstance(x, dict)
                                                                for x in prims):
            return f"mesh {m}: 'primitives' must be a list of objects"
        for prim in prims:
            attributes = prim.get("attributes")
            if not isinstance(attributes, dict) or not all(
                    ref(a, "accessors") for a in attributes.values()):
                return f"mesh {m}: a primitive's 'attributes' must name accessors"
            if "POSITION" not in attributes:
                return f"mesh {m}: a primitive has no POSITION attribute"
            if "indices" in prim and not ref(prim["indices"], "accessors"):
                return f"mesh {m}: a primitive's 'indices' must name an accessor"
    for n, node in enumerate(doc.get("nodes", [])):
        if "mesh" in node and not ref(node["mesh"], "meshes"):
            return f"node {n}: 'mesh' must name one of the file's meshes"
    return None


def _refuse_dropped_uvs(p: Path, parts: list, role: str, data: bytes | None = None,
                        no_vt: bool = False) -> None:
    """The mesh came out without UVs: refuse, naming the faces or parts, when the file
    holds UVs (OBJ ``vt`` lines that some face does not use or cannot, or some parts with
    UVs and some without) rather than let the bake unwrap and not match the asset.
    `data`: the OBJ's bytes, when read; `no_vt`: its scan found no vt lines."""
    with_uv = [name for name, m in parts if m.uvs is not None]
    if with_uv:
        without = [name for name, m in parts if m.uvs is None]
        raise InputError(f"{role}: parts {', '.join(without[:3])}"
                         f"{' and more' if len(without) > 3 else ''} have no UVs while "
                         f"{', '.join(with_uv[:3])} have; give every part UVs", p)
    if p.suffix.lower() == ".obj" and not no_vt:
        problem = _obj_uv_problem(p.read_bytes() if data is None else data)
        if problem:
            raise InputError(f"{role} has texture coordinates (vt) that cannot be used: "
                             f"{problem}; give every face valid vt indices, or remove the "
                             "vt lines to unwrap", p)


def _obj_uv_problem(data: bytes) -> str | None:
    """Which face lines of an OBJ with ``vt`` lines lack a texture index or name one the
    file does not have ("line 10: a face without vt; line 12: vt 9 of 4"), or None."""
    if b"vt" not in data:  # a scan of the bytes, 30x faster than the pattern's
        return None
    n_vt = len(re.findall(rb"^[ \t]*vt[ \t]", data, re.M))
    if n_vt == 0:
        return None
    problems: list[str] = []
    count = 0
    for m in re.finditer(rb"^[ \t]*f[ \t]+([^\r\n]*)", data, re.M):
        refs = [c.split(b"/") for c in m.group(1).split()]
        missing = any(len(r) < 2 or not r[1] for r in refs)
        bad = [int(r[1]) for r in refs if len(r) > 1 and r[1].lstrip(b"-").isdigit()
               and not (1 <= abs(int(r[1])) <= n_vt)]
        if missing or bad:
            count += 1
            if len(problems) < 3:
                line = data.count(b"\n", 0, m.start()) + 1
                problems.append(f"line {line}: " + ("a face without vt" if missing else
                                                    f"vt {bad[0]} of {n_vt}"))
    if not count:
        return None
    more = f" ({count} faces in all)" if count > len(problems) else ""
    return "; ".join(problems) + more


def combine(meshes: list[MeshArrays], path: str = "") -> MeshArrays:
    """Concatenate meshes; normals/UVs (each set)/tangents survive only if every mesh has
    them. Vertex
    colours survive if any mesh has them, the others' vertices white and opaque (what
    a renderer multiplies by where a mesh has no colours: glTF's rule). Materials of
    one name are one material (the first one's textures kept)."""
    offsets = np.cumsum([0] + [len(m.positions) for m in meshes])
    part_offsets = np.cumsum([0] + [len(m.part_names) for m in meshes])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=False)])
    face_part = np.concatenate(
        [m.face_part + o for m, o in zip(meshes, part_offsets, strict=False)]
    ).astype(np.int32)
    names = [n for m in meshes for n in m.part_names]
    normals = (
        np.concatenate([m.normals for m in meshes])
        if all(m.normals is not None for m in meshes) else None
    )
    uvs = (
        np.concatenate([m.uvs for m in meshes])
        if all(m.uvs is not None for m in meshes) else None
    )
    positions = np.concatenate([m.positions for m in meshes])
    spaces = {m.color_space for m in meshes if m.colors is not None}
    space = spaces.pop() if len(spaces) == 1 else "sRGB"
    colors = (
        np.concatenate([_colors_in(m, space) for m in meshes])
        if any(m.colors is not None for m in meshes) else None
    )
    materials: dict[str, int] = {}
    face_material = np.concatenate(
        [np.array([materials.setdefault(n, len(materials)) for n in m.material_names],
                  np.int32)[m.face_material] for m in meshes]).astype(np.int32)
    textures: dict[str, MaterialTextures] = {}
    for m in meshes:
        for name, tex in m.material_textures.items():
            textures.setdefault(name, tex)
    sources: dict[str, str] = {}
    for m in meshes:
        if m.path and m.path != path:
            sources.setdefault(m.path, "geometry")
        for source, kind in m.sources.items():
            sources.setdefault(source, kind)
    tangents = (np.concatenate([m.tangents for m in meshes])
                if all(m.tangents is not None for m in meshes) else None)
    uvs1 = (np.concatenate([m.uvs1 for m in meshes])
            if all(m.uvs1 is not None for m in meshes) else None)
    return MeshArrays(positions, faces, normals, uvs, face_part, names, path, colors,
                      face_material, list(materials), textures, space, sources, tangents,
                      uvs1)


def _colors_in(mesh: MeshArrays, space: str) -> np.ndarray:
    """(V, 4) colours of `mesh` in colour space `space` (white where it has none; a
    linear mesh's RGB sRGB-encoded for an "sRGB" whole, alpha as it is)."""
    if mesh.colors is None:
        return np.ones((len(mesh.positions), 4))
    if mesh.color_space == space:
        return mesh.colors
    from ..maps.codecs import linear_to_srgb, srgb_to_linear

    out = mesh.colors.copy()
    convert = linear_to_srgb if space == "sRGB" else srgb_to_linear
    out[:, :3] = convert(out[:, :3])
    return out


#: Largest coordinate magnitude accepted, object units. Rays, BVHs and xatlas work in
#: float32: at 1e30 products overflow (xatlas hung at 2.1 GB for the 600 s timeout and
#: numpy warned of overflow); no asset is a light year across in any unit.
MAX_COORDINATE = 1e15
#: Largest UV magnitude accepted: UVs wrap, and beyond this float32 has no fraction left.
MAX_UV = 1e6


def validate_mesh(mesh: MeshArrays, role: str = "mesh") -> None:
    """Raise `InputError` for a mesh without faces, out-of-range indices or NaN/infinite
    values.

    Non-finite values are refused rather than repaired: a NaN position has no meaningful
    replacement, and one NaN in a vertex poisons every ray and frame that touches it. The
    message names the file and counts the vertices with a bad value, per attribute.
    Degenerate triangles are not an error (see the module docstring).
    """
    where = mesh.path or None
    n = len(mesh.positions)
    if len(mesh.faces) == 0:
        raise InputError(f"{role} has no triangles", where)
    if mesh.faces.size and (mesh.faces.min() < 0 or mesh.faces.max() >= n):
        raise InputError(f"{role} has face indices outside its {n} vertices", where)
    if len(mesh.face_material) != len(mesh.faces) or (
            mesh.face_material.size and (mesh.face_material.min() < 0 or
                                         mesh.face_material.max() >= len(mesh.material_names))):
        raise InputError(f"{role} has face materials outside its "
                         f"{len(mesh.material_names)} materials", where)
    if mesh.colors is not None and mesh.colors.shape != (n, 4):
        raise InputError(f"{role} has {len(mesh.colors)} vertex colours for {n} vertices",
                         where)
    for label, arr in (("positions", mesh.positions), ("normals", mesh.normals),
                       ("UVs", mesh.uvs), ("vertex colours", mesh.colors)):
        if arr is not None and not np.isfinite(arr).all():
            bad = int((~np.isfinite(arr)).any(axis=1).sum())
            raise InputError(
                f"{role} has NaN or infinite {label} at {bad} of its {len(arr)} vertices",
                where)
    for label, arr, limit in (("positions", mesh.positions, MAX_COORDINATE),
                              ("UVs", mesh.uvs, MAX_UV)):
        if arr is not None and arr.size and np.abs(arr).max() > limit:
            bad = int((np.abs(arr) > limit).any(axis=1).sum())
            raise InputError(f"{role} has {label} beyond +-{limit:g} at {bad} of its "
                             f"{len(arr)} vertices (an export scale gone wrong?)", where)


def _check_readable(p: Path, role: str) -> None:
    """Refuse, naming the file, what cannot be a mesh file, before any reader sees it."""
    if not p.exists():
        raise InputError(f"{role} file does not exist", p)
    if p.is_dir():
        raise InputError(f"{role} is a directory, not a mesh file", p)
    if not p.is_file():  # a FIFO or device: reading could block forever or never end
        raise InputError(f"{role} is not a regular file", p)
    if p.suffix.lower() not in MESH_EXTENSIONS:
        known = ", ".join(e[1:] for e in MESH_EXTENSIONS)
        raise InputError(
            f"unknown mesh format {p.suffix or '(no extension)'!r}; use {known}", p)
    try:
        with open(p, "rb") as fh:
            head = fh.read(1)
    except OSError as exc:
        raise InputError(f"cannot read {role} ({exc.strerror or exc})", p) from None
    if not head:
        raise InputError(f"{role} file is empty", p)
    problem = _header_problem(p)
    if problem:
        raise InputError(f"cannot read {role}: {problem}", p)
    _check_load_memory(p, role)


#: Peak memory of a load per byte of file, measured with /usr/bin/time on trimesh 4
#: (RSS above the interpreter's): a 12.8 MB OBJ of 327,680 triangles 7.3x, a 24.9 MB
#: binary PLY of 1.3M triangles 3.5x, a 4.1 MB binary STL 4.8x. Text is parsed through
#: Python strings and copies; binary maps straight into arrays.
_LOAD_BYTES_PER_BYTE = {"text": 8, "binary": 4}


def _check_load_memory(p: Path, role: str) -> None:
    """Refuse, before reading it, a mesh file whose load would not fit in the memory
    this process may use (MemAvailable, a container's limit, ``ulimit -v``): a 2 GB OBJ
    is read whole and parsed into several times its size, and would otherwise be killed
    (or swap the machine) halfway instead of failing with a line that says why."""
    from ..system import address_space_left, available_memory

    size = p.stat().st_size
    text = p.suffix.lower() in (".obj", ".off", ".usda", ".fbx") or _ascii_ply(p)
    need = size * _LOAD_BYTES_PER_BYTE["text" if text else "binary"]
    limits = [(available_memory(), "this machine has {} GiB available"),
              (address_space_left(0), "the address-space limit (ulimit -v) leaves {} GiB")]
    for avail, says in limits:
        if avail is not None and need > avail:
            raise InputError(
                f"cannot read {role}: a {size / 2**30:.2f} GiB {p.suffix[1:].upper()} file "
                f"needs about {need / 2**30:.1f} GiB of memory to load; "
                + says.format(f"{avail / 2**30:.1f}"), p)


def _ascii_ply(p: Path) -> bool:
    """Whether `p` is a PLY whose header says ``format ascii`` (text, parsed as such)."""
    if p.suffix.lower() != ".ply":
        return False
    with open(p, "rb") as fh:
        return "ascii" in ply_header(fh.read(1 << 16)).formats


#: Bytes of each PLY scalar type.
_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2,
              "int16": 2, "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4,
              "float": 4, "float32": 4, "double": 8, "float64": 8}


def _header_problem(p: Path) -> str | None:
    """Why a PLY, GLB or binary STL cannot be what it claims, judged from its first
    64 KiB and its size before any reader loads it (a 100 MB all-zero .ply took 16.6 s
    and 960 MB to be refused, a 2 GB sparse one ran on at 10.6 GB): the magic bytes, and
    the element counts of the header against the bytes the file holds. None when the
    header is plausible (or the format has no such header: OBJ, OFF, ASCII STL)."""
    ext = p.suffix.lower()
    size = p.stat().st_size
    with open(p, "rb") as fh:
        head = fh.read(1 << 16)
    if ext == ".ply":
        return _ply_header_problem(head, size)
    if ext in SCENE_EXTENSIONS:
        return _scene_magic_problem(ext, head)
    if ext == ".glb":
        if head[:4] != b"glTF":
            return "not a valid GLB file (it does not start with 'glTF')"
        declared = int.from_bytes(head[8:12], "little")
        if declared > size:
            return (f"not a valid GLB file (its header declares {declared:,} bytes, the "
                    f"file holds {size:,}; truncated file?)")
    if ext == ".stl" and not head[:5].lower() == b"solid" and size >= 84:
        count = int.from_bytes(head[80:84], "little")
        if 84 + 50 * count > size:
            return (f"not a valid STL file (its header declares {count:,} triangles, "
                    f"{84 + 50 * count:,} bytes; the file holds {size:,}; truncated file?)")
    return None


#: The first bytes of each scene format's encodings: binary FBX, USD crate, usdz (zip).
_FBX_BINARY, _USDC, _USDZ = b"Kaydara FBX Binary  \x00", b"PXR-USDC", b"PK\x03\x04"


def _scene_magic_problem(ext: str, head: bytes) -> str | None:
    """Why a file named .fbx or .usd* cannot be one, from its first bytes: binary FBX or
    text (ASCII FBX); a USD crate (.usdc), ``#usda`` text (.usda), a zip (.usdz), or
    any of the first two (.usd)."""
    def text(data: bytes) -> bool:
        return b"\0" not in data[:4096]

    if ext == ".fbx":
        if head.startswith(_FBX_BINARY) or text(head):
            return None
        return ("not an FBX file (it starts with neither the binary FBX signature nor "
                "text)")
    usda = head.lstrip().startswith(b"#usda")
    ok = {".usdc": head.startswith(_USDC), ".usda": usda, ".usdz": head.startswith(_USDZ),
          ".usd": head.startswith(_USDC) or usda}[ext]
    if ok:
        return None
    wanted = {".usdc": "the USD crate signature 'PXR-USDC'", ".usda": "'#usda'",
              ".usdz": "a zip signature", ".usd": "'PXR-USDC' or '#usda'"}[ext]
    return f"not a {ext[1:].upper()} file (it does not start with {wanted})"


def _ply_header_problem(head: bytes, size: int) -> str | None:
    """`_header_problem` for PLY: 'ply' first, an end_header within 64 KiB, and at least
    the bytes the declared elements need (binary: each scalar's size, a list's count;
    ASCII: two characters per value)."""
    if not head.startswith(b"ply") or head[3:4] not in (b"\n", b"\r"):
        return "not a valid PLY file (it does not start with 'ply')"
    header = ply_header(head)
    if header.end < 0:
        return "not a valid PLY file (no end_header in its first 64 KiB)"
    need, elements = 0, []
    for element in header.elements:
        count = element.count
        elements.append(f"{count:,} {element.name}")
        for words in element.props:
            if not header.binary:
                need += 2 * count
            elif words[0] == "list" and len(words) >= 4:
                need += _PLY_SIZES.get(words[1], 1) * count
            else:
                need += _PLY_SIZES.get(words[0], 1) * count
    have = size - header.end
    if need > have:
        return (f"not a valid PLY file (its header declares {', '.join(elements)}, which "
                f"need at least {need:,} bytes; it holds {have:,} after the header: "
                "truncated or corrupt)")
    return None


#: OBJ element lines with too few fields: what a file cut mid-line leaves at its end.
_OBJ_SHORT_LINES = (
    (re.compile(rb"^[ \t]*f(?:[ \t]+\S+){0,2}[ \t]*\r?$", re.M), "a face with fewer than 3 "
     "corners"),
    (re.compile(rb"^[ \t]*v(?:[ \t]+\S+){0,2}[ \t]*\r?$", re.M), "a vertex with fewer than 3 "
     "coordinates"),
    (re.compile(rb"^[ \t]*vn(?:[ \t]+\S+){0,2}[ \t]*\r?$", re.M), "a normal with fewer than 3 "
     "coordinates"),
    (re.compile(rb"^[ \t]*vt[ \t]*\r?$", re.M), "a texture coordinate without values"),
    # OBJ indices start at 1 (negative ones count back): 0 names nothing, and trimesh
    # read it as the last vertex ("100% of rays missed")
    (re.compile(rb"^[ \t]*f[ \t][^\n]*?(?<=[ \t/])0(?=[/ \t\r\n]|$)", re.M),
     "a face with index 0 (OBJ indices start at 1)"),
)


def _check_obj_text(p: Path, role: str) -> tuple[bytes, object]:
    """Refuse an OBJ that is not text or has a truncated element line; return its bytes
    and its compiled scan (`meshread.ObjScan`, or None where the scanner declined).

    trimesh's OBJ reader skips a malformed last face silently and would bake a mesh with
    a hole; a file cut short usually ends inside a line, which leaves a face with fewer
    than 3 corners or a vertex with fewer than 3 coordinates. A cut that falls exactly at
    a line end cannot be told from a complete file (OBJ has no element counts).

    A file the compiled scanner accepts (`meshread.scan_obj`: its plain grammar has none
    of the lines below) skips the patterns, which take seconds on a million faces; the
    others are searched as before.
    """
    from . import meshread

    try:
        with open(p, "rb") as fh:  # junk shows in its first MiB: judge that before it all
            nul = fh.read(2**20).find(b"\0")
        data = p.read_bytes() if nul < 0 else b""
    except OSError as exc:
        raise InputError(f"cannot read {role} ({exc.strerror or exc})", p) from None
    scan = meshread.scan_obj(data) if nul < 0 else "binary"
    if not isinstance(scan, str):
        if scan.last_is_element and not scan.final_newline:
            log.warning("%s: the last line has no line break: if the file was cut short, "
                        "elements are missing", p)
        return data, scan
    nul = nul if nul >= 0 else data.find(b"\0")
    if nul >= 0:
        raise InputError(f"cannot read {role}: not a text OBJ file (binary data at byte "
                         f"{nul}); corrupt file?", p)
    for pattern, what in _OBJ_SHORT_LINES:
        m = pattern.search(data)
        if m:
            line = data.count(b"\n", 0, m.start()) + 1
            raise InputError(f"cannot read {role}: line {line} is {what} (truncated or "
                             "corrupt file?)", p)
    # the last line is where a cut lands: a face corner cut after a slash ("7/") or
    # corners of different forms ("1/1/1 2/2/2 3/3") cannot be a complete face line
    body = data.rstrip(b" \t\r\n")
    last = body[body.rfind(b"\n") + 1:].split()
    if last and last[0] == b"f":
        forms = {c.count(b"/") for c in last[1:]}
        if len(forms) > 1 or any(c.endswith(b"/") for c in last[1:]):
            line = body.count(b"\n") + 1
            raise InputError(f"cannot read {role}: line {line} is a face cut short "
                             "(truncated file?)", p)
    if last and last[0] in (b"v", b"vt", b"vn", b"f") and not data.endswith(b"\n"):
        log.warning("%s: the last line has no line break: if the file was cut short, "
                    "elements are missing", p)
    return data, None


def _declared_counts(p: Path) -> tuple[int, int] | None:
    """(vertices, faces) a PLY or OFF header declares, or None (other formats, unparsable
    headers: the reader has already accepted the file, so this only adds a check)."""
    ext = p.suffix.lower()
    try:
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return None
    if ext == ".ply":
        counts = {e.name: e.count for e in ply_header(head).elements}
        if "vertex" in counts and "face" in counts:
            return counts["vertex"], counts["face"]
        return None
    if ext == ".off":
        lines = [ln.split(b"#", 1)[0].split() for ln in head.splitlines()]
        tokens = [t for ln in lines for t in ln]
        if tokens and tokens[0].upper().endswith(b"OFF"):
            tokens = tokens[1:]
        try:
            return int(tokens[0]), int(tokens[1])
        except (IndexError, ValueError):
            return None
    return None


def _check_declared_counts(p: Path, mesh: MeshArrays, role: str) -> None:
    """Refuse a PLY or OFF with fewer vertices or faces than its header declares.

    trimesh reads an ASCII PLY or an OFF cut short without complaint and returns the
    faces it found; a bake of that mesh would have holes. Polygons are triangulated, so
    a complete file has at least as many triangles as it declares faces.
    """
    declared = _declared_counts(p)
    if declared is None:
        return
    n_v, n_f = declared
    if len(mesh.positions) < n_v or len(mesh.faces) < n_f:
        raise InputError(
            f"cannot read {role}: the header declares {n_v} vertices and {n_f} faces, the "
            f"file holds {len(mesh.positions)} and {len(mesh.faces)} (truncated file?)", p)


def _corrupt_reason(p: Path, exc: Exception) -> str:
    """A short reason for a file the reader rejected, worded for the person who made it."""
    fmt = p.suffix.lower().lstrip(".").upper()
    if isinstance(exc, ImportError):  # trimesh guessing the text encoding of binary junk
        detail = "not text or binary data of this format"
    elif isinstance(exc, IndexError):
        detail = "a face refers to a vertex the file does not have; truncated file?"
    elif isinstance(exc, FileNotFoundError) and fmt in ("GLTF", "GLB"):  # a uri
        name = exc.filename or _one_line(exc)
        detail = f"a file it refers to does not exist: {Path(str(name)).name}"
    else:
        text = _one_line(str(exc))
        detail = f"{type(exc).__name__}: {text}" if len(text) < 24 else text
    return f"not a valid {fmt} file ({detail[:160]})"


def _flatten(loaded, path: Path | None = None, role: str = "mesh"
             ) -> list[tuple[str, object]]:
    """(name, trimesh.Trimesh) for every triangle mesh, scene transforms applied.

    A node transform that is not finite or is singular (scale 0: every point at one
    place) is refused, naming the node: applied, it gave NaN normals and numpy warnings
    on stderr."""
    import trimesh

    if isinstance(loaded, trimesh.Trimesh):
        return [(loaded.metadata.get("name") or "mesh", loaded)] if len(loaded.faces) else []
    if isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            geom = loaded.geometry.get(geom_name)
            if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
                continue
            transform = np.asarray(transform, dtype=np.float64)
            if not np.isfinite(transform).all():
                raise InputError(f"{role}: node {str(node)!r} has a NaN or infinite "
                                 "transform", path)
            with np.errstate(all="ignore"):
                det = np.linalg.det(transform[:3, :3])
            if not (np.isfinite(det) and abs(det) > 1e-30):
                raise InputError(f"{role}: node {str(node)!r} has a singular transform "
                                 "(a scale of 0 flattens it)", path)
            normals = _file_normals(geom)
            colors = _file_colors(geom)
            tangents = _file_tangents(geom)
            geom = geom.copy()
            if normals is not None:
                geom.vertex_normals = normals
            if colors is not None:  # the copy drops a texture visual's colours
                geom.metadata[_COLORS_KEY] = colors
            if tangents is not None:
                geom.metadata[_TANGENTS_KEY] = _transformed_tangents(tangents, transform)
            geom.apply_transform(transform)
            parts.append((str(node if node != loaded.graph.base_frame else geom_name), geom))
        return parts
    return []


def _single_part_name(stored: str, path: Path) -> str:
    """The part name of a file holding one mesh: the file stem (``door_high.obj`` ->
    ``door_high``, so bake groups can be given as one file per part), unless only the
    name stored in the file (object or node) has a ``_low`` / ``_high`` suffix."""
    from ..groups import group_key

    if group_key(path.stem) is None and group_key(stored) is not None:
        return stored
    return path.stem


def _file_normals(tm) -> np.ndarray | None:
    """The vertex normals stored in the file, or None (trimesh caches loaded normals)."""
    cached = tm._cache.cache.get("vertex_normals")
    if cached is None or len(cached) != len(tm.vertices):
        return None
    return np.asarray(cached, dtype=np.float64)


def _file_uvs(tm) -> np.ndarray | None:
    """(V, 2) UVs of a loaded trimesh, or None. OBJ allows ``vt u`` alone (v = 0) and
    ``vt u v w``: one column is padded with v = 0, a third dropped."""
    uv = getattr(tm.visual, "uv", None)
    if uv is None or len(uv) != len(tm.vertices):
        return None
    uv = np.asarray(uv, dtype=np.float64).reshape(len(uv), -1)
    if uv.shape[1] == 1:
        uv = np.c_[uv, np.zeros(len(uv))]
    return uv[:, :2]


def _concatenate(parts: list[tuple[str, MeshArrays]], path: str) -> MeshArrays:
    meshes = []
    for name, m in parts:
        meshes.append(MeshArrays(m.positions, m.faces, m.normals, m.uvs, None, [name], path,
                                 m.colors, m.face_material, m.material_names,
                                 m.material_textures, m.color_space, tangents=m.tangents,
                                 uvs1=m.uvs1))
    return meshes[0] if len(meshes) == 1 else combine(meshes, path)


#: Where `_flatten` keeps a scene node's colours on its copy (`_file_colors`).
_COLORS_KEY = "bakecli:colors"
#: Where `_flatten` keeps a part's tangents, node transform applied.
_TANGENTS_KEY = "bakecli:tangents"
#: The names a glTF primitive's TANGENT and TEXCOORD_1 are loaded under
#: (`_keep_gltf_attributes`): trimesh keeps custom attributes (names starting with "_")
#: and drops both.
_GLTF_TANGENT = "_BAKECLI_TANGENT"
_GLTF_TEXCOORD_1 = "_BAKECLI_TEXCOORD_1"


def _file_tangents(tm) -> np.ndarray | None:
    """(V, 4) float64 the glTF TANGENT of a loaded trimesh (`_keep_gltf_attributes`), or
    None: none, not float, not one VEC4 per vertex, not finite, or some xyz zero."""
    if _TANGENTS_KEY in tm.metadata:
        return tm.metadata[_TANGENTS_KEY]
    raw = getattr(tm, "vertex_attributes", {}).get(_GLTF_TANGENT)
    if raw is None or not np.issubdtype(np.asarray(raw).dtype, np.floating):
        return None  # glTF's TANGENT is float (quantized files are refused on load)
    raw = np.asarray(raw, dtype=np.float64)
    if raw.shape != (len(tm.vertices), 4) or not np.isfinite(raw).all():
        return None
    if not (np.einsum("ij,ij->i", raw[:, :3], raw[:, :3]) > 1e-12).all():
        return None  # a zero tangent has no direction: MikkTSpace, not the map's x, y lost
    return raw


def _file_uvs1(tm) -> np.ndarray | None:
    """(V, 2) float64 the glTF TEXCOORD_1 of a loaded trimesh (`_keep_gltf_attributes`),
    v flipped to bakecli's v up as trimesh flips TEXCOORD_0; normalized 8/16-bit codes
    over their maximum. None: none, not one pair per vertex, or not finite."""
    raw = getattr(tm, "vertex_attributes", {}).get(_GLTF_TEXCOORD_1)
    if raw is None:
        return None
    raw = np.asarray(raw)
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(raw.dtype, 1.0)
    uv = raw.astype(np.float64) / scale
    if uv.shape != (len(tm.vertices), 2) or not np.isfinite(uv).all():
        return None
    return np.c_[uv[:, 0], 1.0 - uv[:, 1]]


def _transformed_tangents(tangents: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Tangents (V, 4) under a node's 4x4 `transform`: xyz a direction (the linear part,
    renormalised), w negated where the transform mirrors (its determinant is negative),
    so that w cross(N, T) stays the transformed bitangent."""
    m = transform[:3, :3]
    xyz = tangents[:, :3] @ m.T
    with np.errstate(invalid="ignore", divide="ignore"):
        xyz /= np.linalg.norm(xyz, axis=1, keepdims=True)
    w = tangents[:, 3:] * (-1.0 if np.linalg.det(m) < 0 else 1.0)
    return np.concatenate([np.nan_to_num(xyz), w], axis=1)


def _file_colors(tm) -> np.ndarray | None:
    """(V, 4) float64 RGBA vertex colours of a loaded trimesh in [0, 1], or None: a
    glTF COLOR_0 as stored (kept raw by trimesh beside a material: normalized 8/16-bit
    codes over their maximum, floats as they are, RGB given alpha 1), else trimesh's
    8-bit vertex colours (PLY, OFF) over 255."""
    if _COLORS_KEY in tm.metadata:
        return tm.metadata[_COLORS_KEY]
    visual = tm.visual
    raw = getattr(visual, "vertex_attributes", {}).get("color") if hasattr(
        visual, "vertex_attributes") else None
    if raw is None and getattr(visual, "kind", None) == "vertex":
        raw = visual.vertex_colors
    if raw is None:
        return None
    raw = np.asarray(raw)
    if raw.ndim != 2 or len(raw) != len(tm.vertices) or raw.shape[1] not in (3, 4):
        return None
    scale = {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(raw.dtype, 1.0)
    out = np.ones((len(raw), 4), np.float64)
    out[:, : raw.shape[1]] = raw.astype(np.float64) / scale
    return out


def write_mesh(mesh: MeshArrays, path: str | os.PathLike) -> Path:
    """Write a mesh with its UVs and normals, atomically (temp file, then rename).

    OBJ gets v/vt/vn; other formats are whatever trimesh writes for them. Vertices are
    written in order and never merged, so the file holds exactly the UVs baked for.
    """
    import trimesh
    import trimesh.visual

    from ..atomic import atomic_path, write_bytes_verified

    p = Path(path)
    visual = trimesh.visual.TextureVisuals(uv=mesh.uvs) if mesh.uvs is not None else None
    tm = trimesh.Trimesh(
        mesh.positions, mesh.faces, vertex_normals=mesh.normals, visual=visual, process=False
    )
    file_type = p.suffix.lower().lstrip(".")
    with atomic_path(p) as tmp:
        if file_type == "obj":
            # written here, not by trimesh: its OBJ exporter silently drops `vt` when it
            # cannot build a material (no Pillow installed)
            write_bytes_verified(tmp, _obj_text(mesh))
        else:
            tm.export(tmp, file_type=file_type)
    return p


def _obj_text(mesh: MeshArrays) -> str:
    """Wavefront OBJ text: v, vt (u, v up, as OBJ stores them), vn, then 1-based faces
    whose corners share one index into all three lists (vertices are never merged)."""
    import io

    buf = io.StringIO()
    buf.write("# bakecli\n")
    np.savetxt(buf, mesh.positions, fmt="v %.8f %.8f %.8f")
    if mesh.uvs is not None:
        np.savetxt(buf, mesh.uvs, fmt="vt %.8f %.8f")
    if mesh.normals is not None:
        np.savetxt(buf, mesh.normals, fmt="vn %.8f %.8f %.8f")
    corner = {(True, True): "%d/%d/%d", (True, False): "%d/%d", (False, True): "%d//%d",
              (False, False): "%d"}[(mesh.uvs is not None, mesh.normals is not None)]
    np.savetxt(buf, np.repeat(mesh.faces + 1, corner.count("%d"), axis=1),
               fmt="f " + " ".join([corner] * 3))
    return buf.getvalue()
