"""kind.py: `MapKind`, everything the bake and the readers need to know about one map kind.

A map kind is declared once, in a module of its own under ``bakecli/maps/kinds/`` (one
`MapKind` named ``KIND``), and every stage reads what it needs from that declaration:
settings (the ``--maps`` names), the accumulator (channels, how samples combine,
background), the tiles (what each sample contributes), padding (which texels are its
sources), the writers (file name, codec, metadata) and the readers (the codec's family).

What a sample contributes (`MapKind.sample`) is one of the values the tile pass
computes at each primary hit (`SAMPLES`): the high-poly's object-space normal, the same
in the low-poly's MikkTSpace frame, the height along the ray; a value of the secondary
rays cast from that hit (`SECONDARY`: occlusion, bent normals, thickness; secondary.py);
a per-corner attribute of the high-poly interpolated at the hit with Embree's
barycentrics on the hit triangle (`HIT_ATTRIBUTE`: the kind's `MapKind.corner_values`
makes the attribute; hitattrs.py); or, for kinds made from the texel's counts alone,
nothing per sample (`COUNTS`: the tile hands the kind the number of its samples that hit
and the number it cast, `MapKind.from_counts`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .codecs import Codec

if TYPE_CHECKING:  # the kinds load with settings.py, before any command: no numpy here
    import numpy as np

#: Per-sample values the tile pass computes at a primary hit, by name: the high-poly's
#: unit normal in object space, the same in the low-poly's tangent frame, the signed
#: distance from the low-poly surface to the hit (object units, positive outward).
OBJECT_NORMAL = "object-normal"
TANGENT_NORMAL = "tangent-normal"
HEIGHT = "height"
#: A kind computed from a texel's sample counts (hits, samples cast), not from samples.
COUNTS = "counts"
#: Per-sample values of secondary rays cast from the primary hit (secondary.py): the
#: cosine-weighted unoccluded fraction, the bent normal in object space and in the
#: low-poly's tangent frame, the thickness over the thickness distance.
AO = "ao"
BENT_OBJECT = "bent-object"
BENT_TANGENT = "bent-tangent"
THICKNESS = "thickness"
SECONDARY = (AO, BENT_OBJECT, BENT_TANGENT, THICKNESS)
#: A per-corner attribute of the high-poly (`MapKind.corner_values`) interpolated at the
#: primary hit with Embree's (u, v) on the hit triangle (hitattrs.py): position,
#: curvature, vertex colours. Its sums are keyed by `MapKind.sample_key`.
HIT_ATTRIBUTE = "hit-attribute"
#: The high-poly's colour texture (linear RGB) looked up, bilinear, at the hit's UV
#: interpolated on the hit triangle (hightextures.py, `shading.add_texture_color`).
TEXTURE = "texture"
SAMPLES = (OBJECT_NORMAL, TANGENT_NORMAL, HEIGHT, COUNTS, *SECONDARY, HIT_ATTRIBUTE,
           TEXTURE)

#: How a texel's samples combine: the renormalised sum (a mean direction), the mean, or
#: nothing (the value is final when the tile writes it: `COUNTS` kinds).
RENORMALISE = "renormalise"
MEAN = "mean"
FINAL = "final"
COMBINES = (RENORMALISE, MEAN, FINAL)

#: The texels padding fills from: those where a ray hit (the others hold no value), or
#: every covered texel (a miss is a value too: the opacity map's 0).
FROM_HIT = "hit"
FROM_COVERED = "covered"

#: What a kind's file records besides its settings (see `output.map_extras`): the
#: tangent-space conventions, the ray reach (front, rear), the occlusion rays (their
#: count per sample, distance, which geometry occludes) and the thickness rays (count,
#: distance).
RECORDS = ("conventions", "reach", "occlusion", "thickness")


@dataclass(frozen=True)
class CornerValues:
    """What a `HIT_ATTRIBUTE` kind's `MapKind.corner_values` returns (hitattrs.py).

    values : (F, 3, C) float32 per-corner values over the high-poly's faces as baked, C
        the kind's channels: what a hit interpolates, in the map's stored units.
    records : the ``bakecli:`` attributes (keys without the prefix) the kind's file
        records besides its settings: the decode terms (`hitattrs.decode_records`) and
        whatever the kind measured over the whole asset (a box, a scale).
    """

    values: Any
    records: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class MapKind:
    """One map kind.

    name : the ``--maps`` name and the file's ``bakecli:map`` ("normal-tangent").
    file_name : the file is ``<low stem>_<file_name>.<ext>``.
    order : position among the kinds (``--maps`` help, `KINDS`); the defaults bake in
        this order when ``--maps`` is not given.
    summary : one line for ``--help`` and the docs.
    channels : values per texel: 3 (a vector) or 1.
    codec : how the values are stored per format and read back (codecs.py); its family
        ("normal", "height", "unit") is what `mapfile.read_map` decodes it as.
    background : what a texel no ray reached holds until padding fills it (and keeps
        where padding does not reach), one value per channel (for a `COUNTS` kind: what
        a texel that cast no ray holds).
    sample : what each sample contributes (`SAMPLES`).
    combine : how a texel's samples combine (`COMBINES`).
    from_counts : for `COUNTS` kinds, (hits, samples) per texel -> the texel's values;
        called with int arrays of the tile's texels, samples > 0 where covered.
    corner_values : for `HIT_ATTRIBUTE` kinds, (the high-poly as baked, a
        `mesh.meshio.MeshArrays`; the bake's `settings.BakeSettings`) -> `CornerValues`:
        the (F, 3, channels) float32 per-corner values a hit interpolates (in the map's
        stored units) and what the file records about them; called once per bake,
        before the tiles. (Typed loosely: this module may not import either.)
    attribute : for `HIT_ATTRIBUTE` kinds, the attribute's name ("position"): kinds
        with one attribute share its sums (`sample_key`).
    padding_from : `FROM_HIT` or `FROM_COVERED`.
    records : what the file records besides the settings (of `RECORDS`; by default the
        conventions and the reach).
    units : what one stored unit is, recorded as ``bakecli:units`` (None: none recorded).
    definition : what a texel holds, in a sentence, recorded as ``bakecli:definition``
        (None: none recorded).
    space : "object" or "tangent" for normal maps (None otherwise).
    needs_tangents : the kind needs the low-poly's MikkTSpace frames.
    repairs_cancelled : a texel whose unit samples cancel gets a direction
        (`accumulate.settle_cancelled`): object-space normals, which padding reads (one
        kind at most).
    default : baked when ``--maps`` is not given.
    """

    name: str
    file_name: str
    order: int
    summary: str
    channels: int
    codec: Codec
    background: tuple[float, ...]
    sample: str
    combine: str
    from_counts: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    corner_values: Callable[[Any, Any], CornerValues] | None = None
    attribute: str | None = None
    padding_from: str = FROM_HIT
    records: tuple[str, ...] = ("conventions", "reach")
    units: str | None = None
    definition: str | None = None
    space: str | None = None
    needs_tangents: bool = False
    repairs_cancelled: bool = False
    default: bool = False

    def __post_init__(self) -> None:
        if self.sample not in SAMPLES:
            raise ValueError(f"{self.name}: sample {self.sample!r} is not one of {SAMPLES}")
        if self.combine not in COMBINES:
            raise ValueError(f"{self.name}: combine {self.combine!r} is not one of {COMBINES}")
        if (self.sample == COUNTS) != (self.from_counts is not None):
            raise ValueError(f"{self.name}: from_counts goes with sample {COUNTS!r}")
        if (self.sample == HIT_ATTRIBUTE) != (self.corner_values is not None) or (
                self.sample == HIT_ATTRIBUTE) != (self.attribute is not None):
            raise ValueError(f"{self.name}: corner_values and attribute go with sample "
                             f"{HIT_ATTRIBUTE!r}")
        if (self.sample == COUNTS) != (self.combine == FINAL):
            raise ValueError(f"{self.name}: combine {FINAL!r} goes with sample {COUNTS!r} "
                             "(the tile writes the value; other kinds combine samples)")
        if self.padding_from not in (FROM_HIT, FROM_COVERED):
            raise ValueError(f"{self.name}: padding_from {self.padding_from!r} is not "
                             f"{FROM_HIT!r} or {FROM_COVERED!r}")
        if not set(self.records) <= set(RECORDS):
            raise ValueError(f"{self.name}: records {self.records!r} are not among {RECORDS}")
        if len(self.background) != self.channels:
            raise ValueError(f"{self.name}: {len(self.background)} background values for "
                             f"{self.channels} channels")

    def shape(self, size: tuple[int, int]) -> tuple[int, ...]:
        """The (H, W) or (H, W, C) shape of this kind's map of `size` (width, height)."""
        w, h = size
        return (h, w) if self.channels == 1 else (h, w, self.channels)

    @property
    def sample_key(self) -> str:
        """The key of the tile's sums this kind's samples are added into: its `sample`,
        or ``hit-attribute:<attribute>`` for a `HIT_ATTRIBUTE` kind."""
        if self.sample == HIT_ATTRIBUTE:
            return f"{HIT_ATTRIBUTE}:{self.attribute}"
        return self.sample

    @property
    def secondary(self) -> bool:
        """The kind's samples need secondary rays from the primary hit (secondary.py)."""
        return self.sample in SECONDARY

    @property
    def background_value(self) -> tuple[float, ...] | float:
        """The background as the map's arrays hold it: a tuple per texel, or a float for
        one channel."""
        return self.background[0] if self.channels == 1 else self.background
