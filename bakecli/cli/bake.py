"""bake.py: `bakecli bake LOW HIGH [HIGH...] -o OUTDIR`, a thin layer over bakecli.bake."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..maps import KINDS
from ..settings import (
    AO_OCCLUDERS,
    HIT_MODES,
    ID_SOURCES,
    RAY_NORMALS,
    SAMPLE_COUNTS,
    STRADDLE_MODES,
    UNWRAP_MODES,
    BakeSettings,
    check_exr_compression,
    check_normal_encoding,
    resolve_target,
)
from .options import (
    bit_depth_option,
    bitangent_option,
    config_option,
    echo_json,
    exr_compression_option,
    format_option,
    height_range_option,
    json_option,
    normal_encoding_option,
    say,
    size_option,
    tangent_basis_option,
    target_option,
    y_down_option,
)

#: --maps by default: every map, in the order BakeSettings lists them.
_DEFAULT_MAPS = ",".join(BakeSettings.maps)


@click.command("bake")
@click.argument("low", type=click.Path())
@click.argument("high", nargs=-1, required=True, type=click.Path())
@click.option("-o", "--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output folder (created if missing). Maps are <low stem>_<map>.<ext>.")
@config_option
@size_option()
@click.option("--maps", default=_DEFAULT_MAPS, show_default=True,
              help="Comma-separated map kinds: " + "; ".join(
                  f"{name}: {kind.summary}" for name, kind in KINDS.items()) + ".")
@click.option("--samples", type=click.Choice([str(s) for s in SAMPLE_COUNTS]),
              default=str(BakeSettings.samples), show_default=True,
              help="Supersamples per texel (stratified rotated grid), averaged; normals "
              "renormalised after averaging.")
@click.option("--front", default=None, metavar="D",
              help="How far outside the low-poly rays start: object units, or a percentage of "
              "the low-poly's bounding-box diagonal (2%). Default 2%.")
@click.option("--rear", default=None, metavar="D",
              help="How far inside the low-poly rays reach: object units or N%. Default 2%.")
@click.option("--cage", type=click.Path(), default=None,
              help="Cage mesh with the low-poly's topology: rays go from each cage point "
              "through the low-poly point and --rear beyond.")
@click.option("--uv-set", default=None, metavar="NAME",
              help="The low-poly's UV set to bake into, by name (FBX and USD files hold "
              "several). Default: the first (USD: 'st').")
@click.option("--padding", type=int, default=None, metavar="PX",
              help="Edge padding in texels around UV islands. Default: max(2, round(max(W, "
              "H) / 128)), 16 at 2048.")
@format_option()
@bit_depth_option
@exr_compression_option
@normal_encoding_option
@click.option("--unwrap", type=click.Choice(UNWRAP_MODES), default=BakeSettings.unwrap,
              show_default=True, help="auto: unwrap with xatlas only when the low-poly has no "
              "UVs; the unwrapped low-poly is written beside the maps.")
@y_down_option
@target_option("Engine preset: sets --y-down, --bitangent and --tangent-basis as that "
               "engine decodes.")
@bitangent_option()
@tangent_basis_option
@click.option("--ray-normals", type=click.Choice(RAY_NORMALS),
              default=BakeSettings.ray_normals, show_default=True,
              help="Ray directions: mesh (the low-poly's own normals, as Blender bakes: "
              "straight into each face; beside a hard edge a few rays may miss, and padding "
              "fills them), averaged (normals averaged over split vertices: no gaps at hard "
              "edges, but rays slant across flat faces and detail shifts sideways) or hybrid "
              "(averaged where the UVs run on across a hard edge, the mesh's own where they "
              "are split). docs/conventions/rays-and-hits.md: the measured trade-off.")
@click.option("--hit", type=click.Choice(HIT_MODES), default=BakeSettings.hit,
              show_default=True, help="front: the first surface the ray meets from the "
              "front (a ray that starts inside the high-poly goes on past the back face it "
              "meets; with no front face in reach it keeps that first hit); first: the "
              "first surface it meets, either side; nearest: the hit nearest the low-poly.")
@click.option("--ignore-backfaces", is_flag=True, help="Rays pass through high-poly faces "
              "seen from behind.")
@click.option("--ao-rays", type=int, default=BakeSettings.ao_rays, show_default=True,
              metavar="N", help="Secondary rays per sample for ao, bent-normal-* and "
              "thickness (with --samples 4 and 16 rays: 64 per texel), cosine-weighted, "
              "stratified, the same for any --threads.")
@click.option("--ao-distance", default=None, metavar="D",
              help="How far an occluder counts for ao and bent normals: object units or a "
              "percentage of the low-poly's bounding-box diagonal; rays that reach it are "
              "open. Default 10%.")
@click.option("--thickness-distance", default=None, metavar="D",
              help="The thickness map's cap: object units or N%; a surface farther inside "
              "than this reads as thick (1). Default 60%.")
@click.option("--ao-occluders", type=click.Choice(AO_OCCLUDERS),
              default=BakeSettings.ao_occluders, show_default=True,
              help="Geometry that occludes a sample's secondary rays: its own bake group's "
              "high-poly parts (as its normals are baked: an exploded asset need not be "
              "exploded by hand) or all of the high-poly.")
@click.option("--id-from", type=click.Choice(ID_SOURCES), default=BakeSettings.id_from,
              show_default=True,
              help="The id map's colours: one per high-poly part name (mesh, object or "
              "node), per material name, or the high-poly's vertex colours. A name's colour "
              "is derived from the name alone: the same in every bake, file and machine.")
@click.option("--texture", type=click.Path(dir_okay=False), default=None, metavar="FILE",
              help="The texture map's source: a colour texture of the high-poly (sRGB "
              "PNG/JPEG/TIFF, or a linear EXR), mapped with its UVs. Default: each "
              "material's own (glTF baseColorTexture, OBJ map_Kd).")
@click.option("--high-normal-map", default=BakeSettings.high_normal_map,
              show_default=True, metavar="auto|off|FILE",
              help="A tangent-space normal map of the high-poly (OpenGL +Y, decoded in the "
              "high-poly's own MikkTSpace frame) whose detail the normal maps bake: auto "
              "takes each material's own (glTF normalTexture, OBJ map_Bump / norm), off "
              "none, or a file for the whole high-poly.")
@click.option("--high-normal-y-down", is_flag=True, help="The high-poly's normal map has "
              "green pointing down (DirectX).")
@click.option("--position-box", default=None, metavar="X0,Y0,Z0,X1,Y1,Z1",
              help="The box the position map is normalised to, object units (recorded "
              "in the map). Default: the high-poly's bounding box.")
@click.option("--curvature-range", type=float, default=None, metavar="H",
              help="The mean curvature (1/object units) the curvature map stores as 0 "
              "(-H) and 1 (+H), recorded in the map; give one value to bakes that must "
              "match. Default: from the whole high-poly (99% of its curved area, rounded "
              "up to 1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 x 10^n).")
@click.option("--curvature-radius", default=None, metavar="R",
              help="Average the curvature map's curvature over a ball of this radius "
              "(object units or a percentage of the high-poly's bounding-box diagonal), "
              "so a scan's vertex-scale noise averages out. Default: none, each vertex's "
              "own estimate.")
@click.option("--max-miss", type=float, default=None, metavar="FRACTION",
              help="Exit 1 when more than this fraction of rays miss (e.g. 0.01).")
@height_range_option("PNG height range in object units (default: the baked data's range).")
@click.option("--no-groups", is_flag=True, help="Ignore *_low/*_high part names: every low "
              "part sees every high part.")
@click.option("--debug-rays", is_flag=True, help="Also write <low>_rays.png (per texel: green "
              "all rays hit, yellow some missed, red all missed, magenta back faces hit, "
              "black no UV) and <low>_raylength.exr (each texel's ray reach); written even "
              "when the bake fails for misses.")
@click.option("--export-tangents", is_flag=True, help="Also write <low>_tangents.glb: the "
              "low-poly as baked with its MikkTSpace tangents (glTF TANGENT, w = bitangent "
              "sign), so an engine can use the baker's basis verbatim, and a material with "
              "the baked normal-tangent map embedded as PNG (glTF's +Y convention).")
@click.option("--threads", type=int, default=None, help="Worker threads (default: all cores). "
              "Results are identical for any count.")
@click.option("--udim", is_flag=True, help="UVs over several UDIM tiles (1001 + u + 10 v): "
              "every tile holding faces is baked, from one BVH build, to "
              "<low>_<map>.<tile>.<ext>; ranges (the height PNG's) are the whole "
              "asset's. Without it UVs outside [0, 1] wrap into one map.")
@click.option("--udim-tiles", default=None, metavar="LIST",
              help="With --udim: bake only these tiles (1001,1002); each must hold faces.")
@click.option("--udim-size", default=None, metavar="TILE=W[xH],...",
              help="With --udim: a tile's own map size (1002=1024,1011=512x256); the "
              "others take --size.")
@click.option("--udim-straddle", type=click.Choice(STRADDLE_MODES), default="error",
              show_default=True, help="With --udim, a face whose UVs cross a tile "
              "border: error names it; split bakes each part into the tile it lies in.")
@click.option("--depfile", type=click.Path(dir_okay=False), default=None,
              help="Write a Makefile dependency file: the maps (every tile's, with "
              "--udim) depend on the meshes.")
@json_option
@click.pass_context
def command(ctx: click.Context, low, high, out_dir, size, maps, samples, front, rear, cage,
            uv_set, padding, fmt, bit_depth, exr_compression, normal_encoding, unwrap, y_down,
            target, bitangent, tangent_basis, ray_normals, hit, ignore_backfaces, ao_rays,
            ao_distance, thickness_distance, ao_occluders, id_from, texture,
            high_normal_map, high_normal_y_down, position_box, curvature_range,
            curvature_radius, max_miss,
            height_range, no_groups, debug_rays, export_tangents, threads, udim, udim_tiles,
            udim_size, udim_straddle, depfile, as_json) -> None:
    """Bake maps of HIGH (one or more meshes) onto the UVs of LOW.

    Rays start --front outside the low-poly surface (or at the --cage), travel inward
    along the low-poly's normal (--ray-normals) and reach --rear inside it; the first
    surface they meet from the front is baked (--hit). Height is the signed distance from
    the low-poly to that hit, object units, positive outward.
    """
    from ..pipeline import bake
    from ..settings import BakeSettings

    y_down, bitangent, tangent_basis = resolve_target(target, y_down, bitangent, tangent_basis)
    settings = BakeSettings(
        size=size, maps=maps, samples=int(samples), front=front, rear=rear, padding=padding,
        format=fmt, bit_depth=int(bit_depth) if bit_depth else None,
        exr_compression=check_exr_compression(fmt, exr_compression),
        normal_encoding=check_normal_encoding(fmt, normal_encoding), unwrap=unwrap,
        y_down=bool(y_down), bitangent=bitangent or BakeSettings.bitangent,
        tangent_basis=tangent_basis or BakeSettings.tangent_basis,
        ray_normals=ray_normals, hit=hit,
        ignore_backfaces=ignore_backfaces, cage=cage, uv_set=uv_set, max_miss=max_miss,
        ao_rays=ao_rays,
        ao_distance=ao_distance, thickness_distance=thickness_distance,
        ao_occluders=ao_occluders, id_from=id_from, texture=texture,
        high_normal_map=high_normal_map, high_normal_y_down=high_normal_y_down,
        position_box=position_box, curvature_range=curvature_range,
        curvature_radius=curvature_radius,
        height_range=height_range, threads=threads,
        groups=not no_groups, debug_rays=debug_rays,
        export_tangents=export_tangents, udim=udim, udim_tiles=udim_tiles,
        udim_size=udim_size, udim_straddle=udim_straddle,
    )
    verbosity = ctx.obj.get("verbosity", 0) if ctx.obj else 0
    progress = _progress_bar() if (verbosity >= 0 and sys.stderr.isatty() and not as_json) \
        else None
    from ..errors import BakeFailed

    if depfile:
        _check_depfile(Path(depfile), low, [*high, cage, ctx.meta.get("bakecli.config"),
                                            *_named_textures(settings)],
                       Path(out_dir), settings)
    try:
        result = bake(low, list(high), settings, out_dir=out_dir, progress=progress,
                      keep_maps=False)  # maps stream to their files: bounded memory
    except BakeFailed as exc:
        if as_json:  # scripts get their document (ok: false) also when the bake fails
            echo_json({"ok": False, "error": str(exc), **(exc.stats or {})})
        raise
    finally:
        if progress is not None:
            progress.close()
    if depfile:
        config = ctx.meta.get("bakecli.config")
        inputs = list(dict.fromkeys(result.inputs + ([config] if config else [])))
        _refuse_depfile_over(Path(depfile), inputs)  # the files the meshes brought too
        _write_depfile(Path(depfile), result.files, inputs)
    if as_json:
        echo_json({"ok": True, **result.stats})
    elif verbosity >= 0:
        _print_summary(result)


def _named_textures(settings) -> list[str]:
    """The texture files the options name (--texture, --high-normal-map FILE)."""
    from ..settings import HIGH_NORMAL_MAP_WORDS

    named = [settings.texture] if settings.texture else []
    if settings.high_normal_map not in HIGH_NORMAL_MAP_WORDS:
        named.append(settings.high_normal_map)
    return named


def _print_summary(result) -> None:
    st = result.stats
    say(f"rays from {st['front']:.4g} outside to {st['rear']:.4g} inside (object units; "
        f"bbox diagonal {st['bbox_diagonal']:.4g})")
    say(f"{st['rays']:,} rays, {st['rays_missed']:,} missed ({100 * st['miss_fraction']:.2f}%), "
        f"{st['backface_hits']:,} on back faces ({100 * st['backface_fraction']:.2f}%), "
        f"{st['texels_covered']:,} texels covered, {st['seconds']:.2f} s")
    if "udim" in st:
        tiles = st["udim"]["tiles"]
        say(f"UDIM tiles {', '.join(tiles)}: " + ", ".join(
            f"{n} {t['size'][0]}x{t['size'][1]} {100 * t['miss_fraction']:.2f}% missed"
            for n, t in tiles.items()))
    if "height_range" in st:
        lo, hi = st["height_range"]
        where = "every tile's metadata" if "udim" in st else "the map's metadata"
        say(f"height PNG range [{lo:.6g}, {hi:.6g}] object units (in {where})")
    for f in result.files:
        say(f"wrote {f}")


def _check_depfile(path: Path, low: str, inputs: list[str | None], out_dir: Path,
                   settings) -> None:
    """Before the bake: --depfile must be none of the inputs (meshes, --config) and none
    of the files the bake writes, no file it names may have a line break in its name,
    and its folder must be writable. Raises `InputError` naming it."""
    from ..atomic import check_name_lengths, check_output_folder
    from ..errors import InputError
    from ..outnames import planned_outputs
    from ..samefile import same_file

    for src in (low, *inputs):
        if src and same_file(path, src):
            raise InputError(f"--depfile would overwrite this input ({src})", path)
    for out in planned_outputs(low, out_dir, settings):
        if same_file(path, out):
            raise InputError(f"--depfile is also a file the bake writes ({out})", path)
    for name in (low, *inputs, *planned_outputs(low, out_dir, settings)):
        if name and any(c in str(name) for c in "\n\r"):
            raise InputError("--depfile cannot name a file whose name holds a line break "
                             f"(a Makefile rule has no way to write it): {name!r}", path)
    check_output_folder(path.parent if str(path.parent) else Path("."))
    check_name_lengths([path])


def _refuse_depfile_over(path: Path, inputs: list[str]) -> None:
    """After the bake, before the depfile is written: `InputError` when it is one of the
    files the bake read (`BakeResult.inputs`: also those the meshes brought, known only
    once they loaded, such as an OBJ's material library), so none is overwritten."""
    from ..errors import InputError
    from ..samefile import same_file

    for src in inputs:
        if same_file(path, src):
            raise InputError(f"--depfile would overwrite this input ({src})", path)


def _write_depfile(path: Path, outputs: list[str], inputs: list[str]) -> None:
    """A Makefile rule `outputs: inputs`, written atomically. File names are escaped for
    make: ``$`` as ``$$``, and a backslash before space, ``#`` and ``:`` (a bare ``:`` in a
    name gave make "multiple target patterns")."""
    from ..atomic import atomic_path, write_bytes_verified

    def esc(p: str) -> str:
        return (str(p).replace("$", "$$").replace(" ", "\\ ").replace("#", "\\#")
                .replace(":", "\\:"))

    text = " ".join(esc(o) for o in outputs) + ": " + " ".join(esc(i) for i in inputs) + "\n"
    text += "".join(f"{esc(i)}:\n" for i in inputs)  # make survives a deleted input
    with atomic_path(path) as tmp:
        write_bytes_verified(tmp, text)


class _ProgressBar:
    """tqdm on stderr, created on the first update."""

    def __init__(self) -> None:
        self._bar = None

    def __call__(self, done: int, total: int) -> None:
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="tile", file=sys.stderr, leave=False)
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def _progress_bar() -> _ProgressBar:
    return _ProgressBar()
