"""Regenerate the sample low/high mesh pairs that ``make demo`` bakes.

Run from the repository root::

    .venv/bin/python sample_assets/make_samples.py            # all pairs
    .venv/bin/python sample_assets/make_samples.py crate drum # some pairs

Every pair is written as ``<name>_low.obj`` (the low-poly the maps are baked onto) and
``<name>_high.ply`` (binary little-endian, float32, smooth vertex normals, no UVs).
The script is deterministic: the geometry is analytic or comes from fixed inputs, the
only random numbers use fixed seeds, and the files are written in a fixed order.

Pairs
-----
crate  hard-surface box 2 x 1.2 x 1.2; low: 12 triangles, 24 split vertices, per-face
       normals, one UV island per face. high: edges rounded (radius 0.06), panel grooves,
       hex bolts, an embossed name plate and a recessed handle slot on the ends.
spot   Keenan Crane's Spot cow (CC0). high: two Loop subdivisions plus a faint analytic
       "hide" bump. low: quadric decimation of the original to 1,200 triangles, smooth
       normals, no UVs (bakecli unwraps it with xatlas).
drum   steel drum, radius 0.45, height 1.1; low: 24-sided cylinder with smooth sides,
       hard cap edges and UVs. high: rounded rims, rolling hoops, lid rings, a bung boss
       and a vertical weld seam.
column fluted column, radius 0.3, height 1.6, laid out over three UDIM tiles (bake it
       with --udim): low: 24-sided cylinder, smooth side, hard cap edges; the side's
       front half (theta in [0, pi]) in tile 1001, its back half in 1002, both caps in
       1003. high: rounded rims, 16 flutes, a band near each end, a ring groove on each
       cap.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fast_simplification
import numpy as np
import trimesh
from scipy.spatial import cKDTree

HERE = Path(__file__).resolve().parent
DEFAULT_SPOT = HERE / "source" / "spot.obj"
SEED = 20240607
PAIRS = ("crate", "spot", "drum", "column")

# --------------------------------------------------------------------------------------
# crate geometry constants (object units)
# --------------------------------------------------------------------------------------
CRATE_HALF = np.array([1.0, 0.6, 0.6])
CRATE_BEVEL = 0.06
#: Per face: outward normal, u axis, v axis (u x v = normal, Z is up).
CRATE_FACES = (
    ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    ((-1, 0, 0), (0, -1, 0), (0, 0, 1)),
    ((0, 1, 0), (-1, 0, 0), (0, 0, 1)),
    ((0, -1, 0), (1, 0, 0), (0, 0, 1)),
    ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    ((0, 0, -1), (1, 0, 0), (0, -1, 0)),
)
GROOVE_DEPTH, GROOVE_CORE, GROOVE_SOFT = 0.016, 0.006, 0.012
LONG_FRAME = (0.85, 0.45)  # half-size of the groove rectangle on the 2 x 1.2 faces
LONG_BOLTS_U = (-0.78, -0.07, 0.07, 0.78)
LONG_BOLTS_V = (-0.38, 0.38)
BOLT_RADIUS, BOLT_HEX, BOLT_WASHER_H, BOLT_HEAD_H = 0.028, 0.018, 0.005, 0.014
END_FRAME = (0.45, 0.45)  # half-size of the groove square on the 1.2 x 1.2 end faces
END_BOLTS = (-0.38, 0.38)
PLATE = (0.0, -0.14, 0.26, 0.13, 0.015, 0.010)  # centre u, v, half u, v, corner, height
PLATE_WALL = 0.006
HANDLE = (0.0, 0.26, 0.2, 0.05, 0.05, 0.03)  # centre u, v, half u, v, corner, depth
HANDLE_WALL = 0.012
UV_GAP = 0.03

# --------------------------------------------------------------------------------------
# drum geometry constants
# --------------------------------------------------------------------------------------
DRUM_RADIUS, DRUM_HALF_HEIGHT, DRUM_BEVEL, DRUM_SIDES = 0.45, 0.55, 0.04, 24
DRUM_HOOPS = (-0.2, 0.2)
DRUM_SEAM_ANGLE = np.pi


# ======================================================================================
# small helpers
# ======================================================================================
def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at `edge0` to 1 at `edge1` (either order), clamped."""
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def graded_coords(lo: float, hi: float, base: float, refine) -> np.ndarray:
    """Increasing 1-D samples on [lo, hi], spacing `base`, finer where asked.

    `refine` is a list of (centre, half_width, spacing); inside each window the spacing
    drops to `spacing`, blending back over a few fine steps so quads change size gradually.
    """
    t = np.linspace(lo, hi, 40001)
    density = np.full_like(t, 1.0 / base)
    for centre, half, spacing in refine:
        d = np.abs(t - centre) - half
        inside = 1.0 - smoothstep(0.0, 3.0 * spacing, d)
        density = np.maximum(density, 1.0 / base + inside * (1.0 / spacing - 1.0 / base))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(t))])
    n = max(int(round(cum[-1])), 2)
    coords = np.interp(np.linspace(0.0, cum[-1], n + 1), cum, t)
    coords[0], coords[-1] = lo, hi
    return coords


def grid_faces(nu: int, nv: int, offset: int = 0) -> np.ndarray:
    """Triangles (CCW in u, v) of an `nu` x `nv` vertex grid stored row-major in u."""
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel() + offset
    b, c, d = a + nv, a + nv + 1, a + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def sdf_round_rect(u, v, centre_u, centre_v, half_u, half_v, corner):
    """Signed distance to a rounded rectangle (negative inside)."""
    qu = np.abs(u - centre_u) - half_u + corner
    qv = np.abs(v - centre_v) - half_v + corner
    outside = np.hypot(np.maximum(qu, 0.0), np.maximum(qv, 0.0))
    return outside + np.minimum(np.maximum(qu, qv), 0.0) - corner


def sdf_hexagon(u, v, inradius):
    """Signed distance to a regular hexagon with the given inradius (flat top/bottom)."""
    kx, ky, kz = -0.8660254037844386, 0.5, 0.5773502691896258
    pu, pv = np.abs(u), np.abs(v)
    dot = np.minimum(kx * pu + ky * pv, 0.0)
    pu, pv = pu - 2.0 * dot * kx, pv - 2.0 * dot * ky
    pu = pu - np.clip(pu, -kz * inradius, kz * inradius)
    pv = pv - inradius
    return np.hypot(pu, pv) * np.sign(pv)


def groove(dist: np.ndarray) -> np.ndarray:
    """Height of a rounded V groove as a function of distance from its centre line."""
    return -GROOVE_DEPTH * (1.0 - smoothstep(GROOVE_CORE, GROOVE_CORE + GROOVE_SOFT, dist))


def hex_bolt(u, v, centres_u, centres_v) -> np.ndarray:
    """Height field of hex bolts (washer + hex head) at every (centre_u, centre_v)."""
    height = np.zeros_like(u)
    for cu in centres_u:
        for cv in centres_v:
            du, dv = u - cu, v - cv
            washer = BOLT_WASHER_H * (1.0 - smoothstep(BOLT_RADIUS - 0.004, BOLT_RADIUS,
                                                       np.hypot(du, dv)))
            head = BOLT_HEAD_H * (1.0 - smoothstep(-0.003, 0.0015, sdf_hexagon(du, dv, BOLT_HEX)))
            height = np.maximum(height, np.maximum(washer, head))
    return height


# ======================================================================================
# crate
# ======================================================================================
def crate_long_face_detail(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Displacement of a 2 x 1.2 face: grooved frame split in two panels, 8 hex bolts."""
    frame = np.abs(sdf_round_rect(u, v, 0.0, 0.0, *LONG_FRAME, 0.0))
    divider = np.hypot(u, np.maximum(np.abs(v) - LONG_FRAME[1], 0.0))
    return groove(np.minimum(frame, divider)) + hex_bolt(u, v, LONG_BOLTS_U, LONG_BOLTS_V)


def crate_end_face_detail(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Displacement of a 1.2 x 1.2 end: groove frame, bolts, name plate, handle slot."""
    height = groove(np.abs(sdf_round_rect(u, v, 0.0, 0.0, *END_FRAME, 0.0)))
    height += hex_bolt(u, v, END_BOLTS, END_BOLTS)
    pu, pv, phu, phv, pcorner, pheight = PLATE
    plate = sdf_round_rect(u, v, pu, pv, phu, phv, pcorner)
    height += pheight * (1.0 - smoothstep(-PLATE_WALL, 0.0, plate))
    hu, hv, hhu, hhv, hcorner, hdepth = HANDLE
    handle = sdf_round_rect(u, v, hu, hv, hhu, hhv, hcorner)
    height -= hdepth * (1.0 - smoothstep(-HANDLE_WALL, 0.0, handle))
    return height


def crate_axis_coords() -> list[np.ndarray]:
    """Graded sample coordinates along x, y, z: fine at bevels, grooves, bolts, plate."""
    base, edge, fine, bolt = 0.04, 0.009, 0.009, 0.007
    half = CRATE_HALF
    bevel = [(s * (h - CRATE_BEVEL / 2), CRATE_BEVEL / 2, edge) for h in half for s in (-1, 1)]
    groove_w = GROOVE_CORE + GROOVE_SOFT + 0.002
    bolt_w = BOLT_RADIUS + 0.002
    x_ref = [(c, groove_w, fine) for c in (-LONG_FRAME[0], 0.0, LONG_FRAME[0])]
    x_ref += [(c, bolt_w, bolt) for c in LONG_BOLTS_U]
    shared = [(c, groove_w, fine) for c in (-LONG_FRAME[1], LONG_FRAME[1])]
    shared += [(c, bolt_w, bolt) for c in LONG_BOLTS_V]
    pu, pv, phu, phv, pcorner, _ = PLATE
    hu, hv, hhu, hhv, hcorner, _ = HANDLE
    # windows over the plate's rim and rounded corners, and the handle's walls and ends
    y_ref = shared + [(s * (phu - pcorner / 2), pcorner / 2 + 0.002, fine) for s in (-1, 1)]
    y_ref += [(s * (hhu - hcorner / 2), hcorner / 2 + 0.002, fine) for s in (-1, 1)]
    z_ref = shared + [(pv + s * (phv - pcorner / 2), pcorner / 2 + 0.002, fine) for s in (-1, 1)]
    z_ref += [(hv + s * (hhv - HANDLE_WALL / 2), HANDLE_WALL / 2 + 0.004, fine)
              for s in (-1, 1)]
    return [
        graded_coords(-half[0], half[0], base, bevel[0:2] + x_ref),
        graded_coords(-half[1], half[1], base, bevel[2:4] + y_ref),
        graded_coords(-half[2], half[2], base, bevel[4:6] + z_ref),
    ]


def round_box(points: np.ndarray, half: np.ndarray, radius: float):
    """Map points on a box surface onto the box with edges rounded by `radius`.

    Returns (positions, unit normals): clamp to the inner box, then push out by `radius`.
    """
    core = np.clip(points, -half + radius, half - radius)
    offset = points - core
    normal = offset / np.linalg.norm(offset, axis=1, keepdims=True)
    return core + radius * normal, normal


def crate_high() -> trimesh.Trimesh:
    """Finely tessellated rounded, grooved, bolted crate (closed, outward, smooth)."""
    coords = crate_axis_coords()
    box_pts, heights, faces, offset = [], [], [], 0
    for normal, u_axis, v_axis in CRATE_FACES:
        n, ua, va = (np.array(a, dtype=float) for a in (normal, u_axis, v_axis))
        k, iu, iv = (int(np.argmax(np.abs(a))) for a in (n, ua, va))
        us = np.sort(ua[iu] * coords[iu])
        vs = np.sort(va[iv] * coords[iv])
        uu, vv = np.meshgrid(us, vs, indexing="ij")
        uu, vv = uu.ravel(), vv.ravel()
        pts = n * CRATE_HALF[k] + uu[:, None] * ua + vv[:, None] * va + 0.0  # no -0.0
        detail = crate_end_face_detail if k == 0 else crate_long_face_detail
        h = detail(uu, vv)
        rim = (np.abs(uu) >= CRATE_HALF[iu] - CRATE_BEVEL) | (
            np.abs(vv) >= CRATE_HALF[iv] - CRATE_BEVEL
        )
        assert not np.any(h[rim]), "crate detail must vanish on the rounded edges"
        box_pts.append(pts)
        heights.append(h)
        faces.append(grid_faces(len(us), len(vs), offset))
        offset += len(pts)
    box_pts, heights, faces = np.concatenate(box_pts), np.concatenate(heights), np.concatenate(
        faces
    )
    # merge the coincident grid points along box edges (exact floats by construction)
    unique, first, inverse = np.unique(box_pts, axis=0, return_index=True, return_inverse=True)
    faces = inverse.ravel()[faces]
    positions, normals = round_box(unique, CRATE_HALF, CRATE_BEVEL)
    positions += normals * heights[first][:, None]
    return trimesh.Trimesh(positions, faces, process=False)


def uv_layout_crate() -> dict[int, tuple[float, float, float]]:
    """UV island origin (u0, v0) and uniform scale per crate face index.

    Texel density is uniform: the four 2 x 1.2 faces in a 2 x 2 block on top, the two
    1.2 x 1.2 ends below them, with `UV_GAP` between islands and around the border.
    """
    scale = (1.0 - 3 * UV_GAP) / (2 * 2 * CRATE_HALF[0])
    long_w, long_h = 2 * CRATE_HALF[0] * scale, 2 * CRATE_HALF[2] * scale
    end_w = 2 * CRATE_HALF[1] * scale
    top = 1.0 - UV_GAP - long_h
    row2 = top - UV_GAP - long_h
    row3 = row2 - UV_GAP - end_w
    assert row3 >= UV_GAP, "crate UV layout does not fit"
    col2 = 2 * UV_GAP + long_w
    return {
        2: (UV_GAP, top, scale), 3: (col2, top, scale),
        4: (UV_GAP, row2, scale), 5: (col2, row2, scale),
        0: (UV_GAP, row3, scale), 1: (2 * UV_GAP + end_w, row3, scale),
    }


def crate_low() -> dict[str, np.ndarray]:
    """The 12-triangle box: 24 split vertices, per-face normals, one UV island per face."""
    layout = uv_layout_crate()
    corners_uv = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    positions, normals, uvs, faces = [], [], [], []
    for index, (normal, u_axis, v_axis) in enumerate(CRATE_FACES):
        n, ua, va = (np.array(a, dtype=float) for a in (normal, u_axis, v_axis))
        k, iu, iv = (int(np.argmax(np.abs(a))) for a in (n, ua, va))
        hu, hv = CRATE_HALF[iu], CRATE_HALF[iv]
        local = corners_uv * [hu, hv]
        positions.append(n * CRATE_HALF[k] + local[:, :1] * ua + local[:, 1:] * va)
        normals.append(np.repeat(n[None], 4, axis=0))
        u0, v0, scale = layout[index]
        uvs.append(np.column_stack([u0 + (local[:, 0] + hu) * scale,
                                    v0 + (local[:, 1] + hv) * scale]))
        base = 4 * index
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return {
        "positions": np.concatenate(positions), "normals": np.concatenate(normals),
        "uvs": np.concatenate(uvs), "faces": np.array(faces),
    }


# ======================================================================================
# spot
# ======================================================================================
def load_spot(path: Path) -> trimesh.Trimesh:
    """Spot as a closed mesh: the file's UV-seam vertex splits are merged away."""
    if not path.is_file():
        sys.exit(f"Spot not found at {path}; get spot.obj from Keenan Crane's model "
                 "repository (CC0) and pass --spot PATH")
    loaded = trimesh.load(str(path), process=False, skip_materials=True)
    mesh = trimesh.Trimesh(np.asarray(loaded.vertices), np.asarray(loaded.faces), process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    return mesh


def hide_bump(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Faint hide-like bump: a sum of random plane-wave ridges, peak about +-0.005."""
    count = 14
    dirs = rng.normal(size=(count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    freq = rng.uniform(30.0, 65.0, size=count)
    phase = rng.uniform(0.0, 2 * np.pi, size=count)
    waves = np.sin(points @ (dirs * freq[:, None]).T + phase)
    ridges = 1.0 - 2.0 * np.abs(waves)  # sharp crests, round troughs
    return 0.003 * ridges.mean(axis=1) * np.sqrt(count) / 2.0


def spot_high(source: trimesh.Trimesh) -> trimesh.Trimesh:
    """Two Loop subdivisions of Spot (93,696 triangles) plus the hide bump along normals."""
    vertices, faces = trimesh.remesh.subdivide_loop(source.vertices, source.faces, 2)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    bump = hide_bump(mesh.vertices, np.random.default_rng(SEED))
    return trimesh.Trimesh(mesh.vertices + mesh.vertex_normals * bump[:, None], faces,
                           process=False)


def spot_low(source: trimesh.Trimesh, target: int = 1200) -> trimesh.Trimesh:
    """Quadric decimation of the original Spot to `target` triangles (closed mesh)."""
    vertices, faces = fast_simplification.simplify(
        source.vertices.astype(np.float64), source.faces.astype(np.int32), target_count=target,
        agg=3.0,
    )
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    return mesh


# ======================================================================================
# drum
# ======================================================================================
def drum_profile(s: np.ndarray, r: float = DRUM_BEVEL, big: float = DRUM_RADIUS,
                 h: float = DRUM_HALF_HEIGHT):
    """Rounded-cylinder profile by arc length `s`, bottom pole to top pole: radius
    `big`, half height `h`, rims rounded with radius `r` (the drum's by default).

    Returns (rho, z, normal_rho, normal_z) for the cylinder without surface detail.
    """
    cap, arc, side = big - r, 0.5 * np.pi * r, 2 * (h - r)
    seg = np.cumsum([0.0, cap, arc, side, arc, cap])
    rho, z = np.zeros_like(s), np.zeros_like(s)
    nr, nz = np.zeros_like(s), np.zeros_like(s)
    m = s <= seg[1]
    rho[m], z[m], nz[m] = s[m], -h, -1.0
    m = (s > seg[1]) & (s <= seg[2])
    a = (s[m] - seg[1]) / r - 0.5 * np.pi
    nr[m], nz[m] = np.cos(a), np.sin(a)
    rho[m], z[m] = cap + r * nr[m], -(h - r) + r * nz[m]
    m = (s > seg[2]) & (s <= seg[3])
    rho[m], z[m], nr[m] = big, -(h - r) + (s[m] - seg[2]), 1.0
    m = (s > seg[3]) & (s <= seg[4])
    a = (s[m] - seg[3]) / r
    nr[m], nz[m] = np.cos(a), np.sin(a)
    rho[m], z[m] = cap + r * nr[m], (h - r) + r * nz[m]
    m = s > seg[4]
    rho[m], z[m], nz[m] = seg[5] - s[m], h, 1.0
    return rho, z, nr, nz


def drum_profile_length(r: float = DRUM_BEVEL, big: float = DRUM_RADIUS,
                        h: float = DRUM_HALF_HEIGHT) -> float:
    """Total arc length of the drum profile (of `drum_profile`'s cylinder)."""
    return 2 * (big - r) + np.pi * r + 2 * (h - r)


def drum_detail(rho, z, nz, theta) -> np.ndarray:
    """Displacement: rolling hoops, lid rings, a central bung boss, a vertical weld seam."""
    side = np.abs(nz) < 1e-9
    caps = np.abs(nz) > 1 - 1e-9
    height = np.zeros_like(rho)
    for hz in DRUM_HOOPS:
        t = np.clip(np.abs(z - hz) / 0.035, 0.0, 1.0)
        height += np.where(side, 0.016 * np.cos(0.5 * np.pi * t) ** 2, 0.0)
    ring = groove(np.abs(rho - 0.3)) * 0.6 + groove(np.abs(rho - 0.38)) * 0.6
    boss = 0.012 * (1.0 - smoothstep(0.07, 0.08, rho)) - 0.004 * (
        1.0 - smoothstep(0.035, 0.042, rho)
    )
    height += np.where(caps, ring + boss, 0.0)
    dtheta = np.angle(np.exp(1j * (theta - DRUM_SEAM_ANGLE))) * DRUM_RADIUS
    seam = 0.004 * (1.0 - smoothstep(0.0, 0.008, np.abs(dtheta)))
    height += np.where(side, seam * (1.0 - smoothstep(0.45, 0.5, np.abs(z))), 0.0)
    return height


def drum_high() -> trimesh.Trimesh:
    """Surface of revolution of the detailed drum profile, closed with pole fans."""
    length = drum_profile_length()
    r, h, big = DRUM_BEVEL, DRUM_HALF_HEIGHT, DRUM_RADIUS
    arc0 = big - r
    side0 = arc0 + 0.5 * np.pi * r
    refine = [(arc0 + 0.25 * np.pi * r, 0.25 * np.pi * r, 0.007),
              (length - arc0 - 0.25 * np.pi * r, 0.25 * np.pi * r, 0.007)]
    refine += [(side0 + hz + (h - r), 0.035, 0.008) for hz in DRUM_HOOPS]
    for rho_c in (0.06, 0.3, 0.38):  # bung boss rim and the two lid rings, both lids
        refine += [(rho_c, 0.02, 0.006), (length - rho_c, 0.02, 0.006)]
    s = graded_coords(0.0, length, 0.04, refine)
    theta = graded_coords(0.0, 2 * np.pi, 2 * np.pi / 80,
                          [(DRUM_SEAM_ANGLE, 0.03, 0.004 / DRUM_RADIUS)])[:-1]
    ring_pts = revolved_points(drum_profile(s[1:-1]), theta, drum_detail)
    pole_z = np.array([-h, h])
    pole_h = drum_detail(np.zeros(2), pole_z, np.sign(pole_z), np.zeros(2))
    poles = np.column_stack([np.zeros(2), np.zeros(2), pole_z + np.sign(pole_z) * pole_h])
    n_t, n_r = len(theta), len(s) - 2
    faces = _revolved_faces(n_t, n_r)
    vertices = np.concatenate([ring_pts, poles])
    return trimesh.Trimesh(vertices, faces, process=False)


def revolved_points(profile, theta: np.ndarray, detail) -> np.ndarray:
    """The points of a surface of revolution, theta-major: `profile` (rho, z, normal_rho,
    normal_z) swept over `theta`, each displaced along its profile normal by
    `detail(rho, z, normal_z, theta)`."""
    rho, z, nr, nz = profile
    th, ring = np.meshgrid(theta, np.arange(len(rho)), indexing="ij")
    th, ring = th.ravel(), ring.ravel()
    height = detail(rho[ring], z[ring], nz[ring], th)
    prho = rho[ring] + height * nr[ring]
    pz = z[ring] + height * nz[ring]
    return np.column_stack([prho * np.cos(th), prho * np.sin(th), pz])


def _revolved_faces(n_theta: int, n_rings: int) -> np.ndarray:
    """Triangles of a closed revolution grid (theta-major) plus bottom and top pole fans."""
    t, k = np.meshgrid(np.arange(n_theta), np.arange(n_rings - 1), indexing="ij")
    t1 = (t + 1) % n_theta
    a, b = t * n_rings + k, t1 * n_rings + k
    c, d = b + 1, a + 1
    quads = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    bottom, top = n_theta * n_rings, n_theta * n_rings + 1
    ts = np.arange(n_theta)
    ts1 = (ts + 1) % n_theta
    fan_b = np.stack([np.full(n_theta, bottom), ts1 * n_rings, ts * n_rings], -1)
    last = n_rings - 1
    fan_t = np.stack([np.full(n_theta, top), ts * n_rings + last, ts1 * n_rings + last], -1)
    return np.concatenate([quads, fan_b, fan_t])


def drum_low() -> dict[str, np.ndarray]:
    """24-sided cylinder: smooth side, hard cap edges, side strip + two cap discs in UV."""
    n, big, h = DRUM_SIDES, DRUM_RADIUS, DRUM_HALF_HEIGHT
    angle = DRUM_SEAM_ANGLE + 2 * np.pi * np.arange(n + 1) / n
    ring = np.column_stack([big * np.cos(angle), big * np.sin(angle)])
    scale = (1.0 - 2 * UV_GAP) / (2 * np.pi * big)
    side_h, disc = 2 * h * scale, 2 * big * scale
    v_side = 1.0 - UV_GAP - side_h
    # side: (n + 1) columns x 2 rows, the seam column duplicated
    side_pos = np.concatenate([np.column_stack([ring, np.full(n + 1, z)]) for z in (-h, h)])
    side_nrm = np.concatenate([np.column_stack([ring / big, np.zeros(n + 1)])] * 2)
    u = UV_GAP + np.arange(n + 1) / n * (2 * np.pi * big * scale)
    side_uv = np.concatenate([np.column_stack([u, np.full(n + 1, v)])
                              for v in (v_side, v_side + side_h)])
    col = np.arange(n)
    side_faces = np.concatenate([np.stack([col, col + 1, col + n + 2], 1),
                                 np.stack([col, col + n + 2, col + n + 1], 1)])
    positions, normals, uvs, faces = [side_pos], [side_nrm], [side_uv], [side_faces]
    offset = len(side_pos)
    for sign, u0 in ((-1.0, UV_GAP), (1.0, 2 * UV_GAP + disc)):
        centre_uv = np.array([u0 + disc / 2, v_side - UV_GAP - disc / 2])
        pos = np.vstack([[0.0, 0.0, sign * h], np.column_stack([ring[:n], np.full(n, sign * h)])])
        # bottom disc is seen from below: mirror x so the island is not flipped
        flat = pos[:, :2] * [sign, 1.0]
        positions.append(pos)
        normals.append(np.tile([0.0, 0.0, sign], (n + 1, 1)))
        uvs.append(centre_uv + flat * scale)
        nxt = 1 + (col + 1) % n
        tri = np.stack([np.zeros(n, int), 1 + col, nxt], 1)
        faces.append((tri if sign > 0 else tri[:, ::-1]) + offset)
        offset += n + 1
    return {"positions": np.concatenate(positions), "normals": np.concatenate(normals),
            "uvs": np.concatenate(uvs), "faces": np.concatenate(faces)}


# --------------------------------------------------------------------------------------
# column: a UDIM asset (three tiles)
# --------------------------------------------------------------------------------------
COLUMN_RADIUS, COLUMN_HALF_HEIGHT, COLUMN_BEVEL, COLUMN_SIDES = 0.3, 0.8, 0.03, 24
COLUMN_FLUTES = 16
COLUMN_BANDS = (-0.62, 0.62)


def column_detail(rho, z, nz, theta) -> np.ndarray:
    """Displacement: 16 flutes (grooves 0.012 deep) between the bands, a raised band
    near each end, a ring groove on each cap."""
    side = np.abs(nz) < 1e-9
    caps = np.abs(nz) > 1 - 1e-9
    flute = 0.5 + 0.5 * np.cos(COLUMN_FLUTES * theta)
    shaft = 1.0 - smoothstep(0.52, 0.56, np.abs(z))
    height = np.where(side, -0.012 * flute ** 3 * shaft, 0.0)
    for bz in COLUMN_BANDS:
        t = np.clip(np.abs(z - bz) / 0.04, 0.0, 1.0)
        height += np.where(side, 0.012 * np.cos(0.5 * np.pi * t) ** 2, 0.0)
    height += np.where(caps, groove(np.abs(rho - 0.18)), 0.0)
    return height


def column_high() -> trimesh.Trimesh:
    """Surface of revolution of the detailed column profile, closed with pole fans."""
    r, big, h = COLUMN_BEVEL, COLUMN_RADIUS, COLUMN_HALF_HEIGHT
    length = drum_profile_length(r, big, h)
    arc0 = big - r
    side0 = arc0 + 0.5 * np.pi * r
    refine = [(arc0 + 0.25 * np.pi * r, 0.25 * np.pi * r, 0.006),
              (length - arc0 - 0.25 * np.pi * r, 0.25 * np.pi * r, 0.006)]
    refine += [(side0 + bz + (h - r), 0.045, 0.006) for bz in COLUMN_BANDS]
    refine += [(0.18, 0.02, 0.005), (length - 0.18, 0.02, 0.005)]
    s = graded_coords(0.0, length, 0.03, refine)
    theta = np.linspace(0.0, 2 * np.pi, COLUMN_FLUTES * 16 + 1)[:-1]
    ring_pts = revolved_points(drum_profile(s[1:-1], r, big, h), theta, column_detail)
    poles = np.column_stack([np.zeros(2), np.zeros(2), [-h, h]])
    faces = _revolved_faces(len(theta), len(s) - 2)
    return trimesh.Trimesh(np.concatenate([ring_pts, poles]), faces, process=False)


def column_low() -> dict[str, np.ndarray]:
    """24-sided cylinder laid out over UDIM tiles: the side's half theta in [0, pi] in
    tile 1001 (u in [0, 1]) and the other half in 1002 (u in [1, 2]), one texel density
    for both (UV_GAP margins), the two cap discs in 1003; smooth side, hard cap edges."""
    n, big, h = COLUMN_SIDES, COLUMN_RADIUS, COLUMN_HALF_HEIGHT
    half = n // 2
    scale = (1.0 - 2 * UV_GAP) / (2 * h)  # the side's height fills a tile
    positions, normals, uvs, faces = [], [], [], []
    offset = 0
    for tile_u, first in ((0.0, 0), (1.0, half)):
        angle = 2 * np.pi * (first + np.arange(half + 1)) / n
        ring = np.column_stack([big * np.cos(angle), big * np.sin(angle)])
        positions.append(np.concatenate([np.column_stack([ring, np.full(half + 1, z)])
                                         for z in (-h, h)]))
        normals.append(np.concatenate([np.column_stack([ring / big,
                                                        np.zeros(half + 1)])] * 2))
        u = tile_u + UV_GAP + big * (angle - angle[0]) * scale
        uvs.append(np.concatenate([np.column_stack([u, np.full(half + 1, v)])
                                   for v in (UV_GAP, 1.0 - UV_GAP)]))
        col = np.arange(half)
        faces.append(offset + np.concatenate([np.stack([col, col + 1, col + half + 2], 1),
                                              np.stack([col, col + half + 2,
                                                        col + half + 1], 1)]))
        offset += 2 * (half + 1)
    angle = 2 * np.pi * np.arange(n) / n
    ring = np.column_stack([big * np.cos(angle), big * np.sin(angle)])
    disc_scale = (0.5 - 2 * UV_GAP) / (2 * big)
    col = np.arange(n)
    for sign, centre in ((-1.0, (2.25, 0.5)), (1.0, (2.75, 0.5))):
        pos = np.vstack([[0.0, 0.0, sign * h], np.column_stack([ring, np.full(n, sign * h)])])
        flat = pos[:, :2] * [sign, 1.0]  # the bottom disc seen from below, not flipped
        positions.append(pos)
        normals.append(np.tile([0.0, 0.0, sign], (n + 1, 1)))
        uvs.append(np.asarray(centre) + flat * disc_scale)
        tri = np.stack([np.zeros(n, int), 1 + col, 1 + (col + 1) % n], 1)
        faces.append((tri if sign > 0 else tri[:, ::-1]) + offset)
        offset += n + 1
    return {"positions": np.concatenate(positions), "normals": np.concatenate(normals),
            "uvs": np.concatenate(uvs), "faces": np.concatenate(faces)}


# ======================================================================================
# output and checks
# ======================================================================================
def write_obj(path: Path, positions, faces, normals=None, uvs=None, comment="") -> None:
    """Write a (small, low-poly) OBJ; positions, UVs and normals each de-duplicated."""
    pos_u, pos_i = np.unique(np.round(positions, 6), axis=0, return_inverse=True)
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in pos_u]
    refs = [pos_i.ravel()[faces] + 1]
    if uvs is not None:
        uv_u, uv_i = np.unique(np.round(uvs, 6), axis=0, return_inverse=True)
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv_u]
        refs.append(uv_i.ravel()[faces] + 1)
    if normals is not None:
        nrm_u, nrm_i = np.unique(np.round(normals, 6), axis=0, return_inverse=True)
        lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in nrm_u]
        refs.append(nrm_i.ravel()[faces] + 1)
    if uvs is not None and normals is not None:
        fmt = "{0}/{1}/{2}"
    elif uvs is not None:
        fmt = "{0}/{1}"
    elif normals is not None:
        fmt = "{0}//{1}"
    else:
        fmt = "{0}"
    stacked = np.stack(refs, axis=-1)  # (F, 3, k)
    lines += ["f " + " ".join(fmt.format(*corner) for corner in tri) for tri in stacked]
    path.write_text("\n".join(lines) + "\n")


def write_ply(path: Path, mesh: trimesh.Trimesh) -> None:
    """Binary little-endian PLY, float32 positions and smooth vertex normals."""
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary",
                                                     vertex_normal=True))


def surface_distance(mesh: trimesh.Trimesh, points: np.ndarray, k: int = 16,
                     chunk: int = 256) -> np.ndarray:
    """Exact unsigned distance from `points` to the surface of `mesh` (no rtree needed).

    The `k` triangles with the nearest centroids give an upper bound `d`; every triangle
    whose centroid is within `d` + (largest centroid-to-corner distance) is then tested.
    """
    tris = mesh.triangles
    centres = tris.mean(axis=1)
    reach = float(np.linalg.norm(tris - centres[:, None], axis=2).max())
    tree = cKDTree(centres)
    _, idx = tree.query(points, k=min(k, len(tris)))
    idx = idx.reshape(len(points), -1)
    upper = _min_triangle_distance(tris[idx], points)
    dist = np.full(len(points), np.inf)
    for start in range(0, len(points), chunk):
        part = slice(start, start + chunk)
        balls = tree.query_ball_point(points[part], upper[part] + reach + 1e-9)
        counts = np.fromiter(map(len, balls), dtype=int, count=len(balls))
        owner = np.repeat(np.arange(len(balls)), counts)
        flat = np.concatenate(balls).astype(int)
        closest = trimesh.triangles.closest_point(tris[flat], points[part][owner])
        d = np.linalg.norm(closest - points[part][owner], axis=1)
        best = np.full(len(balls), np.inf)
        np.minimum.at(best, owner, d)
        dist[part] = best
    return dist


def _min_triangle_distance(candidates: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Minimum over axis 1 of distances from points (N, 3) to candidates (N, K, 3, 3)."""
    n, k = candidates.shape[:2]
    rep = np.repeat(points, k, axis=0)
    closest = trimesh.triangles.closest_point(candidates.reshape(-1, 3, 3), rep)
    return np.linalg.norm(closest - rep, axis=1).reshape(n, k).min(axis=1)


def pair_distances(low: trimesh.Trimesh, high: trimesh.Trimesh, count: int = 4000) -> dict:
    """Max / mean distance: `count` fixed-seed samples on low -> high; every high vertex
    -> low."""
    samples, _ = trimesh.sample.sample_surface(low, count, seed=SEED)
    return {
        f"low->high ({count} samples)": surface_distance(high, samples),
        f"high->low (all {len(high.vertices)} verts)": surface_distance(low, high.vertices),
    }


def check_obj(path: Path, n_vertices: int, has_uv: bool, has_normals: bool) -> None:
    """Reload with ``process=False`` and check vertex count, UVs and normals survive."""
    mesh = trimesh.load(str(path), process=False)
    assert len(mesh.vertices) == n_vertices, (path, len(mesh.vertices), n_vertices)
    uv = getattr(mesh.visual, "uv", None)
    assert (uv is not None and len(uv) == n_vertices) == has_uv, (path, "uv")
    cached = mesh._cache.cache.get("vertex_normals")
    assert (cached is not None and len(cached) == n_vertices) == has_normals, (path, "normals")


def check_uv_islands(uvs: np.ndarray, gap: float) -> None:
    """Assert crate UVs lie in [0, 1] and the face islands' boxes are `gap` apart."""
    assert uvs.min() >= 0.0 and uvs.max() <= 1.0
    quads = uvs.reshape(-1, 4, 2)  # crate_low stores each face's 4 corners consecutively
    lo, hi = quads.min(axis=1), quads.max(axis=1)
    sep = np.maximum(lo[:, None] - hi[None], lo[None] - hi[:, None]).max(axis=2)
    np.fill_diagonal(sep, np.inf)
    assert sep.min() >= gap - 1e-9, sep.min()


def report(name: str, low: trimesh.Trimesh, high: trimesh.Trimesh, paths) -> None:
    """Print counts, sizes, bounds, closedness and the low/high distances of a pair."""
    print(f"== {name}")
    for label, mesh, path in (("low ", low, paths[0]), ("high", high, paths[1])):
        lo, hi = mesh.bounds
        print(f"  {label} {path.name}: {len(mesh.faces)} tris, {len(mesh.vertices)} verts, "
              f"{path.stat().st_size / 1e6:.3f} MB, bbox {np.round(lo, 4)} .. {np.round(hi, 4)}")
    print(f"  high closed={high.is_watertight} consistent={high.is_winding_consistent} "
          f"volume={high.volume:.4f}")
    diag = float(np.linalg.norm(np.ptp(high.bounds, axis=0)))
    for label, d in pair_distances(low, high).items():
        print(f"  {label}: max {d.max():.4f} mean {d.mean():.4f} "
              f"({100 * d.max() / diag:.2f}% of bbox diagonal {diag:.3f})")


# ======================================================================================
# pair builders
# ======================================================================================
def make_crate(out: Path) -> None:
    """Write crate_low.obj and crate_high.ply."""
    low = crate_low()
    check_uv_islands(low["uvs"], UV_GAP)
    low_path, high_path = out / "crate_low.obj", out / "crate_high.ply"
    write_obj(low_path, low["positions"], low["faces"], low["normals"], low["uvs"],
              "bakecli sample: crate low-poly (hard edges, per-face normals, UV islands)")
    check_obj(low_path, 24, has_uv=True, has_normals=True)
    high = crate_high()
    assert high.is_watertight and high.is_winding_consistent and high.volume > 0
    write_ply(high_path, high)
    low_mesh = trimesh.Trimesh(low["positions"], low["faces"], process=False)
    report("crate", low_mesh, high, (low_path, high_path))


def make_spot(out: Path, source_path: Path) -> None:
    """Write spot_low.obj (decimated, smooth normals, no UVs) and spot_high.ply."""
    source = load_spot(source_path)
    low, high = spot_low(source), spot_high(source)
    assert high.is_watertight and high.is_winding_consistent and high.volume > 0
    low_path, high_path = out / "spot_low.obj", out / "spot_high.ply"
    write_obj(low_path, low.vertices, low.faces, low.vertex_normals, None,
              "bakecli sample: Spot low-poly, quadric decimation; smooth normals, no UVs\n"
              "Spot by Keenan Crane, CC0 1.0 (public domain)")
    check_obj(low_path, len(low.vertices), has_uv=False, has_normals=True)
    write_ply(high_path, high)
    report("spot", low, high, (low_path, high_path))


def make_drum(out: Path) -> None:
    """Write drum_low.obj and drum_high.ply."""
    low = drum_low()
    low_path, high_path = out / "drum_low.obj", out / "drum_high.ply"
    write_obj(low_path, low["positions"], low["faces"], low["normals"], low["uvs"],
              "bakecli sample: drum low-poly (smooth sides, hard cap edges, UVs)")
    check_obj(low_path, len(low["positions"]), has_uv=True, has_normals=True)
    welded = trimesh.Trimesh(low["positions"], low["faces"], process=True)  # seams merged
    assert welded.is_watertight and welded.is_winding_consistent and welded.volume > 0
    low_mesh = trimesh.Trimesh(low["positions"], low["faces"], process=False)
    high = drum_high()
    assert high.is_watertight and high.is_winding_consistent and high.volume > 0
    write_ply(high_path, high)
    report("drum", low_mesh, high, (low_path, high_path))


def make_column(out: Path) -> None:
    """Write column_low.obj (UVs over tiles 1001, 1002, 1003) and column_high.ply."""
    low = column_low()
    low_path, high_path = out / "column_low.obj", out / "column_high.ply"
    write_obj(low_path, low["positions"], low["faces"], low["normals"], low["uvs"],
              "bakecli sample: column low-poly, UVs over UDIM tiles 1001, 1002, 1003 "
              "(bake with --udim)")
    check_obj(low_path, len(low["positions"]), has_uv=True, has_normals=True)
    welded = trimesh.Trimesh(low["positions"], low["faces"], process=True)  # seams merged
    assert welded.is_watertight and welded.is_winding_consistent and welded.volume > 0
    tiles = np.floor(low["uvs"][low["faces"]].mean(axis=1)).astype(int)
    assert sorted({1001 + u + 10 * v for u, v in tiles}) == [1001, 1002, 1003]
    low_mesh = trimesh.Trimesh(low["positions"], low["faces"], process=False)
    high = column_high()
    assert high.is_watertight and high.is_winding_consistent and high.volume > 0
    write_ply(high_path, high)
    report("column", low_mesh, high, (low_path, high_path))


def main(argv: list[str] | None = None) -> None:
    """Command line: which pairs to build, where Spot is, where to write."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="*", metavar="PAIR", help=f"any of {PAIRS}; default all")
    parser.add_argument("--spot", type=Path, default=DEFAULT_SPOT, help="Spot's spot.obj")
    parser.add_argument("--out", type=Path, default=HERE, help="output folder")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.pairs) - set(PAIRS))
    if unknown:
        parser.error(f"unknown pair(s) {unknown}; choose from {PAIRS}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.pairs or PAIRS:
        if name == "crate":
            make_crate(args.out)
        elif name == "spot":
            make_spot(args.out, args.spot)
        elif name == "drum":
            make_drum(args.out)
        else:
            make_column(args.out)


if __name__ == "__main__":
    main()
