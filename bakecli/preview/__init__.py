"""preview/: CPU previews of a bake applied to its low-poly, by ray casting with Embree.

One primary ray per pixel from an orbit camera; the first surface hit is shaded with a
fixed light. No GPU and no per-pixel Python loops: Embree casts the rays, numpy shades.
The modes (flat, normal, parallax, pom, displacement, high) are described in
`bakecli.preview.render`.

Modules, by concept
-------------------
camera
    The orbit camera (`Camera`, `orbit_camera`) and the sphere it frames (`frame_mesh`).
light
    Light and material (`Shading`), Blinn-Phong shading (`shade`), the backdrop colour.
maps
    The decoded maps a preview applies (`PreviewMaps`, `read_maps`, `flat_normal_map`).
render
    The renderer of every mode, normal mapping, parallax and parallax occlusion mapping
    (`Previewer`, `Render`).
color
    The 8-bit sRGB encoding of a picture (`to_srgb8`, `srgb8_to_linear`).
metrics
    How close a render is to the high-poly's (`similarity`).
sheet
    Panels side by side under labels (`compose_sheet`, `draw_label`).
font
    The built-in 5 x 7 bitmap font of the labels (`bitmap_text`).
picture
    The whole preview: render, compare, compose, write (`preview`, `write_preview`).

This package is a tool: it uses the bake's modules and the bake never imports it
(tests/test_import_cycles.py).
"""

from .camera import FOV_DEG, Camera, frame_mesh, orbit_camera
from .color import srgb8_to_linear, to_srgb8
from .font import bitmap_text
from .light import BACKDROP, Shading, shade
from .maps import PreviewMaps, flat_normal_map, read_maps
from .metrics import similarity
from .picture import PreviewResult, preview, write_preview
from .render import DISPLACE_EDGE_PIXELS, HEIGHT_MODES, MIN_VIEW_COS, Previewer, Render
from .sheet import LABEL_HEIGHT, compose_sheet, draw_label

__all__ = [
    "BACKDROP", "DISPLACE_EDGE_PIXELS", "FOV_DEG", "HEIGHT_MODES", "LABEL_HEIGHT",
    "MIN_VIEW_COS", "Camera", "PreviewMaps", "PreviewResult", "Previewer", "Render",
    "Shading", "bitmap_text", "compose_sheet", "draw_label", "flat_normal_map",
    "frame_mesh", "orbit_camera", "preview", "read_maps", "shade", "similarity",
    "srgb8_to_linear", "to_srgb8", "write_preview",
]
