"""tiles.py: the tile stage's one tracing entry (`Tracer.trace`) and what the tiles record
beside the maps (--debug-rays reach), against closed forms and across the two paths."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from analytic import rounded_box_pair, unit_quad

import bakecli
from bakecli.mesh.meshio import MeshArrays


def _quad_at(z: float, margin: float = 0.0) -> MeshArrays:
    q = unit_quad()
    p = q.positions.copy()
    p[:, :2] = (p[:, :2] - 0.5) * (1 + 2 * margin) + 0.5
    p[:, 2] = z
    return MeshArrays(p, q.faces, q.normals, q.uvs)


@pytest.mark.parametrize("cage_offset", [None, 0.05, 0.2])
def test_debug_reach_is_the_rays_reach(cage_offset, tmp_path) -> None:
    """Without a cage every ray reaches front + rear; with a cage the plane pushed out by
    d, |P - C| + rear = d + rear: the ray-length map holds that in every covered texel
    (and 0 elsewhere), recorded by the tiles while they trace."""
    low, high = _quad_at(0.0), _quad_at(0.01, margin=0.1)
    kwargs = {"front": 0.03}
    if cage_offset is not None:
        cage = tmp_path / "cage.obj"
        bakecli.mesh.meshio.write_mesh(_quad_at(cage_offset), cage)
        kwargs = {"cage": str(cage)}
    result = bakecli.bake(low, high, bakecli.BakeSettings(size=32, samples=4, rear=0.02,
                                                          debug_rays=True, **kwargs))
    reach = result.debug["ray-length"]
    expected = (0.03 if cage_offset is None else cage_offset) + 0.02
    np.testing.assert_allclose(reach[result.covered], expected, rtol=1e-6)
    assert (reach[~result.covered] == 0).all()
    assert result.covered.sum() == 32 * 32


def test_the_fused_and_staged_paths_trace_alike() -> None:
    """The same raster through the Tracer's two paths: the same sums, counts and
    figures, bit for bit."""
    from bakecli import tiles
    from bakecli.frames import low_frames, with_normals
    from bakecli.plan import make_plan
    from bakecli.rasterize import TriangleIndex, rasterize_tile, sample_offsets, uv_to_texel
    from bakecli.winding import prepare_high

    low, high, *_ = rounded_box_pair()
    plan = make_plan(bakecli.BakeSettings(size=48, samples=4), low.positions, ())
    low = with_normals(low)
    frames = low_frames(low)
    side = prepare_high(low, high, frames, plan)
    tracer = tiles.make_tracer(frames, side.scenes, side.face_scene, side.normals,
                               plan.reach, plan.tracing, plan.frame)
    assert tracer.fused
    index = TriangleIndex(uv_to_texel(low.uvs[low.faces], plan.size), plan.size)
    face_img, bary_img, _ = rasterize_tile(index, 0, 48, sample_offsets(4))
    out = {}
    for fused in (True, False):
        n = 48 * 48
        sums = {"object-normal": np.zeros((n, 3), np.float32),
                "tangent-normal": np.zeros((n, 3), np.float32),
                "height": np.zeros(n, np.float32)}
        count, covered = np.zeros(n, np.int32), np.zeros(n, bool)
        res = dataclasses.replace(tracer, fused=fused).trace(face_img, bary_img, sums,
                                                            count, covered)
        out[fused] = (sums, count, covered, {k: v for k, v in res.items() if k != "seconds"})
    (s1, c1, v1, r1), (s0, c0, v0, r0) = out[True], out[False]
    assert r1 == r0 and r1["rays"] > 1000
    assert np.array_equal(c1, c0) and np.array_equal(v1, v0)
    for key in s1:
        assert np.array_equal(s1[key], s0[key]), key


def test_two_kinds_of_one_sample_both_get_it(monkeypatch) -> None:
    """A second kind that takes a sample another kind of the bake takes (here a copy of
    the height kind, averaged alike) gets the same values, not zeros: the kernels sum
    each sample once and the tile copies it."""
    from bakecli import maps, settings
    from bakecli.maps.kinds.height import KIND

    copy = dataclasses.replace(KIND, name="height-copy", file_name="height_copy",
                               order=KIND.order + 1, default=False)
    monkeypatch.setitem(maps.KINDS, copy.name, copy)
    monkeypatch.setattr(settings, "MAP_NAMES", (*settings.MAP_NAMES, copy.name))
    low, high = _quad_at(0.0), _quad_at(0.01, margin=0.1)
    result = bakecli.bake(low, high, bakecli.BakeSettings(size=16, samples=4, front=0.03,
                                                          maps="height,height-copy"))
    assert np.count_nonzero(result.maps["height"]) == 16 * 16
    assert np.array_equal(result.maps["height"], result.maps["height-copy"])
