"""The position map (bakecli/maps/kinds/position.py): the hit point in object space,
normalised to a recorded box, decoded back to object units.

Truth without the bake: where the high-poly is the low-poly itself, a texel's ray (along
the face normal) hits the low-poly's own surface at the texel's sample, so the hit point
is the low-poly triangle's point at the sample's UV: barycentrics in UV, the same weights
on the 3-D corners, computed here in numpy. On a tilted plane under a flat quad the
vertical rays hit (u, v, a u + b v + c). The decoded maps (through `read_map` and the
file's own decode terms) must lie within 1e-4 of the high-poly's bounding-box diagonal
of those points, in 32-bit EXR and in 16-bit PNG.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from analytic import grid_mesh, rounded_box_pair, unit_quad

from bakecli import BakeSettings, bake
from bakecli.imagefile import read_header
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays

SIZE = 256


def expected_points(low: MeshArrays, size: int) -> tuple[np.ndarray, np.ndarray]:
    """((H, W, 3) the low-poly's surface point at each texel centre, (H, W) bool: the
    centre lies inside a UV triangle, not within a thousandth of a texel of its edge)."""
    col, row = np.meshgrid(np.arange(size), np.arange(size))
    u = (col + 0.5) / size
    v = 1.0 - (row + 0.5) / size
    points = np.zeros((size, size, 3))
    inside = np.zeros((size, size), bool)
    eps = 1e-3 / size
    for f in low.faces:
        (u0, v0), (u1, v1), (u2, v2) = low.uvs[f]
        det = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
        if abs(det) < 1e-15:
            continue
        b1 = ((u - u0) * (v2 - v0) - (u2 - u0) * (v - v0)) / det
        b2 = ((u1 - u0) * (v - v0) - (u - u0) * (v1 - v0)) / det
        b0 = 1 - b1 - b2
        tol = eps * 10 / max(abs(det) ** 0.5, 1e-9)
        sel = (b0 > tol) & (b1 > tol) & (b2 > tol)
        p = low.positions[f]
        points[sel] = (b0[sel, None] * p[0] + b1[sel, None] * p[1] + b2[sel, None] * p[2])
        inside |= sel
    return points, inside


def diagonal(mesh: MeshArrays) -> float:
    return float(np.linalg.norm(mesh.positions.max(0) - mesh.positions.min(0)))


def cube() -> MeshArrays:
    low = rounded_box_pair()[0]
    return low


def sphere_low() -> MeshArrays:
    s = trimesh.creation.icosphere(2, radius=1.5)
    return MeshArrays(np.asarray(s.vertices) + [3.0, -2.0, 10.0], np.asarray(s.faces))


@pytest.mark.parametrize("fmt", [dict(format="exr", bit_depth=32),
                                 dict(format="png", bit_depth=16)], ids=["exr32", "png16"])
@pytest.mark.parametrize("shape", ["cube", "sphere"])
def test_position_decodes_to_the_hit_points(shape, fmt, tmp_path):
    mesh = cube() if shape == "cube" else sphere_low()
    result = bake(mesh, mesh, BakeSettings(size=SIZE, samples=1, maps=("position",),
                                           padding=0, **fmt), out_dir=tmp_path,
                  keep_maps=False)
    low = result.low  # with the UVs it was baked with (the sphere is unwrapped)
    want, inside = expected_points(low, SIZE)
    m = read_map(result.files[0])
    assert m.kind == "scaled" and m.units == "object units"
    assert inside.sum() > 0.3 * SIZE * SIZE
    err = np.linalg.norm(m.values[inside] - want[inside], axis=1)
    assert err.max() < 1e-4 * diagonal(mesh), err.max()
    # the recorded box is the high-poly's bounding box
    box = json.loads(read_header(result.files[0]).meta["bakecli:position_box"])
    assert np.allclose(box, [*mesh.positions.min(0), *mesh.positions.max(0)])


def tilted_plane() -> tuple[MeshArrays, MeshArrays, tuple[float, float, float]]:
    a, b, c = 0.3, -0.2, 0.05
    x, y, faces = grid_mesh(9, -0.2, 1.2)
    high = MeshArrays(np.stack([x, y, a * x + b * y + c], 1), faces)
    return unit_quad(), high, (a, b, c)


@pytest.mark.parametrize("samples", [1, 4])
def test_position_on_a_tilted_plane(samples):
    low, high, (a, b, c) = tilted_plane()
    result = bake(low, high, BakeSettings(size=128, samples=samples, maps=("position",),
                                          padding=0, front=0.5, rear=0.5))
    col, row = np.meshgrid(np.arange(128), np.arange(128))
    u = (col + 0.5) / 128
    v = 1.0 - (row + 0.5) / 128
    want = np.stack([u, v, a * u + b * v + c], -1)
    lo, hi = high.positions.min(0), high.positions.max(0)
    got = result.maps["position"] * (hi - lo) + lo  # the stored values, decoded
    err = np.linalg.norm(got - want, axis=-1)
    # the mean of a texel's sample points on a plane is its centre's point
    assert err.max() < 1e-4 * diagonal(high), err.max()


def test_a_given_box_decodes_outside_it_in_exr_and_clamps_in_png(tmp_path):
    low, high, (a, b, c) = tilted_plane()
    box = (0.25, 0.25, -1.0, 0.75, 0.75, 1.0)  # x, y of the hits run from 0 to 1
    files = {}
    for fmt in ("exr", "png"):
        r = bake(low, high, BakeSettings(size=64, samples=1, maps=("position",), padding=0,
                                         front=0.5, rear=0.5, format=fmt,
                                         position_box=box),
                 out_dir=tmp_path / fmt, keep_maps=False)
        files[fmt] = read_map(r.files[0])
    col = (np.arange(64) + 0.5) / 64
    exr = files["exr"].values
    assert np.allclose(exr[0, :, 0], col, atol=1e-5)  # beyond 0.25..0.75, unclamped
    png = files["png"].values
    assert np.allclose(png[0, :, 0], np.clip(col, 0.25, 0.75), atol=1e-4)


def test_a_flat_high_poly_axis_reads_one_half():
    low, high, _ = tilted_plane()
    flat = MeshArrays(high.positions * [1, 1, 0], high.faces)
    result = bake(low, flat, BakeSettings(size=32, samples=1, maps=("position",), padding=0,
                                          front=0.5, rear=0.5))
    z = result.maps["position"][..., 2]
    assert np.allclose(z, 0.5)
    assert result.recorded["position"]["value_scale"][2] == pytest.approx(1.4)


def test_position_box_option_is_checked():
    from bakecli.errors import InputError

    for bad in ("1,2,3", "0,0,0,1,1,0", "0,0,0,1,1,nan", "a,b,c,d,e,f"):
        with pytest.raises(InputError, match="--position-box"):
            BakeSettings(position_box=bad)
    assert BakeSettings(position_box="0,0,0,1,2,3").position_box == (0, 0, 0, 1, 2, 3)
    # only a bake with a position map records it in its settings
    assert "position_box" not in BakeSettings().to_json()
    assert "position_box" in BakeSettings(maps=("position",)).to_json()
