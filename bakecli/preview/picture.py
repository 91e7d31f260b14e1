"""picture.py: the whole preview: render the modes, compare them with the high-poly,
compose a sheet and write the picture as an sRGB PNG."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..mesh.meshio import MeshArrays
from ..settings import PREVIEW_MODES as MODES
from .camera import Camera, frame_mesh, orbit_camera
from .light import Shading
from .maps import PreviewMaps
from .metrics import similarity
from .render import HEIGHT_MODES, Previewer, Render
from .sheet import compose_sheet


@dataclass
class PreviewResult:
    """What `preview` made.

    image : (H, W, 3) uint8 sRGB, the written picture (one panel, or the sheet).
    renders : mode -> `Render` of every mode rendered (including `high` when compared).
    similarity : mode -> `similarity` figures against the `high` render (when given).
    camera : the `Camera`. light : (3,) unit direction towards the light.
    stats : numbers for people and scripts (faces of the displaced mesh, ...).
    """

    image: np.ndarray
    renders: dict[str, Render]
    similarity: dict[str, dict[str, Any]]
    camera: Camera
    light: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


def preview(low: MeshArrays, maps: PreviewMaps, mode: str, *, high: MeshArrays | None = None,
            size: tuple[int, int] = (640, 480), view: tuple[float, float] = (35.0, 25.0),
            shading: Shading | None = None, pom_steps: int = 32, height_scale: float = 1.0,
            level: int | None = None, max_edge: float | None = None, zoom: float = 1.0,
            out: str | os.PathLike | None = None) -> PreviewResult:
    """Render `mode` (one of `MODES`, or "sheet": every mode the inputs allow, labelled,
    in one image) and, given `high`, compare every rendered mode with the `high` render.

    When `out` is given the image is written there as an 8-bit sRGB PNG, atomically
    (`bakecli.imagefile.write_image`), with the preview's settings in ``bakecli:preview``.
    """
    if mode != "sheet" and mode not in MODES:
        raise InputError(f"unknown mode {mode!r}; choose from {', '.join(MODES + ('sheet',))}")
    center, radius = frame_mesh(low, maps.height)
    camera = orbit_camera(center, radius, azimuth=view[0], elevation=view[1], size=size,
                          zoom=zoom)
    pv = Previewer(low, maps, camera, shading, high=high, pom_steps=pom_steps,
                   height_scale=height_scale, level=level, max_edge=max_edge)
    if mode == "sheet":
        modes = [m for m in MODES if _possible(m, maps, high)]
    else:
        modes = [mode]
        if high is not None and mode != "high":
            modes.append("high")
    renders = {m: pv.render(m) for m in modes}
    images = {m: r.srgb8() for m, r in renders.items()}
    sims: dict[str, dict[str, Any]] = {}
    if "high" in renders:
        ref = renders["high"]
        for m, r in renders.items():
            if m != "high":
                sims[m] = similarity(images[m], r.mask, images["high"], ref.mask)
    if mode == "sheet":
        panels = [(_label(m, sims.get(m)), images[m]) for m in modes]
        image = compose_sheet(panels)
    else:
        image = images[mode]
    stats: dict[str, Any] = {"modes": modes, "size": list(size), "view": list(view),
                             "zoom": zoom, "light": pv.light.tolist()}
    if pv.displaced is not None:
        stats["displaced_faces"] = len(pv.displaced.faces)
    if out is not None:
        write_preview(out, image, {"mode": mode, **stats})
    return PreviewResult(image, renders, sims, camera, pv.light, stats)


def _possible(mode: str, maps: PreviewMaps, high: MeshArrays | None) -> bool:
    if mode in ("normal", "parallax", "pom") and maps.normal is None:
        return False
    if mode in HEIGHT_MODES and maps.height is None:
        return False
    return not (mode == "high" and high is None)


def _label(mode: str, sim: dict[str, Any] | None) -> str:
    if not sim or sim.get("psnr_db") is None:
        return mode
    return f"{mode}  {sim['psnr_db']:.1f} dB"


def write_preview(path: str | os.PathLike, image: np.ndarray,
                  info: dict[str, Any] | None = None) -> Path:
    """Write an (H, W, 3) uint8 sRGB picture as PNG, atomically, tagged sRGB."""
    from ..imagefile import write_image

    p = Path(path)
    if p.suffix.lower() != ".png":
        raise InputError("a preview is written as PNG; give a path ending in .png", p)
    meta = {"oiio:ColorSpace": "sRGB"}
    if info:
        meta["bakecli:preview"] = json.dumps(info, sort_keys=True, separators=(",", ":"))
    return write_image(p, np.ascontiguousarray(image, np.uint8), meta)
