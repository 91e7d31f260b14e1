"""Bad input through the real CLI: exit code, one line naming the file, nothing left behind.

Each kind of bad input runs at least once as a real process, ``.venv/bin/bakecli bake ...``
(`run_bake`), so the console entry point, `main()`'s error boundary and the exit codes are
what is tested: 2 for a usage or input error, 1 for a bake that ran and failed its checks.
Further variants of a kind call the same `main()` in this process (`run_main`: identical
code path once the interpreter runs, without ~0.8 s of imports per case). Each failure
must print exactly one line on stderr, ``bakecli: error: ...``, naming the file (or the
option) and the problem, never a traceback, and leave no map and no temp file
(``.*.tmp*``) in the output folder.

Inputs the bake tolerates (quads, degenerate and zero-UV-area triangles, UVs outside
[0, 1], overlapping islands) are checked against truth: the map they give equals the map
of an equivalent clean input.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

BAKECLI = str(Path(sys.executable).with_name("bakecli"))
SMALL = ["--size", "16", "--samples", "1"]

# ---------------------------------------------------------------------------- builders


def obj_text(positions, faces, uvs=None, normals=None) -> str:
    """OBJ text with one shared index per corner (v/vt/vn alike), 1-based."""
    def row(tag: str, values) -> list[str]:
        return [f"{tag} " + " ".join(repr(float(x)) for x in r) for r in np.asarray(values)]

    lines = row("v", positions)
    if uvs is not None:
        lines += row("vt", uvs)
    if normals is not None:
        lines += row("vn", normals)
    for face in faces:
        if uvs is not None and normals is not None:
            refs = [f"{i + 1}/{i + 1}/{i + 1}" for i in face]
        elif uvs is not None:
            refs = [f"{i + 1}/{i + 1}" for i in face]
        elif normals is not None:
            refs = [f"{i + 1}//{i + 1}" for i in face]
        else:
            refs = [str(i + 1) for i in face]
        lines.append("f " + " ".join(refs))
    return "\n".join(lines) + "\n"


QUAD_P = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
QUAD_UV = [[0, 0], [1, 0], [1, 1], [0, 1]]
QUAD_N = [[0, 0, 1]] * 4
QUAD_F = [[0, 1, 2], [0, 2, 3]]
#: a unit quad low-poly at z = 0 with uv = xy and normal +z
LOW_OBJ = obj_text(QUAD_P, QUAD_F, QUAD_UV, QUAD_N)
#: a high-poly plane above it, rising with x (z = 0.004 at x = -0.1, 0.016 at x = 1.1), so
#: the height map varies with u: height(u) = 0.005 + 0.01 u
HIGH_OBJ = obj_text([[-0.1, -0.1, 0.004], [1.1, -0.1, 0.016], [1.1, 1.1, 0.016],
                     [-0.1, 1.1, 0.004]], QUAD_F)


def write(path: Path, data: str | bytes) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data)
    return path


@pytest.fixture
def meshes(tmp_path: Path) -> tuple[Path, Path]:
    """(low.obj, high.obj) in tmp_path."""
    return write(tmp_path / "low.obj", LOW_OBJ), write(tmp_path / "high.obj", HIGH_OBJ)


# ------------------------------------------------------------------------------ helpers


def run_bake(*args: str | os.PathLike, cwd: Path | None = None, timeout: float = 120,
             **popen) -> subprocess.CompletedProcess:
    """Run ``bakecli [-q] bake ARGS`` and capture its output (text)."""
    return subprocess.run([BAKECLI, "bake", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, **popen)


def run_main(capsys, *args: str | os.PathLike) -> subprocess.CompletedProcess:
    """Call `bakecli.cli.main.main(["bake", *args])` here; its exit code and output.

    main() installs SIGINT/SIGTERM handlers: they are put back afterwards.
    """
    from bakecli.cli.main import main

    argv = ["bake", *map(str, args)]
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    capsys.readouterr()
    try:
        main(argv)
        code = 0
    except SystemExit as exc:
        code = exc.code
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out, err)


@pytest.fixture
def cli(capsys):
    """cli(*args, process=False): `run_main` in this process, or `run_bake` when process."""

    def run(*args, process: bool = False, **kwargs):
        return run_bake(*args, **kwargs) if process else run_main(capsys, *args)

    return run


def temp_files(root: Path) -> list[Path]:
    """Files named like an unfinished atomic write, anywhere under `root`."""
    return sorted(root.rglob(".*.tmp*"))


def assert_clean_failure(proc: subprocess.CompletedProcess, code: int, *needles: str,
                         out: Path | None = None, before: list[str] | None = None) -> str:
    """Exit `code`, one ``bakecli: error:`` line containing every needle, no traceback,
    and `out` holding exactly the files `before` (none when None)."""
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith("bakecli: error: "), line
    for needle in needles:
        assert needle in line, (needle, line)
    if out is not None:
        assert_outputs(out, before or [])
    return line


def assert_outputs(out: Path, expected: list[str]) -> None:
    """`out` holds exactly `expected` (file names); a missing folder holds nothing."""
    names = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert names == sorted(expected), names
    assert temp_files(out.parent) == []


MAPS = ["low_height.exr", "low_normal_object.exr", "low_normal_tangent.exr"]


def read_map(path: Path) -> np.ndarray:
    """A baked map's decoded values, (H, W, 3) vectors or (H, W, 1) heights, float64."""
    from bakecli.mapfile import read_map as read_baked_map

    values = read_baked_map(path).values.astype(np.float64)
    return values if values.ndim == 3 else values[..., None]


def without_dac_override() -> dict:
    """subprocess arguments under which file permissions bind even for root.

    chmod 000 is no barrier to root, who holds CAP_DAC_OVERRIDE (and CAP_DAC_READ_SEARCH).
    Dropping both from the child's capability bounding set before it execs bakecli makes
    root an ordinary owner (mode 000: no access), while its own files (the interpreter,
    the venv) stay readable. Not root: nothing to do.
    """
    if os.geteuid() != 0:
        return {}
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    pr_capbset_drop, cap_dac_override, cap_dac_read_search = 24, 1, 2

    def drop() -> None:
        for cap in (cap_dac_override, cap_dac_read_search):
            if libc.prctl(pr_capbset_drop, cap, 0, 0, 0) != 0:
                raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")

    return {"preexec_fn": drop}


# ------------------------------------------------------------- missing and bad files


@pytest.mark.parametrize("which", ["low", "high", "cage"])
def test_missing_file(cli, meshes, tmp_path, which):
    low, high = meshes
    args = {"low": [tmp_path / "nope.obj", high], "high": [low, tmp_path / "nope.obj"],
            "cage": [low, high, "--cage", tmp_path / "nope.obj"]}[which]
    role = {"low": "low-poly", "high": "high-poly", "cage": "cage"}[which]
    proc = cli(*args, "-o", tmp_path / "out", *SMALL, process=which == "high")
    assert_clean_failure(proc, 2, "nope.obj", f"{role} file does not exist",
                         out=tmp_path / "out")


def test_directory_as_mesh(cli, meshes, tmp_path):
    low, _ = meshes
    (tmp_path / "folder.obj").mkdir()
    proc = cli(low, tmp_path / "folder.obj", "-o", tmp_path / "out", *SMALL, process=True)
    assert_clean_failure(proc, 2, "folder.obj", "high-poly is a directory",
                         out=tmp_path / "out")


def test_fifo_is_refused_not_read(cli, meshes, tmp_path):
    """A named pipe with no writer would block a reader forever: refused up front."""
    low, _ = meshes
    os.mkfifo(tmp_path / "pipe.obj")
    proc = cli(low, tmp_path / "pipe.obj", "-o", tmp_path / "out", *SMALL, process=True,
               timeout=30)
    assert_clean_failure(proc, 2, "pipe.obj", "not a regular file", out=tmp_path / "out")


@pytest.mark.parametrize("name", ["high.3ds", "high.txt", "high"])
def test_unknown_extension(cli, meshes, tmp_path, name):
    low, _ = meshes
    write(tmp_path / name, HIGH_OBJ)  # valid OBJ text: the extension alone decides
    proc = cli(low, tmp_path / name, "-o", tmp_path / "out", *SMALL,
               process=name == "high.3ds")
    assert_clean_failure(proc, 2, name, "unknown mesh format", "obj, ply",
                         out=tmp_path / "out")


def test_unreadable_file(meshes, tmp_path):
    """chmod 000, and the permission really applies (see `without_dac_override`)."""
    low, high = meshes
    high.chmod(0)
    try:
        proc = run_bake(low, high, "-o", tmp_path / "out", *SMALL, **without_dac_override())
    finally:
        high.chmod(0o644)
    assert_clean_failure(proc, 2, "high.obj", "is not readable", out=tmp_path / "out")


def test_unreadable_file_library(meshes, monkeypatch):
    """The loader's own refusal where the OS says EACCES on open (the CLI's click.Path
    check comes first; library callers get this)."""
    import bakecli.mesh.meshio as meshio
    from bakecli.errors import InputError

    _, high = meshes
    real_open = open

    def deny(path, *args, **kwargs):
        if Path(path) == high:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(meshio, "open", deny, raising=False)
    with pytest.raises(InputError, match="high.obj: cannot read high-poly.*Permission denied"):
        meshio.load_mesh(high, role="high-poly")


# ------------------------------------------------------------ truncated and corrupt


def _box(file_type: str, **kwargs) -> bytes:
    import trimesh

    data = trimesh.creation.box().export(file_type=file_type, **kwargs)
    return data.encode() if isinstance(data, str) else data


def _high_obj_with_normals() -> str:
    return obj_text([[-0.1, -0.1, 0.01], [1.1, -0.1, 0.01], [1.1, 1.1, 0.01],
                     [-0.1, 1.1, 0.01]], QUAD_F, normals=[[0, 0, 1]] * 4)


def _random_bytes(seed: int, n: int = 3000) -> bytes:
    return bytes(np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8))


_FULL = _high_obj_with_normals()  # 4 v, 4 vn, 2 f lines: the last face is line 10
CORRUPT = {
    # name: (file name, contents, words the message must contain, run as a process)
    "obj cut mid corner": ("cut.obj", _FULL[: _FULL.rindex("f ") + len("f 1//1 3//3 4/")],
                           "line 10 is a face cut short", True),
    "obj cut after two corners": ("cut2.obj", _FULL[: _FULL.rindex("f ") + len("f 1//1 3")],
                                  "line 10 is a face with fewer than 3 corners", False),
    "obj cut mid vertex": ("cut3.obj", obj_text(QUAD_P, QUAD_F) + "o second\nv 0.25 0.5",
                           "line 8 is a vertex with fewer than 3 coordinates", False),
    "obj garbage bytes": ("junk.obj", _random_bytes(1), "not a text OBJ file", False),
    "obj face past vertices": ("idx.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n",
                               "a face refers to a vertex the file does not have", False),
    "obj text in a number": ("word.obj", "v 0 0 zero\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
                             "not a valid OBJ file", False),
    "ply corrupt header": ("hdr.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex"
                           b" 3\nproperty flot x\nelement face 1\nproperty list uchar int "
                           b"vertex_indices\nend_header\n" + bytes(40), "not a valid PLY file",
                           True),
    "ply binary truncated": ("bin.ply", _box("ply")[:300], "not a valid PLY file", False),
    "ply ascii truncated": ("asc.ply", _box("ply", encoding="ascii")[:-40],
                            "the header declares 8 vertices and 12 faces", False),
    "off truncated": ("cut.off", _box("off")[:-30], "the header declares 8 vertices", False),
    "glb random bytes": ("junk.glb", _random_bytes(2), "not a valid GLB file", True),
    "glb truncated": ("cut.glb", _box("glb")[:500], "not a valid GLB file", False),
    "stl random bytes": ("junk.stl", _random_bytes(3), "not a valid STL file", False),
}


@pytest.mark.parametrize("case", list(CORRUPT))
def test_truncated_or_corrupt(cli, meshes, tmp_path, case):
    name, data, words, process = CORRUPT[case]
    low, _ = meshes
    bad = write(tmp_path / name, data)
    proc = cli(low, bad, "-o", tmp_path / "out", *SMALL, process=process)
    assert_clean_failure(proc, 2, name, "cannot read high-poly", words, out=tmp_path / "out")


def test_truncated_low_poly_is_named_as_such(cli, meshes, tmp_path):
    _, high = meshes
    bad = write(tmp_path / "cut.obj", LOW_OBJ[:-3])  # "f 1/1/1 3/3/3 4/4/4" -> "... 4/"
    proc = cli(bad, high, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, "cut.obj: cannot read low-poly: line 14 is a face cut short",
                         out=tmp_path / "out")


EMPTY = {
    # name: (file name, contents, words, run as a process)
    "empty obj": ("empty.obj", b"", "high-poly file is empty", True),
    "empty glb": ("empty.glb", b"", "high-poly file is empty", False),
    "comments only": ("blank.obj", "# exported by nothing\n\n", "has no triangles", False),
    "ply without elements": ("zero.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty "
                             "float x\nproperty float y\nproperty float z\nelement face 0\n"
                             "property list uchar int vertex_indices\nend_header\n",
                             "has no triangles", False),
    "obj points only": ("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", "has no triangles", True),
    "obj lines only": ("lines.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nl 2 3 1\n",
                       "has no triangles", True),
    "ply point cloud": ("cloud.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float"
                        " x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n"
                        "0 1 0\n", "has no triangles", False),
}


@pytest.mark.parametrize("case", list(EMPTY))
def test_empty_points_or_lines(cli, meshes, tmp_path, case):
    name, data, words, process = EMPTY[case]
    low, _ = meshes
    bad = write(tmp_path / name, data)
    proc = cli(low, bad, "-o", tmp_path / "out", *SMALL, process=process)
    assert_clean_failure(proc, 2, name, words, out=tmp_path / "out")


def test_glb_with_only_points(cli, meshes, tmp_path):
    import trimesh

    low, _ = meshes
    scene = trimesh.Scene(trimesh.PointCloud(np.random.default_rng(0).random((9, 3))))
    bad = write(tmp_path / "cloud.glb", scene.export(file_type="glb"))
    proc = cli(low, bad, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, "cloud.glb", "has no triangles", out=tmp_path / "out")


# ------------------------------------------------------------------ non-finite values


def test_nan_position_in_high_ply(cli, meshes, tmp_path):
    """A binary PLY with NaN in vertices 0 and 5: refused, counting the bad vertices."""
    import trimesh

    low, _ = meshes
    box = trimesh.creation.box()
    v = box.vertices.copy()
    v[[0, 5], 1] = np.nan
    bad = write(tmp_path / "nan.ply", trimesh.Trimesh(v, box.faces, process=False).export(
        file_type="ply"))
    proc = cli(low, bad, "-o", tmp_path / "out", *SMALL, process=True)
    assert_clean_failure(proc, 2, "nan.ply", "NaN or infinite positions at 2 of its 8 vertices",
                         out=tmp_path / "out")


@pytest.mark.parametrize("what", ["positions", "normals", "UVs"])
def test_non_finite_low_poly(cli, meshes, tmp_path, what):
    _, high = meshes
    p, n, uv = (np.array(a, float) for a in (QUAD_P, QUAD_N, QUAD_UV))
    if what == "positions":
        p[2, 0] = np.inf
    elif what == "normals":
        n[1, 2] = np.nan
        n[3, 0] = -np.inf
    else:
        uv[0, 1] = np.nan
    low = write(tmp_path / "bad.obj", obj_text(p, QUAD_F, uv, n))
    count = 2 if what == "normals" else 1
    proc = cli(low, high, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, "bad.obj", f"low-poly has NaN or infinite {what} at "
                         f"{count} of its 4 vertices", out=tmp_path / "out")


# ---------------------------------------------- tolerated input, checked against truth

#: explicit ray distances: the default (2% of the low-poly's bounding-box diagonal) would
#: change with extra triangles, and the maps with it (in the last float32 bits)
RAYS = ["--front", "0.05", "--rear", "0.05"]


def _bake_maps(cli, tmp_path: Path, low_text: str, name: str, *extra: str,
               process: bool = False) -> tuple[dict[str, np.ndarray], str]:
    """Bake `low_text` (as name.obj) against HIGH_OBJ at 16 px, 1 sample; (maps, stderr)."""
    folder = tmp_path / name
    low = write(folder / f"{name}.obj", low_text)
    hi = write(folder / "high.obj", HIGH_OBJ)
    proc = cli(low, hi, "-o", folder / "out", *SMALL, *RAYS, *extra, process=process)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert temp_files(folder) == []
    maps = {m: read_map(folder / "out" / f"{name}_{m}.exr")
            for m in ("normal_object", "normal_tangent", "height")}
    return maps, proc.stderr


def _assert_same_maps(a: dict, b: dict, atol: float = 0.0) -> None:
    for key in a:
        np.testing.assert_allclose(a[key], b[key], atol=atol, rtol=0, err_msg=key)


def test_quads_and_ngons_are_triangulated(cli, tmp_path):
    """A quad face and a pentagon give the maps of their fan triangulation, and the
    analytic height 0.005 + 0.01 u."""
    ref, _ = _bake_maps(cli, tmp_path, LOW_OBJ, "tris")
    quad = obj_text(QUAD_P, [[0, 1, 2, 3]], QUAD_UV, QUAD_N)
    maps, _ = _bake_maps(cli, tmp_path, quad, "quad", process=True)
    _assert_same_maps(maps, ref, atol=1e-6)
    # a pentagon: the quad with an extra corner in the middle of its top edge
    p5 = [*QUAD_P[:3], [0.5, 1, 0], QUAD_P[3]]
    uv5 = [*QUAD_UV[:3], [0.5, 1], QUAD_UV[3]]
    penta = obj_text(p5, [[0, 1, 2, 3, 4]], uv5, [[0, 0, 1]] * 5)
    maps, _ = _bake_maps(cli, tmp_path, penta, "penta")
    _assert_same_maps(maps, ref, atol=1e-6)
    h = ref["height"][..., 0]
    u = (np.arange(16) + 0.5) / 16
    np.testing.assert_allclose(h, np.broadcast_to(0.005 + 0.01 * u, h.shape), atol=1e-6)


def test_degenerate_triangles_are_tolerated(cli, tmp_path):
    """Zero-area triangles (collapsed to a point in 3D and UV; collinear in both) bake
    nothing and change nothing else."""
    ref, _ = _bake_maps(cli, tmp_path, LOW_OBJ, "ref")
    p = [*QUAD_P, [0.2, 0.2, 0], [0.2, 0.2, 0], [0.2, 0.2, 0],  # collapsed to a point
         [0.1, 0.1, 0], [0.2, 0.2, 0], [0.3, 0.3, 0]]  # collinear: a segment
    uv = [*QUAD_UV, [0.2, 0.2], [0.2, 0.2], [0.2, 0.2], [0.1, 0.1], [0.2, 0.2], [0.3, 0.3]]
    faces = [*QUAD_F, [4, 5, 6], [7, 8, 9]]
    maps, err = _bake_maps(cli, tmp_path, obj_text(p, faces, uv, [[0, 0, 1]] * 10), "degen",
                           process=True)
    _assert_same_maps(maps, ref)
    assert "error" not in err


def test_degenerate_3d_triangle_with_uv_area(cli, tmp_path):
    """A triangle collapsed to the point (0.5, 0.5, 0) in 3D but with UV area of its own,
    in an empty corner of the layout: all its texels sample the high-poly at that point
    (height 0.01, normal (-0.01, 0, 1) normalised); the rest of the map is unchanged."""
    small = np.array(QUAD_UV) * 0.5  # the quad in the lower-left quarter of the map
    ref, _ = _bake_maps(cli, tmp_path, obj_text(QUAD_P, QUAD_F, small, QUAD_N), "ref",
                        "--padding", "0")
    tri_uv = np.array([[0.6, 0.6], [0.95, 0.6], [0.95, 0.9]])
    p = [*QUAD_P, [0.5, 0.5, 0], [0.5, 0.5, 0], [0.5, 0.5, 0]]
    low = obj_text(p, [*QUAD_F, [4, 5, 6]], [*small, *tri_uv], [[0, 0, 1]] * 7)
    maps, _ = _bake_maps(cli, tmp_path, low, "collapsed", "--padding", "0")
    # texel centres inside the UV triangle: v >= 0.6, u <= 0.95, v - 0.6 <= (u - 0.6) 6/7
    c = (np.arange(16) + 0.5) / 16
    u, v = c[None, :], 1 - c[:, None]
    inside = (v >= 0.6) & (u <= 0.95) & (v - 0.6 <= (u - 0.6) * 0.3 / 0.35)
    assert inside.sum() > 5
    np.testing.assert_allclose(maps["height"][inside, 0], 0.01, atol=1e-6)
    n = np.array([-0.01, 0.0, 1.0]) / np.hypot(0.01, 1.0)
    np.testing.assert_allclose(maps["normal_object"][inside], np.broadcast_to(n, (
        inside.sum(), 3)), atol=1e-6)
    t = maps["normal_tangent"][inside]
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-6)
    for key in ref:
        np.testing.assert_array_equal(maps[key][~inside], ref[key][~inside], err_msg=key)


def test_zero_area_uv_triangles_own_no_texels(cli, tmp_path):
    """Real 3D triangles (fins standing on the quad) whose UVs are collapsed to a point or
    a segment contribute no texel: the maps equal the quad's alone."""
    ref, _ = _bake_maps(cli, tmp_path, LOW_OBJ, "ref")
    p = [*QUAD_P, [0.2, 0.2, 0], [0.8, 0.2, 0], [0.5, 0.2, 0.5],
         [0.2, 0.7, 0], [0.8, 0.7, 0], [0.5, 0.7, 0.5]]
    uv = [*QUAD_UV, [0.3, 0.3], [0.3, 0.3], [0.3, 0.3], [0.1, 0.6], [0.5, 0.6], [0.9, 0.6]]
    n = [*QUAD_N, *[[0, -1, 0]] * 6]
    maps, _ = _bake_maps(cli, tmp_path, obj_text(p, [*QUAD_F, [4, 5, 6], [7, 8, 9]], uv, n),
                         "fin", process=True)
    _assert_same_maps(maps, ref)


def test_uvs_outside_unit_square_wrap(cli, tmp_path):
    """UVs shifted by whole tiles bake the same map; a half-tile shift rolls it by half the
    width (repeat addressing, as engines sample). A warning counts the faces."""
    ref, _ = _bake_maps(cli, tmp_path, LOW_OBJ, "ref")
    shifted = np.array(QUAD_UV, float) + [3.0, -2.0]
    maps, err = _bake_maps(cli, tmp_path, obj_text(QUAD_P, QUAD_F, shifted, QUAD_N), "tiled",
                           process=True)
    _assert_same_maps(maps, ref, atol=1e-6)
    assert "tiled.obj: 2 of 2 faces have UVs outside [0, 1]; they wrap" in err
    half = np.array(QUAD_UV, float) + [0.5, 0.0]
    maps, err = _bake_maps(cli, tmp_path, obj_text(QUAD_P, QUAD_F, half, QUAD_N), "half")
    for key in ref:
        np.testing.assert_allclose(maps[key], np.roll(ref[key], 8, axis=1), atol=1e-6,
                                   err_msg=key)
    assert "2 of 2 faces have UVs outside [0, 1]" in err


def test_overlapping_uv_islands_warn_with_fraction(cli, tmp_path):
    """Two quads: the unit square, and a second one on its left half. Half of the covered
    texel centres lie in two triangles: uv_overlap_fraction = 0.5, and a warning says so."""
    p = [*QUAD_P, *[[x, y, 0.0] for x, y, _ in np.array(QUAD_P) * [0.5, 1, 1]]]
    uv = [*QUAD_UV, [0, 0], [0.5, 0], [0.5, 1], [0, 1]]
    faces = [*QUAD_F, [4, 5, 6], [4, 6, 7]]
    low = write(tmp_path / "overlap.obj", obj_text(p, faces, uv, [[0, 0, 1]] * 8))
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    proc = cli(low, high, "-o", tmp_path / "out", *SMALL, "--json", process=True)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads(proc.stdout)
    assert stats["uv_overlap_fraction"] == pytest.approx(0.5, abs=1e-12)
    assert "UV islands overlap: 50.0% of covered samples" in proc.stderr


def test_a_sample_in_three_triangles_counts_once(cli, tmp_path):
    """Three copies of the unit quad stacked in UV space (a non-manifold fan's charts
    laid on one another): every covered sample lies in three triangles, so all of them
    overlap, uv_overlap_fraction = 1.0 (a fraction of samples, never over 1; each extra
    triangle counted once per sample gave 2.0) and the warning says 100.0%."""
    p = [[x, y, 0.01 * k] for k in range(3) for x, y, _ in QUAD_P]
    faces = [[i + 4 * k for i in f] for k in range(3) for f in QUAD_F]
    # v up to 0.9: no texel centre of the 16 x 16 map lies on a diagonal (v = 0.9 u), where
    # a sample sits on the edge of two triangles and counts as no overlap
    uv = [[0, 0], [1, 0], [1, 0.9], [0, 0.9]] * 3
    low = write(tmp_path / "stack.obj", obj_text(p, faces, uv, [[0, 0, 1]] * 12))
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    proc = cli(low, high, "-o", tmp_path / "out", *SMALL, "--json", process=True)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads(proc.stdout)
    assert stats["uv_overlap_fraction"] == pytest.approx(1.0, abs=1e-12)
    assert "UV islands overlap: 100.0% of covered samples" in proc.stderr


def test_meshes_that_do_not_overlap(cli, meshes, tmp_path):
    """The high-poly 10 units away: every ray misses, exit 1, no map written."""
    low, _ = meshes
    far = write(tmp_path / "far.obj", obj_text(np.array(QUAD_P) + 10.0, QUAD_F))
    proc = cli(low, far, "-o", tmp_path / "out", *SMALL, process=True)
    assert_clean_failure(proc, 1, "low.obj", "100.0% of rays missed the high-poly",
                         "far.obj", "--front", out=tmp_path / "out")


def test_max_miss_exceeded(cli, meshes, tmp_path):
    """A high-poly under the left half of the quad only: half the rays miss."""
    low, _ = meshes
    left = write(tmp_path / "left.obj", obj_text(
        [[-0.1, -0.1, 0.01], [0.5, -0.1, 0.01], [0.5, 1.1, 0.01], [-0.1, 1.1, 0.01]], QUAD_F))
    proc = cli(low, left, "-o", tmp_path / "out", *SMALL, "--max-miss", "0.1")
    assert_clean_failure(proc, 1, "50.0% of rays missed", out=tmp_path / "out")


# ----------------------------------------------------------------- the output folder


def test_missing_output_folder_is_created(cli, meshes, tmp_path):
    low, high = meshes
    out = tmp_path / "a" / "b" / "c"
    proc = cli(low, high, "-o", out, *SMALL, process=True)
    assert proc.returncode == 0, proc.stderr
    assert_outputs(out, MAPS)
    umask = os.umask(0o022)
    os.umask(umask)
    assert (out / MAPS[0]).stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_failed_bake_creates_no_output_folder(cli, meshes, tmp_path):
    low, _ = meshes
    far = write(tmp_path / "far.obj", obj_text(np.array(QUAD_P) + 10.0, QUAD_F))
    proc = cli(low, far, "-o", tmp_path / "new" / "out", *SMALL)
    assert proc.returncode == 1
    assert not (tmp_path / "new").exists()


def test_output_folder_not_writable(meshes, tmp_path):
    """A read-only folder (0555): exit 2 before the bake, naming the folder; also for a
    folder that would have to be created inside it."""
    low, high = meshes
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        proc = run_bake(low, high, "-o", out, *SMALL, **without_dac_override())
        assert_clean_failure(proc, 2, f"{out}: cannot write to output folder",
                             "Permission denied", out=out)
        proc = run_bake(low, high, "-o", out / "sub", *SMALL, **without_dac_override())
        assert_clean_failure(proc, 2, f"{out / 'sub'}: cannot create output folder in {out}",
                             "Permission denied", out=out)
    finally:
        out.chmod(0o755)


def test_output_folder_is_a_file(cli, meshes, tmp_path):
    low, high = meshes
    write(tmp_path / "taken", "not a folder")
    proc = cli(low, high, "-o", tmp_path / "taken", *SMALL)
    assert_clean_failure(proc, 2, "taken", "is a file")
    proc = cli(low, high, "-o", tmp_path / "taken" / "sub", *SMALL)
    assert_clean_failure(proc, 2, "taken/sub", "output folder is a file, not a folder",
                         "is in the way")
    assert (tmp_path / "taken").read_text() == "not a folder"


def test_output_path_equal_to_an_input(cli, tmp_path):
    """The high-poly sits where the unwrapped low-poly would be written: refused, and the
    high-poly is untouched."""
    low = write(tmp_path / "low.obj", obj_text(QUAD_P, QUAD_F, normals=QUAD_N))  # no UVs
    out = tmp_path / "out"
    high = write(out / "low_unwrapped.obj", HIGH_OBJ)
    proc = cli(low, high, "-o", out, *SMALL, process=True)
    assert_clean_failure(proc, 2, "low_unwrapped.obj", "output would overwrite this input",
                         out=out, before=["low_unwrapped.obj"])
    assert high.read_text() == HIGH_OBJ


def test_depfile_equal_to_an_input(cli, meshes, tmp_path):
    low, high = meshes
    proc = cli(low, high, "-o", tmp_path / "out", *SMALL, "--depfile", high)
    assert_clean_failure(proc, 2, "high.obj", "--depfile would overwrite this input",
                         out=tmp_path / "out")
    assert high.read_text() == HIGH_OBJ


# ------------------------------------------------------------------------- options


OPTION_ERRORS = {
    # name: (arguments, words the one line must contain, run as a process)
    "size 0": (["--size", "0"], "--size 0x0 is outside 1..16384", True),
    "size negative": (["--size", "-5"], "--size -5x-5 is outside 1..16384", True),
    "size absurd": (["--size", "100000"], "--size 100000x100000 is outside 1..16384", True),
    "size one side absurd": (["--size", "64x100000"], "--size 64x100000 is outside", False),
    "size zero height": (["--size", "64x0"], "--size 64x0 is outside", False),
    "size not a number": (["--size", "big"], "--size 'big' is not N or WxH", False),
    "size three parts": (["--size", "2x2x2"], "--size '2x2x2' is not N or WxH", False),
    "unknown map": (["--maps", "normal-object,albedo"], "unknown map 'albedo'; choose from",
                    True),
    "no map": (["--maps", ","], "no map to bake", False),
    "samples not a square": (["--samples", "3"], "Invalid value for '--samples'", True),
    "unknown format": (["--format", "jpg"], "Invalid value for '--format'", False),
    "unknown option": (["--albedo"], "No such option '--albedo'", False),
    "cage with front": (["--cage", "{low}", "--front", "0.1"],
                        "--cage and --front contradict each other", True),
    "8-bit exr": (["--format", "exr", "--bit-depth", "8"],
                  "--bit-depth 8 is not possible for exr; use 16 or 32", False),
    "32-bit png": (["--format", "png", "--bit-depth", "32"],
                   "--bit-depth 32 is not possible for png", False),
    "cage with unwrap always": (["--cage", "{low}", "--unwrap", "always"],
                                "--cage needs a low-poly with UVs", False),
    "negative front": (["--front", "-1"], "--front '-1' must be a finite distance >= 0", False),
    "front not a number": (["--front", "far"], "--front 'far' is not a number", False),
    "max-miss above 1": (["--max-miss", "2"], "--max-miss 2.0 must be a fraction", False),
    "height range reversed": (["--height-range", "1,0"], "--height-range 1.0,0.0", False),
    "padding negative": (["--padding", "-1"], "--padding -1 must be between 0 and 4096", False),
    "threads zero": (["--threads", "0"], "--threads 0 must be at least 1", False),
}


@pytest.mark.parametrize("case", list(OPTION_ERRORS))
def test_bad_options(cli, meshes, tmp_path, case):
    low, high = meshes
    args, words, process = OPTION_ERRORS[case]
    args = [a.replace("{low}", str(low)) for a in args]
    proc = cli(low, high, "-o", tmp_path / "out", "--size", "16", *args, process=process)
    assert_clean_failure(proc, 2, words, out=tmp_path / "out")


def test_usage_error_is_one_line_with_a_hint(cli, meshes, tmp_path):
    low, _ = meshes
    proc = cli(low, "-o", tmp_path / "out", process=True)
    line = assert_clean_failure(proc, 2, "Missing argument 'HIGH...'")
    assert line.endswith("(see 'bakecli bake --help')")
