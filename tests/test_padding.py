"""Padding: the compiled feature transform against scipy's exact EDT, and the fill."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from bakecli.padding import feature_transform, nearest_filled, pad_maps


@pytest.mark.parametrize("seed", range(20))
def test_feature_transform_matches_scipy_edt(seed):
    rng = np.random.default_rng(seed)
    h, w = (int(x) for x in rng.integers(1, 70, 2))
    filled = rng.random((h, w)) < rng.uniform(0.001, 0.3)
    radius = int(rng.integers(1, 25))
    src_r, src_c, d2 = feature_transform(filled, radius)
    dist = ndimage.distance_transform_edt(~filled) if filled.any() else np.full((h, w), np.inf)
    within = dist <= radius
    assert np.array_equal(d2 >= 0, within)
    assert np.allclose(np.sqrt(d2[within]), dist[within])  # exactly the nearest distance
    yy, xx = np.nonzero(within)
    assert filled[src_r[within], src_c[within]].all()  # the source is a filled texel
    assert np.array_equal((src_r[within] - yy) ** 2 + (src_c[within] - xx) ** 2, d2[within])


def test_bands_give_the_same_sources_as_one_pass():
    rng = np.random.default_rng(7)
    filled = rng.random((300, 90)) < 0.02
    rows, cols, (sr, sc) = nearest_filled(filled, 9)
    parts = [nearest_filled(filled, 9, r0, min(300, r0 + 64)) for r0 in range(0, 300, 64)]
    rows2 = np.concatenate([p[0] for p in parts])
    cols2 = np.concatenate([p[1] for p in parts])
    d_one = (rows - sr) ** 2 + (cols - sc) ** 2
    d_band = np.concatenate([(p[0] - p[2][0]) ** 2 + (p[1] - p[2][1]) ** 2 for p in parts])
    order_one = np.lexsort((cols, rows))
    order_band = np.lexsort((cols2, rows2))
    assert np.array_equal(rows[order_one], rows2[order_band])
    assert np.array_equal(d_one[order_one], d_band[order_band])


def test_pad_maps_fills_radius_with_nearest_island_values():
    filled = np.zeros((40, 40), bool)
    filled[10:20, 10:20] = True
    value = np.zeros((40, 40, 3), np.float32)
    value[10:20, 10:20] = np.arange(100, dtype=np.float32).reshape(10, 10, 1)
    pad_maps([value], filled, 3, threads=2)
    assert value[9, 15, 0] == value[10, 15, 0]  # straight above the island edge
    assert value[15, 22, 0] == value[15, 19, 0]  # 3 texels right of the edge
    assert value[15, 23, 0] == 0  # 4 texels away: beyond the radius
    assert value[7, 7, 0] == 0  # the corner diagonal is sqrt(18) > 3 away
    assert value[8, 8, 0] == value[10, 10, 0]  # sqrt(8) <= 3


def test_pad_maps_takes_a_nearest_filled_texel_in_every_band(monkeypatch):
    # several bands (small BAND_ROWS), a 3-channel and a 1-channel map: every texel within
    # the radius takes the value of a filled texel at the exact Euclidean distance
    from scipy.ndimage import distance_transform_edt

    from bakecli import padding

    monkeypatch.setattr(padding, "BAND_ROWS", 16)
    rng = np.random.default_rng(3)
    filled = rng.random((100, 70)) < 0.01
    ids = np.arange(1, filled.size + 1, dtype=np.float32).reshape(filled.shape)
    height = np.where(filled, ids, 0).astype(np.float32)
    rgb = np.repeat(height[..., None], 3, axis=2) * np.array([1, 2, 3], np.float32)
    radius = 6
    pad_maps([rgb, height], filled, radius, threads=2)
    dist = distance_transform_edt(~filled)
    near = (~filled) & (dist <= radius)
    assert np.all(height[(~filled) & (dist > radius)] == 0)
    src = height[near].astype(np.int64) - 1  # the filled texel each one copied
    assert np.all(src >= 0) and np.all(filled.ravel()[src])
    sr, sc = np.divmod(src, filled.shape[1])
    rr, cc = np.nonzero(near)
    assert np.allclose(np.hypot(rr - sr, cc - sc), dist[near])
    assert np.array_equal(rgb[..., 1], 2 * height) and np.array_equal(rgb[..., 2], 3 * height)
