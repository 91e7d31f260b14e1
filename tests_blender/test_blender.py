"""test_blender.py: Blender as the consumer of our maps (`make test-blender`).

Runs in bakecli's venv; Blender (the PyPI `bpy` wheel) runs in its own venv, whose python
is `$BAKECLI_BPY_PYTHON` (default `.venv-blender/bin/python`), through blender_scene.py.
Without that interpreter every test here fails: this suite is never skipped.

Per sample pair (sample_assets/: crate, spot, drum) bakecli bakes the default tangent-space
map, as PNG and as EXR; Blender bakes the same pair itself (selected to active, the same
ray reach and padding); Cycles renders the high-poly, the flat low-poly and the low-poly
with each map in a Normal Map node from 3 views. Our render must be as close to the
high-poly's as Blender's bake's render is (PSNR within 0.5 dB), per view. The PSNR table is
written to out/test-blender/psnr.md.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "sample_assets"
SCENE = Path(__file__).with_name("blender_scene.py")
RESULTS = ROOT / "out" / "test-blender"
PAIRS = ["crate", "spot", "drum"]
#: bakecli's entry point in the venv running the tests
BAKECLI = str(Path(sys.executable).with_name("bakecli"))
#: The maps are baked at 512 x 512 (padding 4) with 4 samples per texel: enough texels
#: for a 256 x 256 render, and fast.
BAKE_SIZE = 512
BAKE_SAMPLES = 4
#: Views as (azimuth, elevation) degrees, Z up: three sides, one from below.
VIEWS = [(35.0, 30.0), (155.0, 30.0), (275.0, -20.0)]
#: How much worse than Blender's own bake our render may be, dB of PSNR.
PSNR_MARGIN_DB = 0.5


def _bpy_python() -> str:
    """The bpy venv's interpreter; fails the test (never skips) when it is missing."""
    path = os.environ.get("BAKECLI_BPY_PYTHON", str(ROOT / ".venv-blender" / "bin" / "python"))
    if not Path(path).is_file():
        pytest.fail(f"{path}: no bpy interpreter; run `make test-blender`, which installs it")
    return path


def _blender(command: str, job: dict, out: Path) -> None:
    """Run blender_scene.py `command` on `job` in the bpy venv; fail with its log."""
    job = {**job, "out": str(out)}
    job_path = out / f"{command}_job.json"
    job_path.write_text(json.dumps(job))
    proc = subprocess.run([_bpy_python(), str(SCENE), command, str(job_path)],
                          capture_output=True, text=True, timeout=900)
    if proc.returncode != 0:
        pytest.fail(f"blender_scene.py {command} failed ({proc.returncode}):\n"
                    f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")


def _bake(pair: str, out: Path, fmt: str) -> dict:
    """bakecli's default tangent-space bake of a sample pair; its --json report."""
    cmd = [BAKECLI, "-q", "bake",
           str(ASSETS / f"{pair}_low.obj"), str(ASSETS / f"{pair}_high.ply"), "-o", str(out),
           "--size", str(BAKE_SIZE), "--samples", str(BAKE_SAMPLES),
           "--maps", "normal-tangent", "--format", fmt, "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def _read_rgba8(path: str) -> np.ndarray:
    """(H, W, 4) uint8 pixels of a PNG."""
    image = oiio.ImageInput.open(path)
    assert image is not None, oiio.geterror()
    try:
        return image.read_image("uint8")
    finally:
        image.close()


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR (dB) of the RGB of two 8-bit sRGB RGBA renders, over the pixels where either
    shows the object (alpha > 0), values scaled to [0, 1] (as `bakecli preview` does)."""
    sel = (image[..., 3] > 0) | (reference[..., 3] > 0)
    diff = (image[sel, :3].astype(np.float64) - reference[sel, :3]) / 255.0
    return 10.0 * math.log10(1.0 / float(np.mean(diff ** 2)))


@pytest.fixture(scope="module")
def baked(tmp_path_factory) -> dict:
    """{pair: (folder, bake report, low-poly as baked)}: each pair baked as PNG and EXR.
    The low-poly is the one the bake wrote (`<low>_unwrapped.obj`, our UVs) when it
    unwrapped (spot has no UVs), else the sample file itself."""
    result = {}
    for pair in PAIRS:
        base = tmp_path_factory.mktemp(pair)
        report = _bake(pair, base / "maps", "png")
        _bake(pair, base / "maps", "exr")
        written = base / "maps" / f"{pair}_low_unwrapped.obj"
        low = written if report["unwrapped"] else ASSETS / f"{pair}_low.obj"
        assert low.is_file(), low
        result[pair] = (base, report, low)
    return result


@pytest.fixture(scope="module")
def renders(baked) -> dict:
    """{pair: {name: [PSNR against the high-poly per view]}} for the flat low-poly,
    Blender's bake and our PNG and EXR maps."""
    table = {}
    for pair in PAIRS:
        base, report, low = baked[pair]
        stem = base / "maps" / f"{pair}_low_normal_tangent"
        job = {"low": str(low), "high": str(ASSETS / f"{pair}_high.ply"),
               "bake_size": [BAKE_SIZE, BAKE_SIZE], "front": report["front"],
               "rear": report["rear"], "padding": BAKE_SIZE // 128,
               "bake_samples": BAKE_SAMPLES, "samples": 16, "render_size": 256,
               "views": VIEWS, "maps": {"png": f"{stem}.png", "exr": f"{stem}.exr"}}
        out = base / "render"
        out.mkdir()
        _blender("render", job, out)
        written = json.loads((out / "render.json").read_text())
        high = [_read_rgba8(p) for p in written["high"]]
        table[pair] = {name: [psnr(_read_rgba8(p), h) for p, h in zip(paths, high, strict=True)]
                       for name, paths in written.items() if name != "high"}
    _write_table(table)
    return table


def _write_table(table: dict) -> None:
    """out/test-blender/psnr.md: PSNR (dB) against the high-poly render, per view."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    lines = ["| pair | low-poly shaded with | " + " | ".join(f"view {i}" for i in
                                                        range(len(VIEWS))) + " |",
             "|---|---|" + "---:|" * len(VIEWS)]
    for pair, rows in table.items():
        for name, values in rows.items():
            lines.append(f"| {pair} | {name} | " + " | ".join(f"{v:.2f}" for v in values)
                         + " |")
    (RESULTS / "psnr.md").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("pair", PAIRS)
@pytest.mark.parametrize("fmt", ["png", "exr"])
def test_render_as_close_as_blenders_bake(renders, pair, fmt):
    """Our map in a Normal Map node renders as close to the high-poly as Blender's own
    bake does (PSNR within 0.5 dB on every view), and a map matters at all (Blender's
    bake is clearly closer than the flat low-poly, else this test could not fail)."""
    rows = renders[pair]
    for view, (ours, blender, flat) in enumerate(zip(rows[fmt], rows["blender_bake"],
                                                     rows["flat"], strict=True)):
        assert blender > flat + 1.0, (pair, view, blender, flat)
        assert ours >= blender - PSNR_MARGIN_DB, (
            f"{pair} {fmt} view {view}: {ours:.2f} dB against Blender's bake {blender:.2f} dB")


# ------------------------------------------------------------------------------------------
# MikkTSpace: Blender's Mesh.calc_tangents() on our written low-poly
# ------------------------------------------------------------------------------------------

#: Largest angle (degrees) allowed between Blender's tangent and ours at any corner, both
#: computed from Blender's corner normals. Blender's MikkTSpace is a C++ port of
#: mikktspace.c whose float arithmetic is not ours bit for bit (measured: up to 0.0008
#: degrees on spot).
TANGENT_TOLERANCE_DEG = 0.002
#: Largest angle (degrees) allowed between the normals Blender imports from our OBJ and
#: the file's: Blender stores custom normals in its own per-fan encoding and changes a
#: few (measured: 2 of spot's 3,600 corners, by 0.14 degrees).
NORMAL_TOLERANCE_DEG = 0.5


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-row angle (degrees) between two (n, 3) arrays of vectors."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    return np.degrees(np.arctan2(cross, np.sum(a * b, axis=1)))


def _blender_and_our_tangents(low_path: Path, out: Path,
                              basis: str = "mikktspace-blender") -> tuple[dict, dict]:
    """Blender's per-corner arrays (tangents.npz) and ours in `basis` (default the one
    `--target blender` bakes with), for the OBJ at `low_path`, in the same corner order
    (checked: Blender keeps the file's faces and corners)."""
    from bakecli.frames import low_frames
    from bakecli.mesh.meshio import load_mesh
    from bakecli.tangents import corner_tangents

    _blender("tangents", {"low": str(low_path)}, out)
    theirs = dict(np.load(out / "tangents.npz"))
    low = load_mesh(low_path, role="low-poly")
    assert np.array_equal(theirs["face_loop_total"], np.full(len(low.faces), 3))
    assert np.array_equal(theirs["face_loop_start"], 3 * np.arange(len(low.faces)))
    frames = low_frames(low, basis=basis)
    f = len(low.faces)
    # our MikkTSpace on exactly Blender's corner arrays (so that only the algorithm differs)
    same_input, same_input_sign = corner_tangents(
        theirs["corner_positions"].reshape(f, 3, 3), theirs["corner_normals"].reshape(f, 3, 3),
        theirs["corner_uvs"].reshape(f, 3, 2), basis=basis)
    ours = {"corner_positions": low.positions[low.faces].reshape(-1, 3),
            "corner_uvs": low.uvs[low.faces].reshape(-1, 2),
            "corner_normals": frames.normal.reshape(-1, 3),
            "tangents": frames.tangent.reshape(-1, 3),
            "bitangent_sign": frames.sign.reshape(-1),
            "tangents_on_blender_normals": same_input.reshape(-1, 3),
            "sign_on_blender_normals": same_input_sign.reshape(-1)}
    np.testing.assert_allclose(theirs["corner_positions"], ours["corner_positions"],
                               atol=1e-6)
    np.testing.assert_allclose(theirs["corner_uvs"], ours["corner_uvs"], atol=1e-6)
    return theirs, ours


def _tangent_report(name: str, theirs: dict, ours: dict) -> dict:
    """Blender against us, written to out/test-blender/tangents.json: max angles (degrees)
    of the imported normals against the file's, of the tangents computed on Blender's
    normals (the algorithm alone) and of the tangents as baked (from the file's normals:
    what the map's texels carry); sign mismatches, and corners with a changed normal."""
    normal_deg = _angles_deg(theirs["corner_normals"], ours["corner_normals"])
    report = {
        "mesh": name, "corners": int(len(ours["tangents"])),
        "normal_max_deg": float(normal_deg.max()),
        "normals_changed_over_0.01_deg": int((normal_deg > 0.01).sum()),
        "tangent_max_deg": float(_angles_deg(theirs["tangents"],
                                             ours["tangents_on_blender_normals"]).max()),
        "sign_mismatches": int((theirs["bitangent_sign"]
                                != ours["sign_on_blender_normals"]).sum()),
        "tangent_as_baked_max_deg": float(_angles_deg(theirs["tangents"],
                                                      ours["tangents"]).max()),
        "sign_as_baked_mismatches": int((theirs["bitangent_sign"]
                                         != ours["bitangent_sign"]).sum()),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / "tangents.json"
    rows = json.loads(path.read_text()) if path.exists() else {}
    rows[name] = report
    path.write_text(json.dumps(rows, indent=1, sort_keys=True))
    return report


@pytest.mark.parametrize("pair", PAIRS)
def test_blender_tangents_equal_ours(tmp_path, baked, pair):
    """Blender's MikkTSpace on the low-poly as baked (our UVs and normals, imported as a
    user would) equals ours, corner by corner: the same sign everywhere and the tangent
    within TANGENT_TOLERANCE_DEG."""
    theirs, ours = _blender_and_our_tangents(baked[pair][2], tmp_path)
    report = _tangent_report(pair, theirs, ours)
    assert report["sign_mismatches"] == 0, report
    assert report["tangent_max_deg"] <= TANGENT_TOLERANCE_DEG, report
    assert report["normal_max_deg"] <= NORMAL_TOLERANCE_DEG, report
    assert report["sign_as_baked_mismatches"] == 0, report


def _unpaired_edge_mesh():
    """Issue 13's 5-triangle mesh on which mikktspace.c leaves edge E-G unpaired (its last
    edge bucket is not sub-sorted), which changes the tangents at E and G by up to 8.7
    degrees; area-weighted smooth normals, UVs 0.3 * (x + 0.2 y^2, y + 0.2 x^2) + 0.5."""
    from bakecli.mesh.meshio import MeshArrays

    a, b, c, d, e, g, h = range(7)
    positions = np.array([[-0.6, 0.7, 0.15], [0, 0, 0], [-0.9, -0.3, 0], [1.2, 1, 0.3],
                          [1, 0, 0.2], [0.4, 0.9, -0.1], [0.7, -0.8, 0.1]])
    faces = np.array([[a, b, c], [d, e, g], [e, h, b], [g, b, a], [e, b, g]])
    tri = positions[faces]
    face_cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2 * area * n
    normals = np.zeros_like(positions)
    np.add.at(normals, faces.reshape(-1), np.repeat(face_cross, 3, axis=0))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    x, y = positions[:, 0], positions[:, 1]
    uvs = 0.3 * np.stack([x + 0.2 * y ** 2, y + 0.2 * x ** 2], axis=1) + 0.5
    return MeshArrays(positions, faces, normals, uvs)


def test_blender_pairs_the_edge_mikktspace_c_leaves_unpaired(tmp_path):
    """On issue 13's reproduction, Blender's MikkTSpace (its C++ port) gives bakecli's
    fully paired tangents (the `--target blender` basis), not mikktspace.c's
    (data/unpaired_edge_mikktspace_c.npz, which differ from those by up to 8.7 degrees on 6
    corners), while bakecli's default basis is mikktspace.c's, bit for bit."""
    from bakecli.frames import low_frames
    from bakecli.mesh.meshio import load_mesh, write_mesh

    path = write_mesh(_unpaired_edge_mesh(), tmp_path / "unpaired_edge.obj")
    theirs, ours = _blender_and_our_tangents(path, tmp_path)
    reference = np.load(Path(__file__).with_name("data") / "unpaired_edge_mikktspace_c.npz")
    np.testing.assert_array_equal(reference["corner_positions"],
                                  ours["corner_positions"].astype(np.float32))
    apart = _angles_deg(reference["tangents"], ours["tangents"]) > 1.0
    assert apart.sum() == 6  # the case does separate the two pairings
    default_basis = low_frames(load_mesh(path, role="low-poly"))
    np.testing.assert_array_equal(default_basis.tangent.reshape(-1, 3).astype(np.float32),
                                  reference["tangents"])
    report = _tangent_report("unpaired_edge", theirs, ours)
    report["blender_vs_mikktspace_c_max_deg"] = float(
        _angles_deg(theirs["tangents"], reference["tangents"]).max())
    assert report["sign_mismatches"] == 0, report
    assert report["tangent_max_deg"] <= TANGENT_TOLERANCE_DEG, report
    assert report["blender_vs_mikktspace_c_max_deg"] > 1.0, report


# ------------------------------------------------------------------------------------------
# Texture transfer: the high-poly's texture on the low-poly, rendered against the high-poly
# ------------------------------------------------------------------------------------------

#: The texture pair's size: a UV sphere high-poly (lat-long UVs) and an icosphere
#: low-poly that bakecli unwraps (other UVs, other triangles).
TEXTURE_SIZE = 512


def _uv_sphere(rows: int, cols: int):
    """A unit UV sphere, `rows` x `cols` quads, lat-long UVs (u around, v up), the seam
    and the poles split so the UVs are continuous on every face."""
    from bakecli.mesh.meshio import MeshArrays

    th = np.linspace(0, np.pi, rows + 1)
    ph = np.linspace(0, 2 * np.pi, cols + 1)
    t, p = np.meshgrid(th, ph, indexing="ij")
    pos = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)
    uv = np.stack([p / (2 * np.pi), 1 - t / np.pi], -1)
    idx = np.arange((rows + 1) * (cols + 1)).reshape(rows + 1, cols + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    pos, uv = pos.reshape(-1, 3), uv.reshape(-1, 2)
    area = np.linalg.norm(np.cross(pos[faces[:, 1]] - pos[faces[:, 0]],
                                   pos[faces[:, 2]] - pos[faces[:, 0]]), axis=1)
    return MeshArrays(pos, faces[area > 1e-12], pos.copy(), uv)


def _texture_image(size: int) -> np.ndarray:
    """(size, size, 3) uint8 sRGB: a coloured checker of 8 x 4 cells (sharp edges) over
    smooth waves, so both filtering and placement show in a render."""
    c = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(c, 1 - c)
    checker = ((np.floor(u * 8) + np.floor(v * 4)) % 2)[..., None]
    waves = 0.5 + 0.5 * np.stack([np.sin(2 * np.pi * 3 * u), np.cos(2 * np.pi * 2 * v),
                                  np.sin(2 * np.pi * (u + v))], -1)
    rgb = 0.25 + 0.5 * (0.6 * checker * np.array([1.0, 0.6, 0.2]) + 0.4 * waves)
    return np.rint(np.clip(rgb, 0, 1) * 255).astype(np.uint8)


def test_texture_transfer_renders_as_close_as_blenders_bake(tmp_path):
    """bakecli's texture map of a textured UV sphere onto an unwrapped icosphere renders
    (Cycles, unlit, 3 views) as close to the high-poly as Blender's own EMIT bake of the
    same transfer does (PSNR within 0.5 dB per view), and the texture matters (Blender's
    bake is clearly closer than flat grey). The table: out/test-blender/texture_psnr.md."""
    import trimesh

    from bakecli.imagefile import write_image
    from bakecli.mesh.meshio import MeshArrays, write_mesh

    high = write_mesh(_uv_sphere(96, 192), tmp_path / "ball_high.obj")
    ico = trimesh.creation.icosphere(3)
    low = write_mesh(MeshArrays(np.asarray(ico.vertices), np.asarray(ico.faces),
                                np.asarray(ico.vertex_normals)), tmp_path / "ball_low.obj")
    texture = tmp_path / "albedo.png"
    write_image(texture, _texture_image(1024))
    out = tmp_path / "maps"
    cmd = [BAKECLI, "-q", "bake", str(low), str(high), "-o", str(out), "--size",
           str(TEXTURE_SIZE), "--samples", str(BAKE_SAMPLES), "--maps", "texture",
           "--texture", str(texture), "--format", "png", "--bit-depth", "8", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["unwrapped"]
    job = {"low": str(out / "ball_low_unwrapped.obj"), "high": str(high),
           "texture": str(texture), "map": str(out / "ball_low_texture.png"),
           "bake_size": [TEXTURE_SIZE, TEXTURE_SIZE], "front": report["front"],
           "rear": report["rear"], "padding": TEXTURE_SIZE // 128,
           "bake_samples": BAKE_SAMPLES, "samples": 16, "render_size": 256,
           "views": VIEWS}
    render = tmp_path / "render"
    render.mkdir()
    _blender("texture", job, render)
    written = json.loads((render / "render.json").read_text())
    reference = [_read_rgba8(p) for p in written["high"]]
    rows = {name: [psnr(_read_rgba8(p), h) for p, h in zip(paths, reference, strict=True)]
            for name, paths in written.items() if name != "high"}
    RESULTS.mkdir(parents=True, exist_ok=True)
    lines = ["| texture transfer, low-poly shows | " + " | ".join(
        f"view {i}" for i in range(len(VIEWS))) + " |", "|---|" + "---:|" * len(VIEWS)]
    lines += [f"| {name} | " + " | ".join(f"{v:.2f}" for v in values) + " |"
              for name, values in rows.items()]
    (RESULTS / "texture_psnr.md").write_text("\n".join(lines) + "\n")
    for view, (ours, blender, grey) in enumerate(zip(rows["bakecli"], rows["blender_emit"],
                                                     rows["grey"], strict=True)):
        assert blender > grey + 1.0, (view, blender, grey)
        assert ours >= blender - PSNR_MARGIN_DB, (
            f"texture view {view}: {ours:.2f} dB against Blender's bake {blender:.2f} dB")
