"""Tests for bakecli.preview and `bakecli preview`: the parallax modes against the
high-poly on the analytic height field, exact Lambert shading, normal mapping with a flat
map, exact parallax for a uniform height, determinism, sheets and errors."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from analytic import grid_mesh, heightfield_pair, unit_quad

from bakecli import bake
from bakecli.cli.main import main
from bakecli.imagefile import read_image, write_image
from bakecli.mesh.meshio import MeshArrays, write_mesh
from bakecli.preview import (
    LABEL_HEIGHT,
    Previewer,
    PreviewMaps,
    Shading,
    bitmap_text,
    flat_normal_map,
    frame_mesh,
    orbit_camera,
    preview,
    similarity,
    srgb8_to_linear,
    to_srgb8,
)

SIZE = (160, 120)
#: The grazing view of the height field: from +X at 25 degrees elevation, zoomed in so
#: the picture holds the surface's interior. The analytic h = A sin(kx) cos(ky) is 0 on
#: the near and far edges (x = 1, x = 0) and the side edges leave the frame, so the
#: figures measure the shading, not a silhouette no parallax mode can reproduce.
GRAZING = ["--view", "90,25", "--zoom", "4", "--size", "160x120"]
SIMILARITY = re.compile(r"^similarity mode=(\w+) psnr_db=(\S+) mean_error=(\S+) "
                        r"pixels=(\d+)$")


@pytest.fixture(scope="module")
def heightfield(tmp_path_factory) -> dict:
    """The heightfield case baked at 256, samples 1 (tangent map + EXR height), written
    with the quad and a reference high-poly cropped to the quad's square."""
    folder = tmp_path_factory.mktemp("heightfield")
    low, high, height_fn, normal_fn = heightfield_pair()
    result = bake(low, high, size=256, samples=1, maps="normal-tangent,height",
                  out_dir=folder)
    x, y, faces = grid_mesh(201, 0.0, 1.0)
    ref = MeshArrays(np.stack([x, y, height_fn(x, y)], 1), faces, normal_fn(x, y))
    write_mesh(low, folder / "quad.obj")
    write_mesh(ref, folder / "ref.ply")
    return {"dir": folder, "low": folder / "quad.obj", "high": folder / "ref.ply",
            "normal": folder / "mesh_normal_tangent.exr", "height": folder / "mesh_height.exr",
            "result": result, "ref": ref}


def run_preview(capsys, *args) -> tuple[int, str, str]:
    """`bakecli preview ARGS` through the real entry point (error boundary, exit codes)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["preview", *map(str, args)])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def parse_similarity(stdout: str) -> dict[str, tuple[float, float, int]]:
    out = {}
    for line in stdout.splitlines():
        m = SIMILARITY.match(line)
        if m:
            out[m[1]] = (float(m[2]), float(m[3]), int(m[4]))
    return out


def test_parallax_modes_ordered_against_high_at_grazing_view(heightfield, tmp_path, capsys):
    hf = heightfield
    code, out, err = run_preview(capsys, hf["low"], "--normal-map", hf["normal"], "--height-map",
                                 hf["height"], "--high", hf["high"], "--mode", "sheet",
                                 *GRAZING, "-o", tmp_path / "sheet.png")
    assert code == 0, err
    sim = parse_similarity(out)
    assert set(sim) == {"flat", "normal", "parallax", "pom", "displacement"}
    psnr = {m: v[0] for m, v in sim.items()}
    err8 = {m: v[1] for m, v in sim.items()}
    # pom closer than parallax, parallax closer than normal, by both figures, with room
    assert psnr["pom"] > psnr["parallax"] + 3 > psnr["normal"] + 6
    assert err8["pom"] < 0.5 * err8["parallax"] < 0.25 * err8["normal"]
    # and the normal map itself helps: normal mapping beats the bare low-poly
    assert err8["normal"] < 0.5 * err8["flat"]
    # displacement rebuilds the geometry: closer than the parallax approximation
    assert err8["displacement"] < err8["parallax"]
    # the picture holds the surface, with the sky only above the far edge
    assert all(v[2] > 0.9 * SIZE[0] * SIZE[1] for v in sim.values())


def test_json_figures_match_printed_lines(heightfield, tmp_path, capsys):
    import json

    hf = heightfield
    args = [hf["low"], "--normal-map", hf["normal"], "--height-map", hf["height"],
            "--high", hf["high"], "--mode", "pom", *GRAZING, "-o", tmp_path / "p.png"]
    code, out, _ = run_preview(capsys, *args)
    assert code == 0
    printed = parse_similarity(out)
    code, out_json, _ = run_preview(capsys, *args, "--json")
    assert code == 0
    doc = json.loads(out_json)
    assert set(doc["similarity"]) == {"pom"} == set(printed)
    assert doc["similarity"]["pom"]["psnr_db"] == pytest.approx(printed["pom"][0], abs=1e-3)
    assert doc["similarity"]["pom"]["mean_error"] == pytest.approx(printed["pom"][1],
                                                                   abs=1e-3)


def test_flat_quad_light_straight_on_is_lambert_in_the_middle():
    low = unit_quad()
    center, radius = frame_mesh(low)
    cam = orbit_camera(center, radius, azimuth=20, elevation=90, size=SIZE)
    albedo = (0.6, 0.5, 0.4)
    for light, cos in [((0, 0, 1), 1.0), ((0, np.sin(0.5), np.cos(0.5)), np.cos(0.5))]:
        shading = Shading(light=light, albedo=albedo, ambient=0.0, specular=0.0)
        img = Previewer(low, PreviewMaps(), cam, shading).render("flat")
        w, h = SIZE
        mid = img.color[h // 2 - 1:h // 2 + 1, w // 2 - 1:w // 2 + 1]
        assert img.mask[h // 2, w // 2]
        np.testing.assert_allclose(mid, np.broadcast_to(np.multiply(albedo, cos), mid.shape),
                                   rtol=0, atol=1e-6)
    # the written picture is that value sRGB-encoded
    assert to_srgb8(np.array([0.5, 0.0, 1.0])).tolist() == [188, 0, 255]
    codes = np.arange(256)
    assert np.array_equal(to_srgb8(srgb8_to_linear(codes)), codes)


def latlong_sphere(n: int = 16) -> MeshArrays:
    """A UV sphere with a seam (split vertices at u = 0 / 1), smooth normals = positions,
    uv = (longitude / 2 pi, latitude / pi + 1/2)."""
    lon = np.linspace(0, 2 * np.pi, 2 * n + 1)
    lat = np.linspace(-np.pi / 2, np.pi / 2, n + 1)
    lo, la = np.meshgrid(lon, lat)
    p = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1)
    uv = np.stack([lo / (2 * np.pi), la / np.pi + 0.5], -1)
    cols = 2 * n + 1
    idx = np.arange((n + 1) * cols).reshape(n + 1, cols)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    pos = p.reshape(-1, 3)
    return MeshArrays(pos, faces, pos.copy(), uv.reshape(-1, 2))


def test_normal_mode_with_flat_map_equals_flat_mode(tmp_path, capsys):
    sphere = latlong_sphere()
    write_mesh(sphere, tmp_path / "sphere.obj")
    flat = flat_normal_map(8)
    write_image(tmp_path / "flat8.png", np.full((8, 8, 3), [128, 128, 255], np.uint8))
    write_image(tmp_path / "flat.exr", flat)
    common = ["--view", "30,35", "--size", "96x72", "--light", "0.3,-0.5,0.8"]
    code, _, err = run_preview(capsys, tmp_path / "sphere.obj", "--mode", "flat", *common,
                               "-o", tmp_path / "flat.png")
    assert code == 0, err
    ref, meta, _ = read_image(tmp_path / "flat.png")
    assert meta["oiio:ColorSpace"].lower().startswith("srgb")
    assert (ref > 30).any()  # the sphere is lit
    # the EXR holds (0, 0, 1) exactly; 8-bit code 128 decodes to 1/255, not 0 (a 0.3 degree
    # tilt), which moves the sharp highlight by a level or two
    for name, tol in (("flat.exr", 1), ("flat8.png", 3)):
        code, _, err = run_preview(capsys, tmp_path / "sphere.obj", "--normal-map",
                                   tmp_path / name, "--mode", "normal", *common,
                                   "-o", tmp_path / "n.png")
        assert code == 0, err
        got, _, _ = read_image(tmp_path / "n.png")
        assert np.abs(got.astype(int) - ref.astype(int)).max() <= tol, name


def test_parallax_and_pom_exact_for_a_uniform_height():
    """With h = c everywhere the true surface is the low-poly lifted by c: parallax and pom
    must show the normal map where the lifted quad shows it. A 2 x 1 rectangle with
    uv in [0, 1]^2 makes the object-to-UV map anisotropic."""
    rect = MeshArrays(np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float),
                      np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0, 1], (4, 1)),
                      np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float))
    c = 0.15
    lifted = MeshArrays(rect.positions + [0, 0, c], rect.faces, rect.normals, rect.uvs)
    v, u = np.meshgrid(np.linspace(1, 0, 64, endpoint=False) - 1 / 128,
                       np.linspace(0, 1, 64, endpoint=False) + 1 / 128, indexing="ij")
    t = np.stack([0.5 * np.sin(2 * np.pi * 2 * u), 0.5 * np.cos(2 * np.pi * 3 * v),
                  np.ones_like(u)], -1)
    maps = PreviewMaps(normal=(t / np.linalg.norm(t, axis=-1, keepdims=True)).astype(
        np.float32), height=np.full((64, 64), c, np.float32))
    center, radius = frame_mesh(rect, maps.height)
    cam = orbit_camera(center, radius, azimuth=35, elevation=35, size=SIZE)
    truth = Previewer(lifted, maps, cam).render("normal")
    base = Previewer(rect, maps, cam)
    for mode in ("parallax", "pom"):
        img = base.render(mode)
        both = img.mask & truth.mask
        assert both.sum() > 0.5 * truth.mask.sum()
        diff = np.abs(img.srgb8()[both].astype(int) - truth.srgb8()[both].astype(int))
        assert diff.max() <= 1, mode
    # without the offset the picture is visibly wrong
    plain = base.render("normal")
    both = plain.mask & truth.mask
    assert np.abs(plain.srgb8()[both].astype(int) - truth.srgb8()[both]).mean() > 5


def test_rendering_is_deterministic(heightfield, tmp_path, capsys):
    hf = heightfield
    args = [hf["low"], "--normal-map", hf["normal"], "--height-map", hf["height"],
            "--mode", "pom", "--size", "64x48", "--view", "10,30"]
    images = []
    for k in range(2):
        code, _, err = run_preview(capsys, *args, "-o", tmp_path / f"{k}.png")
        assert code == 0, err
        images.append(read_image(tmp_path / f"{k}.png")[0])
    assert np.array_equal(images[0], images[1])
    assert (tmp_path / "0.png").read_bytes() == (tmp_path / "1.png").read_bytes()


def test_sheet_panels_are_the_single_mode_renders(heightfield):
    hf = heightfield
    low = hf["result"].low
    maps = PreviewMaps(normal=hf["result"].maps["normal-tangent"],
                       height=hf["result"].maps["height"])
    kw = dict(size=(64, 48), view=(40.0, 30.0))
    sheet = preview(low, maps, "sheet", high=hf["ref"], **kw)
    modes = ["flat", "normal", "parallax", "pom", "displacement", "high"]
    assert sheet.stats["modes"] == modes
    assert sheet.image.shape == (2 * (48 + LABEL_HEIGHT), 3 * 64, 3)
    for k, mode in enumerate(modes):
        r, col = divmod(k, 3)
        y0 = r * (48 + LABEL_HEIGHT) + LABEL_HEIGHT
        panel = sheet.image[y0:y0 + 48, col * 64:(col + 1) * 64]
        single = preview(low, maps, mode, high=hf["ref"], **kw).image
        assert np.array_equal(panel, single), mode
        label = sheet.image[y0 - LABEL_HEIGHT:y0, col * 64:(col + 1) * 64]
        assert label.max() > 150  # text was drawn on the dark bar


def test_bitmap_font_glyph():
    cover = bitmap_text("I", 20, 18, scale=2)
    # 'I' is 3 + 5 + 3 font pixels, each 2 x 2
    assert cover.sum() == 11 * 4
    assert cover[:, 6 + 4:6 + 6].sum() == 7 * 4  # the stem: the whole middle column


def test_similarity_figure():
    a = np.zeros((2, 2, 3), np.uint8)
    b = a.copy()
    b[0, 0] = 255
    mask = np.array([[True, False], [False, False]])
    s = similarity(a, mask, b, np.zeros_like(mask))
    assert s == {"psnr_db": 0.0, "mean_error": 255.0, "pixels": 1}
    s = similarity(a, np.ones_like(mask), b, np.ones_like(mask))
    assert s["pixels"] == 4 and s["mean_error"] == pytest.approx(255 / 4)
    assert s["psnr_db"] == pytest.approx(10 * np.log10(4))
    assert similarity(a, mask, a, mask)["psnr_db"] is None


@pytest.mark.parametrize("args, message", [
    (["--mode", "pom", "--normal-map", "{normal}"], "needs a height map"),
    (["--mode", "high"], "needs the high-poly"),
    (["--mode", "normal"], "needs a normal map"),
    (["--mode", "flat", "--view", "10"], "AZIMUTH,ELEVATION"),
    (["--mode", "flat", "--light", "0,0,0"], "non-zero"),
])
def test_errors_are_one_line_exit_2(heightfield, tmp_path, capsys, args, message):
    hf = heightfield
    args = [a.format(normal=hf["normal"]) for a in args]
    code, out, err = run_preview(capsys, hf["low"], *args, "-o", tmp_path / "x.png")
    assert code == 2
    assert message in err
    assert not (tmp_path / "x.png").exists()


def test_non_png_output_refused(heightfield, tmp_path, capsys):
    code, _, err = run_preview(capsys, heightfield["low"], "--mode", "flat", "-o",
                               tmp_path / "x.exr")
    assert code == 2 and "PNG" in err
    assert not list(Path(tmp_path).iterdir())


def test_map_metadata_decides_the_decode(tmp_path, capsys):
    """Object-space, tangent-space and DirectX (y-down) tangent maps of one bake render the
    same picture: the decode follows each map's bakecli:map and convention metadata, in
    the bake's MikkTSpace basis (a UV sphere with a seam, against a bumpy sphere)."""
    from analytic import bumpy_sphere_pair

    low = latlong_sphere(12)
    high = bumpy_sphere_pair(amplitude=0.03, k=5.0, high_subdiv=5)[1]
    write_mesh(low, tmp_path / "sphere.obj")
    for name, flags in (("gl", {}), ("dx", {"y_down": True})):
        bake(low, high, size=128, samples=1, maps="normal-object,normal-tangent",
             out_dir=tmp_path / name, **flags)
    common = ["--mode", "normal", "--view", "20,30", "--size", "96x72"]
    images = {}
    for key, path in (("object", "gl/mesh_normal_object.exr"),
                      ("tangent", "gl/mesh_normal_tangent.exr"),
                      ("tangent-dx", "dx/mesh_normal_tangent.exr")):
        code, _, err = run_preview(capsys, tmp_path / "sphere.obj", "--normal-map",
                                   tmp_path / path, *common, "-o", tmp_path / f"{key}.png")
        assert code == 0, err
        images[key] = read_image(tmp_path / f"{key}.png")[0].astype(int)
    code, _, _ = run_preview(capsys, tmp_path / "sphere.obj", *common[2:], "--mode", "flat",
                             "-o", tmp_path / "flat.png")
    flat = read_image(tmp_path / "flat.png")[0].astype(int)
    assert np.abs(images["tangent-dx"] - images["tangent"]).max() <= 1
    d = np.abs(images["object"] - images["tangent"])
    assert d.mean() < 0.3 and np.percentile(d, 99.5) <= 2
    # and the bumps are there: the mapped pictures are far from the bare low-poly
    on = (flat != flat[0, 0]).any(axis=-1)  # the sphere's pixels (the corner is sky)
    assert np.abs(images["tangent"] - flat)[on].mean() > 10 * d[on].mean() + 1


def test_displacement_tessellation_options(heightfield, tmp_path, capsys):
    import json

    hf = heightfield
    base = [hf["low"], "--height-map", hf["height"], "--mode", "displacement", "--size",
            "48x36", "-o", tmp_path / "d.png"]
    code, out, err = run_preview(capsys, *base, "--level", "3", "--json")
    assert code == 0, err
    assert json.loads(out)["displaced_faces"] == 2 * 4 ** 3  # the quad's 2 faces, level 3
    code, out, _ = run_preview(capsys, *base, "--max-edge", "0.05", "--json")
    assert code == 0 and json.loads(out)["displaced_faces"] > 2 * 4 ** 4
    code, _, err = run_preview(capsys, *base, "--level", "2", "--max-edge", "0.1")
    assert code == 2 and "not both" in err


def test_zero_parallax_scale_is_plain_normal_mapping(heightfield):
    hf = heightfield
    maps = PreviewMaps(normal=hf["result"].maps["normal-tangent"],
                       height=hf["result"].maps["height"])
    center, radius = frame_mesh(hf["result"].low, maps.height)
    cam = orbit_camera(center, radius, azimuth=60, elevation=30, size=(64, 48))
    flat = Previewer(hf["result"].low, maps, cam, height_scale=0.0)
    plain = flat.render("normal").color
    for mode in ("parallax", "pom"):
        assert np.array_equal(flat.render(mode).color, plain), mode


@pytest.mark.parametrize("bitangent", ["per-pixel", "per-vertex"])
def test_normal_mode_decodes_in_the_frames_the_bake_used(heightfield, bitangent):
    """One frames type (issue 16): the frames the preview decodes in are those the bake
    built (`frames.low_frames`, sliver repair included), bit for bit."""
    from bakecli.frames import low_frames

    hf = heightfield
    low = hf["result"].low
    maps = PreviewMaps(normal=flat_normal_map(4), bitangent=bitangent)
    p = Previewer(low, maps, orbit_camera(*frame_mesh(low), size=(48, 36)))
    p.render("normal")
    baked = hf["result"].frames
    for name in ("position", "normal", "ray_normal", "tangent", "sign", "bitangent"):
        assert np.array_equal(getattr(p._frames, name), getattr(baked, name)), name
        assert np.array_equal(getattr(p._frames, name), getattr(low_frames(low), name)), name


def test_an_ao_map_darkens_the_ambient_term_only():
    """Light from behind the quad: only the ambient term lights it, albedo * ambient *
    ao, with ao the map's value at the pixel's uv (a left-right ramp here); lit from the
    front the key light is not darkened."""
    low = unit_quad()
    center, radius = frame_mesh(low)
    cam = orbit_camera(center, radius, azimuth=0, elevation=90, size=SIZE)
    ramp = np.tile(np.linspace(0.0, 1.0, 64, dtype=np.float32), (64, 1))
    maps = PreviewMaps(ao=ramp)
    albedo = (0.5, 0.5, 0.5)
    back = Shading(light=(0, 0, -1), albedo=albedo, ambient=0.4, specular=0.0)
    dark = Previewer(low, maps, cam, back).render("flat")
    plain = Previewer(low, PreviewMaps(), cam, back).render("flat")
    w, h = SIZE
    row = dark.color[h // 2, :, 0][dark.mask[h // 2]]
    assert np.allclose(plain.color[h // 2, :, 0][plain.mask[h // 2]], 0.5 * 0.4, atol=1e-6)
    quarter = len(row) // 4  # the ramp rises left to right (the map wraps at its edges)
    inner = row[quarter:-quarter]
    assert (np.diff(inner) > 0).all() and inner[0] < 0.3 * 0.2 < 0.7 * 0.2 < inner[-1]
    assert abs(row[len(row) // 2] - 0.2 * 0.5) < 0.2 / 64  # ao 0.5 in the middle
    front = Shading(light=(0, 0, 1), albedo=albedo, ambient=0.0, specular=0.0)
    lit = Previewer(low, maps, cam, front).render("flat")
    np.testing.assert_allclose(lit.color[h // 2, w // 2], 0.5, atol=1e-6)


def test_a_scaled_color_map_colours_the_low_poly(tmp_path):
    """--color-map: a position map baked for the quad (rgb = xyz in the high-poly's box)
    is the flat mode's albedo: lit straight on (no ambient, no specular) a pixel's colour
    is the map's stored rgb at its uv; a curvature map of the flat quad reads 0.5 grey;
    a normal map is no colour."""
    from bakecli import BakeSettings, bake
    from bakecli.errors import InputError
    from bakecli.mesh.meshio import MeshArrays
    from bakecli.preview import read_maps

    low = unit_quad()
    high = MeshArrays(low.positions * [1.0, 1.0, 0.0] + [0, 0, 0.01], low.faces)
    result = bake(low, high, BakeSettings(size=64, samples=1, padding=2,
                                          maps=("position", "curvature", "normal-tangent")),
                  out_dir=tmp_path, keep_maps=False)
    paths = dict(zip(("position", "curvature", "normal-tangent"), result.files,
                     strict=False))
    center, radius = frame_mesh(low)
    cam = orbit_camera(center, radius, azimuth=0, elevation=90, size=SIZE)
    front = Shading(light=(0, 0, 1), ambient=0.0, specular=0.0)
    maps = read_maps(None, color_path=paths["position"])
    r = Previewer(low, maps, cam, front).render("flat")
    w, h = SIZE
    row = r.color[h // 2][r.mask[h // 2]][1:-1]  # (the map wraps at its edges)
    assert (np.diff(row[:, 0]) > 0).all() and row[0, 0] < 0.1 and row[-1, 0] > 0.9
    assert np.allclose(row[:, 1], 0.5, atol=0.02)  # v = 0.5 at the middle row
    assert np.allclose(row[:, 2], 0.5, atol=1e-6)  # a flat axis reads 0.5
    grey = Previewer(low, read_maps(None, color_path=paths["curvature"]), cam,
                     front).render("flat")
    assert np.allclose(grey.color[grey.mask], 0.5, atol=1e-6)
    with pytest.raises(InputError, match="not shown as a colour"):
        read_maps(None, color_path=paths["normal-tangent"])
