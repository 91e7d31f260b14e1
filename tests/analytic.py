"""analytic.py: test cases whose true normals and heights are known in closed form.

- `heightfield_pair`: a unit quad low-poly (z = 0, uv = xy, normal +z) against a finely
  tessellated height field z = h(x, y) that extends past the quad, so every texel's
  vertical ray hits it at (u, v) exactly.
- `bumpy_sphere_pair`: a coarse icosphere low-poly (no UVs: bakecli unwraps it) against
  a fine sphere with radius 1 + a * g(d), g(d) = sin(k dx) sin(k dy) sin(k dz) over unit
  directions d; its normal is the normalised gradient of |p| - 1 - a g(p / |p|).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh

from bakecli.mesh.meshio import MeshArrays


def grid_mesh(n: int, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n x n vertex grid over [lo, hi]^2 in x, y: (x, y, faces) with CCW faces (+z up)."""
    x, y = np.meshgrid(np.linspace(lo, hi, n), np.linspace(lo, hi, n))
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return x.ravel(), y.ravel(), faces


def unit_quad() -> MeshArrays:
    """The low-poly quad [0, 1]^2 at z = 0, uv = (x, y), normal +z (two triangles)."""
    return MeshArrays(
        np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
        np.array([[0, 1, 2], [0, 2, 3]]),
        np.tile([0.0, 0.0, 1.0], (4, 1)),
        np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),
    )


def heightfield_pair(n: int = 401, amplitude: float = 0.02, waves: float = 2.0
                     ) -> tuple[MeshArrays, MeshArrays, Callable, Callable]:
    """(low, high, h(x, y), normal(x, y)) for h = A sin(k x) cos(k y), k = 2 pi waves.

    The high-poly carries the analytic normals at its vertices, as a modelling package
    would export them.
    """
    k = 2 * np.pi * waves

    def height(x, y):
        return amplitude * np.sin(k * x) * np.cos(k * y)

    def normal(x, y):
        hx = amplitude * k * np.cos(k * x) * np.cos(k * y)
        hy = -amplitude * k * np.sin(k * x) * np.sin(k * y)
        nrm = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
        return nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)

    x, y, faces = grid_mesh(n, -0.1, 1.1)
    high = MeshArrays(np.stack([x, y, height(x, y)], 1), faces, normal(x, y))
    return unit_quad(), high, height, normal


def bumpy_sphere_pair(amplitude: float = 0.03, k: float = 4.0, low_subdiv: int = 2,
                      high_subdiv: int = 6) -> tuple[MeshArrays, MeshArrays, Callable,
                                                     Callable]:
    """(low, high, radius(d), normal(p)) for the bumpy sphere r(d) = 1 + a g(d)."""

    def g(d):
        return np.sin(k * d[..., 0]) * np.sin(k * d[..., 1]) * np.sin(k * d[..., 2])

    def grad_g(d):
        s = np.sin(k * d)
        c = np.cos(k * d)
        return k * np.stack([c[..., 0] * s[..., 1] * s[..., 2], s[..., 0] * c[..., 1] * s[..., 2],
                             s[..., 0] * s[..., 1] * c[..., 2]], axis=-1)

    def radius(d):
        return 1.0 + amplitude * g(d)

    def normal(p):
        r = np.linalg.norm(p, axis=-1, keepdims=True)
        d = p / r
        gg = grad_g(d)
        tangential = gg - np.sum(gg * d, axis=-1, keepdims=True) * d
        grad = d - amplitude * tangential / r
        return grad / np.linalg.norm(grad, axis=-1, keepdims=True)

    sphere = trimesh.creation.icosphere(high_subdiv)
    d = np.asarray(sphere.vertices)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    p = d * radius(d)[:, None]
    high = MeshArrays(p, np.asarray(sphere.faces), normal(p))
    coarse = trimesh.creation.icosphere(low_subdiv)
    low = MeshArrays(np.asarray(coarse.vertices), np.asarray(coarse.faces))
    return low, high, radius, normal


def project_to_bumpy_sphere(origin: np.ndarray, direction: np.ndarray, t0: np.ndarray,
                            radius: Callable, iterations: int = 30) -> np.ndarray:
    """Distance t along each ray where |o + t d| = radius((o + t d) / |o + t d|), found by
    Newton steps with a numerical derivative from the starting guesses `t0`."""
    t = t0.astype(np.float64).copy()

    def f(t):
        p = origin + t[:, None] * direction
        r = np.linalg.norm(p, axis=1)
        return r - radius(p / r[:, None])

    for _ in range(iterations):
        fx = f(t)
        h = 1e-6
        df = (f(t + h) - fx) / h
        t = t - fx / np.where(np.abs(df) > 1e-12, df, 1e-12)
    return t


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors (..., 3) in degrees, stable near 0 (atan2 form)."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


#: The six faces of an axis-aligned box as (axis, sign, U, V) with U x V = outward normal,
#: so a (u, v) grid wound counter-clockwise in the (U, V) plane faces outward.
_BOX_FACES = (
    (0, 1, 1, 2), (0, -1, 2, 1), (1, 1, 2, 0), (1, -1, 0, 2), (2, 1, 0, 1), (2, -1, 1, 0),
)


def _box_face_points(axis: int, sign: int, ua: int, va: int, u: np.ndarray, v: np.ndarray,
                     half: float) -> np.ndarray:
    """Points sign * half * e_axis + u * e_ua + v * e_va, (..., 3)."""
    p = np.zeros(u.shape + (3,))
    p[..., axis] = sign * half
    p[..., ua] = u
    p[..., va] = v
    return p


def rounded_box_pair(half: float = 1.0, inset: float = 0.025, radius: float = 0.025,
                     arc_segments: int = 12, flat_segments: int = 16
                     ) -> tuple[MeshArrays, MeshArrays, Callable, Callable]:
    """(low, high, distance(p), normal(p)) for a hard-edged cube against a rounded box.

    low : the cube [-half, half]^3 as 24 vertices (4 per face, split normals = the face
        normals) and 12 triangles; each face is its own square UV island, 0.3 x 0.3 in a
        3 x 2 layout with gaps (columns at u = c/3 + 1/60, rows at v = 0.1 and 0.6, in
        the face order +x, -x, +y, -y, +z, -z).
    high : a box of half size b = half - inset whose edges and corners are rounded with
        `radius` r: every point p of a finely divided box [-b, b]^3 is moved to
        c + r * (p - c) / |p - c| with c = clamp(p, -b + r, b - r). The grid is denser
        where it bends (`arc_segments` equal angles per quarter arc) than on the flat
        parts (`flat_segments`). Its vertex normals are the analytic ones.
    distance(p) : (..., 3) -> (...) exact signed distance to the rounded box, positive
        outside.
    normal(p) : (..., 3) -> (..., 3) the rounded box's outward unit normal for a point on
        (or outside) its surface: normalize(p - clamp(p, -b + r, b - r)). It is constant
        along each normal line, so it is the normal at p's projection onto the surface.

    The low cube encloses the high-poly: with split face normals, rays near a hard edge
    (within `inset` of it) pass beside the high-poly, while rays along the averaged
    normals converge into the rounded edge.
    """
    b, r = half - inset, radius
    inner = b - r

    def clamp(p):
        return np.clip(p, -inner, inner)

    def normal(p):
        d = p - clamp(p)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def distance(p):
        q = np.abs(p) - inner
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        return outside + np.minimum(q.max(axis=-1), 0.0) - r

    # 1D coordinates over [-b, b]: equal arc angles in the bend, coarse on the flat part
    theta = np.linspace(0.0, np.pi / 4, arc_segments + 1)
    bend = inner + r * np.tan(theta)  # inner .. b: the grid point at angle theta on the arc
    coords = np.unique(np.concatenate([-bend, np.linspace(-inner, inner, flat_segments + 1),
                                       bend]))
    gu, gv = np.meshgrid(coords, coords, indexing="ij")
    n = len(coords)
    idx = np.arange(n * n).reshape(n, n)
    a, b1 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    grid_faces = np.concatenate([np.stack([a, b1, c], 1), np.stack([a, c, d], 1)])
    points, faces = [], []
    for k, (axis, sign, ua, va) in enumerate(_BOX_FACES):
        points.append(_box_face_points(axis, sign, ua, va, gu, gv, b).reshape(-1, 3))
        faces.append(grid_faces + k * n * n)
    p = np.concatenate(points)
    cp = clamp(p)
    high_pos = cp + r * normal(p)
    high = MeshArrays(high_pos, np.concatenate(faces), normal(high_pos))

    corner = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    pos, nrm, uvs, tris = [], [], [], []
    for k, (axis, sign, ua, va) in enumerate(_BOX_FACES):
        pos.append(_box_face_points(axis, sign, ua, va, corner[:, 0] * half,
                                    corner[:, 1] * half, half))
        nk = np.zeros(3)
        nk[axis] = sign
        nrm.append(np.tile(nk, (4, 1)))
        u0, v0 = (k % 3) / 3 + 1 / 60, 0.1 + 0.5 * (k // 3)
        uvs.append(np.stack([u0 + 0.15 * (corner[:, 0] + 1), v0 + 0.15 * (corner[:, 1] + 1)],
                            axis=1))
        tris.append(np.array([[0, 1, 2], [0, 2, 3]]) + 4 * k)
    low = MeshArrays(np.concatenate(pos), np.concatenate(tris), np.concatenate(nrm),
                     np.concatenate(uvs))
    return low, high, distance, normal


def box_net_uvs(positions: np.ndarray, normals: np.ndarray, margin: float = 0.02
                ) -> np.ndarray:
    """(V, 2) UVs of an axis-aligned box centred at 0 (vertices split per face, `normals`
    the face normals) as one cross-shaped net: the faces -y, +z, +y, -z in a strip around
    the x axis (u along x, v around), the two x caps hinged onto the +z face.

    Unfolding keeps every face's orientation, so the UVs run on across the strip's three
    inner edges and the two hinges and are split across the other seven hard edges; the
    net (2 hx + 4 hz by 4 hz + 4 hy) is scaled uniformly into [margin, 1 - margin].
    """
    hx, hy, hz = np.abs(positions).max(axis=0)
    x, y, z = positions.T
    axis = np.argmax(np.abs(normals), axis=1)
    side = normals[np.arange(len(normals)), axis] > 0
    face = axis * 2 + side  # 0: -x, 1: +x, 2: -y, 3: +y, 4: -z, 5: +z
    layout = {
        0: (z - hz, y + hy + 2 * hz), 1: (2 * hx + hz - z, y + hy + 2 * hz),
        2: (x + hx, z + hz), 5: (x + hx, y + hy + 2 * hz),
        3: (x + hx, 3 * hz + 2 * hy - z), 4: (x + hx, 4 * hz + 3 * hy - y),
    }
    uv = np.zeros((len(positions), 2))
    for key, (u, v) in layout.items():
        sel = face == key
        uv[sel, 0], uv[sel, 1] = u[sel] + 2 * hz, v[sel]
    extent = max(2 * hx + 4 * hz, 4 * hz + 4 * hy)
    return margin + (1 - 2 * margin) * uv / extent
