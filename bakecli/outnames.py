"""outnames.py: the names of a bake's output files, and the checks on them before a bake.

Names: ``OUTDIR/<low stem>_<file name>.<ext>``, the map kind's `MapKind.file_name`
(``normal_object``, ``normal_tangent``, ``height``, ...); an unwrapped low-poly is
written as ``OUTDIR/<low stem>_unwrapped.obj``
(plus the input's own format where trimesh can write it with UVs); with
--export-tangents the low-poly and its MikkTSpace tangents go to
``OUTDIR/<low stem>_tangents.glb``; with --debug-rays ``<low stem>_rays.png`` and
``<low stem>_raylength.exr`` (raydebug.py says what they hold). A --udim bake's maps
(and debug maps) carry their tile's number before the extension,
``<low stem>_<file name>.<tile>.<ext>`` (udim.py); its other files are one per bake.

Only names: the bake needs them before it loads anything (to refuse overwriting an
input), `bake --depfile` and batch manifests need them without baking; writing is
output.py's.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError
from .maps import kind_of
from .mesh.meshio import MeshArrays
from .settings import UDIM_TILE_RANGE, BakeSettings
from .udim import tile_path

#: Input formats trimesh can write back with UVs.
_UV_FORMATS = (".ply", ".glb", ".gltf", ".off")


def map_path(low: MeshArrays, out_dir: Path, fmt: str, name: str,
             tile: int | None = None) -> Path:
    """Where map `name` ("normal-object", ...) of a bake in format `fmt` is written (of
    UDIM tile `tile`, when given)."""
    kind = kind_of(name)
    file_name = kind.file_name if kind else name.replace("-", "_")
    return tile_path(out_dir / f"{low.name}_{file_name}.{fmt}", tile)


def unwrapped_paths(low: MeshArrays, out_dir: Path) -> list[Path]:
    """Where the unwrapped low-poly goes: always OBJ, and the input's format if it can."""
    paths = [out_dir / f"{low.name}_unwrapped.obj"]
    ext = Path(low.path).suffix.lower() if low.path else ""
    if ext in _UV_FORMATS:
        paths.append(out_dir / f"{low.name}_unwrapped{ext}")
    return paths


def debug_paths(low: MeshArrays, out_dir: Path, tile: int | None = None
                ) -> dict[str, Path]:
    """Where the --debug-rays maps go: {"rays": <stem>_rays.png, "ray-length":
    <stem>_raylength.exr} (with the UDIM `tile`'s number, when given)."""
    return {"rays": tile_path(out_dir / f"{low.name}_rays.png", tile),
            "ray-length": tile_path(out_dir / f"{low.name}_raylength.exr", tile)}


def tangents_path(low: MeshArrays, out_dir: Path) -> Path:
    """Where --export-tangents writes the low-poly with its MikkTSpace tangents."""
    return out_dir / f"{low.name}_tangents.glb"


def planned_outputs(low: MeshArrays | str | os.PathLike, out_dir: Path,
                    settings: BakeSettings, tiles: list[int] | None = None) -> list[Path]:
    """Every file a bake of `low` (the mesh, or its file: only the name matters) may
    write (used to refuse overwriting an input, before or after loading). A --udim
    bake's maps are those of `tiles`, else of --udim-tiles; before the low-poly's UVs
    are read, without --udim-tiles, those of every tile it may write (1001..1100)."""
    if not isinstance(low, MeshArrays):
        low = MeshArrays(np.zeros((0, 3)), np.zeros((0, 3), np.int64), path=str(low))
    out_dir = Path(out_dir)
    numbers: list[int | None] = [None]
    if settings.udim:
        first, last = UDIM_TILE_RANGE
        numbers = list(tiles if tiles is not None else
                       settings.udim_tiles or range(first, last + 1))
    paths = [map_path(low, out_dir, settings.format, n, t) for t in numbers
             for n in settings.maps]
    if settings.debug_rays:
        paths += [p for t in numbers for p in debug_paths(low, out_dir, t).values()]
    if settings.export_tangents:
        paths.append(tangents_path(low, out_dir))
    return paths + unwrapped_paths(low, out_dir)


def bake_inputs(low: MeshArrays, high: MeshArrays, cage: MeshArrays | None,
                settings: BakeSettings) -> list[str]:
    """Every file a bake reads or may read, each once, in this order: the low-poly, the
    high-poly (each of a list) and the cage files as given, the files they brought on
    load (`MeshArrays.sources`: a low-poly's and cage's that carry geometry only, since
    their materials change no map; all of the high-poly's), the textures the options
    name (--texture, --high-normal-map FILE) and those the high-poly's materials name.
    A mesh built in memory brings no file. What --depfile lists, and what no output may
    overwrite (a texture map written over its own source would be lost)."""
    files = [m.path for m in (low, high, cage) if m is not None and m.path]
    files += [f for f, kind in high.sources.items() if kind == "geometry"]  # other highs
    for mesh in (low, cage):
        if mesh is not None:
            files += [f for f, kind in mesh.sources.items() if kind == "geometry"]
    files += [f for f, kind in high.sources.items() if kind != "geometry"]
    files += [p for p in (settings.texture, settings.high_normal_map)
              if p and p not in ("auto", "off")]
    files += [ref.path for tex in high.material_textures.values()
              for ref in (tex.base_color, tex.normal) if ref is not None and ref.path]
    return list(dict.fromkeys(files))


def refuse_overwriting_inputs(low: MeshArrays, inputs: list[str],
                              out_dir: str | os.PathLike, settings: BakeSettings,
                              tiles: list[int] | None = None) -> None:
    """An output path equal to one of `inputs` (`bake_inputs`) would destroy that input:
    refuse up front (`InputError` naming the path), as too long a file name is.
    `tiles`: a --udim bake's tiles, once its UVs are read (`planned_outputs`)."""
    from .atomic import check_name_lengths
    from .samefile import same_file

    planned = planned_outputs(low, Path(out_dir), settings, tiles)
    check_name_lengths(planned)
    for path in planned:
        if any(same_file(path, src) for src in inputs):
            raise InputError("output would overwrite this input; choose another -o folder",
                             path)
