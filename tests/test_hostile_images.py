"""Hostile images through the image readers (check, info, convert, height2normal, preview,
displace): a decompression bomb, maps full of NaN and inf, heat maps, maps of different
sizes, and a fuzz run of truncated, bit-flipped and header-inflated PNG and EXR files.

Every command that could decode a bomb runs in a child process under an address-space
limit (RLIMIT_AS, `LIMIT`), so that a regression fails the test and not the machine
(uncapped, a 16384 x 16384 bomb took a 24 GB machine into the kernel's OOM killer); its
peak RSS is the child's ru_maxrss (os.wait4).
"""

from __future__ import annotations

import json
import os
import random
import resource
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections import Counter
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from clitools import run_main

from bakecli.mapfile import write_map

BAKECLI = str(Path(sys.executable).with_name("bakecli"))
SCHEMAS = Path(__file__).resolve().parents[1] / "bakecli" / "schemas"
#: Address space of a child (3 GiB): a bakecli process maps ~0.4 GiB before it reads.
LIMIT = 3 * 2**30
#: The most a refused bomb may take: peak RSS and seconds, the child's start included.
MAX_RSS = 2**30
MAX_SECONDS = 5.0

LOW_OBJ = """v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
vn 0 0 1
vn 0 0 1
vn 0 0 1
f 1/1/1 2/2/2 3/3/3
f 1/1/1 3/3/3 4/4/4
"""


# ----------------------------------------------------------------------------- helpers


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I",
                                                                    zlib.crc32(kind + data))


def png_bomb(width: int = 16384, height: int = 16384) -> bytes:
    """A valid PNG of `width` x `height` RGB8 zero pixels, deflated to ~0.8 MB at 16384.

    Built in ~0.1 s: one band of zero rows is deflated once and ended by a full flush
    (which resets the compressor, so the band's bytes are the same every time), repeated,
    and closed with the zlib stream's Adler-32 of all-zero data (a = 1, b = length)."""
    row = 1 + 3 * width
    band = 64
    assert height % band == 0
    z = zlib.compressobj(9)
    first = z.compress(bytes(row * band)) + z.flush(zlib.Z_FULL_FLUSH)
    again = z.compress(bytes(row * band)) + z.flush(zlib.Z_FULL_FLUSH)
    assert first[2:] == again  # the zlib header, then the same deflate blocks
    end = z.flush(zlib.Z_FINISH)[:-4]
    n = row * height
    idat = first + again * (height // band - 1) + end + struct.pack(">I",
                                                                    (n % 65521) << 16 | 1)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat)
            + _chunk(b"IEND", b""))


def limited(as_bytes: int = LIMIT):
    """preexec_fn: the child may map at most `as_bytes` of address space (ulimit -v)."""
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (as_bytes, as_bytes))
    return apply


def run_limited(*args, timeout: float = 60, as_bytes: int = LIMIT, cmd=None
                ) -> tuple[int, str, str, float, int]:
    """``bakecli ARGS`` (or `cmd`) in a child under RLIMIT_AS: (exit code, stdout,
    stderr, seconds, peak RSS in bytes: the child's ru_maxrss from os.wait4). A child
    still running after `timeout` seconds is killed and fails the test."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        proc = subprocess.Popen(cmd or [BAKECLI, *map(str, args)], stdout=out, stderr=err,
                                preexec_fn=limited(as_bytes))
        timer = threading.Timer(timeout, proc.kill)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        seconds = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        assert seconds < timeout, f"killed after {timeout} s: {args or cmd}"
        out.seek(0)
        err.seek(0)
        return (proc.returncode, out.read().decode("utf-8", "replace"),
                err.read().decode("utf-8", "replace"), seconds, usage.ru_maxrss * 1024)


def report(text: str) -> None:
    """A measured figure, on the test's stderr (shown with -s)."""
    sys.stderr.write(text + "\n")


def assert_one_line(err: str, *names) -> str:
    """`err` is one ``bakecli: `` line, naming each of `names`, with no traceback."""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("bakecli: ") and "Traceback" not in err, err
    for name in names:
        assert str(name) in lines[0], (name, err)
    return lines[0]


def strict_json(text: str):
    """`text` parsed as JSON, refusing NaN / Infinity tokens (not JSON)."""
    def refuse(token):
        raise ValueError(f"{token} is not JSON")
    return json.loads(text, parse_constant=refuse)


def schema(name: str) -> dict:
    return json.loads((SCHEMAS / f"{name}.json").read_text())


def normals(n: int, seed: int = 0) -> np.ndarray:
    v = np.random.default_rng(seed).normal(size=(n, n, 3)).astype(np.float32)
    v[..., 2] = np.abs(v[..., 2]) + 1.0
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def heights(n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n, dtype=np.float32)
    return (0.01 + 0.02 * u[None, :] * u[:, None]).astype(np.float32)


def write_normal(path: Path, values: np.ndarray, fmt: str = "exr", bits: int = 32) -> Path:
    return write_map(path, "normal-tangent", values, fmt=fmt, bit_depth=bits,
                     settings_json="{}")


def write_height(path: Path, values: np.ndarray, fmt: str = "exr", bits: int = 32) -> Path:
    rng = (0.0, 0.05) if fmt == "png" else None
    return write_map(path, "height", values, fmt=fmt, bit_depth=bits, settings_json="{}",
                     height_range=rng)


@pytest.fixture
def low(tmp_path: Path) -> Path:
    path = tmp_path / "low.obj"
    path.write_text(LOW_OBJ)
    return path


# -------------------------------------------------------------------- 1. the bomb


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bomb") / "bomb.png"
    path.write_bytes(png_bomb())
    assert path.stat().st_size < 1_000_000
    return path


BOMB_COMMANDS = {
    "check": lambda b, low, out: ["check", b, b],
    "check-json": lambda b, low, out: ["check", b, b, "--json"],
    "height2normal": lambda b, low, out: ["height2normal", b, "-o", out / "n.png"],
    "convert": lambda b, low, out: ["convert", b, low, "-o", out / "c.exr", "--to", "object"],
    "preview": lambda b, low, out: ["preview", low, "--normal-map", b, "-o", out / "p.png"],
    "displace": lambda b, low, out: ["displace", low, b, "-o", out / "d.obj"],
}


@pytest.mark.parametrize("name", sorted(BOMB_COMMANDS))
def test_a_bomb_is_refused_from_its_header(bomb, low, tmp_path, name):
    # a 0.8 MB PNG that decodes to 805 MB of uint8, 3.2 GB of float32 normals: refused
    # before a pixel is decoded, one line naming the file, exit 2, in bounded memory
    out = tmp_path / "out"
    out.mkdir()
    args = BOMB_COMMANDS[name](bomb, low, out)
    code, stdout, err, seconds, rss = run_limited(*args, timeout=60)
    report(f"{name}: exit {code}, {seconds:.2f} s, peak RSS {rss / 2**20:.0f} MiB")
    assert code == 2, (code, err)
    line = assert_one_line(err, bomb)
    assert "16384x16384" in line and "GiB" in line
    assert "--size" not in line and "out of memory" not in line
    assert rss < MAX_RSS and seconds < MAX_SECONDS
    assert list(out.iterdir()) == []  # nothing written, not even a temp file
    if name == "check-json":
        doc = strict_json(stdout)
        assert doc["ok"] is False and doc["exit_code"] == 2
        jsonschema.validate(doc, schema("check"))


@pytest.mark.parametrize("as_json", [False, True])
def test_info_shows_a_bombs_header_without_decoding_it(bomb, as_json):
    args = ["info", bomb] + (["--json"] if as_json else [])
    code, stdout, err, seconds, rss = run_limited(*args, timeout=60)
    report(f"info{' --json' if as_json else ''}: exit {code}, {seconds:.2f} s, peak RSS "
          f"{rss / 2**20:.0f} MiB")
    assert code == 0, err
    assert rss < MAX_RSS and seconds < MAX_SECONDS
    line = assert_one_line(err, bomb)
    assert "values were not read" in line and "--size" not in line
    if as_json:
        doc = strict_json(stdout)
        jsonschema.validate(doc, schema("info"))
        assert doc["size"] == [16384, 16384] and doc["channels"] == ["R", "G", "B"]
        assert doc["dtype"] == "uint8" and doc["ranges"] == {}
        assert "GiB" in doc["values_not_read"] and "kind" not in doc
    else:
        assert stdout.startswith(f"{bomb}: 16384x16384 png, 3 channels (R,G,B), uint8")
        assert "values not read: a 16384x16384 image" in stdout


def test_a_map_that_fits_is_read_under_the_same_limit(tmp_path):
    # the estimate is not so cautious that it refuses what fits: a 1024 check, info and
    # height2normal under the bombs' address-space limit
    a = write_normal(tmp_path / "a.exr", normals(1024))
    h = write_height(tmp_path / "h.png", heights(1024), "png", 16)
    for args in (["check", a, a], ["info", a], ["height2normal", h, "-o", tmp_path / "n.png"]):
        code, _, err, seconds, rss = run_limited(*args)
        report(f"{args[0]} 1024: exit {code}, {seconds:.2f} s, peak RSS {rss / 2**20:.0f} MiB")
        assert code == 0, err


# --------------------------------------------------------- 2. NaN and inf are findings


def test_check_fails_a_normal_map_with_nan_texels(tmp_path, capsys):
    ref = normals(64)
    bad = ref.copy()
    bad[10:50, 10:50] = np.nan  # 1,600 texels
    a = write_normal(tmp_path / "bad.exr", bad)
    b = write_normal(tmp_path / "ref.exr", ref)
    code, out, err = run_main(["check", a, b], capsys)
    assert code == 1, (out, err)
    assert "NaN or inf texels: baked 1,600, reference 0 (1,600 compared)" in out
    assert "FAILED" in out and "nan" not in out.replace("NaN", "")
    assert_one_line(err, a, "1,600 compared texels are NaN or infinite")
    code, out, _ = run_main(["check", a, b, "--json"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("check"))
    assert code == 1 and doc["ok"] is False
    assert doc["nonfinite"] == {"baked": 1600, "reference": 0, "compared": 1600}
    assert doc["texels"] == 64 * 64 and doc["mean"] == pytest.approx(0, abs=1e-3)
    # the reversed order: the reference's NaN fail it too
    code, out, _ = run_main(["check", b, a, "--json"], capsys)
    assert code == 1 and strict_json(out)["nonfinite"]["reference"] == 1600


def test_check_fails_an_all_nan_height_map_with_valid_json(tmp_path, capsys):
    a = write_height(tmp_path / "nan.exr", np.full((32, 32), np.nan, np.float32))
    b = write_height(tmp_path / "ref.exr", heights(32))
    code, out, err = run_main(["check", a, b, "--json"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("check"))
    assert code == 1 and doc["ok"] is False
    assert doc["mean"] is None and doc["p99"] is None and doc["max"] is None
    assert doc["nonfinite"] == {"baked": 1024, "reference": 0, "compared": 1024}
    code, out, err = run_main(["check", a, b], capsys)
    assert code == 1 and "no compared texel is finite in both maps" in out
    # both all NaN: no finite reference span either; still a failure, still JSON
    code, out, _ = run_main(["check", a, a, "--json"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("check"))
    assert code == 1 and doc["nonfinite"]["compared"] == 1024


def test_check_fails_inf_heights(tmp_path, capsys):
    ref = heights(32)
    bad = ref.copy()
    bad[0, :8] = np.inf
    bad[1, :4] = -np.inf
    a = write_height(tmp_path / "inf.exr", bad)
    b = write_height(tmp_path / "ref.exr", ref)
    code, out, _ = run_main(["check", a, b, "--json", "--max-height-err", "1"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("check"))
    assert code == 1 and doc["nonfinite"] == {"baked": 12, "reference": 0, "compared": 12}
    assert doc["max"] == pytest.approx(0) and doc["failed"][0].startswith("12 compared")
    # an infinite limit is null in the document, not Infinity
    code, out, _ = run_main(["check", b, b, "--json", "--max-height-err", "inf"], capsys)
    doc = strict_json(out)
    assert code == 0 and doc["limits"] == {"p99": None}


def test_info_counts_nonfinite_values(tmp_path, capsys):
    ref = normals(64)
    bad = ref.copy()
    bad[10:50, 10:50] = np.nan
    bad[0, 0, 2] = np.inf
    a = write_normal(tmp_path / "bad.exr", bad)
    code, out, err = run_main(["info", a, "--json"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("info"))
    assert code == 0 and doc["nonfinite"] == {"texels": 1601, "nan": 4800, "inf": 1}
    assert all(None not in r for r in doc["ranges"].values())
    code, out, _ = run_main(["info", a], capsys)
    assert code == 0 and "non-finite: 1,601 texels (4,800 NaN, 1 inf values)" in out
    h = write_height(tmp_path / "nan.exr", np.full((8, 8), np.nan, np.float32))
    code, out, _ = run_main(["info", h, "--json"], capsys)
    doc = strict_json(out)
    jsonschema.validate(doc, schema("info"))
    assert doc["ranges"] == {"Y": [None, None]}
    assert doc["decoded_ranges"] == {"height": [None, None]}
    assert doc["nonfinite"] == {"texels": 64, "nan": 64, "inf": 0}
    code, out, _ = run_main(["info", h], capsys)
    assert "Y: stored values no finite value" in out
    # a clean map: no nonfinite key, the output as before
    code, out, _ = run_main(["info", write_normal(tmp_path / "ok.exr", ref), "--json"], capsys)
    assert "nonfinite" not in strict_json(out)


# ------------------------------------------------------------------ 3. heat map types


@pytest.mark.parametrize("ext", ["png", "exr"])
def test_heatmap_in_png_and_exr(tmp_path, capsys, ext):
    from bakecli.imagefile import read_image

    ref = normals(32)
    bad = ref.copy()
    bad[0:4, 0:4] = np.nan
    a = write_normal(tmp_path / "a.exr", bad)
    b = write_normal(tmp_path / "b.exr", ref)
    heat = tmp_path / f"heat.{ext}"
    code, out, err = run_main(["check", a, b, "--heatmap", heat], capsys)
    assert code == 1 and f"heat map: {heat}" in out, err  # 1: the NaN texels, not the file
    pixels, meta, is_float = read_image(heat)
    assert is_float == (ext == "exr") and pixels.shape == (32, 32, 3)
    top = 1.0 if is_float else 255
    assert (pixels[0:4, 0:4] == np.array([1.0, 0.0, 1.0]) * top).all()  # magenta: NaN
    assert meta["bakecli:map"] == "heatmap"
    heat2 = tmp_path / f"same.{ext}"
    code, _, err = run_main(["check", b, b, "--heatmap", heat2], capsys)
    assert code == 0 and heat2.exists(), err


def test_heatmap_of_another_type_is_a_usage_error(tmp_path, capsys):
    a = write_normal(tmp_path / "a.exr", normals(8))
    heat = tmp_path / "heat.jpg"
    code, out, err = run_main(["check", a, a, "--heatmap", heat], capsys)
    assert code == 2 and out == ""
    assert_one_line(err, heat, "png, exr, tif, tiff")
    assert not heat.exists()


# ------------------------------------------------------------ 4. preview, one size


def test_preview_refuses_maps_of_different_sizes(tmp_path, low, capsys):
    n = write_normal(tmp_path / "n.exr", normals(256))
    h = write_height(tmp_path / "h.exr", heights(128))
    out = tmp_path / "p.png"
    code, stdout, err = run_main(["preview", low, "--normal-map", n, "--height-map", h,
                                  "-o", out], capsys)
    assert code == 2 and not out.exists()
    assert_one_line(err, h, n, "128x128", "256x256")


# ------------------------------------------------------------------------ 5. fuzz

SEED = 27


def _png_chunks(data: bytes) -> list[tuple[int, bytes]]:
    """(offset, type) of each chunk of the PNG `data`."""
    found, pos = [], 8
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        found.append((pos, kind))
        pos += 12 + length
    return found


def inflate_png(data: bytes, width: int, height: int) -> bytes:
    """`data` with its IHDR declaring `width` x `height` (CRC made right)."""
    pos = _png_chunks(data)[0][0]  # length, "IHDR", width, height, 5 bytes, CRC
    body = struct.pack(">II", width, height) + data[pos + 16:pos + 21]
    return data[:pos] + _chunk(b"IHDR", body) + data[pos + 25:]


def inflate_exr(data: bytes, xmax: int, ymax: int) -> bytes:
    """`data` with its dataWindow (and displayWindow) box2i declaring xmax, ymax."""
    out = bytearray(data)
    for name in (b"dataWindow\0box2i\0", b"displayWindow\0box2i\0"):
        at = data.find(name)
        if at >= 0:
            box = at + len(name) + 4  # the attribute's size, then xmin ymin xmax ymax
            out[box + 8:box + 16] = struct.pack("<ii", xmax, ymax)
    return bytes(out)


def mutants(name: str, data: bytes, rng: random.Random) -> list[tuple[str, bytes]]:
    """Truncated, bit-flipped and header-inflated variants of the image `data`."""
    found = []
    for i in range(10):
        cut = rng.randrange(1, len(data))
        found.append((f"{name}-cut{i}", data[:cut]))
    for i in range(30):
        flipped = bytearray(data)
        for _ in range(rng.choice([1, 2, 8])):
            # most flips land in the header, where a reader's decisions are made
            at = rng.randrange(min(len(data), 400)) if rng.random() < 0.7 else \
                rng.randrange(len(data))
            flipped[at] ^= 1 << rng.randrange(8)
        found.append((f"{name}-flip{i}", bytes(flipped)))
    if name.endswith("png"):  # IHDR fields changed with the CRC made right: libpng's turn
        pos = _png_chunks(data)[0][0]
        for i in range(10):
            body = bytearray(data[pos + 8:pos + 21])
            body[rng.randrange(13)] = rng.randrange(256)
            found.append((f"{name}-ihdr{i}", data[:pos] + _chunk(b"IHDR", bytes(body))
                          + data[pos + 25:]))
    sizes = [(16384, 16384), (1 << 20, 1 << 20), (65536, 1), (2**31 - 1, 2**31 - 1),
             (100000, 100000), (8192, 8192)]
    for i, (w, h) in enumerate(sizes):
        if name.endswith("png"):
            found.append((f"{name}-big{i}", inflate_png(data, w, h)))
        else:
            found.append((f"{name}-big{i}", inflate_exr(data, w - 1, h - 1)))
    return found


def test_fuzz_image_readers(tmp_path):
    # small real maps, each mutated 45 ways (55 for a PNG), each mutant through info and check (and
    # height2normal for the height maps), in one child process under the address-space
    # limit: no exit but 0/1/2, no traceback, no stderr line without the prefix, bounded
    # time and memory
    rng = random.Random(SEED)
    base = tmp_path / "base"
    base.mkdir()
    n = normals(24, seed=1)
    originals = {
        "n32.exr": write_normal(base / "n32.exr", n),
        "n16.exr": write_map(base / "n16.exr", "normal-tangent", n, fmt="exr", bit_depth=16,
                             settings_json="{}", compression="piz"),
        "n8.png": write_normal(base / "n8.png", n, "png", 8),
        "n16.png": write_normal(base / "n16.png", n, "png", 16),
        "h32.exr": write_height(base / "h32.exr", heights(24)),
        "h16.png": write_height(base / "h16.png", heights(24), "png", 16),
        "h8.png": write_height(base / "h8.png", heights(24), "png", 8),
    }
    files = tmp_path / "fuzz"
    files.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    cases = []
    for name, path in originals.items():
        for label, data in mutants(name, path.read_bytes(), rng):
            f = files / f"{label}.{name.rsplit('.', 1)[1]}"
            f.write_bytes(data)
            cases.append(["info", str(f)])
            cases.append(["check", str(f), str(path), "--json"])
            if name.startswith("h") and rng.random() < 0.5:
                cases.append(["height2normal", str(f), "-o", str(out / f"{label}.png")])
    cases_path, results_path = tmp_path / "cases.json", tmp_path / "results.json"
    cases_path.write_text(json.dumps(cases))
    script = str(Path(__file__).with_name("batchrun.py"))
    code, _, err, seconds, rss = run_limited(
        cmd=[sys.executable, script, str(cases_path), str(results_path)], timeout=240)
    assert code == 0, err[-3000:]
    results = json.loads(results_path.read_text())
    assert len(results) == len(cases)
    exits = Counter(r["code"] for r in results)
    slowest = max(results, key=lambda r: r["seconds"])
    report(f"fuzz: {len(cases)} runs over {sum(1 for _ in files.iterdir())} files; "
          f"exits {dict(sorted(exits.items()))}; {seconds:.1f} s, slowest "
          f"{slowest['seconds']:.2f} s ({' '.join(slowest['args'][:2])}), peak RSS "
          f"{rss / 2**20:.0f} MiB")
    problems = []
    for r in results:
        lines = r["stderr"].splitlines()
        bad = [line for line in lines if not line.startswith("bakecli: ")]
        if r["code"] not in (0, 1, 2) or bad or "Traceback" in r["stderr"] \
                or "internal error" in r["stderr"]:
            problems.append((r["args"], r["code"], r["stderr"][:300]))
        if r["args"][0] == "check" and r["stdout"]:
            strict_json(r["stdout"])
    assert not problems, problems[:10]
    # a header that declares a huge image is refused from the header: check exits 2, info
    # describes the header (or refuses it), neither decodes it
    big = [r for r in results if "-big" in r["args"][1] and r["args"][0] != "height2normal"]
    assert len(big) == 2 * 6 * len(originals)
    for r in big:
        if r["args"][0] == "check" or r["code"] != 0:
            assert r["code"] == 2, r
        else:
            assert "values were not read" in r["stderr"], r
    refused_by_size = sum("GiB of memory to read" in r["stderr"] for r in big)
    report(f"fuzz: {len(big)} runs of header-inflated files, {refused_by_size} refused by "
           "the memory estimate, the others by the readers' own header checks")
    assert refused_by_size >= 4 * 5  # the PNGs' 16384 to 2^31 - 1 at least
    assert slowest["seconds"] < 5 and rss < MAX_RSS
    assert exits[2] > 0 and exits[0] > 0  # the mutants were read and refused, both
    # nothing half-written: every height2normal output is a whole map or absent
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
