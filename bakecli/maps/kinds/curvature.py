"""curvature.py: the curvature map: the high-poly's signed mean curvature where each
texel's rays hit it.

H = (k1 + k2) / 2 of the high-poly's own surface, 1/object units, positive where it is
convex (1/r on a sphere of radius r), negative in cavities. It is estimated once per
vertex of the high-poly (the cotangent Laplacian over mixed Voronoi areas of the mesh
welded by position: bakecli/curvature.py) and each sample takes its hit triangle's three
values interpolated at Embree's (u, v) (hitattrs.py); a texel holds the mean of its
samples. Per vertex, not by rays: one compiled pass over the faces, no rays per sample,
and exact for the mesh the rays hit.

Stored linearly, one channel, 0.5 = flat, convex brighter: v = 0.5 + 0.5 H / R for the
range R (1/object units) chosen once over the whole high-poly (never per tile or per
UDIM): --curvature-range, else the curvature below which 99% of its curved surface area
lies, rounded up to 1, 1.25, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 times a power of ten
(`curvature.curvature_range`); with --curvature-radius the range and the map are of H
averaged over a ball of that radius (`curvature.smoothed`). EXR keeps v unclamped, PNG
its codes (clamped: |H| > R saturates). Background 0.5 (flat). The file records R
(``bakecli:curvature_range``), the radius (``bakecli:curvature_radius``, 0 for none) and
the decode terms (``value_scale`` 2 R, ``value_offset`` -R, ``value_unit``), so
H = v * 2R - R.
"""

from ..codecs import SCALED
from ..kind import HIT_ATTRIBUTE, MEAN, CornerValues, MapKind

UNIT = "1/object units: mean curvature (k1 + k2) / 2, positive where convex"


def corner_curvature(high, settings) -> CornerValues:
    """The high-poly's mean curvature at its face corners (its vertices' estimate), as
    stored values 0.5 + 0.5 H / R in float32, and what the file records (R, the decode
    terms, the estimator)."""
    import numpy as np  # on first use: the kinds load with settings.py

    from ...curvature import curvature_range, mean_curvature, smoothed
    from ...hitattrs import decode_records
    from ...settings import resolve_distance
    from .position import corner_bounds

    estimate = mean_curvature(high.positions, high.faces)
    lo, hi = corner_bounds(high.positions, high.faces)
    diagonal = float(np.linalg.norm(hi - lo))
    radius = (resolve_distance(settings.curvature_radius, diagonal, 0.0)
              if settings.curvature_radius is not None else 0.0)
    if radius > 0:
        estimate = smoothed(estimate, radius)
    r = settings.curvature_range
    if r is None:
        r = curvature_range(estimate, diagonal)
    stored = (0.5 + (0.5 / r) * estimate.vertex).astype(np.float32)
    values = np.take(stored, high.faces)[:, :, None]  # (F, 3, 1), gathered in float32
    return CornerValues(values, {
        **decode_records([2.0 * r], [-r], UNIT), "curvature_range": r,
        "curvature_radius": radius,
        "curvature_estimate": "per vertex: cotangent Laplacian over mixed Voronoi areas "
                              "(Meyer et al. 2003), mesh welded by position"
                              + (f"; area-weighted mean over a ball of radius {radius:.6g}"
                                 if radius > 0 else "")
                              + "; interpolated on the hit triangle"})


KIND = MapKind(
    name="curvature", file_name="curvature", order=85,
    summary="the high-poly's signed mean curvature (0.5 = flat, convex brighter, linear; "
            "the range over the whole asset, or --curvature-range)",
    channels=1, codec=SCALED, background=(0.5,), sample=HIT_ATTRIBUTE, combine=MEAN,
    records=("reach",),
    corner_values=corner_curvature, attribute="curvature",
    units="0.5 + 0.5 H / curvature_range, H the mean curvature in 1/object units",
    definition="mean over the texel's samples of the high-poly's mean curvature "
               "(k1 + k2) / 2 at the hit (its per-vertex estimate interpolated on the hit "
               "triangle), stored as 0.5 + 0.5 H / curvature_range")
