"""output.py: writing a bake's outputs with their metadata, whole or streamed.

The files and their names are outnames.py's; what the --debug-rays maps hold is
raydebug.py's; what each map records besides its settings is its kind's
(`MapKind.records`, `map_extras`), with the reach and the encoding from the bake's plan
(plan.py). Maps are written by `mapfile.write_map` (whole, `write_outputs`) or in
bands of rows while the tiles are baked (`open_stream`, mapstream.py), inside one atomic
batch: all of a bake's files replace the earlier bake's together, or none do.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .mapfile import (
    CONVENTION_TAGS,
    NORMAL_ENCODING_TAGS,
    NORMAL_MAP_OF_SPACE,
    conventions_metadata,
    encode_map,
    write_map,
)
from .maps.codecs import HEIGHTS
from .mesh.meshio import MeshArrays, write_mesh
from .outnames import debug_paths, map_path, tangents_path, unwrapped_paths
from .plan import BakePlan
from .raydebug import DEBUG_RAY_COLOURS, DEBUG_RAY_LEGEND
from .result import BakeResult

if TYPE_CHECKING:
    from .accumulate import Accumulator
    from .frames import LowFrames
    from .mapstream import MapStream

log = logging.getLogger("bakecli")


def write_tangent_mesh(low: MeshArrays, frames: LowFrames, path: Path,
                       normal_png: bytes | None = None, extras: dict | None = None,
                       basis: str = "mikktspace", occlusion_png: bytes | None = None
                       ) -> Path:
    """Write `low` as GLB with the glTF TANGENT attribute (xyz + w = bitangent sign):
    `frames`, the exact frames the tangent-space maps were baked in, vertices split where
    corners of one vertex got different tangents (see frames.vertex_tangents and glb.py);
    with `normal_png` (the tangent map's PNG bytes, OpenGL +Y) and `occlusion_png` (the
    ao map's) also a material that applies them. `basis` is the bake's tangent basis
    (`tangents.corner_tangents`)."""
    from .frames import vertex_tangents
    from .mesh.glb import write_glb

    mesh, tangents = vertex_tangents(low, frames)
    return write_glb(path, mesh, tangents, normal_png=normal_png,
                     occlusion_png=occlusion_png,
                     extras={"tangent_basis": basis, **(extras or {})})


def gltf_occlusion_texture(result: BakeResult) -> tuple[bytes | None, dict]:
    """The baked ao map as the greyscale PNG a glTF material's ``occlusionTexture``
    references (glTF reads occlusion linearly from the R channel, 1 = open, as the map
    stores it), and what the glb's extras say about it; (None, {}) without an ao map.
    The PNG is the bake's own depth when it wrote PNG, else 16-bit, encoded by
    `mapfile.encode_map` with the map's metadata."""
    import json

    from .mesh.glb import png_bytes

    if "ao" not in result.maps:
        return None, {}
    st = result.settings
    depth = st.bit_depth if st.format == "png" else 16
    settings = json.loads(st.to_json())
    settings.update({"format": "png", "bit_depth": depth, "exr_compression": "zip"})
    pixels, meta = encode_map(
        "ao", result.maps["ao"], fmt="png", bit_depth=depth,
        extra=map_extras(result.plan, measured=result.recorded)["ao"],
        settings_json=json.dumps(settings, sort_keys=True, separators=(",", ":")))
    return png_bytes(pixels, meta), {"occlusion_texture": {"map": "ao", "bit_depth": depth}}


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

    from .mesh.glb import png_bytes

    st, fr = result.settings, result.plan.frame
    name = NORMAL_MAP_OF_SPACE["tangent"]
    if name not in result.maps:
        if "ao" not in result.maps:
            log.warning("--export-tangents without the %s map: the glb has no material",
                        name)
        return None, {}
    data = result.maps[name]
    if fr.y_down:
        data = data * np.float32([1.0, -1.0, 1.0])
    depth = st.bit_depth if st.format == "png" else 16
    settings = json.loads(st.to_json())
    settings.update({"y_down": False, "format": "png", "bit_depth": depth,
                     "exr_compression": "zip", "normal_encoding": "encoded"})
    extra = conventions_metadata(False, fr.bitangent, fr.tangent_basis)
    pixels, meta = encode_map(
        name, data, fmt="png", bit_depth=depth, extra=extra,
        settings_json=json.dumps(settings, sort_keys=True, separators=(",", ":")))
    content = png_bytes(pixels, meta)
    return content, {"normal_texture": {"map": name,
                                        "convention": CONVENTION_TAGS[False],
                                        "encoding": NORMAL_ENCODING_TAGS["encoded"],
                                        "bit_depth": depth,
                                        "bitangent": fr.bitangent}}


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


def png_height_range(result: BakeResult) -> tuple[float, float] | None:
    """The [lo, hi] the bake's PNG height map is normalised to (`height_range`), or None
    when it wrote none (EXR, or no map of the height codec)."""
    if result.plan.encoding.format != "png" or not any(
            k.codec is HEIGHTS for k in result.plan.kinds):
        return None
    return height_range(result)


def map_extras(plan: BakePlan, udim: dict | None = None,
               measured: dict[str, dict] | None = None) -> dict[str, dict]:
    """Map name -> the ``bakecli:`` attributes its file carries besides the settings and
    its codec's own (`MapKind.records`: the tangent-space conventions, the reach, the
    secondary rays' count per sample, distance and occluders, all from the plan;
    `MapKind.units`, `MapKind.definition`; what a kind measured over the whole asset,
    `measured`: `BakeResult.recorded`); a --udim tile's maps also `udim`
    (`udim_metadata`)."""
    fr, reach, sec = plan.frame, plan.reach, plan.secondary
    recorded = {
        "conventions": conventions_metadata(fr.y_down, fr.bitangent, fr.tangent_basis),
        "reach": {"front": reach.front, "rear": reach.rear},
        "occlusion": {"ao_rays": sec.rays, "ao_distance": sec.ao_distance,
                      "ao_occluders": sec.occluders, "samples": plan.samples},
        "thickness": {"thickness_rays": sec.rays,
                      "thickness_distance": sec.thickness_distance,
                      "samples": plan.samples},
    }
    extras = {}
    for kind in plan.kinds:
        extras[kind.name] = {k: v for part in kind.records for k, v in recorded[part].items()}
        if kind.units is not None:
            extras[kind.name]["units"] = kind.units
        if kind.definition is not None:
            extras[kind.name]["definition"] = kind.definition
        if udim is not None:
            extras[kind.name]["udim"] = udim
        extras[kind.name].update((measured or {}).get(kind.name, {}))
    return extras


def udim_metadata(number: int | None, offset: tuple[int, int], tiles: list[int]
                  ) -> dict | None:
    """What every map of UDIM tile `number` records as ``bakecli:udim``: its tile, the
    UV offset its texels start at (texel column j of tile (u0, v0) is u = u0 + (j + 0.5)
    / W), and every tile of the set (whose maps share one range where a range is
    chosen: the height PNG's). None for a bake without --udim."""
    if number is None:
        return None
    return {"tile": number, "offset": list(offset), "tiles": list(tiles)}


def map_encoder(plan: BakePlan, png_range: tuple[float, float] | None = None,
                udim: dict | None = None, recorded: dict[str, dict] | None = None):
    """encode(map name, rows) -> (stored pixels, metadata) as `write_maps` writes the
    maps: for a streaming bake (mapstream.MapStream), which encodes row bands. A PNG
    height map needs `png_range` (the data range is known only after the bake);
    `recorded` is `BakeResult.recorded` (known before the tiles)."""
    enc = plan.encoding
    extras = map_extras(plan, udim, recorded)

    def encode(name: str, rows: np.ndarray) -> tuple[np.ndarray, dict[str, str]]:
        return encode_map(name, rows, fmt=enc.format, bit_depth=enc.depth_of(name),
                          settings_json=enc.settings_json, extra=extras[name],
                          normal_encoding=enc.normal_encoding, height_range=png_range)

    return encode


def write_maps(result: BakeResult, out_dir: Path, streamed: dict[str, Path] | None = None,
               *, png_range: tuple[float, float] | None = None, tile: int | None = None,
               udim: dict | None = None) -> list[str]:
    """Write the maps of `result` (of UDIM tile `tile`, with its `udim_metadata`) and
    its --debug-rays maps atomically; return the paths, in the order of --maps.
    `png_range`: the range a PNG height map is normalised to (a --udim bake's is the
    whole asset's)."""
    st = result.settings
    extras = map_extras(result.plan, udim, result.recorded)
    streamed = streamed or {}
    jobs: list[tuple[Path, str, dict]] = []
    if png_range is not None:
        log.info("height map range [%g, %g] object units -> PNG [0, 1]", *png_range)
    for name in st.maps:
        if name not in streamed:
            jobs.append((map_path(result.low, out_dir, st.format, name, tile), name,
                         extras[name]))
    written = dict(zip([name for _, name, _ in jobs], _write_maps(result, jobs, png_range),
                       strict=True))
    files = [str(streamed[name]) if name in streamed else written[name] for name in st.maps]
    if result.debug:
        files += write_debug_maps(result, out_dir, tile)
    return files


def write_mesh_outputs(result: BakeResult, out_dir: Path, unwrapped: bool) -> list[str]:
    """Write the bake's files that are one per bake, whatever its tiles: the unwrapped
    low-poly and the --export-tangents glb; return their paths. A --udim bake's glb has
    the low-poly's UVs as given (tile offsets kept) and no material (`udim_glb_extras`)."""
    st = result.settings
    files: list[str] = []
    if unwrapped:
        for path in unwrapped_paths(result.low, out_dir):
            try:
                write_mesh(result.low, path)
                files.append(str(path))
            except Exception as exc:  # an optional second format must not fail the bake
                if path.suffix == ".obj":
                    raise
                log.warning("%s: not written (%s)", path, exc)
    if st.export_tangents and result.tiles:
        files.append(str(write_tangent_mesh(result.low, result.frames,
                                            tangents_path(result.low, out_dir), None,
                                            udim_glb_extras(result), st.tangent_basis)))
    elif st.export_tangents:
        png, extras = gltf_normal_texture(result)
        ao_png, ao_extras = gltf_occlusion_texture(result)
        files.append(str(write_tangent_mesh(result.low, result.frames,
                                            tangents_path(result.low, out_dir), png,
                                            {**extras, **ao_extras}, st.tangent_basis,
                                            ao_png)))
    return files


def udim_glb_extras(result: BakeResult) -> dict:
    """What a --udim bake's glb says of its maps (its ``extras``): glTF gives a material
    one texture per slot addressed in [0, 1] (UVs outside repeat), and has no UDIM, so a
    material of one tile's maps would show that tile wrapped over every other; the glb
    holds the low-poly with its tangents and its UVs as given, for an engine or a tool
    that reads the tile set (``udim.tiles``: each tile's map files), and no material."""
    log.warning("--export-tangents with --udim: the glb holds the low-poly and its "
                "tangents, UVs as given, and no material (glTF has no UDIM tiles)")
    return {"udim": {"tiles": {str(n): [Path(f).name for f in tile.files]
                               for n, tile in result.tiles.items()},
                     "material": None}}


def _write_maps(result: BakeResult, jobs: list[tuple[Path, str, dict]],
                png_range: tuple[float, float] | None) -> list[str]:
    """Encode and write the maps (path, map name, extra metadata) concurrently with
    `mapfile.write_map` (OpenImageIO compresses without holding the GIL); each map is
    encoded in its writing thread, so at most `threads` encoded copies exist at once."""
    from concurrent.futures import ThreadPoolExecutor

    from .atomic import in_this_batch

    enc = result.plan.encoding

    def write(path: Path, name: str, extra: dict) -> Path:
        return write_map(path, name, result.maps[name], fmt=enc.format,
                         bit_depth=enc.depth_of(name), settings_json=enc.settings_json,
                         extra=extra, compression=enc.compression,
                         normal_encoding=enc.normal_encoding, height_range=png_range)

    workers = max(1, min(len(jobs), result.plan.threads))
    if not jobs:
        return []
    if workers == 1:
        return [str(write(*job)) for job in jobs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(in_this_batch(write), *job) for job in jobs]
        return [str(f.result()) for f in futures]


def write_debug_maps(result: BakeResult, out_dir: Path, tile: int | None = None
                     ) -> list[str]:
    """Write the --debug-rays maps of `result.debug` (raydebug.py says what they hold),
    of UDIM tile `tile` when given."""
    settings_json = result.plan.encoding.settings_json
    paths = debug_paths(result.low, out_dir, tile)
    reach = result.plan.reach
    common = {"front": reach.front, "rear": reach.rear}
    codes = result.debug["rays"]
    write_map(paths["rays"], "rays", DEBUG_RAY_COLOURS[np.minimum(codes, 7)], fmt="png",
              bit_depth=8, settings_json=settings_json,
              extra={**common, "legend": DEBUG_RAY_LEGEND})
    write_map(paths["ray-length"], "ray-length", result.debug["ray-length"].astype(np.float32),
              fmt="exr", bit_depth=32, settings_json=settings_json,
              extra={**common, "units": "object units, origin to tmax"})
    return [str(paths["rays"]), str(paths["ray-length"])]


def output_batch(files: contextlib.ExitStack, out_dir: str | os.PathLike) -> None:
    """Open, on `files`, the atomic batch every file of a bake joins (its streamed maps,
    each tile's of a --udim bake, and the files written at the end are renamed into
    place together, or none is), inside a guard that removes the output folders the
    bake created when it fails (a streaming bake creates its folder as it opens its
    files, before it can fail on its misses)."""
    from .atomic import atomic_batch

    files.enter_context(_created_folders_removed_on_error(Path(out_dir)))
    files.enter_context(atomic_batch())


def open_stream(files: contextlib.ExitStack, acc: Accumulator, low: MeshArrays,
                out_dir: str | os.PathLike | None, plan: BakePlan, tile: int | None = None,
                udim: dict | None = None, recorded: dict[str, dict] | None = None
                ) -> MapStream | None:
    """The `mapstream.MapStream` of a streaming bake (of UDIM tile `tile`, with its
    `udim_metadata`), entered on `files` inside the bake's `output_batch`, or None when
    the bake streams no map: the accumulator's `RowStore`s, each padded from its kind's
    sources (`Accumulator.padding_sources`); `recorded` as `BakeResult.recorded`."""
    stores = acc.stores
    if not stores or out_dir is None:
        return None
    from .mapstream import MapStream

    paths = {name: map_path(low, Path(out_dir), plan.encoding.format, name, tile)
             for name in stores}
    return files.enter_context(MapStream(
        stores, acc.padding_sources(list(stores)), plan.padding, paths,
        map_encoder(plan, plan.encoding.height_range, udim, recorded),
        plan.encoding.compression))


@contextlib.contextmanager
def _created_folders_removed_on_error(folder: Path) -> Iterator[None]:
    """On an exception, remove the folders up to `folder` that did not exist on entry
    (a streaming bake creates its output folder when it opens its files, before it can
    fail on its misses; a failed bake leaves no folder behind). Only empty ones go."""
    from .atomic import remove_temp_files
    from .interrupts import on_interrupt

    missing = []
    probe = folder
    while not probe.exists() and probe.parent != probe:
        missing.append(probe)
        probe = probe.parent

    def remove_missing() -> None:
        for path in missing:  # deepest first
            with contextlib.suppress(OSError):
                path.rmdir()

    def on_signal() -> None:  # a signal ends the process without unwinding this block
        remove_temp_files()
        remove_missing()

    forget = on_interrupt(on_signal)
    try:
        yield
    except BaseException:
        remove_missing()
        raise
    finally:
        forget()
