"""dependencies.py: the files a mesh file brings with it, for --depfile.

A bake reads more than the mesh files it is given: an OBJ's material library (``mtllib``)
and the textures it names, a glTF's external buffers and images, a USD file's sublayers,
references and payloads. A Makefile rule that lists only the meshes would not rebake
when one of those changes, so `side_files` lists them when a mesh is loaded
(`meshio.load_mesh` keeps them as `MeshArrays.sources`), found as the loaders find them
(only files inside the mesh's folder: the loaders read no others):

- OBJ: the ``mtllib`` file and every ``map_Kd`` / ``map_Bump`` / ``norm`` texture it
  names (`textures.obj_material_library`): "material".
- glTF / GLB: each buffer's ``uri`` that is not a ``data:`` URI ("geometry") and each
  image's ("material"), parsed as the loader parses the file (`textures.gltf_json`).
- USD (not usdz, whose layers are inside the package): the composed layers
  (`usd.layer_files`): "geometry"; the UsdPreviewSurface textures its bound materials
  read (found by the reader, `usd.py`): "material".
- FBX: the base colour and normal-map textures its materials name (found by the
  reader, `fbx.py`): "material".
- PLY, STL, OFF: nothing (bakecli reads no file beside them).

A file the mesh names but that is missing or outside its folder is left out: the load
refuses it, or the bake does without it, and make has nothing to watch. Listing never
fails a load: it runs after the file has loaded, and a file it cannot make sense of
brings nothing.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

__all__ = ["side_files"]

log = logging.getLogger("bakecli")


def side_files(path: str | os.PathLike, textures: dict | None = None) -> dict[str, str]:
    """The files other than `path` that loading it reads or that its materials name,
    absolute path -> "geometry" or "material" (see the module docstring), sorted;
    `textures` (material name -> `textures.MaterialTextures`, as the loader found them)
    adds the texture files they name (an FBX's)."""
    p = Path(path)
    ext = p.suffix.lower()
    try:
        if ext == ".obj":
            found = _obj_files(p)
        elif ext in (".gltf", ".glb"):
            found = _gltf_files(p)
        elif ext in (".usd", ".usda", ".usdc"):
            from .usd import layer_files

            found = {f: "geometry" for f in layer_files(p)}
        else:
            found = {}
    except Exception as exc:  # a side list must never fail a bake that loaded the mesh
        log.debug("%s: its side files are not listed (%s: %s)", p, type(exc).__name__, exc)
        return {}
    found.update(texture_files(textures or {}))
    me = str(p.resolve())
    return {f: found[f] for f in sorted(found) if f != me}


def _obj_files(p: Path) -> dict[str, str]:
    """The OBJ's material library and the textures it names (inside its folder)."""
    from .textures import obj_material_library

    mtl, textures = obj_material_library(p)
    files = {str(mtl): "material"} if mtl is not None else {}
    return {**files, **texture_files(textures)}


def texture_files(textures: dict) -> dict[str, str]:
    """The texture files (path -> "material") of materials' `textures.MaterialTextures`
    that name a file found inside the mesh's folder."""
    return {ref.path: "material" for tex in textures.values()
            for ref in (tex.base_color, tex.normal) if ref is not None and ref.path}


def _gltf_files(p: Path) -> dict[str, str]:
    """The external (non-``data:``) buffer ("geometry") and image ("material") URIs of a
    glTF or GLB file that name files inside its folder."""
    from urllib.parse import unquote

    from .textures import gltf_json, inside_folder

    data = p.read_bytes()
    if data.startswith(b"\xef\xbb\xbf"):  # as the loader reads it
        data = data[3:]
    doc, _ = gltf_json(data)
    files: dict[str, str] = {}
    for table, kind in (("buffers", "geometry"), ("images", "material")):
        items = doc.get(table) if isinstance(doc, dict) else None
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:"):
                found, _ = inside_folder(p.parent, unquote(uri))
                if found:
                    files.setdefault(found, kind)
    return files
