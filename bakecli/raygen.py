"""raygen.py: one ray per covered sample, from outside the low-poly inward.

Without a cage a ray starts at ``P + front * n`` (P the sample's point on the low-poly,
n its interpolated, renormalised ray normal: by default the low-poly's own shading normal,
see `normals.ray_normals`), points along ``-n`` and reaches ``front + rear``: the automatic
cage is the low-poly pushed out by `front` along the ray normals. With a cage it starts at the
cage point C, points at P and reaches ``|P - C| + rear``. `surface_t` is the distance
along the ray at which it crosses the low-poly: height = surface_t - t_hit.

Origins are written relative to `center` (the high-poly scene's shift, see raycast.py),
in float32, ready for Embree. `ray_reach` resolves --front and --rear to object units.
"""

from __future__ import annotations

import math

import numpy as np

from ._numba import device, njit
from .barycentric import lerp3, unit3
from .settings import Distance, resolve_distance

#: Default ray distances as a fraction of the low-poly's bounding-box diagonal.
DEFAULT_FRONT_FRACTION = 0.02
DEFAULT_REAR_FRACTION = 0.02


def ray_reach(positions: np.ndarray, front: Distance, rear: Distance
              ) -> tuple[float, float, float]:
    """(front, rear, diagonal) in object units: --front and --rear (object units, or a
    percentage of the diagonal; None = the DEFAULT_*_FRACTION of it) for a low-poly with
    (V, 3) `positions`, whose bounding-box diagonal is `diagonal`."""
    diag = float(np.linalg.norm(np.ptp(positions, axis=0)))
    return (resolve_distance(front, diag, DEFAULT_FRONT_FRACTION),
            resolve_distance(rear, diag, DEFAULT_REAR_FRACTION), diag)


def make_rays(face: np.ndarray, bary: np.ndarray, position: np.ndarray,
              ray_normal: np.ndarray, cage: np.ndarray | None, front: float, rear: float,
              center: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rays for samples (face (n,), bary (n, 2)) of per-corner arrays (F, 3, 3) float32.

    Returns origins (n, 3) float32 (minus `center`), dirs (n, 3) float32 unit, tmax (n,)
    float32 and surface_t (n,) float32, all object units.
    """
    n = len(face)
    origins = np.empty((n, 3), np.float32)
    dirs = np.empty((n, 3), np.float32)
    tmax = np.empty(n, np.float32)
    surface_t = np.empty(n, np.float32)
    has_cage = cage is not None
    _ray_kernel(face, bary, position, ray_normal, cage if has_cage else position, has_cage,
                float(front), float(rear), np.asarray(center, np.float64), origins, dirs,
                tmax, surface_t)
    return origins, dirs, tmax, surface_t


@njit(cache=True, nogil=True)
def _ray_kernel(face, bary, position, ray_normal, cage, has_cage, front, rear, center,
                origins, dirs, tmax, surface_t):  # pragma: no cover
    for i in range(face.shape[0]):
        (origins[i, 0], origins[i, 1], origins[i, 2], dirs[i, 0], dirs[i, 1], dirs[i, 2],
         tmax[i], surface_t[i]) = sample_ray(
            face[i], bary[i, 0], bary[i, 1], position, ray_normal, cage, has_cage, front,
            rear, center)


@device
def sample_ray(f, b1, b2, position, ray_normal, cage, has_cage, front, rear,
               center):  # pragma: no cover
    """The ray of one sample (face f, barycentrics b1, b2): origin minus `center`,
    unit direction, tmax and surface_t (see the module docstring), as 8 floats.

    Without a cage, `cage` is a stand-in (e.g. `position`): it is read either way, since
    an array read inside a branch makes numba reference-count the arrays of this inlined
    function on every call (see shading.sample_frame)."""
    b0 = 1.0 - b1 - b2
    # the sample's point P and unit ray normal n on the low-poly, and the cage point C
    p0, p1, p2 = lerp3(position, f, b0, b1, b2)
    m0, m1, m2 = unit3(lerp3(ray_normal, f, b0, b1, b2))
    q0, q1, q2 = lerp3(cage, f, b0, b1, b2)
    c0, c1, c2 = center[0], center[1], center[2]
    d0, d1, d2 = p0 - q0, p1 - q1, p2 - q2
    dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if has_cage and dist > 1e-12:
        # from the cage point through the low-poly point
        return (q0 - c0, q1 - c1, q2 - c2, d0 / dist, d1 / dist, d2 / dist, dist + rear,
                dist)
    return (p0 + front * m0 - c0, p1 + front * m1 - c1, p2 + front * m2 - c2, -m0, -m1,
            -m2, front + rear, front)
