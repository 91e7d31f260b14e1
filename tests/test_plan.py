"""plan.py: the bake's decisions, made once from the settings and the low-poly's box."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bakecli.maps import KINDS
from bakecli.plan import TILE_SAMPLES, make_plan, streamed_maps, tile_rows
from bakecli.settings import BakeSettings

#: A low-poly box 3 x 4 x 12 away from the origin: bounding-box diagonal 13.
BOX = np.array([[10, 20, 30], [13, 24, 42]], float)


def test_reach_is_resolved_once_in_object_units() -> None:
    plan = make_plan(BakeSettings(), BOX, ())
    assert (plan.reach.front, plan.reach.rear, plan.reach.diagonal) == pytest.approx(
        (0.26, 0.26, 13.0), rel=1e-12)
    plan = make_plan(BakeSettings(front="10%", rear=0.5), BOX, ())
    assert (plan.reach.front, plan.reach.rear) == pytest.approx((1.3, 0.5), rel=1e-12)


def test_the_metadata_records_the_reach_the_rays_use() -> None:
    from bakecli.output import map_extras

    plan = make_plan(BakeSettings(front="10%", maps="height,opacity"), BOX, ())
    extras = map_extras(plan)
    for name in ("height", "opacity"):
        assert (extras[name]["front"], extras[name]["rear"]) == (plan.reach.front,
                                                                  plan.reach.rear)
    assert "convention" in extras["height"] and "convention" not in extras["opacity"]
    assert json.loads(plan.encoding.settings_json)["front"] == "10%"  # what was asked


def test_kinds_sizes_padding_threads() -> None:
    plan = make_plan(BakeSettings(size="512x256", maps="height,normal-tangent",
                                  threads=3), BOX, ())
    assert [k.name for k in plan.kinds] == ["height", "normal-tangent"]
    assert plan.kinds[0] is KINDS["height"]
    assert plan.size == (512, 256) and plan.padding == 4 and plan.threads == 3
    assert plan.needs_tangents
    assert not make_plan(BakeSettings(maps="height"), BOX, ()).needs_tangents


@pytest.mark.parametrize("size, samples", [((2048, 2048), 4), ((100, 7), 16), ((9000, 3), 1),
                                           ((64, 64), 9)])
def test_tiles_cover_every_row_once_in_order(size, samples) -> None:
    plan = make_plan(BakeSettings(size=size, samples=samples), BOX, ())
    rows = [r for r0, r1 in plan.tiles for r in range(r0, r1)]
    assert rows == list(range(size[1]))
    assert plan.tile_rows == tile_rows(size, samples)
    assert plan.tile_rows == 1 or plan.tile_rows * size[0] * samples <= TILE_SAMPLES


def test_what_streams() -> None:
    every = BakeSettings(maps="normal-object,normal-tangent,height,opacity")
    assert streamed_maps(every, streaming=False) == ()
    assert streamed_maps(every, streaming=True) == every.maps
    # a PNG height map needs the bake's whole range, unless one is given
    png = every.replace(format="png")
    assert "height" not in streamed_maps(png, streaming=True)
    assert "opacity" in streamed_maps(png, streaming=True)
    assert "height" in streamed_maps(png.replace(height_range=(-1, 1)), streaming=True)
    assert streamed_maps(every.replace(debug_rays=True), streaming=True) == ()
    assert streamed_maps(every.replace(export_tangents=True), streaming=True) == ()
