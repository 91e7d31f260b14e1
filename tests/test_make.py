"""sample_assets/Makefile with make -j2: bakes every pair, then rebuilds only what a
touched input affects (through the --depfile rules it includes)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from analytic import heightfield_pair

from bakecli.mesh.meshio import write_mesh

MAKEFILE = Path(__file__).resolve().parents[1] / "sample_assets" / "Makefile"
MAPS = ("normal_tangent", "height")


def make(folder: Path, *args: str) -> subprocess.CompletedProcess:
    bakecli = Path(sys.executable).with_name("bakecli")
    cmd = ["make", "-f", str(MAKEFILE), f"BAKECLI={bakecli}", "SRC=src", "OUT=out", "SIZE=16",
           "SAMPLES=1", "MAPS=normal-tangent,height", "CONFIG=bake.toml", *args]
    return subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=300)


def mtimes(folder: Path, name: str) -> list[int]:
    return [(folder / "out" / f"{name}_low_{m}.exr").stat().st_mtime_ns for m in MAPS]


def bump(path: Path) -> None:
    """Make `path` newer than anything built so far (no sleeping on coarse clocks)."""
    t = path.stat().st_mtime + 100
    os.utime(path, (t, t))


def test_make_rebuilds_only_what_changed(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    low, high, _, _ = heightfield_pair(n=21)
    for name in ("a", "b"):
        write_mesh(low, src / f"{name}_low.obj")
        write_mesh(high, src / f"{name}_high.ply")
    (tmp_path / "bake.toml").write_text("padding = 2\n")

    first = make(tmp_path, "-j2")
    assert first.returncode == 0, first.stderr
    assert first.stdout.count(" bake ") == 2
    a0, b0 = mtimes(tmp_path, "a"), mtimes(tmp_path, "b")
    depfile = (tmp_path / "out" / "b.d").read_text()
    assert depfile.startswith("out/b_low_normal_tangent.exr out/b_low_height.exr: ")
    assert "bake.toml" in depfile.splitlines()[0]
    assert make(tmp_path, "-q").returncode == 0  # everything up to date

    bump(src / "b_high.ply")
    dry = make(tmp_path, "-n")
    assert "b_low.obj" in dry.stdout and "a_low.obj" not in dry.stdout
    again = make(tmp_path, "-j2")
    assert again.returncode == 0, again.stderr
    assert mtimes(tmp_path, "a") == a0
    assert all(new > old for new, old in zip(mtimes(tmp_path, "b"), b0, strict=True))

    # the config is no prerequisite of the pattern rule: only the included .d files know
    # that every map was made from it
    bump(tmp_path / "bake.toml")
    dry = make(tmp_path, "-n")
    assert "a_low.obj" in dry.stdout and "b_low.obj" in dry.stdout


def test_a_udim_pair_bakes_every_tile_and_rebuilds_alone(tmp_path):
    """A pair in UDIM_PAIRS is baked with --udim: its targets are every tile's maps
    (TILES_<name>), its depfile names them, and touching it rebuilds it alone."""
    import numpy as np

    from bakecli.mesh.meshio import MeshArrays

    src = tmp_path / "src"
    src.mkdir()
    low, high, _, _ = heightfield_pair(n=21)
    write_mesh(low, src / "a_low.obj")
    write_mesh(high, src / "a_high.ply")
    # the same quad, its two triangles in tiles 1001 and 1002 (split along the diagonal)
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    uv = pos[:, :2] + np.array([[0, 0]] * 3 + [[1, 0]] * 3)
    tiled = MeshArrays(pos, np.arange(6).reshape(2, 3), np.tile([0.0, 0, 1], (6, 1)), uv)
    write_mesh(tiled, src / "u_low.obj")
    write_mesh(high, src / "u_high.ply")
    (tmp_path / "bake.toml").write_text("padding = 2\n")
    tiles = ("UDIM_PAIRS=u", "TILES_u=1001 1002")

    first = make(tmp_path, "-j2", *tiles)
    assert first.returncode == 0, first.stderr
    assert first.stdout.count(" --udim ") == 1 and first.stdout.count(" bake ") == 2
    maps = [tmp_path / "out" / f"u_low_{m}.{t}.exr" for t in (1001, 1002) for m in MAPS]
    assert all(p.is_file() for p in maps)
    targets = (tmp_path / "out" / "u.d").read_text().split(":", 1)[0].split()
    assert sorted(targets) == sorted(f"out/{p.name}" for p in maps)
    assert make(tmp_path, "-q", *tiles).returncode == 0
    bump(src / "u_high.ply")
    dry = make(tmp_path, "-n", *tiles)
    assert "u_low.obj" in dry.stdout and "a_low.obj" not in dry.stdout
