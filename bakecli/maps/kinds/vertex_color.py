"""vertex_color.py: the high-poly's vertex colours, interpolated at each hit.

Each sample takes the high-poly's vertex colour at its hit: the three corner colours of
the hit triangle weighted by Embree's barycentrics there (hitattrs.py), in linear light
(PLY and OBJ colours are read as sRGB-encoded, their convention, and decoded first;
glTF COLOR_0 is linear by its specification); a texel holds the mean of its samples.
Alpha is not baked. Stored as colour (codecs.COLOR): PNG sRGB codes, so a PLY's 8-bit
colour comes back as its own code where a texel sees one vertex's colour; EXR linear.
Background (0, 0, 0). A high-poly without vertex colours is refused by name.
"""

from ..codecs import COLOR
from ..kind import HIT_ATTRIBUTE, MEAN, CornerValues, MapKind
from .id import color_decode


def vertex_color_corner_values(high, settings) -> CornerValues:
    """The high-poly's vertex colours per face corner, linear RGB."""
    import numpy as np

    from ...errors import InputError
    from ..codecs import srgb_to_linear_of_colors

    if high.colors is None:
        raise InputError("high-poly has no vertex colours for the vertex-color map (PLY "
                         "red/green/blue, OBJ v x y z r g b, glTF COLOR_0)",
                         high.path or None)
    rgb = high.colors[:, :3]
    linear = (srgb_to_linear_of_colors(rgb) if high.color_space == "sRGB"
              else np.clip(rgb, 0, 1))
    values = np.take(linear.astype(np.float32), high.faces, axis=0)  # (F, 3, 3)
    records = {"source_colorspace": high.color_space, **color_decode(settings)}
    return CornerValues(values, records)


KIND = MapKind(
    name="vertex-color", file_name="vertex_color", order=120,
    summary="the high-poly's vertex colours at the hit (PLY, OBJ, glTF COLOR_0)",
    channels=3, codec=COLOR, background=(0.0, 0.0, 0.0), sample=HIT_ATTRIBUTE,
    combine=MEAN, corner_values=vertex_color_corner_values, attribute="vertex-color",
    records=("reach",), units="the high-poly's vertex colour",
    definition="mean over the texel's samples, in linear light, of the high-poly's vertex "
               "colour interpolated at each sample's hit with the hit triangle's "
               "barycentrics")
