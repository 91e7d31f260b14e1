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
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .mapfile import (
    CONVENTION_TAGS,
    NORMAL_ENCODING_TAGS,
    conventions_metadata,
    encode_map,
    write_map,
)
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


def write_tangent_mesh(low: MeshArrays, path: Path, normal_png: bytes | None = None,
                       extras: dict | None = None, basis: str = "mikktspace") -> Path:
    """Write `low` as GLB with the glTF TANGENT attribute (xyz + w = bitangent sign): the
    exact frames the tangent-space maps were baked in, vertices split where corners of
    one vertex got different tangents (see frames.vertex_tangents and glb.py); with
    `normal_png` (the tangent map's PNG bytes, OpenGL +Y) also a material that applies it.
    `basis` is the bake's tangent basis (`tangents.corner_tangents`)."""
    from .frames import low_frames, vertex_tangents
    from .glb import write_glb

    mesh, tangents = vertex_tangents(low, low_frames(low, basis=basis))
    return write_glb(path, mesh, tangents, normal_png=normal_png,
                     extras={"tangent_basis": basis, **(extras or {})})


def gltf_normal_texture(result: BakeResult) -> tuple[bytes | None, dict]:
    """The baked tangent-space map as the PNG a glTF material references, and what the
    glb's extras say about it.

    glTF decodes normal textures as rgb = n * 0.5 + 0.5 with green = +V (OpenGL), so a
    --y-down bake's green is flipped back; the PNG is the bake's own when it wrote PNG
    (same bit depth), else 16-bit; encoded by `mapfile.encode_map` with the bake
    metadata as PNG text chunks, in memory. None, with a warning, when the bake made no
    tangent-space map.
    """
    import json

    from .glb import png_bytes

    st = result.settings
    if "normal-tangent" not in st.maps:
        log.warning("--export-tangents without the normal-tangent map: the glb has no "
                    "material")
        return None, {}
    data = result.maps["normal-tangent"]
    if st.y_down:
        data = data * np.float32([1.0, -1.0, 1.0])
    depth = st.bit_depth if st.format == "png" else 16
    settings = json.loads(st.to_json())
    settings.update({"y_down": False, "format": "png", "bit_depth": depth,
                     "exr_compression": "zip", "normal_encoding": "encoded"})
    extra = conventions_metadata(False, st.bitangent, st.tangent_basis)
    pixels, meta = encode_map(
        "normal-tangent", data, fmt="png", bit_depth=depth, extra=extra,
        settings_json=json.dumps(settings, sort_keys=True, separators=(",", ":")))
    content = png_bytes(pixels, meta)
    return content, {"normal_texture": {"map": "normal-tangent",
                                        "convention": CONVENTION_TAGS[False],
                                        "encoding": NORMAL_ENCODING_TAGS["encoded"],
                                        "bit_depth": depth,
                                        "bitangent": st.bitangent}}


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


def map_extras(settings: BakeSettings, front: float, rear: float) -> dict[str, dict]:
    """Map name -> the ``bakecli:`` attributes its file carries besides the settings."""
    common = {**conventions_metadata(settings.y_down, settings.bitangent,
                                     settings.tangent_basis), "front": front, "rear": rear}
    extras = {}
    for name in settings.maps:
        extras[name] = dict(common)
        if name == "height":
            extras[name]["units"] = "object units, positive outward"
    return extras


def map_encoder(settings: BakeSettings, front: float, rear: float,
                png_range: tuple[float, float] | None = None):
    """encode(map name, rows) -> (stored pixels, metadata) as `write_outputs` writes the
    maps: for a streaming bake (mapstream.MapStream), which encodes row bands. A PNG
    height map needs `png_range` (the data range is known only after the bake)."""
    settings_json = settings.to_json()
    extras = map_extras(settings, front, rear)

    def encode(name: str, rows: np.ndarray) -> tuple[np.ndarray, dict[str, str]]:
        return encode_map(name, rows, fmt=settings.format, bit_depth=settings.bit_depth,
                          settings_json=settings_json, extra=extras[name],
                          normal_encoding=settings.normal_encoding,
                          height_range=png_range if name == "height" else None)

    return encode


def write_outputs(result: BakeResult, out_dir: Path, unwrapped: bool,
                  streamed: dict[str, Path] | None = None) -> list[str]:
    """Write every map (and the unwrapped low-poly) atomically; return the paths.
    `streamed`: maps a streaming bake has written already (name -> path), listed in
    the paths in their place but not written again."""
    st = result.settings
    settings_json = st.to_json()
    extras = map_extras(st, result.stats["front"], result.stats["rear"])
    streamed = streamed or {}
    jobs: list[tuple[Path, str, dict]] = []
    for name in st.maps:
        if name == "height" and st.format == "png":
            log.info("height map range [%g, %g] object units -> PNG [0, 1]",
                     *height_range(result))
        if name not in streamed:
            jobs.append((map_path(result.low, out_dir, st, name), name, extras[name]))
    written = dict(zip([name for _, name, _ in jobs], _write_maps(result, jobs, settings_json),
                       strict=True))
    files = [str(streamed[name]) if name in streamed else written[name] for name in st.maps]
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
        png, extras = gltf_normal_texture(result)
        files.append(str(write_tangent_mesh(result.low, tangents_path(result.low, out_dir),
                                            png, extras, st.tangent_basis)))
    result.stats["files"] = files
    if st.format == "png" and "height" in st.maps:
        result.stats["height_range"] = list(height_range(result))
    return files


def _write_maps(result: BakeResult, jobs: list[tuple[Path, str, dict]],
                settings_json: str) -> list[str]:
    """Encode and write the maps (path, map name, extra metadata) concurrently with
    `mapfile.write_map` (OpenImageIO compresses without holding the GIL); each map is
    encoded in its writing thread, so at most `threads` encoded copies exist at once."""
    from concurrent.futures import ThreadPoolExecutor

    from .imagefile import in_this_batch

    st = result.settings
    png_range = height_range(result) if st.format == "png" else None

    def write(path: Path, name: str, extra: dict) -> Path:
        return write_map(path, name, result.maps[name], fmt=st.format, bit_depth=st.bit_depth,
                         settings_json=settings_json, extra=extra,
                         compression=st.exr_compression, normal_encoding=st.normal_encoding,
                         height_range=png_range if name == "height" else None)

    workers = max(1, min(len(jobs), st.threads or available_cores()))
    if not jobs:
        return []
    if workers == 1:
        return [str(write(*job)) for job in jobs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(in_this_batch(write), *job) for job in jobs]
        return [str(f.result()) for f in futures]


def write_debug_maps(result: BakeResult, out_dir: Path) -> list[str]:
    """Write the --debug-rays maps of `result.debug` (see the module docstring)."""
    settings_json = result.settings.to_json()
    paths = debug_paths(result.low, out_dir)
    common = {"front": result.stats["front"], "rear": result.stats["rear"]}
    codes = result.debug["rays"]
    write_map(paths["rays"], "rays", DEBUG_RAY_COLOURS[np.minimum(codes, 7)], fmt="png",
              bit_depth=8, settings_json=settings_json,
              extra={**common, "legend": DEBUG_RAY_LEGEND})
    write_map(paths["ray-length"], "ray-length", result.debug["ray-length"].astype(np.float32),
              fmt="exr", bit_depth=32, settings_json=settings_json,
              extra={**common, "units": "object units, origin to tmax"})
    return [str(paths["rays"]), str(paths["ray-length"])]
