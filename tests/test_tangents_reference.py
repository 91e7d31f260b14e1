"""MikkTSpace bit for bit against the reference mikktspace.c itself (issue 13, part 3).

The reference is compiled at test time (tests/mikkref.py, sources in
tests/mikktspace_ref/). Beyond the shared vectors (test_tangents.py), this checks the
issue's 5-triangle reproduction, where mikktspace.c leaves an edge of its last edge-sort
bucket unpaired, and randomised small, nasty meshes: shared fans and non-manifold edges,
UV seams, mirrored islands, duplicate and flipped triangles, degenerate triangles, and
1e4 / 1e-4 scales. Equality is of the float32 bit patterns (so -0.0 != 0.0 too).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mikkref import reference_tangents
from tangents_numba import _edge_neighbors, _weld_corners

from bakecli.tangents import corner_tangents

DATA = Path(__file__).resolve().parent / "data" / "mikktspace"
FUZZ_SEEDS = range(300)


def assert_bits_equal(positions, normals, uvs) -> None:
    """bakecli's tangents and signs are the reference's, bit for bit."""
    ref_t, ref_s = reference_tangents(positions, normals, uvs)
    got_t, got_s = corner_tangents(positions, normals, uvs)
    bad = np.flatnonzero((got_t.view(np.uint32) != ref_t.view(np.uint32)).any(axis=-1).ravel()
                         | (got_s.view(np.uint32) != ref_s.view(np.uint32)).ravel())
    assert bad.size == 0, (f"{bad.size} of {ref_s.size} corners differ, first {bad[:6]}: "
                           f"{got_t.reshape(-1, 3)[bad[:3]]} vs {ref_t.reshape(-1, 3)[bad[:3]]}")


def test_the_reference_build_reproduces_the_shared_vectors():
    """The compiled reference is the one the shared vectors came from."""
    for npz in sorted(DATA.glob("*.npz")):
        d = np.load(npz)
        t, s = reference_tangents(d["corner_positions"].reshape(-1, 3, 3),
                                  d["corner_normals"].reshape(-1, 3, 3),
                                  d["corner_uvs"].reshape(-1, 3, 2))
        assert np.array_equal(t.reshape(-1, 3).view(np.uint32),
                              d["tangents"].view(np.uint32)), npz.stem
        assert np.array_equal(s.reshape(-1), d["bitangent_sign"]), npz.stem


def five_triangles() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The issue's reproduction: 7 vertices, triangles ABC, DEG, EHB, GBA, EBG;
    area-weighted smooth vertex normals; uv = 0.3 (x + 0.2 y^2, y + 0.2 x^2) + 0.5."""
    names = "ABCDEGH"
    pos = np.array([(-0.6, 0.7, 0.15), (0, 0, 0), (-0.9, -0.3, 0), (1.2, 1, 0.3),
                    (1, 0, 0.2), (0.4, 0.9, -0.1), (0.7, -0.8, 0.1)])
    faces = np.array([[names.index(c) for c in tri] for tri in ("ABC", "DEG", "EHB", "GBA",
                                                               "EBG")])
    return _indexed(pos, faces)


def _indexed(pos: np.ndarray, faces: np.ndarray, uv: np.ndarray | None = None):
    """Per-corner float32 arrays with area-weighted smooth normals (and the issue's UVs
    when `uv` is None)."""
    face_n = np.cross(pos[faces[:, 1]] - pos[faces[:, 0]], pos[faces[:, 2]] - pos[faces[:, 0]])
    vn = np.zeros_like(pos, dtype=np.float64)
    np.add.at(vn, faces, face_n[:, None, :])
    length = np.linalg.norm(vn, axis=1, keepdims=True)
    vn = np.where(length > 0, vn / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])
    if uv is None:
        x, y = pos[:, 0], pos[:, 1]
        uv = np.stack([0.3 * (x + 0.2 * y ** 2) + 0.5, 0.3 * (y + 0.2 * x ** 2) + 0.5], axis=1)
    return (pos[faces].astype(np.float32), vn[faces].astype(np.float32),
            uv[faces].astype(np.float32))


def test_five_triangles_bit_for_bit():
    assert_bits_equal(*five_triangles())


def test_five_triangles_weld_ids_and_the_unpaired_edge():
    """The reference's representatives (MakeIndex(f, k) = 4f + k) and its pairing: E-G
    (ids 5, 6) between triangles 1 and 4 is left unpaired, as the issue traced."""
    p, n, uv = five_triangles()
    ids = _weld_corners(p.reshape(-1, 3), n.reshape(-1, 3), uv.reshape(-1, 2)).reshape(-1, 3)
    assert ids.tolist() == [[0, 1, 2], [4, 5, 6], [5, 9, 1], [6, 1, 0], [5, 1, 6]]
    nb = _edge_neighbors(ids)
    assert nb[1, 1] == -1 and nb[4, 2] == -1  # DEG's edge E->G, EBG's edge G->E
    assert nb[0, 0] == 3 and nb[3, 1] == 0  # A-B between ABC and GBA pairs as usual


def _fuzz_mesh(rng: np.random.Generator, n_pos: int | None = None, n_tri: int | None = None):
    """A small nasty triangle list: a few shared positions (fans, non-manifold edges,
    duplicate and flipped triangles, degenerate ones), normals smooth or split, UVs with
    seams, mirrored islands and zero-area triangles, at a random scale. `n_pos` and
    `n_tri` (default: 4-13 positions, 3-39 triangles, drawn) make larger ones."""
    n_pos = int(rng.integers(4, 14)) if n_pos is None else n_pos
    half = max(3, round(n_pos ** (1 / 3) / 2))  # a grid with about n_pos points
    grid = rng.integers(-half, half + 1, size=(n_pos, 3)).astype(np.float64)
    pos = grid + rng.choice([0.0, 0.25], size=grid.shape) * rng.random(grid.shape)
    n_tri = int(rng.integers(3, 40)) if n_tri is None else n_tri
    faces = np.array([rng.choice(n_pos, 3, replace=False) for _ in range(n_tri)])
    if rng.random() < 0.3:  # duplicate and flipped copies of some triangles
        dup = faces[rng.choice(n_tri, size=max(1, n_tri // 4))]
        faces = np.concatenate([faces, dup[:, ::-1] if rng.random() < 0.5 else dup])
    if rng.random() < 0.3:  # degenerate: two corners on one position
        k = rng.choice(len(faces), size=max(1, len(faces) // 6))
        faces[k, 2] = faces[k, 0]
    uv_vertex = rng.random((n_pos, 2)) if rng.random() < 0.5 else pos[:, :2] * 0.1 + 0.5
    p, nrm, uv = _indexed(pos, faces, uv_vertex)
    uv = uv.astype(np.float64)
    corners = uv.shape[0] * 3
    if rng.random() < 0.6:  # UV seams: some corners get UVs of their own
        seam = rng.random(corners) < 0.25
        uv.reshape(-1, 2)[seam] = rng.random((int(seam.sum()), 2))
    if rng.random() < 0.5:  # mirrored islands: whole triangles with u -> 1 - u
        flip = rng.random(len(faces)) < 0.4
        uv[flip, :, 0] = 1.0 - uv[flip, :, 0]
    if rng.random() < 0.2:  # zero UV area
        k = rng.random(len(faces)) < 0.2
        uv[k] = uv[k, :1]
    if rng.random() < 0.4:  # hard edges: per-face normals on some triangles
        face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).astype(np.float64)
        length = np.linalg.norm(face_n, axis=1, keepdims=True)
        hard = (rng.random(len(faces)) < 0.5) & (length[:, 0] > 0)
        nrm[hard] = (face_n[hard] / length[hard])[:, None, :]
    scale = rng.choice([1.0, 1e4, 1e-4])
    return (p * np.float32(scale)).astype(np.float32), nrm, uv.astype(np.float32)


@pytest.mark.parametrize("block", range(6))
def test_fuzz_meshes_bit_for_bit(block):
    """300 randomised meshes (50 per block, fixed seeds) equal the reference bit for bit."""
    for seed in FUZZ_SEEDS[block * 50:(block + 1) * 50]:
        p, n, uv = _fuzz_mesh(np.random.default_rng(seed))
        try:
            assert_bits_equal(p, n, uv)
        except AssertionError as exc:
            raise AssertionError(f"seed {seed}: {exc}") from None


def test_fuzz_hits_the_reference_pairing_rule():
    """The fuzz really exercises what the exact pairing is about: on some meshes the
    reference's rule leaves a twin edge unpaired that full pairing would pair."""
    unpaired = 0
    for seed in FUZZ_SEEDS:
        p, n, uv = _fuzz_mesh(np.random.default_rng(seed))
        ids = _weld_corners(p.reshape(-1, 3), n.reshape(-1, 3), uv.reshape(-1, 2)).reshape(-1, 3)
        healthy = ~((p[:, 0] == p[:, 1]).all(1) | (p[:, 0] == p[:, 2]).all(1)
                    | (p[:, 1] == p[:, 2]).all(1))
        vid = ids[healthy]
        nb = _edge_neighbors(vid)
        twins = {}
        for t in range(len(vid)):
            for e in range(3):
                twins.setdefault((vid[t, e], vid[t, (e + 1) % 3]), []).append((t, e))
        for t in range(len(vid)):
            for e in range(3):
                if nb[t, e] == -1 and twins.get((vid[t, (e + 1) % 3], vid[t, e])):
                    unpaired += 1
    assert unpaired > 0


def test_corners_parallel_to_the_normal_get_a_zero_tangent():
    """As in the reference, a corner whose u-direction is parallel to its normal has
    nothing left after projection: tangent (0, 0, 0), which the docstring states."""
    p = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32)
    n = np.array([[[1, 0, 0]] * 3], np.float32)  # normal along +x = along dP/du
    uv = p[..., :2].copy()
    t, _ = corner_tangents(p, n, uv)
    ref_t, _ = reference_tangents(p, n, uv)
    assert np.array_equal(t, ref_t)
    assert np.array_equal(t, np.zeros_like(t))


# ---------------------------------------------------------------- Blender's basis

BLENDER = Path(__file__).resolve().parent / "data" / "blender"


def _blender_five() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blender 5.0.1's calc_tangents on the five triangles (tests/data/blender/README.md):
    tangents (5, 3, 3), signs (5, 3), its loop normals (5, 3, 3)."""
    import json

    doc = json.loads((BLENDER / "five_triangles_calc_tangents.json").read_text())
    return (np.array(doc["tangent"], np.float32).reshape(5, 3, 3),
            np.array(doc["bitangent_sign"], np.float32).reshape(5, 3),
            np.array(doc["loop_normal"], np.float32).reshape(5, 3, 3))


def test_blender_basis_pairs_every_twin_and_matches_blender():
    from bakecli.compare import angle_error

    p, _, uv = five_triangles()
    bt, bs, bn = _blender_five()
    ids = _weld_corners(p.reshape(-1, 3), bn.reshape(-1, 3), uv.reshape(-1, 2)).reshape(-1, 3)
    nb = _edge_neighbors(ids, "mikktspace-blender")
    assert nb[1, 1] == 4 and nb[4, 2] == 1  # E-G pairs here
    t, s = corner_tangents(p, bn, uv, basis="mikktspace-blender")
    assert np.array_equal(s, bs)
    assert angle_error(t, bt).max() < 1e-3
    ref, _ = corner_tangents(p, bn, uv)  # mikktspace.c: far from Blender at 6 corners
    err = angle_error(ref, bt)
    assert (err > 1.0).sum() == 6 and err.max() > 8.0


def test_blender_basis_equals_the_reference_where_nothing_is_left_unpaired():
    """On the shared vectors (no unpaired twins there) both bases are mikktspace.c."""
    for npz in sorted(DATA.glob("*.npz")):
        d = np.load(npz)
        args = (d["corner_positions"].reshape(-1, 3, 3), d["corner_normals"].reshape(-1, 3, 3),
                d["corner_uvs"].reshape(-1, 3, 2))
        t, s = corner_tangents(*args, basis="mikktspace-blender")
        assert np.array_equal(t.reshape(-1, 3).view(np.uint32), d["tangents"].view(np.uint32))
        assert np.array_equal(s.reshape(-1), d["bitangent_sign"])


def test_unknown_basis_is_refused():
    with pytest.raises(ValueError, match="basis"):
        corner_tangents(*five_triangles(), basis="blender")


def test_target_blender_bakes_and_converts_in_blenders_basis(tmp_path, capsys):
    """Through the CLI on the five triangles (a wavy-normal high-poly on the same
    surface): --target blender records mikktspace-blender, its tangent map differs from
    the mikktspace.c one where the bases differ, and `convert` (basis from the metadata)
    brings each back to the bake's object-space map."""
    from clitools import run_main

    from bakecli.compare import angle_error
    from bakecli.mapfile import read_map
    from bakecli.mesh.meshio import MeshArrays, write_mesh

    p, n, uv = five_triangles()
    low = MeshArrays(p.reshape(-1, 3).astype(np.float64), np.arange(15).reshape(5, 3),
                     n.reshape(-1, 3).astype(np.float64), uv.reshape(-1, 2).astype(np.float64))
    low_path = write_mesh(low, tmp_path / "five_low.obj")
    verts, faces, attrs = low.positions, low.faces, low.normals
    for _ in range(5):
        verts, faces, attrs = _subdivide(verts, faces, attrs)
    wave = np.stack([np.sin(9 * verts[:, 0]), np.cos(7 * verts[:, 1]), 0 * verts[:, 0]], 1)
    hn = attrs + 0.25 * wave
    hn /= np.linalg.norm(hn, axis=1, keepdims=True)
    high_path = write_mesh(MeshArrays(verts, faces, hn), tmp_path / "five_high.ply")
    maps = {}
    for label, extra in (("c", []), ("blender", ["--target", "blender"])):
        code, _, err = run_main(["bake", low_path, high_path, "-o", tmp_path / label,
                                 "--size", "64", "--samples", "1", "--padding", "0",
                                 "--maps", "normal-object,normal-tangent", *extra], capsys)
        assert code == 0, err
        maps[label] = {k: read_map(tmp_path / label / f"five_low_normal_{k}.exr")
                       for k in ("object", "tangent")}
    assert maps["c"]["tangent"].meta["bakecli:tangent_basis"] == "mikktspace"
    assert maps["blender"]["tangent"].meta["bakecli:tangent_basis"] == "mikktspace-blender"
    obj = maps["c"]["object"].values
    covered = np.linalg.norm(obj, axis=-1) > 0.5
    np.testing.assert_array_equal(maps["blender"]["object"].values, obj)  # same rays
    diff = angle_error(maps["c"]["tangent"].values[covered],
                       maps["blender"]["tangent"].values[covered])
    assert diff.max() > 1.0  # the bases differ around E and G
    for label, forced, close in (("c", [], True), ("blender", [], True),
                                 ("blender", ["--tangent-basis", "mikktspace"], False)):
        out = tmp_path / f"{label}{len(forced)}_object.exr"
        code, _, err = run_main(["convert", tmp_path / label / "five_low_normal_tangent.exr",
                                 low_path, "-o", out, "--to", "object", *forced], capsys)
        assert code == 0, err
        back = angle_error(read_map(out).values[covered], obj[covered])
        if close:
            assert back.max() < 0.01, (label, back.max())
        else:
            assert back.max() > 1.0 and "differs from the map's metadata" in err


def _subdivide(verts, faces, attrs):
    """One linear 1-to-4 split of every triangle, midpoints shared, attributes averaged."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]),
                    axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    mid = len(verts) + inv.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
    verts = np.concatenate([verts, verts[uniq].mean(axis=1)])
    attrs = np.concatenate([attrs, attrs[uniq].mean(axis=1)])
    a, b, c = faces.T
    ab, bc, ca = mid.T
    faces = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                            np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    return verts, faces, attrs


@pytest.mark.parametrize("block", range(3))
def test_blender_basis_is_the_numba_reproductions_bit_for_bit(block):
    """mikktspace.c's one bakecli option (bakecli/_c/: every twin edge paired) gives what
    the numba reproduction that defined "mikktspace-blender" gives (tests/tangents_numba.py,
    its `_edge_neighbors`), bit for bit, on the shared vectors and the fuzz meshes (100 per
    block); and that reproduction's own "mikktspace" basis is the reference's, which
    makes it a reference for the other."""
    import tangents_numba

    meshes = [_fuzz_mesh(np.random.default_rng(seed))
              for seed in FUZZ_SEEDS[block * 100:(block + 1) * 100]]
    if block == 0:
        for npz in sorted(DATA.glob("*.npz")):
            d = np.load(npz)
            meshes.append((d["corner_positions"].reshape(-1, 3, 3),
                           d["corner_normals"].reshape(-1, 3, 3),
                           d["corner_uvs"].reshape(-1, 3, 2)))
        meshes.append(five_triangles())
    differ = 0
    for i, mesh in enumerate(meshes):
        for basis in ("mikktspace", "mikktspace-blender"):
            got = corner_tangents(*mesh, basis=basis)
            want = tangents_numba.corner_tangents(*mesh, basis=basis)
            for g, w in zip(got, want, strict=True):
                assert np.array_equal(g.view(np.uint32), w.view(np.uint32)), (i, basis)
        ref = reference_tangents(*mesh)
        numba_t, numba_s = tangents_numba.corner_tangents(*mesh)
        assert np.array_equal(numba_t.view(np.uint32), ref[0].view(np.uint32)), i
        assert np.array_equal(numba_s, ref[1]), i
        blender = corner_tangents(*mesh, basis="mikktspace-blender")
        differ += not np.array_equal(blender[0], ref[0])
    assert differ > 0 or block > 0  # the bases really differ somewhere (block 0: the five)
