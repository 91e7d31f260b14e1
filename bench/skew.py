"""skew.py: `make skew`, the ray-normal choices measured on hard-edged pairs (issue 13).

For each pair and each `--ray-normals` choice (averaged, hybrid, mesh) it bakes the
tangent-space map (PNG 16, 1024 x 1024, 4 samples, the default front/rear) and measures:

- misses: the bake's `miss_fraction` (rays that met no high-poly);
- against Blender's own bake of the pair (Cycles, selected to active, same ray reach and
  padding, tests_blender/blender_scene.py): the angle between the normals, mean and 99th
  percentile over the UV-covered texels (`bakecli check --mask-from`);
- against the high-poly: PSNR (dB) of the low-poly rendered with the map, from the views
  of `make test-blender`, by `bakecli preview --mode normal --high` (its renderer) and by
  Cycles (the Normal Map node, as a Blender user sees it); Blender's bake is rendered too.

Pairs: the sample crate and drum (UVs split at every hard edge) and two built here:
crate_net, the crate's low-poly unwrapped as one cross-shaped net, so its UVs run on
across 5 of its 12 hard edges (where `mesh` rays leave a gap inside an island), and
rounded_box, the tests' cube enclosing a box with rounded edges (where rays along the
mesh normals pass beside the high-poly near every edge).

Writes bench/out/skew/skew.json and skew.md (the table) and docs/skew.png (view 0 of the
Cycles renders: the high-poly, Blender's bake and each choice, labelled with PSNR, and each
choice's difference from Blender's bake's render). Needs the bpy venv of `make test-blender`
(.venv-blender).

Usage: python bench/skew.py [--size 1024]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
WORK = HERE / "out" / "skew"
ASSETS = ROOT / "sample_assets"
SCENE = ROOT / "tests_blender" / "blender_scene.py"
BPY_PYTHON = ROOT / ".venv-blender" / "bin" / "python"
BAKECLI = str(Path(sys.executable).with_name("bakecli"))
sys.path.insert(0, str(ROOT / "tests"))  # analytic.box_net_uvs, shared with the tests
MODES = ("averaged", "hybrid", "mesh")
#: (azimuth, elevation) degrees, Z up: the views of tests_blender/test_blender.py
VIEWS = [(35.0, 30.0), (155.0, 30.0), (275.0, -20.0)]
SAMPLES = 4


def crate_net_low(path: Path) -> Path:
    """The sample crate's low-poly (2 x 1.2 x 1.2, hard edges) with one cross-shaped UV
    net (tests/analytic.py `box_net_uvs`): UVs continuous across 5 of its 12 hard edges,
    split across the other 7."""
    from analytic import box_net_uvs

    from bakecli.mesh.meshio import MeshArrays, load_mesh, write_mesh

    low = load_mesh(ASSETS / "crate_low.obj")
    write_mesh(MeshArrays(low.positions, low.faces, low.normals,
                          box_net_uvs(low.positions, low.normals)), path)
    return path


def rounded_box(folder: Path) -> tuple[Path, Path]:
    """tests/analytic.py's `rounded_box_pair`: a hard-edged cube (one UV island per face)
    enclosing a box with rounded edges, inset 0.025 (the case where rays along the mesh
    normals pass beside the high-poly near every edge)."""
    from analytic import rounded_box_pair

    from bakecli.mesh.meshio import write_mesh

    low, high, _, _ = rounded_box_pair()
    return (write_mesh(low, folder / "rounded_box_low.obj"),
            write_mesh(high, folder / "rounded_box_high.ply"))


def pairs() -> dict[str, tuple[Path, Path]]:
    """{name: (low-poly OBJ, high-poly PLY)}."""
    WORK.mkdir(parents=True, exist_ok=True)
    return {"crate": (ASSETS / "crate_low.obj", ASSETS / "crate_high.ply"),
            "drum": (ASSETS / "drum_low.obj", ASSETS / "drum_high.ply"),
            "crate_net": (crate_net_low(WORK / "crate_net_low.obj"),
                          ASSETS / "crate_high.ply"),
            "rounded_box": rounded_box(WORK)}


def run_json(args: list[str]) -> dict:
    """A bakecli command with --json; its document (also on exit 1, e.g. check)."""
    proc = subprocess.run([BAKECLI, *args, "--json"], capture_output=True, text=True)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"bakecli {' '.join(args)} failed: {proc.stderr}")
    return json.loads(proc.stdout)


def measure(name: str, low: Path, high: Path, size: int) -> dict:
    """Every figure of one pair: {mode: {...}} plus "blender"."""
    out = WORK / name
    maps, rows = {}, {}
    for mode in MODES:
        report = run_json(["-q", "bake", str(low), str(high), "-o", str(out / mode),
                           "--size", str(size), "--samples", str(SAMPLES), "--maps",
                           "normal-tangent", "--format", "png", "--ray-normals", mode])
        maps[mode] = str(out / mode / f"{low.stem}_normal_tangent.png")
        rows[mode] = {"miss_fraction": report["miss_fraction"]}
    job = {"low": str(low), "high": str(high), "out": str(out / "blender"),
           "bake_size": [size, size], "front": report["front"], "rear": report["rear"],
           "padding": max(2, round(size / 128)), "bake_samples": SAMPLES, "samples": 16,
           "render_size": 256, "views": VIEWS, "maps": maps}
    (out / "blender").mkdir(parents=True, exist_ok=True)
    (out / "job.json").write_text(json.dumps(job))
    subprocess.run([str(BPY_PYTHON), str(SCENE), "render", str(out / "job.json")],
                   check=True, capture_output=True)
    blender_png = str(out / "blender" / "blender_bake.png")
    rendered = json.loads((out / "blender" / "render.json").read_text())
    high_px = [read_rgba8(p) for p in rendered["high"]]
    rows["blender"] = {}
    for mode, path in [*maps.items(), ("blender", blender_png)]:
        row = rows[mode]
        if mode != "blender":
            check = run_json(["check", path, blender_png, "--mask-from", str(low)])
            row["deg_mean"], row["deg_p99"] = check["mean"], check["p99"]
        row["psnr_preview"] = [
            run_json(["preview", str(low), "--normal-map", path, "--high", str(high),
                      "--mode", "normal", "--view", f"{az:g},{el:g}", "--size", "256x256",
                      "-o", str(out / f"preview_{mode}_{i}.png")])["similarity"]["normal"][
                          "psnr_db"] for i, (az, el) in enumerate(VIEWS)]
        key = "blender_bake" if mode == "blender" else mode
        row["psnr_cycles"] = [psnr(read_rgba8(p), h)
                              for p, h in zip(rendered[key], high_px, strict=True)]
        row["render_view0"] = rendered[key][0]
    rows["high_view0"] = rendered["high"][0]
    return rows


def read_rgba8(path: str) -> np.ndarray:
    """(H, W, 4) uint8 pixels of a PNG."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(path)
    try:
        return image.read_image("uint8")
    finally:
        image.close()


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """PSNR (dB) of two 8-bit RGBA renders over the pixels where either has alpha."""
    sel = (image[..., 3] > 0) | (reference[..., 3] > 0)
    diff = (image[sel, :3].astype(np.float64) - reference[sel, :3]) / 255.0
    return float(10.0 * np.log10(1.0 / np.mean(diff ** 2)))


def table(results: dict) -> str:
    """The markdown table of docs/conventions/rays-and-hits.md: one row per pair and choice."""
    lines = ["| pair | rays | misses | vs Blender's bake: mean / p99 (deg) | PSNR preview "
             "(dB, 3 views) | PSNR Cycles (dB, 3 views) |", "|---|---|---:|---:|---|---|"]
    for name, rows in results.items():
        for mode in (*MODES, "blender"):
            r = rows[mode]
            angles = (f"{r['deg_mean']:.2f} / {r['deg_p99']:.1f}" if "deg_mean" in r
                      else "(reference)")
            miss = f"{100 * r['miss_fraction']:.2f}%" if "miss_fraction" in r else ""
            label = "Blender's bake" if mode == "blender" else mode
            lines.append(f"| {name} | {label} | {miss} | {angles} | "
                         + " / ".join(f"{v:.2f}" for v in r["psnr_preview"]) + " | "
                         + " / ".join(f"{v:.2f}" for v in r["psnr_cycles"]) + " |")
    return "\n".join(lines) + "\n"


def picture(results: dict, path: Path) -> None:
    """docs/skew.png: per pair two rows of view-0 Cycles renders: the high-poly, Blender's
    bake and each choice, labelled with the PSNR against the high-poly; under each choice
    its difference from the render of Blender's bake (same low-poly, so only the map
    differs: |sRGB code difference| x 4, white = 64 codes or more)."""
    from bakecli.preview import compose_sheet, write_preview

    panels = []
    for name, rows in results.items():
        high = read_rgba8(rows["high_view0"])[..., :3]
        blender = read_rgba8(rows["blender"]["render_view0"])[..., :3]
        top = [(f"{name}: high-poly", high),
               (f"Blender's bake {rows['blender']['psnr_cycles'][0]:.1f} dB", blender)]
        bottom = [("", np.zeros_like(high)), ("difference from Blender's bake x 4:",
                                               np.zeros_like(high))]
        for mode in MODES:
            image = read_rgba8(rows[mode]["render_view0"])[..., :3]
            top.append((f"{mode} {rows[mode]['psnr_cycles'][0]:.1f} dB", image))
            diff = np.abs(image.astype(np.int32) - blender).max(axis=2, keepdims=True)
            bottom.append((f"{mode} - Blender's bake",
                           np.repeat(np.clip(diff * 4, 0, 255), 3, axis=2).astype(np.uint8)))
        panels += top + bottom
    write_preview(path, compose_sheet(panels, columns=len(MODES) + 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--picture", default=str(ROOT / "docs" / "skew.png"))
    parser.add_argument("--pairs", default=None, help="comma-separated subset (no picture)")
    args = parser.parse_args()
    if not BPY_PYTHON.is_file():
        raise SystemExit(f"{BPY_PYTHON}: no bpy venv; `make test-blender` builds it")
    chosen = pairs()
    if args.pairs:
        chosen = {k: v for k, v in chosen.items() if k in args.pairs.split(",")}
    results = {name: measure(name, low, high, args.size) for name, (low, high) in chosen.items()}
    text = table(results)
    if not args.pairs:
        (WORK / "skew.json").write_text(json.dumps(results, indent=1, sort_keys=True))
        (WORK / "skew.md").write_text(text)
        picture(results, Path(args.picture))
    print(text)


if __name__ == "__main__":
    main()
