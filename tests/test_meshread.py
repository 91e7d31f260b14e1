"""meshread (PLY and OBJ without trimesh) against the trimesh load it replaces.

`meshio.load_mesh` reads PLY and OBJ with `bakecli.meshread` and falls back to trimesh
(`meshio._load_with_trimesh`, the load before) for what meshread declines. Here both
paths load the same files and must give the same arrays bit for bit: the same vertices
in the same order, faces, normals, UVs, dtypes and part names. The files: the sample
assets, meshes as the tests build them, trimesh's own exports, and hand-written files
with the layouts exporters produce (quads, n-gons, mixed polygons, negative indices,
UV seams, faces without vt, usemtl/o/g groups, comments, CRLF, continuations,
big-endian and ASCII PLY, uchar/ushort/int/uint list types, extra properties, vertex
UVs under each name trimesh accepts, triangle strips). For every file the test also
says which files meshread must read itself (not decline), so the comparison is not
passed by a fallback. Bad files go through `load_mesh` both ways and must fail with
the same message. Finally a bake of PLY and OBJ inputs must not import trimesh.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bakecli.errors import InputError
from bakecli.mesh import meshio, meshread

ROOT = Path(__file__).resolve().parent.parent


# ------------------------------------------------------------------------ the files


def _obj(v, faces, vt=None, vn=None, head="", corner=None) -> str:
    """OBJ text: v/vt/vn rows, then faces given as lists of corner strings."""
    rows = [head] if head else []
    rows += ["v " + " ".join(repr(float(x)) for x in r) for r in np.asarray(v)]
    if vt is not None:
        rows += ["vt " + " ".join(repr(float(x)) for x in r) for r in np.asarray(vt)]
    if vn is not None:
        rows += ["vn " + " ".join(repr(float(x)) for x in r) for r in np.asarray(vn)]
    rows += ["f " + " ".join(f) for f in faces]
    return "\n".join(rows) + "\n"


def _grid(n: int = 6, seed: int = 0):
    """(positions (n*n, 3), quads (rows of 4 indices)), a bumpy grid."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    pos = np.c_[x.ravel(), y.ravel(), 0.05 * rng.random(n * n)]
    quads = [[i * n + j, i * n + j + 1, (i + 1) * n + j + 1, (i + 1) * n + j]
             for i in range(n - 1) for j in range(n - 1)]
    return pos, quads


def _corners(face, form: str, vt_of=None, negative_from: int | None = None):
    """Corner strings of a face (0-based indices) in OBJ form v, v/t, v//n or v/t/n."""
    out = []
    for i in face:
        vi = i + 1 if negative_from is None else i - negative_from
        ti = (vt_of(i) if vt_of else i) + 1
        out.append({"v": f"{vi}", "v/t": f"{vi}/{ti}", "v//n": f"{vi}//{i + 1}",
                    "v/t/n": f"{vi}/{ti}/{i + 1}"}[form])
    return out


def obj_cases() -> dict[str, str]:
    """name: OBJ text, every one read by meshread itself."""
    pos, quads = _grid()
    n = len(pos)
    uv = pos[:, :2]
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1)) + 0.01 * pos
    tris = [[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads]
    cases = {}
    for form in ("v", "v/t", "v//n", "v/t/n"):
        vt = uv if "t" in form else None
        vn = nrm if "n" in form else None
        key = form.replace("/", "_")
        cases[f"tris_{key}"] = _obj(pos, [_corners(f, form) for f in tris], vt, vn)
        cases[f"quads_{key}"] = _obj(pos, [_corners(f, form) for f in quads], vt, vn)
        penta = [q + [q[0]] for q in quads]  # a repeated corner: still 5 corners
        cases[f"pentagons_{key}"] = _obj(pos, [_corners(f, form) for f in penta], vt, vn)
        mixed = [quads[0], [0, 1, 7], quads[3] + [2], *quads[4:], [8, 9, 15, 14, 13, 7]]
        cases[f"mixed_{key}"] = _obj(pos, [_corners(f, form) for f in mixed], vt, vn)
        cases[f"negative_{key}"] = _obj(pos, [_corners(f, form, negative_from=n)
                                              for f in quads], vt, vn)
    # seams: every quad gets its own four vt, so each grid vertex has up to four UVs
    seam_vt = np.tile([[0, 0], [1, 0], [1, 1], [0, 1]], (len(quads), 1)) * 0.2
    seam = [[f"{v + 1}/{4 * k + c + 1}/{v + 1}" for c, v in enumerate(q)]
            for k, q in enumerate(quads)]
    cases["seams"] = _obj(pos, seam, seam_vt, nrm)
    # seams whose vt are shared unevenly (ties in trimesh's vertex order)
    rng = np.random.default_rng(4)
    shared = [[f"{v + 1}/{rng.integers(1, 5)}" for v in q] for q in tris]
    cases["seams_random"] = _obj(pos, shared, seam_vt[:4])
    # some vertices no face uses (dropped by trimesh without vt, kept order otherwise)
    cases["unreferenced"] = _obj(np.r_[pos, [[5, 5, 5]], pos[:3] + 2],
                                 [_corners(f, "v") for f in tris[:10]])
    cases["unreferenced_uv"] = _obj(np.r_[pos, [[5, 5, 5]]],
                                    [_corners(f, "v/t") for f in tris[3:20]], uv)
    body = _obj(pos, [_corners(f, "v/t/n") for f in quads], uv, nrm)
    head, faces = body.split("\nf ", 1)
    cases["comments_crlf"] = ("# exported\r\n" + head.replace("\n", "\r\n") + "\r\n# faces\r\n"
                              "s 1\r\nf " + faces.replace("\n", "\r\n"))
    first = body.index("\nf ")
    cut = body.rindex(" ", 0, body.index("\n", first + 1))  # before the last corner
    cases["continuation"] = body[:cut] + " \\\n" + body[cut + 1:]
    cases["tabs_and_spaces"] = body.replace("f ", "f  ").replace(" 2/", "\t2/")
    cases["vt_with_w"] = _obj(pos, [_corners(f, "v/t") for f in tris], np.c_[uv, uv[:, 0]])
    cases["v_with_colours"] = _obj(np.c_[pos, pos * 0.5], [_corners(f, "v") for f in tris])
    cases["vn_unused"] = _obj(pos, [_corners(f, "v") for f in tris], None, nrm)
    cases["exponents"] = body.replace("0.2", "2e-1").replace("0.4", "+0.4").replace(
        "1.0 ", "1E+0 ")
    cases["missing_mtllib"] = "mtllib nowhere.mtl\n" + body
    # groups: usemtl splits parts (in trimesh's order), o and g name or do not
    half = len(quads) // 2
    a = [_corners(f, "v/t/n") for f in quads[:half]]
    b = [_corners(f, "v/t/n") for f in quads[half:]]
    v_part = body.split("\nf ", 1)[0]

    def f(rows):
        return "\n".join("f " + " ".join(r) for r in rows)

    cases["usemtl_two"] = f"{v_part}\nusemtl red\n{f(a)}\nusemtl blue\n{f(b)}\n"
    cases["usemtl_repeated"] = (f"{v_part}\nusemtl red\n{f(a[:3])}\nusemtl blue\n{f(b)}\n"
                                f"usemtl red\n{f(a[3:])}\n")
    cases["objects"] = f"{v_part}\no door_high\n{f(a)}\no frame_high\n{f(b)}\n"
    cases["object_high"] = f"{v_part}\no crate_high\n{f(a)}\n"
    cases["objects_usemtl"] = (f"{v_part}\no left\nusemtl red\n{f(a)}\no right\n"
                               f"usemtl blue\n{f(b)}\n")
    cases["groups"] = f"{v_part}\ng one\n{f(a)}\ng two\ns off\n{f(b)}\n"
    cases["usemtl_same_name_as_file"] = f"{v_part}\nusemtl a\n{f(a)}\nusemtl b_1\n{f(b)}\n"
    # objects each with their own v block after the first faces (exporters of scenes)
    v2 = "\n".join(f"v {float(x)!r} {float(y)!r} 1.0" for x, y in uv[:4])
    cases["objects_interleaved"] = (
        f"{v_part}\no first_high\n{f(a)}\no second\n{v2}\n"
        + " ".join(["f", *(f"{n + i}/{i}/{i}" for i in (1, 2, 3, 4))])
        + "\nf -4/-4/-4 -2/-2/-2 -1/-1/-1\n")
    # corners of two forms with as many numbers each (trimesh reads them all in the
    # first line's form)
    cases["forms_equal_columns"] = (f"{v_part}\nf 1/1 2/2 9/9\nf 1//1 9//9 8//8\n"
                                    "f 2/2 3/3 10/10\n")
    return cases


def _ply(vertex: dict, faces, face_props=(), fmt="binary_little_endian",
         count="uchar", index="int", name="vertex_indices", extra_elements="") -> bytes:
    """A PLY: `vertex` maps property name -> (type, values); `faces` is a list of index
    lists; `face_props` are (name, type, values) written after the list."""
    types = {"float": "f4", "double": "f8", "uchar": "u1", "char": "i1", "ushort": "u2",
             "short": "i2", "int": "i4", "uint": "u4", "float32": "f4", "uint8": "u1",
             "int32": "i4"}
    nv = len(next(iter(vertex.values()))[1])
    head = ["ply", f"format {fmt} 1.0", "comment made by test_meshread",
            f"element vertex {nv}"]
    head += [f"property {t} {k}" for k, (t, _) in vertex.items()]
    head += [f"element face {len(faces)}", f"property list {count} {index} {name}"]
    head += [f"property {t} {k}" for k, t, _ in face_props]
    head += [extra_elements] if extra_elements else []
    head += ["end_header"]
    text = ("\n".join(head) + "\n").encode()
    if fmt == "ascii":
        rows = [" ".join(repr(float(vertex[k][1][i])) if vertex[k][0] in ("float", "double")
                         else str(int(vertex[k][1][i])) for k in vertex) for i in range(nv)]
        rows += [" ".join([str(len(f)), *map(str, f)]
                          + [str(v[i]) for _, _, v in face_props]) for i, f in
                 enumerate(faces)]
        return text + ("\n".join(rows) + "\n").encode()
    e = "<" if fmt == "binary_little_endian" else ">"
    vdt = np.dtype([(k, e + types[t]) for k, (t, _) in vertex.items()])
    va = np.zeros(nv, vdt)
    for k, (_, vals) in vertex.items():
        va[k] = vals
    out = [va.tobytes()]
    for i, f in enumerate(faces):
        out.append(np.array([len(f)], e + types[count]).tobytes())
        out.append(np.array(f, e + types[index]).tobytes())
        for _, t, vals in face_props:
            out.append(np.array([vals[i]], e + types[t]).tobytes())
    return text + b"".join(out)


def ply_cases() -> dict[str, bytes]:
    """name: PLY bytes, every one read by meshread itself."""
    import trimesh

    pos, quads = _grid(7, seed=2)
    n = len(pos)
    tris = [[q[0], q[1], q[2]] for q in quads] + [[q[2], q[3], q[0]] for q in quads]
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1)) + 0.1 * pos
    xyz = {k: ("float", pos[:, i]) for i, k in enumerate("xyz")}
    xyzn = {**xyz, **{k: ("float", nrm[:, i]) for i, k in enumerate(("nx", "ny", "nz"))}}
    cases = {}
    for fmt in ("binary_little_endian", "binary_big_endian", "ascii"):
        tag = {"binary_little_endian": "le", "binary_big_endian": "be", "ascii": "ascii"}[fmt]
        cases[f"{tag}_tris"] = _ply(xyz, tris, fmt=fmt)
        cases[f"{tag}_normals"] = _ply(xyzn, tris, fmt=fmt)
        cases[f"{tag}_quads"] = _ply(xyzn, quads, fmt=fmt)
        cases[f"{tag}_pentagons"] = _ply(xyz, [q + [q[1]] for q in quads], fmt=fmt)
        cases[f"{tag}_uint_ushort"] = _ply(xyz, tris, fmt=fmt, count="uint", index="ushort")
        cases[f"{tag}_int_uint"] = _ply(xyz, tris, fmt=fmt, count="int", index="uint")
        cases[f"{tag}_vertex_index"] = _ply(xyz, tris, fmt=fmt, name="vertex_index")
        extra = {**xyzn, "red": ("uchar", np.arange(n) % 256),
                 "green": ("uchar", np.arange(n) % 7), "blue": ("uchar", np.arange(n) % 5),
                 "quality": ("double", pos[:, 0] * 3)}
        cases[f"{tag}_extra_props"] = _ply(extra, tris, fmt=fmt, face_props=[
            ("flags", "int", list(range(len(tris))))])
        for u, v in (("s", "t"), ("u", "v"), ("texture_u", "texture_v")):
            uvp = {**xyzn, u: ("float", pos[:, 0] * 0.9), v: ("float", pos[:, 1] * 0.7)}
            cases[f"{tag}_uv_{u}"] = _ply(uvp, tris, fmt=fmt)
        # a vertex no face uses: trimesh's UV split drops it, and the normals with it
        uvp = {**xyzn, "s": ("float", pos[:, 0]), "t": ("float", pos[:, 1])}
        cases[f"{tag}_uv_unreferenced"] = _ply(uvp, tris[:-12], fmt=fmt)
        cases[f"{tag}_uv_big_values"] = _ply({**xyz, "u": ("float", pos[:, 0] * 90),
                                             "v": ("float", pos[:, 1] - 40)}, tris, fmt=fmt)
        # UVs a rounding class shares: equal bits (the vertex path), within 1e-8 but
        # not equal, and -0.0 beside 0.0 (both sent to trimesh's corner path)
        same = pos[:, :2] * 0.0 + 0.25
        near = pos[:, :2] * 1e-10 + 0.5
        signed = np.where(np.arange(n)[:, None] % 2 == 0, 0.0, -0.0) + pos[:, :2] * 0.0
        for case, uv in (("equal", same), ("near", near), ("signed_zero", signed)):
            cases[f"{tag}_uv_{case}"] = _ply({**xyz, "u": ("double", uv[:, 0]),
                                              "v": ("double", uv[:, 1])}, tris, fmt=fmt)
        cases[f"{tag}_double"] = _ply({k: ("double", pos[:, i]) for i, k in
                                       enumerate("xyz")}, tris, fmt=fmt)
    mixed = [quads[0], [0, 1, 8], quads[3] + [2], *quads[4:], [9, 10, 17, 16, 15, 8],
             [1, 2, 9], quads[1]]
    cases["ascii_mixed"] = _ply(xyz, mixed, fmt="ascii")
    cases["ascii_mixed_uv"] = _ply({**xyzn, "u": ("float", pos[:, 0]),
                                    "v": ("float", pos[:, 1])}, mixed, fmt="ascii")
    cases["ascii_mixed_face_props"] = _ply(xyz, mixed, fmt="ascii", face_props=[
        ("flags", "int", list(range(len(mixed))))])
    cases["ascii_crlf"] = _ply(xyzn, tris, fmt="ascii").replace(b"\n", b"\r\n")
    # a face scalar before the index list (the list's count is read past it)
    flags = ("flags", "uchar", [k % 3 for k in range(len(tris))])
    for fmt in ("binary_little_endian", "ascii"):
        data = _ply(xyz, tris, fmt=fmt, face_props=[flags])
        head, body = data.split(b"end_header\n", 1)
        head = head.replace(b"property list uchar int vertex_indices\nproperty uchar flags",
                            b"property uchar flags\nproperty list uchar int vertex_indices")
        if fmt == "ascii":
            rows = body.decode().splitlines()
            nv = len(pos)
            rows[nv:] = [" ".join([r.split()[-1], *r.split()[:-1]]) for r in rows[nv:]]
            body = ("\n".join(rows) + "\n").encode()
        else:
            va, fa = body[: len(pos) * 12], np.frombuffer(body[len(pos) * 12:], np.uint8)
            fa = fa.reshape(len(tris), 14)[:, [13, *range(13)]]
            body = va + fa.tobytes()
        cases[f"{'ascii' if fmt == 'ascii' else 'le'}_scalar_before_list"] = (
            head + b"end_header\n" + body)
    # trimesh's own exports (the sample assets and many tests are written this way)
    box = trimesh.creation.box()
    cases["trimesh_box_binary"] = box.export(file_type="ply")
    cases["trimesh_box_ascii"] = box.export(file_type="ply", encoding="ascii")
    sph = trimesh.creation.icosphere(3)
    sph = trimesh.Trimesh(sph.vertices, sph.faces, vertex_normals=sph.vertex_normals,
                          process=False)
    cases["trimesh_sphere_normals"] = sph.export(file_type="ply", include_attributes=True)
    uvsph = trimesh.Trimesh(sph.vertices, sph.faces, process=False,
                            visual=trimesh.visual.TextureVisuals(uv=sph.vertices[:, :2]))
    cases["trimesh_sphere_uv"] = uvsph.export(file_type="ply")
    cases["trimesh_sphere_uv_ascii"] = uvsph.export(file_type="ply", encoding="ascii")
    return cases


def strip_cases() -> dict[str, bytes]:
    """PLYs whose triangles are triangle strips (binary: one strip per row; ASCII: one
    strip, -1 restarting), as tests/test_farm_faults.py writes them."""
    pos, _ = _grid(6, seed=5)
    n = 6
    strips = [np.ravel(np.c_[(i + 1) * n + np.arange(n), i * n + np.arange(n)])
              for i in range(n - 1)]
    head = (f"element vertex {len(pos)}\nproperty float x\nproperty float y\n"
            "property float z\n")
    binary = (f"ply\nformat binary_little_endian 1.0\n{head}element tristrips "
              f"{len(strips)}\nproperty list int int vertex_indices\nend_header\n").encode()
    binary += pos.astype("<f4").tobytes() + b"".join(
        np.r_[len(s), s].astype("<i4").tobytes() for s in strips)
    joined = np.concatenate([np.r_[s, -1] for s in strips])[:-1]
    ascii_ = (f"ply\nformat ascii 1.0\n{head}element tristrips 1\nproperty list int int "
              "vertex_indices\nend_header\n" + "\n".join(" ".join(repr(float(v)) for v in p)
                                                      for p in pos)
              + "\n" + " ".join(map(str, [len(joined), *joined])) + "\n").encode()
    return {"strips_binary": binary, "strips_ascii": ascii_}


def written_cases(folder: Path) -> list[Path]:
    """Meshes as the tests and the samples make them: write_mesh OBJ and trimesh PLY of
    the test builders' meshes, and the sample assets."""
    import trimesh
    from analytic import bumpy_sphere_pair, rounded_box_pair
    from hitpairs import closed_mouth

    files = sorted((ROOT / "sample_assets").glob("*.obj")) + sorted(
        (ROOT / "sample_assets").glob("*.ply"))
    meshes = {"bumpy": bumpy_sphere_pair(), "box": rounded_box_pair(),
              "mouth": closed_mouth()}
    for name, pair in meshes.items():
        for side, m in zip(("low", "high"), pair[:2], strict=True):
            files.append(meshio.write_mesh(m, folder / f"{name}_{side}.obj"))
            ply = folder / f"{name}_{side}.ply"
            ply.write_bytes(trimesh.Trimesh(m.positions, m.faces, process=False,
                                            vertex_normals=m.normals).export(
                                                file_type="ply"))
            files.append(ply)
    return files


# --------------------------------------------------------------------- comparisons


def _same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_parts(path: Path) -> None:
    """meshread reads `path` itself, and its parts equal trimesh's bit for bit; and
    load_mesh gives the same mesh (or the same refusal) both ways."""
    direct = meshread.read_ply(path) if path.suffix == ".ply" else meshread.read_obj(path)
    reference = _trimesh_parts(path)
    assert [p.name for p in direct] == [name for name, *_ in reference]
    for part, (name, *arrays) in zip(direct, reference, strict=True):
        for what, b in zip(("positions", "faces", "normals", "uvs"), arrays, strict=True):
            assert _same(getattr(part, what), b), (path.name, name, what)
    try:
        before = _outcome(_load_mesh_by_trimesh, path)
    except ModuleNotFoundError as exc:  # textured scene parts copied without Pillow
        assert "PIL" in str(exc) and len(reference) > 1
        assert meshio.load_mesh(path).part_names == [name for name, *_ in reference]
        return
    assert _outcome(meshio.load_mesh, path) == before


def _trimesh_parts(path: Path) -> list[tuple]:
    """(name, positions, faces, normals, uvs) of each part as trimesh loads the file,
    as meshio's trimesh path takes them (without its copy of each scene node's mesh,
    which fails for textured parts without Pillow installed; the node transforms of
    OBJ and PLY scenes are identities, asserted)."""
    import trimesh

    if path.suffix == ".ply" and b"element tristrips" in path.read_bytes()[:4096]:
        return [(name, m.positions, m.faces, m.normals, m.uvs)
                for name, m in meshio._load_with_trimesh(path, "mesh")]
    loaded = trimesh.load(str(path), process=False, force=None)
    if isinstance(loaded, trimesh.Trimesh):
        nodes = [(loaded.metadata.get("name") or "mesh", loaded)]
    else:
        nodes = []
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            np.testing.assert_array_equal(transform, np.eye(4))
            nodes.append((str(node), loaded.geometry[geom_name]))
    return [(name, np.asarray(tm.vertices, np.float64), np.asarray(tm.faces, np.int64),
             meshio._file_normals(tm), meshio._file_uvs(tm)) for name, tm in nodes]


def _outcome(load, path: Path) -> tuple:
    """What load(path) gives: the mesh's arrays and part names, or the refusal."""
    try:
        m = load(path, role="high-poly")
    except InputError as exc:
        return ("refused", str(exc))
    return ("loaded", *(None if a is None else (a.dtype.str, a.shape, a.tobytes()) for a in
                        (m.positions, m.faces, m.normals, m.uvs, m.face_part)),
            tuple(m.part_names))


def _load_mesh_by_trimesh(path: Path, role: str = "mesh"):
    """load_mesh as it was: every file through trimesh."""
    saved = meshio._read_direct
    meshio._read_direct = lambda p, strict=False, data=None, scan=None: None
    try:
        return meshio.load_mesh(path, role=role)
    finally:
        meshio._read_direct = saved


@pytest.mark.parametrize("name", list(obj_cases()))
def test_obj_equals_trimesh(tmp_path, name):
    path = tmp_path / f"{name}.obj"
    path.write_text(obj_cases()[name], newline="")
    assert_same_parts(path)


@pytest.mark.parametrize("name", list(ply_cases()))
def test_ply_equals_trimesh(tmp_path, name):
    path = tmp_path / f"{name}.ply"
    path.write_bytes(ply_cases()[name])
    assert_same_parts(path)


@pytest.mark.parametrize("name", list(strip_cases()))
def test_ply_strips_equal_the_trimesh_path(tmp_path, name):
    path = tmp_path / f"{name}_high.ply"
    path.write_bytes(strip_cases()[name])
    assert_same_parts(path)
    assert len(meshio.load_mesh(path).faces) == 2 * 5 * 5


def test_meshes_of_the_tests_and_samples_equal_trimesh(tmp_path):
    files = written_cases(tmp_path)
    assert len(files) >= 12
    for path in files:
        assert_same_parts(path)


def test_the_bench_high_poly_equals_trimesh():
    """The bench's 1.3M-triangle binary PLY, when bench/bench.py has built it."""
    path = ROOT / "bench" / "out" / "sphere_high.ply"
    if not path.exists():
        import trimesh

        # the bench's construction at a smaller level (icosphere(8) takes minutes)
        s = trimesh.creation.icosphere(5)
        path = Path(__import__("tempfile").mkdtemp()) / "sphere_high.ply"
        path.write_bytes(s.export(file_type="ply"))
    assert_same_parts(path)


# ------------------------------------------------------- trimesh's helpers, directly


def test_unmerge_and_unique_rows_equal_trimesh():
    """The vertex order of a UV split: trimesh's unmerge_faces on random corner tuples,
    small and large indices (both of its row-key encodings), 2 and 3 columns."""
    from trimesh.visual.texture import unmerge_faces

    rng = np.random.default_rng(7)
    for high in (10, 5000, 3_000_000):
        faces = rng.integers(-3, high, (400, 3))
        tex = rng.integers(0, 50, (400, 3))
        norm = rng.integers(0, high, (400, 3))
        for refs in ((tex,), (tex, norm)):
            ours = meshread._unmerge_faces(faces, *refs)
            theirs = unmerge_faces(faces, *refs)
            assert len(ours) == len(theirs)
            for a, b in zip(ours, theirs, strict=True):
                np.testing.assert_array_equal(a, b)
    uv = np.r_[rng.random((300, 2)).astype(np.float32) * 50 - 25, np.zeros((4, 2))]
    from trimesh.grouping import unique_rows

    for a, b in zip(meshread._unique_rows(uv), unique_rows(uv), strict=True):
        np.testing.assert_array_equal(a, b)


def test_ply_uvs_from_the_vertices_equal_the_corner_path():
    """`_ply_uv_vertices` (one np.unique over the used vertices) gives what trimesh's
    corner path (`_ply_uv_corners`, two np.unique over 3F corners) gives, bit for bit,
    or declines: random meshes with unused vertices and UVs on a coarse grid (many
    repeated values), and it declines exactly where a rounding class holds two values."""
    from bakecli.mesh.meshread import _ply_uv_corners, _ply_uv_vertices

    rng = np.random.default_rng(5)
    for seed in range(40):
        n_v = int(rng.integers(3, 400))
        faces = rng.integers(0, n_v, (int(rng.integers(1, 600)), 3))
        uv = rng.integers(0, 9, (n_v, 2)) / 8.0
        if seed % 4 == 1:
            uv = uv.astype(np.float32)
        quick = _ply_uv_vertices(faces, uv)
        slow = _ply_uv_corners(faces, uv)
        assert quick is not None, seed
        for a, b in zip(quick, slow, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b), seed
        if seed % 4 == 2:  # nudge one vertex's UV within the 1e-8 rounding of another
            used = np.unique(faces)
            uv[used[0]] = uv[used[-1]] + 1e-12 if len(used) > 1 else uv[used[0]]
            if len(used) > 1 and not np.array_equal(uv[used[0]], uv[used[-1]]):
                assert _ply_uv_vertices(faces, uv) is None, seed


def test_triangulation_equals_trimesh():
    from trimesh.geometry import triangulate_quads

    rng = np.random.default_rng(3)
    for k in (3, 4, 5, 7):
        polys = rng.integers(0, 100, (20, k))
        np.testing.assert_array_equal(meshread._triangulate(polys), triangulate_quads(polys))
    counts = rng.integers(3, 8, 40)
    counts[[3, 9]] = [1, 2]  # trimesh drops polygons below 3 corners
    flat = rng.integers(0, 100, counts.sum())
    ragged = np.split(flat, np.cumsum(counts)[:-1])
    np.testing.assert_array_equal(meshread._triangulate_ragged(flat, counts),
                                  triangulate_quads(np.array(ragged, dtype=object)))


# ------------------------------------------------- files meshread leaves to trimesh


def declined_cases(folder: Path) -> dict[str, Path]:
    """Files meshread declines on purpose: trimesh loads them (or refuses them) as
    before."""
    pos, quads = _grid()
    body = _obj(pos, [_corners(q, "v/t") for q in quads], pos[:, :2])
    files = {
        "mtllib.obj": "mtllib two.mtl\n" + body.replace("\nf ", "\nusemtl red\nf ", 1),
        "vt_one_value.obj": _obj(pos, [_corners(q, "v/t") for q in quads], pos[:, :1]),
        "ragged_forms.obj": _obj(pos, [_corners(quads[0], "v/t"),
                                       _corners(quads[1][:3], "v//n")], pos[:, :2],
                                 pos + 1),
        "comment_after_face.obj": body.replace("\nf 1/1 ", "\nf 1/1 ", 1).rstrip("\n")
        + " # end\n",
        "texcoord.ply": None,
        "two_lists.ply": None,
    }
    (folder / "two.mtl").write_text("newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n")
    xyz = {k: ("float", pos[:, i]) for i, k in enumerate("xyz")}
    tri = [[0, 1, 2], [2, 3, 0]]
    data = _ply(xyz, tri, fmt="ascii").replace(
        b"vertex_indices\n", b"vertex_indices\nproperty list uchar float texcoord\n")
    files["texcoord.ply"] = data.replace(b"3 0 1 2\n", b"3 0 1 2 6 0 0 1 0 1 1\n").replace(
        b"3 2 3 0\n", b"3 2 3 0 6 0 0 1 0 1 1\n")
    data = _ply(xyz, tri, fmt="ascii").replace(
        b"vertex_indices\n", b"vertex_indices\nproperty list uchar int other\n")
    files["two_lists.ply"] = data.replace(b"3 0 1 2\n", b"3 0 1 2 1 5\n").replace(
        b"3 2 3 0\n", b"3 2 3 0 1 6\n")
    out = {}
    for name, text in files.items():
        out[name] = folder / name
        if isinstance(text, bytes):
            out[name].write_bytes(text)
        else:
            out[name].write_text(text)
    return out


def test_an_obj_with_its_material_library_equals_trimesh(tmp_path):
    """An OBJ whose mtllib exists is read here too (its parts named after the
    materials when the library holds several, as trimesh names them)."""
    assert_same_parts(declined_cases(tmp_path)["mtllib.obj"])


@pytest.mark.parametrize("name", ["vt_one_value.obj", "ragged_forms.obj",
                                  "comment_after_face.obj", "texcoord.ply", "two_lists.ply"])
def test_declined_files_load_as_before(tmp_path, name):
    path = declined_cases(tmp_path)[name]
    reader = meshread.read_ply if path.suffix == ".ply" else meshread.read_obj
    with pytest.raises(meshread.Unsupported):
        reader(path)
    try:
        before = _outcome(_load_mesh_by_trimesh, path)
    except ModuleNotFoundError as exc:  # textured scene parts copied without Pillow
        assert "PIL" in str(exc)
        with pytest.raises(ModuleNotFoundError):
            meshio.load_mesh(path)
        return
    assert _outcome(meshio.load_mesh, path) == before


# ------------------------------------------------------------------------ bad input

BAD = {
    # file name: contents; load_mesh must fail the same way both ways
    "idx.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n",
    "negidx.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -7\n",
    "word.obj": "v 0 0 zero\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "novt.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
                "f 1/1 2/2 3/3\nf 2 4 3\n",
    "vtpast.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/2 3/9\n",
    "nan.obj": "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "points.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\n",
    "lines.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\n",
    "vt1.obj": "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0\nvt 1\nvt 0.5\nf 1/1 2/2 3/3\n",
    "huge.obj": "v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n",
    "zero.ply": b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float"
                b" y\nproperty float z\nelement face 0\nproperty list uchar int "
                b"vertex_indices\nend_header\n",
    "cloud.ply": b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty "
                 b"float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n",
    "ascii_cut.ply": None,  # built below
    "bin_cut.ply": None,
    "bin_extra.ply": None,
    "out_of_range.ply": None,
    "nan.ply": None,
    "mixed_binary.ply": None,
    "asc_junk.ply": None,
}


def _bad_files() -> dict[str, bytes | str]:
    import trimesh

    files = {k: v for k, v in BAD.items() if v is not None}
    box = trimesh.creation.box()
    files["ascii_cut.ply"] = box.export(file_type="ply", encoding="ascii")[:-40]
    binary = box.export(file_type="ply")
    files["bin_cut.ply"] = binary[:-7]
    files["bin_extra.ply"] = binary + b"\0" * 8
    xyz = {k: ("float", box.vertices[:, i]) for i, k in enumerate("xyz")}
    files["out_of_range.ply"] = _ply(xyz, [[0, 1, 2], [0, 1, 99]])
    v = box.vertices.copy()
    v[[0, 5], 1] = np.nan
    files["nan.ply"] = _ply({k: ("float", v[:, i]) for i, k in enumerate("xyz")},
                            box.faces.tolist())
    files["mixed_binary.ply"] = _ply(xyz, [[0, 1, 2], [0, 1, 2, 3]])
    text = _ply(xyz, box.faces.tolist(), fmt="ascii")
    at = text.index(b"end_header\n") + len(b"end_header\n")
    files["asc_junk.ply"] = text[:at] + b"x" + text[at + 1:]
    return files


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input_fails_the_same_way(tmp_path, name):
    data = _bad_files()[name]
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    outcome = _outcome(meshio.load_mesh, path)
    if name in NAMED_BETTER:  # refused as trimesh's reading is, in words of its own
        assert outcome[0] == _outcome(_load_mesh_by_trimesh, path)[0] == "refused"
        assert NAMED_BETTER[name] in outcome[1], outcome
        return
    assert outcome == _outcome(_load_mesh_by_trimesh, path)
    assert outcome[0] == "refused" or name == "vt1.obj", outcome


#: Bad files whose message says more than the reading through trimesh did (issue 27:
#: the face and its index).
NAMED_BETTER = {"out_of_range.ply": "face 2 of 2 refers to vertex 99, outside the file's 8 "
                                    "vertices"}


def test_parts_with_and_without_uvs_are_refused(tmp_path):
    """Two usemtl parts, one with vt and one without: refused naming the parts. Before,
    trimesh's copy of the textured part raised ModuleNotFoundError (no Pillow) from
    load_mesh, a traceback."""
    path = tmp_path / "partuv.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl a\n"
                    "f 1/1 2/2 3/3\nusemtl b\nf 1 2 3\n")
    with pytest.raises(InputError, match="parts partuv.obj have no UVs while partuv.obj_1 "
                                         "have; give every part UVs"):
        meshio.load_mesh(path)


# ------------------------------------------------------------- no trimesh in a bake


def test_a_bake_of_ply_and_obj_does_not_import_trimesh(tmp_path):
    """A whole bake of the sample crate (OBJ low, PLY high) in a fresh interpreter:
    trimesh is never imported (its import was ~0.6 s of every bake process)."""
    code = (
        "import sys\n"
        "from bakecli.cli.main import main\n"
        "try:\n"
        f"    main(['-q', 'bake', {str(ROOT / 'sample_assets/crate_low.obj')!r}, "
        f"{str(ROOT / 'sample_assets/crate_high.ply')!r}, '-o', {str(tmp_path)!r}, "
        "'--size', '32', '--samples', '1'])\n"
        "except SystemExit as exc:\n"
        "    assert not exc.code, exc.code\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'trimesh'))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]", proc.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "crate_low_height.exr", "crate_low_normal_object.exr", "crate_low_normal_tangent.exr"]
