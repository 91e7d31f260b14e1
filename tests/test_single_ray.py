"""Every path that traces rays hits what Embree hits with each ray traced alone.

Issue 12, part 1: Embree's coherent packet traversal lost hits (and, with long rays,
returned a surface behind the right one) in packets whose rays point different ways.
The pairs in hitpairs.py make such packets (a torus, a saddle, a thin tube, bumpy and
inside-out spheres); on each, at several map sizes, sample counts and ray lengths:

- the bake's own rays, traced in packets, give exactly the hits of `rtcIntersect1`
  (same face, t, u, v and side: zero disagreements), under both hit rules;
- a bake through the fused tile pass, and one through the staged path, give bit for bit
  the maps and counts of a bake whose every ray is traced alone;
- a preview render (primary rays against a mesh) equals its single-ray render.

displace and convert trace no rays; a last test finds every call that reaches Embree in
the package, so a new one cannot escape these checks.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from hitpairs import mixed_direction_pairs

import bakecli
from bakecli import embree, tilepass, tiles
from bakecli.preview import PreviewMaps, preview
from bakecli.raycast import HighScene

PAIRS = mixed_direction_pairs()
#: (size, samples, front and rear): the default 2% reach, and a long one whose rays cross
#: several surfaces (where coherent packets returned the surface behind).
RAYS = [(128, 1, None), (64, 4, "40%"), (48, 9, "10%")]


@pytest.fixture
def single_rays(monkeypatch):
    """Make every `HighScene.cast` trace its rays one by one (rtcIntersect1)."""
    real = HighScene.cast
    monkeypatch.setattr(HighScene, "cast",
                        lambda self, *a, **k: real(self, *a, **{**k, "single": True}))


def bake_rays(low, high, size, samples, reach, monkeypatch):
    """The rays a staged bake casts, in its order (origins centred, dirs, tmax) and the
    scene it casts them at."""
    captured, scenes = [], []
    real = HighScene.cast

    def spy(self, origins, dirs, tmax, **k):
        captured.append((origins.copy(), dirs.copy(), tmax.copy()))
        scenes.append(self)
        return real(self, origins, dirs, tmax, **k)

    with monkeypatch.context() as m:
        m.setattr(HighScene, "cast", spy)
        m.setattr(tiles, "FUSED_PASS", False)
        bakecli.bake(low, high, size=size, samples=samples, maps=("normal-object",),
                     front=reach, rear=reach, max_miss=1.0)
    return [np.concatenate([c[i] for c in captured]) for i in range(3)], scenes[0]


def mixed_packets(dirs: np.ndarray, width: int) -> float:
    """Fraction of `width`-ray packets whose directions differ in some sign."""
    n = len(dirs) // width * width
    signs = np.signbit(dirs[:n]).reshape(-1, width, 3)
    return float(np.mean(np.any(signs != signs[:, :1], axis=(1, 2))))


@pytest.mark.parametrize("rule", ["first", "front"])
@pytest.mark.parametrize("size,samples,reach", RAYS)
@pytest.mark.parametrize("name", sorted(PAIRS))
def test_packets_hit_what_single_rays_hit(name, size, samples, reach, rule, monkeypatch):
    low, high = PAIRS[name]
    (origins, dirs, tmax), scene = bake_rays(low, high, size, samples, reach, monkeypatch)
    assert scene.direct is not None  # the direct binding, in packets
    assert mixed_packets(dirs, embree.packet_width()) > 0.01  # the case that lost hits
    packets = scene.cast(origins, dirs, tmax, centered=True, rule=rule)
    alone = scene.cast(origins, dirs, tmax, centered=True, single=True, rule=rule)
    assert np.count_nonzero(alone.face >= 0) > 0.5 * len(origins)
    disagree = ((packets.face != alone.face) | (packets.t != alone.t)
                | (packets.u != alone.u) | (packets.v != alone.v)
                | (packets.backface != alone.backface))
    assert np.count_nonzero(disagree) == 0
    assert packets.started_inside == alone.started_inside


@pytest.mark.parametrize("fused", [True, False], ids=["fused", "staged"])
@pytest.mark.parametrize("name", sorted(PAIRS))
def test_bake_equals_single_ray_bake(name, fused, monkeypatch, request):
    low, high = PAIRS[name]
    settings = bakecli.BakeSettings(size=96, samples=4)
    calls = []
    real_tile = tilepass.bake_tile
    with monkeypatch.context() as m:
        m.setattr(tiles, "FUSED_PASS", fused)
        m.setattr(tilepass, "bake_tile", lambda *a, **k: calls.append(1) or real_tile(*a, **k))
        packets = bakecli.bake(low, high, settings)
    assert bool(calls) == fused  # the bake took the path under test
    monkeypatch.setattr(tiles, "FUSED_PASS", False)
    request.getfixturevalue("single_rays")
    alone = bakecli.bake(low, high, settings)
    for key in ("rays", "rays_missed", "backface_hits", "height_min", "height_max"):
        assert packets.stats[key] == alone.stats[key], key
    assert np.array_equal(packets.hit, alone.hit)
    for map_name in packets.maps:
        assert np.array_equal(packets.maps[map_name], alone.maps[map_name]), map_name


@pytest.mark.parametrize("name", ["torus", "saddle", "thin_tube"])
def test_preview_render_equals_single_ray_render(name, monkeypatch, request):
    low, high = PAIRS[name]
    maps = PreviewMaps(normal=np.tile(np.float32([0, 0, 1]), (4, 4, 1)))
    kw = dict(high=high, size=(160, 120), view=(30.0, 35.0))
    packets = preview(low, maps, "normal", **kw)
    request.getfixturevalue("single_rays")
    alone = preview(low, maps, "normal", **kw)
    for mode in ("normal", "high"):
        assert np.array_equal(packets.renders[mode].mask, alone.renders[mode].mask)
        assert packets.renders[mode].mask.mean() > 0.02
        assert np.array_equal(packets.renders[mode].color, alone.renders[mode].color)


#: The modules that trace rays, and what they call: the tests above cover each.
TRACERS = {"embree.py", "raycast.py", "tilepass.py", "tiles.py", "scenes.py", "render.py"}


def test_every_ray_tracing_call_is_covered():
    package = Path(bakecli.__file__).parent
    pattern = re.compile(r"\b(trace_packet|trace_single|rtcIntersect\w*|_rtc_intersect\w*|"
                         r"bake_tile|HighScene|EmbreeScene|intersect(_single)?|cast"
                         r"(_selected)?)\(")
    found = {p.name for p in package.rglob("*.py") if pattern.search(p.read_text())}
    assert found == TRACERS
