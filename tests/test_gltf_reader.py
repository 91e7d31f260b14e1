"""The glTF reader on files that are read half right or not at all (issue 27).

Each file is built here from one small valid asset, a unit quad with UVs (`quad_doc`),
written as .gltf (its buffer a data URI) or .glb (a BIN chunk):

- a POSITION accessor with a sparse substitution baked the base positions (exit 0, the
  wrong geometry): now refused by name, exit 2;
- ``extensionsRequired`` Draco or meshopt baked on with what trimesh could not decode:
  now exit 2 naming the extension; an extension only *used* (with its fallback data)
  bakes, and trimesh's own line about it is prefixed (shown from -v on);
- random bytes named .gltf, a missing external buffer: one line that says so;
- a fuzz of the reader: a few hundred mutated JSON chunks, fixed seed, every one run
  through bakecli's entry point in a child process under an address-space limit:
  exit 0, 1 or 2 only, no traceback, every stderr line ``bakecli: ``, bounded time.
"""

from __future__ import annotations

import base64
import collections
import copy
import json
import random
import resource
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_bad_input import HIGH_OBJ, SMALL, assert_clean_failure, run_bake, run_main, write

POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
UVS = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF's v points down
INDICES = np.array([0, 1, 2, 0, 2, 3], np.uint16)


def quad_doc(extra: bytes = b"") -> tuple[dict, bytes]:
    """(glTF document, its binary buffer): the unit quad at z = 0, uv = xy, `extra`
    bytes appended to the buffer (4-byte aligned) for views a test adds."""
    data = POSITIONS.tobytes() + UVS.tobytes() + INDICES.tobytes()
    data += b"\0" * (-len(data) % 4) + extra
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "quad"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 80, "byteLength": 12}],
        "buffers": [{"byteLength": len(data)}],
    }
    return doc, data


def gltf_bytes(doc: dict, data: bytes) -> bytes:
    """A .gltf file: `doc` with its buffer 0 as a base64 data URI."""
    doc = copy.deepcopy(doc)
    buffers = doc.get("buffers")
    if isinstance(buffers, list) and buffers and isinstance(buffers[0], dict):
        buffers[0].setdefault("uri", "data:application/octet-stream;base64,"
                              + base64.b64encode(data).decode())
    return json.dumps(doc).encode()


def glb_bytes(doc: dict | bytes, data: bytes) -> bytes:
    """A .glb file: the JSON chunk (`doc`, or its text as bytes) and a BIN chunk."""
    text = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    data += b"\0" * (-len(data) % 4)
    return (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(data))
            + struct.pack("<I4s", len(text), b"JSON") + text
            + struct.pack("<I4s", len(data), b"BIN\0") + data)


@pytest.fixture
def high(tmp_path) -> Path:
    return write(tmp_path / "high.obj", HIGH_OBJ)


def sparse_quad() -> tuple[dict, bytes]:
    """The quad whose POSITION accessor substitutes vertex 2 by (1, 1, 0.5)."""
    doc, data = quad_doc(np.array([2, 0], np.uint16).tobytes()
                         + np.array([1, 1, 0.5], np.float32).tobytes())
    doc["bufferViews"] += [{"buffer": 0, "byteOffset": 92, "byteLength": 2},
                           {"buffer": 0, "byteOffset": 96, "byteLength": 12}]
    doc["accessors"][0]["sparse"] = {"count": 1,
                                     "indices": {"bufferView": 3, "componentType": 5123},
                                     "values": {"bufferView": 4}}
    doc["accessors"][0]["max"] = [1, 1, 0.5]
    return doc, data


def test_the_quad_bakes_as_gltf_and_glb(tmp_path, high, capsys):
    """The base asset of every case below is valid: both forms bake, exit 0."""
    doc, data = quad_doc()
    for name, raw in (("q.gltf", gltf_bytes(doc, data)), ("q.glb", glb_bytes(doc, data))):
        proc = run_main(capsys, write(tmp_path / name, raw), high, "-o", tmp_path / name[2:],
                        *SMALL)
        assert proc.returncode == 0, proc.stderr


def test_a_sparse_position_accessor_is_refused(tmp_path, high):
    """Before: exit 0, the base positions baked (vertex 2 at z = 0, not 0.5)."""
    low = write(tmp_path / "sparse_low.glb", glb_bytes(*sparse_quad()))
    proc = run_bake(low, high, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, "sparse_low.glb", "accessor 0 (POSITION of mesh 0) is sparse",
                         out=tmp_path / "out")


@pytest.mark.parametrize("extension", ["KHR_draco_mesh_compression", "EXT_meshopt_compression",
                                       "KHR_mesh_quantization"])
@pytest.mark.parametrize("form", ["gltf", "glb"])
def test_a_required_extension_bakecli_cannot_decode_is_refused(tmp_path, high, capsys,
                                                               extension, form):
    """Before: exit 0 (or 1 "no texel covered"), with trimesh's unprefixed lines."""
    doc, data = quad_doc()
    doc["extensionsUsed"] = doc["extensionsRequired"] = [extension]
    if extension == "KHR_draco_mesh_compression":
        doc["meshes"][0]["primitives"][0]["extensions"] = {
            extension: {"bufferView": 2, "attributes": {"POSITION": 0}}}
    raw = gltf_bytes(doc, data) if form == "gltf" else glb_bytes(doc, data)
    low = write(tmp_path / f"c_low.{form}", raw)
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, f"c_low.{form}", f"requires the glTF extension '{extension}'",
                         out=tmp_path / "out")


def test_a_required_material_extension_still_bakes(tmp_path, high, capsys):
    doc, data = quad_doc()
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_materials_emissive_strength"]
    low = write(tmp_path / "m_low.gltf", gltf_bytes(doc, data))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    assert proc.returncode == 0, proc.stderr


def test_what_trimesh_logs_is_prefixed(tmp_path, high):
    """Draco only used, not required (the file keeps its plain data): it bakes, and
    trimesh's "failed to process extension" line is hidden, or at -v prefixed."""
    doc, data = quad_doc()
    doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    doc["meshes"][0]["primitives"][0]["extensions"] = {
        "KHR_draco_mesh_compression": {"bufferView": 2, "attributes": {"POSITION": 0}}}
    low = write(tmp_path / "d_low.gltf", gltf_bytes(doc, data))
    for verbose in ([], ["-v"]):
        proc = subprocess.run([str(Path(sys.executable).with_name("bakecli")), *verbose,
                               "bake", str(low), str(high), "-o", str(tmp_path / "out"),
                               *SMALL], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        lines = proc.stderr.splitlines()
        assert lines and all(line.startswith("bakecli: ") for line in lines), proc.stderr
        if verbose:
            assert any(line.startswith("bakecli: trimesh: ") for line in lines), proc.stderr


def test_a_byte_order_mark_is_read_past(tmp_path, high, capsys):
    """A .gltf that starts with a UTF-8 BOM (which the glTF spec forbids writing and
    lets readers ignore): before, "Unexpected UTF-8 BOM"; now it bakes."""
    low = write(tmp_path / "bom_low.gltf", b"\xef\xbb\xbf" + gltf_bytes(*quad_doc()))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("case", ["random bytes", "random text", "a JSON list", "nothing"])
def test_a_gltf_that_is_not_json(tmp_path, high, capsys, case):
    """Random bytes named .gltf: before, "FileNotFoundError: model.gltf"."""
    rng = np.random.default_rng(27)
    raw = {"random bytes": rng.bytes(3000),
           "random text": bytes(rng.integers(32, 127, 3000).astype(np.uint8)),
           "a JSON list": b"[1, 2]", "nothing": b"  \n"}[case]
    low = write(tmp_path / "model.gltf", raw)
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    line = assert_clean_failure(proc, 2, "model.gltf: cannot read low-poly: not a valid glTF",
                                out=tmp_path / "out")
    assert "Error:" not in line


def test_a_missing_external_buffer_is_named(tmp_path, high, capsys):
    doc, _ = quad_doc()
    doc["buffers"][0]["uri"] = "quad.bin"
    low = write(tmp_path / "q_low.gltf", json.dumps(doc))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    line = assert_clean_failure(proc, 2, "q_low.gltf", "does not exist: quad.bin")
    assert "FileNotFoundError" not in line


def _set(path: tuple, value):
    def change(doc: dict) -> None:
        node = doc
        for key in path[:-1]:
            node = node[key]
        if value is KeyError:
            del node[path[-1]]
        else:
            node[path[-1]] = value
    return change


STRUCTURE = {
    "a buffer view without byteLength": (_set(("bufferViews", 1, "byteLength"), KeyError),
                                         "buffer view 1: 'byteLength' and 'byteOffset' must "
                                         "be whole numbers"),
    "an accessor of no component type": (_set(("accessors", 0, "componentType"), 7),
                                         "accessor 0: 'componentType' 7 is not one of"),
    "an accessor type as a list": (_set(("accessors", 2, "type"), ["VEC3"]),
                                   "accessor 2: 'type' ['VEC3'] is not one of glTF's"),
    "an index past the accessors": (_set(("meshes", 0, "primitives", 0, "indices"), 9),
                                    "mesh 0: a primitive's 'indices' must name an accessor"),
    "no POSITION": (_set(("meshes", 0, "primitives", 0, "attributes", "POSITION"), KeyError),
                    "mesh 0: a primitive has no POSITION attribute"),
    "meshes not a list": (_set(("meshes",), {"a": 1}), "'meshes' must be a list of objects"),
}


@pytest.mark.parametrize("case", sorted(STRUCTURE))
def test_a_malformed_document_is_named(tmp_path, high, capsys, case):
    """Fields the glTF schema requires, which trimesh indexes unchecked ("KeyError:
    'byteLength'"): named by what is wrong."""
    change, needle = STRUCTURE[case]
    doc, data = quad_doc()
    change(doc)
    low = write(tmp_path / "s_low.glb", glb_bytes(doc, data))
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, "s_low.glb: cannot read low-poly: not a valid glTF file ("
                         + needle, out=tmp_path / "out")


# ------------------------------------------------------------------------------- fuzz

#: Cases of the fuzz, its seed, and the bounds each case is held to.
FUZZ_CASES = 300
FUZZ_SEED = 27
FUZZ_CASE_S = 20.0
FUZZ_ADDRESS_SPACE = 8 << 30

#: Values a mutation puts where the asset had something else.
_VALUES = [None, True, False, -1, 0, 1, 2, 3, 7, 5123, 5126, 2**31, 2**53, -2**31, 1e308,
           -0.5, float("nan"), "", "x", "VEC3", "SCALAR", "MAT4", [], {}, [0], [1e30] * 3,
           [-1, 2**40], {"bufferView": 0}, {"count": 1}, "data:,", "../../etc/passwd"]


def _paths(node, path=()):
    """Every (path, value) inside a JSON document."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*path, i))


def _mutate_doc(doc: dict, rng: random.Random) -> dict:
    """1 to 3 structural mutations: a value replaced, a key or item deleted, an item
    duplicated, an extension or a sparse block added."""
    doc = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        paths = [p for p, _ in _paths(doc) if p]
        path = rng.choice(paths)
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        kind = rng.random()
        if kind < 0.55:
            parent[path[-1]] = copy.deepcopy(rng.choice(_VALUES))
        elif kind < 0.75:
            del parent[path[-1]]
        elif kind < 0.85 and isinstance(parent, list):
            parent.insert(path[-1], copy.deepcopy(parent[path[-1]]))
        elif kind < 0.93:
            doc.setdefault("extensionsRequired", [])
            if isinstance(doc["extensionsRequired"], list):
                doc["extensionsRequired"].append(rng.choice(
                    ["KHR_draco_mesh_compression", "EXT_meshopt_compression",
                     "KHR_materials_unlit", "VENDOR_unknown", 7]))
        else:
            accessors = doc.get("accessors")
            if isinstance(accessors, list) and accessors and isinstance(accessors[0], dict):
                accessors[rng.randrange(len(accessors))]["sparse"] = rng.choice(_VALUES)
    return doc


def _mutate_text(text: bytes, rng: random.Random) -> bytes:
    """A byte-level mutation of the JSON text: cut, a byte flipped, bytes inserted, a
    digit changed."""
    kind = rng.randrange(4)
    i = rng.randrange(len(text))
    if kind == 0:
        return text[:i]
    if kind == 1:
        return text[:i] + bytes([text[i] ^ (1 << rng.randrange(8))]) + text[i + 1:]
    if kind == 2:
        return text[:i] + rng.randbytes(rng.randint(1, 8)) + text[i:]
    digits = [j for j, c in enumerate(text) if 48 <= c <= 57]
    j = rng.choice(digits)
    return text[:j] + str(rng.randrange(10)).encode() + text[j + 1:]


def fuzz_files(folder: Path, n: int, seed: int) -> list[Path]:
    """`n` mutated quads, alternately .gltf and .glb; three in four mutated as a
    document, one in four as JSON text."""
    rng = random.Random(seed)
    doc, data = quad_doc()
    files = []
    for k in range(n):
        form = ("gltf", "glb")[k % 2]
        if rng.random() < 0.75:
            mutated = _mutate_doc(doc, rng)
            raw = gltf_bytes(mutated, data) if form == "gltf" else glb_bytes(mutated, data)
        else:
            text = _mutate_text(gltf_bytes(doc, data) if form == "gltf"
                                else json.dumps(doc).encode(), rng)
            raw = text if form == "gltf" else glb_bytes(text, data)
        files.append(write(folder / f"f{k:03d}_low.{form}", raw))
    return files


#: The child: bakecli's entry point on each case in turn, its stderr (fd 2) captured.
_FUZZ_CHILD = r"""
import json, os, sys, tempfile, time
cases, high, out = json.loads(sys.argv[1])
from bakecli.cli.main import main
results = []
for case in cases:
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as err:
        os.dup2(err.fileno(), 2)
        t0 = time.monotonic()
        try:
            main(["bake", case, high, "-o", out, "--size", "8", "--samples", "1"])
            code = 0
        except SystemExit as exc:
            code = exc.code
        except BaseException as exc:
            code = f"raised {type(exc).__name__}: {exc}"
        seconds = time.monotonic() - t0
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        err.seek(0)
        results.append([case, code, seconds, err.read().decode("utf-8", "replace")])
sys.stdout.write(json.dumps(results))
"""


def _limit_address_space() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (FUZZ_ADDRESS_SPACE, FUZZ_ADDRESS_SPACE))


def test_fuzz_of_mutated_gltf_json(tmp_path, high):
    """FUZZ_CASES mutated glTF/GLB low-polys: each exits 0, 1 or 2 with no traceback,
    every stderr line prefixed, within FUZZ_CASE_S, under FUZZ_ADDRESS_SPACE; an exit
    1 is a bake that failed its checks, never an internal error. The counts are
    printed (pytest -s)."""
    files = fuzz_files(tmp_path / "cases", FUZZ_CASES, FUZZ_SEED)
    arg = json.dumps([[str(f) for f in files], str(high), str(tmp_path / "out")])
    proc = subprocess.run([sys.executable, "-c", _FUZZ_CHILD, arg], capture_output=True,
                          text=True, timeout=FUZZ_CASES * FUZZ_CASE_S,
                          preexec_fn=_limit_address_space)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = json.loads(proc.stdout)
    assert len(results) == FUZZ_CASES
    codes = collections.Counter(code for _, code, _, _ in results)
    kinds = collections.Counter()
    bad = []
    for case, code, seconds, err in results:
        lines = err.splitlines()
        line = lines[-1] if lines else ""
        kinds[line.split(": ")[3].split(" (")[0] if code == 2 and line.count(": ") >= 3
              else f"exit {code}"] += 1
        if (code not in (0, 1, 2) or "Traceback" in err or seconds > FUZZ_CASE_S
                or not all(ln.startswith("bakecli: ") for ln in lines)
                or "internal error" in err or (code != 0 and len(lines) != 1)):
            bad.append((Path(case).name, code, round(seconds, 2), err[-500:]))
    slowest = max(seconds for _, _, seconds, _ in results)
    sys.stderr.write(f"glTF fuzz: {FUZZ_CASES} cases, seed {FUZZ_SEED}, exit codes "
                     f"{dict(sorted(codes.items(), key=str))}, slowest {slowest:.2f} s; "
                     f"{dict(kinds.most_common())}\n")
    assert not bad, bad[:10]
