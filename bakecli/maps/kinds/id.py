"""id.py: the id map: a colour per high-poly part, material or vertex colour.

Each high-poly face has an id colour (idcolors.py): by ``--id-from name`` its part's name
(mesh, object or scene node), by ``material`` its material's name, by ``vertex-color``
the colour most of its corners share. A colour derived from a name is the same in every
bake, file and machine (a hash of the name); the file records the name -> colour table
(``bakecli:id_table``, "#rrggbb" sRGB codes) and its source (``bakecli:id_from``). Each
sample takes the colour of the face its ray hit; a texel holds the mean of its samples
in linear light (texels along an id border blend, as an antialiased id map does).
Stored as colour (codecs.COLOR): PNG 8/16-bit sRGB codes, so an 8-bit PNG texel inside
a part holds exactly the table's code; EXR linear. Background (0, 0, 0): black, no id.
"""

from ..codecs import COLOR
from ..kind import HIT_ATTRIBUTE, MEAN, CornerValues, MapKind


def id_corner_values(high, settings) -> CornerValues:
    """Each face's id colour, linear RGB, on its three corners (a hit anywhere on the
    face interpolates that one colour), and the id table the file records."""
    import numpy as np

    from ...idcolors import id_colors
    from ..codecs import srgb_codes_to_linear

    ids = id_colors(high, settings.id_from)
    linear = srgb_codes_to_linear(ids.face_codes).astype(np.float32)
    values = np.ascontiguousarray(np.repeat(linear[:, None, :], 3, axis=1))
    records = {"id_from": settings.id_from, "id_table": ids.table, "id_count": ids.count,
               **color_decode(settings)}
    return CornerValues(values, records)


def color_decode(settings) -> dict:
    """The decode terms of a colour map written as `settings` write it: the stored
    value is the colour itself (scale 1, offset 0), sRGB-encoded in a PNG and linear in
    an EXR (``bakecli:colorspace``)."""
    from ...hitattrs import decode_records

    unit = ("sRGB-encoded RGB (IEC 61966-2-1)" if settings.format == "png"
            else "linear RGB")
    return decode_records([1.0] * 3, [0.0] * 3, unit)


KIND = MapKind(
    name="id", file_name="id", order=110,
    summary="a colour per high-poly part (--id-from name, material or vertex-color), the "
            "same for the same name in every bake; the table is in the file",
    channels=3, codec=COLOR, background=(0.0, 0.0, 0.0), sample=HIT_ATTRIBUTE,
    combine=MEAN, corner_values=id_corner_values, attribute="id", records=("reach",),
    units="colour of the hit face's id (bakecli:id_table)",
    definition="mean over the texel's samples, in linear light, of the id colour of the "
               "high-poly face each sample's ray hit")
