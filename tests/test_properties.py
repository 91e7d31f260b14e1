"""Property-based tests (hypothesis): random small meshes and UV layouts.

For a few random triangles (random 3D positions and UVs, degenerate ones included:
repeated corners, collinear corners, UVs outside [0, 1]) baked at random sizes of
8-64 texels a side:

- the library bakes, or raises `InputError` / `BakeFailed`, never anything else;
- every normal-map texel a ray hit holds a unit vector, in memory and in the written EXR
  (|n| within 1e-3 of 1);
- at 1 sample per texel, the coverage mask equals a slow, obvious reference: texel
  centre (j + 0.5, i + 0.5) inside some UV triangle, by a point-in-triangle test against
  every triangle and every whole-tile shift of it (UVs wrap), ignoring centres within
  1e-6 texels of a triangle edge (where either answer is right).

The high-poly is the low-poly itself, raised by a small random offset along z, so rays
from non-degenerate triangles hit something.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from bakecli import BakeFailed, BakeSettings, InputError, bake
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays

EDGE_TOLERANCE = 1e-6  # texels

coord = st.floats(-1.0, 1.0, allow_nan=False, width=32)
uv_in = st.floats(0.0, 1.0, allow_nan=False, width=32)
uv_any = st.floats(-1.5, 2.5, allow_nan=False, width=32)


@st.composite
def triangle(draw, uv_value) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) positions and (3, 2) UVs of one triangle, sometimes degenerate."""
    p = np.array([[draw(coord) for _ in range(3)] for _ in range(3)], float)
    uv = np.array([[draw(uv_value) for _ in range(2)] for _ in range(3)], float)
    kind = draw(st.sampled_from(["plain", "plain", "plain", "repeat_p", "line_p",
                                 "repeat_uv", "line_uv", "axis_uv"]))
    if kind == "repeat_p":
        p[2] = p[draw(st.integers(0, 1))]
    elif kind == "line_p":
        p[2] = p[0] + draw(st.floats(-2, 2, width=32)) * (p[1] - p[0])
    elif kind == "repeat_uv":
        uv[2] = uv[draw(st.integers(0, 1))]
    elif kind == "line_uv":
        uv[2] = uv[0] + draw(st.floats(-2, 2, width=32)) * (uv[1] - uv[0])
    elif kind == "axis_uv":  # corners on texel-grid values: edges through texel centres
        uv = np.round(uv * 16) / 16
    return p, uv


@st.composite
def layout(draw, uv_value=uv_in) -> tuple[MeshArrays, MeshArrays, tuple[int, int]]:
    """(low, high, (W, H)): 1-4 separate triangles, high = low raised along z."""
    tris = draw(st.lists(triangle(uv_value), min_size=1, max_size=4))
    p = np.concatenate([t[0] for t in tris])
    uv = np.concatenate([t[1] for t in tris])
    faces = np.arange(len(p)).reshape(-1, 3)
    low = MeshArrays(p, faces, None, uv)
    lift = draw(st.floats(-0.01, 0.01))
    high = MeshArrays(p + [0.0, 0.0, lift], faces.copy())
    size = (draw(st.integers(8, 64)), draw(st.integers(8, 64)))
    return low, high, size


def reference_coverage(uvs: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """(covered, ambiguous) (H, W) bool masks, the slow obvious way.

    uvs : (F, 3, 2) per-corner UVs, v up. A texel centre is covered when it lies inside
    (or on) a triangle shifted by whole tiles (repeat addressing); it is ambiguous when it
    lies within EDGE_TOLERANCE texels of an edge of any shifted triangle.
    """
    w, h = size
    cx, cy = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)  # (H, W) texel centres
    covered = np.zeros((h, w), bool)
    near = np.zeros((h, w), bool)
    for tri in uvs:
        xy = np.stack([tri[:, 0] * w, (1.0 - tri[:, 1]) * h], axis=1)  # texel coordinates
        lo = np.floor(xy.min(axis=0) / [w, h]).astype(int)
        hi = np.floor(xy.max(axis=0) / [w, h]).astype(int)
        for sx in range(lo[0], hi[0] + 1):
            for sy in range(lo[1], hi[1] + 1):
                a, b, c = xy - [sx * w, sy * h]
                # signed areas of the centre with each edge: all of one sign = inside
                d = [(q[0] - p[0]) * (cy - p[1]) - (q[1] - p[1]) * (cx - p[0])
                     for p, q in ((a, b), (b, c), (c, a))]
                inside = ((d[0] >= 0) & (d[1] >= 0) & (d[2] >= 0)) | (
                    (d[0] <= 0) & (d[1] <= 0) & (d[2] <= 0))
                area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
                if area2 != 0:  # a zero-area triangle is a segment or a point: all edge
                    covered |= inside
                for p, q in ((a, b), (b, c), (c, a)):
                    near |= _segment_distance(cx, cy, p, q) < EDGE_TOLERANCE
    return covered, near


def _segment_distance(x: np.ndarray, y: np.ndarray, p: np.ndarray, q: np.ndarray
                      ) -> np.ndarray:
    """Distance of the points (x, y) to the segment pq."""
    d = q - p
    length2 = float(d @ d)
    t = 0.0 if length2 == 0 else np.clip(((x - p[0]) * d[0] + (y - p[1]) * d[1]) / length2,
                                          0.0, 1.0)
    return np.hypot(x - (p[0] + t * d[0]), y - (p[1] + t * d[1]))


def _bake_or_refuse(low, high, bake_settings, out_dir=None):
    """(result, None) for a bake, (None, error) for a clean refusal; any other exception
    fails the test."""
    try:
        result = bake(low, high, bake_settings, out_dir=out_dir)
    except (InputError, BakeFailed) as exc:
        event(f"refused: {type(exc).__name__}: {str(exc).split('(')[0][:48]}")
        return None, exc
    event("baked, some texels hit" if result.hit.any() else "baked, no texel hit")
    return result, None


def _check_coverage(low, high, size, maps) -> None:
    expected, ambiguous = reference_coverage(low.uvs[low.faces], size)
    result, error = _bake_or_refuse(low, high, BakeSettings(size=size, samples=1, maps=maps))
    if result is None:
        if "no texel of the map is covered" in str(error):
            assert not (expected & ~ambiguous).any()
        return  # otherwise every ray missed: there is no result to compare
    differ = (result.covered != expected) & ~ambiguous
    assert not differ.any(), np.argwhere(differ)[:5]


#: ~30 examples per property keep the file at a few seconds. Under CI (the CI variable set)
#: the examples are derandomised, so a build is reproducible; locally each run explores
#: new ones (and hypothesis replays any failure it found from .hypothesis/).
PROPERTY = settings(max_examples=30, deadline=None, derandomize=bool(os.environ.get("CI")),
                    suppress_health_check=[HealthCheck.too_slow])


@PROPERTY
@given(layout(uv_any), st.sampled_from([1, 4]))
def test_bakes_or_refuses_cleanly_with_unit_normals(case, samples):
    low, high, size = case
    with tempfile.TemporaryDirectory() as out:
        result, _ = _bake_or_refuse(low, high, BakeSettings(size=size, samples=samples,
                                                            padding=1), out_dir=out)
        if result is None:
            return
        hit = result.hit
        for name in ("normal-object", "normal-tangent"):
            n = result.maps[name]
            assert np.isfinite(n).all()
            np.testing.assert_allclose(np.linalg.norm(n[hit], axis=1), 1.0, atol=1e-3,
                                       err_msg=name)
            stored = read_map(Path(out) / f"mesh_{name.replace('-', '_')}.exr")
            assert stored.is_float and stored.encoding == "encoded"
            np.testing.assert_allclose(np.linalg.norm(stored.values[hit].astype(np.float64),
                                                      axis=1), 1.0, atol=1e-3, err_msg=name)
        assert np.isfinite(result.maps["height"]).all()


@PROPERTY
@given(layout(uv_in))
def test_coverage_matches_reference_rasterisation(case):
    low, high, size = case
    _check_coverage(low, high, size, ("normal-object",))


@PROPERTY
@given(layout(uv_any))
def test_coverage_matches_reference_with_wrapped_uvs(case):
    low, high, size = case
    _check_coverage(low, high, size, ("height",))


@settings(max_examples=15, deadline=None, derandomize=bool(os.environ.get("CI")))
@given(layout(uv_in), st.sampled_from(["positions", "uvs"]), st.integers(0, 11))
def test_non_finite_values_are_input_errors(case, what, index):
    """A NaN anywhere in an in-memory mesh is an InputError, like one read from a file."""
    low, high, size = case
    arr = low.positions if what == "positions" else low.uvs
    arr[index % len(arr), 0] = np.nan
    try:
        bake(low, high, BakeSettings(size=size, samples=1, maps=("height",)))
    except InputError as exc:
        assert "NaN or infinite" in str(exc)
    else:
        raise AssertionError("a NaN was baked")


def test_mesh_without_faces_is_an_input_error():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0]], float)
    good = MeshArrays(p, [[0, 1, 2]], None, p[:, :2])
    empty = MeshArrays(p, np.zeros((0, 3), int), None, p[:, :2])
    for low, high, role in ((empty, good, "low-poly"), (good, empty, "high-poly")):
        try:
            bake(low, high, BakeSettings(size=(16, 16), samples=1))
        except InputError as exc:
            assert f"{role} has no triangles" in str(exc)
        else:
            raise AssertionError("a mesh without faces was baked")
