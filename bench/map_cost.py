"""map_cost.py: what each map kind read off the primary hit adds to a normal bake
(`make bench`'s map-cost table, or `python bench/map_cost.py [--runs N] [--size N]`).

The bench pair (bench.py's workload), its high-poly given what these kinds read
(bench/out/sphere_high_attrs.ply, not timed: the 1.3M-triangle sphere with a vertex
colour per vertex and lat-long UVs, a 2048 sRGB texture and a 2048 normal map beside
it). The baseline is a 2048 x 2048, 4-sample normal-tangent bake of that high-poly
(EXR, streamed as the CLI streams); each variant bakes the baseline's map and one more:
id (--id-from name), vertex-color, texture (--texture), and the normal-map transfer
(the same normal-tangent map with --high-normal-map: the map decoded at every hit).
Each bake runs in a fresh child process (bake() timed inside it, the import and the
numba caches warmed beforehand), the variants alternating with the baseline run after
run; the fastest of --runs is reported with all runs, and the added cost is
fastest(variant) / fastest(baseline) - 1, in wall seconds and in the process's CPU
seconds (the steadier figure on a shared machine), with the stages of each variant's
fastest run. The last column sets the same CPU seconds against the default bake
(normal-object, normal-tangent and height: what `bakecli bake` bakes with no --maps),
the other reading of "a normal bake"; the bound is checked against the baseline. The
machine is shared: the minimum is the figure least disturbed by others.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WORK = HERE / "out"
#: The issue's bound on what one of these maps may add to the normal bake.
BOUND = 0.10

VARIANTS = {
    "baseline": {"maps": ("normal-tangent",), "high_normal_map": "off"},
    "+id": {"maps": ("normal-tangent", "id"), "high_normal_map": "off"},
    "+vertex-color": {"maps": ("normal-tangent", "vertex-color"), "high_normal_map": "off"},
    "+texture": {"maps": ("normal-tangent", "texture"), "high_normal_map": "off",
                 "texture": "TEXTURE"},
    "+normal transfer": {"maps": ("normal-tangent",), "high_normal_map": "NORMAL_MAP"},
    # not a variant: the default bake (normal-object, normal-tangent, height), the other
    # scale of "a normal bake" the last column gives each variant's cost against
    "default maps": {"maps": ("normal-object", "normal-tangent", "height"),
                     "high_normal_map": "off"},
}
#: The variants that are no map kind's cost.
REFERENCES = ("baseline", "default maps")


def make_attrs_workload() -> tuple[Path, Path, Path, Path]:
    """(low, high with colours and UVs, texture, normal map), built once in bench/out/."""
    sys.path.insert(0, str(HERE))
    from bakecli.imagefile import write_image
    from bakecli.mesh.meshio import load_mesh
    from bench import make_workload

    low, high = make_workload()
    attrs = WORK / "sphere_high_attrs.ply"
    texture, normal_map = WORK / "sphere_albedo.png", WORK / "sphere_normal.png"
    if not attrs.exists():
        mesh = load_mesh(high)
        p = mesh.positions
        d = p / np.linalg.norm(p, axis=1, keepdims=True)
        uv = np.stack([np.arctan2(d[:, 1], d[:, 0]) / (2 * np.pi) + 0.5,
                       np.arccos(np.clip(d[:, 2], -1, 1)) / np.pi], 1)
        rgb = np.rint((d * 0.5 + 0.5) * 255).astype(np.uint8)
        vertex = np.zeros(len(p), [("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                   ("s", "<f4"), ("t", "<f4"), ("red", "u1"),
                                   ("green", "u1"), ("blue", "u1")])
        for i, k in enumerate("xyz"):
            vertex[k] = p[:, i]
        vertex["s"], vertex["t"] = uv[:, 0], uv[:, 1]
        vertex["red"], vertex["green"], vertex["blue"] = rgb.T
        faces = np.zeros(len(mesh.faces), [("n", "u1"), ("v", "<i4", (3,))])
        faces["n"], faces["v"] = 3, mesh.faces
        head = ("ply\nformat binary_little_endian 1.0\n"
                f"element vertex {len(p)}\n" + "".join(
                    f"property float {k}\n" for k in "xyzst")
                + "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                f"element face {len(faces)}\nproperty list uchar int vertex_indices\n"
                "end_header\n")
        tmp = attrs.with_suffix(".tmp")
        tmp.write_bytes(head.encode() + vertex.tobytes() + faces.tobytes())
        tmp.replace(attrs)
    if not texture.exists() or not normal_map.exists():
        c = (np.arange(2048) + 0.5) / 2048
        u, v = np.meshgrid(c, 1 - c)
        rgb = 0.5 + 0.5 * np.stack([np.sin(40 * u), np.cos(30 * v), np.sin(25 * (u + v))], -1)
        write_image(texture, np.rint(rgb * 255).astype(np.uint8))
        hx, hy = 0.3 * np.cos(60 * u), 0.3 * np.sin(50 * v)
        n = np.stack([-hx, -hy, np.ones_like(hx)], -1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        write_image(normal_map, np.rint((n * 0.5 + 0.5) * 65535).astype(np.uint16))
    return low, attrs, texture, normal_map


def run_one(variant: str, size: int) -> dict:
    """One bake of `variant` in this process: bake() seconds and the bake's timings."""
    import bakecli

    low, high, texture, normal_map = make_attrs_workload()
    opts = dict(VARIANTS[variant])
    for key, value in list(opts.items()):
        opts[key] = {"TEXTURE": str(texture), "NORMAL_MAP": str(normal_map)}.get(value, value)
    settings = bakecli.BakeSettings(size=size, samples=4, format="exr", **opts)
    t0, c0 = time.perf_counter(), _cpu_seconds()
    result = bakecli.bake(low, [high], settings, out_dir=WORK / f"cost_{variant.strip('+')}",
                          keep_maps=False)
    return {"variant": variant, "bake_s": time.perf_counter() - t0,
            "cpu_s": _cpu_seconds() - c0, "timings": result.stats.get("timings", {})}


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process so far (its threads included)."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--run-one", metavar="VARIANT")
    args = parser.parse_args()
    if args.run_one:
        print(json.dumps(run_one(args.run_one, args.size)))
        return 0
    make_attrs_workload()

    def child(variant: str, size: int) -> dict:
        proc = subprocess.run([sys.executable, __file__, "--run-one", variant, "--size",
                               str(size)], check=True, capture_output=True, text=True)
        return json.loads(proc.stdout.strip().splitlines()[-1])

    for variant in VARIANTS:  # warm the kernel caches: compile time is not counted
        child(variant, 256)
    runs: dict[str, list[dict]] = {v: [] for v in VARIANTS}
    for _ in range(args.runs):  # alternating, so every variant sees the same load
        for variant in VARIANTS:
            runs[variant].append(child(variant, args.size))
    print(f"map cost: the bench pair at {args.size} x {args.size}, 4 samples, high-poly "
          "with vertex colours and UVs (1,310,720 triangles); bake() wall and CPU "
          f"seconds, fastest of {args.runs} alternating runs, each a fresh process; load "
          f"average {os.getloadavg()[0]:.1f}")
    print(f"{'variant':>18} {'wall s':>7} {'added':>7} {'CPU s':>7} {'added':>7} "
          f"{'of dflt':>7}  wall s of each run")
    best = {v: (min(d["bake_s"] for d in docs), min(d["cpu_s"] for d in docs))
            for v, docs in runs.items()}
    for variant, docs in runs.items():
        wall, cpu = best[variant]
        added = (wall / best["baseline"][0] - 1, cpu / best["baseline"][1] - 1)
        # the CPU seconds added, as a share of the default bake's
        of_default = (cpu - best["baseline"][1]) / best["default maps"][1]
        flag = "" if variant in REFERENCES or min(added) <= BOUND else f"  over {BOUND:.0%}"
        print(f"{variant:>18} {wall:7.2f} {added[0]:+7.1%} {cpu:7.2f} {added[1]:+7.1%} "
              + (f"{of_default:+7.1%}" if variant not in REFERENCES else " " * 7) + "  "
              + ", ".join(f"{d['bake_s']:.2f}" for d in docs) + flag)
    stages = sorted({k for docs in runs.values() for d in docs for k in d["timings"]
                     if k not in ("tiles_wall",)})
    print("stages of the fastest run (s):")
    for variant, docs in runs.items():
        d = min(docs, key=lambda d: d["bake_s"])
        print(f"{variant:>18} " + " ".join(f"{k} {d['timings'][k]:.2f}" for k in stages
                                          if d["timings"].get(k, 0) >= 0.05))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
