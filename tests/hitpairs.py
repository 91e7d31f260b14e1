"""hitpairs.py: low/high pairs built to stress which surface a bake's rays hit.

Part 1 of issue 12 (rays lost by packets): curved low-polys whose 4 x 4-texel blocks
hold rays pointing different ways (a torus, a saddle, a thin tube, bumpy and inside-out
spheres). Every builder returns (low, high) `MeshArrays`; low-polys carry parametric UVs
(seams where the parameter wraps) so no unwrap runs.
"""

from __future__ import annotations

import numpy as np

from bakecli.mesh.meshio import MeshArrays


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Triangles of an (nu + 1) x (nv + 1) vertex grid indexed [i * (nv + 1) + j],
    counter-clockwise in (i, j)."""
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def _param_grid(nu: int, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, t, uv): grid parameters in [0, 1]^2 and UVs inset to [0.01, 0.99]."""
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    uv = np.stack([s.ravel(), t.ravel()], 1) * 0.98 + 0.01
    return s, t, uv


def torus(nu: int, nv: int, major: float = 1.0, minor: float = 0.35, ripple: float = 0.0,
          waves: int = 0) -> MeshArrays:
    """A torus around z, tube radius minor + ripple sin(waves a) sin(waves b) at the
    angles a (around z) and b (around the tube); outward winding. Without ripple it
    carries its exact normals (smooth, split at the UV seams)."""
    s, t, uv = _param_grid(nu, nv)
    a, b = 2 * np.pi * s, 2 * np.pi * t
    r = minor + ripple * np.sin(waves * a) * np.sin(waves * b)
    p = np.stack([(major + r * np.cos(b)) * np.cos(a), (major + r * np.cos(b)) * np.sin(a),
                  r * np.sin(b)], -1).reshape(-1, 3)
    n = np.stack([np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)], -1).reshape(-1, 3)
    return MeshArrays(p, grid_faces(nu, nv), None if ripple else n, uv)


def saddle(n: int, height: float = 0.8, ripple: float = 0.0, waves: float = 0.0
           ) -> MeshArrays:
    """z = height (x^2 - y^2) + ripple sin(waves x) sin(waves y) over [-1, 1]^2, +z up,
    uv = (x, y) mapped to the unit square."""
    s, t, uv = _param_grid(n - 1, n - 1)
    x, y = 2 * s - 1, 2 * t - 1
    z = height * (x * x - y * y) + ripple * np.sin(waves * x) * np.sin(waves * y)
    return MeshArrays(np.stack([x, y, z], -1).reshape(-1, 3), grid_faces(n - 1, n - 1), None,
                      uv)


def tube(nu: int, nv: int, radius: float = 0.06, length: float = 2.0, ripple: float = 0.0,
         waves: int = 0) -> MeshArrays:
    """An open tube along x (angle around it by u, position along it by v), outward."""
    s, t, uv = _param_grid(nu, nv)
    a = 2 * np.pi * s
    r = radius + ripple * np.sin(waves * a) * np.sin(waves * np.pi * t)
    p = np.stack([length * (t - 0.5), r * np.cos(a), r * np.sin(a)], -1).reshape(-1, 3)
    return MeshArrays(p, grid_faces(nu, nv), None, uv)


def sphere(nu: int, nv: int, radius: float = 1.0, amplitude: float = 0.0, k: float = 0.0,
           seed: int = 0, inside_out: bool = False) -> MeshArrays:
    """A latitude-longitude sphere, radius (1 + amplitude g(d)) with g a product of
    sines of the unit direction d at random phases (`seed`); outward winding unless
    `inside_out` (the winding some exporters produce). The poles' triangles have zero
    area."""
    s, t, uv = _param_grid(nu, nv)
    a, b = 2 * np.pi * s, np.pi * t
    d = np.stack([np.sin(b) * np.cos(a), np.sin(b) * np.sin(a), -np.cos(b)], -1).reshape(-1, 3)
    phase = np.random.default_rng(seed).uniform(0, 2 * np.pi, 3)
    g = np.prod(np.sin(k * d + phase), axis=1)
    faces = grid_faces(nu, nv)
    if inside_out:
        faces = faces[:, ::-1]
    return MeshArrays(d * (radius * (1 + amplitude * g))[:, None], faces, None, uv)


def mixed_direction_pairs() -> dict[str, tuple[MeshArrays, MeshArrays]]:
    """The part-1 pairs: name -> (low, high). The torus is the issue's (a 192-triangle
    torus over a rippled one), at a quarter of its high-poly triangles."""
    return {
        "torus": (torus(12, 8), torus(256, 128, ripple=0.01, waves=24)),
        "saddle": (saddle(5), saddle(200, ripple=0.01, waves=40)),
        "thin_tube": (tube(16, 4), tube(128, 64, ripple=0.005, waves=6)),
        "bumpy_sphere": (sphere(16, 8), sphere(256, 128, amplitude=0.04, k=7.0, seed=1)),
        "bumpy_sphere_2": (sphere(12, 6), sphere(192, 96, amplitude=0.08, k=4.0, seed=2)),
        "inside_out_sphere": (sphere(16, 8), sphere(256, 128, amplitude=0.03, k=5.0, seed=3,
                                                    inside_out=True)),
    }


# Part 2 of issue 12: rays that start inside the high-poly. Each pair reproduces one
# mechanism the issue measured on real scans; the low-poly is a coarse copy of the
# high-poly's shells (UVs packed side by side), never more than ~0.6% of the bounding-box
# diagonal from it, so the default 2% reach is several times the largest real gap.


def pack_uvs(meshes: list[MeshArrays]) -> MeshArrays:
    """One mesh of several, each one's UVs scaled into its own column of the unit
    square (the columns' order is the list's)."""
    k = len(meshes)
    positions, faces, uvs, offset = [], [], [], 0
    for i, m in enumerate(meshes):
        positions.append(m.positions)
        faces.append(m.faces + offset)
        uv = m.uvs.copy()
        uv[:, 0] = (i + 0.02 + 0.96 * uv[:, 0]) / k
        uvs.append(uv)
        offset += len(m.positions)
    return MeshArrays(np.concatenate(positions), np.concatenate(faces), None,
                      np.concatenate(uvs))


def _moved(m: MeshArrays, scale=(1.0, 1.0, 1.0), shift=(0.0, 0.0, 0.0)) -> MeshArrays:
    """m with positions scaled per axis and then shifted (winding kept: scales > 0)."""
    return MeshArrays(m.positions * np.asarray(scale) + np.asarray(shift), m.faces, None,
                      m.uvs)


def touching_feet(overlap: float = 0.1) -> tuple[MeshArrays, MeshArrays]:
    """Two unit spheres pressed together, `overlap` deep (feet standing on each other):
    near the contact a ray starts inside the other sphere."""
    c = 1.0 - overlap / 2
    low = pack_uvs([_moved(sphere(48, 24), shift=(-c, 0, 0)),
                    _moved(sphere(48, 24), shift=(c, 0, 0))])
    high = pack_uvs([_moved(sphere(256, 128, amplitude=0.004, k=9.0, seed=4), shift=(-c, 0, 0)),
                     _moved(sphere(256, 128, amplitude=0.004, k=9.0, seed=5), shift=(c, 0, 0))])
    return low, high


def closed_mouth(gap_fraction: float = 0.005) -> tuple[MeshArrays, MeshArrays]:
    """Two lips, flat ellipsoids (semi-axes 1, 1, 0.3) one above the other, their
    closest points `gap_fraction` of the bounding-box diagonal apart: a ray from one lip
    starts inside the other."""
    c = 0.3
    diag = np.sqrt(2.0 ** 2 + 2.0 ** 2 + (4 * c) ** 2)
    gap = gap_fraction * diag
    z = c + gap / 2
    lips = []
    for res, amp, seed in ((None, 0.0, 0), ((256, 128), 0.01, 6)):
        pair = []
        for sign in (-1, 1):
            s = sphere(48, 24) if res is None else sphere(*res, amplitude=amp, k=8.0,
                                                          seed=seed + (sign > 0))
            pair.append(_moved(s, scale=(1, 1, c), shift=(0, 0, sign * z)))
        lips.append(pack_uvs(pair))
    return lips[0], lips[1]


def belt_and_shells() -> tuple[MeshArrays, MeshArrays]:
    """A body (a unit sphere) with a belt around its waist, a separate closed shell (a
    torus of major radius 1.06 and tube radius 0.05, its inner wall 0.01 off the body),
    and inside the belt twelve rivets (spheres of radius 0.02 on its axis circle):
    overlapping shells, as characters are modelled. The low-poly holds the body and the
    belt; a ray from the body under the belt starts inside the belt (and under a rivet
    inside the rivet too) and meets their inner walls from behind first."""
    low = pack_uvs([sphere(48, 24), torus(96, 12, major=1.06, minor=0.05)])
    rivets = [_moved(sphere(16, 8, radius=0.02), shift=(1.06 * np.cos(a), 1.06 * np.sin(a), 0))
              for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    high = pack_uvs([sphere(256, 128, amplitude=0.004, k=9.0, seed=8),
                     torus(512, 64, major=1.06, minor=0.05, ripple=0.002, waves=24), *rivets])
    return low, high


def inside_out(mesh: MeshArrays) -> MeshArrays:
    """`mesh` with every face's winding reversed (an inside-out export)."""
    return MeshArrays(mesh.positions, np.ascontiguousarray(mesh.faces[:, ::-1]),
                      mesh.normals, mesh.uvs)


def inward_fraction(result) -> float:
    """Fraction of the texels a ray hit whose tangent-space normal points into the
    surface (z < 0): on a closed high-poly seen from outside, a back face was baked."""
    return float(np.mean(result.maps["normal-tangent"][result.hit][:, 2] < 0))


def largest_gap(low: MeshArrays, high: MeshArrays, n: int = 20000, k: int = 16,
                seed: int = 0) -> float:
    """The largest distance from the low-poly surface to the high-poly, from above: over
    n points on the low-poly (area-uniform, fixed seed), the distance to the nearest of
    the k high-poly triangles whose centroids are nearest (at least the true distance)."""
    import trimesh
    from scipy.spatial import cKDTree

    tri = low.positions[low.faces]
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    f = rng.choice(len(tri), n, p=area / area.sum())
    a, b = rng.random((2, n))
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    p = tri[f, 0] + a[:, None] * (tri[f, 1] - tri[f, 0]) + b[:, None] * (tri[f, 2] - tri[f, 0])
    high_tris = high.positions[high.faces]
    _, idx = cKDTree(high_tris.mean(axis=1)).query(p, k=k)
    closest = trimesh.triangles.closest_point(high_tris[idx.ravel()], np.repeat(p, k, axis=0))
    dist = np.linalg.norm(closest - np.repeat(p, k, axis=0), axis=1).reshape(n, k).min(axis=1)
    return float(dist.max())


def far_fraction(result, gap: float) -> float:
    """Fraction of the texels a ray hit whose height (object units) is beyond `gap`, the
    largest real distance between the meshes: a surface other than the right one."""
    return float(np.mean(np.abs(result.maps["height"][result.hit]) > gap))
