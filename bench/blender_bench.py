"""blender_bench.py: the Blender column of the bench (`bench.py --blender`, `make
bench-blender`).

Runs in bakecli's venv. Blender (PyPI bpy, Cycles) runs in its own venv, .venv-blender
(the Makefile's BLENDER_STAMP rule builds it), through bench/blender_bake.py. Both sides
bake the bench pair at 2048 x 2048 with 4 samples per texel, each as one whole process
timed from outside (wall seconds, CPU seconds = user + system, peak RSS, per process from
os.wait4):

- bakecli: `bakecli -q bake LOW HIGH -o DIR --size 2048 --samples 4 --maps
  normal-object,normal-tangent,height --format exr --json`: three maps, EXR float (its
  default zip compression), default ray reach (front and rear 2% of the low-poly's bbox
  diagonal), default padding (16 texels at 2048), all cores.
- Blender: blender_bake.py: two NORMAL bakes (object, tangent; Blender cannot bake
  height), selected to active, Cycles CPU with every thread, 4 samples, no denoising,
  cage_extrusion = bakecli's front, max_ray_distance = front + rear (the values bakecli
  reports in its --json), margin 16 by EXTEND (bakecli's padding rule), float images saved
  as EXR (Blender's Image.save: uncompressed).

Before the timed runs each side runs once untimed, as a user's second run would find it:
bakecli's kernel cache and both programs' files in the page cache. The timed runs
alternate (Blender, bakecli, Blender, ...), so both see the same machine load; the best
and every run are printed, with the load average before and after. Blender's maps are
checked to be real bakes: the right size, float, non-constant, unit normals where baked,
and close to bakecli's maps of the same space (angles printed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BPY_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
BLENDER_SCRIPT = HERE / "blender_bake.py"
#: The comparison's bake: texels per side and samples per texel (issue 17).
SIZE = 2048
SAMPLES = 4
#: bakecli's maps in this bake, and the two that Blender bakes too.
BAKECLI_MAPS = "normal-object,normal-tangent,height"
SHARED_MAPS = ("object", "tangent")


def timed_process(cmd: list[str], log: Path, env: dict | None = None) -> dict:
    """Run `cmd` to the end, stdout and stderr to `log`; its wall seconds, CPU seconds
    (user + system) and peak RSS (MiB), its own (os.wait4), not the other children's.
    Fails with the log's tail when the process does."""
    with log.open("wb") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = log.read_text(errors="replace")[-3000:]
        raise SystemExit(f"{cmd[0]} {cmd[1]} failed ({proc.returncode}); {log}:\n{tail}")
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024}


def _bakecli_run(low: Path, high: Path, out: Path) -> dict:
    """One whole bakecli process (the CLI); its times and its --json document."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [str(Path(sys.executable).with_name("bakecli")), "-q", "bake", str(low), str(high),
           "-o", str(out), "--size", str(SIZE), "--samples", str(SAMPLES),
           "--maps", BAKECLI_MAPS, "--format", "exr", "--json"]
    log = out / "bakecli.log"
    run = timed_process(cmd, log)
    # the JSON document is the log's last line (-q: nothing else on stdout, and the
    # warnings, if any, come before it)
    run["doc"] = json.loads(log.read_text().strip().splitlines()[-1])
    return run


def _blender_run(job: Path, out: Path) -> dict:
    """One whole Blender process (blender_bake.py); its times and its own stage clock."""
    run = timed_process([str(BPY_PYTHON), str(BLENDER_SCRIPT), str(job)], out / "blender.log")
    run["stages"] = json.loads((out / "blender_stages.json").read_text())
    return run


def _read_normals(path: Path) -> np.ndarray:
    """(H, W, 3) float32 unit-range vectors of an n*0.5+0.5 normal map EXR, decoded;
    asserts it is float RGB(A)."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    try:
        spec = image.spec()
        assert spec.format == oiio.FLOAT, f"{path}: {spec.format}, not float"
        assert spec.nchannels >= 3, f"{path}: {spec.nchannels} channels"
        pixels = image.read_image(format="float")
    finally:
        image.close()
    assert pixels.shape[:2] == (SIZE, SIZE), f"{path}: {pixels.shape[1]}x{pixels.shape[0]}"
    return pixels[..., :3] * 2.0 - 1.0


def check_blender_maps(blender_out: Path, bakecli_out: Path, low_stem: str) -> list[str]:
    """Asserts that Blender's two maps are real bakes, and lines describing them: each is
    SIZE x SIZE float, non-constant, its baked texels (|n| within 0.05 of 1) are most of
    the map, and the angle to bakecli's map of the same space over the texels baked in
    both is small (median under 2 degrees: the same geometry, baked by two programs)."""
    lines = []
    for space in SHARED_MAPS:
        theirs = _read_normals(blender_out / f"blender_normal_{space}.exr")
        ours = _read_normals(bakecli_out / f"{low_stem}_normal_{space}.exr")
        spread = theirs.reshape(-1, 3).std(axis=0)
        length = np.linalg.norm(theirs, axis=-1)
        baked = np.abs(length - 1.0) < 0.05
        assert baked.mean() > 0.5, f"Blender's {space} map: {baked.mean():.1%} unit normals"
        both = baked & (np.abs(np.linalg.norm(ours, axis=-1) - 1.0) < 0.05)
        cos = np.einsum("ij,ij->i", theirs[both], ours[both]) / (
            length[both] * np.linalg.norm(ours[both], axis=-1))
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        median, p99 = np.percentile(angle, [50, 99])
        if space == "object":  # a sphere's normals point every way: every channel varies
            assert spread.min() > 0.2, f"Blender's object map is near constant: {spread}"
        else:  # a tangent-space map's relief varies x and y about +z
            assert spread[:2].min() > 0.01, f"Blender's tangent map is flat: {spread}"
        assert median < 2.0, f"Blender's {space} map: median {median:.2f} deg from bakecli's"
        lines.append(f"  {space:>7}: {SIZE}x{SIZE} float, {baked.mean():6.1%} of texels unit "
                     f"normals, channel std {spread[0]:.3f}/{spread[1]:.3f}/{spread[2]:.3f}; "
                     f"angle to bakecli's map on {both.sum():,} texels: median "
                     f"{median:.3f} deg, 99th percentile {p99:.3f} deg")
    return lines


#: bakecli's --json timings in issue 17's order, with what each row is.
STAGE_ROWS = [
    ("load", "load (low OBJ, high binary PLY 1.3M triangles)"),
    ("unwrap", "unwrap"),
    ("frames", "frames"),
    ("bvh", "BVH build"),
    ("tiles_wall", "tiles (raster, rays, shading), wall"),
    ("raster", "  raster (CPU s / threads)"),
    ("rays", "  rays (CPU s / threads)"),
    ("raygen", "  raygen (CPU s / threads)"),
    ("shading", "  shading, making rays included (CPU s / threads)"),
    ("scatter", "  scatter (CPU s / threads)"),
    ("finish", "  finish (CPU s / threads)"),
    ("padding", "padding (streamed: during the tiles)"),
    ("stream_write", "write, streamed during the tiles"),
    ("write", "write, after the tiles"),
]
#: The stages that run one after the other: with the process start they sum to the wall.
SEQUENTIAL = ("load", "unwrap", "frames", "bvh", "tiles_wall", "write")


def stage_table(run: dict) -> list[str]:
    """bakecli's time by stage in `run` (its --json timings) as table lines, the process
    start and imports (whole-process wall minus bake()'s own seconds) first."""
    doc = run["doc"]
    tm = dict(doc["timings"])
    start = run["wall"] - doc["seconds"]
    lines = [f"  {'process start and imports (before bake())':<52} {start:7.2f}"]
    for key, label in STAGE_ROWS:
        if key in tm:
            lines.append(f"  {label:<52} {tm.pop(key):7.2f}")
    for key, value in tm.items():  # stages this table does not know yet
        lines.append(f"  {key:<52} {value:7.2f}")
    known = sum(doc["timings"].get(k, 0.0) for k in SEQUENTIAL)
    lines.append(f"  {'rest of bake() (checks, padding after the tiles, stats)':<52} "
                 f"{doc['seconds'] - known:7.2f}")
    lines.append(f"  {'whole process (wall)':<52} {run['wall']:7.2f}")
    return lines


def main(low: Path, high: Path, runs: int) -> int:
    """The Blender column: `runs` alternating timed runs of each side; prints the table."""
    import bakecli

    if not BPY_PYTHON.is_file():
        raise SystemExit(f"{BPY_PYTHON}: no bpy venv; `make bench-blender` builds it")
    runs = max(2, runs)
    work = HERE / "out" / "blender"
    ours, theirs = work / "bakecli", work / "blender"
    theirs.mkdir(parents=True, exist_ok=True)
    # untimed: warms bakecli's kernel cache and the page cache, and gives the ray reach
    # bakecli uses, which Blender then gets
    first = _bakecli_run(low, high, ours)
    front, rear = first["doc"]["front"], first["doc"]["rear"]
    padding = bakecli.BakeSettings(size=SIZE).padding_texels
    job = theirs / "job.json"
    job.write_text(json.dumps({"low": str(low), "high": str(high), "out": str(theirs),
                               "size": SIZE, "samples": SAMPLES, "front": front,
                               "rear": rear, "padding": padding}))
    timed_process([str(BPY_PYTHON), "-c", "import bpy"], theirs / "import.log")
    load0 = os.getloadavg()
    times: dict[str, list[dict]] = {"Blender": [], "bakecli": []}
    for _ in range(runs):
        times["Blender"].append(_blender_run(job, theirs))
        times["bakecli"].append(_bakecli_run(low, high, ours))
    load1 = os.getloadavg()
    bpy_version = subprocess.run([str(BPY_PYTHON), "-c", "import bpy; "
                                  "print(bpy.app.version_string)"], capture_output=True,
                                 text=True, check=True).stdout.strip().splitlines()[-1]
    threads = times["Blender"][0]["stages"]["threads"]
    print(f"Blender column: {SIZE}x{SIZE}, {SAMPLES} samples per texel, the bench pair "
          f"({high.name}, 1,310,720 triangles, onto {low.name}, 1,280 triangles); "
          f"whole processes, {runs} runs each, alternating; {os.cpu_count()} cores; load "
          f"average {load0[0]:.2f} before, {load1[0]:.2f} after (1-min; 5-min {load0[1]:.2f}"
          f" / {load1[1]:.2f})")
    print(f"  bakecli {bakecli.__version__}: `bakecli -q bake ... --size {SIZE} --samples "
          f"{SAMPLES} --maps {BAKECLI_MAPS} --format exr`: 3 maps, EXR float (zip), front "
          f"{front:.4f} / rear {rear:.4f} (its default 2% of the bbox diagonal each), "
          f"padding {padding}, all cores")
    print(f"  Blender {bpy_version} (bpy, Cycles): bench/blender_bake.py: NORMAL, OBJECT and "
          f"TANGENT (2 maps; no height bake in Blender), selected to active, CPU, {threads} "
          f"threads, {SAMPLES} samples, no denoising, cage_extrusion {front:.4f}, "
          f"max_ray_distance {front + rear:.4f}, margin {padding} EXTEND, float images saved "
          f"as EXR (uncompressed, Image.save)")
    print(f"  {'':8} {'wall best':>9} {'CPU best':>8} {'peak RSS':>8}   runs (wall/CPU s)")
    for name, rs in times.items():
        print(f"  {name:<8} {min(r['wall'] for r in rs):9.2f} {min(r['cpu'] for r in rs):8.2f} "
              f"{max(r['rss_mb'] for r in rs):5.0f} MiB   "
              + ", ".join(f"{r['wall']:.2f}/{r['cpu']:.2f}" for r in rs))
    b, o = times["Blender"], times["bakecli"]
    wall_ratio = min(r["wall"] for r in b) / min(r["wall"] for r in o)
    cpu_ratio = min(r["cpu"] for r in b) / min(r["cpu"] for r in o)
    print(f"  ratio Blender / bakecli: wall {wall_ratio:.2f}x, CPU {cpu_ratio:.2f}x (best "
          "runs); wall of each alternating pair: "
          + ", ".join(f"{x['wall'] / y['wall']:.2f}x" for x, y in zip(b, o, strict=True)))
    best_b = min(b, key=lambda r: r["wall"])
    st = best_b["stages"]
    inside = sum(v for k, v in st.items() if k != "threads")
    print("  Blender's stages, fastest run (s, its script's clock): "
          + ", ".join(f"{k} {v:.2f}" for k, v in st.items() if k != "threads")
          + f"; interpreter start and exit {best_b['wall'] - inside:.2f}")
    best_o = min(o, key=lambda r: r["wall"])
    print("  bakecli's stages, fastest run (s; --json timings, the process start = whole "
          "wall - bake()'s seconds):")
    for line in stage_table(best_o):
        print(line)
    print("  Blender's maps checked:")
    for line in check_blender_maps(theirs, ours, low.stem):
        print(line)
    return 0
