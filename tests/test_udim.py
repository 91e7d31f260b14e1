"""udim: a low-poly whose UVs span several UDIM tiles, baked one map set per tile.

- The 2x2 equality: a curved low-poly (a cylinder patch, analytic normals) laid out over
  tiles 1001, 1002, 1011 and 1012, one quadrant per tile (one of them rotated, one
  mirrored), baked with --udim: each tile's normal-tangent, normal-object and height EXR
  equals, within 1e-4, the bake of the same low-poly with only that tile's faces moved
  into [0, 1] (the same front and rear in object units); the tangent frames of the UDIM
  bake (MikkTSpace on the UVs as given, tile offsets included) equal those of the moved
  quadrant to 1e-5; the high-poly's BVH is built once for all four tiles.
- Whole-asset ranges: the height PNG tiles all record one range, the range of every
  tile's heights together (not any one tile's); across the seam of a height field laid
  out over 1001 and 1002 (u = x over [0, 2]), the decoded heights of the last column of
  1001 and the first of 1002 match the closed form as the texels inside a tile do.
- The named failures: a face that straddles a tile border (the face and its tiles), UVs
  in a negative tile, and in u or v tile 10 (no UDIM number); --udim-straddle split
  bakes each part of such a face into its tile; --udim-tiles bakes some tiles and
  refuses one that holds no face; --udim-size sizes one tile; without --udim a UDIM
  layout wraps as before, with a warning that names --udim.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

import bakecli
from bakecli import winding
from bakecli.errors import InputError
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import MeshArrays
from tests.analytic import grid_mesh

R = 1.5  # the cylinder's radius
AMP = 0.03  # the high-poly's bumps, object units
REACH = {"front": 0.12, "rear": 0.12}  # object units: the same for every bake here


def _cylinder_point(s: np.ndarray, t: np.ndarray, r: float | np.ndarray = R):
    """Points and outward normals of the cylinder of radius `r` about the y axis at arc
    length `s` (from the +z side) and height `t`."""
    a = s / R
    pos = np.stack([r * np.sin(a), t, r * np.cos(a) - R], axis=-1)
    nrm = np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=-1)
    return pos, nrm


def _layout(local: np.ndarray, quadrant: tuple[int, int]) -> np.ndarray:
    """A quadrant's UVs in its tile: [0, 1]^2 -> a margin of 0.05, quadrant (1, 0) turned
    a quarter turn and quadrant (0, 1) mirrored in u (its bitangent sign is -1)."""
    u, v = local[:, 0], local[:, 1]
    if quadrant == (1, 0):
        u, v = 1 - v, u
    elif quadrant == (0, 1):
        u = 1 - u
    return np.stack([0.05 + 0.9 * u, 0.05 + 0.9 * v], axis=1) + np.asarray(quadrant, float)


def two_by_two_low(n: int = 5) -> tuple[MeshArrays, dict[int, np.ndarray]]:
    """The cylinder patch s, t in [0, 2]^2 as four quadrant shells of (n-1)^2 quads, each
    laid out in its own tile; returns the mesh and tile number -> its faces."""
    positions, normals, uvs, faces, tiles = [], [], [], [], {}
    base = 0
    for j in (0, 1):
        for i in (0, 1):
            x, y, f = grid_mesh(n, 0.0, 1.0)
            pos, nrm = _cylinder_point(x + i, y + j)
            positions.append(pos)
            normals.append(nrm)
            uvs.append(_layout(np.stack([x, y], 1), (i, j)))
            tiles[1001 + i + 10 * j] = np.arange(len(f)) + sum(len(g) for g in faces)
            faces.append(f + base)
            base += len(x)
    return MeshArrays(np.concatenate(positions), np.concatenate(faces),
                      np.concatenate(normals), np.concatenate(uvs), path="cyl_low.obj"), tiles


def bumpy_high(n: int = 161) -> MeshArrays:
    """The cylinder with bumps AMP sin(3 pi s) sin(2.5 pi t) along its normal, past the
    patch on every side."""
    x, y, faces = grid_mesh(n, -0.25, 2.25)
    bump = AMP * np.sin(3 * np.pi * x) * np.sin(2.5 * np.pi * y)
    pos, _ = _cylinder_point(x, y, R + bump)
    return MeshArrays(pos, faces, path="cyl_high.ply")


def only_tile(low: MeshArrays, faces: np.ndarray, number: int) -> MeshArrays:
    """The low-poly with only `faces`, their UVs moved by the tile's offset into [0, 1]."""
    k = number - 1001
    offset = np.array([k % 10, k // 10], float)
    return MeshArrays(low.positions, low.faces[faces], low.normals, low.uvs - offset,
                      path="cyl_low.obj")


MAPS = ("normal-tangent", "normal-object", "height")


@pytest.fixture(scope="module")
def two_by_two(tmp_path_factory):
    """The --udim bake of the 2x2 layout (files read back) and the four reference bakes."""
    low, tiles = two_by_two_low()
    high = bumpy_high()
    out = tmp_path_factory.mktemp("udim")
    builds = []
    real = winding.build_scenes

    def counted(*args, **kwargs):
        builds.append(1)
        return real(*args, **kwargs)

    winding.build_scenes = counted
    try:
        result = bakecli.bake(low, high, out_dir=out, keep_maps=False, udim=True,
                              size=(48, 48), samples=4, maps=MAPS, **REACH)
    finally:
        winding.build_scenes = real
    refs = {n: bakecli.bake(only_tile(low, f, n), high, size=(48, 48), samples=4,
                            maps=MAPS, **REACH) for n, f in tiles.items()}
    return low, tiles, result, refs, out, len(builds)


def test_each_tile_equals_the_bake_of_its_faces_moved_into_the_unit_square(two_by_two):
    low, tiles, result, refs, out, _ = two_by_two
    assert sorted(result.tiles) == [1001, 1002, 1011, 1012]
    for n in tiles:
        for name, file_name in zip(MAPS, ("normal_tangent", "normal_object", "height"),
                                   strict=True):
            path = out / f"cyl_low_{file_name}.{n}.exr"
            mapped = read_map(path)
            assert mapped.values.shape[:2] == (48, 48)
            diff = np.abs(mapped.values - refs[n].maps[name])
            assert diff.max() < 1e-4, (n, name, diff.max())
        covered = refs[n].covered
        assert covered.mean() > 0.5  # the quadrant covers most of its tile
        # the bake is not trivially flat: the tangent map has detail, heights vary
        assert np.ptp(refs[n].maps["height"][covered]) > AMP


def test_tangents_are_mikktspace_of_the_uvs_as_given_and_translation_free(two_by_two):
    low, tiles, result, refs, _, _ = two_by_two
    frames = result.frames
    for n, faces in tiles.items():
        ref = refs[n].frames
        assert np.abs(frames.tangent[faces] - ref.tangent).max() < 1e-5
        assert np.array_equal(frames.sign[faces], ref.sign)
    assert (frames.sign[tiles[1011]] < 0).all()  # the mirrored quadrant
    assert (frames.sign[tiles[1001]] > 0).all()


def test_one_bvh_build_for_every_tile_and_the_figures_of_each(two_by_two):
    _, tiles, result, refs, out, builds = two_by_two
    assert builds == 1
    per_tile = result.stats["udim"]["tiles"]
    assert sorted(per_tile) == ["1001", "1002", "1011", "1012"]
    assert result.stats["rays"] == sum(r.stats["rays"] for r in refs.values())
    for n in tiles:
        assert per_tile[str(n)]["rays"] == refs[n].stats["rays"]
        assert per_tile[str(n)]["files"] == [
            str(out / f"cyl_low_{m}.{n}.exr")
            for m in ("normal_tangent", "normal_object", "height")]
    assert len(result.files) == 12 and not result.maps


def test_every_tile_records_its_tile_and_the_set(two_by_two):
    _, _, _, _, out, _ = two_by_two
    import json

    meta = read_map(out / "cyl_low_height.1012.exr").meta
    assert json.loads(meta["bakecli:udim"]) == {"tile": 1012, "offset": [1, 1],
                                                "tiles": [1001, 1002, 1011, 1012]}
    assert json.loads(meta["bakecli:settings"])["udim"] is True


def test_the_height_png_tiles_share_the_range_of_the_whole_asset(tmp_path):
    low, tiles = two_by_two_low()
    result = bakecli.bake(low, bumpy_high(), out_dir=tmp_path, keep_maps=True, udim=True,
                          size=(32, 32), maps=("height",), format="png", **REACH)
    streamed = tmp_path / "streamed"  # as the CLI bakes: the maps that can stream do
    bakecli.bake(low, bumpy_high(), out_dir=streamed, keep_maps=False, udim=True,
                 size=(32, 32), maps=("height", "normal-tangent"), format="png", **REACH)
    whole = (result.stats["height_min"], result.stats["height_max"])
    ranges, own = set(), []
    for n in tiles:
        mapped = read_map(tmp_path / f"cyl_low_height.{n}.png")
        ranges.add(tuple(mapped.height_range))
        assert np.array_equal(read_map(streamed / f"cyl_low_height.{n}.png").values,
                              mapped.values)
        tile = result.tiles[n]
        own.append((tile.stats["height_min"], tile.stats["height_max"]))
        # decoded through the shared range, each tile's heights are its baked heights
        cov = tile.covered
        step = (whole[1] - whole[0]) / 65535
        assert np.abs(mapped.values[cov] - tile.maps["height"][cov]).max() <= step
    assert len(ranges) == 1
    (lo, hi), = ranges
    assert (lo, hi) == pytest.approx(whole, abs=1e-9)
    assert any(abs(a - lo) > 1e-4 or abs(b - hi) > 1e-4 for a, b in own)  # not one tile's
    assert result.stats["height_range"] == [lo, hi]


def test_decoded_heights_agree_across_a_seam_between_two_tiles(tmp_path):
    """A height field z = h(x, y) over [0, 2] x [0, 1] with u = x, v = y: tiles 1001 and
    1002 meet at x = 1. The height PNGs (16-bit, whole-asset range) decode to h at the
    texel centres on both sides of the seam as inside either tile."""
    k = 2 * np.pi

    def h(x, y):
        return 0.02 * np.sin(1.3 * k * x + 0.4) * np.cos(k * y) + 0.01 * x

    x, y, faces = grid_mesh(9, 0.0, 2.0)
    keep = y <= 1.0 + 1e-9
    # an 9 x 9 grid over [0, 2]^2, cut to y <= 1: rows of vertices with y in [0, 1]
    idx = -np.ones(len(x), np.int64)
    idx[keep] = np.arange(keep.sum())
    faces = faces[keep[faces].all(axis=1)]
    low = MeshArrays(np.stack([x[keep], y[keep], np.zeros(keep.sum())], 1), idx[faces],
                     np.tile([0.0, 0.0, 1.0], (keep.sum(), 1)),
                     np.stack([x[keep], y[keep]], 1), path="field_low.obj")
    hx, hy, hf = grid_mesh(401, -0.1, 2.1)
    high = MeshArrays(np.stack([hx, hy, h(hx, hy)], 1), hf, path="field_high.ply")
    size = 64
    result = bakecli.bake(low, high, out_dir=tmp_path, udim=True, size=(size, size),
                          maps=("height",), format="png", samples=1, padding=0,
                          front=0.1, rear=0.1)
    assert sorted(result.tiles) == [1001, 1002]
    left = read_map(tmp_path / "field_low_height.1001.png").values
    right = read_map(tmp_path / "field_low_height.1002.png").values
    centres = (np.arange(size) + 0.5) / size
    vs = 1 - centres  # row i is v = 1 - (i + 0.5) / H
    truth_left = h(1 - 0.5 / size, vs)
    truth_right = h(1 + 0.5 / size, vs)
    seam_error = max(np.abs(left[:, -1] - truth_left).max(),
                     np.abs(right[:, 0] - truth_right).max())
    inside = np.abs(left[:, size // 2] - h((size // 2 + 0.5) / size, vs)).max()
    lo, hi = result.stats["height_range"]
    step = (hi - lo) / 65535
    assert seam_error < 1e-4 and inside < 1e-4
    assert seam_error < inside + 4 * step + 2e-5
    # the jump across the seam is the field's own change over one texel
    jump = np.abs(right[:, 0] - left[:, -1])
    assert np.abs(jump - np.abs(truth_right - truth_left)).max() < 1e-4


# -- the named failures and the options -------------------------------------------


def _quad_mesh(uv_quads, path="quads_low.obj") -> MeshArrays:
    """One quad (two triangles) per UV rectangle (u0, v0, u1, v1), each in space at
    z = 0 over the same rectangle."""
    pos, uvs, faces = [], [], []
    for u0, v0, u1, v1 in uv_quads:
        corners = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], float)
        base = len(pos) * 4
        pos.append(np.c_[corners, np.zeros(4)])
        uvs.append(corners)
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return MeshArrays(np.concatenate(pos), np.array(faces), np.tile([0.0, 0, 1], (
        4 * len(uv_quads), 1)), np.concatenate(uvs), path=path)


def _plane_under(low: MeshArrays) -> MeshArrays:
    lo, hi = low.positions.min(0) - 0.5, low.positions.max(0) + 0.5
    return MeshArrays(np.array([[lo[0], lo[1], 0.01], [hi[0], lo[1], 0.01],
                                [hi[0], hi[1], 0.01], [lo[0], hi[1], 0.01]]),
                      np.array([[0, 1, 2], [0, 2, 3]]), path="plane_high.ply")


def _bake(low, **kw):
    kw = {"size": (16, 16), "maps": ("height",), "front": 0.1, "rear": 0.1, **kw}
    return bakecli.bake(low, _plane_under(low), udim=True, **kw)


def test_a_face_that_straddles_a_tile_border_is_named():
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.5, 0.2, 2.5, 0.8)])
    with pytest.raises(InputError) as err:
        _bake(low)
    text = str(err.value)
    assert "quads_low.obj" in text and "face 2 straddles UDIM tiles 1002, 1003" in text
    assert "u 1.5..2.5" in text and "1 more faces straddle" in text
    assert "--udim-straddle split" in text


def test_a_face_across_a_tile_row_names_all_four_tiles():
    low = _quad_mesh([(0.5, 0.5, 1.5, 1.5)])
    with pytest.raises(InputError, match="face 0 straddles UDIM tiles 1001, 1002, 1011, "
                                         "1012"):
        _bake(low)


def test_split_bakes_each_part_of_a_straddling_face_into_its_tile():
    low = _quad_mesh([(0.5, 0.25, 1.5, 0.75)])
    result = _bake(low, udim_straddle="split", padding=0)
    assert sorted(result.tiles) == [1001, 1002]
    left, right = result.tiles[1001].covered, result.tiles[1002].covered
    # rows v 0.25..0.75 (rows 4..11), the left tile's right half and the right's left
    assert left[4:12, 8:].all() and not left[:, :8].any()
    assert right[4:12, :8].all() and not right[:, 8:].any()
    assert left.sum() == right.sum() == 64


def test_uvs_in_a_negative_tile_are_named():
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (-0.9, 0.2, -0.1, 0.8)])
    with pytest.raises(InputError, match=r"quads_low.obj: --udim: face 2 \(u -0.9..-0.1, "
                                         r"v 0.2..0.8\) has UVs in a negative tile"):
        _bake(low)
    low = _quad_mesh([(0.1, -0.9, 0.9, -0.1)])
    with pytest.raises(InputError, match="face 0 .* negative tile"):
        _bake(low)


@pytest.mark.parametrize("quad, axis", [((10.1, 0.1, 10.9, 0.9), "u tile 10"),
                                        ((0.1, 10.1, 0.9, 10.9), "v tile 10")])
def test_uvs_beyond_tile_nine_have_no_udim_number(quad, axis):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), quad])
    with pytest.raises(InputError, match=f"face 2 .* has UVs in {axis}: UDIM numbers "
                                         r"hold u and v tiles 0..9 \(tiles 1001..1100\)"):
        _bake(low)


def test_udim_tiles_with_a_data_range_warns_that_the_range_is_theirs(caplog):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        _bake(low, udim_tiles="1002", format="png")
        assert "the PNG height range is chosen over those alone" in caplog.text
        caplog.clear()
        _bake(low, udim_tiles="1002", format="png", height_range="-1,1")
        _bake(low, udim_tiles="1001,1002", format="png")
    assert "height range" not in caplog.text


def test_udim_tiles_bakes_some_and_refuses_an_empty_tile(tmp_path):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9), (0.1, 1.1, 0.9, 1.9)])
    result = _bake(low, udim_tiles="1011,1002", out_dir=tmp_path)
    assert sorted(result.tiles) == [1002, 1011]
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "quads_low_height.1002.exr", "quads_low_height.1011.exr"]
    with pytest.raises(InputError, match=r"--udim-tiles 1003: no face of the low-poly "
                                         r"lies in that tile \(its tiles: 1001, 1002, 1011\)"):
        _bake(low, udim_tiles=[1001, 1003])


def test_udim_size_sizes_one_tile_and_padding_follows_its_size(tmp_path):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    result = _bake(low, size=(256, 256), udim_size={"1002": "64x32"}, out_dir=tmp_path)
    assert result.tiles[1001].maps["height"].shape == (256, 256)
    assert result.tiles[1002].maps["height"].shape == (32, 64)
    assert result.tiles[1001].plan.padding == 2 and result.tiles[1002].plan.padding == 2
    assert read_map(tmp_path / "quads_low_height.1002.exr").values.shape == (32, 64)


@pytest.mark.parametrize("kw, message", [
    ({"udim_tiles": "1000"}, "--udim-tiles 1000 is not a UDIM tile number"),
    ({"udim_tiles": "1101"}, "--udim-tiles 1101 is not a UDIM tile number"),
    ({"udim_tiles": "abc"}, "--udim-tiles 'abc' is not a UDIM tile number"),
    ({"udim_size": "1002"}, "--udim-size '1002' is not TILE=SIZE"),
    ({"udim_size": "1002=0"}, "--size 0x0 is outside"),
    ({"udim_size": "1002=64,1002=32"}, "--udim-size names tile 1002 twice"),
    ({"udim_straddle": "clip"}, "--udim-straddle 'clip' is not one of error, split"),
])
def test_udim_settings_are_checked(kw, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(")):
        bakecli.BakeSettings(udim=True, **kw)


@pytest.mark.parametrize("kw", [{"udim_tiles": "1001"}, {"udim_size": "1001=64"},
                                {"udim_straddle": "split"}])
def test_udim_options_without_udim_are_refused(kw):
    with pytest.raises(InputError, match="applies to a --udim bake"):
        bakecli.BakeSettings(**kw)


def test_without_udim_a_udim_layout_wraps_with_a_warning_naming_udim(caplog):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        result = bakecli.bake(low, _plane_under(low), size=(16, 16), maps=("height",),
                              front=0.1, rear=0.1)
    assert not result.tiles and result.maps["height"].shape == (16, 16)
    text = caplog.text
    assert "2 of 4 faces have UVs outside [0, 1]; they wrap" in text
    assert "they lie in UDIM tiles 1001, 1002: --udim bakes one map per tile" in text


def test_without_udim_uvs_across_tiles_wrap_without_the_udim_hint(caplog):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (0.5, 0.2, 1.5, 0.8)])
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        bakecli.bake(low, _plane_under(low), size=(16, 16), maps=("height",), front=0.1,
                     rear=0.1)
    assert "they wrap" in caplog.text and "--udim" not in caplog.text


def test_a_bake_without_udim_records_no_udim_settings(tmp_path):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9)])
    bakecli.bake(low, _plane_under(low), out_dir=tmp_path, size=(16, 16),
                 maps=("height",), front=0.1, rear=0.1)
    meta = read_map(tmp_path / "quads_low_height.exr").meta
    assert "udim" not in meta["bakecli:settings"] and "bakecli:udim" not in meta
    assert math.isfinite(read_map(tmp_path / "quads_low_height.exr").values.max())


# -- the command line, configs, manifests ----------------------------------------


@pytest.fixture
def quad_files(tmp_path):
    """Two quads in tiles 1001 and 1002, written as OBJ, and a plane under them as PLY."""
    from bakecli.mesh.meshio import write_mesh

    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    write_mesh(low, tmp_path / "quads_low.obj")
    high = _plane_under(low)
    import trimesh

    trimesh.Trimesh(high.positions, high.faces, process=False).export(tmp_path / "p.ply")
    return tmp_path / "quads_low.obj", tmp_path / "p.ply"


def test_cli_json_and_depfile_list_every_tile_file(quad_files, tmp_path, capsys):
    import json

    from tests.clitools import run_main

    low, high = quad_files
    out = tmp_path / "out"
    code, stdout, _ = run_main(["bake", low, high, "-o", out, "--udim", "--size", "16",
                                "--maps", "height,normal-tangent", "--front", "0.1",
                                "--rear", "0.1", "--json", "--depfile", tmp_path / "q.d"],
                               capsys)
    assert code == 0
    doc = json.loads(stdout)
    names = {n: [p.rsplit("/", 1)[1] for p in t["files"]]
             for n, t in doc["udim"]["tiles"].items()}
    assert names == {n: [f"quads_low_height.{n}.exr", f"quads_low_normal_tangent.{n}.exr"]
                     for n in ("1001", "1002")}
    targets = (tmp_path / "q.d").read_text().split(":", 1)[0].split()
    assert sorted(targets) == sorted(doc["files"]) and len(targets) == 4


def test_config_takes_udim_keys_and_a_table_of_tile_sizes(quad_files, tmp_path, capsys):
    from tests.clitools import run_main

    low, high = quad_files
    (tmp_path / "bake.toml").write_text(
        '[bake]\nudim = true\nsize = 16\nudim-size = {1002 = "8x4"}\nmaps = ["height"]\n'
        'front = 0.1\nrear = 0.1\n')
    out = tmp_path / "out"
    code, _, err = run_main(["bake", low, high, "-o", out, "--config",
                             tmp_path / "bake.toml"], capsys)
    assert code == 0, err
    assert read_map(out / "quads_low_height.1001.exr").values.shape == (16, 16)
    assert read_map(out / "quads_low_height.1002.exr").values.shape == (4, 8)


def test_cli_names_a_straddling_face_with_exit_2(tmp_path, capsys):
    from bakecli.mesh.meshio import write_mesh
    from tests.clitools import run_main

    low = _quad_mesh([(0.6, 0.1, 1.4, 0.9)])
    write_mesh(low, tmp_path / "quads_low.obj")
    import trimesh

    high = _plane_under(low)
    trimesh.Trimesh(high.positions, high.faces, process=False).export(tmp_path / "p.ply")
    code, _, err = run_main(["bake", tmp_path / "quads_low.obj", tmp_path / "p.ply", "-o",
                             tmp_path / "out", "--udim"], capsys)
    assert code == 2
    assert err.strip().count("\n") == 0
    assert "quads_low.obj: --udim: face 0 straddles UDIM tiles 1001, 1002" in err
    assert not (tmp_path / "out").exists()


def test_a_manifest_job_bakes_its_tiles(quad_files, tmp_path):
    from bakecli.batch import parse_manifest, run_job

    low, high = quad_files
    jobs = parse_manifest({"defaults": {"udim": True, "size": 16, "maps": ["height"],
                                        "front": 0.1, "rear": 0.1},
                           "job": [{"low": str(low), "high": str(high), "out": "o",
                                    "udim_size": {"1002": 8}, "udim-tiles": [1002]}]},
                          tmp_path)
    report = run_job(jobs[0])
    assert report["ok"], report
    assert [p.rsplit("/", 1)[1] for p in report["files"]] == ["quads_low_height.1002.exr"]
    assert read_map(tmp_path / "o" / "quads_low_height.1002.exr").values.shape == (8, 8)


# -- the tools take a UDIM set ------------------------------------------------------


def _bake_quads(quad_files, out, *extra):
    low, high = quad_files
    bakecli.bake(low, high, out_dir=out, udim=True, size=(16, 16),
                 maps=("height", "normal-tangent"), front=0.1, rear=0.1, **dict(extra))


def test_check_compares_two_udim_sets_per_tile_and_overall(quad_files, tmp_path, capsys):
    import json

    import jsonschema

    from bakecli.mesh.meshio import MeshArrays
    from tests.clitools import run_main
    from tests.test_json_schema import schema

    _bake_quads(quad_files, tmp_path / "ref")
    _bake_quads(quad_files, tmp_path / "new")
    pattern = "quads_low_height.<UDIM>.exr"
    code, out, _ = run_main(["check", tmp_path / "new" / pattern, tmp_path / "ref" / pattern,
                             "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    jsonschema.validate(doc, schema("check"))
    assert sorted(doc["udim"]["tiles"]) == ["1001", "1002"] and doc["max"] == 0.0
    assert doc["texels"] == sum(t["texels"] for t in doc["udim"]["tiles"].values())
    # a high-poly 0.01 higher: every tile differs by 0.01, over the limit
    low, _ = quad_files
    plane = _plane_under(_quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)]))
    higher = MeshArrays(plane.positions + [0, 0, 0.01], plane.faces)
    bakecli.bake(low, higher, out_dir=tmp_path / "moved", udim=True, size=(16, 16),
                 maps=("height",), front=0.1, rear=0.1)
    code, out, err = run_main(["check", tmp_path / "moved" / pattern,
                               tmp_path / "ref" / pattern, "--max-height-err", "0.001"],
                              capsys)
    assert code == 1
    assert "1001: 256 texels" in out and "1002: 256 texels" in out and "overall: 512" in out
    assert "tile 1001: p99 0.01 > 0.001" in err and "tile 1002: p99 0.01 > 0.001" in err
    (tmp_path / "ref" / "quads_low_height.1002.exr").unlink()
    code, _, err = run_main(["check", tmp_path / "new" / pattern, tmp_path / "ref" / pattern],
                            capsys)
    assert code == 2 and "tile 1002 of BAKED has no tile in REFERENCE (its tiles: 1001)" in err


def test_info_shows_a_udim_set_and_its_missing_tiles(quad_files, tmp_path, capsys):
    import json

    import jsonschema

    from tests.clitools import run_main
    from tests.test_json_schema import schema

    low, high = quad_files
    bakecli.bake(low, high, out_dir=tmp_path / "o", udim=True, size=(16, 16),
                 maps=("height",), format="png", front=0.1, rear=0.1)
    pattern = tmp_path / "o" / "quads_low_height.<UDIM>.png"
    code, out, _ = run_main(["info", pattern], capsys)
    assert code == 0
    assert "UDIM set of 2 tiles (1001, 1002)" in out and "one height range in every tile" in out
    (tmp_path / "o" / "quads_low_height.1001.png").unlink()
    code, out, _ = run_main(["info", pattern, "--json"], capsys)
    doc = json.loads(out)
    jsonschema.validate(doc, schema("info"))
    assert doc["udim"]["missing"] == [1001] and doc["udim"]["recorded"] == [1001, 1002]
    assert list(doc["udim"]["tiles"]) == ["1002"]
    code, _, err = run_main(["info", tmp_path / "o" / "none.<UDIM>.png"], capsys)
    assert code == 2 and "no file matches this UDIM path" in err


def test_convert_converts_every_tile_of_a_set(tmp_path, capsys):
    """Object-space tiles converted to tangent space with the low-poly's faces in each
    tile equal the baked tangent-space tiles (to 1e-3 degrees)."""
    from bakecli.compare import angle_error
    from bakecli.mesh.meshio import write_mesh
    from tests.clitools import run_main

    low, _ = two_by_two_low()
    write_mesh(low, tmp_path / "cyl_low.obj")
    bakecli.bake(low, bumpy_high(), out_dir=tmp_path, udim=True, size=(32, 32), samples=1,
                 maps=("normal-object", "normal-tangent"), **REACH)
    code, _, err = run_main(["convert", tmp_path / "cyl_low_normal_object.<UDIM>.exr",
                             tmp_path / "cyl_low.obj", "-o", tmp_path / "conv.<UDIM>.exr",
                             "--to", "tangent"], capsys)
    assert code == 0, err
    for n in (1001, 1002, 1011, 1012):
        conv = read_map(tmp_path / f"conv.{n}.exr")
        baked = read_map(tmp_path / f"cyl_low_normal_tangent.{n}.exr")
        covered = read_map(tmp_path / f"cyl_low_normal_object.{n}.exr").foreground()
        assert angle_error(conv.values, baked.values)[covered].max() < 1e-3
        assert '"tile": ' + str(n) in conv.meta["bakecli:udim"]
    code, _, err = run_main(["convert", tmp_path / "cyl_low_normal_object.<UDIM>.exr",
                             tmp_path / "cyl_low.obj", "-o", tmp_path / "one.exr", "--to",
                             "tangent"], capsys)
    assert code == 2 and "the input is a UDIM set: -o must hold <UDIM> too" in err


def test_a_tile_set_samples_each_uv_in_its_tile():
    from bakecli.displace import sample_bilinear
    from bakecli.udim import TileImages

    tiles = TileImages({n: np.full((4, 8), float(n), np.float32) for n in (1001, 1002, 1011)},
                       missing=-1.0)
    uv = np.array([[0.5, 0.5], [1.25, 0.75], [0.1, 1.9], [1.5, 1.5], [-0.5, 0.5]])
    assert sample_bilinear(tiles, uv).tolist() == [1001, 1002, 1011, -1, -1]
    ramp = TileImages({1002: np.tile(np.arange(8, dtype=np.float32), (4, 1))})
    # inside its tile, a map is addressed as on its own: u = 1 + (j + 0.5) / 8 is texel j
    assert sample_bilinear(ramp, [[1 + 3.5 / 8, 0.5]]).tolist() == [3.0]


def test_preview_shades_the_low_poly_from_all_its_tiles(tmp_path, capsys):
    """The sample column (three tiles) previewed with its tile sets: the normal-mapped
    render is closer to the high-poly's than the flat one, by more than 3 dB."""
    import re
    from pathlib import Path

    from tests.clitools import run_main

    assets = Path(__file__).resolve().parents[1] / "sample_assets"
    low, high = assets / "column_low.obj", assets / "column_high.ply"
    bakecli.bake(low, high, out_dir=tmp_path, udim=True, size=(128, 128), samples=1,
                 maps=("normal-tangent", "height"))
    psnr = {}
    for mode in ("flat", "normal", "pom"):
        code, out, err = run_main(["preview", low, "--normal-map",
                                   tmp_path / "column_low_normal_tangent.<UDIM>.exr",
                                   "--height-map", tmp_path / "column_low_height.<UDIM>.exr",
                                   "--high", high, "--mode", mode, "--size", "96", "-o",
                                   tmp_path / f"{mode}.png"], capsys)
        assert code == 0, err
        psnr[mode] = float(re.search(r"psnr_db=([0-9.]+)", out)[1])
    assert psnr["normal"] > psnr["flat"] + 3 and psnr["pom"] > psnr["flat"] + 3, psnr
    code, _, err = run_main(["preview", low, "--normal-map",
                             tmp_path / "column_low_normal_tangent.<UDIM>.exr",
                             "--height-map", tmp_path / "column_low_height.1001.exr",
                             "-o", tmp_path / "x.png"], capsys)
    assert code == 2 and "must be one too" in err


def test_the_glb_of_a_udim_bake_keeps_its_uvs_and_says_why_it_has_no_material(
        tmp_path, caplog):
    import json
    import struct

    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        result = _bake(low, maps=("normal-tangent",), export_tangents=True, out_dir=tmp_path)
    glb = (tmp_path / "quads_low_tangents.glb").read_bytes()
    length = struct.unpack_from("<I", glb, 12)[0]
    doc = json.loads(glb[20:20 + length])
    assert "materials" not in doc and "images" not in doc
    assert doc["extras"]["bakecli"]["udim"] == {
        "material": None, "tiles": {"1001": ["quads_low_normal_tangent.1001.exr"],
                                    "1002": ["quads_low_normal_tangent.1002.exr"]}}
    assert "no material (glTF has no UDIM tiles)" in caplog.text
    from bakecli.mesh.meshio import load_mesh

    back = load_mesh(tmp_path / "quads_low_tangents.glb")
    assert np.abs(np.sort(back.uvs[:, 0]) - np.sort(low.uvs[:, 0])).max() < 1e-6
    assert str(tmp_path / "quads_low_tangents.glb") in result.files


def test_debug_rays_write_each_tiles_maps_and_a_failed_bake_leaves_them_alone(tmp_path):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    result = _bake(low, debug_rays=True, out_dir=tmp_path)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted([f"quads_low_{m}.{n}.{e}" for n in (1001, 1002)
                            for m, e in (("height", "exr"), ("rays", "png"),
                                         ("raylength", "exr"))])
    assert result.stats["debug_rays"] == {k: sum(t.stats["debug_rays"].get(k, 0)
                                                 for t in result.tiles.values())
                                          for k in result.stats["debug_rays"]}
    # every ray misses (the plane is out of reach): no map lands, the debug maps do
    from bakecli.errors import BakeFailed

    out = tmp_path / "miss"
    with pytest.raises(BakeFailed, match="see .*quads_low_rays.1001.png"):
        _bake(low, debug_rays=True, out_dir=out, front=0.001, rear=0.001)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"quads_low_{m}.{n}.{e}" for n in (1001, 1002)
        for m, e in (("rays", "png"), ("raylength", "exr")))


def test_a_streaming_udim_bake_keeps_only_the_figures_of_its_tiles(tmp_path):
    low = _quad_mesh([(0.1, 0.1, 0.9, 0.9), (1.1, 0.1, 1.9, 0.9)])
    result = _bake(low, out_dir=tmp_path, keep_maps=False)
    for tile in result.tiles.values():
        assert tile.covered.size == 0 and not tile.maps
        assert tile.stats["texels_covered"] > 0


def test_height2normal_of_a_set_runs_its_slopes_across_tile_borders(tmp_path, capsys):
    """A height field cut into the four tiles 1001, 1002, 1011, 1012: the normals of
    the set, tile by tile, equal those of the whole field as one map (its edge repeated
    at the outer borders, --clamp), to float rounding."""
    from bakecli.heightmap import height_to_normal
    from bakecli.mapfile import write_map
    from tests.clitools import run_main

    rng = np.random.default_rng(5)
    field = rng.normal(size=(32, 48)).astype(np.float32) * 0.01  # row 0: v = 2
    quarter = {1011: np.s_[:16, :24], 1012: np.s_[:16, 24:], 1001: np.s_[16:, :24],
               1002: np.s_[16:, 24:]}
    for n, part in quarter.items():
        write_map(tmp_path / f"h.{n}.exr", "height", field[part], fmt="exr", bit_depth=32,
                  settings_json="{}")
    code, _, err = run_main(["height2normal", tmp_path / "h.<UDIM>.exr", "-o",
                             tmp_path / "n.<UDIM>.exr", "--clamp"], capsys)
    assert code == 0, err
    whole = height_to_normal(field, wrap=False, extent=(2, 2))
    for n, part in quarter.items():
        got = read_map(tmp_path / f"n.{n}.exr").values
        assert np.abs(got - whole[part]).max() < 1e-6, n
    # without its neighbours a tile's seam column differs: the test can fail
    alone = height_to_normal(field[quarter[1001]], wrap=False)
    assert np.abs(alone[:, -1] - whole[quarter[1001]][:, -1]).max() > 1e-3


def test_displace_reads_each_vertex_from_its_tile(tmp_path, capsys):
    """The sample column displaced by its three height tiles lies closer to its
    high-poly than the undisplaced low-poly does (mean distance)."""
    import json
    from pathlib import Path

    from tests.clitools import run_main

    assets = Path(__file__).resolve().parents[1] / "sample_assets"
    low, high = assets / "column_low.obj", assets / "column_high.ply"
    bakecli.bake(low, high, out_dir=tmp_path, udim=True, size=(128, 128), maps=("height",))
    mean = {}
    for strength in ("1", "0"):
        code, out, err = run_main(["displace", low, tmp_path / "column_low_height.<UDIM>.exr",
                                   "-o", tmp_path / f"d{strength}.obj", "--high", high,
                                   "--level", "4", "--strength", strength, "--json"], capsys)
        assert code == 0, err
        mean[strength] = json.loads(out)["mean"]
    assert mean["1"] < 0.6 * mean["0"], mean


def test_a_depfile_or_a_job_that_would_overwrite_a_tile_is_refused_before_the_bake(
        quad_files, tmp_path, capsys):
    from bakecli.batch import parse_manifest
    from tests.clitools import run_main

    low, high = quad_files
    out = tmp_path / "out"
    depfile = out / "quads_low_height.1002.exr"
    code, _, err = run_main(["bake", low, high, "-o", out, "--udim", "--maps", "height",
                             "--depfile", depfile], capsys)
    assert code == 2 and "--depfile is also a file the bake writes" in err
    assert not out.exists()
    # job 2 would write tile 1001's map over job 1's high-poly
    (tmp_path / "o").mkdir()
    victim = tmp_path / "o" / "quads_low_height.1001.exr"
    victim.write_bytes(b"high-poly stand-in")
    with pytest.raises(InputError, match="would overwrite .*quads_low_height.1001.exr"):
        parse_manifest({"job": [{"name": "a", "low": str(low), "high": str(victim),
                                 "out": "x"},
                                {"low": str(low), "high": str(high), "out": "o",
                                 "udim": True, "maps": ["height"]}]}, tmp_path)
