"""The same inputs and settings give byte-identical files: across runs, thread counts,
tile sizes and processes (different hash seeds); no timestamps in the metadata."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from analytic import bumpy_sphere_pair, heightfield_pair

from bakecli import BakeSettings, bake, plan
from bakecli.imagefile import read_image
from bakecli.mesh.meshio import write_mesh

SIZE = 64


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def heightfield():
    low, high, _, _ = heightfield_pair(n=81)
    return low, high


@pytest.mark.parametrize("fmt,bits", [("exr", 32), ("exr", 16), ("png", 16), ("png", 8)])
def test_threads_and_tiles_do_not_change_the_files(heightfield, tmp_path, monkeypatch, fmt,
                                                   bits):
    low, high = heightfield
    settings = BakeSettings(size=SIZE, samples=4, format=fmt, bit_depth=bits)
    one_tile = bake(low, high, settings, out_dir=tmp_path / "a", threads=1)
    # 4 rows a tile: 16 tiles over 3 threads, finishing in any order
    monkeypatch.setattr(plan, "TILE_SAMPLES", SIZE * 4 * 4)
    tiled = bake(low, high, settings, out_dir=tmp_path / "b", threads=3)
    bake(low, high, settings, out_dir=tmp_path / "c", threads=3)
    a, b, c = (file_bytes(tmp_path / d) for d in "abc")
    assert sorted(a) == [f"mesh_{m}.{fmt}" for m in ("height", "normal_object",
                                                      "normal_tangent")]
    assert a == b == c
    assert one_tile.stats["rays"] == tiled.stats["rays"] == 4 * SIZE * SIZE
    for name in a:
        _, meta, _ = read_image(tmp_path / "a" / name)
        assert "DateTime" not in meta and "threads" not in meta["bakecli:settings"]


def test_unwrapped_low_poly_is_identical(tmp_path):
    low, high, _, _ = bumpy_sphere_pair(low_subdiv=1, high_subdiv=3)
    settings = BakeSettings(size=SIZE, samples=1, maps=("normal-tangent",))
    bake(low, high, settings, out_dir=tmp_path / "a", threads=1)
    low2, high2, _, _ = bumpy_sphere_pair(low_subdiv=1, high_subdiv=3)
    bake(low2, high2, settings, out_dir=tmp_path / "b", threads=2)
    a, b = file_bytes(tmp_path / "a"), file_bytes(tmp_path / "b")
    assert sorted(a) == ["mesh_normal_tangent.exr", "mesh_unwrapped.obj"]
    assert a == b
    assert b"\nvt " in a["mesh_unwrapped.obj"]  # the UVs the map belongs to


def test_cli_in_another_process_gives_the_same_bytes(heightfield, tmp_path, capsys):
    from bakecli.cli.main import main

    low, high = heightfield
    src = tmp_path / "src"
    src.mkdir()
    low_p, high_p = write_mesh(low, src / "quad_low.obj"), write_mesh(high, src / "q.ply")
    args = ["bake", str(low_p), str(high_p), "--size", "48x32", "--samples", "9",
            "--format", "png"]
    with pytest.raises(SystemExit) as exc:
        main(["-q", *args, "-o", str(tmp_path / "here"), "--threads", "1"])
    assert exc.value.code == 0
    exe = Path(sys.executable).with_name("bakecli")
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    proc = subprocess.run([str(exe), "-q", *args, "-o", str(tmp_path / "there"), "--threads",
                           "2"], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    here, there = file_bytes(tmp_path / "here"), file_bytes(tmp_path / "there")
    assert len(here) == 3 and here == there
