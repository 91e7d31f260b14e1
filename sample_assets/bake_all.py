"""bake_all.py: bake every `<name>_low.*` / `<name>_high.*` pair in this folder (`make demo`).

Usage: python sample_assets/bake_all.py --out out [--size 2048] [--samples 4] [--format png]
Writes out/<name>_low_normal_tangent.png etc., and prints one line per pair with the time,
ray count and miss fraction. A low-poly whose faces sit in whole UDIM tiles other than
1001 (the column) is baked with --udim: out/<name>_low_normal_tangent.<tile>.png, one set
per tile.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import bakecli

HERE = Path(__file__).resolve().parent
MESH_EXTS = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")


def find_pairs(folder: Path) -> list[tuple[Path, list[Path]]]:
    """(low, [high, ...]) for each `<name>_low.<ext>` that has `<name>_high*.<ext>` files."""
    pairs = []
    for low in sorted(folder.glob("*_low.*")):
        if low.suffix.lower() not in MESH_EXTS:
            continue
        name = low.stem[: -len("_low")]
        highs = sorted(p for p in folder.glob(f"{name}_high*.*") if p.suffix.lower() in MESH_EXTS)
        if highs:
            pairs.append((low, highs))
    return pairs


def udim_tiles(low: Path) -> list[int] | None:
    """The UDIM tiles of `low`'s UVs when they form a UDIM layout (every face in one
    whole tile, some tile not 1001), else None."""
    from bakecli.mesh.meshio import load_mesh
    from bakecli.udim import udim_hint

    mesh = load_mesh(low)
    return None if mesh.uvs is None else udim_hint(mesh.uvs[mesh.faces])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out")
    parser.add_argument("--size", default="2048")
    parser.add_argument("--samples", type=int, default=4)
    parser.add_argument("--format", default="png", choices=["png", "exr"])
    args = parser.parse_args()
    pairs = find_pairs(HERE)
    if not pairs:
        print(f"no *_low/*_high pairs in {HERE}", file=sys.stderr)
        return 2
    for low, highs in pairs:
        t0 = time.perf_counter()
        tiles = udim_tiles(low)
        settings = bakecli.BakeSettings(size=args.size, samples=args.samples, format=args.format,
                                        udim=tiles is not None)
        result = bakecli.bake(low, highs, settings, out_dir=args.out)
        st = result.stats
        on = f" (UDIM tiles {', '.join(map(str, tiles))})" if tiles else ""
        print(f"{low.name}{on}: {time.perf_counter() - t0:.2f} s, {st['rays']:,} rays, "
              f"{100 * st['miss_fraction']:.3f}% missed, front/rear {st['front']:.4g}/"
              f"{st['rear']:.4g}, {len(result.files)} files")
        for f in result.files:
            print(f"  {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
