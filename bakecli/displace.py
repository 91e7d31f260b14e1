"""displace.py: tessellate a low-poly and displace it by a height map along its normals.

The inverse of a height bake: a height map holds, per texel, the signed distance from the
low-poly surface to the high-poly along the (interpolated, normalised) ray normal. Moving
every vertex of a finely tessellated low-poly by that distance along that normal rebuilds
the high-poly surface, to within the map's resolution and the tessellation's.

Conventions: UV u right, v up, image row 0 = v = 1; texel (i, j) has its centre at
u = (j + 0.5) / W, v = 1 - (i + 0.5) / H. Heights are object units, positive outward.

Stages of `displace_mesh`:
1. ray normals of the low-poly (`normals.ray_normals`, the bake's ``--ray-normals``: pass
   the one the height map was baked with), so the displacement direction is the bake's
   ray direction;
2. subdivision, uniform (`subdivide`) or adaptive (`subdivide_to_edge`), interpolating
   positions, normals and UVs linearly (normals renormalised once at the end, which is
   exactly the bake's normalize(barycentric interpolation));
3. heights sampled bilinearly at each vertex's UV (`sample_bilinear`);
4. displacement, with split vertices at one position (UV seams, hard edges) moved by their
   averaged height along their averaged normal, so the surface stays watertight.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .errors import InputError
from .mesh.meshio import MeshArrays
from .normals import (
    normalize,
    smooth_normals,
    sum_by_key,
    vertex_normals,
    weld_positions,
)
from .normals import ray_normals as ray_normals_of
from .settings import RAY_NORMALS, BakeSettings

#: Refuse tessellations above this many triangles (about 1.5 GB of arrays).
MAX_FACES = 20_000_000
#: Adaptive subdivision stops after this many rounds of edge splits.
MAX_ROUNDS = 40


def subdivide(mesh: MeshArrays, level: int) -> MeshArrays:
    """Uniform midpoint subdivision: every triangle becomes 4**level triangles.

    Each level splits every edge at its midpoint (one new vertex per edge, shared by the
    faces on both sides, so a watertight mesh stays watertight) and every triangle
    (a, b, c) into (a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca), keeping its
    orientation. Positions, normals and UVs are interpolated linearly; normals are
    renormalised once at the end, so a vertex's normal is the normalised barycentric
    interpolation of the input normals (missing normals: angle-weighted smooth ones).
    Children of face f are faces f * 4**level ... (f + 1) * 4**level - 1.

    Parameters
    ----------
    mesh : MeshArrays, F faces (UVs optional).
    level : int >= 0.

    Returns
    -------
    MeshArrays with F * 4**level faces; `face_part` repeated to the children.
    """
    level = int(level)
    if level < 0:
        raise InputError(f"subdivision level {level} must be >= 0")
    if len(mesh.faces) * 4 ** level > MAX_FACES:
        raise InputError(f"level {level} would make {len(mesh.faces) * 4 ** level:,} "
                         f"triangles (limit {MAX_FACES:,}); use a lower level")
    state = _State.of(mesh)
    for _ in range(level):
        state.split(lambda lengths: np.ones(len(lengths), bool))
    return state.mesh(mesh)


def subdivide_to_edge(mesh: MeshArrays, max_edge: float) -> MeshArrays:
    """Adaptive subdivision: split edges until no edge is longer than `max_edge`.

    Each round marks every edge longer than `max_edge` (object units) and splits it at
    its midpoint; a triangle with 1, 2 or 3 marked edges becomes 2, 3 or 4 triangles
    (with 2, the quad left over is cut along its shorter diagonal). An edge is marked or
    not for both faces that share it, so there are no T-junctions and a watertight mesh
    stays watertight. Attributes are interpolated as in `subdivide`.
    """
    max_edge = float(max_edge)
    if not (max_edge > 0 and np.isfinite(max_edge)):
        raise InputError(f"--max-edge {max_edge} must be a positive length in object units")
    at_least = _max_edge_faces_lower_bound(mesh, max_edge)
    if at_least > MAX_FACES:
        raise InputError(f"--max-edge {max_edge:g} would make at least {at_least:,.0f} "
                         f"triangles (limit {MAX_FACES:,}); use a longer edge")
    state = _State.of(mesh)
    for _ in range(MAX_ROUNDS):
        if not state.split(lambda lengths: lengths > max_edge):
            break
        if len(state.faces) > MAX_FACES:
            raise InputError(f"--max-edge {max_edge:g} would make more than {MAX_FACES:,} "
                             "triangles; use a longer edge")
    return state.mesh(mesh)


def _max_edge_faces_lower_bound(mesh: MeshArrays, max_edge: float) -> float:
    """A lower bound of the triangles `subdivide_to_edge` makes, before it makes them: a
    face's longest edge (length L) ends in at least L / max_edge pieces, each the side of
    one of the face's triangles; an edge serves at most two faces, hence half the sum.
    Float, so that an absurd --max-edge (1e-9) gives a huge number, not an overflow."""
    tri = mesh.positions[mesh.faces]
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    return 0.5 * float(np.ceil(longest / max_edge).sum())


def sample_bilinear(image: np.ndarray, uv: np.ndarray, *, wrap: bool = True) -> np.ndarray:
    """Bilinear samples of `image` at texture coordinates `uv`, like a GPU sampler.

    Parameters
    ----------
    image : (H, W) or (H, W, C) array, row 0 = top (v = 1).
    uv : (n, 2) float, u right, v up; texel centres at ((j + .5) / W, 1 - (i + .5) / H).
    wrap : repeat addressing (u = 1.2 samples u = 0.2; the first and last texels blend
        across the border); False clamps to the edge texels.

    Returns
    -------
    (n,) or (n, C) float64. A UDIM set (`udim.TileImages`) is sampled in each UV's tile.
    """
    from .udim import TileImages

    if isinstance(image, TileImages):
        return image.sample(uv, sample_bilinear, wrap=wrap)
    img = np.asarray(image)
    rows, cols = img.shape[:2]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    # continuous texel coordinates: x = j at column j's centre, y = i at row i's centre
    x = uv[:, 0] * cols - 0.5
    y = (1.0 - uv[:, 1]) * rows - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    if wrap:
        j0, j1 = x0 % cols, (x0 + 1) % cols
        i0, i1 = y0 % rows, (y0 + 1) % rows
    else:
        j0, j1 = np.clip(x0, 0, cols - 1), np.clip(x0 + 1, 0, cols - 1)
        i0, i1 = np.clip(y0, 0, rows - 1), np.clip(y0 + 1, 0, rows - 1)
    if img.ndim == 3:
        fx = fx[:, None]
        fy = fy[:, None]
    top = img[i0, j0] * (1.0 - fx) + img[i0, j1] * fx
    bottom = img[i1, j0] * (1.0 - fx) + img[i1, j1] * fx
    return (top * (1.0 - fy) + bottom * fy).astype(np.float64)


def displace_mesh(
    low: MeshArrays,
    height: np.ndarray,
    *,
    level: int | None = None,
    max_edge: float | None = None,
    strength: float = 1.0,
    ray_normals: str = BakeSettings.ray_normals,
    wrap: bool = True,
) -> MeshArrays:
    """The low-poly tessellated and displaced by `height` along its normals.

    Parameters
    ----------
    low : MeshArrays with UVs (the ones the height map was baked for).
    height : (H, W) float, object units, positive outward; row 0 = top (v = 1); or a
        UDIM set of them (`udim.TileImages`), each UV reading its tile's.
    level : uniform subdivision level (4**level triangles per face), or
    max_edge : adaptive subdivision until every edge is at most this long (object units);
        exactly one of `level` and `max_edge`.
    strength : scale of the heights.
    ray_normals : the bake's `--ray-normals` choice (`normals.ray_normals`; default the
        bake's default, "mesh"). Missing normals are angle-weighted smooth normals, as in
        the bake.
    wrap : repeat (True) or clamp-to-edge (False) texture addressing.

    Returns
    -------
    MeshArrays: displaced positions, the same UVs and faces as the subdivided mesh, and
    angle-weighted smooth normals of the displaced surface (welded across split vertices).
    Every vertex at one position moves by the mean height sampled at that position's
    split vertices, along their mean normal, so seams and hard edges stay closed.
    """
    if (level is None) == (max_edge is None):
        raise InputError("give exactly one of a subdivision level and a maximum edge length")
    if low.uvs is None:
        raise InputError("low-poly has no UVs; displace needs the UVs the height map was "
                         "baked for (bake writes <low>_unwrapped.obj when it unwraps)",
                         low.path or None)
    from .udim import TileImages

    h = height if isinstance(height, TileImages) else np.asarray(height, dtype=np.float64)
    if not isinstance(h, TileImages) and h.ndim == 3:
        h = h[..., 0]
    if not isinstance(h, TileImages) and (h.ndim != 2 or h.size == 0):
        raise InputError(f"height map must be an (H, W) array, got shape {h.shape}")
    if ray_normals not in RAY_NORMALS:
        raise InputError(f"unknown ray normals {ray_normals!r}; choose one of "
                         f"{', '.join(RAY_NORMALS)}")
    n = ray_normals_of(low.positions, low.uvs,
                       vertex_normals(low.positions, low.faces, low.normals), ray_normals)
    base = MeshArrays(low.positions, low.faces, n, low.uvs, low.face_part,
                      list(low.part_names), low.path)
    fine = subdivide(base, level) if level is not None else subdivide_to_edge(base, max_edge)

    # weld split vertices: one height and one direction per distinct position
    key = weld_positions(fine.positions)
    groups = int(key.max()) + 1
    count = np.bincount(key, minlength=groups).astype(np.float64)
    sampled = sample_bilinear(h, fine.uvs, wrap=wrap) * float(strength)
    h_group = np.bincount(key, sampled, minlength=groups) / count
    n_sum = sum_by_key(key, fine.normals, groups)
    n_group = normalize(n_sum)
    # opposite normals at one point (a zero sum) keep each vertex's own direction
    direction = n_group[key]
    degenerate = np.linalg.norm(n_sum, axis=1)[key] < 1e-12
    direction[degenerate] = fine.normals[degenerate]
    positions = fine.positions + direction * h_group[key][:, None]
    normals = smooth_normals(positions, fine.faces, weld=True)
    return MeshArrays(positions, fine.faces, normals, fine.uvs, fine.face_part,
                      list(fine.part_names), "")


def surface_points(mesh: MeshArrays, count: int = 20_000, seed: int = 0) -> np.ndarray:
    """(n, 3) points spread uniformly by area over `mesh`, reproducibly (fixed `seed`).

    Faces are drawn with probability proportional to their area, and a point is drawn
    uniformly inside each (the square-root barycentric map).
    """
    tri = mesh.positions[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if not total > 0:
        return mesh.positions[np.unique(mesh.faces)][:count]
    rng = np.random.default_rng(seed)
    face = rng.choice(len(tri), size=int(count), p=area / total)
    r1 = np.sqrt(rng.random(int(count)))
    r2 = rng.random(int(count))
    a, b, c = tri[face, 0], tri[face, 1], tri[face, 2]
    return ((1 - r1)[:, None] * a + (r1 * (1 - r2))[:, None] * b + (r1 * r2)[:, None] * c)


def distance_to_mesh(points: np.ndarray, mesh: MeshArrays, chunk: int = 4096) -> np.ndarray:
    """(n,) exact distance from each point to the nearest point of `mesh`'s triangles.

    The nearest mesh vertex bounds each distance from above. Triangles are grouped by
    size (octaves of their bounding radius about the centroid), one KD-tree of centroids
    per group, largest group first: a triangle can only be closer than the current bound
    if its centroid lies within bound + radius, and every group tightens the bound for the
    next, so a few big triangles (a ground plane) do not make every small one a candidate.
    Each candidate's closest point is exact (trimesh.triangles.closest_point, "Real Time
    Collision Detection"). Needs no rtree (which trimesh.proximity does).
    """
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = mesh.positions[mesh.faces]
    centroid = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centroid[:, None, :], axis=2).max(axis=1)
    best = cKDTree(mesh.positions[np.unique(mesh.faces)]).query(pts)[0]
    octave = np.floor(np.log2(np.maximum(radius, 1e-300)))
    for oc in np.unique(octave)[::-1]:
        ids = np.flatnonzero(octave == oc)
        tree = cKDTree(centroid[ids])
        reach = radius[ids].max() + 1e-12
        for s in range(0, len(pts), chunk):
            p, bound = pts[s:s + chunk], best[s:s + chunk]
            cand = tree.query_ball_point(p, bound + reach)
            lens = np.fromiter((len(c) for c in cand), np.int64, len(cand))
            if not lens.any():
                continue
            pi = np.repeat(np.arange(len(p)), lens)
            fi = ids[np.fromiter((f for c in cand for f in c), np.int64, int(lens.sum()))]
            # drop candidates whose own bounding sphere is out of reach
            near = np.linalg.norm(p[pi] - centroid[fi], axis=1) <= bound[pi] + radius[fi] + 1e-12
            pi, fi = pi[near], fi[near]
            d = np.linalg.norm(closest_point(tri[fi], p[pi]) - p[pi], axis=1)
            np.minimum.at(bound, pi, d)  # a view into `best`
    return best


def compare_to(mesh: MeshArrays, high: MeshArrays, count: int = 20_000,
               seed: int = 0) -> dict[str, float]:
    """Distances from `mesh`'s surface to `high`: {"mean", "max", "rms", "points"}.

    One-sided: `count` area-uniform points of `mesh` (fixed `seed`, so the figure is
    reproducible) and the exact distance from each to the nearest point of `high`.
    """
    pts = surface_points(mesh, count, seed)
    d = distance_to_mesh(pts, high)
    return {"mean": float(d.mean()), "max": float(d.max()),
            "rms": float(np.sqrt(np.mean(d * d))), "points": len(pts)}


class _State:
    """A mesh being subdivided: per-vertex attributes in one float64 array.

    Columns: position (3), linearly interpolated normal (3, not renormalised until the
    end), UV (2, when present).
    """

    def __init__(self, attrs: np.ndarray, faces: np.ndarray, face_part: np.ndarray,
                 has_uv: bool) -> None:
        self.attrs, self.faces, self.face_part, self.has_uv = attrs, faces, face_part, has_uv

    @classmethod
    def of(cls, mesh: MeshArrays) -> _State:
        n = mesh.normals if mesh.normals is not None else smooth_normals(mesh.positions,
                                                                         mesh.faces)
        cols = [mesh.positions, n] + ([mesh.uvs] if mesh.uvs is not None else [])
        return cls(np.concatenate(cols, axis=1).astype(np.float64), mesh.faces.copy(),
                   mesh.face_part.copy(), mesh.uvs is not None)

    def mesh(self, like: MeshArrays) -> MeshArrays:
        a = self.attrs
        return MeshArrays(a[:, :3].copy(), self.faces, normalize(a[:, 3:6]),
                          a[:, 6:8].copy() if self.has_uv else None, self.face_part,
                          list(like.part_names), like.path)

    def split(self, mark: Callable[[np.ndarray], np.ndarray]) -> bool:
        """One round: split the edges `mark(lengths)` selects; False if none was."""
        faces, attrs = self.faces, self.attrs
        nv, nf = len(attrs), len(faces)
        # edge k of a face runs from corner k to corner k + 1; key it by its sorted ends
        a = faces
        b = np.roll(faces, -1, axis=1)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys, edge = np.unique((lo * nv + hi).ravel(), return_inverse=True)
        edge = edge.reshape(nf, 3)
        e0, e1 = keys // nv, keys % nv
        lengths = np.linalg.norm(attrs[e1, :3] - attrs[e0, :3], axis=1)
        marked = np.asarray(mark(lengths), bool)
        if not marked.any():
            return False
        # new vertex per marked edge, the mean of its ends (the same float for the two
        # faces of the edge, and for split copies of it at a seam: a + b == b + a)
        new_index = np.full(len(keys), -1, np.int64)
        new_index[marked] = nv + np.arange(int(marked.sum()))
        mids = 0.5 * (attrs[e0[marked]] + attrs[e1[marked]])
        self.attrs = np.concatenate([attrs, mids])
        mid = new_index[edge]  # (F, 3): midpoint of edge k, or -1
        count = (mid >= 0).sum(axis=1)

        children, parents = [faces[count == 0]], [np.flatnonzero(count == 0)]
        sel = np.flatnonzero(count == 3)
        if len(sel):
            v, m = faces[sel], mid[sel]
            kids = np.stack([
                np.stack([v[:, 0], m[:, 0], m[:, 2]], 1),
                np.stack([m[:, 0], v[:, 1], m[:, 1]], 1),
                np.stack([m[:, 2], m[:, 1], v[:, 2]], 1),
                np.stack([m[:, 0], m[:, 1], m[:, 2]], 1),
            ], axis=1)
            children.append(kids.reshape(-1, 3))
            parents.append(np.repeat(sel, 4))
        sel = np.flatnonzero(count == 1)
        if len(sel):
            # rotate the corners so the split edge is edge 0: (w0, w1) with midpoint n0
            r = np.argmax(mid[sel] >= 0, axis=1)
            w, n = _rotate(faces[sel], r), _rotate(mid[sel], r)
            kids = np.stack([np.stack([w[:, 0], n[:, 0], w[:, 2]], 1),
                             np.stack([n[:, 0], w[:, 1], w[:, 2]], 1)], axis=1)
            children.append(kids.reshape(-1, 3))
            parents.append(np.repeat(sel, 2))
        sel = np.flatnonzero(count == 2)
        if len(sel):
            # rotate so the unsplit edge is edge 2 (w2, w0): edges 0 and 1 are split
            r = (np.argmin(mid[sel] >= 0, axis=1) + 1) % 3
            w, n = _rotate(faces[sel], r), _rotate(mid[sel], r)
            pos = self.attrs[:, :3]
            # corner triangle (n0, w1, n1), then the quad (w0, n0, n1, w2) along the
            # shorter diagonal
            d_a = np.linalg.norm(pos[w[:, 0]] - pos[n[:, 1]], axis=1)
            d_b = np.linalg.norm(pos[n[:, 0]] - pos[w[:, 2]], axis=1)
            short_a = (d_a <= d_b)[:, None]
            t1 = np.where(short_a, np.stack([w[:, 0], n[:, 0], n[:, 1]], 1),
                          np.stack([w[:, 0], n[:, 0], w[:, 2]], 1))
            t2 = np.where(short_a, np.stack([w[:, 0], n[:, 1], w[:, 2]], 1),
                          np.stack([n[:, 0], n[:, 1], w[:, 2]], 1))
            kids = np.stack([np.stack([n[:, 0], w[:, 1], n[:, 1]], 1), t1, t2], axis=1)
            children.append(kids.reshape(-1, 3))
            parents.append(np.repeat(sel, 3))
        parent = np.concatenate(parents)
        order = np.argsort(parent, kind="stable")  # children stay next to their parent
        self.faces = np.concatenate(children)[order]
        self.face_part = self.face_part[parent[order]]
        return True


def _rotate(corners: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(n, 3) rows cyclically shifted left by r (n,): out[:, k] = corners[:, (k + r) % 3]."""
    idx = (np.arange(3)[None, :] + r[:, None]) % 3
    return np.take_along_axis(corners, idx, axis=1)
