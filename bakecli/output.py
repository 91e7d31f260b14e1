"""output.py: file names of a bake's outputs, and writing them with their metadata.

Names: ``OUTDIR/<low stem>_<map>.<ext>`` with map ``normal_object``, ``normal_tangent``
or ``height``; an unwrapped low-poly is written as ``OUTDIR/<low stem>_unwrapped.obj``
(plus the input's own format where trimesh can write it with UVs); with
--export-tangents the low-poly and its MikkTSpace tangents go to
``OUTDIR/<low stem>_tangents.glb``.

With --debug-rays two more files, whatever --format says:

- ``<low stem>_rays.png``, 8-bit RGB, one colour per texel (`DEBUG_RAY_COLOURS`):
  black = no UV covers the texel, green = every ray hit, yellow = some rays missed,
  red = every ray missed, magenta = every ray hit but some on high-poly back faces,
  purple = some missed and some hit back faces. Red and yellow show where --front /
  --rear or the cage are too short; magenta where rays start inside the high-poly.
- ``<low stem>_raylength.exr``, float32: the reach of the texel's rays in object units
  (front + rear, or the cage distance + rear), 0 where no UV covers the texel.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .imagefile import bake_metadata, encode_normals, quantize, write_image
from .meshio import MeshArrays, write_mesh
from .settings import BakeSettings, available_cores

if TYPE_CHECKING:
    from .pipeline import BakeResult

log = logging.getLogger("bakecli")

MAP_FILE_NAMES = {"normal-object": "normal_object", "normal-tangent": "normal_tangent",
                  "height": "height"}
#: Input formats trimesh can write back with UVs.
_UV_FORMATS = (".ply", ".glb", ".gltf", ".off")
#: --debug-rays colour (8-bit RGB) of each per-texel code of pipeline._debug_codes:
#: 0 no UV, 1 all hit, 2 some missed, 3 all missed, +4 some hit a back face (4 and 7
#: cannot happen: a back-face hit is a hit).
DEBUG_RAY_COLOURS = np.array([
    (0, 0, 0),        # 0 no UV: black
    (0, 200, 0),      # 1 all rays hit: green
    (255, 220, 0),    # 2 some rays missed: yellow
    (255, 0, 0),      # 3 all rays missed: red
    (0, 0, 0),        # 4 (never)
    (255, 0, 255),    # 5 all hit, some on back faces: magenta
    (128, 0, 255),    # 6 some missed, some on back faces: purple
    (255, 0, 0),      # 7 (never)
], np.uint8)
DEBUG_RAY_LEGEND = ("black: no UV; green: all rays hit; yellow: some rays missed; red: all "
                    "rays missed; magenta: all hit, some on back faces; purple: some missed, "
                    "some on back faces")


def map_path(low: MeshArrays, out_dir: Path, settings: BakeSettings, name: str) -> Path:
    """Where map `name` ("normal-object", "rays", ...) of a bake is written."""
    file_name = MAP_FILE_NAMES.get(name, name.replace("-", "_"))
    return out_dir / f"{low.name}_{file_name}.{settings.format}"


def unwrapped_paths(low: MeshArrays, out_dir: Path) -> list[Path]:
    """Where the unwrapped low-poly goes: always OBJ, and the input's format if it can."""
    paths = [out_dir / f"{low.name}_unwrapped.obj"]
    ext = Path(low.path).suffix.lower() if low.path else ""
    if ext in _UV_FORMATS:
        paths.append(out_dir / f"{low.name}_unwrapped{ext}")
    return paths


def debug_paths(low: MeshArrays, out_dir: Path) -> dict[str, Path]:
    """Where the --debug-rays maps go: {"rays": <stem>_rays.png, "ray-length":
    <stem>_raylength.exr}."""
    return {"rays": out_dir / f"{low.name}_rays.png",
            "ray-length": out_dir / f"{low.name}_raylength.exr"}


def tangents_path(low: MeshArrays, out_dir: Path) -> Path:
    """Where --export-tangents writes the low-poly with its MikkTSpace tangents."""
    return out_dir / f"{low.name}_tangents.glb"


def write_tangent_mesh(low: MeshArrays, path: Path) -> Path:
    """Write `low` as GLB with the glTF TANGENT attribute (xyz + w = bitangent sign): the
    exact frames the tangent-space maps were baked in, vertices split where corners of
    one vertex got different tangents (see frames.vertex_tangents and glb.py)."""
    from .frames import low_frames, vertex_tangents
    from .glb import write_glb

    mesh, tangents = vertex_tangents(low, low_frames(low))
    return write_glb(path, mesh, tangents)


def planned_outputs(low: MeshArrays | str | os.PathLike, out_dir: Path,
                    settings: BakeSettings) -> list[Path]:
    """Every file a bake of `low` (the mesh, or its file: only the name matters) may
    write (used to refuse overwriting an input, before or after loading)."""
    if not isinstance(low, MeshArrays):
        low = MeshArrays(np.zeros((0, 3)), np.zeros((0, 3), np.int64), path=str(low))
    out_dir = Path(out_dir)
    paths = [map_path(low, out_dir, settings, n) for n in settings.maps]
    if settings.debug_rays:
        paths += list(debug_paths(low, out_dir).values())
    if settings.extra.get("export_tangents"):  # bake --export-tangents
        paths.append(tangents_path(low, out_dir))
    return paths + unwrapped_paths(low, out_dir)


def height_range(result: BakeResult) -> tuple[float, float]:
    """The [lo, hi] a PNG height map is normalised to: the setting, else the data range
    (widened to a non-empty interval)."""
    if result.settings.height_range is not None:
        return result.settings.height_range
    lo = result.stats.get("height_min", 0.0)
    hi = result.stats.get("height_max", 0.0)
    if hi - lo < 1e-12:
        lo, hi = lo - 0.5e-6, hi + 0.5e-6
    return float(lo), float(hi)


def write_outputs(result: BakeResult, out_dir: Path, unwrapped: bool) -> list[str]:
    """Write every map (and the unwrapped low-poly) atomically; return the paths."""
    st = result.settings
    settings_json = st.to_json()
    common = {
        "tangent_basis": "mikktspace",
        "convention": "directx-y-down" if st.y_down else "opengl-y-up",
        "bitangent": st.bitangent,
        "front": result.stats["front"],
        "rear": result.stats["rear"],
    }
    jobs: list[tuple[Path, Callable[[], np.ndarray], dict]] = []
    for name in st.maps:
        data = result.maps[name]
        extra = dict(common)
        if name == "height":
            extra["units"] = "object units, positive outward"
            if st.format == "png":
                lo, hi = height_range(result)
                extra["height_range"] = [lo, hi]
                pixels = partial(quantize, data, st.bit_depth, 1.0 / (hi - lo), -lo / (hi - lo))
                log.info("height map range [%g, %g] object units -> PNG [0, 1]", lo, hi)
            else:
                pixels = partial(data.astype, np.float16 if st.bit_depth == 16 else np.float32,
                                 copy=False)
        else:
            extra["encoding"] = "raw vector" if st.format == "exr" else "rgb = n * 0.5 + 0.5"
            pixels = partial(encode_normals, data, st.format, st.bit_depth)
        path = map_path(result.low, out_dir, st, name)
        jobs.append((path, pixels, bake_metadata(name, settings_json, extra)))
    files = _write_images(jobs, st.threads, st.exr_compression)
    if result.debug:
        files += write_debug_maps(result, out_dir)
    if unwrapped:
        for path in unwrapped_paths(result.low, out_dir):
            try:
                write_mesh(result.low, path)
                files.append(str(path))
            except Exception as exc:  # an optional second format must not fail the bake
                if path.suffix == ".obj":
                    raise
                log.warning("%s: not written (%s)", path, exc)
    if st.extra.get("export_tangents"):
        files.append(str(write_tangent_mesh(result.low, tangents_path(result.low, out_dir))))
    result.stats["files"] = files
    if st.format == "png" and "height" in st.maps:
        result.stats["height_range"] = list(height_range(result))
    return files


def _write_images(jobs: list[tuple[Path, Callable[[], np.ndarray], dict]],
                  threads: int | None, compression: str = "zip") -> list[str]:
    """Encode and write the maps concurrently (OpenImageIO compresses without holding the
    GIL); each map is encoded in its writing thread, so at most `threads` encoded copies
    exist at once."""
    from concurrent.futures import ThreadPoolExecutor

    workers = max(1, min(len(jobs), threads or available_cores()))

    def encode_and_write(path: Path, encode: Callable[[], np.ndarray], meta: dict) -> Path:
        return write_image(path, encode(), meta, compression=compression)

    if workers == 1:
        return [str(encode_and_write(*job)) for job in jobs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(encode_and_write, *job) for job in jobs]
        return [str(f.result()) for f in futures]


def write_debug_maps(result: BakeResult, out_dir: Path) -> list[str]:
    """Write the --debug-rays maps of `result.debug` (see the module docstring)."""
    settings_json = result.settings.to_json()
    paths = debug_paths(result.low, out_dir)
    common = {"front": result.stats["front"], "rear": result.stats["rear"]}
    codes = result.debug["rays"]
    write_image(paths["rays"], DEBUG_RAY_COLOURS[np.minimum(codes, 7)],
                bake_metadata("rays", settings_json, {**common, "legend": DEBUG_RAY_LEGEND}))
    write_image(paths["ray-length"], result.debug["ray-length"].astype(np.float32),
                bake_metadata("ray-length", settings_json,
                              {**common, "units": "object units, origin to tmax"}))
    return [str(paths["rays"]), str(paths["ray-length"])]
