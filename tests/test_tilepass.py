"""The fused tile pass (bakecli/tilepass.py) against the staged path it replaces.

Both make the same rays from the same samples, trace them in the same packets and shade
them with the same compiled functions in the same order, so every map must agree bit
for bit, whatever the settings the fused pass accepts. A test also checks that an
ordinary bake really takes the fused pass (and a bake that needs the staged path, such
as --hit nearest, does not).
"""

from __future__ import annotations

import numpy as np
import pytest
from analytic import bumpy_sphere_pair, heightfield_pair, rounded_box_pair

import bakecli
from bakecli import tilepass, tiles

CASES = {
    "heightfield-4spp": dict(size=128, samples=4),
    "sphere-9spp-ydown": dict(size=96, samples=9, y_down=True),
    "box-1spp-per-vertex": dict(size=128, samples=1, bitangent="per-vertex"),
    "sphere-height-only": dict(size=64, samples=16, maps=("height",)),
    "box-object-only": dict(size=64, samples=4, maps=("normal-object",)),
}


def _bake(pair, settings, *, fused: bool, monkeypatch):
    low, high = pair[0], pair[1]
    monkeypatch.setattr(tiles, "FUSED_PASS", fused)
    calls = []
    real = tilepass.bake_tile

    def spy(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(tilepass, "bake_tile", spy)
    result = bakecli.bake(low, high, bakecli.BakeSettings(**settings))
    return result, len(calls)


@pytest.fixture(scope="module")
def pairs():
    return {"heightfield": heightfield_pair(n=101), "sphere": bumpy_sphere_pair(),
            "box": rounded_box_pair()}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fused_pass_equals_staged_path_bit_for_bit(case, pairs, monkeypatch):
    settings = CASES[case]
    pair = pairs[case.split("-")[0]]
    fused, n_fused = _bake(pair, settings, fused=True, monkeypatch=monkeypatch)
    staged, n_staged = _bake(pair, settings, fused=False, monkeypatch=monkeypatch)
    assert n_fused > 0 and n_staged == 0  # each bake really took its path
    assert fused.stats["rays"] == staged.stats["rays"] > 0
    assert fused.stats["rays_missed"] == staged.stats["rays_missed"]
    assert fused.stats["height_min"] == staged.stats["height_min"]
    assert fused.stats["height_max"] == staged.stats["height_max"]
    assert np.array_equal(fused.covered, staged.covered)
    assert np.array_equal(fused.hit, staged.hit)
    assert set(fused.maps) == set(settings.get("maps", fused.maps))
    for name in fused.maps:
        assert np.array_equal(fused.maps[name], staged.maps[name]), name


def test_misses_are_counted_alike(pairs, monkeypatch):
    # rays too short to reach the bumps everywhere: some miss, in both paths alike
    settings = dict(size=64, samples=4, front=0.001, rear=0.001)
    fused, _ = _bake(pairs["sphere"], settings, fused=True, monkeypatch=monkeypatch)
    staged, _ = _bake(pairs["sphere"], settings, fused=False, monkeypatch=monkeypatch)
    assert 0 < fused.stats["rays_missed"] < fused.stats["rays"]
    assert fused.stats["rays_missed"] == staged.stats["rays_missed"]
    for name in fused.maps:
        assert np.array_equal(fused.maps[name], staged.maps[name]), name


def test_hit_rules_that_need_the_staged_path_take_it(pairs, monkeypatch):
    _, n = _bake(pairs["box"], dict(size=32, samples=1, hit="nearest"), fused=True,
                 monkeypatch=monkeypatch)
    assert n == 0
    _, n = _bake(pairs["box"], dict(size=32, samples=1, ignore_backfaces=True), fused=True,
                 monkeypatch=monkeypatch)
    assert n == 0


def test_embreex_fallback_bakes_the_same_maps(pairs, monkeypatch):
    # without the bundled library (another wheel layout) bakes go through embreex's own
    # API and the staged path: same coverage, same values up to float rounding
    from bakecli import embree

    settings = dict(size=96, samples=4)
    fused, n_fused = _bake(pairs["sphere"], settings, fused=True, monkeypatch=monkeypatch)
    monkeypatch.setattr(embree, "available", lambda: False)
    fallback, n_fallback = _bake(pairs["sphere"], settings, fused=True,
                                 monkeypatch=monkeypatch)
    assert n_fused > 0 and n_fallback == 0
    assert fused.stats["rays"] == fallback.stats["rays"]
    assert fused.stats["rays_missed"] == fallback.stats["rays_missed"] == 0
    assert np.array_equal(fused.hit, fallback.hit)
    for name in fused.maps:
        assert np.allclose(fused.maps[name], fallback.maps[name], atol=2e-5), name


def _bake_two_triangles(positions):
    """Bake two triangles (6 corner positions) onto themselves at 8x8, 4 samples; only the
    second triangle has UV area (half the map), as in the property tests' examples."""
    from bakecli.mesh.meshio import MeshArrays

    positions = np.array(positions, float)
    faces = np.arange(6).reshape(2, 3)
    uvs = np.zeros((6, 2))
    uvs[4], uvs[5] = (1, 0), (0, 1)
    part = np.zeros(2, np.int32)
    low = MeshArrays(positions, faces, None, uvs, part, ["mesh"], "")
    high = MeshArrays(positions, faces, None, None, part, ["mesh"], "")
    return bakecli.bake(low, high, bakecli.BakeSettings(size=8, samples=4, padding=1))


def test_samples_that_cancel_on_a_fold_give_the_neutral_tangent_normal():
    # found by tests/test_properties.py: a low-poly triangle whose smooth normals run
    # from -Y through zero to +Y (it shares two corners with an opposite-facing one).
    # Its tangent frames flip across the fold, so a texel straddling it has tangent-space
    # samples that cancel exactly; it must still get a unit normal, the neutral (0, 0, 1)
    result = _bake_two_triangles([[0, 0, 1], [0, 0, 0], [-1, 0, 0], [-0.5, 0, 0],
                                  [0, 0, 0], [0, 0, 1]])
    tangent = result.maps["normal-tangent"][result.hit]
    assert result.hit.sum() > 10
    assert np.allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-6)
    neutral = np.all(tangent == (0.0, 0.0, 1.0), axis=1)
    assert 0 < neutral.sum() < len(tangent)  # the fold texels, and only those


def test_object_normals_that_cancel_get_a_unit_normal():
    # found by tests/test_properties.py: two coincident high-poly faces facing opposite
    # ways, hit in equal numbers by one texel's rays, sum to a zero normal; the texel
    # must still get a unit one (the low-poly's shading normal there)
    result = _bake_two_triangles([[0, 0, 1], [0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 0],
                                  [1, 0, 0.046875]])
    normals = result.maps["normal-object"][result.hit]
    assert result.hit.sum() > 0
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)


def test_8_ray_packets_bake_what_16_ray_packets_do(pairs, monkeypatch):
    # a CPU without AVX-512 traces 8-ray packets (embree.packet_width); this machine's
    # default is 16, so the 8-wide path is forced here: same maps, bit for bit
    from bakecli import embree

    settings = dict(size=96, samples=4)
    wide, _ = _bake(pairs["box"], settings, fused=True, monkeypatch=monkeypatch)
    monkeypatch.setattr(embree, "packet_width", lambda: 8)
    narrow, n = _bake(pairs["box"], settings, fused=True, monkeypatch=monkeypatch)
    staged, _ = _bake(pairs["box"], settings, fused=False, monkeypatch=monkeypatch)
    assert n > 0 and narrow.stats["rays"] == wide.stats["rays"] > 0
    for name in wide.maps:
        assert np.array_equal(narrow.maps[name], wide.maps[name]), name
        assert np.array_equal(staged.maps[name], wide.maps[name]), name
