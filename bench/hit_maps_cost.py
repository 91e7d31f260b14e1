"""hit_maps_cost.py: what position and curvature add to a normal bake (issue 24).

The baseline is a 2048 x 2048, 4-sample bake of the bench pair (bench.py's
make_workload: a 1,310,720-triangle bumpy sphere PLY onto a 1,280-triangle low-poly)
with ``--maps normal-tangent``; each variant adds one kind (`PRICED`) to it. Each bake
is a whole child process, two ways: ``written``, the CLI (``bakecli -q bake``: loading,
the kind's work before the tiles, the tiles, padding and the EXR files, 32-bit float,
zip); ``unwritten``, the library's ``bake()`` of the same maps kept in memory (the same
work but the files). Writing a 2048 x 2048 float32 EXR costs 0.5-1 s CPU of zip
compression whatever the map holds, as much as a tenth of this bake. The variants
alternate round after round so that the shared machine's load falls on all of them
alike. Printed per variant: wall and CPU seconds (user + system of the process: less
disturbed by other work than wall time) of every round, their medians, and the added
fraction of the median against the baseline's; the issue's bar is 10%. `make bench`
runs it after bench/bench.py.

Usage: python bench/hit_maps_cost.py [--rounds N] [--size N] [--kinds a,b]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: The kinds priced against the normal bake: those read off the primary hit.
PRICED = ("position", "curvature")
#: The issue's bar: the most a kind may add to the normal bake.
BAR = 0.10
#: Kinds timed beside them for scale, not judged: the object-space normal map, a
#: second three-channel float map of the default set.
REFERENCE = ("normal-object",)


#: The library bake of the ``unwritten`` way: argv = low, high, maps, size.
UNWRITTEN = ("import sys, bakecli; low, high, maps, size = sys.argv[1:]; "
             "bakecli.bake(low, high, bakecli.BakeSettings(size=int(size), samples=4, "
             "maps=tuple(maps.split(','))))")
WAYS = ("written", "unwritten")


def timed_bake(low: Path, high: Path, maps: str, size: int, out: Path, way: str = "written"
               ) -> tuple[float, float]:
    """(wall, CPU) seconds of one bake process (`WAYS`)."""
    if way == "written":
        cmd = [sys.executable, "-P", "-c", "from bakecli.cli.main import main; main()", "-q",
               "bake", str(low), str(high), "-o", str(out), "--size", str(size),
               "--samples", "4", "--maps", maps]
    else:
        cmd = [sys.executable, "-P", "-c", UNWRITTEN, str(low), str(high), maps, str(size)]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime


def measure(low: Path, high: Path, kinds: tuple[str, ...], rounds: int, size: int
            ) -> dict[str, dict[str, list[tuple[float, float]]]]:
    """way -> maps -> [(wall, CPU)] per round: the baseline and each kind added to it."""
    variants = ["normal-tangent"] + [f"normal-tangent,{k}" for k in (*kinds, *REFERENCE)]
    times = {way: {v: [] for v in variants} for way in WAYS}
    with tempfile.TemporaryDirectory(prefix="bakecli-hit-maps-cost-") as tmp:
        for v in variants:  # warm: kernels compiled, files in the page cache (not timed)
            timed_bake(low, high, v, 64, Path(tmp) / "warm")
        for _ in range(rounds):
            for way in WAYS:
                for v in variants:
                    times[way][v].append(timed_bake(low, high, v, size, Path(tmp) / "out",
                                                    way))
    return times


def print_table(times: dict[str, list[tuple[float, float]]], size: int, way: str) -> bool:
    """Print one way's table; True when every kind stays within `BAR` of the baseline (by
    the medians of CPU seconds, the steadier figure on a shared machine)."""
    base = next(iter(times))
    med = {v: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
           for v, t in times.items()}
    load = os.getloadavg()[0]
    print(f"map cost, {way}: {size}x{size}, 4 spp, bench pair, whole processes, "
          f"{len(times[base])} rounds alternating (load average {load:.2f}, "
          f"{os.cpu_count()} cores); added = median / baseline's median - 1")
    ok = True
    for v, t in times.items():
        wall, cpu = med[v]
        runs = ", ".join(f"{w:.2f}/{c:.2f}" for w, c in t)
        if v == base:
            print(f"  {v:>28}: wall {wall:6.2f} s, CPU {cpu:6.2f} s  (runs wall/CPU: {runs})")
            continue
        add_w, add_c = wall / med[base][0] - 1, cpu / med[base][1] - 1
        reference = v.split(",")[-1] in REFERENCE
        within = add_c <= BAR
        ok &= within or reference
        verdict = "(for scale)" if reference else ("within" if within else "OVER") + \
            f" {BAR:.0%}"
        print(f"  {v:>28}: wall {wall:6.2f} s ({add_w:+.1%}), CPU {cpu:6.2f} s "
              f"({add_c:+.1%}, {cpu - med[base][1]:+.2f} s) {verdict}  (runs: {runs})")
    return ok


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--kinds", default=",".join(PRICED))
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))
    from bench import make_workload  # bench/bench.py

    kinds = tuple(k for k in args.kinds.split(",") if k)
    times = measure(*make_workload(), kinds, args.rounds, args.size)
    for way in WAYS:
        print_table(times[way], args.size, way)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
