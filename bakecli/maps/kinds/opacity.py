"""opacity.py: the opacity (coverage, mask) map: where the high-poly is.

Each texel holds the fraction of its rays that hit the high-poly: 1 where every sample's
ray found it, 0 where none did, the fraction in between along the high-poly's outline
(the samples are the bake's --samples supersamples). It is made from the texel's counts,
not from any hit's value, so it costs no shading. Padding fills the texels outside the
UV islands from every covered texel, misses included: a texel whose rays all missed is a
0 of the mask, not a hole to fill. One channel, linear, values in [0, 1] (codecs.UNIT):
EXR stores the fraction, PNG the codes fraction * (2^bits - 1).
"""

from ..codecs import UNIT
from ..kind import COUNTS, FINAL, FROM_COVERED, MapKind


def hit_fraction(hits, cast):
    """(n,) float32 hits / cast per texel (int arrays), 0 where no sample was cast."""
    import numpy as np  # on first use: the kinds load with settings.py

    out = np.zeros(len(hits), np.float32)
    np.divide(hits, cast, out=out, where=cast > 0, casting="unsafe")
    return out


KIND = MapKind(
    name="opacity", file_name="opacity", order=40,
    summary="the fraction of the texel's rays that hit the high-poly (1 = covered)",
    channels=1, codec=UNIT, background=(0.0,), sample=COUNTS, combine=FINAL,
    from_counts=hit_fraction, padding_from=FROM_COVERED, records=("reach",),
    units="fraction of the texel's rays that hit the high-poly")
