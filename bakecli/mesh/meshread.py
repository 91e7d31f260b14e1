"""meshread.py: PLY and OBJ read straight into numpy arrays, without importing trimesh.

Why: importing trimesh costs about 0.6 s of every bake process, and its load of a
binary PLY builds a Trimesh, a Scene and caches around arrays that `meshio` only copies
out again. This module reads the two formats bakes use most and returns exactly the
arrays `meshio.load_mesh` got from ``trimesh.load(path, process=False)`` (trimesh 5.2.5):
the same vertices in the same order, the same triangles, normals, UVs, dtypes and part
names, quirks included, so the maps stay bit for bit the same. The rules reproduced are
written beside the code that reproduces them ("trimesh: ..."). Besides those it reads
what trimesh does not give: vertex colours (PLY ``red green blue [alpha]``, OBJ
``v x y z r g b``) and each OBJ part's ``usemtl`` material.

It also holds the one reading of PLY headers (`ply_header`): the header checks of
`meshio` (sizes against the file, declared counts, encoding, tristrips) read through it
as `read_ply` does.

A plain OBJ (the grammar exporters write; bakecli/_c/bakecli_obj.c) is read by
bakecli's compiled scanner (`scan_obj`) in about 0.3 s for 1.3M triangles, where the
Python reading (`read_obj_reference`, kept as the reference the tests compare it with)
takes about 7 s; the parts are built from its arrays by the same numpy code.

It is a leaf: numpy, the standard library and bakecli's C library (`_c/library.py`)
only. Anything it does not reproduce
raises `Unsupported`, and `meshio` then loads the file through trimesh as before, so a
file this reader declines loads (or is refused, with the same message) exactly as it
was. Declined on purpose (rare in bakes, or where trimesh's answer is an error message):

- PLY: per-face ``texcoord`` lists, ``edge`` elements, more than one list property in an
  element whose rows differ in length, binary lists whose lengths differ from the first
  row's (trimesh refuses those files), a header line it does not parse or that trimesh
  could split otherwise (a line break other than ``\\n``, non-ASCII text outside
  comments, anything before ``end_header`` on its line), no vertices or no faces (and
  no tristrips). Refused (`Invalid`, with what is wrong): a face list shorter than 3,
  an index outside the vertices (trimesh read -1 as the last vertex);
- OBJ: text that is not UTF-8 or whose face lines are not plain ASCII, an ``mtllib``
  file that is not UTF-8 (its materials name parts), vertex lines of uneven length or
  with text in a number, ``vt`` with one value, ``vn`` without exactly three, face
  corners other than ``v``, ``v/vt``, ``v//vn``, ``v/vt/vn``, faces of mixed corner
  forms or lengths below 3 in a file whose face lines differ in length, indices outside
  the lists, a group without faces, a file without faces.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class Unsupported(Exception):
    """The file uses something this reader does not reproduce; load it with trimesh."""


class Invalid(ValueError):
    """The file is wrong in a way that its message says (a PLY face with fewer than 3
    corners or an index outside the vertices), which trimesh would read silently or
    word as something else; `meshio` refuses the file with the message."""


@dataclass
class ReadPart:
    """One mesh of a file, as trimesh would have built it (process=False).

    positions : (V, 3) float64, object units; faces : (F, 3) int64, indices into
    positions; normals : (V, 3) float64 or None; uvs : (V, 2) float64, v up, or None.
    colors : (V, 4) float64 RGBA vertex colours as the file's values scale them (PLY
    integer codes over their maximum, OBJ's floats as written), or None; material : the
    part's material name (OBJ ``usemtl``), "" for none. trimesh builds no such arrays
    (it drops OBJ colours beside UVs): these are read here alone.
    """

    name: str
    positions: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None
    uvs: np.ndarray | None
    colors: np.ndarray | None = None
    material: str = ""


# ------------------------------------------------------------------ trimesh's helpers


def _hashable_rows(data: np.ndarray) -> np.ndarray:
    """One sortable key per row of int64 `data`, as trimesh.grouping.hashable_rows makes
    it: up to 4 columns packed into a uint64 (each offset to unsigned, 64 // columns bits
    each) when every value fits, else the row's bytes as one void scalar. np.unique
    sorts by these keys, and the vertex order below depends on that sort."""
    if len(data) == 0:
        return np.array([], dtype=np.uint64)
    if data.ndim == 1:
        return data
    if data.shape[1] <= 4:
        precision = 64 // data.shape[1]
        threshold = 2 ** (precision - 1) - 1
        if data.max() < threshold and data.min() > -threshold:
            hashable = np.zeros(len(data), dtype=np.uint64)
            bitbang = (data.T + (threshold + 1)).astype(np.uint64)
            for offset, column in enumerate(bitbang):
                np.bitwise_xor(hashable, column << np.uint64(offset * precision),
                               out=hashable)
            return hashable
    dtype = np.dtype((np.void, data.dtype.itemsize * data.shape[1]))
    return np.ascontiguousarray(data).view(dtype).reshape(-1)


def _unique_rows(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of each distinct row's first occurrence, inverse), in key order
    (trimesh.grouping.unique_rows). Floats are first rounded to 8 decimals, as trimesh
    rounds with tol.merge = 1e-8 (minus 1e-6 so that halves do not go either way)."""
    if data.dtype.kind == "f":
        data = np.round((data * 10**8) - 1e-6).astype(np.int64)
    elif data.dtype != np.int64:
        data = data.astype(np.int64)
    _, index, inverse = np.unique(_hashable_rows(data), return_index=True,
                                  return_inverse=True)
    return index, inverse.reshape(-1)


def _unmerge_faces(faces: np.ndarray, *refs: np.ndarray) -> list[np.ndarray]:
    """trimesh.visual.texture.unmerge_faces: one vertex per distinct (v, vt[, vn])
    corner tuple, ordered by v index (numpy's default argsort: ties in the key order
    above), and faces renumbered onto them. Returns [new faces, v index of each new
    vertex, then the vt (and vn) index of each]."""
    stack = np.column_stack([faces.reshape(-1), *(r.reshape(-1) for r in refs)])
    unique, inverse = _unique_rows(stack)
    pairs = stack[unique]
    order = pairs[:, 0].argsort()
    pairs = pairs[order]
    remap = np.zeros(len(order), dtype=np.int64)
    remap[order] = np.arange(len(order))
    return [remap[inverse].reshape((-1, faces.shape[1])), *pairs.T]


def _triangulate(polys: np.ndarray) -> np.ndarray:
    """(F, k) polygons as triangles, in trimesh's order (geometry.triangulate_quads, as
    the Trimesh faces setter applies it): quads as all (0, 1, 2) halves then all
    (2, 3, 0) halves; k > 4 as a fan (0, i + 1, i + 2) per polygon, polygon by polygon."""
    polys = np.asarray(polys, dtype=np.int64)
    k = polys.shape[1]
    if k == 3:
        return polys
    if k == 4:
        return np.vstack((polys[:, [0, 1, 2]], polys[:, [2, 3, 0]]))
    if k < 3:
        raise Unsupported(f"faces of {k} corners")
    i = np.arange(k - 2)
    fan = np.stack([np.zeros_like(i), i + 1, i + 2], axis=1)  # (k - 2, 3) corners
    return polys[:, fan].reshape(-1, 3)


def _triangulate_ragged(flat: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Polygons of differing lengths (`counts` corners each, their indices back to back
    in `flat`) as triangles in trimesh's order for mixed polygons: every triangle first,
    then the quads' (0, 1, 2) halves and their (2, 3, 0) halves, then the larger
    polygons' fans; polygons of fewer than 3 corners dropped."""
    starts = np.cumsum(counts) - counts
    flat = np.asarray(flat, dtype=np.int64)
    tri = flat[starts[counts == 3, None] + np.arange(3)]
    quad = flat[starts[counts == 4, None] + np.arange(4)]
    quad = np.vstack((quad[:, [0, 1, 2]], quad[:, [2, 3, 0]]))
    big = counts > 4
    n_fan = counts[big] - 2
    first = np.repeat(starts[big], n_fan)
    j = np.arange(n_fan.sum()) - np.repeat(np.cumsum(n_fan) - n_fan, n_fan)
    fan = flat[np.stack([first, first + j + 1, first + j + 2], axis=1)]
    return np.vstack([tri, quad, fan]).astype(np.int64)


def _unique_name(start: str, taken: dict) -> str:
    """trimesh.util.unique_name: `start`, or start_N (counting on from a trailing _N)."""
    if start and start not in taken:
        return start
    if not start:
        formatter, increment, sep = "geometry_{}", 0, ""
    else:
        formatter, increment = start + "_{}", 0
        head, sep, tail = start.rpartition("_")
    if sep:
        try:
            increment = int(tail)
            formatter = head + "_{}"
        except ValueError:
            pass
    for i in range(increment + 1, 2 + increment + len(taken)):
        if formatter.format(i) not in taken:
            return formatter.format(i)
    raise Unsupported("no unique part name")


def _floats(text: str, dtype=np.float64) -> np.ndarray:
    """np.fromstring of whitespace-separated numbers, the parser trimesh uses (so every
    value rounds alike); text that is not all numbers is Unsupported."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            return np.fromstring(text, sep=" ", dtype=dtype)
        except (ValueError, DeprecationWarning) as exc:
            raise Unsupported(f"not all numbers ({exc})") from None


#: Characters Python's str.split() and splitlines() also split at, beyond " \t\r\n":
#: their presence would make the vectorised tokenising below disagree with trimesh's.
_ODD_SPACE = re.compile(r"[\x0b\x0c\x1c-\x1f\x85]")


def _token_counts(text: str) -> np.ndarray:
    """Whitespace-separated tokens on each "\\n"-separated line of ASCII `text`."""
    b = np.frombuffer(text.encode("ascii"), dtype=np.uint8)
    sep = (b == 32) | (b == 9) | (b == 13) | (b == 10)
    after_sep = np.empty_like(sep)
    after_sep[:1] = True
    after_sep[1:] = sep[:-1]
    starts = np.flatnonzero(~sep & after_sep)
    ends = np.searchsorted(starts, np.flatnonzero(b == 10))
    return np.diff(np.concatenate(([0], ends, [len(starts)])))


# ------------------------------------------------------------------------------- PLY

#: PLY scalar types and their numpy codes (trimesh's table).
_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
              "int8": "i1", "int16": "i2", "int32": "i4", "int64": "i8", "uint": "u4",
              "uint8": "u1", "uint16": "u2", "uint32": "u4", "uint64": "u8", "float": "f4",
              "float16": "f2", "float32": "f4", "float64": "f8", "double": "f8"}

#: Vertex texture-coordinate property pairs trimesh tries, in its order.
_PLY_UV_NAMES = (("texture_u", "texture_v"), ("u", "v"), ("s", "t"))


@dataclass
class _Element:
    name: str
    length: int
    props: list  # (name, scalar code) or (name, (count code, item code))
    data: dict | np.ndarray | None = None


@dataclass
class PlyHeader:
    """A PLY header as its lines read (`ply_header`).

    end : offset of ``end_header`` in the bytes, -1 when they hold none.
    lines : the words of each line before it (blank lines included, as []).
    formats : the second word of each ``format`` line ("ascii", "binary_little_endian").
    elements : each ``element NAME COUNT ...`` line, with its ``property`` lines.
    odd : the lines read no other way than as ignorable: blank, of an unknown keyword,
        an element line of other than 3 words, a property line of fewer than 3 words or
        before every element.
    """

    end: int
    lines: list[list[str]]
    formats: list[str]
    elements: list[PlyElement]
    odd: list[str]

    @property
    def binary(self) -> bool:
        """Whether a format line names a binary encoding."""
        return any(f.startswith("binary") for f in self.formats)


@dataclass
class PlyElement:
    """An element line of a PLY header: its name, its count and the words after
    ``property`` of each of its property lines (e.g. ["float", "x"])."""

    name: str
    count: int
    props: list[list[str]]


#: The keywords of the header lines `ply_header` reads besides element and property.
_PLY_KEYWORDS = ("format", "comment", "obj_info")


def ply_header(data: bytes) -> PlyHeader:
    """The header at the start of `data` (a PLY file's first bytes): its lines up to
    ``end_header`` (all of `data` when none is there), decoded as Latin-1 and split at
    any line break, words split at any white space; the first line is the magic
    (``ply``), checked by the callers. Lenient: nothing is refused, what cannot be read
    is listed in `PlyHeader.odd`. The one reading of PLY headers: the
    checks of `meshio` (sizes, counts, encoding) and `read_ply` use it."""
    end = data.find(b"end_header")
    raw = (data[:end] if end >= 0 else data).decode("latin-1").splitlines()
    lines = [line.split() for line in raw]
    header = PlyHeader(end, lines, [], [], [])
    for line, words in zip(raw[1:], lines[1:], strict=True):
        if words[:1] == ["element"] and len(words) >= 3 and words[2].isdigit():
            header.elements.append(PlyElement(words[1], int(words[2]), []))
            if len(words) != 3:
                header.odd.append(line)
        elif words[:1] == ["property"] and len(words) >= 3 and header.elements:
            header.elements[-1].props.append(words[1:])
        elif words[:1] == ["format"] and len(words) >= 2:
            header.formats.append(words[1])
        elif not words or words[0] not in _PLY_KEYWORDS:
            header.odd.append(line)
    return header


def _ply_header(data: bytes) -> tuple[list[_Element], bool, str, int]:
    """(elements, ascii, endian, offset of the data) from a PLY header, as trimesh
    parses it (its lines end at "\n"), read by `ply_header`: anything trimesh would trip
    on, skip or read otherwise is Unsupported."""
    end = data.find(b"end_header")
    if end < 0:
        raise Unsupported("no end_header")
    start = data.find(b"\n", end)
    if start < 0:
        raise Unsupported("nothing after end_header")
    try:
        lines = data[:start].decode("utf-8").split("\n")
    except UnicodeDecodeError:
        raise Unsupported("header not UTF-8") from None
    if "ply" not in lines[0].lower() or len(lines) < 3:
        raise Unsupported("not a ply header")
    encoding = lines[1].strip().lower()
    ascii_ = "ascii" in encoding
    endian = ">" if "big" in encoding else "<"
    if "end_header" not in lines[-1].split():
        raise Unsupported("end_header inside another word")
    header = ply_header(data)
    # the lines trimesh reads are those `ply_header` read: no other line break, nothing
    # before end_header on its line, "ply" and the format line first, and outside
    # comments no byte whose Latin-1 reading differs from the UTF-8 one
    if (len(header.lines) != len(lines) - 1 or header.lines[0] != ["ply"]
            or header.lines[1][:1] != ["format"]
            or not all(line.isascii() for line in lines
                       if line.split()[:1] not in (["comment"], ["obj_info"]))):
        raise Unsupported("header lines other than trimesh reads them")
    if header.odd:
        raise Unsupported(f"header line {header.odd[0]!r}")
    elements = [_Element(e.name, e.count, [_ply_property(words) for words in e.props])
                for e in header.elements]
    names = [e.name for e in elements]
    if len(set(names)) != len(names) or any(
            len({p[0] for p in e.props}) != len(e.props) for e in elements):
        raise Unsupported("repeated element or property names")
    return elements, ascii_, endian, start + 1


def _ply_property(words: list[str]) -> tuple:
    """(name, scalar code) or (name, (count code, item code)) of a property line's
    words after ``property``."""
    if len(words) == 2 and words[0] in _PLY_TYPES:
        return words[1], _PLY_TYPES[words[0]]
    if (len(words) == 4 and "list" in words[0] and words[1] in _PLY_TYPES
            and words[2] in _PLY_TYPES):
        return words[3], (_PLY_TYPES[words[1]], _PLY_TYPES[words[2]])
    raise Unsupported(f"header line {'property ' + ' '.join(words)!r}")


def _ply_binary(elements: list[_Element], data: bytes, pos: int, endian: str) -> None:
    """Fill each element's data with a structured array, as trimesh reads binary PLY:
    every list of an element is taken to have its first row's length (the header has no
    room for it), and the file must hold exactly the bytes that makes."""
    layouts = []
    offset = pos
    for e in elements:
        fields: list[tuple[str, str]] = []
        for name, code in e.props:
            if isinstance(code, tuple):
                count_t, item_t = (np.dtype(endian + c) for c in code)
                prior = np.dtype(fields).itemsize if fields else 0
                at = offset + prior
                if at + count_t.itemsize > len(data):
                    raise Unsupported("list count past the end")
                n = int(np.frombuffer(data, count_t, 1, at)[0])
                fields.append((name, f"{endian}{code[0]}, ({n},){endian}{code[1]}"))
            else:
                fields.append((name, endian + code))
        dtype = np.dtype(fields)
        layouts.append(dtype)
        offset += e.length * dtype.itemsize
    if offset != len(data):  # trimesh: "PLY is unexpected length!"
        raise Unsupported("binary PLY of unexpected length")
    for e, dtype in zip(elements, layouts, strict=True):
        # each element from its own (aligned) copy, as trimesh reads it: numpy copies
        # fields out of a buffer at an odd offset (the header's length) several times
        # slower
        size = e.length * dtype.itemsize
        e.data = np.frombuffer(data[pos: pos + size], dtype, e.length)
        pos += size


def _ply_ascii(elements: list[_Element], data: bytes, pos: int) -> None:
    """Fill each element's data with a dict of columns, as trimesh reads ASCII PLY: the
    rows of an element are its next lines (blank ones included), each value parsed as a
    float64 and then cast to its property's type; scalars as (n, 1) columns, a list as
    (n, k) when every row has the same length, else ragged (kept as flat values and
    counts here, which is what trimesh's triangulation of them depends on)."""
    try:
        text = data[pos:].decode("ascii")
    except UnicodeDecodeError:
        raise Unsupported("ASCII PLY body not ASCII") from None
    if _ODD_SPACE.search(text):
        raise Unsupported("unusual whitespace")
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    if text.endswith("\n"):
        text = text[:-1]
    counts = _token_counts(text) if text else np.zeros(0, np.int64)
    values = _floats(text)
    if len(values) != counts.sum():
        raise Unsupported("tokens that are not one number each")
    line_start = np.cumsum(counts) - counts
    row = 0
    for e in elements:
        if e.length == 0:
            continue
        if row + e.length > len(counts):
            raise Unsupported("fewer rows than declared")  # trimesh: a shorter mesh
        rows = slice(row, row + e.length)
        c, s = counts[rows], line_start[rows]
        row += e.length
        lists = [i for i, (_, code) in enumerate(e.props) if isinstance(code, tuple)]
        if (c == c[0]).all() and len(lists) <= 1:
            table = values[s[0]: s[0] + c.sum()].reshape(e.length, c[0])
            e.data = _ascii_columns(e.props, table)
        elif len(lists) == 1:
            e.data = _ascii_ragged(e.props, lists[0], values, c, s)
        else:
            raise Unsupported("ragged rows with several lists")


def _ascii_columns(props: list, table: np.ndarray) -> dict:
    """trimesh's _load_element_single: columns of rows of equal length; a list's length
    is read from the first row."""
    columns, current = {}, 0
    for name, code in props:
        if current >= table.shape[1]:
            break
        if isinstance(code, tuple):
            n = int(table[0, current])
            columns[name] = table[:, current + 1: current + 1 + n].astype("<" + code[1])
            current += n + 1
        else:
            columns[name] = table[:, current: current + 1].astype("<" + code)
            current += 1
    return columns


def _ascii_ragged(props: list, which: int, values: np.ndarray, c: np.ndarray,
                  s: np.ndarray) -> dict:
    """trimesh's _load_element_different for an element with one list property: the
    scalars before it at fixed places, its count, its values, the scalars after it.
    The list comes back as ("ragged", flat values, counts)."""
    before, after = props[:which], props[which + 1:]
    count = values[s + len(before)]
    n = count.astype(np.int64)
    if not np.array_equal(n, count) or (n < 0).any() or not np.array_equal(
            c, len(before) + 1 + n + len(after)):
        raise Unsupported("ragged rows that do not match their list counts")
    columns: dict = {}
    for i, (name, code) in enumerate(before):
        columns[name] = values[s + i].astype("<" + code)
    for i, (name, code) in enumerate(after):
        columns[name] = values[s + len(before) + 1 + n + i].astype("<" + code)
    starts = np.repeat(s + len(before) + 1 - np.cumsum(n) + n, n)
    flat = values[starts + np.arange(n.sum())]
    name, code = props[which]
    columns[name] = ("ragged", flat.astype("<" + code[1]), n)
    return columns


def _column(e: _Element, name: str):
    """A scalar column of an element (trimesh indexes ASCII columns as (n, 1))."""
    try:
        return e.data[name]
    except (KeyError, ValueError):
        raise Unsupported(f"rows without {name}") from None


def read_ply(path: str | Path) -> list[ReadPart]:
    """The mesh of a PLY file (binary little/big endian or ASCII) as trimesh 5.2.5
    ``load(process=False)`` builds it, or as `meshio`'s tristrips reading does for a
    file whose triangles are an ``element tristrips``. Raises `Unsupported` (see the
    module docstring)."""
    data = Path(path).read_bytes()
    elements, ascii_, endian, pos = _ply_header(data)
    if ascii_:
        _ply_ascii(elements, data, pos)
    else:
        _ply_binary(elements, data, pos, endian)
    by_name = {e.name: e for e in elements}
    if "edge" in by_name:
        raise Unsupported("edge element")
    vertex = by_name.get("vertex")
    if vertex is None or vertex.length == 0:
        raise Unsupported("no vertices")
    vnames = {p[0] for p in vertex.props}
    if not {"x", "y", "z"} <= vnames or vertex.data is None or any(
            isinstance(code, tuple) for _, code in vertex.props):
        raise Unsupported("vertex element without x, y, z scalars")
    positions = np.column_stack([_column(vertex, k) for k in "xyz"])
    normals = (np.column_stack([_column(vertex, k) for k in ("nx", "ny", "nz")])
               if {"nx", "ny", "nz"} <= vnames else None)
    colors = _ply_colors(vertex, vnames)
    face = by_name.get("face")
    if face is None or face.length == 0:
        return _ply_strips(by_name, positions, normals, Path(path).stem, colors)
    faces, ragged = _ply_faces(face, ascii_)
    problem = _ply_face_problem(faces, ragged, len(positions))
    if problem:
        raise Invalid(problem)
    if ragged:  # trimesh triangulates mixed polygons before it looks for UVs
        faces = _triangulate_ragged(*faces)
    if faces.size == 0:
        raise Unsupported("no face indices")
    uvs = None
    for u, v in _PLY_UV_NAMES:
        if u in vnames and v in vnames:
            # trimesh indexes the UVs by the faces: an index outside the vertices is an
            # IndexError there (without UVs, meshio's validate_mesh refuses it)
            if faces.min() < 0 or faces.max() >= len(positions):
                raise Unsupported("face indices outside the vertices")
            per_vertex = np.stack((_column(vertex, u).reshape(-1),
                                   _column(vertex, v).reshape(-1)), axis=-1)
            quick = _ply_uv_vertices(faces, per_vertex)
            if quick is not None:
                faces, mask_v, uvs = quick
            else:
                faces, mask_v, uvs = _ply_uv_corners(faces, per_vertex)
            positions = positions[mask_v]
            colors = None if colors is None else colors[mask_v]
            break
    positions = np.asarray(positions, dtype=np.float64)
    # trimesh keeps the file's normals when their count still matches the vertices'
    # (even after the UV split above reordered the vertices), else drops them
    if normals is not None and normals.shape != positions.shape:
        normals = None
    faces = _triangulate(faces)
    return [ReadPart("mesh", positions, faces,
                     None if normals is None else np.asarray(normals, np.float64), uvs,
                     colors)]


def _ply_uv_corners(faces: np.ndarray, per_vertex: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """trimesh's fix_texture for a PLY's per-vertex UVs, as trimesh does it: one vertex
    per distinct (vertex, uv rounded to 1e-8) corner pair, the UV of each the first
    corner's of its rounding class. (faces renumbered, vertex index of each new vertex,
    (n, 2) float64 UVs). Two np.unique over the 3F corners: 1 s for 1.3M triangles."""
    corner = faces.reshape(-1)
    uv_all = per_vertex[corner]
    unique, inverse = _unique_rows(uv_all)
    faces, mask_v, mask_vt = _unmerge_faces(faces, inverse.reshape(faces.shape))
    return faces, mask_v, uv_all[unique][mask_vt].astype(np.float64)


def _ply_uv_vertices(faces: np.ndarray, per_vertex: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """`_ply_uv_corners`' result from the vertices alone, or None where it may differ.

    Every corner of a vertex carries that vertex's UV, so each used vertex makes one
    (vertex, uv) pair: the result keeps the used vertices in index order, and a vertex's
    UV is the first corner's of its rounding class, which is its own wherever every UV
    of that class is the same bits. That is checked with one np.unique over the used
    vertices (6x fewer rows than the corners); a class holding two different values
    (UVs within 1e-8 of each other, not equal) returns None for the corner path."""
    used = np.zeros(len(per_vertex), bool)
    used[faces.reshape(-1)] = True
    mask_v = np.flatnonzero(used)
    uv = per_vertex[mask_v]
    if len(uv):
        first, inverse = _unique_rows(uv)
        rep = uv[first][inverse]
        if not np.array_equal(np.ascontiguousarray(rep).view(np.uint8),
                              np.ascontiguousarray(uv).view(np.uint8)):
            return None  # compared as bits: -0.0 and 0.0 differ, and may go either way
    if len(mask_v) == len(per_vertex):
        return faces, mask_v, uv.astype(np.float64)
    remap = np.zeros(len(per_vertex), np.int64)
    remap[mask_v] = np.arange(len(mask_v))
    return remap[faces], mask_v, uv.astype(np.float64)


#: The full scale of each PLY colour type: integer codes are divided by it, floats kept.
_PLY_COLOR_SCALE = {"u1": 255.0, "u2": 65535.0, "i1": 127.0, "i2": 32767.0,
                    "u4": 4294967295.0, "i4": 2147483647.0}


def _ply_colors(vertex: _Element, names: set) -> np.ndarray | None:
    """(V, 4) float64 RGBA of a PLY's ``red green blue [alpha]`` vertex properties
    (uchar codes / 255, ushort / 65535, floats as stored), alpha 1 when absent; None
    when the vertices have no colour."""
    if not {"red", "green", "blue"} <= names:
        return None
    codes = dict(vertex.props)
    channels = ["red", "green", "blue"] + (["alpha"] if "alpha" in names else [])
    out = np.ones((vertex.length, 4), np.float64)
    for c, name in enumerate(channels):
        value = np.asarray(_column(vertex, name), np.float64).reshape(-1)
        out[:, c] = value / _PLY_COLOR_SCALE.get(str(codes[name]), 1.0)
    return out


def _ply_face_problem(faces, ragged: bool, n_vertices: int) -> str | None:
    """What is wrong with a PLY's face lists (`_ply_faces`' result), or None: a face
    with an empty list or fewer than 3 corners (trimesh dropped it, and the file then
    read as "truncated"), an index below 0 (trimesh read -1 as the last vertex) or past
    the vertices. Faces are counted from 1."""
    if ragged:
        flat, counts = faces
        counts = np.asarray(counts, dtype=np.int64)
        starts = np.cumsum(counts) - counts
    else:
        flat = np.asarray(faces).reshape(-1)
        k = np.asarray(faces).shape[1] if np.ndim(faces) == 2 else 0
        counts = np.full(len(faces), k, dtype=np.int64)
        starts = np.arange(len(faces), dtype=np.int64) * k
    short = np.flatnonzero(counts < 3)
    if short.size:
        row, c = int(short[0]), int(counts[short[0]])
        what = "an empty vertex list" if c == 0 else f"{c} corner{'s' * (c != 1)}"
        return (f"face {row + 1} of {len(counts)} has {what} (a face needs at least 3"
                f"{'' if short.size == 1 else f'; {short.size} faces in all'})")
    flat = np.asarray(flat)
    bad = np.flatnonzero((flat < 0) | (flat >= n_vertices))
    if bad.size:
        row = int(np.searchsorted(starts, bad[0], side="right") - 1)
        value = int(flat[bad[0]])
        return (f"face {row + 1} of {len(counts)} refers to vertex {value}, outside the "
                f"file's {n_vertices} vertices (0 to {n_vertices - 1})")
    return None


def _ply_faces(face: _Element, ascii_: bool):
    """The face element's vertex indices: ((F, k) array, False), or ((flat, counts),
    True) for ASCII rows of differing lengths. trimesh picks ``vertex_index`` or
    ``vertex_indices`` (any name when it is the element's only property)."""
    names = [p[0] for p in face.props]
    if "texcoord" in names:
        raise Unsupported("per-face texcoord")
    if len(names) == 1 and not ascii_:
        name = names[0]
    else:
        # ASCII: trimesh tries vertex_index first; binary: the first of the two in
        # the header's order
        order = ["vertex_index", "vertex_indices"] if ascii_ else names
        found = [k for k in order if k in ("vertex_index", "vertex_indices") and k in names]
        if not found:
            raise Unsupported("no vertex_indices in face")
        name = found[0]
    code = dict(face.props)[name]
    if not isinstance(code, tuple):
        raise Unsupported("face indices not a list")
    if ascii_:
        col = face.data.get(name)
        if col is None:
            raise Unsupported("face rows shorter than their properties")
        if isinstance(col, tuple):
            return (col[1], col[2]), True
        return col, False
    return face.data[name]["f1"], False


def _ply_strips(by_name: dict, positions, normals, stem: str, colors=None
                ) -> list[ReadPart]:
    """A PLY without faces whose triangles are an ``element tristrips``, read as
    `meshio` reads it (no UVs; the strips' ``vertex_indices``, -1 restarting)."""
    strips = by_name.get("tristrips")
    if strips is None or strips.length == 0 or strips.data is None:
        raise Unsupported("no faces")
    if isinstance(strips.data, np.ndarray):
        if "vertex_indices" not in strips.data.dtype.names:
            raise Unsupported("tristrips without vertex_indices")
        rows = strips.data["vertex_indices"]["f1"]
        lists = [np.asarray(r, dtype=np.int64).ravel() for r in rows]
    else:
        col = strips.data.get("vertex_indices")
        if col is None:
            raise Unsupported("tristrips without vertex_indices")
        if isinstance(col, tuple):
            flat, n = col[1].astype(np.int64), col[2]
            lists = np.split(flat, np.cumsum(n)[:-1])
        else:
            lists = [np.asarray(r, dtype=np.int64).ravel() for r in col]
    faces = strips_to_triangles(lists)
    if faces.size == 0 or faces.min() < 0 or faces.max() >= len(positions):
        raise Unsupported("strip indices outside the vertices")  # meshio says so
    positions = np.asarray(positions, dtype=np.float64)
    return [ReadPart(stem, positions, faces,
                     None if normals is None else np.asarray(normals, np.float64), None,
                     colors)]


# ------------------------------------------------------------------------------- OBJ

def read_obj(path: str | Path, data: bytes | None = None, scan: ObjScan | None = None
             ) -> list[ReadPart]:
    """The meshes of a Wavefront OBJ file as trimesh 5.2.5 ``load(process=False)``
    builds them: one part per ``usemtl`` material (named after the file, or after the
    ``o`` object in force where trimesh picks it up), parts in trimesh's order (the
    last group first). Raises `Unsupported` (see the module docstring).

    A plain OBJ (the grammar in bakecli/_c/bakecli_obj.c: what exporters write) is read
    by the compiled scanner (`_read_obj_compiled`); any other by `read_obj_reference`,
    the same arrays from Python string operations, and the reference the tests compare
    the compiled path with. `data`, `scan`: the file's bytes and their `scan_obj`, when
    the caller has made them."""
    p = Path(path)
    data = p.read_bytes() if data is None else data
    parts = _read_obj_compiled(p, data, scan)
    return read_obj_reference(p, data) if parts is None else parts


def read_obj_reference(path: str | Path, data: bytes | None = None) -> list[ReadPart]:
    """`read_obj` by Python string operations and numpy alone: every file meshread
    reads, at about 7 s for 1.3M triangles (the compiled path: a fraction of a
    second)."""
    p = Path(path)
    try:
        text = (p.read_bytes() if data is None else data).decode("utf-8")
    except UnicodeDecodeError:
        raise Unsupported("not UTF-8") from None
    # trimesh: one leading and trailing newline, CRLF as LF, backslash continuations
    text = "\n{}\n".format(text.strip().replace("\r\n", "\n")).replace("\\\n", "")
    named_by_material = _obj_names_parts_by_material(text, p)
    v, vt, vn = _obj_vertices(text)
    colors = _obj_colors(v)
    v = None if v is None else v[:, :3]
    groups = _obj_group_by_material(_obj_face_chunks(text))
    if not groups or v is None:
        raise Unsupported("no faces")
    geometry: dict[str, ReadPart] = {}
    while groups:  # trimesh pops its chunks from the end
        material, obj, _group, chunk = groups.pop()
        faces, faces_tex, faces_norm = _obj_chunk_faces(chunk)
        # trimesh: a part is named after its material when the library holds several
        start = (material if named_by_material and material is not None
                 else obj if obj is not None else p.name)
        name = _unique_name(start, geometry)
        geometry[name] = _obj_part(name, v, vt, vn, faces, faces_tex, faces_norm, colors)
        geometry[name].material = material or ""
    parts = list(geometry.values())
    if len(parts) == 1:  # trimesh returns the Trimesh itself: its metadata has no name
        parts[0].name = "mesh"
    return parts


#: Why bakecli_obj.c's scan declined a file (its return codes), for the debug log.
_OBJ_DECLINED = {1: "bytes other than printable ASCII, or 'usemtl ' inside a line",
                 2: "a line outside the plain grammar", 3: "a value that is not a number",
                 4: "rows of differing lengths", 5: "a face corner outside the plain forms",
                 6: "corners of several forms on one line", 7: "a face of fewer than 3 corners",
                 8: "an index outside its list", 9: "a name of other bytes",
                 10: "counts that changed between the passes", 11: "no vertices"}


@dataclass
class ObjScan:
    """A plain OBJ as bakecli_obj.c reads it (`scan_obj`): v (n, w) with every v line's
    numbers (colours included), vt (n, w) and vn (n, 3) or None; per face line its
    corner count and form (0 v, 1 v/vt, 2 v//vn, 3 v/vt/vn); the face indices corner by
    corner, 0-based; the usemtl (1), o (2), g (3) and s (4) lines with the face lines
    before each and the byte span of their names; and whether the file ends in a line
    break and its last line is an element (v, vt, vn, f)."""

    v: np.ndarray
    vt: np.ndarray | None
    vn: np.ndarray | None
    face_corners: np.ndarray
    face_form: np.ndarray
    numbers: np.ndarray
    struct_kind: np.ndarray
    struct_faces: np.ndarray
    struct_start: np.ndarray
    struct_end: np.ndarray
    final_newline: bool
    last_is_element: bool


def scan_obj(data: bytes, fill: bool = True) -> ObjScan | str:
    """The plain OBJ in `data` read by the compiled scanner (two passes: check and
    count, then parse into arrays allocated from the counts), or why it declined
    ("line 12: a face corner outside the plain forms"). `fill=False`: the first pass
    alone (the checks), its arrays left empty."""
    import ctypes

    from .._c.library import ObjArrays, ObjCounts, library

    lib = library()
    counts = ObjCounts()
    code = lib.bakecli_obj_scan(data, len(data), ctypes.byref(counts), None, 0)
    if code:
        return f"line {counts.line}: {_OBJ_DECLINED.get(code, code)}"
    n = counts
    arrays = {"v": np.empty((n.n_v, n.w_v) if fill else (0, 3)),
              "vt": np.empty((n.n_vt, n.w_vt) if fill else (0, 2)),
              "vn": np.empty((n.n_vn, 3) if fill else (0, 3)),
              "face_corners": np.empty(n.n_f if fill else 0, np.int32),
              "face_form": np.empty(n.n_f if fill else 0, np.int8),
              "numbers": np.empty(n.n_numbers if fill else 0, np.int64),
              "struct_kind": np.empty(n.n_struct if fill else 0, np.int8),
              "struct_faces": np.empty(n.n_struct if fill else 0, np.int64),
              "struct_start": np.empty(n.n_struct if fill else 0, np.int64),
              "struct_end": np.empty(n.n_struct if fill else 0, np.int64)}
    if fill:
        out = ObjArrays(**{k: a.ctypes.data for k, a in arrays.items()})
        code = lib.bakecli_obj_scan(data, len(data), ctypes.byref(counts),
                                    ctypes.byref(out), 1)
        if code:
            return f"line {counts.line}: {_OBJ_DECLINED.get(code, code)}"
    for k in ("vt", "vn"):
        if fill and len(arrays[k]) == 0:
            arrays[k] = None
    return ObjScan(**arrays, final_newline=bool(counts.final_newline),
                   last_is_element=bool(counts.last_is_element))


def _read_obj_compiled(p: Path, data: bytes, scan: ObjScan | None = None
                       ) -> list[ReadPart] | None:
    """`read_obj` of a plain OBJ through `scan_obj`: the parts, named and ordered as
    `read_obj_reference` (trimesh) makes them, or None when the scanner declines or the
    file has what this path leaves to the reference (corners of several forms in one
    material's faces)."""
    at = data.find(b"mtllib")
    line = ""
    if at >= 0:
        stop = data.find(b"\n", at)
        line = data[at: stop if stop >= 0 else len(data)].decode("utf-8", "replace")
    named_by_material = _obj_names_parts_by_material(f"\n{line}\n", p)
    scan = scan_obj(data) if scan is None else scan
    if isinstance(scan, str):
        import logging

        logging.getLogger("bakecli").debug("%s: read by the Python OBJ reader (%s)", p, scan)
        return None
    if len(scan.face_corners) == 0:
        raise Unsupported("no faces")
    colors = _obj_colors(scan.v)
    v = scan.v[:, :3]
    vt = None if scan.vt is None else scan.vt[:, :2]
    per = np.array([1, 2, 2, 3])[scan.face_form]
    starts = np.cumsum(per * scan.face_corners) - per * scan.face_corners
    geometry: dict[str, ReadPart] = {}
    groups = _obj_scan_groups(scan, data)
    while groups:  # trimesh pops its groups from the end
        material, obj, lines = groups.pop()
        faces = _obj_scan_faces(scan, lines, per, starts)
        if faces is None:
            return None
        # trimesh: a part is named after its material when the library holds several
        start = (material if named_by_material and material is not None
                 else obj if obj is not None else p.name)
        name = _unique_name(start, geometry)
        geometry[name] = _obj_part(name, v, vt, scan.vn, *faces, colors)
        geometry[name].material = material or ""
    parts = list(geometry.values())
    if len(parts) == 1:  # trimesh returns the Trimesh itself: its metadata has no name
        parts[0].name = "mesh"
    return parts


def _obj_scan_groups(scan: ObjScan, data: bytes
                     ) -> list[tuple[str | None, str | None, np.ndarray]]:
    """`_obj_face_chunks` and `_obj_group_by_material` of a scanned file: (material,
    object name, face line numbers) per material, in order of each material's first
    piece. The face
    region is cut before every usemtl line inside it; its first piece is named by its
    first line when that is an ``o`` line (a ``g`` line there names a group, which names
    nothing), each later piece by its usemtl; the object name in force is the first
    piece's for every piece."""
    n_f = len(scan.face_corners)
    kind, before = scan.struct_kind, scan.struct_faces

    def name(i: int) -> str:
        return data[scan.struct_start[i]: scan.struct_end[i]].decode("ascii").strip()

    obj = None
    first = np.flatnonzero(before == 0)
    if first.size and kind[first[0]] == 2:
        obj = name(int(first[0]))
    cuts = np.flatnonzero((kind == 1) & (before < n_f))
    bounds = [0, *before[cuts].tolist(), n_f]
    materials = [None, *(name(int(i)) for i in cuts)]
    grouped: dict = {}
    for material, lo, hi in zip(materials, bounds[:-1], bounds[1:], strict=True):
        if hi > lo:
            grouped.setdefault(material, []).append(np.arange(lo, hi))
    return [(material, obj, np.concatenate(pieces)) for material, pieces in grouped.items()]


def _obj_scan_faces(scan: ObjScan, lines: np.ndarray, per: np.ndarray,
                    starts: np.ndarray):
    """(faces, faces_tex, faces_norm) of the face lines `lines` of a scan, as
    `_obj_chunk_faces` reads them: lines of one length as (n, k) polygons, of differing
    lengths as triangles (`_ragged_faces`); None when their corners have several forms
    (trimesh's reading of those depends on its first line's text: the reference reads
    them)."""
    forms = scan.face_form[lines]
    form = int(forms[0])
    if (forms != form).any():
        return None
    k = int(per[lines[0]])
    counts = scan.face_corners[lines].astype(np.int64)
    if len(lines) == len(scan.face_corners):
        table = scan.numbers.reshape(-1, k)
    else:
        size = counts * k
        at = np.repeat(starts[lines] - (np.cumsum(size) - size), size) + np.arange(size.sum())
        table = scan.numbers[at].reshape(-1, k)
    has_vt, has_vn = form in (1, 3), form in (2, 3)
    if (counts == counts[0]).all():
        polys = table.reshape(len(lines), int(counts[0]), k)
        return (polys[:, :, 0], polys[:, :, 1] if has_vt else None,
                polys[:, :, k - 1] if has_vn else None)
    return _ragged_faces(table, counts, has_vt, has_vn)
def _obj_names_parts_by_material(text: str, p: Path) -> bool:
    """Whether trimesh names an OBJ's parts after their materials: its ``mtllib`` names
    a file it finds (by the name, the name without a leading slash, or its last part,
    in the OBJ's folder) holding more than one material (``newmtl`` names). Names that
    file reading cannot settle are Unsupported (trimesh loads the file)."""
    at = text.find("mtllib")
    if at < 0:
        return False
    name = text[at + 6: text.find("\n", at)].strip()
    found = [p.parent / c for c in (name, name.lstrip("/"),
                                    name.replace("\\", "/").split("/")[-1])
             if c and (p.parent / c).is_file()]
    if not found:
        return False
    try:
        text = found[0].read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        raise Unsupported("a material library that is not UTF-8 text") from None
    # trimesh's parse_mtl: a line's words, "newmtl" in any case, the name the rest
    names = {" ".join(words[1:]) for words in (line.strip().split()
                                               for line in text.strip().splitlines())
             if len(words) > 1 and words[0].lower() == "newmtl"}
    return len(names) > 1


def _obj_colors(v: np.ndarray | None) -> np.ndarray | None:
    """(V, 4) float64 RGBA of the ``v x y z r g b`` lines' full rows (`_obj_vertices`'
    (V, k) array; a seventh value is alpha), the file's values, alpha 1 when absent;
    None without colours (3 or 4 values a line)."""
    if v is None or v.shape[1] < 6:
        return None
    out = np.ones((len(v), 4), np.float64)
    out[:, :3] = v[:, 3:6]
    if v.shape[1] >= 7:
        out[:, 3] = v[:, 6]
    return out


def _obj_vertices(text: str):
    """(v, vt, vn) arrays, or None each, as trimesh's _parse_vertices reads them: the
    lines starting with "v ", "vt ", "vn " exactly, each kind as one (n, k) block whose
    width is its first line's; v keeps its columns (x y z, then w or r g b [a]: the
    caller takes 3, `_obj_colors` the colours), vt 2."""
    starts = {k: text.find(f"\n{k} ") for k in ("v", "vt", "vn")}
    if not any(s >= 0 for s in starts.values()):
        return None, None, None
    ends = [text.find("\n", text.rfind(f"\n{k} ") + 2 + len(k))
            for k, s in starts.items() if s >= 0]
    start = min(s for s in starts.values() if s >= 0)
    chunk = text[start: max(ends)].replace("+e", "e").replace("-e", "e")
    result = {}
    for k, s in starts.items():
        if s < 0:
            result[k] = None
            continue
        n, first, joined = _obj_lines(chunk, k)
        per_row = len(first.split())
        array = _floats(joined)
        # trimesh checks the total only (then reads line by line, clipping to the
        # shortest: declined here)
        if per_row == 0 or len(array) != n * per_row:
            raise Unsupported(f"{k} lines of differing lengths")
        result[k] = array.reshape(n, per_row)
    v, vt, vn = result["v"], result["vt"], result["vn"]
    if v is not None and v.shape[1] < 3:
        raise Unsupported("v with fewer than 3 values")
    if vt is not None:
        if vt.shape[1] < 2:
            raise Unsupported("vt with one value")
        vt = vt[:, :2]
    if vn is not None and vn.shape[1] != 3:
        raise Unsupported("vn without 3 values")
    return v, vt, vn


def _obj_lines(text: str, kind: str, sep: str = " ") -> tuple[int, str, str]:
    """(count, first, joined): the lines of `text` that start with `kind` and a space
    (their text after it), joined by `sep`. `text` starts with a newline. Exporters
    write each kind as one block of lines: then it is one slice, without a string per
    line (a 1.3M-face OBJ has 1.3M lines)."""
    tag = f"\n{kind} "
    first_at = text.find(tag)
    if first_at < 0:
        return 0, "", ""
    end = text.find("\n", text.rfind(tag) + len(tag))
    block = text[first_at: end if end >= 0 else len(text)]
    n = block.count(tag)
    if block.count("\n") == n:  # one block: no other line in between
        first = block[len(tag): block.find("\n", 1) if n > 1 else len(block)]
        return n, first, block[len(tag):].replace(tag, sep)
    lines = re.findall(rf"\n{kind} ([^\n]*)", block)
    return len(lines), lines[0], sep.join(lines)


def _obj_face_chunks(text: str) -> list:
    """trimesh's _preprocess_faces(text): the text from the first usemtl/o/f/g/s line
    to the last face, split before every "usemtl " (wherever it occurs); each piece
    that starts with an o, usemtl or g line sets that name for it and later pieces.
    Returns (material, object, group, text) for the pieces holding faces."""
    f_start = len(text)
    for st in ("\nusemtl ", "\no ", "\nf ", "\ng ", "\ns "):
        search = text.find(st, 0, f_start)
        if 0 <= search < f_start:
            f_start = search
    f_end = text.find("\n", text.rfind("\nf ") + 3)
    f_chunk = text[f_start:f_end] if f_end >= 0 else text[f_start:]
    starts = [m.start(0) for m in re.finditer("usemtl ", f_chunk)]
    splits = np.unique(np.array([0, len(f_chunk), *starts], dtype=np.int64)).tolist()
    current_obj = current_mtl = current_group = None
    tuples = []
    for start, end in zip(splits[:-1], splits[1:], strict=True):
        chunk = f_chunk[start:end].strip() + "\n"
        if chunk.startswith("o "):
            current_obj, chunk = chunk.split("\n", 1)
            current_obj = current_obj[2:].strip()
        elif chunk.startswith("usemtl"):
            current_mtl, chunk = chunk.split("\n", 1)
            current_mtl = current_mtl[6:].strip()
        elif chunk.startswith("g "):
            current_group, chunk = chunk.split("\n", 1)
            current_group = current_group[2:].strip()
        if chunk.startswith("f ") or "\nf" in chunk:
            tuples.append((current_mtl, current_obj, current_group, chunk))
    return tuples


def _obj_group_by_material(tuples: list) -> list:
    """trimesh's _group_by(use_mtl=True): the pieces of one material joined, in order
    of each material's first piece; object and group names from its last piece."""
    grouped: dict = {}
    for material, obj, group, chunk in tuples:
        entry = grouped.setdefault(material, [material, obj, group, []])
        entry[1], entry[2] = obj, group
        entry[3].append(chunk)
    return [[m, o, g, "\n".join(c)] for m, o, g, c in grouped.values()]


def _obj_chunk_faces(chunk: str):
    """(faces, faces_tex, faces_norm) of a piece's face lines, 0-based where the file
    counts from 1 (negative indices kept: numpy counts them from the end, as trimesh
    lets it). Lines of one width: trimesh's vectorised reading, (n, k) polygons whose
    corner form is judged from the first line. Lines of differing widths: its line by
    line reading, as triangles (quads as (0, 1, 2), (2, 3, 0); larger polygons as fans;
    lines of fewer than 3 corners skipped).

    The numbers are read with one np.fromstring: a line break is read as the marker
    0.5 (corner indices are integers), which gives each line's count of numbers, the
    width trimesh compares."""
    if chunk.count("\nf") + chunk.startswith("f") != chunk.count("\nf ") + chunk.startswith(
            "f "):
        raise Unsupported("a line starting with f that is not a face")
    n_lines, sample_line, joined = _obj_lines("\n" + chunk.lstrip("\n"), "f", "\n")
    if not n_lines or not joined.isascii() or joined.encode().translate(
            None, b"0123456789-/ \t\n"):
        raise Unsupported("face lines with other characters")
    # a minus sign only starts a number (else np.fromstring splits "1-2" in two)
    if "-" in joined and re.search(r"[^ \t\n/]-|-[^0-9]|-$", joined):
        raise Unsupported("a minus sign inside a number")
    marked = _floats(joined.replace("/", " ").replace("\n", " 0.5 "))
    breaks = np.flatnonzero(marked == 0.5)
    columns = np.diff(np.concatenate(([-1], breaks, [len(marked)]))) - 1
    numbers = np.delete(marked, breaks).astype(np.int64)
    numbers[numbers > 0] -= 1
    if (columns == columns[0]).all():
        return _obj_faces_flat(numbers, int(columns[0]), sample_line)
    return _obj_faces_ragged(joined, numbers, columns)


def _obj_faces_ragged(joined: str, numbers: np.ndarray, columns: np.ndarray):
    """trimesh's line-by-line face reading (`_obj_chunk_faces`) for lines of differing
    widths, where every corner has one form: v, v/vt, v//vn or v/vt/vn (trimesh reads vt
    and vn for a line only when every corner has them; other mixes are declined).
    Corners are counted with a second marker, 0.25 for each space or tab."""
    marked = _floats(joined.replace(" ", " 0.25 ").replace("\t", " 0.25 ")
                     .replace("\n", " 0.5 ").replace("/", " "))
    is_mark = (marked == 0.25) | (marked == 0.5)
    at = np.flatnonzero(is_mark)
    per_token = np.diff(np.concatenate(([-1], at, [len(marked)]))) - 1
    line_of = np.concatenate(([0], np.cumsum(marked[at] == 0.5)))  # of each segment
    tokens = per_token > 0
    per_token, line_of = per_token[tokens], line_of[tokens]
    k = int(per_token[0])
    n_tok = len(per_token)
    ends_slash = re.search(r"(^|[ \t\n])/|/($|[ \t\n])|///", joined)
    forms = {1: "/" not in joined,
             2: (joined.count("//") == n_tok) if "//" in joined else
             (joined.count("/") == n_tok),
             3: "//" not in joined and joined.count("/") == 2 * n_tok}
    if (per_token != k).any() or ends_slash or not forms.get(k, False):
        raise Unsupported("faces of mixed corner forms")
    corners = np.bincount(line_of, minlength=len(columns))
    if (corners < 3).any():
        raise Unsupported("a face of fewer than 3 corners")
    has_vt = k == 3 or (k == 2 and "//" not in joined)
    has_vn = k == 3 or (k == 2 and "//" in joined)
    return _ragged_faces(numbers.reshape(-1, k), corners, has_vt, has_vn)


def _ragged_faces(table: np.ndarray, corners: np.ndarray, has_vt: bool, has_vn: bool):
    """(faces, faces_tex, faces_norm) triangles of face lines of differing lengths in
    trimesh's line-by-line order: line by line, a fan (0, j + 1, j + 2), a quad as
    (0, 1, 2), (2, 3, 0). `table`: (corners in all, k) indices, corner by corner (v,
    then vt and/or vn); `corners`: each line's count (3 or more)."""
    k = table.shape[1]
    starts = np.cumsum(corners) - corners
    n_tri = corners - 2
    line_first = np.repeat(starts, n_tri)
    j = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    tri = np.stack([line_first, line_first + j + 1, line_first + j + 2], axis=1)
    quad2 = (np.repeat(corners, n_tri) == 4) & (j == 1)
    tri[quad2] = np.stack([line_first[quad2] + 2, line_first[quad2] + 3,
                           line_first[quad2]], axis=1)
    faces = table[tri, 0]
    faces_tex = table[tri, 1] if has_vt else None
    faces_norm = table[tri, k - 1] if has_vn else None
    return faces, faces_tex, faces_norm


def _obj_faces_flat(array: np.ndarray, columns: int, sample_line: str):
    """trimesh's _parse_faces_vectorized: (n, columns) numbers, split into corner
    columns by the first line's corner count and slash pattern."""
    array = array.reshape((-1, columns))
    group_count = len(sample_line.strip().split())
    per_ref = int(columns / group_count)
    index = np.arange(group_count) * per_ref
    faces = array[:, index]
    faces_tex = faces_norm = None
    if columns == group_count * 2:
        count = "".join(i.strip("/") for i in sample_line.split()).count("/")
        if count == columns:
            faces_norm = array[:, index + 1]
        elif count == int(columns / 2):
            faces_tex = array[:, index + 1]
    elif columns == group_count * 3:
        faces_tex = array[:, index + 1]
        faces_norm = array[:, index + 2]
    return faces, faces_tex, faces_norm


def _obj_part(name, v, vt, vn, faces, faces_tex, faces_norm, colors=None) -> ReadPart:
    """One part as trimesh's load_obj builds it: with vt, one vertex per distinct
    (v, vt[, vn]) corner (`_unmerge_faces`); with vn only, one per (v, vn); else the
    referenced vertices in file order. Indices outside the lists are Unsupported
    (trimesh raises, or drops the UVs or normals, and meshio words the result)."""
    if faces.size == 0:
        raise Unsupported("a group without faces")
    mask_vn = None
    try:
        if faces_tex is not None and vt is not None:
            if faces_norm is not None:
                if vn is None:
                    raise Unsupported("vn indices without vn lines")
                new_faces, mask_v, mask_vt, mask_vn = _unmerge_faces(faces, faces_tex,
                                                                     faces_norm)
            else:
                new_faces, mask_v, mask_vt = _unmerge_faces(faces, faces_tex)
            uv = vt[mask_vt]
            positions = v[mask_v]
        elif faces_tex is not None:
            raise Unsupported("vt indices without vt lines")
        else:
            uv = None
            if vn is not None and faces_norm is not None:
                new_faces, mask_v, mask_vn = _unmerge_faces(faces, faces_norm)
            else:
                mask_v = np.zeros(len(v), dtype=bool)
                mask_v[faces] = True
                inverse = np.zeros(len(v), dtype=np.int64)
                inverse[mask_v] = np.arange(mask_v.sum())
                new_faces = inverse[faces]
            positions = v[mask_v]
        normals = vn[mask_vn] if mask_vn is not None else None
    except IndexError:
        raise Unsupported("an index outside its list") from None
    return ReadPart(name, np.ascontiguousarray(positions), _triangulate(new_faces),
                    normals, uv, None if colors is None else colors[mask_v])


def strips_to_triangles(strips: list[np.ndarray]) -> np.ndarray:
    """(F, 3) int64 triangles of triangle strips (index lists, -1 restarts), with the
    alternating winding of a strip; triangles with a repeated index dropped."""
    if not strips:
        return np.zeros((0, 3), np.int64)
    a = np.concatenate([np.append(s, -1) for s in strips])
    k = np.arange(len(a))
    restart = a < 0
    # index of the first vertex of each position's run: one past the last restart
    run_start = np.maximum.accumulate(np.where(restart, k + 1, 0))
    pos = k - run_start  # position within the run
    last = np.nonzero((pos >= 2) & ~restart)[0]
    v0, v1, v2 = a[last - 2], a[last - 1], a[last]
    odd = (pos[last] - 2) % 2 == 1
    tri = np.stack([np.where(odd, v1, v0), np.where(odd, v0, v1), v2], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]
