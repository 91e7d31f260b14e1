"""load_ab.py: mesh loading and import time, this tree against an earlier one, side by side.

Each figure is taken in fresh processes, alternating between the two trees run after run
(so the machine's load falls on both alike), and printed as every run's value and the
best. Figures:

- ``load_high``: seconds of ``load_mesh`` of the bench high-poly (bench/out/
  sphere_high.ply, 1,310,720 triangles, binary PLY; built by bench/bench.py) in a process
  that has imported bakecli, and, in the same process, again (``load_high_again``: the
  modules its loader imports are then loaded, so this is the read alone);
- ``bake_load``: the ``load`` stage of a whole bake's ``--json`` timings (bench low-poly
  and high-poly, 256 x 256, 1 sample), with that process's wall and CPU seconds;
- ``imports``: seconds spent importing modules in a bake process (the sample crate at
  256 x 256, 1 sample: ``python -X importtime``, the top-level imports' cumulative times
  summed), and whether trimesh was among them.

Usage: python bench/load_ab.py OLD_TREE [--runs N]
       (OLD_TREE: a checkout's root, e.g. ``git archive bead5d8 bakecli | tar -x -C DIR``)

Measured 2026-12-16 on the shared 2-core machine (load average 5-6: wall times noisy),
``--runs 5`` against bead5d8 (trimesh loads every mesh), best of 5 (median):
load_high 1.256 (1.550) s before, 0.217 (0.271) s with meshread; load_high_again 0.141
(0.531) vs 0.206 (0.518): the read itself is no faster, the gain is trimesh's import;
bake_load 1.418 (1.716) vs 0.287 (0.340); bake CPU 3.444 (3.697) vs 2.993 (3.344);
imports of a crate bake 1.165 (2.311) vs 1.549 (1.764), trimesh among them 5/5 vs 0/5.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / "bench" / "out"

_LOAD = """
import json, time
from bakecli.mesh.meshio import load_mesh
t = time.perf_counter(); m = load_mesh({path!r}); t1 = time.perf_counter()
load_mesh({path!r}); t2 = time.perf_counter()
print(json.dumps({{"load_high": t1 - t, "load_high_again": t2 - t1, "faces": len(m.faces)}}))
"""


def _run(tree: Path, args: list[str]) -> tuple[subprocess.CompletedProcess, float]:
    """Run `python ARGS` with `tree`'s bakecli first on the path; (result, CPU s)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    # -P: the cwd (this tree) not ahead of PYTHONPATH, which names the tree to run
    proc = subprocess.run([sys.executable, "-P", *args], capture_output=True, text=True, env=env,
                          cwd=ROOT, check=True)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return proc, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime


def measure(tree: Path, out: Path) -> dict[str, float]:
    """One run of every figure for `tree`."""
    import time

    doc: dict[str, float] = {}
    proc, _ = _run(tree, ["-c", _LOAD.format(path=str(WORK / "sphere_high.ply"))])
    doc.update(json.loads(proc.stdout))
    bake = ["-c", "from bakecli.cli.main import main; main()", "-q", "bake",
            str(WORK / "sphere_low.obj"), str(WORK / "sphere_high.ply"), "-o", str(out),
            "--size", "256", "--samples", "1", "--json"]
    t0 = time.perf_counter()
    proc, cpu = _run(tree, bake)
    doc["bake_wall"], doc["bake_cpu"] = time.perf_counter() - t0, cpu
    doc["bake_load"] = json.loads(proc.stdout)["timings"]["load"]
    crate = ["-X", "importtime", "-c", "from bakecli.cli.main import main; main()", "-q",
             "bake", "sample_assets/crate_low.obj", "sample_assets/crate_high.ply", "-o",
             str(out), "--size", "256", "--samples", "1"]
    proc, _ = _run(tree, crate)
    # "import time: self [us] | cumulative | imported package"; top level: no indent
    top = re.findall(r"^import time:\s+\d+ \|\s+(\d+) \| (\S.*)$", proc.stderr, re.M)
    doc["imports"] = sum(int(us) for us, _ in top) / 1e6
    doc["trimesh_imported"] = float(any(name.strip() == "trimesh" for _, name in top))
    return doc


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("old", type=Path)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    trees = {"before": args.old.resolve(), "this": ROOT}
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    load0 = os.getloadavg()[0]
    for _ in range(args.runs):
        for name, tree in trees.items():
            runs[name].append(measure(tree, WORK / f"load_ab_{name}"))
    print(f"{args.runs} runs each, alternating; load average {load0:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after, {os.cpu_count()} cores")
    for key in runs["this"][0]:
        if key == "faces":
            continue
        for name in trees:
            values = [r[key] for r in runs[name]]
            print(f"  {key:>16} {name:>6}: best {min(values):7.3f}  runs "
                  + ", ".join(f"{v:.3f}" for v in values))
    return 0


if __name__ == "__main__":
    sys.exit(main())
