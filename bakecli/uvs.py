"""uvs.py: the low-poly's UVs before a bake: xatlas's when it has none (or when asked),
and what the layout has that the maps will show (UVs outside [0, 1], which wrap; faces of
zero UV area, which no texel covers).

Conventions: UV u right, v up; a UV outside [0, 1] wraps (repeat addressing), except in
a --udim bake, where it is in another tile (udim.py).
"""

from __future__ import annotations

import logging

import numpy as np

from .errors import InputError
from .mesh.meshio import MeshArrays
from .settings import BakeSettings

log = logging.getLogger("bakecli")


def unwrap_if_needed(low: MeshArrays, cage: MeshArrays | None, settings: BakeSettings
                     ) -> tuple[MeshArrays, bool]:
    """The low-poly with UVs: its own, or xatlas's when it has none (or --unwrap always).
    Returns (mesh, unwrapped). Islands get half the edge padding between them."""
    if settings.unwrap == "always" or (settings.unwrap == "auto" and low.uvs is None):
        if cage is not None:
            raise InputError("--cage needs a low-poly with UVs: unwrapping would change its "
                             "topology", low.path or None)
        from .unwrap import unwrap

        unwrapped = unwrap(low, resolution=max(settings.size),
                           padding=max(2, settings.padding_texels // 2))
        if not np.isfinite(unwrapped.uvs).all():  # xatlas's float32 on a speck of a mesh
            size = float(np.ptp(low.positions, axis=0).max())
            raise InputError(f"xatlas could not unwrap the low-poly (its UVs came out NaN: "
                             f"the mesh is {size:.3g} units across, too small for xatlas's "
                             "float32 arithmetic); scale it up or give it UVs",
                             low.path or None)
        return unwrapped, True
    if low.uvs is None:
        raise InputError("low-poly has no UVs and --unwrap is never", low.path or None)
    return low, False


def check_uvs(low: MeshArrays, udim: bool = False) -> dict[str, float]:
    """How much of the UV layout lies outside [0, 1] (wrapped, with a warning) and is
    degenerate: {"faces_outside_unit_square", "faces_zero_uv_area"}, for the stats. A
    layout whose faces sit in whole UDIM tiles other than 1001 gets a warning that names
    --udim (`udim.udim_hint`); with `udim` (a --udim bake) UVs outside [0, 1] are its
    tiles, and no warning is given for them."""
    from .udim import udim_hint

    uv = low.uvs[low.faces]
    outside = ((uv < -1e-6) | (uv > 1 + 1e-6)).any(axis=(1, 2))
    e1 = uv[:, 1] - uv[:, 0]
    e2 = uv[:, 2] - uv[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    report = {"faces_outside_unit_square": int(outside.sum()),
              "faces_zero_uv_area": int((np.abs(area) < 1e-14).sum())}
    if outside.any() and not udim:
        tiles = udim_hint(uv)
        hint = (f" (they lie in UDIM tiles {', '.join(str(n) for n in tiles)}: --udim "
                "bakes one map per tile)" if tiles else "")
        log.warning("%s: %d of %d faces have UVs outside [0, 1]; they wrap (repeat) into "
                    "the map%s", low.path or "low-poly", int(outside.sum()), len(low.faces),
                    hint)
    return report
