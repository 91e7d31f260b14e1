"""The direct Embree binding (bakecli.embree) against embreex's own API and ray geometry.

The binding reads Embree's RTCRayHit by byte offsets and shares our buffers with it, so
these tests pin the layout down: same hits as embreex on random rays, hit points that lie
on the reported triangle at the reported barycentrics, and tnear/tfar honoured.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bakecli import embree
from bakecli.raycast import HighScene


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(4)
    return np.asarray(m.vertices), np.asarray(m.faces)


def random_rays(n, seed=0):
    rng = np.random.default_rng(seed)
    origins = rng.normal(size=(n, 3)) * 2.0
    target = rng.normal(size=(n, 3)) * 0.3
    dirs = target - origins
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return origins.astype(np.float32), dirs.astype(np.float32)


def test_direct_binding_is_available():
    assert embree.available()


def test_direct_hits_equal_embreex_hits(sphere, monkeypatch):
    verts, faces = sphere
    origins, dirs = random_rays(20000)
    tmax = np.full(len(origins), 10.0, np.float32)
    direct = HighScene(verts, faces, center=np.zeros(3)).cast(origins, dirs, tmax)
    monkeypatch.setattr(embree, "available", lambda: False)
    fallback = HighScene(verts, faces, center=np.zeros(3))
    assert fallback._direct is None  # really the embreex path
    ref = fallback.cast(origins, dirs, tmax)
    assert (direct.face >= 0).mean() > 0.5
    assert np.array_equal(direct.face, ref.face)
    hit = ref.face >= 0
    assert np.allclose(direct.t[hit], ref.t[hit], atol=1e-6)
    assert np.allclose(direct.u[hit], ref.u[hit], atol=1e-6)
    assert np.allclose(direct.v[hit], ref.v[hit], atol=1e-6)


def test_hit_point_lies_at_the_reported_barycentrics(sphere):
    verts, faces = sphere
    origins, dirs = random_rays(5000, seed=1)
    hits = HighScene(verts, faces).cast(origins, dirs, np.full(len(origins), 10.0, np.float32))
    hit = hits.face >= 0
    p = origins[hit] + hits.t[hit, None] * dirs[hit]
    tri = verts[faces[hits.face[hit]]]
    u, v = hits.u[hit, None], hits.v[hit, None]
    q = (1 - u - v) * tri[:, 0] + u * tri[:, 1] + v * tri[:, 2]
    assert np.abs(p - q).max() < 1e-5


def test_tfar_bounds_the_ray_and_tnear_skips_the_first_surface():
    # two parallel squares at z = 0 and z = -1, rays straight down from z = 1
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    verts = np.concatenate([quad, quad - [0, 0, 1]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    scene = embree.Scene(verts.astype(np.float32), faces)
    n = 4
    o = np.tile(np.array([[0.1, 0.2, 1.0]], np.float32), (n, 1))
    d = np.tile(np.array([[0, 0, -1]], np.float32), (n, 1))
    tnear = np.array([0, 0, 1.5, 0], np.float32)
    tfar = np.array([10, 0.5, 10, 1.5], np.float32)
    prim = np.empty(n, np.int64)
    t = np.zeros(n, np.float32)
    u = np.zeros(n, np.float32)
    v = np.zeros(n, np.float32)
    scene.intersect(o, d, tnear, tfar, prim, t, u, v, np.zeros(n, bool))
    assert prim[0] in (0, 1) and t[0] == pytest.approx(1.0)  # the upper square
    assert prim[1] == -1  # tfar 0.5 stops short of it
    assert prim[2] in (2, 3) and t[2] == pytest.approx(2.0)  # tnear 1.5 passes the upper
    assert prim[3] in (0, 1)
