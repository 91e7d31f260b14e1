"""The hit-attribute mechanism (bakecli/hitattrs.py): a per-corner attribute of the
high-poly interpolated at each primary hit with Embree's (u, v) on the hit triangle.

A test-only kind (registered for the test's duration) interpolates the high-poly's own
vertex positions, object space, so every hit's value is the hit point itself: on the
height field, straight down from the texel's sample, (x, y) is the sample's UV and z the
high-poly's (piecewise linear) surface there. The kernels are compared with the numpy
reference (`interpolate_at_hits`), and the fused pass with the staged path, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from analytic import bumpy_sphere_pair, heightfield_pair

import bakecli
from bakecli import maps, settings, tilepass, tiles
from bakecli.hitattrs import CornerValues, hit_attributes, interpolate_at_hits
from bakecli.maps.codecs import UNIT
from bakecli.maps.kind import HIT_ATTRIBUTE, MEAN, MapKind
from bakecli.shading import accumulate_samples


def corner_positions(high, _settings) -> CornerValues:
    """The high-poly's vertex positions at its face corners, object units."""
    return CornerValues(high.positions[high.faces].astype(np.float32), {"units": "xyz"})


XYZ = MapKind(name="test-xyz", file_name="test_xyz", order=999, summary="test",
              channels=3, codec=UNIT, background=(0.0, 0.0, 0.0), sample=HIT_ATTRIBUTE,
              combine=MEAN, corner_values=corner_positions, attribute="test-xyz")
XYZ_AGAIN = MapKind(name="test-xyz-again", file_name="test_xyz_again", order=1000,
                    summary="test", channels=3, codec=UNIT, background=(0.0, 0.0, 0.0),
                    sample=HIT_ATTRIBUTE, combine=MEAN, corner_values=corner_positions,
                    attribute="test-xyz")


@pytest.fixture
def xyz_kind(monkeypatch):
    for kind in (XYZ, XYZ_AGAIN):
        monkeypatch.setitem(maps.KINDS, kind.name, kind)
    monkeypatch.setattr(settings, "MAP_NAMES", (*settings.MAP_NAMES, XYZ.name,
                                                XYZ_AGAIN.name))


def test_a_hit_attribute_kind_is_declared_with_its_function():
    with pytest.raises(ValueError, match="corner_values"):
        MapKind(name="x", file_name="x", order=1, summary="", channels=1, codec=UNIT,
                background=(0.0,), sample=HIT_ATTRIBUTE, combine=MEAN)
    assert XYZ.sample_key == "hit-attribute:test-xyz" == XYZ_AGAIN.sample_key


def test_the_interpolated_position_is_the_hit_point(xyz_kind):
    low, high, height, _ = heightfield_pair(n=101)
    size = 64
    result = bakecli.bake(low, high, bakecli.BakeSettings(
        size=size, samples=1, maps=("test-xyz", "height", "test-xyz-again"), padding=0))
    xyz = result.maps["test-xyz"]
    assert np.array_equal(xyz, result.maps["test-xyz-again"])  # one attribute, shared
    hit = result.hit
    assert hit.sum() == size * size
    # one sample per texel, at its centre (rasterize.sample_offsets(1))
    col, row = np.meshgrid(np.arange(size), np.arange(size))
    u = (col + 0.5) / size
    v = 1.0 - (row + 0.5) / size
    assert np.abs(xyz[..., 0] - u).max() < 2e-6
    assert np.abs(xyz[..., 1] - v).max() < 2e-6
    # z: the hit on the tessellated surface = the height map's value (a second measure)
    assert np.abs(xyz[..., 2] - result.maps["height"]).max() < 2e-6
    # and the analytic surface within the tessellation's error (grid step 0.012)
    assert np.abs(xyz[..., 2] - height(u, v)).max() < 2e-3
    assert result.stats["timings"]["attributes"] >= 0.0  # its cost is counted


def test_the_kernel_adds_what_the_numpy_reference_interpolates():
    rng = np.random.default_rng(3)
    n_faces, n, n_tex = 50, 4000, 300
    table = rng.normal(size=(n_faces, 3, 4)).astype(np.float32)
    hit_face = rng.integers(-1, n_faces, n)
    u = rng.random(n).astype(np.float32)
    v = (rng.random(n) * (1 - u)).astype(np.float32)
    texel = rng.integers(0, n_tex, n)
    sums = np.zeros((n_tex, 4), np.float32)
    count = np.zeros(n_tex, np.int32)
    frames = np.zeros((1, 3, 3), np.float32)
    accumulate_samples(texel, np.zeros(n, np.int64), np.zeros((n, 2), np.float32),
                       hit_face, u, v, np.zeros(n, np.float32),
                       np.zeros((n_faces, 3, 3), np.float32), frames, None, None, None, {},
                       count, attr_table=table, attr_sums=sums)
    ok = hit_face >= 0
    want = np.zeros((n_tex, 4))
    np.add.at(want, texel[ok], interpolate_at_hits(table, hit_face[ok], u[ok], v[ok]))
    assert np.array_equal(count, np.bincount(texel[ok], minlength=n_tex))
    assert np.abs(sums - want).max() < 1e-5 * max(1.0, np.abs(want).max())


def test_fused_pass_and_staged_path_interpolate_alike(xyz_kind, monkeypatch):
    low, high, _, _ = bumpy_sphere_pair()
    calls = []
    real = tilepass.bake_tile

    def spy(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(tilepass, "bake_tile", spy)
    st = bakecli.BakeSettings(size=96, samples=4, maps=("test-xyz", "normal-tangent"))
    out = {}
    for fused in (True, False):
        monkeypatch.setattr(tiles, "FUSED_PASS", fused)
        calls.clear()
        out[fused] = bakecli.bake(low, high, st)
        assert bool(calls) == fused
    for name in out[True].maps:
        assert np.array_equal(out[True].maps[name], out[False].maps[name]), name
    # the hit points lie on the high-poly: radius within its bumps (1 +- 0.03)
    r = np.linalg.norm(out[True].maps["test-xyz"][out[True].hit], axis=-1)
    assert 0.96 < r.min() and r.max() < 1.04


def test_the_file_records_what_the_kind_measured(xyz_kind, tmp_path):
    low, high, _, _ = heightfield_pair(n=21)
    st = bakecli.BakeSettings(size=16, maps=("test-xyz",))
    assert hit_attributes(high, (XYZ,), st).records == {"test-xyz": {"units": "xyz"}}
    result = bakecli.bake(low, high, st, out_dir=tmp_path, keep_maps=False)
    from bakecli.imagefile import read_header

    assert read_header(result.files[0]).meta["bakecli:units"] == "xyz"


def test_corner_values_of_the_wrong_shape_are_refused():
    low, high, _, _ = heightfield_pair(n=11)
    bad = MapKind(name="bad", file_name="bad", order=1, summary="", channels=2, codec=UNIT,
                  background=(0.0, 0.0), sample=HIT_ATTRIBUTE, combine=MEAN,
                  corner_values=corner_positions, attribute="bad")
    with pytest.raises(ValueError, match="shape"):
        hit_attributes(high, (bad,), bakecli.BakeSettings())
