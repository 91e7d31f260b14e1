"""glb.py: write a triangle mesh with its MikkTSpace tangents as a binary glTF 2.0 file.

trimesh's glTF exporter writes no TANGENT attribute, so this is a minimal writer of its
own: one mesh, one node, one triangle primitive with POSITION, NORMAL, TEXCOORD_0,
TANGENT and uint32 indices, all little-endian float32, each buffer view 4-byte aligned
(glTF 2.0 spec, "Binary glTF Layout" and "Meshes"). Given the baked tangent-space map as
PNG bytes, the primitive also gets a material whose ``normalTexture`` is that PNG,
embedded in the binary chunk, so a viewer applies the map with exactly these tangents
(metallic 0, roughness 0.5, light grey base colour: a neutral surface that shows the
normals; repeat wrapping, trilinear filtering).

Conventions of the file (the glTF spec's):
- TEXCOORD_0 has its origin at the image's top left, so v is written as 1 - v.
- TANGENT is vec4: xyz the unit tangent along +u, w = +1 or -1 such that
  bitangent = cross(normal, tangent.xyz) * w points up the image (+v in bakecli's UVs).
  These are exactly the frames the tangent-space maps were baked with, so an engine
  that reads them instead of generating its own uses the baker's basis verbatim.
- Positions are object units, unchanged (no axis conversion).
- The normal texture is glTF's convention: rgb = n * 0.5 + 0.5, green = +V (OpenGL), linear.

Importers that do not shade with TANGENT generate MikkTSpace tangents themselves (the glTF
spec asks for MikkTSpace when TANGENT is absent). Blender's importer is one: it keeps
TANGENT only as a custom attribute (glTF-Blender-IO issue 607) and its Normal Map node
uses Blender's own MikkTSpace. Those frames match the baked ones as far as that
MikkTSpace matches mikktspace.c, which `bakecli.tangents` reproduces bit for bit.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np

from .._version import __version__
from .meshio import MeshArrays

_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_FLOAT = 5126
_UNSIGNED_INT = 5125
_TRIANGLES = 4
#: Sampler enums (glTF 2.0 spec, "Samplers"): repeat wrapping, trilinear minification.
_REPEAT = 10497
_LINEAR = 9729
_LINEAR_MIPMAP_LINEAR = 9987


def png_bytes(pixels: np.ndarray, text: dict[str, str] | None = None) -> bytes:
    """A PNG file's bytes for (H, W, 3) RGB or (H, W) greyscale uint8 or uint16 pixels
    (row 0 on top), with `text` as tEXt chunks (Latin-1 keys and values), written in
    memory for embedding.

    Filter 0 (none) on every row, zlib level 6; 16-bit samples big-endian (PNG spec,
    "Chunk layouts" and "Filtering"). Deterministic: the same pixels give the same bytes.
    """
    import zlib

    pix = np.ascontiguousarray(pixels)
    grey = pix.ndim == 2
    if (not grey and (pix.ndim != 3 or pix.shape[2] != 3)) or pix.dtype not in (
            np.uint8, np.uint16):
        raise ValueError(f"pixels must be (H, W, 3) or (H, W) uint8 or uint16, got "
                         f"{pix.shape} {pix.dtype}")
    h, w = pix.shape[:2]
    depth = 8 * pix.dtype.itemsize
    rows = pix.astype(pix.dtype.newbyteorder(">"), copy=False).reshape(h, -1).view(np.uint8)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    colour = 0 if grey else 2  # PNG colour types: greyscale, truecolour
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour,
                                                           0, 0, 0))
    for key, value in (text or {}).items():
        out += chunk(b"tEXt", key.encode("latin-1") + b"\0" + value.encode("latin-1"))
    return out + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")


def glb_bytes(mesh: MeshArrays, tangents: np.ndarray | None = None, name: str = "mesh",
              *, normal_png: bytes | None = None, occlusion_png: bytes | None = None,
              extras: dict | None = None) -> bytes:
    """The GLB file content for `mesh` (positions, faces, normals, uvs), optional
    per-vertex `tangents` (V, 4) float32 (see `frames.vertex_tangents`), and optionally
    the tangent-space normal map as the PNG file's bytes (`normal_png`, OpenGL +Y) and
    the ambient occlusion map as a greyscale PNG's (`occlusion_png`: glTF reads
    occlusion from the R channel, 1 = open), which become the primitive's material
    (`normalTexture`, `occlusionTexture`). `extras` go to the document's
    ``extras.bakecli``."""
    n_vert = len(mesh.positions)
    arrays: list[tuple[str, np.ndarray, str]] = [
        ("POSITION", np.asarray(mesh.positions, "<f4"), "VEC3")]
    if mesh.normals is not None:
        arrays.append(("NORMAL", np.asarray(mesh.normals, "<f4"), "VEC3"))
    if mesh.uvs is not None:
        uv = np.asarray(mesh.uvs, np.float64).copy()
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF texture coordinates: origin top left
        arrays.append(("TEXCOORD_0", uv.astype("<f4"), "VEC2"))
    if tangents is not None:
        tangents = np.asarray(tangents, "<f4")
        if tangents.shape != (n_vert, 4):
            raise ValueError(f"tangents must have shape ({n_vert}, 4), got {tangents.shape}")
        arrays.append(("TANGENT", tangents, "VEC4"))

    blob = bytearray()
    views: list[dict] = []
    accessors: list[dict] = []
    attributes: dict[str, int] = {}

    def add(data: np.ndarray | bytes, target: int | None) -> int:
        while len(blob) % 4:
            blob.append(0)
        raw = data if isinstance(data, bytes) else np.ascontiguousarray(data).tobytes()
        view = {"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)}
        if target is not None:  # image data has no target
            view["target"] = target
        views.append(view)
        blob.extend(raw)
        return len(views) - 1

    for semantic, data, kind in arrays:
        view = add(data, _ARRAY_BUFFER)
        acc = {"bufferView": view, "componentType": _FLOAT, "count": n_vert, "type": kind}
        if semantic == "POSITION":  # required by the spec for POSITION
            acc["min"] = data.min(axis=0).astype(float).tolist() if n_vert else [0.0] * 3
            acc["max"] = data.max(axis=0).astype(float).tolist() if n_vert else [0.0] * 3
        accessors.append(acc)
        attributes[semantic] = len(accessors) - 1
    indices = np.asarray(mesh.faces, "<u4").reshape(-1)
    view = add(indices, _ELEMENT_ARRAY_BUFFER)
    accessors.append({"bufferView": view, "componentType": _UNSIGNED_INT,
                      "count": int(indices.size), "type": "SCALAR"})
    material = None
    pngs = [(key, png, suffix) for key, png, suffix in (
        ("normalTexture", normal_png, "normal_tangent"),
        ("occlusionTexture", occlusion_png, "ao")) if png is not None]
    if pngs:
        baked = {"name": f"{name}_baked", "pbrMetallicRoughness": {
            "baseColorFactor": [0.8, 0.8, 0.8, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.5}}
        images = []
        for i, (key, png, suffix) in enumerate(pngs):
            images.append({"bufferView": add(png, None), "mimeType": "image/png",
                           "name": f"{name}_{suffix}"})
            baked[key] = {"index": i}
        material = {
            "images": images,
            "samplers": [{"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR,
                          "wrapS": _REPEAT, "wrapT": _REPEAT}],
            "textures": [{"sampler": 0, "source": i} for i in range(len(pngs))],
            "materials": [baked],
        }
    while len(blob) % 4:
        blob.append(0)

    primitive = {"attributes": attributes, "indices": len(accessors) - 1, "mode": _TRIANGLES}
    if material is not None:
        primitive["material"] = 0
    doc = {
        "asset": {"version": "2.0", "generator": f"bakecli {__version__}"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [primitive]}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
        **(material or {}),
    }
    bakecli_extras = dict(extras or {})
    if tangents is not None:
        bakecli_extras.setdefault("tangent_basis", "mikktspace")
    if bakecli_extras:
        doc["extras"] = {"bakecli": bakecli_extras}
    text = json.dumps(doc, sort_keys=True, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 4)  # the JSON chunk is padded with spaces
    total = 12 + 8 + len(text) + 8 + len(blob)
    out = bytearray(struct.pack("<4sII", b"glTF", 2, total))
    out += struct.pack("<I4s", len(text), b"JSON") + text
    out += struct.pack("<I4s", len(blob), b"BIN\x00") + blob
    return bytes(out)


def write_glb(path: str | os.PathLike, mesh: MeshArrays, tangents: np.ndarray | None = None,
              *, normal_png: bytes | None = None, occlusion_png: bytes | None = None,
              extras: dict | None = None) -> Path:
    """Write `glb_bytes(mesh, tangents, ...)` to `path` atomically (temp file, then
    rename)."""
    from ..atomic import atomic_path, write_bytes_verified

    p = Path(path)
    data = glb_bytes(mesh, tangents, name=mesh.name, normal_png=normal_png,
                     occlusion_png=occlusion_png, extras=extras)
    with atomic_path(p) as tmp:
        write_bytes_verified(tmp, data)
    return p


def read_glb(path: str | os.PathLike
             ) -> tuple[dict, dict[str, np.ndarray | list[np.ndarray]]]:
    """Parse a GLB written by `write_glb`: (the JSON document, arrays by attribute name
    plus "indices", plus "images": a list of each embedded image's bytes as uint8),
    for tests and `bakecli info`. Only float32 / uint32 accessors of the first
    primitive are decoded."""
    data = Path(path).read_bytes()
    magic, version, total = struct.unpack_from("<4sII", data, 0)
    if magic != b"glTF" or version != 2 or total != len(data):
        raise ValueError(f"{path}: not a binary glTF 2.0 file")
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20:20 + json_len].decode("utf-8"))
    bin_off = 20 + json_len
    bin_len, bin_type = struct.unpack_from("<I4s", data, bin_off)
    if json_type != b"JSON" or bin_type != b"BIN\x00":
        raise ValueError(f"{path}: unexpected GLB chunks")
    blob = data[bin_off + 8: bin_off + 8 + bin_len]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}
    prim = doc["meshes"][0]["primitives"][0]
    wanted = dict(prim["attributes"], indices=prim["indices"])
    arrays = {}
    for semantic, index in wanted.items():
        acc = doc["accessors"][index]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = {_FLOAT: "<f4", _UNSIGNED_INT: "<u4"}[acc["componentType"]]
        count = acc["count"] * width[acc["type"]]
        arr = np.frombuffer(blob, dtype, count, view["byteOffset"] + acc.get("byteOffset", 0))
        arrays[semantic] = arr.reshape(acc["count"], -1) if width[acc["type"]] > 1 else arr
    images = []
    for image in doc.get("images", []):
        view = doc["bufferViews"][image["bufferView"]]
        images.append(np.frombuffer(blob, np.uint8, view["byteLength"],
                                    view.get("byteOffset", 0)))
    arrays["images"] = images
    return doc, arrays
