"""height.py: the height map: how far the high-poly lies above the low-poly.

Each sample's height is the signed distance along its ray from the low-poly surface to
the hit, object units, positive outward (the hit lies outside the low-poly); a texel
holds the mean of its samples. EXR stores object units; PNG stores (h - lo) / (hi - lo)
for a range recorded in the file (codecs.HEIGHTS). Background 0: on the low-poly.
"""

from ..codecs import HEIGHTS
from ..kind import HEIGHT, MEAN, MapKind

KIND = MapKind(
    name="height", file_name="height", order=30,
    summary="signed distance low -> high along the ray, object units, positive outward",
    channels=1, codec=HEIGHTS, background=(0.0,), sample=HEIGHT, combine=MEAN,
    units="object units, positive outward", default=True)
