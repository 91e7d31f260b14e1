"""bench.py: `make bench`, the speed and memory of a bake, measured side by side.

It builds its own workloads in bench/out/ (not timed): a bumpy sphere high-poly of
1,310,720 triangles written as binary PLY, and an unwrapped 1,280-triangle low-poly OBJ.
Each workload runs under both hit rules, the default `--hit front` and the rule before it,
`--hit first`, alternating, each run in a fresh child process (so its peak RSS is its
own; the 2048 case three times per rule, reporting the fastest run and listing all), and
prints:
wall time (loading included), rays, the bake's ray-stage throughput, the raw throughput
of the same Embree scene on the same rays in the same process, their ratio (also in a
second bake that writes no files: the streaming writer shares the cores), the time by
stage, and peak RSS. Then it times `bakecli --help`, and the cold and warm start of
a small bake (`start_times`: the sample crate at 256 x 256, 1 sample, whole process wall
time; cold = a fresh, empty kernel cache folder, warm = the same bake again with that
cache), alternating cold and warm runs, with the machine's load average beside them.
Last, bench/secondary_bench.py: an ao bake's secondary ray stage against raw Embree on
the same rays.

With --against REF (a git commit, branch or tag of this repository) it compares this tree
with that earlier bakecli instead of the two hit rules: REF's files are exported (git
archive) to bench/out/ref-<commit>/, and the two trees' bakes alternate in one run, with
the ratio of their times (REF / this; above 1 means this tree is faster).

With --blender (`make bench-blender`, which first builds .venv-blender by the Makefile's
BLENDER_STAMP rule) it measures only the Blender column (bench/blender_bench.py, with
Blender's side in bench/blender_bake.py): the bench pair at 2048 x 2048, 4 samples, as two
whole processes timed from outside, alternating, --runs of each (at least 2): bakecli's
CLI baking all three maps (object and tangent normals, height; EXR float) against Blender
Cycles (PyPI bpy) baking the two it can (object- and tangent-space NORMAL), set up for
speed (CPU, all threads, 4 samples, no denoising) and for the same bake (bakecli's ray
reach, padding and smooth normals). It prints both sides' wall and CPU seconds (best and
every run), peak RSS, the ratio Blender / bakecli, the load average, Blender's own stage
times, bakecli's stage table (its --json timings, the process start and imports as the
whole wall minus bake()'s seconds), and checks that Blender's maps are real bakes (size,
float, unit normals, within a degree of bakecli's maps).
`make bench` leaves it out: it needs the 1 GB bpy venv and takes minutes more.

Usage: python bench/bench.py [--quick] [--against REF]
       python bench/bench.py --blender [--runs N]
   (--quick: 1024 and 2048 only, for a smoke run)
       python bench/bench.py --start-only [--runs N] [--compare TREE]
           (only the start times; --compare: also time the bakecli package in TREE, a
           checkout's root, alternating with this one)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: Runs of the 2048 case (a few seconds each); the fastest is reported.
REPEAT_2048 = 3
WORK = HERE / "out"
ROOT = HERE.parent


def make_workload() -> tuple[Path, Path]:
    """The bench meshes (cached in bench/out/): low OBJ with UVs, high PLY 1.3M tris."""
    import trimesh

    from bakecli.mesh.meshio import MeshArrays, write_mesh
    from bakecli.unwrap import unwrap

    WORK.mkdir(parents=True, exist_ok=True)
    low_path, high_path = WORK / "sphere_low.obj", WORK / "sphere_high.ply"
    if not high_path.exists():
        s = trimesh.creation.icosphere(8)  # 1,310,720 triangles
        d = np.asarray(s.vertices)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        k = 9.0
        r = 1.0 + 0.02 * np.sin(k * d[:, 0]) * np.sin(k * d[:, 1]) * np.sin(k * d[:, 2])
        hi = trimesh.Trimesh(d * r[:, None], s.faces, process=False)
        hi.export(str(high_path), encoding="binary")
    if not low_path.exists():
        c = trimesh.creation.icosphere(3)  # 1,280 triangles
        low = unwrap(MeshArrays(np.asarray(c.vertices), np.asarray(c.faces)), resolution=2048)
        write_mesh(low, low_path)
    return low_path, high_path


#: The hit rules the bench compares (--hit): the default and the rule before it.
HIT_RULES = ("front", "first")


def run_one(size: int, samples: int, hit: str | None = "front") -> dict:
    """One bake in this process, plus the raw ray throughput on the same rays."""
    from concurrent.futures import ThreadPoolExecutor

    import bakecli
    try:  # the mesh/ package of issue 22
        from bakecli.mesh.meshio import load_mesh
    except ImportError:  # an earlier tree (--against)
        from bakecli.meshio import load_mesh
    try:  # the stage modules of issue 16
        from bakecli.frames import low_frames
        try:  # the plan of issue 22
            from bakecli.plan import TILE_SAMPLES
        except ImportError:
            from bakecli.tiles import TILE_SAMPLES

        def _low_frames(low, cage, settings):
            return low_frames(low, cage=cage, ray_normals=settings.ray_normals,
                              tangents=False)
    except ImportError:  # an earlier tree (--against)
        from bakecli.pipeline import TILE_SAMPLES, _low_frames
    from bakecli.rasterize import (
        TriangleIndex,
        rasterize_tile,
        ray_order,
        sample_offsets,
        uv_to_texel,
    )
    from bakecli.raycast import HighScene
    from bakecli.raygen import make_rays

    low_path, high_path = WORK / "sphere_low.obj", WORK / "sphere_high.ply"
    rule = {} if hit is None else {"hit": hit}  # None: the tree's default (--against)
    settings = bakecli.BakeSettings(size=size, samples=samples, format="exr", **rule)
    out = WORK / f"maps_{size}"
    import inspect

    from bakecli.pipeline import bake as pipeline_bake

    # as the CLI bakes: the maps stream to their files (keep_maps=False), where the tree
    # can (an earlier tree, --against, keeps them)
    streams = "keep_maps" in inspect.signature(pipeline_bake).parameters
    t0 = time.perf_counter()
    result = bakecli.bake(low_path, [high_path], settings, out_dir=out,
                          **({"keep_maps": False} if streams else {}))
    wall = time.perf_counter() - t0
    st = result.stats
    threads = os.cpu_count() or 1
    ray_wall = st["timings"]["rays"]  # CPU seconds of the ray stage / threads
    doc = {"size": size, "samples": samples, "hit": settings.hit, "wall_s": wall,
           "rays": st["rays"],
           "started_inside": st["rays_started_inside"], "backface_hits": st["backface_hits"],
           "bake_mrays_s": st["rays"] / ray_wall / 1e6 if ray_wall else 0.0,
           "timings": st["timings"], "threads": threads}
    from bakecli.embree import packet_width

    doc["packet"] = packet_width()
    # the whole bake after loading and the BVH: rasterise + rays + shading + padding + write
    # (a streaming bake pads and writes during its tiles: the rest of the bake's seconds)
    tm = st["timings"]
    doc["bake_s"] = st["seconds"] - sum(tm.get(k, 0.0) for k in ("load", "unwrap", "frames",
                                                                  "bvh"))
    doc["bakecli"] = str(Path(bakecli.__file__).parent.parent)
    doc["texel_samples"] = size * size * samples
    # the bake's own peak (before the raw measurement below allocates its packets)
    doc["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if size <= 2048:
        # the same rays, cast alone by the same engine: the ceiling for the ray stage
        low = load_mesh(low_path)
        high = load_mesh(high_path)
        frames = _low_frames(low, None, settings)
        scene = HighScene(high.positions, high.faces)
        index = TriangleIndex(uv_to_texel(low.uvs[low.faces], settings.size), settings.size)
        offsets = sample_offsets(samples)
        # the bake's rays in the bake's order: its tiles, each in ray_order
        rows = max(1, min(size, TILE_SAMPLES // (size * samples)))
        batches = []
        for r0 in range(0, size, rows):
            r1 = min(size, r0 + rows)
            face, bary, _ = rasterize_tile(index, r0, r1, offsets)
            flat = face.reshape(-1)
            order = ray_order(samples, r1 - r0, size)
            sidx = order[flat[order] >= 0]
            batches.append(make_rays(flat[sidx], bary.reshape(-1, 2)[sidx], frames.position,
                                     frames.ray_normal, None, st["front"], st["rear"],
                                     scene.center)[:3])
        n_rays = sum(len(b[0]) for b in batches)
        kernels = _raw_kernels()
        width = doc["packet"]
        handle = scene.direct.handle

        def trace(packed) -> float:
            t1 = time.perf_counter()
            kernels["trace"](handle, width, packed[0], packed[1])
            return time.perf_counter() - t1

        raw = float("inf")
        for _ in range(3):  # best of 3: this machine is shared and noisy
            # packets written before the clock starts (tracing overwrites them): the
            # timed calls are Embree alone. Like the bake's ray stage, the figure is the
            # seconds spent tracing on all threads / threads.
            packed = [(_packets(kernels, b, width), len(b[0])) for b in batches]
            with ThreadPoolExecutor(threads) as pool:
                raw = min(raw, sum(pool.map(trace, packed)) / threads)
        del packed
        doc["raw_mrays_s"] = n_rays / raw / 1e6
        doc["ratio"] = doc["bake_mrays_s"] / doc["raw_mrays_s"]
        # the ray stage again in a bake that writes nothing (a second bake in this warm
        # process, its maps kept whole and padded after the tiles, one run): a streaming
        # bake's writer (zip compression on OpenEXR's threads) shares the cores with the
        # tile threads, which then wait for a core inside Embree as elsewhere; the raw
        # figure runs alone
        alone = bakecli.bake(low_path, [high_path], settings).stats
        if alone["timings"].get("rays"):
            doc["alone_mrays_s"] = alone["rays"] / alone["timings"]["rays"] / 1e6
            doc["ratio_alone"] = doc["alone_mrays_s"] / doc["raw_mrays_s"]
    return doc


def _raw_kernels() -> dict:
    """Compiled loops for the raw figure: pack rays into Embree packets, trace packets."""
    import numba

    from bakecli import embree
    from bakecli.embree import set_ray, trace_packet

    @numba.njit(nogil=True)
    def pack(origins, dirs, tmax, W, buf):  # buf: 22 W words a packet, 4W-byte aligned
        ru = buf.view(np.uint32)
        valid = np.zeros(W, np.int32)
        for i in range(origins.shape[0]):
            base = (i // W) * 22 * W
            set_ray(buf[base: base + 22 * W], ru[base: base + 22 * W], valid, W, i % W,
                    origins[i, 0], origins[i, 1], origins[i, 2], dirs[i, 0], dirs[i, 1],
                    dirs[i, 2], 0.0, tmax[i])

    @numba.njit(nogil=True)
    def trace_with(handle, W, buf, n, valid, args):
        for p in range(-(-n // W)):
            for j in range(W):
                valid[j] = -1
            base = p * 22 * W
            trace_packet(handle, W, min(W, n - p * W), buf[base: base + 22 * W], valid, args)

    if hasattr(embree, "packet_buffers"):
        def trace(handle, W, buf, n):
            trace_with(handle, W, buf, n, *embree.packet_buffers(W)[2:4])
    else:  # an earlier tree (--against) allocates its packets inside its kernels
        new_packet = embree.new_packet

        @numba.njit(nogil=True)
        def trace(handle, W, buf, n):
            _, _, valid, args = new_packet(W)
            trace_with(handle, W, buf, n, valid, args)

    return {"pack": pack, "trace": trace}


def _packets(kernels: dict, batch: tuple, width: int) -> np.ndarray:
    """The rays of `batch` (origins, dirs, tmax) as consecutive RTCRayHitW packets."""
    n = len(batch[0])
    words = -(-n // width) * 22 * width
    raw = np.zeros(words + 16 * width, np.float32)
    off = ((4 * width - raw.ctypes.data % (4 * width)) % (4 * width)) // 4
    buf = raw[off: off + words]
    kernels["pack"](*batch, width, buf)
    return buf


def export_tree(ref: str) -> Path:
    """This repository's files at commit `ref`, exported once to bench/out/ref-<commit>/
    (git archive: tracked files only, no build outputs)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                         check=True, capture_output=True, text=True).stdout.strip()
    dest = WORK / f"ref-{sha[:12]}"
    if not (dest / "bakecli").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha, "bakecli"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def help_time() -> float:
    """Best of 5 wall times of `bakecli --help` in a fresh process."""
    exe = Path(sys.executable).with_name("bakecli")
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([str(exe), "--help"], check=True, capture_output=True)
        best = min(best, time.perf_counter() - t0)
    return best


#: The small bake whose process wall time is the start-time figure.
START_BAKE = ["bake", "sample_assets/crate_low.obj", "sample_assets/crate_high.ply",
              "--size", "256", "--samples", "1"]


def _timed_bake(tree: Path, cache: Path, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of one `bakecli -q bake` (START_BAKE) process running the
    package in `tree`, with its kernel cache in `cache` (both the old NUMBA_CACHE_DIR and
    the new BAKECLI_CACHE_DIR variables, so any version of bakecli uses it). CPU is user +
    system time of the process: less disturbed than wall time by other work on a shared
    machine."""
    env = dict(os.environ, PYTHONPATH=str(tree), BAKECLI_CACHE_DIR=str(cache),
               NUMBA_CACHE_DIR=str(cache))
    # -P: no current folder (ROOT, this tree) ahead of PYTHONPATH on sys.path, else
    # `-c` would import this tree's bakecli whatever `tree` is
    cmd = [sys.executable, "-P", "-c", "from bakecli.cli.main import main; main()", "-q",
           *START_BAKE, "-o", str(out)]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime


def start_times(trees: dict[str, Path], runs: int
                ) -> dict[str, dict[str, list[tuple[float, float]]]]:
    """Cold and warm start seconds per tree, `runs` of each, alternating (cold, warm, and
    tree after tree), so that the machine's load falls on all of them alike."""
    import shutil
    import tempfile

    times = {name: {"cold": [], "warm": []} for name in trees}
    for _ in range(runs):
        for name, tree in trees.items():
            cache = Path(tempfile.mkdtemp(prefix="bakecli-bench-cache-"))
            try:
                times[name]["cold"].append(_timed_bake(tree, cache, WORK / "start"))
                times[name]["warm"].append(_timed_bake(tree, cache, WORK / "start"))
            finally:
                shutil.rmtree(cache, ignore_errors=True)
    return times


def print_start_times(trees: dict[str, Path], runs: int) -> None:
    load0 = os.getloadavg()
    times = start_times(trees, runs)
    load1 = os.getloadavg()
    each = f"{runs} run{'s' * (runs != 1)} each"
    print(f"start of a small bake (crate 256x256, 1 spp, whole process; cold: empty kernel "
          f"cache; {each}, alternating; load average {load0[0]:.2f} before, "
          f"{load1[0]:.2f} after, {os.cpu_count()} cores):")
    for name, t in times.items():
        for kind in ("cold", "warm"):
            walls = [w for w, _ in t[kind]]
            cpus = [c for _, c in t[kind]]
            print(f"  {name:>8} {kind}-start s: wall best {min(walls):6.2f}, CPU best "
                  f"{min(cpus):6.2f}  (runs, wall/CPU: "
                  + ", ".join(f"{w:.2f}/{c:.2f}" for w, c in t[kind]) + ")")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--run-one", nargs=2, type=int, metavar=("SIZE", "SAMPLES"))
    parser.add_argument("--start-only", action="store_true")
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--compare", type=Path, default=None, metavar="TREE")
    parser.add_argument("--hit", default="front", choices=(*HIT_RULES, "default"))
    parser.add_argument("--against", metavar="REF",
                        help="compare with this earlier commit of bakecli")
    parser.add_argument("--root", help=argparse.SUPPRESS)  # the tree a --run-one bakes with
    parser.add_argument("--blender", action="store_true",
                        help="only the Blender column (bench/blender_bench.py)")
    args = parser.parse_args()
    if args.blender:
        from blender_bench import main as blender_column  # bench/, this script's folder

        return blender_column(*make_workload(), runs=args.runs)
    if args.run_one:
        if args.root:
            sys.path.insert(0, args.root)
        print(json.dumps(run_one(*args.run_one, hit=None if args.hit == "default" else
                                 args.hit)))
        return 0
    trees = {"this": ROOT}
    if args.compare:
        trees = {"compared": args.compare.resolve(), "this": ROOT}
    if args.start_only:
        print_start_times(trees, args.runs)
        return 0
    make_workload()
    # what each case runs, alternating: (label, child arguments)
    variants = [(hit, ["--hit", hit]) for hit in HIT_RULES]
    if args.against:
        variants = [("this", ["--hit", "default"]),
                    (args.against[:12], ["--hit", "default", "--root",
                                         str(export_tree(args.against))])]
    # warm the numba caches (each tree's own) so compile time is not counted (a user's
    # second bake)
    for _, extra in variants:
        subprocess.run([sys.executable, __file__, "--run-one", "256", "1", *extra],
                       check=True, capture_output=True)
    # (size, samples, runs): each run in a fresh process; the fastest run is reported
    # (the machines are shared: the minimum is the figure least disturbed by others)
    cases = ([(1024, 4, 1), (2048, 4, 1)] if args.quick else
             [(2048, 4, REPEAT_2048), (8192, 4, 1)])
    rows = []
    for size, samples, runs in cases:
        docs: dict[str, list] = {label: [] for label, _ in variants}
        for _ in range(runs):  # the variants alternate, so all see the same machine load
            for label, extra in variants:
                proc = subprocess.run(
                    [sys.executable, __file__, "--run-one", str(size), str(samples), *extra],
                    check=True, capture_output=True, text=True)
                docs[label].append(json.loads(proc.stdout.strip().splitlines()[-1]))
        for label, _ in variants:
            best = min(docs[label], key=lambda d: d["bake_s"])
            best["runs"] = runs
            best["label"] = label
            best["bake_s_all"] = [round(d["bake_s"], 3) for d in docs[label]]
            best["wall_s_all"] = [round(d["wall_s"], 3) for d in docs[label]]
            rows.append(best)
    print("high-poly: 1,310,720 triangles (binary PLY); low-poly: 1,280 triangles; "
          f"maps: normal-object, normal-tangent, height (EXR float); {rows[0]['threads']} "
          f"threads; Embree packets of {rows[0]['packet']} rays")
    head = (f"{'size':>11} {'spp':>3} {'run':>12} {'wall s':>7} {'bake s':>7} {'rays':>11} "
            f"{'ray Mr/s':>8} {'raw Mr/s':>8} {'ratio':>5} {'unwritten':>9} {'e2e Mr/s':>8} "
            f"{'e2e Ms/s':>8} {'RSS MiB':>7}")
    print(head)
    for r in rows:
        raw = f"{r['raw_mrays_s']:8.2f} {r['ratio']:5.2f}" if "raw_mrays_s" in r else (
            f"{'-':>8} {'-':>5}")
        raw += f" {r['ratio_alone']:9.2f}" if "ratio_alone" in r else f" {'-':>9}"
        print(f"{r['size']:>5}x{r['size']:<5} {r['samples']:>3} {r['label']:>12} "
              f"{r['wall_s']:7.2f} "
              f"{r['bake_s']:7.2f} {r['rays']:>11,} {r['bake_mrays_s']:8.2f} {raw} "
              f"{r['rays'] / r['bake_s'] / 1e6:8.2f} "
              f"{r['texel_samples'] / r['bake_s'] / 1e6:8.2f} {r['peak_rss_mb']:7.0f}")
    for r in rows:
        if r["runs"] > 1:
            print(f"{r['size']}x{r['size']} {r['label']}: fastest of {r['runs']} runs; "
                  "bake s of each: "
                  + ", ".join(f"{b:.2f}" for b in r["bake_s_all"]))
    print("wall s: the whole bake, loading included. bake s: after loading and the BVH "
          "(rasterise + rays + shading + padding + write).\nray Mr/s: rays / the ray "
          "stage's time (inside Embree); raw Mr/s: the same Embree scene on the same rays "
          "in the same packets, alone (packed beforehand), in the same process; "
          "unwritten: the ratio in a second bake of the same maps in the same process that "
          "writes no files (one run; the streaming writer's compression shares the "
          "cores).\ne2e "
          "Mr/s: rays (covered samples) / bake s; e2e Ms/s: all texel samples "
          "(size^2 x spp) / bake s.")
    print("\ntime by stage (s; per-tile stages are CPU seconds / threads; shading includes "
          "making the rays, which the fused tile pass does in the same loop):")
    stages = ["load", "unwrap", "frames", "bvh", "raster", "rays", "shading", "scatter",
              "finish", "tiles_wall", "padding", "stream_write", "write"]
    print(f"{'size':>11} {'run':>12} " + " ".join(f"{s:>8}" for s in stages))
    for r in rows:
        tm = dict(r["timings"])
        tm["shading"] = tm.get("shading", 0.0) + tm.pop("raygen", 0.0)
        print(f"{r['size']:>5}x{r['size']:<5} {r['label']:>12} " + " ".join(
            f"{tm.get(s, 0.0):8.3f}" for s in stages))
    for r in rows:
        print(f"{r['size']}x{r['size']} {r['label']} (--hit {r['hit']}): "
              f"{r['started_inside']:,} rays met a "
              f"back face first, {r['backface_hits']:,} baked one")
    if args.against:
        print(f"\nthis tree against {args.against} (its time / this tree's; fastest runs):")
        for this, ref in zip(rows[::2], rows[1::2], strict=True):
            print(f"{this['size']}x{this['size']}: wall {ref['wall_s'] / this['wall_s']:.2f}x, "
                  f"bake s {ref['bake_s'] / this['bake_s']:.2f}x, peak RSS "
                  f"{this['peak_rss_mb']:.0f} vs {ref['peak_rss_mb']:.0f} MiB; wall s of each "
                  f"run: this {this['wall_s_all']}, {ref['label']} {ref['wall_s_all']}")
    print(f"\nbakecli --help: {help_time() * 1000:.0f} ms (best of 5)\n")
    print_start_times(trees, 1 if args.quick else args.runs)
    if not args.against:  # the ao stage against raw Embree (a child: its own memory)
        print()
        subprocess.run([sys.executable, str(HERE / "secondary_bench.py")], check=True)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
