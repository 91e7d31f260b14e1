"""settings.py: every option of a bake, its unit, its default and what 0 or None means.

The single source of the options' values: the CLI flags mirror these fields one to one
(`--front` is `front`, `--y-down` is `y_down`), their click choices are the tuples below
(cli/options.py, cli/bake.py), a batch manifest's keys are the `BakeSettings` fields
(batch.py), an engine preset is resolved by `resolve_target` wherever one is given, and
the padding default is `default_padding`; the other commands' choice lists live here too
(`SPACES`, `HEIGHT_METHODS`, `PREVIEW_MODES`, `WRAP_DEFAULT`). Every written map stores
its settings in its metadata, so a map says how it was made.

Conventions
-----------
- UV: u right, v up, the unit square [0, 1]^2 is the texture. Image row 0 is v = 1.
- Distances (`front`, `rear`) are object units, or a string with a percent sign
  (``"2%"``) meaning a fraction of the low-poly's bounding-box diagonal.
- Normal maps: OpenGL tangent convention (+Y = green = +V) unless `y_down`; stored as
  rgb = n * 0.5 + 0.5 in EXR and PNG alike unless `normal_encoding` is "raw" (EXR only).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError
from .maps import DEFAULT_MAPS, KINDS, MAP_NAMES
from .maps.codecs import NORMAL_ENCODINGS

SAMPLE_COUNTS = (1, 4, 9, 16)
MAX_SIZE = 16384
FORMATS = ("exr", "png")
BIT_DEPTHS = {"exr": (16, 32), "png": (8, 16)}
UNWRAP_MODES = ("auto", "always", "never")
RAY_NORMALS = ("averaged", "hybrid", "mesh")  # see normals.ray_normals
HIT_MODES = ("front", "first", "nearest")
BITANGENT_MODES = ("per-pixel", "per-vertex")
#: Which high-poly geometry occludes the secondary rays (ao, bent normals, thickness) of a
#: sample: its own bake group's (the parts its normals are baked from), or all of it.
AO_OCCLUDERS = ("group", "all")
#: Where an id map's colours come from (--id-from): each high-poly part's name (a mesh,
#: object or scene node), each face's material name, or the high-poly's vertex colours.
ID_SOURCES = ("name", "material", "vertex-color")
#: --high-normal-map's words beside a file name: the high-poly's own normal texture
#: (glTF normalTexture, OBJ map_Bump / norm) where it has one, or none at all.
HIGH_NORMAL_MAP_WORDS = ("auto", "off")
#: --ao-rays: secondary rays per sample, at most this many.
MAX_AO_RAYS = 4096
#: The settings only secondary rays read (see `BakeSettings.to_json`).
SECONDARY_SETTINGS = ("ao_rays", "ao_distance", "thickness_distance", "ao_occluders")
#: Settings that one map kind alone reads, by the kind's name (see `BakeSettings.to_json`).
KIND_SETTINGS = {"position_box": "position", "curvature_range": "curvature",
                 "curvature_radius": "curvature"}
#: The UDIM settings (udim.py), recorded in a map's settings only by a --udim bake.
UDIM_SETTINGS = ("udim", "udim_tiles", "udim_size", "udim_straddle")
#: The UDIM tile numbers a bake takes: 1001 + u + 10 v, u and v tiles 0..9 (udim.py).
UDIM_TILE_RANGE = (1001, 1100)
#: --udim-straddle, a face whose UVs cross a tile border: fail naming it, or bake each
#: part into the tile its texels lie in (as an engine reading the set samples it).
STRADDLE_MODES = ("error", "split")
#: The spaces a normal map is in: the low-poly's tangent space or object space.
SPACES = ("tangent", "object")
#: height2normal's finite differences (see heightmap.height_to_normal).
HEIGHT_METHODS = ("central", "sobel")
#: What a preview renders (see preview.preview); "sheet" is all of them side by side.
PREVIEW_MODES = ("flat", "normal", "parallax", "pom", "displacement", "high")
#: EXR compressions, all lossless and opened by every OpenEXR reader: zip (the default,
#: blocks of 16 rows), zips (single rows), piz (wavelet: small files for noisy data), rle
#: and none (the fastest to write, the largest files).
EXR_COMPRESSIONS = ("zip", "zips", "piz", "rle", "none")
#: Tangent bases: "mikktspace" is mikktspace.c bit for bit (Unity, Unreal, Godot and most
#: tools); "mikktspace-blender" pairs every twin edge, as Blender's own MikkTSpace does
#: (the two differ only where mikktspace.c's edge sort leaves a twin unpaired).
TANGENT_BASES = ("mikktspace", "mikktspace-blender")
#: The basis each --target preset decodes with (others: "mikktspace").
TARGET_TANGENT_BASES = {"blender": "mikktspace-blender"}

#: Engine presets: (y_down, bitangent), as each one's shaders decode a MikkTSpace map.
#: Sources: docs/conventions/tangent-space.md. Per-vertex: the shader builds the bitangent in
#: the vertex stage and interpolates it (Godot 4's scene shaders, the Khronos glTF
#: Sample Viewer); per-pixel: sign * cross(N, T) in the pixel stage (Blender/Cycles,
#: Unity URP/HDRP, Unreal's AssembleTangentToWorld). Unity's built-in render pipeline
#: Standard shader is per-vertex: use --target unity --bitangent per-vertex there.
TARGETS = {
    "blender": (False, "per-pixel"),
    "gltf": (False, "per-vertex"),
    "godot": (False, "per-vertex"),
    "unity": (False, "per-pixel"),
    "unreal": (True, "per-pixel"),
}

Distance = float | str | None

#: Texture addressing at a map's borders when a tool samples across them (displace) or
#: takes neighbours there (height2normal): repeat, as engines sample by default and as
#: the bake treats UVs outside [0, 1]; --clamp repeats the edge texel instead.
WRAP_DEFAULT = True


def resolve_target(target: str | None, y_down: bool | None = None,
                   bitangent: str | None = None, tangent_basis: str | None = None
                   ) -> tuple[bool | None, str | None, str | None]:
    """(y_down, bitangent, tangent_basis) of the tangent-space side: each value given, else
    the engine preset `target`'s (`TARGETS`, `TARGET_TANGENT_BASES`), else None (the
    caller's default: the bake's OpenGL, per-pixel and mikktspace, or what a map's
    metadata records). Raises `InputError` for an unknown target."""
    if target is None:
        return y_down, bitangent, tangent_basis
    if target not in TARGETS:
        raise InputError(f"target {target!r} is not one of {', '.join(sorted(TARGETS))}")
    preset_y, preset_b = TARGETS[target]
    return (preset_y if y_down is None else y_down, bitangent or preset_b,
            tangent_basis or TARGET_TANGENT_BASES.get(target, "mikktspace"))


def default_padding(size: tuple[int, int]) -> int:
    """The edge padding of a map of `size` (width, height) texels when none is given:
    max(2, round(max(width, height) / 128)): the larger side / 128 rounded, 16 texels at
    2048, never less than 2."""
    return max(2, round(max(size) / 128))


def canonical_json(doc: dict[str, Any]) -> str:
    """`doc` as compact JSON with sorted keys: the ``bakecli:settings`` of a map, the same
    bytes for the same settings."""
    return json.dumps(doc, sort_keys=True, separators=(",", ":"))


def parse_position_box(value: str | tuple | list | None
                       ) -> tuple[float, float, float, float, float, float] | None:
    """--position-box as given (None, "X0,Y0,Z0,X1,Y1,Z1" or six numbers; object units)
    -> the box's two corners, each coordinate finite and the second corner's above the
    first's. Raises `InputError`."""
    if value is None:
        return None
    parts = value.split(",") if isinstance(value, str) else list(value)
    try:
        box = tuple(float(x) for x in parts)
    except (TypeError, ValueError):
        box = ()
    if len(box) != 6 or not all(math.isfinite(x) and abs(x) <= MAX_HEIGHT_MAGNITUDE
                                for x in box):
        raise InputError(f"--position-box {value!r} is not X0,Y0,Z0,X1,Y1,Z1 (six finite "
                         "numbers, object units)")
    if not all(box[i + 3] > box[i] for i in range(3)):
        raise InputError(f"--position-box {value!r}: each of X1, Y1, Z1 must be above "
                         "X0, Y0, Z0")
    return box  # type: ignore[return-value]


def parse_curvature_range(value: str | float | None) -> float | None:
    """--curvature-range as given (None or a number, 1/object units) -> a finite value
    above 0. Raises `InputError`."""
    if value is None:
        return None
    try:
        r = float(value)
    except (TypeError, ValueError):
        r = math.nan
    if not (math.isfinite(r) and 0 < r <= MAX_HEIGHT_MAGNITUDE):
        raise InputError(f"--curvature-range {value!r} must be a curvature above 0 "
                         "(1/object units)")
    return r


def parse_height_range(value: str | tuple | list | None, what: str = "--height-range"
                       ) -> tuple[float, float] | None:
    """A height range as given (None, "LO,HI" or a pair of numbers; object units) ->
    (lo, hi) checked by `check_height_range`. Raises `InputError` naming `what`."""
    if value is None:
        return None
    parts = value.split(",") if isinstance(value, str) else list(value)
    try:
        lo, hi = (float(x) for x in parts)
    except (TypeError, ValueError):
        raise InputError(f"{what} {value!r} is not LO,HI (two numbers, object units)"
                         ) from None
    return check_height_range(lo, hi, what)


#: Largest magnitude of a height range's ends, object units. A PNG height map stores
#: (h - lo) / (hi - lo) with float32 arithmetic and is decoded as lo + v * (hi - lo):
#: beyond this the scale 1 / (hi - lo) underflows float32 (0,1e308 wrote all zeros) and
#: JSON cannot hold an infinite end.
MAX_HEIGHT_MAGNITUDE = 1e30


def check_height_range(lo: float, hi: float, what: str = "--height-range"
                       ) -> tuple[float, float]:
    """(lo, hi) as floats when a PNG can encode heights in that range, in object units:
    both ends finite, within +-`MAX_HEIGHT_MAGNITUDE`, and lo < hi also in float32 (the
    precision the map is encoded and decoded in). Raises `InputError` naming `what`."""
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"{what} {lo},{hi}: both ends must be finite numbers")
    if max(abs(lo), abs(hi)) > MAX_HEIGHT_MAGNITUDE:
        raise InputError(f"{what} {lo},{hi}: the ends must be within "
                         f"+-{MAX_HEIGHT_MAGNITUDE:g} object units")
    if not lo < hi:
        raise InputError(f"{what} {lo},{hi}: the low end must be below the high")
    if not _float32(lo) < _float32(hi):
        raise InputError(f"{what} {lo},{hi}: the range is too narrow to encode (its ends "
                         "are equal in float32)")
    return lo, hi


def _float32(x: float) -> float:
    """`x` rounded to float32 (|x| below float32's maximum)."""
    return struct.unpack("f", struct.pack("f", x))[0]


def parse_size(text: str | int | tuple[int, int]) -> tuple[int, int]:
    """Parse ``2048`` or ``"2048x1024"`` (width x height, texels) into (width, height).

    Each side must be 1..`MAX_SIZE` (16384) texels: 0 and negative sizes are meaningless,
    and a larger side would need tens of GiB for the map buffers alone (the memory guard
    in the pipeline refuses smaller sizes too when the machine lacks the memory). Raises
    `InputError` naming ``--size``.
    """
    if isinstance(text, tuple):
        w, h = text
    elif isinstance(text, int) and not isinstance(text, bool):
        w = h = text
    else:
        parts = str(text).strip().lower().split("x")
        try:
            nums = [int(p) for p in parts]
        except ValueError:
            raise InputError(f"--size {text!r} is not N or WxH in texels") from None
        if len(nums) == 1:
            w = h = nums[0]
        elif len(nums) == 2:
            w, h = nums
        else:
            raise InputError(f"--size {text!r} is not N or WxH in texels")
    try:
        w, h = int(w), int(h)
    except (TypeError, ValueError):
        raise InputError(f"--size {text!r} is not N or WxH in texels") from None
    for n in (w, h):
        if n < 1 or n > MAX_SIZE:
            raise InputError(f"--size {w}x{h} is outside 1..{MAX_SIZE} texels per side")
    return w, h


def parse_distance(text: Distance, what: str) -> Distance:
    """Validate a distance: None (automatic), a float >= 0 in object units, or "N%"."""
    if text is None:
        return None
    if isinstance(text, str):
        s = text.strip()
        if s.endswith("%"):
            try:
                pct = float(s[:-1])
            except ValueError:
                raise InputError(f"{what} {text!r} is not a number or a percentage") from None
            if not (0 <= pct < 1000):
                raise InputError(f"{what} {text!r} must be between 0% and 1000%")
            return f"{pct:g}%"
        try:
            value = float(s)
        except ValueError:
            raise InputError(f"{what} {text!r} is not a number or a percentage") from None
    else:
        value = float(text)
    if not (value >= 0 and value < float("inf")):
        raise InputError(f"{what} {text!r} must be a finite distance >= 0")
    return value


def resolve_distance(value: Distance, diagonal: float, default_fraction: float) -> float:
    """Turn a validated distance into object units, given the bounding-box diagonal."""
    if value is None:
        return default_fraction * diagonal
    if isinstance(value, str):
        return float(value[:-1]) / 100.0 * diagonal
    return float(value)


def resolve_bit_depth(fmt: str, bit_depth: int | None) -> int:
    """The bits per channel a map of `fmt` is written with: the given depth, checked, or
    the format's default (EXR 32-bit float, PNG 16-bit)."""
    depth = int(bit_depth) if bit_depth else (32 if fmt == "exr" else 16)
    if depth not in BIT_DEPTHS[fmt]:
        allowed = " or ".join(str(d) for d in BIT_DEPTHS[fmt])
        raise InputError(f"--bit-depth {depth} is not possible for {fmt}; use {allowed}")
    return depth


def read_toml(path: str | os.PathLike, what: str) -> dict[str, Any]:
    """A TOML file (a --config or a batch manifest) as a dict; `InputError` naming the
    file when it is missing, a folder, unreadable or not TOML. `what` words the message."""
    import tomllib

    from .inputfile import MAX_TOML_BYTES, check_regular_file

    p = Path(path)
    check_regular_file(p, what, MAX_TOML_BYTES)
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{what} does not exist", p) from None
    except IsADirectoryError:
        raise InputError(f"is a directory, not a {what}", p) from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} ({exc})", p) from None


def parse_maps(text: str | tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Parse ``"normal-object,height"`` into a tuple of known map names, in order."""
    items = text.split(",") if isinstance(text, str) else list(text)
    names = []
    for item in items:
        name = item.strip().lower().replace("_", "-")
        if not name:
            continue
        if name not in MAP_NAMES:
            raise InputError(f"unknown map {item!r}; choose from {', '.join(MAP_NAMES)}")
        if name not in names:
            names.append(name)
    if not names:
        raise InputError("no map to bake; choose from " + ", ".join(MAP_NAMES))
    return tuple(names)


@dataclass(frozen=True)
class BakeSettings:
    """The options of one bake. Defaults are what `bakecli bake` uses with no flags."""

    size: tuple[int, int] = (2048, 2048)  # (width, height) in texels
    maps: tuple[str, ...] = DEFAULT_MAPS  # map kinds (bakecli/maps/kinds/), in this order
    samples: int = 4  # supersamples per texel: 1, 4, 9 or 16 (stratified, rotated grid)
    front: Distance = None  # ray start outside the low-poly; None = 2% of the bbox diagonal
    rear: Distance = None  # ray reach inside the low-poly; None = 2% of the bbox diagonal
    padding: int | None = None  # texels of edge padding; None = default_padding(size)
    format: str = "exr"  # exr (float) or png (8/16-bit linear)
    # png: 8 or 16 (default 16); exr: 16 (half) or 32; None with exr: each kind's own
    # (`Codec.exr_bits`: float, colour maps half), and None is what the maps record
    bit_depth: int | None = None
    exr_compression: str = "zip"  # one of EXR_COMPRESSIONS (EXR maps only)
    normal_encoding: str = "encoded"  # normal maps: rgb = n*0.5+0.5, or "raw" n (EXR only)
    unwrap: str = "auto"  # auto: xatlas only when the low-poly has no UVs
    y_down: bool = False  # DirectX convention: green = -V
    bitangent: str = "per-pixel"  # MikkTSpace default; per-vertex interpolates B instead
    tangent_basis: str = "mikktspace"  # TANGENT_BASES: mikktspace.c, or Blender's pairing
    ray_normals: str = "mesh"  # ray directions: the shading normals (see normals.ray_normals)
    hit: str = "front"  # front: first front-facing hit; first: first hit; nearest (see docs/)
    ignore_backfaces: bool = False  # skip hits on high-poly faces facing away from the ray
    cage: str | None = None  # path of a cage mesh with the low-poly's topology
    uv_set: str | None = None  # the low-poly's UV set by name (FBX, USD); None = the first
    max_miss: float | None = None  # fail (exit 1) when more than this fraction of rays miss
    height_range: tuple[float, float] | None = None  # PNG height range; None = data range
    position_box: tuple[float, ...] | None = None  # position map's box; None = high's bbox
    curvature_range: float | None = None  # curvature map: |H| stored as 0 / 1; None = auto
    curvature_radius: Distance = None  # curvature averaged over a ball; None = per vertex
    ao_rays: int = 16  # secondary rays per sample (ao, bent normals, thickness)
    ao_distance: Distance = None  # occlusion reach; None = 10% of the bbox diagonal
    thickness_distance: Distance = None  # thickness cap; None = 60% of the bbox diagonal
    ao_occluders: str = "group"  # AO_OCCLUDERS: the sample's bake group, or all
    id_from: str = "name"  # ID_SOURCES: the id map's colours from part names, materials, ...
    texture: str | None = None  # the texture map's source; None = the materials' base colour
    high_normal_map: str = "auto"  # the high-poly's normal map: auto (its own), off, a file
    high_normal_y_down: bool = False  # that normal map's green points down (DirectX)
    threads: int | None = None  # worker threads; None = all cores
    groups: bool = True  # match *_low / *_high parts by name (bake groups)
    debug_rays: bool = False  # also write a map of hit / miss / backface per texel
    export_tangents: bool = False  # also write <low>_tangents.glb (the low-poly + TANGENT)
    udim: bool = False  # one map set per UDIM tile holding faces (udim.py), <low>_<map>.<tile>
    udim_tiles: tuple[int, ...] | None = None  # --udim-tiles: these tiles only; None = all
    udim_size: tuple[tuple[int, tuple[int, int]], ...] = ()  # per-tile --size overrides
    udim_straddle: str = "error"  # a face across a tile border: fail, or split it

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", parse_size(self.size))
        object.__setattr__(self, "maps", parse_maps(self.maps))
        object.__setattr__(self, "front", parse_distance(self.front, "--front"))
        object.__setattr__(self, "rear", parse_distance(self.rear, "--rear"))
        _check_choice(self.samples, SAMPLE_COUNTS, "--samples")
        _check_choice(self.format, FORMATS, "--format")
        _check_choice(self.unwrap, UNWRAP_MODES, "--unwrap")
        _check_choice(self.bitangent, BITANGENT_MODES, "--bitangent")
        _check_choice(self.tangent_basis, TANGENT_BASES, "--tangent-basis")
        _check_choice(self.ray_normals, RAY_NORMALS, "--ray-normals")
        _check_choice(self.hit, HIT_MODES, "--hit")
        _check_choice(self.ao_occluders, AO_OCCLUDERS, "--ao-occluders")
        _check_choice(self.id_from, ID_SOURCES, "--id-from")
        if self.high_normal_map is None:
            object.__setattr__(self, "high_normal_map", "auto")
        for name in ("texture", "high_normal_map"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, (str, os.PathLike))
                                      or not str(value)):
                raise InputError(f"--{name.replace('_', '-')} {value!r} must name a file")
            if isinstance(value, os.PathLike):
                object.__setattr__(self, name, os.fspath(value))
        if isinstance(self.ao_rays, bool) or not isinstance(self.ao_rays, int) or not (
                1 <= self.ao_rays <= MAX_AO_RAYS):
            raise InputError(f"--ao-rays {self.ao_rays!r} must be a whole number of rays "
                             f"from 1 to {MAX_AO_RAYS}")
        for name in ("ao_distance", "thickness_distance"):
            flag = "--" + name.replace("_", "-")
            value = parse_distance(getattr(self, name), flag)
            if value is not None and (value == 0 or value == "0%"):
                raise InputError(f"{flag} must be more than 0")
            object.__setattr__(self, name, value)
        if self.bit_depth or self.format != "exr":
            object.__setattr__(self, "bit_depth",
                               resolve_bit_depth(self.format, self.bit_depth))
        else:  # 0, False, "": not given (each kind's own depth)
            object.__setattr__(self, "bit_depth", None)
        check_exr_compression(self.format, self.exr_compression)
        check_normal_encoding(self.format, self.normal_encoding)
        if self.padding is not None and not (0 <= self.padding <= 4096):
            raise InputError(f"--padding {self.padding} must be between 0 and 4096 texels")
        if self.max_miss is not None and not (0 <= self.max_miss <= 1):
            raise InputError(f"--max-miss {self.max_miss} must be a fraction between 0 and 1")
        if self.threads is not None and self.threads < 1:
            raise InputError(f"--threads {self.threads} must be at least 1")
        object.__setattr__(self, "height_range", parse_height_range(self.height_range))
        object.__setattr__(self, "position_box", parse_position_box(self.position_box))
        object.__setattr__(self, "curvature_range",
                           parse_curvature_range(self.curvature_range))
        radius = parse_distance(self.curvature_radius, "--curvature-radius")
        if radius is not None and (radius == 0 or radius == "0%"):
            raise InputError("--curvature-radius must be more than 0")
        object.__setattr__(self, "curvature_radius", radius)
        if self.cage is not None and self.front is not None:
            raise InputError("--cage and --front contradict each other: a cage sets the ray start")
        self._check_udim()

    def _check_udim(self) -> None:
        """The UDIM options parsed (udim.py); --udim-tiles, --udim-size and
        --udim-straddle split without --udim are refused (they would be ignored)."""
        object.__setattr__(self, "udim", _flag(self.udim, "--udim"))
        object.__setattr__(self, "udim_tiles", parse_tile_numbers(self.udim_tiles))
        object.__setattr__(self, "udim_size", parse_tile_sizes(self.udim_size))
        _check_choice(self.udim_straddle, STRADDLE_MODES, "--udim-straddle")
        if not self.udim:
            for flag, given in (("--udim-tiles", self.udim_tiles is not None),
                                ("--udim-size", bool(self.udim_size)),
                                ("--udim-straddle", self.udim_straddle != "error")):
                if given:
                    raise InputError(f"{flag} applies to a --udim bake")

    @property
    def padding_texels(self) -> int:
        """Edge padding in texels: the explicit value or `default_padding` (16 at 2048)."""
        if self.padding is not None:
            return int(self.padding)
        return default_padding(self.size)

    def replace(self, **changes: Any) -> BakeSettings:
        """A copy with some fields changed (validated again). A new `format` without a
        `bit_depth` takes that format's default depth (PNG 16, EXR each kind's own)."""
        if "format" in changes and "bit_depth" not in changes:
            changes["bit_depth"] = None
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain JSON-able values, for metadata and --json."""
        d = dataclasses.asdict(self)
        d["size"] = list(self.size)
        d["maps"] = list(self.maps)
        d["udim_tiles"] = None if self.udim_tiles is None else list(self.udim_tiles)
        d["udim_size"] = {str(n): list(size) for n, size in self.udim_size}
        if self.height_range is not None:
            d["height_range"] = list(self.height_range)
        if self.position_box is not None:
            d["position_box"] = list(self.position_box)
        return d

    def to_json(self) -> str:
        """Settings as compact JSON with sorted keys (deterministic metadata).

        `threads` is left out: it does not change the result, and a map must not differ
        byte for byte between two machines (or two -j settings) that baked it alike.
        `export_tangents` likewise: it adds a file beside the maps and changes no map.
        So are the secondary rays' settings (`SECONDARY_SETTINGS`) in a bake of no map
        kind that casts them: they change nothing there; a kind's own settings
        (`KIND_SETTINGS`) only in a bake of that kind. The UDIM settings
        (`UDIM_SETTINGS`) only in a --udim bake.
        """
        d = self.to_dict()
        d.pop("threads")
        d.pop("export_tangents")
        if not any(KINDS[name].secondary for name in self.maps):
            for key in SECONDARY_SETTINGS:
                d.pop(key)
        for key, kind in KIND_SETTINGS.items():
            if kind not in self.maps:
                d.pop(key)
        if not self.udim:  # a map of a bake without --udim reads as it did before them
            for key in UDIM_SETTINGS:
                d.pop(key)
        return canonical_json(d)


def check_exr_compression(fmt: str, compression: str | None) -> str:
    """The EXR compression to write with ("zip" when None); an InputError for an unknown
    one, or for one given with PNG output (it would be silently ignored)."""
    return _exr_only_choice(fmt, compression, EXR_COMPRESSIONS, "--exr-compression", "zip")


def check_normal_encoding(fmt: str, encoding: str | None) -> str:
    """The normal encoding to write with ("encoded" when None); an InputError for an
    unknown one, or for "raw" with PNG output (integer codes cannot hold a raw vector)."""
    return _exr_only_choice(fmt, encoding, NORMAL_ENCODINGS, "--normal-encoding", "encoded")


def _exr_only_choice(fmt: str, value: str | None, choices: tuple[str, ...], flag: str,
                     default: str) -> str:
    """`value` of an option that only EXR output can honour: `default` when None; an
    InputError for a value not in `choices`, or for a non-default one with other output."""
    if value is None:
        return default
    _check_choice(value, choices, flag)
    if fmt != "exr" and value != default:
        raise InputError(f"{flag} {value} applies to EXR output, and this writes "
                         f"{fmt.upper()}")
    return value


def check_tile_number(number: Any, what: str = "--udim-tiles") -> int:
    """`number` as a UDIM tile number (`UDIM_TILE_RANGE`), or `InputError` naming
    `what`."""
    first, last = UDIM_TILE_RANGE
    try:
        n = int(str(number).strip())
    except ValueError:
        raise InputError(f"{what} {number!r} is not a UDIM tile number ({first}..{last})"
                         ) from None
    if not first <= n <= last:
        raise InputError(f"{what} {n} is not a UDIM tile number ({first}..{last}: "
                         f"1001 + u + 10 v, u and v in 0..9)")
    return n


def parse_tile_numbers(value: Any) -> tuple[int, ...] | None:
    """--udim-tiles: None (every tile holding faces), "1001,1002" or a list of numbers
    -> the sorted tile numbers, each checked (`check_tile_number`)."""
    if value is None:
        return None
    items = value.split(",") if isinstance(value, str) else list(value)
    numbers = sorted({check_tile_number(i) for i in items if str(i).strip()})
    if not numbers:
        raise InputError("--udim-tiles names no tile")
    return tuple(numbers)


def parse_tile_sizes(value: Any) -> tuple[tuple[int, tuple[int, int]], ...]:
    """--udim-size: per-tile map sizes, as "1002=1024,1011=512x256", a list of such
    items, or a mapping (a TOML table: ``{1002 = 1024, 1011 = "512x256"}``) -> sorted
    ((tile, (width, height)), ...). Sizes are checked as --size is."""
    if value is None or value == "" or value == ():
        return ()
    if isinstance(value, dict):
        pairs = list(value.items())
    else:
        items = value.split(",") if isinstance(value, str) else list(value)
        pairs = []
        for item in items:
            if isinstance(item, tuple | list) and len(item) == 2:
                pairs.append(tuple(item))
                continue
            text = str(item).strip()
            if not text:
                continue
            if "=" not in text:
                raise InputError(f"--udim-size {text!r} is not TILE=SIZE (e.g. 1002=1024 "
                                 "or 1002=1024x512)")
            pairs.append(tuple(text.split("=", 1)))
    sizes: dict[int, tuple[int, int]] = {}
    for tile, size in pairs:
        n = check_tile_number(tile, "--udim-size")
        if n in sizes:
            raise InputError(f"--udim-size names tile {n} twice")
        sizes[n] = parse_size(size if isinstance(size, int | tuple) else str(size).strip())
    return tuple(sorted(sizes.items()))


def _flag(value: Any, option: str) -> bool:
    """A yes/no setting: a bool (a manifest's `true`), else an `InputError`."""
    if not isinstance(value, bool):
        raise InputError(f"{option} {value!r} must be true or false")
    return value


def _check_choice(value: Any, choices: tuple, option: str) -> None:
    if value not in choices:
        raise InputError(
            f"{option} {value!r} is not one of {', '.join(str(c) for c in choices)}"
        )
