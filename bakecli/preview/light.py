"""light.py: the light and material of a preview, and its shading.

Shading: ``albedo * (ambient + max(0, n . L)) + specular * max(0, n . H)^shininess``
(Blinn-Phong, H = normalize(L + V), the specular term only where n . L > 0), white light of
intensity 1, linear values clipped to [0, 1], then sRGB-encoded to 8 bits (`color`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Colour (linear RGB) behind the object in a preview: a dark blue-grey. A picture's
#: backdrop, not a map's background (`mapfile.BACKGROUNDS`).
BACKDROP = (0.030, 0.034, 0.042)


@dataclass(frozen=True)
class Shading:
    """Light and material. Colours are linear RGB.

    light : (3,) direction *towards* the light in object space, or None for the camera's
        key light (`Camera.key_light`).
    albedo : diffuse colour. ambient : fraction of the albedo lit everywhere.
    specular, shininess : the Blinn-Phong term's weight and exponent.
    background : colour of pixels whose ray hits nothing.
    """

    light: tuple[float, float, float] | None = None
    albedo: tuple[float, float, float] = (0.78, 0.78, 0.78)
    ambient: float = 0.06
    specular: float = 0.25
    shininess: float = 48.0
    background: tuple[float, float, float] = BACKDROP


def shade(n: np.ndarray, view: np.ndarray, light: np.ndarray, shading: Shading,
          occlusion: np.ndarray | None = None, albedo: np.ndarray | None = None
          ) -> np.ndarray:
    """Linear colours (n, 3) float32 for unit normals `n` (n, 3), unit vectors towards the
    eye `view` (n, 3) and towards the light `light` (3,).

    ``albedo * (ambient * ao + max(0, n.L)) + specular * max(0, n.H)^shininess * [n.L > 0]``
    with ao the (n,) `occlusion` (an ao map's values, 1 = open; 1 when None): ambient
    occlusion darkens the light that comes from everywhere, not the key light. `albedo`
    (n, 3) linear RGB per pixel (a colour map's values, `maps.color_map_values`) replaces
    the material's.
    """
    from ..shading import normalize_rows

    n = n.astype(np.float64)
    ndl = n @ light
    half = normalize_rows((view + light[None, :]).astype(np.float64))
    ndh = np.maximum(np.einsum("ij,ij->i", n, half), 0.0)
    spec = np.where(ndl > 0, shading.specular * ndh ** shading.shininess, 0.0)
    albedo = (np.asarray(shading.albedo, np.float64)[None, :] if albedo is None
              else np.asarray(albedo, np.float64))
    ambient = shading.ambient if occlusion is None else shading.ambient * occlusion
    col = albedo * (ambient + np.maximum(ndl, 0.0))[:, None] + spec[:, None]
    return col.astype(np.float32)
