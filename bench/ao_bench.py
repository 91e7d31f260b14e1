"""ao_bench.py: bakecli's ambient occlusion beside Blender Cycles' AO bake (issue 23,
"What it must show"; `make bench-ao`).

Runs in bakecli's venv (.venv); Blender (PyPI bpy 5.0.1, Cycles) runs in its own,
.venv-blender, through bench/blender_ao_bake.py. The bakecli side runs the package of any
tree given by --bakecli-root (default: this checkout), first on PYTHONPATH, with this
venv's interpreter (`python -P`, so the current folder does not shadow it).

1. Speed: the bench pair (bench.py's make_workload: a 1,310,720-triangle bumpy sphere PLY
   onto an unwrapped 1,280-triangle OBJ) at --size (1024) x --size, each side one whole
   process timed from outside (wall, CPU = user + system, peak RSS: os.wait4):
   - bakecli at its defaults but for `--maps ao --ao-distance 0.5 --format exr` (float,
     as Blender's map; its default --samples and --ao-rays);
   - Blender: Cycles CPU, every thread, 64 samples (= 64 AO rays per texel), no adaptive
     sampling, no denoising, bake type AO, selected to active, AO distance 0.5 (the
     World's light_settings.distance: what Cycles' AO pass reads), bakecli's ray reach
     (cage_extrusion = front, max_ray_distance = front + rear, from bakecli's --json),
     margin = bakecli's default padding at that size, by EXTEND; meshes shaded smooth as
     bakecli shades meshes without normals.
   One untimed run of each first (page cache, kernel cache), then --runs (3) of each,
   alternating (Blender, bakecli, ...); best and every run, the load average before and
   after, and Blender's own bake-call seconds.
2. Error on analytic truth, at the same settings: a floor (2 x 2, z = 0, x in [0, 2])
   beside a wall (the plane x = 0, y in [-1, 3], z in [-0.25, 2]: 4x taller than the AO
   distance and 1 unit longer than the floor on each side, so every floor point sees an
   infinite wall within the AO distance) as the high-poly, the floor alone as the
   low-poly (UV = (x, y) / 2). A floor point at distance d from the wall, k = d / D:
   AO = 1 - (acos(k) - k sqrt(1 - k^2)) / pi for k < 1, else 1 (cosine-weighted
   directions project to a uniform disk; a direction is occluded where its disk
   coordinate toward the wall exceeds k). The closed form is checked by Monte Carlo
   first (3D rays against the wall plane, numpy), printed. Both maps' error against it
   at each texel's centre d: mean absolute error and 99th percentile, over the texels
   with d < D (where AO < 1) and over the whole floor, leaving out a band of BAND texels
   at the floor's three far edges (y = 0, y = 2, x = 2: the floor, and the low-poly,
   end there); with a profile across the wall's band. Baked as given and turned about z
   (--wall-turns, default 0 and 30 degrees): unturned, the wall's edge on the floor runs
   along an axis of the floor's sampling basis, which favours some direction samplers.
3. A table of both: wall (best, each run), CPU, peak RSS, Blender's bake call, the error
   figures, and the ratio Blender / bakecli.

Blender's maps are checked to be real bakes (size, float, values in [0, 1], not
constant; on the floor: darker next to the wall, 1 beyond D). Maps and logs go to
bench/out/ao/ (git-ignored).

Usage: python bench/ao_bench.py [--bakecli-root TREE] [--runs N] [--size N]
           [--skip-speed] [--skip-truth] [--wall-turns DEG,DEG] [--blender-max-bounces N]
       make bench-ao [AO_ARGS='--bakecli-root /work/main']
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
BPY_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
BLENDER_SCRIPT = HERE / "blender_ao_bake.py"
WORK = HERE / "out" / "ao"
#: issue 23's comparison: Blender at 64 samples (64 AO rays per texel), AO distance 0.5.
SIZE = 1024
BLENDER_SAMPLES = 64
AO_DISTANCE = 0.5
#: The floor-and-wall pair: floor side, the wall's y and z extents.
FLOOR = 2.0
WALL_Y = (-1.0, 3.0)
WALL_Z = (-0.25, 2.0)
#: Texels left out at the floor's far edges.
BAND = 2


def closed_form(k: np.ndarray) -> np.ndarray:
    """AO of a floor point at k = d / D from an infinite, tall wall (1 = open)."""
    k = np.clip(np.asarray(k, dtype=np.float64), 0.0, 1.0)
    return 1.0 - (np.arccos(k) - k * np.sqrt(1.0 - k * k)) / np.pi


def check_closed_form(n: int = 2_000_000, seed: int = 23) -> list[str]:
    """The closed form against a Monte Carlo estimate that shares none of its argument:
    cosine-weighted directions (Malley: z = sqrt(1 - u)), each traced in 3D from (d, 0, 0)
    to the wall plane x = 0 (y unbounded, z up to WALL_Z[1]), occluded when it meets it
    within D. Asserts agreement within 5 standard errors (+1e-4) at each k."""
    rng = np.random.default_rng(seed)
    u1, u2 = rng.random(n), rng.random(n)
    r = np.sqrt(u1)
    dx, dz = r * np.cos(2 * np.pi * u2), np.sqrt(1.0 - u1)
    lines, worst = [], 0.0
    for k in (0.0, 0.05, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99, 1.0, 1.5):
        d = k * AO_DISTANCE
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dx < 0, d / -dx, np.inf)  # distance along the ray to x = 0
        blocked = (t < AO_DISTANCE) & (t * dz <= WALL_Z[1])
        mc = 1.0 - blocked.mean()
        se = np.sqrt(max(mc * (1 - mc), 1e-12) / n)
        exact = float(closed_form(k))
        assert abs(mc - exact) <= 5 * se + 1e-4, f"k={k}: Monte Carlo {mc:.5f}, closed {exact:.5f}"
        worst = max(worst, abs(mc - exact) / max(se, 1e-9))
        lines.append(f"k={k:.2f} closed {exact:.5f} MC {mc:.5f}")
    return [f"closed form checked by Monte Carlo ({n:,} cosine-weighted 3D rays against the "
            f"wall plane, numpy; largest gap {worst:.1f} standard errors): "
            + "; ".join(lines)]


def make_wall_pair(turn: float = 0.0) -> tuple[Path, Path]:
    """The floor-and-wall high-poly (PLY, no normals: floor and wall share no vertex, so
    smooth shading is flat: +z on the floor, +x on the wall, facing it) and the floor
    low-poly (OBJ with UVs (x, y) / FLOOR, x and y before the turn), in bench/out/ao/;
    both turned `turn` degrees about z (the floor's normal), so the wall's edge on the
    floor runs along neither axis of the floor's sampling basis (x, y) when turn is not
    a multiple of 90. The map, and each texel's distance to the wall, do not change."""
    import trimesh

    from bakecli.mesh.meshio import MeshArrays, write_mesh

    WORK.mkdir(parents=True, exist_ok=True)
    tag = f"_turn{turn:g}" if turn else ""
    low_path, high_path = WORK / f"floor{tag}_low.obj", WORK / f"wall{tag}_high.ply"
    L, (y0, y1), (z0, z1) = FLOOR, WALL_Y, WALL_Z
    floor = np.array([[0, 0, 0], [L, 0, 0], [L, L, 0], [0, L, 0]], np.float64)
    quad = np.array([[0, 1, 2], [0, 2, 3]])
    wall = np.array([[0, y0, z0], [0, y1, z0], [0, y1, z1], [0, y0, z1]], np.float64)
    a = np.radians(turn)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    hi = trimesh.Trimesh(np.vstack([floor, wall]) @ rot.T, np.vstack([quad, quad + 4]),
                         process=False)
    hi.export(str(high_path), encoding="binary")
    write_mesh(MeshArrays(floor @ rot.T, quad, None, floor[:, :2] / L), low_path)
    return low_path, high_path


class Tree:
    """The bakecli package of one checkout, run by this venv's interpreter."""

    def __init__(self, root: Path) -> None:
        self.root = root.resolve()
        self.env = dict(os.environ, PYTHONPATH=str(self.root))

    def python(self, *args: str) -> list[str]:
        return [sys.executable, "-P", *args]

    def cli(self, *args: str) -> list[str]:
        return self.python("-c", "from bakecli.cli.main import main; main()", *args)

    def output(self, *args: str) -> str:
        return subprocess.run(self.python(*args), env=self.env, cwd=ROOT, check=True,
                              capture_output=True, text=True).stdout

    def has_ao(self) -> bool:
        """Whether this tree's `bake` has --maps ao (its help names --ao-distance)."""
        help_text = subprocess.run(self.cli("bake", "--help"), env=self.env, cwd=ROOT,
                                   check=True, capture_output=True, text=True).stdout
        return "--ao-distance" in help_text

    def padding(self, size: int) -> int:
        return int(self.output("-c", "import bakecli; print(bakecli.BakeSettings("
                               f"size={size}).padding_texels)").strip())

    def version(self) -> str:
        """bakecli's version and file, and the tree's commit (+ "dirty" with changes)."""
        where = self.output("-c", "import bakecli; print(bakecli.__version__, "
                            "bakecli.__file__)").strip()
        git = subprocess.run(["git", "-C", str(self.root), "describe", "--always",
                              "--dirty"], capture_output=True, text=True)
        return f"{where}, commit {git.stdout.strip() or '?'}"


def timed(cmd: list[str], log: Path, env: dict | None = None) -> dict:
    """Run `cmd` to the end, stdout to `log`, stderr to `log` + ".err"; its wall seconds,
    CPU seconds (user + system) and peak RSS (MiB), its own (os.wait4). As
    blender_bench.timed_process, with an environment (the tree's PYTHONPATH)."""
    err = log.with_name(log.name + ".err")
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("wb") as out, err.open("wb") as errors:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=errors, cwd=ROOT, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        tails = "\n".join(f.read_text(errors="replace")[-3000:] for f in (log, err))
        raise SystemExit(f"{' '.join(cmd[:4])} ... failed ({code}); {log}:\n{tails}")
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime,
            "rss_mb": usage.ru_maxrss / 1024}


def bakecli_run(tree: Tree, low: Path, high: Path, out: Path, size: int,
                maps: str = "ao") -> dict:
    """One whole bakecli process: `bake LOW HIGH -o OUT --size N --maps ao --ao-distance
    0.5 --format exr --json` (else its defaults); its times and its --json document."""
    extra = ["--ao-distance", str(AO_DISTANCE)] if maps == "ao" else []
    run = timed(tree.cli("-q", "bake", str(low), str(high), "-o", str(out), "--size",
                         str(size), "--maps", maps, *extra, "--format", "exr", "--json"),
                out / f"bakecli_{maps}.log", tree.env)
    run["doc"] = json.loads((out / f"bakecli_{maps}.log").read_text())
    return run


def blender_run(job: Path) -> dict:
    """One whole Blender process (blender_ao_bake.py); its times, stages and settings."""
    spec = json.loads(job.read_text())
    out = Path(spec["out"])
    run = timed([str(BPY_PYTHON), str(BLENDER_SCRIPT), str(job)], out / "blender.log")
    run.update(json.loads((out / f"{spec['stem']}_stages.json").read_text()))
    return run


def write_job(out: Path, low: Path, high: Path, size: int, reach: tuple[float, float],
              padding: int, stem: str, max_bounces: int | None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    job = out / "job.json"
    job.write_text(json.dumps({
        "low": str(low), "high": str(high), "out": str(out), "size": size,
        "samples": BLENDER_SAMPLES, "ao_distance": AO_DISTANCE, "front": reach[0],
        "rear": reach[1], "padding": padding, "stem": stem, "max_bounces": max_bounces}))
    return job


def read_ao(path: Path, size: int) -> tuple[np.ndarray, str]:
    """(size, size) float64 AO of an EXR (its first channel; Blender writes R = G = B),
    and a line on what the file is. Asserts float and the size."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    assert image is not None, oiio.geterror()
    try:
        spec = image.spec()
        assert spec.format == oiio.FLOAT or spec.format == oiio.HALF, (
            f"{path}: {spec.format}, not float")
        pixels = image.read_image(format="float")
        desc = (f"{spec.width}x{spec.height}, {spec.nchannels} channel(s) "
                f"{list(spec.channelnames)}, {spec.format}")
    finally:
        image.close()
    assert pixels.shape[:2] == (size, size), f"{path}: {pixels.shape[1]}x{pixels.shape[0]}"
    if pixels.ndim == 3 and pixels.shape[2] >= 3:
        spread = float(np.abs(pixels[..., 0] - pixels[..., 1]).max())
        desc += f", R-G at most {spread:.2g}"
    ao = pixels[..., 0] if pixels.ndim == 3 else pixels
    return ao.astype(np.float64), desc


def check_map(ao: np.ndarray, name: str, blender: bool = True) -> str:
    """A real AO bake: finite, in [0, 1] (to 1e-4), a third or more of it baked (above
    0: Blender leaves texels outside the UV islands and their margin 0) and, for
    Blender's, not constant (bakecli's may be: it fills the texels outside its islands,
    and a nearly convex shape is open almost everywhere). A line describing it, over the
    texels above 0."""
    assert np.isfinite(ao).all(), f"{name}: non-finite texels"
    lo, hi = float(ao.min()), float(ao.max())
    assert lo >= -1e-4 and hi <= 1 + 1e-4, f"{name}: values in [{lo}, {hi}]"
    if blender:
        assert ao.std() > 1e-3, f"{name}: near constant (std {ao.std():.2g})"
    baked = ao[ao > 0]
    assert baked.size > ao.size / 3, f"{name}: {baked.size:,} texels above 0"
    p1, p50 = np.percentile(baked, [1, 50])
    return (f"{baked.size / ao.size:.1%} of texels above 0; over those: min "
            f"{baked.min():.4f}, 1st percentile {p1:.4f}, median {p50:.4f}, max "
            f"{baked.max():.4f}, mean {baked.mean():.5f}, below 0.99 on "
            f"{(baked < 0.99).mean():.2%}")


def floor_distance(size: int) -> np.ndarray:
    """(size,) distance to the wall of each texel column's centre (u = x / FLOOR)."""
    return (np.arange(size) + 0.5) / size * FLOOR


def truth_errors(ao: np.ndarray, size: int) -> dict:
    """Per texel error against the closed form at the texel centre's d, over the floor
    less BAND texels at its far edges: all of it, and the texels with d < D."""
    d = floor_distance(size)
    truth = closed_form(d / AO_DISTANCE)[None, :].repeat(size, axis=0)
    keep = np.zeros((size, size), bool)
    keep[BAND:size - BAND, :size - BAND] = True  # rows: y edges; columns: x = FLOOR edge
    near = keep & (d < AO_DISTANCE)[None, :]
    err = np.abs(ao - truth)
    out = {}
    for name, mask in (("near", near), ("all", keep)):
        e = err[mask]
        out[name] = {"mae": float(e.mean()), "p99": float(np.percentile(e, 99)),
                     "bias": float((ao - truth)[mask].mean()), "texels": int(mask.sum())}
    # the profile: column means across the wall's band against the closed form
    cols = [int(np.argmin(np.abs(d - x))) for x in (0.005, 0.05, 0.1, 0.2, 0.3, 0.4, 0.45,
                                                     0.49, 0.6, 1.0, 1.9)]
    out["profile"] = [(float(d[c]), float(ao[BAND:size - BAND, c].mean()),
                       float(truth[0, c])) for c in cols]
    return out


def check_floor_map(ao: np.ndarray, size: int, name: str) -> str:
    """The floor's AO is darker beside the wall than beyond D, where it is 1."""
    d = floor_distance(size)
    rows = slice(BAND, size - BAND)
    wall_side = float(ao[rows, d < 0.05 * AO_DISTANCE].mean())
    open_side = float(ao[rows, (d > 1.1 * AO_DISTANCE) & (d < FLOOR - 0.1)].mean())
    assert wall_side < 0.6, f"{name}: {wall_side:.3f} beside the wall, not dark"
    assert open_side > 0.99, f"{name}: {open_side:.4f} beyond D, not open"
    return f"mean AO within 0.05 D of the wall {wall_side:.4f}, beyond 1.1 D {open_side:.5f}"


def fmt_runs(rs: list[dict]) -> str:
    return ", ".join(f"{r['wall']:.2f}/{r['cpu']:.2f}" for r in rs)


def first_bake(tree: Tree, ao: bool, low: Path, high: Path, ours: Path, theirs: Path,
               size: int, stem: str, max_bounces: int | None
               ) -> tuple[dict, tuple[float, float], Path]:
    """bakecli's first bake of the pair (it warms the caches and gives the ray reach
    bakecli uses: an AO bake where the tree has it, else its normal bake, the same
    default reach), and Blender's job with that reach: (the run, (front, rear), job
    file)."""
    first = bakecli_run(tree, low, high, ours, size, "ao" if ao else "normal-tangent")
    reach = (first["doc"]["front"], first["doc"]["rear"])
    return first, reach, write_job(theirs, low, high, size, reach, tree.padding(size),
                                   stem, max_bounces)


def speed(tree: Tree, ao: bool, runs: int, size: int, max_bounces: int | None) -> dict:
    """Part 1: the bench pair, whole processes, alternating."""
    sys.path.insert(0, str(HERE))
    from bench import make_workload  # bench/bench.py

    low, high = make_workload()
    ours, theirs = WORK / "bench" / "bakecli", WORK / "bench" / "blender"
    _, reach, job = first_bake(tree, ao, low, high, ours, theirs, size, "blender_ao",
                               max_bounces)
    blender_run(job)  # untimed, as bakecli's first
    load0 = os.getloadavg()
    times: dict[str, list[dict]] = {"Blender": [], "bakecli": []}
    for _ in range(runs):
        times["Blender"].append(blender_run(job))
        if ao:
            times["bakecli"].append(bakecli_run(tree, low, high, ours, size))
    load1 = os.getloadavg()
    blender_map, desc = read_ao(theirs / "blender_ao.exr", size)
    checks = [f"Blender's bench-pair map: {desc}; {check_map(blender_map, 'Blender')}"]
    if ao:
        ours_map, desc = read_ao(ours / f"{low.stem}_ao.exr", size)
        checks.append(f"bakecli's bench-pair map: {desc}; "
                      f"{check_map(ours_map, 'bakecli', False)}")
        both = (blender_map > 0) & (ours_map > 0)
        diff = np.abs(blender_map - ours_map)[both]
        checks.append(f"bench pair, Blender vs bakecli on {both.mean():.1%} of texels: mean "
                      f"|diff| {diff.mean():.4f}, 99th percentile {np.percentile(diff, 99):.4f}"
                      f", means {blender_map[both].mean():.4f} / {ours_map[both].mean():.4f}")
        doc = times["bakecli"][0]["doc"]
        ao_keys = {k: v for k, v in doc.items() if "ao" in k.lower()}
        if ao_keys:
            checks.append(f"bakecli's --json AO fields: {ao_keys}")
    return {"times": times, "load": (load0, load1), "reach": reach, "checks": checks,
            "pair": (low, high), "padding": tree.padding(size)}


def truth(tree: Tree, ao: bool, size: int, max_bounces: int | None, turn: float = 0.0
          ) -> dict:
    """Part 2: the floor beside the wall (turned `turn` degrees about z), one bake of
    each side, errors on the closed form."""
    low, high = make_wall_pair(turn)
    where = WORK / (f"wall_turn{turn:g}" if turn else "wall")
    ours, theirs = where / "bakecli", where / "blender"
    first, reach, job = first_bake(tree, ao, low, high, ours, theirs, size,
                                   "blender_ao_wall", max_bounces)
    result = {"reach": reach, "checks": [], "errors": {}, "runs": {}}
    run = blender_run(job)
    result["runs"]["Blender"] = run
    blender_map, desc = read_ao(theirs / "blender_ao_wall.exr", size)
    result["checks"].append(f"Blender's floor map: {desc}; {check_map(blender_map, 'Blender')}; "
                            f"{check_floor_map(blender_map, size, 'Blender')}")
    result["errors"]["Blender"] = truth_errors(blender_map, size)
    if ao:
        result["runs"]["bakecli"] = first
        ours_map, desc = read_ao(ours / f"{low.stem}_ao.exr", size)
        result["checks"].append(f"bakecli's floor map: {desc}; "
                                f"{check_map(ours_map, 'bakecli', False)}; "
                                f"{check_floor_map(ours_map, size, 'bakecli')}")
        result["errors"]["bakecli"] = truth_errors(ours_map, size)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bakecli-root", type=Path, default=ROOT,
                        help="the bakecli tree to run (default: this checkout)")
    parser.add_argument("--runs", type=int, default=3, help="timed runs of each side")
    parser.add_argument("--size", type=int, default=SIZE)
    parser.add_argument("--skip-speed", action="store_true")
    parser.add_argument("--skip-truth", action="store_true")
    parser.add_argument("--wall-turns", default="0,30",
                        help="part 2's floor and wall turned about z by each of these "
                        "degrees (comma-separated; the table shows the first)")
    parser.add_argument("--blender-max-bounces", type=int, default=None,
                        help="set Cycles' max_bounces (default: Blender's, untouched)")
    args = parser.parse_args(argv)
    if not BPY_PYTHON.is_file():
        raise SystemExit(f"{BPY_PYTHON}: no bpy venv; `make bench-ao` builds it")
    sys.path.insert(0, str(ROOT))
    tree = Tree(args.bakecli_root)
    ao = tree.has_ao()
    size = args.size
    for line in check_closed_form():
        print(line)
    bpy_version = subprocess.run([str(BPY_PYTHON), "-c", "import bpy; print(bpy.app."
                                  "version_string)"], capture_output=True, text=True,
                                 check=True).stdout.strip().splitlines()[-1]
    print(f"bakecli: {tree.version()} (tree {tree.root}); "
          + ("has --maps ao" if ao else "NO --maps ao: the bakecli side is not run"))
    sp = None if args.skip_speed else speed(tree, ao, max(1, args.runs), size,
                                            args.blender_max_bounces)
    turns = [float(t) for t in args.wall_turns.split(",") if t.strip()]
    trs = [] if args.skip_truth else [truth(tree, ao, size, args.blender_max_bounces, t)
                                      for t in turns]
    tr = trs[0] if trs else None
    settings = (sp["times"]["Blender"][0] if sp else tr["runs"]["Blender"] if tr
                else {}).get("settings", {})
    print(f"\nAO, Blender {bpy_version} (bpy, Cycles) vs bakecli, {size}x{size}, AO distance "
          f"{AO_DISTANCE}; {os.cpu_count()} cores")
    print(f"  Blender: bench/blender_ao_bake.py: bake type AO, selected to active, CPU, "
          f"{settings.get('threads')} threads, {BLENDER_SAMPLES} samples (= AO rays per "
          f"texel), no adaptive sampling, no denoising, world light_settings.distance "
          f"{settings.get('world_ao_distance')}, max_bounces {settings.get('max_bounces')}, "
          f"margin {settings.get('margin')} {settings.get('margin_type')}, meshes shaded "
          "smooth as bakecli does, float EXR (Image.save, uncompressed)")
    print(f"  bakecli: `bakecli -q bake LOW HIGH --size {size} --maps ao --ao-distance "
          f"{AO_DISTANCE} --format exr --json`, else its defaults")
    if sp:
        (l0, l1), (front, rear) = sp["load"], sp["reach"]
        print(f"\n1. speed: the bench pair ({sp['pair'][1].name}, 1,310,720 triangles, onto "
              f"{sp['pair'][0].name}, 1,280), whole processes, {args.runs} runs each, "
              f"alternating; front {front:.4f} / rear {rear:.4f} (Blender: cage_extrusion "
              f"{front:.4f}, max_ray_distance {front + rear:.4f}); load average {l0[0]:.2f}"
              f" before, {l1[0]:.2f} after (1-min; 5-min {l0[1]:.2f} / {l1[1]:.2f})")
    errs = tr["errors"] if tr else {}
    head = (f"  {'':8} {'wall best':>9} {'CPU best':>8} {'peak RSS':>9} {'bake s':>9}  "
            f"{'MAE d<D':>8} {'p99 d<D':>8} {'MAE all':>8} {'p99 all':>8}   runs (wall/CPU s)")
    print(head)
    print("  (bake s: the in-process bake, best run: Blender's bpy.ops.object.bake call, "
          "bakecli's bake() seconds from its --json; errors: part 2)")
    for name in ("Blender", "bakecli"):
        rs = sp["times"][name] if sp else []
        e = errs.get(name)
        cells = (f"{min(r['wall'] for r in rs):9.2f} {min(r['cpu'] for r in rs):8.2f} "
                 f"{max(r['rss_mb'] for r in rs):5.0f} MiB" if rs else
                 f"{'-':>9} {'-':>8} {'-':>9}")
        # Blender's bpy.ops.object.bake call; bakecli's bake() (its --json seconds)
        call = (f"{'-':>9}" if not rs else
                f"{min(r['stages']['bake'] for r in rs):9.2f}" if name == "Blender" else
                f"{min(r['doc']['seconds'] for r in rs):9.2f}")
        err = (f"{e['near']['mae']:8.4f} {e['near']['p99']:8.4f} {e['all']['mae']:8.4f} "
               f"{e['all']['p99']:8.4f}" if e else f"{'-':>8} {'-':>8} {'-':>8} {'-':>8}")
        note = fmt_runs(rs) if rs else ("not run (no --maps ao in the tree)" if not ao
                                        else "")
        print(f"  {name:<8} {cells} {call}  {err}   {note}")
    if sp and sp["times"]["bakecli"]:
        b, o = sp["times"]["Blender"], sp["times"]["bakecli"]
        wall = min(r["wall"] for r in b) / min(r["wall"] for r in o)
        cpu = min(r["cpu"] for r in b) / min(r["cpu"] for r in o)
        print(f"  ratio Blender / bakecli: wall {wall:.2f}x, CPU {cpu:.2f}x (best runs); "
              "each alternating pair (wall): "
              + ", ".join(f"{x['wall'] / y['wall']:.2f}x" for x, y in zip(b, o, strict=True)))
    if sp:
        best = min(sp["times"]["Blender"], key=lambda r: r["wall"])
        st = best["stages"]
        print("  Blender's stages, fastest run (s, its script's clock): "
              + ", ".join(f"{k} {v:.2f}" for k, v in st.items())
              + f"; interpreter start and exit {best['wall'] - sum(st.values()):.2f}")
        if sp["times"]["bakecli"]:
            doc = min(sp["times"]["bakecli"], key=lambda r: r["wall"])["doc"]
            print("  bakecli's --json timings, fastest run (s): "
                  + ", ".join(f"{k} {v:.2f}" for k, v in doc["timings"].items())
                  + f"; bake() {doc['seconds']:.2f}; rays {doc.get('rays', 0):,}")
    for turn, tr in zip(turns, trs, strict=False):
        front, rear = tr["reach"]
        print(f"\n2. error on analytic truth: floor {FLOOR:g} x {FLOOR:g} beside a wall "
              f"(x = 0, y {WALL_Y}, z {WALL_Z}; the pair turned {turn:g} degrees about "
              f"z), D = {AO_DISTANCE}, {size}x{size} (texel "
              f"{FLOOR / size:.5f}), front {front:.4f} / rear {rear:.4f}; error |map - "
              f"closed form at the texel centre's d|; 'd<D': the "
              f"texels nearer than D to the wall, 'all': the whole floor; both less "
              f"{BAND} texels at the far edges")
        for name, e in tr["errors"].items():
            print(f"  {name:<8} d<D: MAE {e['near']['mae']:.4f}, p99 {e['near']['p99']:.4f}, "
                  f"mean signed {e['near']['bias']:+.4f} ({e['near']['texels']:,} texels); "
                  f"all: MAE {e['all']['mae']:.4f}, p99 {e['all']['p99']:.4f} "
                  f"({e['all']['texels']:,})")
            print("           profile d: map/closed  " + "  ".join(
                f"{d:.3f}: {m:.4f}/{t:.4f}" for d, m, t in e["profile"]))
        for name, r in tr["runs"].items():
            print(f"  {name:<8} floor bake process: wall {r['wall']:.2f} s, CPU "
                  f"{r['cpu']:.2f} s, peak RSS {r['rss_mb']:.0f} MiB (one run)")
    print("\nmaps checked:")
    for line in (sp["checks"] if sp else []) + [c for t in trs for c in t["checks"]]:
        print(f"  {line}")
    print(f"maps and logs: {WORK}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
