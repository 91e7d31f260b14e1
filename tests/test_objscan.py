"""The OBJ reader's compiled path (bakecli/_c/bakecli_obj.c through `meshread.scan_obj`)
against its Python reference (`meshread.read_obj_reference`, itself compared with
trimesh in test_meshread.py): the same parts, names and arrays bit for bit, on the
layouts test_meshread covers, on randomly written files (forms, polygons, groups,
number formats, line ends) and on numbers written every way numpy parses them. Files
outside its plain grammar are declined (read by the reference), and a file it accepts
has none of the lines `meshio._check_obj_text` refuses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_meshread import obj_cases

from bakecli.mesh import meshio, meshread

#: The cases of test_meshread's obj_cases that the compiled path declines, and why:
#: negative (relative) indices, a backslash continuation, corners of two forms.
DECLINED = {"negative_v", "negative_v_t", "negative_v__n", "negative_v_t_n",
            "objects_interleaved", "continuation", "forms_equal_columns"}


def _same_parts(a: list, b: list) -> None:
    assert [p.name for p in a] == [p.name for p in b]
    for x, y in zip(a, b, strict=True):
        for what in ("positions", "faces", "normals", "uvs"):
            u, v = getattr(x, what), getattr(y, what)
            if u is None or v is None:
                assert u is None and v is None, (x.name, what)
            else:
                assert u.dtype == v.dtype and u.shape == v.shape, (x.name, what)
                assert u.tobytes() == v.tobytes(), (x.name, what)


def _compiled(path: Path) -> list | None:
    return meshread._read_obj_compiled(path, path.read_bytes())


@pytest.mark.parametrize("name", list(obj_cases()))
def test_the_layouts_of_test_meshread(tmp_path, name):
    path = tmp_path / f"{name}.obj"
    path.write_text(obj_cases()[name], newline="")
    parts = _compiled(path)
    assert (parts is None) == (name in DECLINED)
    _same_parts(meshread.read_obj(path), meshread.read_obj_reference(path))
    if parts is not None:
        _same_parts(parts, meshread.read_obj_reference(path))


def _number(rng, x: float) -> str:
    """`x` written as one of the ways exporters and people write numbers."""
    style = rng.integers(9)
    if style == 0:
        return f"{x:.6f}"
    if style == 1:
        return repr(x)
    if style == 2:
        return f"{x:.3e}"
    if style == 3:
        return f"{x:.9E}".replace("E+", "E")
    if style == 4:
        return f"{x:+.4f}"
    if style == 5:
        return f"{x:.17g}"
    if style == 6:
        return str(int(round(x)))
    if style == 7:
        return f"{x:.2f}".replace("0.", ".", 1) if abs(x) < 1 else f"{x:.1f}"
    return f"{x:.22f}"  # more digits than a double holds: strtod's side


def _random_obj(rng) -> str:
    """An OBJ of random layout within the compiled path's grammar."""
    n = int(rng.integers(4, 40))
    scale = 10.0 ** rng.integers(-4, 5)
    pos = rng.normal(size=(n, 3)) * scale
    form = rng.choice(["v", "v/t", "v//n", "v/t/n"])
    n_vt = int(rng.integers(1, 3 * n))
    eol = "\r\n" if rng.random() < 0.2 else "\n"
    sep = " \t"[int(rng.random() < 0.1)]
    lines = ["# random OBJ", "mtllib missing.mtl"] if rng.random() < 0.3 else []
    if rng.random() < 0.3:
        lines.append(f"o {rng.choice(['part_high', 'a b', 'thing'])}")
    colours = rng.random() < 0.2
    for p in pos:
        values = [*p, *(rng.random(3) if colours else ())]
        lines.append("v " + sep.join(_number(rng, float(x)) for x in values)
                     + " " * int(rng.random() < 0.1))
    if "t" in form:
        w = int(rng.integers(2, 4))
        lines += ["vt " + " ".join(_number(rng, float(x)) for x in rng.random(w))
                  for _ in range(n_vt)]
    if "n" in form or rng.random() < 0.2:
        lines += ["vn " + " ".join(_number(rng, float(x)) for x in rng.normal(size=3))
                  for _ in range(n)]
    sizes = rng.choice([3, 4, 5, 6], p=[0.5, 0.3, 0.1, 0.1]) if rng.random() < 0.5 else None
    for _ in range(int(rng.integers(1, 60))):
        r = rng.random()
        if r < 0.05:
            lines.append(f"usemtl {rng.choice(['red', 'blue', 'green'])}")
        elif r < 0.08:
            lines.append(f"g {rng.choice(['one', 'two'])}")
        elif r < 0.1:
            lines.append(f"s {rng.choice(['off', '1'])}")
        elif r < 0.12:
            lines.append("")
        k = int(sizes if sizes is not None else rng.integers(3, 7))
        vs = rng.integers(1, n + 1, k)
        ts = rng.integers(1, n_vt + 1, k)
        corner = {"v": "{v}", "v/t": "{v}/{t}", "v//n": "{v}//{v}", "v/t/n": "{v}/{t}/{v}"}
        lines.append("f " + " ".join(corner[form].format(v=a, t=b)
                                     for a, b in zip(vs, ts, strict=True)))
    text = eol.join(lines)
    return text + (eol if rng.random() < 0.9 else "")


def test_random_files(tmp_path):
    rng = np.random.default_rng(25)
    read = 0
    for i in range(150):
        path = tmp_path / f"r{i}.obj"
        path.write_text(_random_obj(rng), newline="")
        try:
            reference = meshread.read_obj_reference(path)
        except meshread.Unsupported:  # e.g. a group without faces: trimesh loads it
            with pytest.raises(meshread.Unsupported):
                meshread.read_obj(path)
            continue
        parts = _compiled(path)
        assert parts is not None, path.read_text()[:300]
        _same_parts(parts, reference)
        read += 1
    assert read >= 120


def test_numbers_equal_numpys_parser():
    """Every way of writing a number that the grammar accepts gives numpy's double (the
    reference's np.fromstring), bit for bit: the fast path (m * 10^e) and strtod's
    (long mantissas, large exponents, subnormals, overflow to inf)."""
    rng = np.random.default_rng(1)
    values = np.r_[rng.normal(size=3000) * 10.0 ** rng.integers(-30, 30, 3000),
                   rng.random(500), [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1e308,
                                     9007199254740993.0, 0.1, 0.7, 1 / 3]]
    words = [_number(rng, float(x)) for x in values]
    words += ["1e400", "-1e400", "1e-400", "4.9e-324", "123456789012345678901234567890",
              "0.000000000000000000000000000000001", ".5", "5.", "+.5e1", "-0",
              "00012.5000", "1E5", "2.5e+03", "17976931348623157e292",
              "9007199254740993", "0.30000000000000004"]
    words += words[:1] if len(words) % 3 else []
    while len(words) % 3:
        words.append("1")
    text = "".join(f"v {' '.join(words[i:i + 3])}\n" for i in range(0, len(words), 3))
    text += "f 1 2 3\n"
    scan = meshread.scan_obj(text.encode())
    assert not isinstance(scan, str), scan
    expected = np.fromstring(" ".join(words), sep=" ")
    assert scan.v.ravel().tobytes() == expected.tobytes()


@pytest.mark.parametrize("text", [
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -3\n",       # a relative index
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",        # past the vertices
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/1\n",  # vt index without vt lines
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n",          # two corners
    "v 0 0 0\nv 1 0 0\nv 0 1\nf 1 2 3\n",          # a short vertex
    "v 0 0 0\nv 1 0 0 1\nv 0 1 0\nf 1 2 3\n",      # rows of two lengths
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/ 2/ 3/\n",     # corners cut after the slash
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2/2 3\n",      # two forms on a line
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",        # index 0
    "v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",      # not a number of the grammar
    "v 0 0 0\n  v 1 0 0\nv 0 1 0\nf 1 2 3\n",      # a line that starts with a blank
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2\nf 1 2 3\n", # a line kind outside the grammar
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 \\\n",     # a continuation
    "v 0 0 0\rv 1 0 0\nv 0 1 0\nf 1 2 3\n",        # a lone carriage return
    "# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",  # a byte above 0x7f
    "v 0 0 0\nv 1 0 0\nv 0 1 0\n# usemtl red\nf 1 2 3\n",  # usemtl inside a line
    "v 0 0 0\x00\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",    # a NUL byte
    "f 1 2 3\n",                                   # no vertices
])
def test_what_the_scanner_declines(text):
    assert isinstance(meshread.scan_obj(text.encode("latin-1")), str)


def test_an_accepted_file_has_none_of_the_refused_lines(tmp_path):
    """The patterns `_check_obj_text` searches when the scanner declines find nothing in
    a file the scanner accepts (so skipping them changes no outcome)."""
    rng = np.random.default_rng(8)
    for i in range(60):
        data = _random_obj(rng).encode()
        if isinstance(meshread.scan_obj(data, fill=False), str):
            continue
        for pattern, _ in meshio._OBJ_SHORT_LINES:
            assert pattern.search(data) is None, (i, pattern)


def test_the_warning_for_a_last_line_without_a_break(tmp_path, caplog):
    path = tmp_path / "cut.obj"
    path.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3")
    with caplog.at_level("WARNING", logger="bakecli"):
        assert len(meshio.load_mesh(path).faces) == 1
    assert "no line break" in caplog.text
