"""The bad-input catalogue of the FBX and USD readers (issue 25): truncated files, wrong
signatures, absurd counts, indices past the vertices, references to missing files or to
files outside the asset's folder, huge sparse files, syntax errors. Each goes through
the real command in a child process under an address-space limit (`LIMIT`) and a
timeout: one ``bakecli: error:`` line naming the file and the problem, exit 2, nothing
written, within the limit and in seconds.
"""

from __future__ import annotations

import os
import resource
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "tests" / "data" / "scenes"
LOW = ROOT / "sample_assets" / "drum_low.obj"
#: Address space of the child: bakecli with usd-core loaded maps ~1.3 GiB.
LIMIT = 4 * 2**30
BAKECLI = [sys.executable, "-c", "from bakecli.cli.main import main; main()"]

ASCII_FBX = """; FBX 7.4.0 project file
FBXHeaderExtension:  {
	FBXHeaderVersion: 1003
	FBXVersion: 7400
}
Objects:  {
	Geometry: 100, "Geometry::quad", "Mesh" {
		Vertices: *12 {
			a: 0,0,0,1,0,0,1,1,0,0,1,0
		}
		PolygonVertexIndex: *4 {
			a: 0,1,2,-4
		}
	}
	Model: 200, "Model::plate_high", "Mesh" {
		Version: 232
	}
}
Connections:  {
	C: "OO",100,200
	C: "OO",200,0
}
"""

MESH_USDA = """#usda 1.0
{head}
def Mesh "m" {{
    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    int[] faceVertexCounts = [{counts}]
    int[] faceVertexIndices = [{indices}]
    uniform token subdivisionScheme = "none"
}}
"""


def _fbx_with_vertex_count(count: int) -> bytes:
    """drum_low.fbx with its Vertices array's length field set to `count`."""
    data = bytearray((SCENES / "drum_low.fbx").read_bytes())
    at = data.find(b"d", data.find(b"Vertices") + 8)
    data[at + 1: at + 5] = struct.pack("<I", count)
    return bytes(data)


def _cases(folder: Path) -> dict[str, tuple[str, bytes | str, list[str]]]:
    """name: (file name, contents, needles of the error line)."""
    high_fbx = (SCENES / "drum_high.fbx").read_bytes()
    usdc = (SCENES / "multi_high.usdc").read_bytes()
    (folder.parent / "outside.usda").write_text(MESH_USDA.format(head="", counts="3",
                                                                 indices="0, 1, 2"))
    return {
        "fbx_truncated": ("cut_high.fbx", high_fbx[: len(high_fbx) // 2],
                          ["not a valid FBX file", "truncated or damaged"]),
        "fbx_wrong_signature": ("png_high.fbx", b"\x89PNG\r\n\x1a\n\0\0" + os.urandom(4000),
                                ["not an FBX file"]),
        "fbx_absurd_count": ("count_high.fbx", _fbx_with_vertex_count(0x3FFFFFFF),
                             ["not a valid FBX file", "more memory"]),
        "fbx_index_past_vertices": ("index_high.fbx", ASCII_FBX.replace("0,1,2,-4", "0,1,2,-9"),
                                    ["a polygon index outside the vertices"]),
        # ufbx reads OBJ too: a file named .fbx is read as FBX only (the extension decides)
        "fbx_holding_obj_text": ("obj_high.fbx", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
                                 ["not a valid FBX file"]),
        "fbx_ascii_without_meshes": ("empty_high.fbx", "; FBX 7.4.0 project file\n",
                                     ["not a valid FBX file", "truncated file"]),
        # 2 GiB: refused before reading, by the memory it would take (8 bytes a byte)
        "fbx_huge_sparse": ("sparse_high.fbx", high_fbx[:27], ["needs about 16.0 GiB"]),
        # 256 MiB of zeros after the signature: read by ufbx, in bounded time and memory
        "fbx_sparse_256m": ("zeros_high.fbx", high_fbx[:27], ["no triangles"]),
        "usdc_truncated": ("cut_high.usdc", usdc[:2000],
                           ["not a valid USD file", "truncated"]),
        "usdc_wrong_signature": ("zip_high.usdc", b"PK\x03\x04" + os.urandom(2000),
                                 ["not a USDC file"]),
        "usdc_huge_sparse": ("sparse_high.usdc", b"", ["not a USDC file"]),
        "usda_syntax": ("syntax_high.usda", "#usda 1.0\ndef Mesh \"m\" {\n  point3f[] p = [(\n",
                        ["not a valid USD file"]),
        "usda_missing_reference": (
            "missing_high.usda", MESH_USDA.format(head="(\n subLayers = [@gone.usda@]\n)",
                                                  counts="3", indices="0, 1, 2"),
            ["'gone.usda'", "does not exist"]),
        "usda_absolute_reference": (
            "abs_high.usda", MESH_USDA.format(head="(\n subLayers = [@/etc/passwd@]\n)",
                                              counts="3", indices="0, 1, 2"),
            ["'/etc/passwd'", "outside its folder"]),
        "usda_parent_reference": (
            "up_high.usda", "#usda 1.0\ndef Xform \"x\" (\n references = @../outside.usda@\n)"
            "\n{\n}\n", ["'../outside.usda'", "outside its folder"]),
        "usda_absurd_counts": ("counts_high.usda", MESH_USDA.format(
            head="", counts="1000000000", indices="0, 1, 2"), ["sum to 1000000000"]),
        "usda_index_past_points": ("index_high.usda", MESH_USDA.format(
            head="", counts="3", indices="0, 1, 7"), ["indices outside its 3 points"]),
    }


@pytest.mark.parametrize("name", [
    "fbx_truncated", "fbx_wrong_signature", "fbx_absurd_count",
    "fbx_index_past_vertices", "fbx_holding_obj_text", "fbx_ascii_without_meshes",
    "fbx_huge_sparse", "fbx_sparse_256m", "usdc_truncated",
    "usdc_wrong_signature", "usdc_huge_sparse", "usda_syntax",
    "usda_missing_reference", "usda_absolute_reference", "usda_parent_reference",
    "usda_absurd_counts", "usda_index_past_points"])
def test_bad_scene_file(tmp_path, name):
    folder = tmp_path / "asset"
    folder.mkdir()
    file_name, contents, needles = _cases(folder)[name]
    path = folder / file_name
    path.write_bytes(contents.encode() if isinstance(contents, str) else contents)
    if "sparse" in name:  # all but the first bytes unwritten
        os.truncate(path, 256 * 2**20 if name.endswith("256m") else 2 * 2**30)
    out = tmp_path / "out"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))

    start = time.perf_counter()
    proc = subprocess.run([*BAKECLI, "bake", str(LOW), str(path), "-o", str(out),
                           "--size", "64"], capture_output=True, text=True, timeout=120,
                          preexec_fn=limit, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    seconds = time.perf_counter() - start
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("bakecli: error: "), proc.stderr
    assert str(path) in lines[0] and "high-poly" in lines[0], lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert not out.exists() or not any(out.iterdir())
    assert seconds < 60, seconds
