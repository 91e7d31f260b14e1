"""plan.py: `BakePlan`, every decision of a bake made once, after the meshes are loaded.

The settings say what was asked (`settings.BakeSettings`: distances as given, "2%" or
None, padding None for the default, threads None for all cores); the plan says what the
bake does: the reach in object units, the map kinds, the tiles, the padding, the
threads, which maps stream to their files, how they are encoded. Each stage takes the
part of the plan it needs, so a value is resolved in one place and read from there:
the reach that the rays use is the reach the maps' metadata records.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from .maps import KINDS, MapKind
from .raygen import ray_reach
from .settings import BakeSettings, resolve_distance
from .system import available_cores

#: Default --ao-distance and --thickness-distance, fractions of the low-poly's
#: bounding-box diagonal: occluders within a tenth of the asset's size (contact and
#: crevice shading, not the asset shadowing itself across its whole size), and a
#: thickness cap of 60% of it: on a sphere (diagonal 2 sqrt(3) r) 2.08 r, above its
#: longest chord 2 r, so a sphere's thickness is measured, never capped.
DEFAULT_AO_FRACTION = 0.10
DEFAULT_THICKNESS_FRACTION = 0.60
#: Samples per tile: ~0.5 M keeps a tile's arrays (about 100 bytes a sample) in tens of MB.
TILE_SAMPLES = 1 << 19


@dataclass(frozen=True)
class Reach:
    """How far rays reach, object units: `front` outside the low-poly (the automatic
    cage; with a cage its distance replaces it per ray), `rear` inside it; `diagonal`
    the low-poly's bounding-box diagonal the percentages are of."""

    front: float
    rear: float
    diagonal: float


@dataclass(frozen=True)
class Frame:
    """The tangent-space conventions the maps are baked and recorded in: green down
    (DirectX) or up, the bitangent per pixel or per vertex, the MikkTSpace basis."""

    y_down: bool
    bitangent: str
    tangent_basis: str


@dataclass(frozen=True)
class Tracing:
    """Which hit a ray bakes: `hit` the rule ("front", "first", "nearest"),
    `ignore_backfaces`, `groups` (bake groups by part name), `debug_rays` (per-texel
    codes and reach recorded)."""

    hit: str
    ignore_backfaces: bool
    groups: bool
    debug_rays: bool


@dataclass(frozen=True)
class Secondary:
    """The secondary rays cast from each primary hit (secondary.py), object units:
    `rays` per sample, occlusion reaching `ao_distance`, thickness capped at
    `thickness_distance`, occluded by the sample's own bake group or `all` the
    high-poly (`occluders`). `wanted`: some map kind of the bake needs them."""

    wanted: bool
    rays: int
    ao_distance: float
    thickness_distance: float
    occluders: str


@dataclass(frozen=True)
class Encoding:
    """How the maps are written: `format` ("exr"/"png"), `bit_depth` (None: each
    kind's own, `depth_of`), the EXR `compression`, the normal maps' `normal_encoding`,
    a PNG height map's given `height_range` (None: the bake's data range), and
    `settings_json`, the settings every map records."""

    format: str
    bit_depth: int | None
    compression: str
    normal_encoding: str
    height_range: tuple[float, float] | None
    settings_json: str

    def depth_of(self, name: str) -> int:
        """The bits per channel map `name` is written with (`Codec.bit_depth`)."""
        return KINDS[name].codec.bit_depth(self.format, self.bit_depth)


@dataclass(frozen=True)
class BakePlan:
    """A bake's decisions (see the module docstring).

    size : (width, height) texels. samples : per texel. kinds : the map kinds, in the
    order asked. streamed : names of the maps written band by band as they bake.
    padding : texels. threads : worker threads. tile_rows : texel rows per tile.
    """

    size: tuple[int, int]
    samples: int
    kinds: tuple[MapKind, ...]
    streamed: tuple[str, ...]
    padding: int
    threads: int
    tile_rows: int
    reach: Reach
    frame: Frame
    tracing: Tracing
    secondary: Secondary
    encoding: Encoding

    @property
    def tiles(self) -> list[tuple[int, int]]:
        """The bake's tiles, (row0, row1) in row order, `tile_rows` rows each."""
        h = self.size[1]
        return [(r, min(h, r + self.tile_rows)) for r in range(0, h, self.tile_rows)]

    def for_tile(self, size: tuple[int, int], padding: int) -> BakePlan:
        """This plan for one UDIM tile's maps (udim.py): its size, its padding, and the
        rows per tile of texel rows that size gives."""
        return replace(self, size=tuple(size), padding=int(padding),
                       tile_rows=tile_rows(tuple(size), self.samples))

    @property
    def rays_per_sample(self) -> int:
        """Rays a covered sample casts: its primary ray, and the secondary rays of the
        occlusion kinds (ao, bent normals) and of thickness where they are baked."""
        from .maps.kind import THICKNESS

        occlusion = any(k.secondary and k.sample != THICKNESS for k in self.kinds)
        thickness = any(k.sample == THICKNESS for k in self.kinds)
        return 1 + self.secondary.rays * (occlusion + thickness)

    @property
    def needs_tangents(self) -> bool:
        """Some map kind is baked in the low-poly's MikkTSpace frames."""
        return any(k.needs_tangents for k in self.kinds)


def streamed_maps(settings: BakeSettings, streaming: bool) -> tuple[str, ...]:
    """The maps a bake writes band by band (mapstream.py) when `streaming` (an output
    folder and keep_maps=False): all, except with --debug-rays or --export-tangents
    (which use the whole maps), and except a map whose encoding needs the whole map (a
    PNG height map without --height-range: `Codec.needs_whole_map`)."""
    if not streaming or settings.debug_rays or settings.export_tangents:
        return ()
    return tuple(name for name in settings.maps if not KINDS[name].codec.needs_whole_map(
        settings.format, settings.height_range))


def tile_rows(size: tuple[int, int], samples: int) -> int:
    """Texel rows per tile: TILE_SAMPLES samples, at least one row."""
    w, h = size
    return max(1, min(h, TILE_SAMPLES // max(1, w * samples)))


def make_plan(settings: BakeSettings, low_positions, streamed: tuple[str, ...]) -> BakePlan:
    """The plan of a bake of `settings` for a low-poly with (V, 3) `low_positions` (its
    bounding box resolves percentage distances), streaming the maps in `streamed`."""
    front, rear, diag = ray_reach(low_positions, settings.front, settings.rear)
    kinds = tuple(KINDS[name] for name in settings.maps)
    return BakePlan(
        size=settings.size, samples=settings.samples,
        kinds=kinds, streamed=tuple(streamed),
        padding=settings.padding_texels, threads=settings.threads or available_cores(),
        tile_rows=tile_rows(settings.size, settings.samples),
        reach=Reach(front, rear, diag),
        frame=Frame(settings.y_down, settings.bitangent, settings.tangent_basis),
        tracing=Tracing(settings.hit, settings.ignore_backfaces, settings.groups,
                        settings.debug_rays),
        secondary=Secondary(
            any(k.secondary for k in kinds), settings.ao_rays,
            resolve_distance(settings.ao_distance, diag, DEFAULT_AO_FRACTION),
            resolve_distance(settings.thickness_distance, diag, DEFAULT_THICKNESS_FRACTION),
            settings.ao_occluders),
        encoding=Encoding(settings.format, settings.bit_depth, settings.exr_compression,
                          settings.normal_encoding, settings.height_range,
                          settings.to_json()))
