"""mikk_bench.py: MikkTSpace on the bench high, the fast path (bakecli_mikkfast.c) against the
reference path (mikktspace.c), `python bench/mikk_bench.py [--runs N] [--threads T]
[--basis B] [--normals bake|flat|both]`.

The input is the high-poly of map_cost.py's normal-transfer row (bench/out/
sphere_high_attrs.ply, 1.31M triangles with lat-long UVs): its corners, UVs and either the
bake's corner normals (`scenes.high_corner_normals`: smooth, so corners weld) or flat face
normals (nothing welds across faces). Each call of `tangents.corner_tangents` runs in a
fresh child process (inputs loaded from a cached .npz first, not timed), the two methods
alternating run after run; a child reports the call's wall and CPU seconds (all threads)
and its peak memory above what the process held before the call (peak RSS, outputs
included), the library it loaded, and a hash of the output bits (the two methods must
agree). Reported: the fastest of --runs for each method and all runs. The machine is
shared: the minimum is the figure least disturbed by others.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WORK = HERE / "out"
METHODS = ("reference", "fast")


def _inputs(normals: str) -> Path:
    """The cached (F, 3, *) float32 corner arrays for `normals` ("bake" or "flat")."""
    path = WORK / f"mikk_bench_{normals}.npz"
    if path.exists():
        return path
    sys.path.insert(0, str(HERE))
    from map_cost import make_attrs_workload

    from bakecli.mesh.meshio import load_mesh
    from bakecli.scenes import high_corner_normals

    mesh = load_mesh(make_attrs_workload()[1])
    p = mesh.positions[mesh.faces].astype(np.float32)
    if normals == "bake":
        n = high_corner_normals(mesh).astype(np.float32)
    else:
        fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]).astype(np.float64)
        length = np.linalg.norm(fn, axis=1, keepdims=True)
        fn = np.where(length > 0, fn / np.where(length > 0, length, 1), [0.0, 0.0, 1.0])
        n = np.repeat(fn[:, None, :], 3, axis=1).astype(np.float32)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    np.savez(tmp, p=p, n=n, uv=mesh.uvs[mesh.faces].astype(np.float32))
    os.replace(tmp, path)
    return path


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def child(method: str, inputs: str, threads: int | None, basis: str) -> None:
    """One timed call; prints a JSON line."""
    from bakecli._c import library
    from bakecli.tangents import corner_tangents

    d = np.load(inputs)
    p, n, uv = (np.ascontiguousarray(d[k]) for k in ("p", "n", "uv"))
    lib = library.library()  # loaded (or compiled) before the clock starts
    before = _rss_bytes()
    wall, cpu = time.perf_counter(), time.process_time()
    t, s = corner_tangents(p, n, uv, basis=basis, method=method, threads=threads)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # KiB on Linux
    digest = hashlib.sha256(t.tobytes() + s.tobytes()).hexdigest()[:16]
    print(json.dumps({"method": method, "wall": wall, "cpu": cpu, "faces": len(p),
                      "peak_mb": (peak - before) / 2**20, "library": lib._name,
                      "digest": digest}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--basis", default="mikktspace")
    parser.add_argument("--normals", choices=("bake", "flat", "both"), default="both")
    parser.add_argument("--child", nargs=2, metavar=("METHOD", "NPZ"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child[0], args.child[1], args.threads, args.basis)
        return
    for normals in (("bake", "flat") if args.normals == "both" else (args.normals,)):
        inputs = _inputs(normals)
        runs: dict[str, list[dict]] = {m: [] for m in METHODS}
        for _ in range(args.runs):
            for method in METHODS:  # alternating, each in a fresh process
                cmd = [sys.executable, __file__, "--child", method, str(inputs),
                       "--basis", args.basis]
                if args.threads:
                    cmd += ["--threads", str(args.threads)]
                out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
                runs[method].append(json.loads(out.strip().splitlines()[-1]))
        digests = {r["digest"] for m in METHODS for r in runs[m]}
        best = {m: min(runs[m], key=lambda r: r["wall"]) for m in METHODS}
        faces = best["fast"]["faces"]
        print(f"MikkTSpace, bench high ({faces} triangles, {normals} normals), basis "
              f"{args.basis}, threads {args.threads or 'all'} ({os.cpu_count()} CPUs), "
              f"best of {args.runs}, each call in a fresh process")
        for m in METHODS:
            walls = " ".join(f"{r['wall']:.3f}" for r in runs[m])
            print(f"  {m:9s} wall {best[m]['wall']:.3f} s  cpu "
                  f"{min(r['cpu'] for r in runs[m]):.3f} s  peak +"
                  f"{max(r['peak_mb'] for r in runs[m]):.0f} MiB  (walls: {walls})")
        cpu = {m: min(r["cpu"] for r in runs[m]) for m in METHODS}
        print(f"  speed-up {best['reference']['wall'] / best['fast']['wall']:.2f}x wall, "
              f"{cpu['reference'] / cpu['fast']:.2f}x cpu; outputs "
              f"{'identical' if len(digests) == 1 else 'DIFFER'}; library "
              f"{best['fast']['library']}")

if __name__ == "__main__":
    main()
