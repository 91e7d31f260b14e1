"""A streaming bake (keep_maps=False, what the CLI and batch do) writes the same bytes as
a bake that keeps its maps whole and writes them at the end, in bounded memory, and
leaves nothing behind when it fails halfway."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from analytic import bumpy_sphere_pair
from clitools import run_main

from bakecli import BakeSettings, bake, mapstream, plan
from bakecli.atomic import TEMP_GLOB
from bakecli.errors import BakeFailed
from bakecli.imagefile import stream_image, write_image
from bakecli.mesh.meshio import MeshArrays, write_mesh


def file_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def pair():
    low, high, _, _ = bumpy_sphere_pair(low_subdiv=1, high_subdiv=4)
    return low, high


@pytest.fixture
def small_bands(monkeypatch):
    """Bands of 24 rows (not a multiple of EXR's 16- or 32-row blocks) and tiles of 5
    rows: many bands, each padded with a halo that crosses tiles and bands."""
    monkeypatch.setattr(mapstream, "BAND_ROWS", 24)
    monkeypatch.setattr(plan, "TILE_SAMPLES", 5 * 96 * 4)


CASES = [
    dict(size=(96, 80), samples=4, format="exr"),
    dict(size=(96, 80), samples=1, format="exr", bit_depth=16, exr_compression="piz",
         y_down=True, padding=30),
    dict(size=(96, 80), samples=9, format="png", bit_depth=8, height_range=(-0.05, 0.05)),
    dict(size=(96, 80), samples=4, format="png", bit_depth=16),  # height kept whole
    dict(size=(96, 80), samples=4, format="exr", normal_encoding="raw", padding=0,
         exr_compression="none", maps=("normal-object", "height")),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(
    f"{v}" for k, v in c.items() if k != "size"))
def test_streamed_files_equal_the_whole_maps_written(pair, tmp_path, small_bands, case):
    low, high = pair
    settings = BakeSettings(**case)
    whole = bake(low, high, settings, out_dir=tmp_path / "whole", threads=2)
    streamed = bake(low, high, settings, out_dir=tmp_path / "streamed", threads=2,
                    keep_maps=False)
    a, b = file_bytes(tmp_path / "whole"), file_bytes(tmp_path / "streamed")
    assert len(a) == len(settings.maps) + 1  # the maps and the unwrapped low-poly
    assert a == b
    assert [Path(f).name for f in streamed.files] == [Path(f).name for f in whole.files]
    # the streamed maps are not kept; a PNG height map (range known at the end) is
    kept = {"height"} if settings.format == "png" and settings.height_range is None and (
        "height" in settings.maps) else set()
    assert set(streamed.maps) == kept
    assert set(whole.maps) == set(settings.maps)
    assert np.array_equal(whole.hit, streamed.hit)


def test_cli_streams_the_same_bytes_as_the_library(pair, tmp_path, capsys):
    low, high = pair
    src = tmp_path / "src"
    src.mkdir()
    low_path = write_mesh(low, src / "ball_low.obj")  # no UVs: both unwrap it
    high_path = write_mesh(high, src / "ball_high.ply")
    code, _, err = run_main(["-q", "bake", low_path, high_path, "-o", tmp_path / "cli",
                             "--size", "128", "--padding", "9"], capsys)
    assert code == 0, err
    bake(low_path, [high_path], BakeSettings(size=128, padding=9),
         out_dir=tmp_path / "lib")
    assert file_bytes(tmp_path / "cli") == file_bytes(tmp_path / "lib")


def test_a_failed_streaming_bake_leaves_the_earlier_maps(pair, tmp_path):
    low, high = pair
    out = tmp_path / "out"
    settings = BakeSettings(size=64, samples=1)
    bake(low, high, settings, out_dir=out, keep_maps=False)
    before = file_bytes(out)
    # the high-poly far away: every ray misses, and the bake fails after its tiles,
    # when every band of its maps has gone to a temp file
    far = MeshArrays(high.positions + 100.0, high.faces)
    with pytest.raises(BakeFailed, match="missed"):
        bake(low, far, settings, out_dir=out, keep_maps=False)
    assert file_bytes(out) == before
    assert not list(out.glob(TEMP_GLOB))


def test_a_stream_left_short_writes_no_file(tmp_path):
    dest = tmp_path / "short.exr"
    with pytest.raises(BakeFailed, match="3 of 4 rows"):
        with stream_image(dest, (4, 5, 3), np.float32) as stream:
            stream.write(np.zeros((3, 5, 3), np.float32))
    assert not list(tmp_path.iterdir())


def test_a_stream_in_bands_equals_the_whole_image(tmp_path):
    pix = np.random.default_rng(3).random((70, 33, 3)).astype(np.float32)
    write_image(tmp_path / "whole.exr", pix, {"bakecli:map": "x"})
    with stream_image(tmp_path / "bands.exr", pix.shape, pix.dtype,
                      {"bakecli:map": "x"}) as stream:
        for r in range(0, 70, 13):
            stream.write(pix[r: r + 13])
    assert (tmp_path / "whole.exr").read_bytes() == (tmp_path / "bands.exr").read_bytes()


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * mapstream.mmap.PAGESIZE


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="needs Linux /proc")
def test_released_rows_give_their_memory_back():
    store = mapstream.RowStore((1024, 1024, 3))  # 12 MiB, untouched: not resident
    base = _rss_bytes()
    store.array[:] = 1.0
    filled = _rss_bytes()
    assert filled - base > 10 * 2**20
    store.release(0, 1000)  # rows 1000.. stay
    assert _rss_bytes() - base < 2 * 2**20
    assert np.all(store.array[1000:] == 1.0) and np.all(store.array[:1000] == 0.0)
