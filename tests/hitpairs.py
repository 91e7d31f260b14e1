"""hitpairs.py: low/high pairs built to stress which surface a bake's rays hit.

Part 1 of issue 12 (rays lost by packets): curved low-polys whose 4 x 4-texel blocks
hold rays pointing different ways (a torus, a saddle, a thin tube, bumpy and inside-out
spheres). Every builder returns (low, high) `MeshArrays`; low-polys carry parametric UVs
(seams where the parameter wraps) so no unwrap runs.
"""

from __future__ import annotations

import numpy as np

from bakecli.meshio import MeshArrays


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
