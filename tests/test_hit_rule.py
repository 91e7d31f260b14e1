"""The default hit rule (--hit front) on rays that start inside the high-poly (issue 12,
parts 2 and 3).

The pairs in hitpairs.py reproduce what real scans do: two spheres pressed together
(touching feet), two lips 0.5% of the diagonal apart (a closed mouth), a body with a
belt shell and rivets inside it, and the decimated, unwrapped Spot of sample_assets/.
With the defaults:

- fewer than 0.1% of the hit texels bake a normal pointing into the surface (inward),
  where `--hit first` (the rule before) bakes 1-17% on the built pairs;
- the texels whose height is beyond the largest real low-to-high gap (far hits) stay
  under 0.1%, except on the belt: rays that start outside the belt and cross it on
  their way to the body bake the belt (0.87% of the texels at 128x128, 0.39% at
  256x256), as `--hit first` does;
- an inside-out high-poly (every face wound inward) is detected, said, and baked with
  its winding reversed: the maps of the outward high-poly, bit for bit; a single flipped
  shell bakes with its back faces counted and warned about;
- the rule's hits are those of single rays, and those of the slow reference (re-casting
  past back faces from moved origins), face for face;
- back-face hits are counted on every bake and reported with the misses: summary line,
  --json, and a warning above 0.1% naming the fraction and the remedy.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from clitools import run_main
from hitpairs import (
    belt_and_shells,
    closed_mouth,
    far_fraction,
    inside_out,
    inward_fraction,
    largest_gap,
    pack_uvs,
    touching_feet,
)

import bakecli
from bakecli import tiles
from bakecli.mesh.meshio import MeshArrays, load_mesh, write_mesh
from bakecli.raycast import HighScene

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = bakecli.BakeSettings(size=128, samples=4)


def spot() -> tuple[MeshArrays, MeshArrays]:
    """The sample Spot pair: 1,200-triangle quadric decimation (unwrapped by the bake)."""
    return (load_mesh(ROOT / "sample_assets" / "spot_low.obj"),
            load_mesh(ROOT / "sample_assets" / "spot_high.ply"))


@pytest.fixture(scope="module")
def pairs():
    return {"touching_feet": touching_feet(), "closed_mouth": closed_mouth(),
            "belt_and_shells": belt_and_shells(), "spot": spot()}


#: (largest far-hit fraction with the defaults, smallest inward fraction with --hit first)
EXPECT = {"touching_feet": (0.001, 0.005), "closed_mouth": (0.001, 0.05),
          "belt_and_shells": (0.012, 0.1), "spot": (0.001, 0.0)}


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_default_rule_bakes_the_surface_not_its_inside(name, pairs):
    low, high = pairs[name]
    front = bakecli.bake(low, high, SETTINGS)
    first = bakecli.bake(low, high, SETTINGS, hit="first")
    gap = largest_gap(front.low, high)
    assert gap < 0.006 * front.stats["bbox_diagonal"]  # the low-poly is close everywhere
    assert front.stats["hit_rule"] == "front" and front.stats["rays_missed"] == 0
    assert inward_fraction(front) < 0.001
    assert far_fraction(front, gap) < EXPECT[name][0]
    assert front.stats["backface_fraction"] < 0.001
    assert inward_fraction(first) >= EXPECT[name][1]
    # the rays that baked a back face before are the ones that started inside
    assert front.stats["rays_started_inside"] == first.stats["backface_hits"]
    if EXPECT[name][1]:
        assert first.stats["backface_fraction"] > 0.001


def test_front_rule_hits_the_slow_reference_and_single_rays(pairs, monkeypatch):
    """On the closed mouth's rays: the compiled rule (packets, and rays alone) against
    `cast_selected(skip_backfaces=True)` (re-cast from just past each back face)."""
    low, high = pairs["closed_mouth"]
    captured = []
    real = HighScene.cast

    def spy(self, origins, dirs, tmax, **k):
        captured.append((self, origins.copy(), dirs.copy(), tmax.copy()))
        return real(self, origins, dirs, tmax, **k)

    monkeypatch.setattr(HighScene, "cast", spy)
    monkeypatch.setattr(tiles, "FUSED_PASS", False)
    bakecli.bake(low, high, SETTINGS.replace(size=64))
    monkeypatch.setattr(HighScene, "cast", real)
    scene = captured[-1][0]
    o, d, t = (np.concatenate([c[i] for c in captured[1:]]) for i in (1, 2, 3))
    packets = scene.cast(o, d, t, centered=True, rule="front")
    alone = scene.cast(o, d, t, centered=True, rule="front", single=True)
    slow = scene.cast_selected(o, d, t, skip_backfaces=True, centered=True)
    assert packets.started_inside > 0.05 * len(o)
    for field in ("face", "t", "u", "v", "backface"):
        assert np.array_equal(getattr(packets, field), getattr(alone, field)), field
    front = ~packets.backface & (packets.face >= 0)
    assert np.array_equal(front, slow.face >= 0)  # a front face found by both, or neither
    assert np.allclose(packets.t[front], slow.t[front], atol=1e-5)
    # the same face, but where a ray passes through an edge (or a vertex): there the
    # reference, cast from a moved origin, may take the neighbour at the same distance
    other = front & (packets.face != slow.face)
    w = np.stack([1 - slow.u - slow.v, slow.u, slow.v], axis=1)[other]
    assert np.all(w.min(axis=1) < 1e-5)
    assert np.count_nonzero(other) < 0.001 * np.count_nonzero(front)


def test_fused_and_staged_agree_on_rays_that_start_inside(pairs, monkeypatch):
    low, high = pairs["belt_and_shells"]
    monkeypatch.setattr(tiles, "FUSED_PASS", True)
    fused = bakecli.bake(low, high, SETTINGS)
    monkeypatch.setattr(tiles, "FUSED_PASS", False)
    staged = bakecli.bake(low, high, SETTINGS)
    assert fused.stats["rays_started_inside"] > 0.05 * fused.stats["rays"]
    for key in ("rays_missed", "backface_hits", "rays_started_inside", "height_min",
                "height_max"):
        assert fused.stats[key] == staged.stats[key], key
    for name in fused.maps:
        assert np.array_equal(fused.maps[name], staged.maps[name]), name


def test_inside_out_high_poly_is_detected_and_bakes_as_outward(pairs, caplog):
    low, high = pairs["spot"]
    outward = bakecli.bake(low, high, SETTINGS)
    flipped_high = inside_out(high)
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        flipped = bakecli.bake(low, flipped_high, SETTINGS)
    assert flipped.stats["high_winding_reversed"] and not outward.stats[
        "high_winding_reversed"]
    assert any("wind inward" in r.getMessage() for r in caplog.records)
    for name in outward.maps:
        assert np.array_equal(outward.maps[name], flipped.maps[name]), name
    # the old rule bakes it as before: every ray hits, on a back face
    first = bakecli.bake(low, flipped_high, SETTINGS, hit="first")
    assert first.stats["rays_missed"] == 0
    assert first.stats["backface_fraction"] > 0.999


def test_one_flipped_shell_bakes_and_is_warned_about(caplog):
    low, high = touching_feet()
    n = len(high.faces) // 2
    faces = high.faces.copy()
    faces[n:] = faces[n:, ::-1]  # the second sphere inside-out
    high = MeshArrays(high.positions, faces, None, high.uvs)
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        result = bakecli.bake(low, high, SETTINGS)
    assert not result.stats["high_winding_reversed"]
    assert result.stats["rays_missed"] == 0
    assert 0.3 < result.stats["backface_fraction"] < 0.7  # that sphere's rays
    warned = [r.getMessage() for r in caplog.records if "back face" in r.getMessage()]
    assert len(warned) == 1 and f"{100 * result.stats['backface_fraction']:.2f}%" in warned[0]
    assert "wind outward" in warned[0]


def test_cli_reports_back_faces_and_warns(tmp_path, capsys):
    low, high = closed_mouth()
    write_mesh(low, tmp_path / "mouth_low.obj")
    write_mesh(high, tmp_path / "mouth_high.ply")
    args = ["bake", tmp_path / "mouth_low.obj", tmp_path / "mouth_high.ply", "-o",
            tmp_path / "out", "--size", "64", "--maps", "normal-tangent"]
    code, out, err = run_main([*args, "--hit", "first"], capsys)
    assert code == 0, err
    line = next(x for x in err.splitlines() if " rays, " in x)
    assert "on back faces" in line
    warning = [x for x in err.splitlines() if "baked a back face" in x]
    assert len(warning) == 1 and "--hit front" in warning[0]
    code, out, err = run_main([*args, "--hit", "first", "--json"], capsys)
    doc = json.loads(out)
    assert doc["hit_rule"] == "first" and doc["backface_hits"] > 0.001 * doc["rays"]
    assert doc["backface_fraction"] == doc["backface_hits"] / doc["rays"]
    assert doc["rays_started_inside"] == doc["backface_hits"]
    code, out, err = run_main([*args, "--json"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["hit_rule"] == "front" and doc["backface_hits"] == 0
    assert doc["rays_started_inside"] > 0 and "baked a back face" not in err


def test_misses_above_a_thousandth_are_warned_about(caplog):
    low, high = touching_feet()
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        result = bakecli.bake(low, high, SETTINGS, front=0.0005, rear=0.0005)
    frac = result.stats["miss_fraction"]
    assert frac > 0.001
    warned = [r.getMessage() for r in caplog.records if "missed" in r.getMessage()]
    assert len(warned) == 1 and f"{100 * frac:.2f}%" in warned[0] and "--front" in warned[0]


@pytest.mark.parametrize("ray_normals", ["mesh", "averaged"])
def test_hard_edge_misses_name_the_ray_directions(ray_normals, caplog):
    """The sample crate's hard edges: rays along its split normals (the default) pass the
    high-poly beside each edge, and the warning names --ray-normals averaged, which more
    reach would not replace; averaged rays leave no such gap and no warning."""
    assets = ROOT / "sample_assets"
    settings = bakecli.BakeSettings(size=256, samples=4, ray_normals=ray_normals)
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        result = bakecli.bake(str(assets / "crate_low.obj"), [str(assets / "crate_high.ply")],
                              settings)
    warned = [r.getMessage() for r in caplog.records if "missed" in r.getMessage()]
    if ray_normals == "mesh":
        assert result.stats["miss_fraction"] > 0.001
        assert len(warned) == 1 and "--ray-normals averaged" in warned[0]
    else:
        assert result.stats["miss_fraction"] <= 0.001 and warned == []


def test_pack_uvs_keeps_each_mesh_in_its_column():
    a, b = touching_feet()[0], closed_mouth()[0]
    packed = pack_uvs([a, b])
    assert packed.uvs[: len(a.uvs), 0].max() < 0.5 < packed.uvs[len(a.uvs):, 0].min()


def test_embreex_fallback_applies_the_front_rule(pairs, monkeypatch):
    """Without the bundled library (embreex's own API, rays cast from moved origins) the
    front rule passes the same back faces and bakes the same surface."""
    from bakecli import embree

    low, high = pairs["closed_mouth"]
    direct = bakecli.bake(low, high, SETTINGS)
    monkeypatch.setattr(embree, "available", lambda: False)
    fallback = bakecli.bake(low, high, SETTINGS)
    assert fallback.stats["rays_started_inside"] == direct.stats["rays_started_inside"] > 0
    assert fallback.stats["backface_hits"] == direct.stats["backface_hits"] == 0
    assert np.array_equal(fallback.hit, direct.hit)
    assert inward_fraction(fallback) < 0.001
    for name in direct.maps:
        assert np.allclose(fallback.maps[name], direct.maps[name], atol=1e-4), name
