"""Meshes whose failure used to be worded as something else (issue 27).

- a PLY face with an empty list: "the header declares 4 vertices and 2 faces, the file
  holds 3 and 1 (truncated file?)"; a negative index: read as the last vertex (a PLY
  with UVs baked on, exit 0). Now the face and what is wrong with it;
- a low-poly of collinear triangles: "100% of rays missed ... try larger --front/--rear".
  Now: its triangles have no area, before a ray is cast;
- a speck of a low-poly (1e-30 units) without UVs: xatlas's UVs came out NaN, numpy's
  RuntimeWarning from rasterize.py went to stderr unprefixed, and the bake said "no
  texel covered". Now one line saying xatlas could not unwrap it, and the rasterizer's
  cast of a NaN triangle is silent (np.errstate), its result as before.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_bad_input import (
    HIGH_OBJ,
    QUAD_F,
    QUAD_P,
    QUAD_UV,
    SMALL,
    assert_clean_failure,
    obj_text,
    run_bake,
    run_main,
    write,
)

PLY_HEAD = ("ply\nformat {fmt} 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
            "property float z\n{uv}element face 2\nproperty list uchar int vertex_indices\n"
            "end_header\n")
UV_PROPS = "property float s\nproperty float t\n"


def ply(second_face: list[int], uvs: bool = True, binary: bool = False) -> bytes:
    """The unit quad as a PLY whose second face is `second_face` (the first: 0 1 2)."""
    head = PLY_HEAD.format(fmt="binary_little_endian" if binary else "ascii",
                           uv=UV_PROPS if uvs else "").encode()
    rows = [list(p) + (list(uv) if uvs else []) for p, uv in zip(QUAD_P, QUAD_UV,
                                                                 strict=True)]
    faces = [[0, 1, 2], second_face]
    if binary:
        body = b"".join(struct.pack(f"<{len(r)}f", *r) for r in rows)
        body += b"".join(struct.pack(f"<B{len(f)}i", len(f), *f) for f in faces)
    else:
        body = "".join(" ".join(map(str, r)) + "\n" for r in rows).encode()
        body += "".join(" ".join(map(str, [len(f), *f])) + "\n" for f in faces).encode()
    return head + body


@pytest.fixture
def high(tmp_path) -> Path:
    return write(tmp_path / "high.obj", HIGH_OBJ)


CASES = {
    "empty list": (dict(second_face=[]), "face 2 of 2 has an empty vertex list"),
    "two corners": (dict(second_face=[0, 2]), "face 2 of 2 has 2 corners (a face needs "
                                              "at least 3)"),
    "negative index": (dict(second_face=[0, 2, -1]),
                       "face 2 of 2 refers to vertex -1, outside the file's 4 vertices"),
    "negative index, no UVs": (dict(second_face=[0, 2, -1], uvs=False),
                               "face 2 of 2 refers to vertex -1"),
    "index past the vertices": (dict(second_face=[0, 2, 4]), "face 2 of 2 refers to vertex 4"),
    "negative index, binary": (dict(second_face=[0, 2, -1], binary=True),
                               "face 2 of 2 refers to vertex -1"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_ply_face_problems_are_named(tmp_path, high, capsys, case):
    kwargs, needle = CASES[case]
    low = write(tmp_path / "low.ply", ply(**kwargs))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    line = assert_clean_failure(proc, 2, "low.ply: cannot read low-poly: " + needle,
                                out=tmp_path / "out")
    assert "truncated" not in line


def test_a_low_poly_of_collinear_triangles(tmp_path, high):
    """Every triangle's corners on one line (and one with two corners the same)."""
    positions = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]
    low = write(tmp_path / "line.obj", obj_text(positions, [[0, 1, 2], [0, 2, 3], [1, 1, 3]],
                                                QUAD_UV))
    proc = run_bake(low, high, "-o", tmp_path / "out", *SMALL)
    line = assert_clean_failure(proc, 2, "line.obj", "the low-poly's 3 triangles have no area",
                                out=tmp_path / "out")
    assert "rays missed" not in line


def test_flat_triangles_among_others_are_tolerated(tmp_path, high, capsys):
    positions = [*QUAD_P, [2, 0, 0], [3, 0, 0]]
    low = write(tmp_path / "some.obj", obj_text(positions, [*QUAD_F, [0, 4, 5]],
                                                [*QUAD_UV, [0, 0], [0, 0]]))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    assert proc.returncode == 0, proc.stderr


def test_flat_low_poly_from_the_library():
    """A mesh built in memory gets the same check."""
    from bakecli import BakeSettings, InputError, bake
    from bakecli.mesh.meshio import MeshArrays

    flat = MeshArrays(np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2.0]]), np.array([[0, 1, 2]]),
                      uvs=np.array([[0, 0], [1, 0], [0, 1.0]]))
    high = MeshArrays(np.array([[0, 0, 1], [1, 0, 1], [0, 1, 1.0]]), np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="the low-poly's triangle has no area"):
        bake(flat, high, BakeSettings(size=(8, 8), samples=1))


def test_a_speck_of_a_low_poly_without_uvs(tmp_path, high):
    """1e-30 units across, no UVs: xatlas's UVs come out NaN. One line, no warning even
    at -v (where Python's warnings are shown, prefixed)."""
    low = write(tmp_path / "speck.obj", obj_text(np.array(QUAD_P) * 1e-30, QUAD_F))
    proc = subprocess.run([str(Path(sys.executable).with_name("bakecli")), "-v", "bake",
                           str(low), str(high), "-o", str(tmp_path / "out"), *SMALL],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [proc.stderr.splitlines()[-1]], proc.stderr
    assert "xatlas could not unwrap the low-poly" in proc.stderr
    assert "Warning" not in proc.stderr


def test_rasterizer_is_silent_on_a_nan_triangle():
    """wrap_triangles on a NaN triangle beside a real one: no RuntimeWarning (numpy's
    cast of NaN to int64), and the same result as with the warning let through."""
    from bakecli.rasterize import wrap_triangles

    tris = np.array([[[1, 1], [5, 1], [1, 5]], [[np.nan, 0], [1, 1], [0, 1]],
                     [[14, 14], [18, 14], [14, 18]]], dtype=np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = wrap_triangles(tris, (16, 16))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        tile = np.array([16.0, 16.0])
        lo = tris.min(axis=1)
        base = tris - (np.floor(lo / tile) * tile)[:, None, :]
        span = np.maximum(np.ceil(base.max(axis=1) / tile).astype(np.int64), 1)
    assert list(got[1][:2]) == [0, 1]  # inside: the first two, the NaN one kept as before
    assert (span[:2] == 1).all() and (span[2] == 2).all()
    assert len(got[1]) == 2 + 4  # the third straddles a corner: four copies
    np.testing.assert_array_equal(got[0][0], tris[0])
