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
- Blender: blender_bake.py: both meshes shaded smooth as bakecli shades a mesh without
  normals, then two NORMAL bakes (object, tangent; Blender cannot bake height), selected
  to active, Cycles CPU with every thread, 4 samples, no denoising,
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


def timed_process(cmd: list[str], log: Path) -> dict:
    """Run `cmd` to the end, stdout to `log`, stderr to `log` + ".err"; its wall seconds,
    CPU seconds (user + system) and peak RSS (MiB), its own (os.wait4), not the other
    children's. Fails with the logs' tails when the process does."""
    err = log.with_name(log.name + ".err")
    with log.open("wb") as out, err.open("wb") as errors:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=errors, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tails = "\n".join(f.read_text(errors="replace")[-3000:] for f in (log, err))
        raise SystemExit(f"{cmd[0]} {cmd[1]} failed ({proc.returncode}); {log}:\n{tails}")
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
    run["doc"] = json.loads(log.read_text())  # -q --json: stdout is the one document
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
    """Asserts that Blender's two maps are real bakes, and lines describing them. Each is
    SIZE x SIZE float and non-constant; its object-space map has unit normals (|n| within
    0.05 of 1) on at least 95% of the texels where bakecli's has them (the baked and
    padded texels: the rest stay black in both), and on the texels where both do, each
    map is within 1 degree of bakecli's map of the same space on 90% of them (the same
    geometry, shading and rays, baked by two programs; a flat-shaded low-poly in Blender
    is 3.8 degrees off at the 90th percentile of the tangent map)."""
    maps = {space: (_read_normals(blender_out / f"blender_normal_{space}.exr"),
                    _read_normals(bakecli_out / f"{low_stem}_normal_{space}.exr"))
            for space in SHARED_MAPS}

    def unit(n: np.ndarray) -> np.ndarray:
        return np.abs(np.linalg.norm(n, axis=-1) - 1.0) < 0.05

    theirs, ours = maps["object"]
    both = unit(theirs) & unit(ours)
    assert both.sum() >= 0.95 * unit(ours).sum(), (
        f"Blender's object map has unit normals on {both.sum():,} of bakecli's "
        f"{unit(ours).sum():,} texels")
    lines = [f"  texels with unit normals in both object maps: {both.sum():,} "
             f"({both.mean():.1%}; bakecli's: {unit(ours).sum():,})"]
    for space, (theirs, ours) in maps.items():
        spread = theirs.reshape(-1, 3).std(axis=0)
        if space == "object":  # a sphere's normals point every way: every channel varies
            assert spread.min() > 0.2, f"Blender's object map is near constant: {spread}"
        else:  # a tangent-space map's relief varies x and y about +z
            assert spread[:2].min() > 0.01, f"Blender's tangent map is flat: {spread}"
        a, b = theirs[both], ours[both]
        cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=-1)
                                             * np.linalg.norm(b, axis=-1))
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        median, p90, p99 = np.percentile(angle, [50, 90, 99])
        assert p90 < 1.0, f"Blender's {space} map: 90% within {p90:.2f} deg of bakecli's"
        lines.append(f"  {space:>7}: {SIZE}x{SIZE} float, channel std {spread[0]:.3f}/"
                     f"{spread[1]:.3f}/{spread[2]:.3f}; angle to bakecli's {space} map: "
                     f"median {median:.3f}, 90th percentile {p90:.3f}, 99th {p99:.3f} deg")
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
    lines.append(f"  {'rest of bake() (checks, padding after tiles, stats)':<52} "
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
    print(f"  Blender {bpy_version} (bpy, Cycles): bench/blender_bake.py: meshes shaded "
          f"smooth (bakecli's normals for meshes without), NORMAL, OBJECT and TANGENT (2 "
          f"maps; no height bake in Blender), selected to active, CPU, {threads} "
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
    pairs = list(zip(b, o, strict=True))
    print(f"  ratio Blender / bakecli: wall {wall_ratio:.2f}x, CPU {cpu_ratio:.2f}x (best "
          "runs); each alternating pair, wall/CPU: "
          + ", ".join(f"{x['wall'] / y['wall']:.2f}x/{x['cpu'] / y['cpu']:.2f}x"
                      for x, y in pairs))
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
