"""make_hit_rule.py: docs/hit_rule.png, the hit rule's before/after (docs/conventions/).

The closed mouth of tests/hitpairs.py (two lips 0.5% of the bounding-box diagonal
apart): the lower lip's low-poly is baked against both lips' high-poly at 512 x 512,
4 samples, once with `--hit first` (the rule before) and once with the default `--hit
front`, and each tangent-space map is previewed on the lower lip seen from above (the
upper lip left out of the picture), beside the lower lip's own high-poly. Each label
gives the panel's PSNR against that high-poly render. Prints the fraction of hit texels
whose normal points into the surface, for each rule.

Run from the repository root:   .venv/bin/python docs/make_hit_rule.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from hitpairs import closed_mouth, inward_fraction  # noqa: E402

from bakecli import bake  # noqa: E402
from bakecli.mesh.meshio import MeshArrays  # noqa: E402
from bakecli.preview import PreviewMaps, compose_sheet, preview, write_preview  # noqa: E402

VIEW = (20.0, 60.0)  # azimuth, elevation in degrees: the lower lip's top
PANEL = (320, 240)


def lower_half(mesh: MeshArrays) -> MeshArrays:
    """The first of the two shells `hitpairs.pack_uvs` put together (the lower lip)."""
    nv, nf = len(mesh.positions) // 2, len(mesh.faces) // 2
    return MeshArrays(mesh.positions[:nv], mesh.faces[:nf], None, mesh.uvs[:nv])


def main() -> int:
    low, high = closed_mouth()
    lip_low, lip_high = lower_half(low), lower_half(high)
    panels = []
    for hit in ("first", "front"):
        result = bake(lip_low, high, size=512, samples=4, maps=("normal-tangent",), hit=hit)
        print(f"--hit {hit}: {100 * inward_fraction(result):.2f}% of hit texels point "
              f"inward; {result.stats['rays_started_inside']:,} of "
              f"{result.stats['rays']:,} rays started inside the upper lip")
        maps = PreviewMaps(normal=result.maps["normal-tangent"], normal_space="tangent")
        shown = preview(result.low, maps, "normal", high=lip_high, size=PANEL, view=VIEW)
        psnr = shown.similarity["normal"]["psnr_db"]
        name = "--hit first (before)" if hit == "first" else "--hit front (default)"
        panels.append((f"{name}  {psnr:.1f} dB", shown.image))
    panels.append(("high-poly", shown.renders["high"].srgb8()))
    write_preview(ROOT / "docs" / "hit_rule.png", np.ascontiguousarray(compose_sheet(panels)),
                  {"script": "docs/make_hit_rule.py"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
