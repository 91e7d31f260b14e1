"""dependencies.py: the files a mesh file brings with it, for --depfile.

A bake reads more than the mesh files it is given: an OBJ's material library (``mtllib``)
and the textures it names, a glTF's external buffers and images, a USD file's sublayers,
references and payloads. A Makefile rule that lists only the meshes would not rebake
when one of those changes, so `side_files` lists them, found the way the loaders find
them (only files inside the mesh's folder: the loaders read no others):

- OBJ: the ``mtllib`` file (`textures.mtl_path`) and every ``map_Kd`` / ``map_Bump`` /
  ``norm`` texture it names (`textures.mtl_textures`).
- glTF / GLB: each buffer's and image's ``uri`` that is not a ``data:`` URI.
- USD (not usdz, whose layers are inside the package): the composed layers
  (`usd.layer_files`).
- FBX, PLY, STL, OFF: nothing (bakecli reads no file beside them).

A file the mesh names but that is missing or outside its folder is left out: the bake
refuses it or does without it, and make has nothing to watch.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

__all__ = ["side_files"]


def side_files(path: str | os.PathLike, *, materials: bool = True) -> list[str]:
    """The files other than `path` that loading it reads or that its materials name
    (see the module docstring), as absolute paths, each once, in a stable order.
    materials=False leaves out what only the materials name (an OBJ's library and its
    textures, a glTF's images): a low-poly's or cage's materials change no map."""
    p = Path(path)
    ext = p.suffix.lower()
    found: list[str] = []
    try:
        if ext == ".obj" and materials:
            found = _obj_files(p)
        elif ext in (".gltf", ".glb"):
            found = _gltf_files(p, ("buffers", "images") if materials else ("buffers",))
        elif ext in (".usd", ".usda", ".usdc"):
            from .usd import layer_files

            found = layer_files(p)
    except (OSError, ValueError, UnicodeDecodeError):
        return []  # the load has refused (or will refuse) the file itself, naming it
    me = str(p.resolve())
    return sorted({f for f in found if f != me})


def _obj_files(p: Path) -> list[str]:
    """The OBJ's material library and the textures it names (inside its folder)."""
    from .textures import mtl_path, mtl_textures

    with open(p, "rb") as fh:
        head = fh.read(1 << 20).decode("utf-8", "replace")  # mtllib comes first
    mtl = mtl_path(head, p)
    if mtl is None:
        return []
    files = [str(mtl)]
    for tex in mtl_textures(mtl).values():
        files += [ref.path for ref in (tex.base_color, tex.normal)
                  if ref is not None and ref.path]
    return files


def _gltf_files(p: Path, tables: tuple[str, ...]) -> list[str]:
    """The external (non-``data:``) URIs of a glTF or GLB file's `tables` ("buffers",
    "images") that name files inside its folder."""
    from urllib.parse import unquote

    from .textures import inside_folder

    doc = _gltf_json(p)
    files = []
    for table in tables:
        for item in doc.get(table, []) if isinstance(doc, dict) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:"):
                found, _ = inside_folder(p.parent, unquote(uri))
                if found:
                    files.append(found)
    return files


def _gltf_json(p: Path):
    """The JSON of a .gltf file, or of a GLB's first chunk."""
    data = p.read_bytes()
    if data[:4] != b"glTF":
        return json.loads(data.decode("utf-8"))
    if len(data) < 20:
        raise ValueError("truncated GLB")
    length, kind = struct.unpack("<I4s", data[12:20])
    if kind != b"JSON":
        raise ValueError("GLB without a JSON chunk")
    return json.loads(data[20:20 + length].decode("utf-8"))
