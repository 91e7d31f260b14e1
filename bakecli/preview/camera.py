"""camera.py: the orbit camera of a preview and the sphere it frames.

Camera: orbit camera around the low-poly's bounding sphere (bounding-box centre, half
diagonal, widened by the largest |height|); Z is up. Azimuth 0 looks from -Y towards +Y
(+X to the right), azimuth 90 from +X; elevation 90 looks straight down. The vertical
field of view is `FOV_DEG`; the distance makes the sphere fill the narrower side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..mesh.meshio import MeshArrays

#: Vertical field of view of the orbit camera, degrees.
FOV_DEG = 30.0


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. Vectors are object space (float64, unit length).

    eye : (3,) position. forward, right, up : (3,) its orthonormal frame (right-handed:
    right = forward x up). tan_half : tan of half the vertical field of view.
    size : (width, height) in pixels; pixel row 0 is the top of the image.
    distance : eye to the framed bounding sphere's centre, object units.
    """

    eye: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half: float
    size: tuple[int, int]
    distance: float

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """One ray through the centre of each pixel, row-major from the top-left.

        Returns origins (W*H, 3) float64 (all the eye) and unit directions (W*H, 3).
        """
        w, h = self.size
        aspect = w / h
        x = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * self.tan_half * aspect
        y = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * self.tan_half
        xx, yy = np.meshgrid(x, y)
        d = (self.forward[None, :] + xx.reshape(-1, 1) * self.right[None, :]
             + yy.reshape(-1, 1) * self.up[None, :])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.eye, d.shape).copy(), d

    def pixel_size(self) -> float:
        """Object-space length one pixel spans at `distance` from the eye."""
        return 2.0 * self.distance * self.tan_half / self.size[1]

    def key_light(self) -> np.ndarray:
        """The default light: from behind the camera, above it and to its left."""
        d = -self.forward + 0.6 * self.up - 0.45 * self.right
        return d / np.linalg.norm(d)


def orbit_camera(center: np.ndarray, radius: float, *, azimuth: float = 35.0,
                 elevation: float = 25.0, size: tuple[int, int] = (640, 480),
                 fov: float = FOV_DEG, zoom: float = 1.0) -> Camera:
    """A camera on a sphere around `center` looking at it, framing a sphere of `radius`.

    azimuth, elevation : degrees (see the module docstring: Z up, azimuth 0 from -Y).
    fov : vertical field of view, degrees. size : (width, height) pixels.
    zoom : > 1 narrows the field of view by this factor from the same place (a telephoto
        close-up of the centre); 1 frames the whole sphere.
    """
    if not (zoom > 0 and math.isfinite(zoom)):
        raise InputError(f"--zoom {zoom} must be a positive factor")
    az, el = math.radians(azimuth), math.radians(elevation)
    back = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el),
                     math.sin(el)])
    w, h = size
    tan_half = math.tan(math.radians(fov) / 2.0)
    half = min(math.atan(tan_half), math.atan(tan_half * w / h))
    distance = float(radius) / math.sin(half)
    forward = -back
    world_up = np.array([0.0, 0.0, 1.0])
    if abs(forward @ world_up) > 0.999:  # looking straight up or down: +Y is up instead
        world_up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, world_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return Camera(np.asarray(center, np.float64) + back * distance, forward, right, up,
                  tan_half / float(zoom), (int(w), int(h)), distance)


def frame_mesh(low: MeshArrays, height: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """(centre, radius) of the sphere the camera frames: the low-poly's bounding box
    centre and half diagonal, widened by 5% and by the largest |height| of the map."""
    lo, hi = low.positions.min(axis=0), low.positions.max(axis=0)
    radius = 0.5 * float(np.linalg.norm(hi - lo)) * 1.05
    if height is not None:
        from ..udim import TileImages, value_span

        if isinstance(height, TileImages) or height.size:
            radius += max(abs(v) for v in value_span(height))
    return (lo + hi) * 0.5, max(radius, 1e-9)
