"""load_bench.py: the load table (issue 25): the bench high-poly in every format bakecli
reads, loaded by bakecli beside Blender's importers, in one run.

The mesh: bench/bench.py's high-poly (1,310,720 triangles, 655,362 vertices; built by
it into bench/out/sphere_high.ply), written as a plain OBJ (``v x y z`` with 6 decimals,
``f a b c``: 49 MB) and, by Blender 5.0.1 (tests_blender/blender_export.py, smooth
shaded), as FBX, USDC and glb, all cached in bench/out/load/. Each figure is one fresh
process: bakecli's ``load_mesh`` call (the bake's load stage, ``--json``
timings.load) or Blender's importer call (``bpy.ops``: wm.obj_import, wm.ply_import,
import_scene.fbx, wm.usd_import, import_scene.gltf), seconds of the call alone, and the
process's peak RSS (which for Blender includes bpy's own ~0.5 GB). Runs alternate
bakecli and Blender, format by format; the best of --runs is printed, with the median.

Usage: python bench/load_bench.py [--runs N] [--bpy PYTHON] [--formats obj,ply,...]
                                 [--against TREE]
(PYTHON: the bpy venv's interpreter, default $BAKECLI_BPY_PYTHON or .venv-blender;
TREE: another checkout's root, whose load_mesh is timed too for the formats it reads,
e.g. ``git archive 5649d9a bakecli | tar -x -C DIR``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "bench" / "out" / "load"
FORMATS = ("obj", "ply", "fbx", "usdc", "glb")

_BAKECLI = """
import json, resource, sys, time
from bakecli.mesh.meshio import load_mesh
t = time.perf_counter()
m = load_mesh(sys.argv[1], role="high-poly")
s = time.perf_counter() - t
print(json.dumps({"s": s, "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
                  "faces": len(m.faces), "vertices": len(m.positions)}))
"""

_BLENDER = """
import json, resource, sys, time
import bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
path = sys.argv[1]
ext = path.rsplit(".", 1)[1]
call = {"obj": lambda: bpy.ops.wm.obj_import(filepath=path),
        "ply": lambda: bpy.ops.wm.ply_import(filepath=path),
        "fbx": lambda: bpy.ops.import_scene.fbx(filepath=path),
        "usdc": lambda: bpy.ops.wm.usd_import(filepath=path),
        "glb": lambda: bpy.ops.import_scene.gltf(filepath=path)}[ext]
t = time.perf_counter()
call()
s = time.perf_counter() - t
faces = sum(len(o.data.polygons) for o in bpy.data.objects if o.type == "MESH")
sys.stdout.write("\\n" + json.dumps({"s": s, "faces": faces,
    "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}) + "\\n")
"""


def _bpy_python(given: str | None) -> str:
    return given or os.environ.get("BAKECLI_BPY_PYTHON",
                                   str(ROOT / ".venv-blender" / "bin" / "python"))


def make_files(bpy: str) -> dict[str, Path]:
    """The bench high-poly in each format (cached in bench/out/load/)."""
    sys.path.insert(0, str(ROOT / "bench"))
    import numpy as np

    from bakecli.mesh.meshio import load_mesh
    from bench import make_workload

    WORK.mkdir(parents=True, exist_ok=True)
    _, ply = make_workload()
    files = {"ply": ply, **{k: WORK / f"sphere_high.{k}" for k in ("obj", "fbx", "usdc",
                                                                   "glb")}}
    if not files["obj"].exists():
        mesh = load_mesh(ply)
        tmp = files["obj"].with_suffix(".tmp")
        with open(tmp, "w") as fh:
            np.savetxt(fh, mesh.positions, fmt="v %.6f %.6f %.6f")
            np.savetxt(fh, mesh.faces + 1, fmt="f %d %d %d")
        tmp.replace(files["obj"])
    if not all(files[k].exists() for k in ("fbx", "usdc", "glb")):
        subprocess.run([bpy, str(ROOT / "tests_blender" / "blender_export.py"),
                        "convert-bench", str(WORK), str(ply)], check=True,
                       capture_output=True)
    return files


def _run(cmd: list[str], tree: Path = ROOT) -> dict:
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900,
                          env=dict(os.environ, PYTHONPATH=str(tree)), cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{cmd[:3]} failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--bpy", default=None)
    parser.add_argument("--formats", default=",".join(FORMATS))
    parser.add_argument("--against", type=Path, default=None)
    args = parser.parse_args()
    bpy = _bpy_python(args.bpy)
    files = make_files(bpy)
    formats = args.formats.split(",")
    results: dict = {(f, who): [] for f in formats
                     for who in ("bakecli", "blender", "before")}
    for _ in range(args.runs):
        for f in formats:
            results[f, "bakecli"].append(_run([sys.executable, "-P", "-c", _BAKECLI,
                                               str(files[f])]))
            results[f, "blender"].append(_run([bpy, "-c", _BLENDER, str(files[f])]))
            if args.against and f in ("obj", "ply", "glb"):
                results[f, "before"].append(_run([sys.executable, "-P", "-c", _BAKECLI,
                                                  str(files[f])], args.against))
    print(f"bench high-poly: 1,310,720 triangles; best of {args.runs} runs (median), "
          "alternating; seconds of the load call, peak RSS of the process")
    before = f" | {args.against.name} s | {args.against.name} peak RSS MB" if args.against else ""
    print("| format | file MB | bakecli s | Blender s | bakecli peak RSS MB | "
          f"Blender peak RSS MB{before} |")
    print("|---|---:|---:|---:|---:|---:|" + ("---:|---:|" if args.against else ""))
    for f in formats:
        ours, theirs = results[f, "bakecli"], results[f, "blender"]

        def fig(rows, key, scale=1.0, digits=2):
            values = [r[key] / scale for r in rows]
            return f"{min(values):.{digits}f} ({statistics.median(values):.{digits}f})"

        size = files[f].stat().st_size / 1e6
        old = results[f, "before"]
        more = (f" | {fig(old, 's')} | {fig(old, 'rss', 2**20, 0)}" if old else
                " | | " if args.against else "")
        print(f"| {f.upper()} | {size:.1f} | {fig(ours, 's')} | {fig(theirs, 's')} | "
              f"{fig(ours, 'rss', 2**20, 0)} | {fig(theirs, 'rss', 2**20, 0)}{more} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
