"""preview.py: CPU previews of a bake applied to its low-poly, by ray casting with Embree.

One primary ray per pixel from an orbit camera; the first surface hit is shaded with a
fixed light. No GPU and no per-pixel Python loops: Embree casts the rays, numpy shades.

Modes (all share the camera, the light and the background)
------------------------------------------------------------
flat
    The low-poly with its own interpolated vertex normals.
normal
    Per-pixel normal mapping. A tangent-space map is decoded in the frames the baker
    used (`bakecli.frames.low_frames`, in the map's tangent basis); per pixel N and T are
    interpolated (not renormalised), B = sign * cross(N, T) (or the interpolated
    per-vertex bitangent for maps baked with ``--bitangent per-vertex``), and
    ``n = normalize(t.x T + t.y B + t.z N)`` (`bakecli.shading.tangent_to_object`, green
    flipped for ``y_down`` maps). An object-space map is used as it is.
parallax
    Classic parallax mapping (Kaneko et al. 2001, no offset limiting): the height h is
    read at the hit's uv and the normal map is read at ``uv + h * d``, where d is the
    UV offset per object unit of height along the view ray, the analogue of
    ``E.xy / E.z`` with E the view vector in tangent space (see `_parallax_direction`).
pom
    Parallax occlusion mapping: the view ray is marched through the height field in
    `pom_steps` equal steps of height, from the map's highest to its lowest value; between
    the last sample above the surface and the first one below it the crossing is refined
    by intersecting the two linear segments. The normal map is read at the crossing.
displacement
    `bakecli.displace.displace_mesh` tessellates the low-poly (uniform `level`, or edges
    at most `max_edge` long; by default the length of two pixels at the object's distance
    from the camera) and moves the vertices by the height map along the bake's ray
    normals. It is shaded with the displaced surface's *own* smooth normals: the normal
    map is not applied, so the panel shows what the geometry alone carries.
high
    The high-poly with its own normals, the reference the other modes approximate.

Heights are object units, positive outward, measured from the low-poly along its
ray normal (the map's ``--ray-normals``), exactly as the bake stores them: an EXR holds them raw,
a PNG is mapped back through its ``bakecli:height_range`` metadata. Height scale 1 and
bias 0 are therefore the geometrically right values; `height_scale` (``--parallax-scale``)
only exaggerates or flattens them, in the parallax, pom and displacement modes alike.

Geometry of the parallax offset. On a low-poly triangle the position is affine in UV:
P(uv) = P0 + J (uv - uv0) with J = [dP/du dP/dv] (3 x 2, from the corner positions and
UVs). The true surface point seen at UV offset x is P + J x + h n_r (n_r: the unit ray
normal, the height's direction). It lies on the view ray P + s V (V towards the eye)
when J x + h n_r = s V, which is linear in h: x = h d with

    sigma = (n_r . m) / (V . m),   d = J^+ (sigma V - n_r),

m the triangle's unit normal and J^+ = (J^T J)^-1 J^T. When n_r = m this is
d = J^+ V_t / V_n: E.xy / E.z in object units, turned into UV units by the triangle's own
UV-per-object-unit map (for a conformal, uniformly scaled UV layout J^+ is a rotation
times the texel density sqrt(UV area / object area)). V . m is clamped to at least
`MIN_VIEW_COS`, so offsets stay bounded at grazing angles.

Shading: ``albedo * (ambient + max(0, n . L)) + specular * max(0, n . H)^shininess``
(Blinn-Phong, H = normalize(L + V), the specular term only where n . L > 0), white light of
intensity 1, linear values clipped to [0, 1], then sRGB-encoded to 8 bits. A preview is a
picture for people, not a map: it is the only image bakecli writes sRGB-encoded.

Camera: orbit camera around the low-poly's bounding sphere (bounding-box centre, half
diagonal, widened by the largest |height|); Z is up. Azimuth 0 looks from -Y towards +Y
(+X to the right), azimuth 90 from +X; elevation 90 looks straight down. The vertical
field of view is `FOV_DEG`; the distance makes the sphere fill the narrower side.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InputError
from .meshio import MeshArrays
from .settings import PREVIEW_MODES as MODES
from .settings import BakeSettings

if TYPE_CHECKING:
    from .frames import LowFrames

#: Modes that need a height map.
HEIGHT_MODES = ("parallax", "pom", "displacement")
#: Vertical field of view of the orbit camera, degrees.
FOV_DEG = 30.0
#: Lower bound of the view vector's component along the surface normal in the parallax
#: modes (about 84 degrees from the normal): keeps the UV offset finite at grazing angles.
MIN_VIEW_COS = 0.1
#: Default tessellation of the displacement mode: edges this many pixels long at the
#: distance of the bounding sphere's centre.
DISPLACE_EDGE_PIXELS = 2.0
#: Colour (linear RGB) behind the object in a preview: a dark blue-grey. A picture's
#: backdrop, not a map's background (`mapfile.BACKGROUNDS`).
BACKDROP = (0.030, 0.034, 0.042)


# ------------------------------------------------------------------------------------------
# camera, light, shading parameters
# ------------------------------------------------------------------------------------------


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
    if height is not None and height.size:
        radius += float(np.abs(height).max())
    return (lo + hi) * 0.5, max(radius, 1e-9)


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


def shade(n: np.ndarray, view: np.ndarray, light: np.ndarray, shading: Shading) -> np.ndarray:
    """Linear colours (n, 3) float32 for unit normals `n` (n, 3), unit vectors towards the
    eye `view` (n, 3) and towards the light `light` (3,).

    ``albedo * (ambient + max(0, n.L)) + specular * max(0, n.H)^shininess * [n.L > 0]``.
    """
    from .shading import normalize_rows

    n = n.astype(np.float64)
    ndl = n @ light
    half = normalize_rows((view + light[None, :]).astype(np.float64))
    ndh = np.maximum(np.einsum("ij,ij->i", n, half), 0.0)
    spec = np.where(ndl > 0, shading.specular * ndh ** shading.shininess, 0.0)
    albedo = np.asarray(shading.albedo, np.float64)
    col = albedo[None, :] * (shading.ambient + np.maximum(ndl, 0.0))[:, None] + spec[:, None]
    return col.astype(np.float32)


# ------------------------------------------------------------------------------------------
# maps
# ------------------------------------------------------------------------------------------


@dataclass
class PreviewMaps:
    """The decoded maps a preview applies.

    normal : (H, W, 3) float32 vectors (not renormalised), row 0 = top (v = 1), or None.
    normal_space : "tangent" or "object".
    y_down : the tangent map's green points down (DirectX).
    bitangent : "per-pixel" (B = sign * cross(N, T)) or "per-vertex", as baked.
    height : (H, W) float32, object units, positive outward, or None.
    ray_normals : a `--ray-normals` choice: the direction the heights were measured along.
    tangent_basis : "mikktspace" or "mikktspace-blender", as baked (`tangents`).
    """

    normal: np.ndarray | None = None
    normal_space: str = "tangent"
    y_down: bool = False
    bitangent: str = "per-pixel"
    height: np.ndarray | None = None
    ray_normals: str = BakeSettings.ray_normals
    tangent_basis: str = "mikktspace"


def read_maps(normal_path: str | os.PathLike | None,
              height_path: str | os.PathLike | None = None, *,
              space: str | None = None, y_down: bool | None = None,
              height_range: tuple[float, float] | None = None) -> PreviewMaps:
    """Read a normal map and/or a height map with what their metadata says about them.

    space : "tangent" or "object"; None reads ``bakecli:map`` (normal-tangent or
        normal-object) and assumes tangent space for maps without it.
    y_down : None reads the bake settings (``y_down``) or ``bakecli:convention``
        (OpenGL when neither is there).
    height_range : (lo, hi) object units for an 8/16-bit height map without
        ``bakecli:height_range``; otherwise such a map is refused (its units are unknown).
    """
    from .heightmap import read_height_map
    from .mapfile import read_map

    maps = PreviewMaps()
    if normal_path is not None:
        m = read_map(normal_path, kind="normal")
        maps.normal = m.values
        maps.normal_space = space or m.space
        maps.y_down = m.y_down if y_down is None else bool(y_down)
        maps.bitangent = m.bitangent
        maps.tangent_basis = m.tangent_basis
        maps.ray_normals = str(m.settings.get("ray_normals", BakeSettings.ray_normals))
    if height_path is not None:
        height, info = read_height_map(height_path, height_range=height_range)
        if info.units != "object":
            raise InputError("8/16-bit height map without bakecli:height_range: its units "
                             "are unknown; give --height-range LO,HI (object units)",
                             height_path)
        maps.height = height
        if info.settings:
            maps.ray_normals = str(info.settings.get("ray_normals", maps.ray_normals))
    return maps


def flat_normal_map(size: int = 4) -> np.ndarray:
    """A tangent-space map of (0, 0, 1) everywhere: (size, size, 3) float32."""
    m = np.zeros((size, size, 3), np.float32)
    m[..., 2] = 1.0
    return m


# ------------------------------------------------------------------------------------------
# rendering
# ------------------------------------------------------------------------------------------


@dataclass
class Render:
    """A rendered view. color : (H, W, 3) float32 linear. mask : (H, W) bool, pixels whose
    ray hit the object."""

    color: np.ndarray
    mask: np.ndarray

    def srgb8(self) -> np.ndarray:
        """(H, W, 3) uint8: the colour clipped to [0, 1] and sRGB-encoded."""
        return to_srgb8(self.color)


class _UVGeometry:
    """Per corner the UVs, (F, 3, 2) float32, and per face the map from object-space
    offsets to UV offsets (what parallax needs besides the bake's `frames.LowFrames`)."""

    def __init__(self, low: MeshArrays) -> None:
        self.uv = low.uvs[low.faces].astype(np.float32)
        self._uv_geometry(low)

    def _uv_geometry(self, low: MeshArrays) -> None:
        """Per face: the unit geometric normal m (F, 3) and J^+ (F, 2, 3), the map from an
        object-space vector in the triangle's plane to the UV offset that moves the point
        by it (the pseudo-inverse of J = [dP/du dP/dv]); zero for faces degenerate in UV
        or in space."""
        p = low.positions[low.faces]
        uv = low.uvs[low.faces]
        e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
        # J D = E with D = [d1 d2] (UV edges), E = [e1 e2] (object edges): J = E D^-1
        tu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv
        tv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv
        g11 = np.einsum("ij,ij->i", tu, tu)
        g12 = np.einsum("ij,ij->i", tu, tv)
        g22 = np.einsum("ij,ij->i", tv, tv)
        gdet = g11 * g22 - g12 * g12
        ok &= gdet > 1e-30
        ginv = np.where(ok, 1.0 / np.where(ok, gdet, 1.0), 0.0)
        # (J^T J)^-1 J^T, row by row
        row_u = (g22[:, None] * tu - g12[:, None] * tv) * ginv[:, None]
        row_v = (g11[:, None] * tv - g12[:, None] * tu) * ginv[:, None]
        self.uv_from_object = np.stack([row_u, row_v], axis=1).astype(np.float64)
        m = np.cross(e1, e2)
        ml = np.linalg.norm(m, axis=1, keepdims=True)
        self.face_normal = np.divide(m, ml, out=np.zeros_like(m), where=ml > 0)


class Previewer:
    """Renders the preview modes of one low-poly and its maps with one camera and light.

    The low-poly's scene and primary hits are computed once and shared by the flat,
    normal, parallax and pom modes; the high-poly's and the displaced mesh's on first use.

    Parameters
    ----------
    low : the low-poly the maps were baked for (with its UVs).
    maps : `PreviewMaps` (normal map needed by normal/parallax/pom, height map by
        parallax/pom/displacement).
    camera : `Camera` (e.g. `orbit_camera(*frame_mesh(low, maps.height), ...)`).
    shading : `Shading`.
    high : the high-poly, for the `high` mode.
    pom_steps : linear steps of the pom ray march (>= 1).
    height_scale : multiplies the heights (parallax, pom, displacement); 1 = as baked.
    level, max_edge : tessellation of the displacement mode (see `displace_mesh`); both
        None: edges of `DISPLACE_EDGE_PIXELS` pixels at the camera's distance.
    """

    def __init__(self, low: MeshArrays, maps: PreviewMaps, camera: Camera,
                 shading: Shading | None = None, *, high: MeshArrays | None = None,
                 pom_steps: int = 32, height_scale: float = 1.0, level: int | None = None,
                 max_edge: float | None = None) -> None:
        if pom_steps < 1:
            raise InputError(f"--pom-steps {pom_steps} must be at least 1")
        if level is not None and max_edge is not None:
            raise InputError("give --level or --max-edge, not both")
        self.low, self.maps, self.camera = low, maps, camera
        self.shading = shading or Shading()
        self.high = high
        self.pom_steps, self.height_scale = int(pom_steps), float(height_scale)
        self.level, self.max_edge = level, max_edge
        light = camera.key_light() if self.shading.light is None else np.asarray(
            self.shading.light, np.float64)
        ln = float(np.linalg.norm(light))
        if not ln > 0 or not np.isfinite(ln):
            raise InputError(f"--light {','.join(f'{float(x):g}' for x in light)} must be "
                             "a non-zero, finite direction")
        self.light = light / ln
        self.origins, self.dirs = camera.rays()
        self.far = camera.distance * 4.0 + 1.0
        self._frames: LowFrames | None = None
        self._uv: _UVGeometry | None = None
        self._low_hits = None
        self.displaced: MeshArrays | None = None

    # -- the modes ---------------------------------------------------------------------

    def render(self, mode: str) -> Render:
        """Render one mode (one of `MODES`)."""
        if mode not in MODES:
            raise InputError(f"unknown mode {mode!r}; choose from {', '.join(MODES)}")
        if mode in ("normal", "parallax", "pom") and self.maps.normal is None:
            raise InputError(f"mode {mode} needs a normal map (--normal-map)")
        if mode in HEIGHT_MODES and self.maps.height is None:
            raise InputError(f"mode {mode} needs a height map (--height-map)")
        if mode == "high":
            if self.high is None:
                raise InputError("mode high needs the high-poly (--high)")
            return self._render_mesh(self.high)
        if mode == "displacement":
            return self._render_mesh(self._displaced())
        face, bary, hit = self._hits_low()
        s = self._frames
        assert s is not None
        view = -self.dirs[hit]
        if mode == "flat":
            from .shading import interpolate, normalize_rows

            n = normalize_rows(interpolate(s.normal, face, bary))
        else:
            n = self._mapped_normals(mode, face, bary, view)
        return self._compose(hit, shade(n, view, self.light, self.shading))

    def _hits_low(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._low_hits is None:
            from .frames import low_frames

            m, low = self.maps, self.low
            if low.uvs is None:
                raise InputError("low-poly has no UVs; preview the low-poly the maps were "
                                 "baked for (bake writes <low>_unwrapped.obj when it "
                                 "unwraps)", low.path or None)
            # the bake's own frames: the same tangents, sliver repair included
            self._frames = low_frames(
                low, ray_normals=m.ray_normals,
                tangents=m.normal is not None and m.normal_space == "tangent",
                basis=m.tangent_basis)
            self._uv = _UVGeometry(low)
            self._low_hits = self._cast(low)
        return self._low_hits

    def _cast(self, mesh: MeshArrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Primary rays against `mesh`: (face (k,), bary (k, 2), hit mask (W*H,))."""
        from .raycast import HighScene

        scene = HighScene(mesh.positions, mesh.faces)
        tmax = np.full(len(self.dirs), self.far, np.float32)
        hits = scene.cast(self.origins, self.dirs, tmax)
        hit = hits.face >= 0
        bary = np.stack([hits.u[hit], hits.v[hit]], axis=1)
        return hits.face[hit], bary, hit

    def _render_mesh(self, mesh: MeshArrays) -> Render:
        """A mesh shaded with its own normals (the file's, else angle-weighted smooth)."""
        from .normals import vertex_normals
        from .shading import interpolate, normalize_rows

        normals = vertex_normals(mesh.positions, mesh.faces, mesh.normals)
        corner_n = normals[mesh.faces].astype(np.float32)
        face, bary, hit = self._cast(mesh)
        n = normalize_rows(interpolate(corner_n, face, bary))
        return self._compose(hit, shade(n, -self.dirs[hit], self.light, self.shading))

    def _compose(self, hit: np.ndarray, colors: np.ndarray) -> Render:
        w, h = self.camera.size
        img = np.tile(np.asarray(self.shading.background, np.float32), (h * w, 1))
        img[hit] = colors
        return Render(img.reshape(h, w, 3), hit.reshape(h, w))

    def _displaced(self) -> MeshArrays:
        if self.displaced is None:
            from .displace import displace_mesh

            level, max_edge = self.level, self.max_edge
            if level is None and max_edge is None:
                max_edge = DISPLACE_EDGE_PIXELS * self.camera.pixel_size()
            self.displaced = displace_mesh(
                self.low, self.maps.height, level=level, max_edge=max_edge,
                strength=self.height_scale, ray_normals=self.maps.ray_normals)
        return self.displaced

    # -- normal mapping and parallax ---------------------------------------------------

    def _mapped_normals(self, mode: str, face: np.ndarray, bary: np.ndarray,
                        view: np.ndarray) -> np.ndarray:
        """Object-space unit normals (k, 3) read from the normal map at the (offset) uv."""
        from .displace import sample_bilinear
        from .shading import interpolate, normalize_rows, tangent_to_object

        s, m = self._frames, self.maps
        assert s is not None and self._uv is not None and m.normal is not None
        uv = interpolate(self._uv.uv, face, bary).astype(np.float64)
        if mode in ("parallax", "pom"):
            d = self._parallax_direction(face, bary, view)
            uv = (self._parallax_uv if mode == "parallax" else self._pom_uv)(uv, d)
        t = sample_bilinear(m.normal, uv).astype(np.float32)
        if m.normal_space == "object":
            return normalize_rows(t)
        N, T, B = s.frame_at(face, bary, m.bitangent)
        return tangent_to_object(t, N, T, B, m.y_down)

    def _parallax_direction(self, face: np.ndarray, bary: np.ndarray,
                            view: np.ndarray) -> np.ndarray:
        """(k, 2) UV offset per object unit of height, along the view ray (module
        docstring): d = J^+ (sigma V - n_r), sigma = (n_r . m) / max(V . m, MIN_VIEW_COS)."""
        from .shading import interpolate, normalize_rows

        s, g = self._frames, self._uv
        assert s is not None and g is not None
        n_r = normalize_rows(interpolate(s.ray_normal, face, bary)).astype(np.float64)
        m = g.face_normal[face]
        m = m * np.where(np.einsum("ij,ij->i", m, n_r) < 0, -1.0, 1.0)[:, None]
        vm = np.maximum(np.einsum("ij,ij->i", view, m), MIN_VIEW_COS)
        sigma = np.einsum("ij,ij->i", n_r, m) / vm
        w = sigma[:, None] * view - n_r
        return np.einsum("kij,kj->ki", g.uv_from_object[face], w)

    def _height_at(self, uv: np.ndarray) -> np.ndarray:
        from .displace import sample_bilinear

        return sample_bilinear(self.maps.height, uv) * self.height_scale

    def _parallax_uv(self, uv: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Classic parallax mapping: uv + h(uv) d."""
        return uv + self._height_at(uv)[:, None] * d

    def _pom_uv(self, uv: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Parallax occlusion mapping: the first crossing of the view ray with the height
        field, marched in `pom_steps` equal height steps from the highest height down to
        the lowest, refined linearly between the last two samples.

        The ray at height z (object units above the low-poly) is at uv + z d; it is above
        the surface while f(z) = z - h(uv + z d) > 0. At the lowest height f <= 0, so
        every ray ends with a crossing.
        """
        h = self.maps.height * self.height_scale
        z_top, z_bot = float(h.max()), float(h.min())
        n = len(uv)
        z_hit = np.full(n, z_bot)
        if z_top - z_bot <= 0:
            return uv + z_top * d
        steps = self.pom_steps
        dz = (z_top - z_bot) / steps
        todo = np.arange(n)
        z_prev = np.full(n, z_top)
        f_prev = z_top - self._height_at(uv + z_top * d)
        first = f_prev <= 0  # already at (or under) the surface at the top
        z_hit[first] = z_top
        todo = todo[~first]
        f_prev = f_prev[~first]
        for k in range(1, steps + 1):
            if len(todo) == 0:
                break
            z = z_top - k * dz if k < steps else z_bot
            f = z - self._height_at(uv[todo] + z * d[todo])
            cross = f <= 0
            if cross.any():
                i = todo[cross]
                fa, fb = f_prev[cross], f[cross]
                # the segments f_prev -> f cross zero at fraction fa / (fa - fb)
                frac = fa / (fa - fb)
                z_hit[i] = z_prev[i] + frac * (z - z_prev[i])
            todo, f_prev = todo[~cross], f[~cross]
            z_prev[todo] = z
        return uv + z_hit[:, None] * d


# ------------------------------------------------------------------------------------------
# similarity, encoding, sheets
# ------------------------------------------------------------------------------------------


def similarity(image: np.ndarray, mask: np.ndarray, reference: np.ndarray,
               ref_mask: np.ndarray) -> dict[str, float | int | None]:
    """How close `image` is to `reference`, over the pixels where either shows the object.

    image, reference : (H, W, 3) uint8 sRGB (what is written and seen). mask, ref_mask :
    (H, W) bool. Returns {"psnr_db": 10 log10(1 / MSE) with values in [0, 1] (None when
    the images are equal there), "mean_error": mean absolute difference per channel in
    8-bit levels (0..255), "pixels": how many pixels were compared}.
    """
    sel = mask | ref_mask
    count = int(sel.sum())
    if count == 0:
        return {"psnr_db": None, "mean_error": 0.0, "pixels": 0}
    a = image[sel].astype(np.float64)
    b = reference[sel].astype(np.float64)
    diff = a - b
    mse = float(np.mean((diff / 255.0) ** 2))
    psnr = None if mse == 0 else 10.0 * math.log10(1.0 / mse)
    return {"psnr_db": psnr, "mean_error": float(np.mean(np.abs(diff))), "pixels": count}


def to_srgb8(color: np.ndarray) -> np.ndarray:
    """Linear colours in [0, 1] (clipped) -> 8-bit sRGB codes (IEC 61966-2-1 curve)."""
    c = np.clip(np.asarray(color, np.float64), 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1.0 / 2.4) - 0.055)
    return np.rint(s * 255.0).astype(np.uint8)


def srgb8_to_linear(code: np.ndarray) -> np.ndarray:
    """The inverse of `to_srgb8` for codes 0..255 (float64 linear values)."""
    s = np.asarray(code, np.float64) / 255.0
    return np.where(s <= 0.04045, s / 12.92, ((s + 0.055) / 1.055) ** 2.4)


#: Height of a panel's label bar in a sheet, pixels.
LABEL_HEIGHT = 20


def compose_sheet(panels: list[tuple[str, np.ndarray]], *, columns: int | None = None
                  ) -> np.ndarray:
    """Panels side by side, each under a label bar: (rows * (LABEL_HEIGHT + H),
    columns * W, 3) uint8. panels : (label, (H, W, 3) uint8) of one size. Up to 3 panels
    go in one row; more fill rows of 3 (or `columns`)."""
    if not panels:
        raise InputError("nothing to put on the sheet")
    h, w = panels[0][1].shape[:2]
    cols = columns or (len(panels) if len(panels) <= 3 else 3)
    rows = -(-len(panels) // cols)
    cell_h = h + LABEL_HEIGHT
    bar = to_srgb8(np.asarray(BACKDROP, np.float32) * 0.5)
    sheet = np.tile(bar, (rows * cell_h, cols * w, 1))
    for k, (label, img) in enumerate(panels):
        r, c = divmod(k, cols)
        y0, x0 = r * cell_h, c * w
        strip = sheet[y0:y0 + LABEL_HEIGHT, x0:x0 + w]
        strip[:] = draw_label(label, w, LABEL_HEIGHT, background=bar)
        sheet[y0 + LABEL_HEIGHT:y0 + cell_h, x0:x0 + w] = img
    return sheet


def draw_label(text: str, width: int, height: int, *,
               background: np.ndarray | None = None) -> np.ndarray:
    """A (height, width, 3) uint8 strip with `text` in light grey at its left.

    Uses OpenImageIO's render_text with its bundled DroidSans font when that works,
    else the built-in 5 x 7 bitmap font (`bitmap_text`), so a sheet never needs a font
    file from the system.
    """
    bg = np.zeros(3, np.uint8) if background is None else np.asarray(background, np.uint8)
    strip = np.tile(bg, (height, width, 1)).astype(np.float64)
    ink = np.array([222, 222, 222], np.float64)
    cover = _oiio_text(text, width, height)
    if cover is None:
        cover = bitmap_text(text, width, height)
    a = cover[..., None]
    return np.rint(strip * (1.0 - a) + ink * a).astype(np.uint8)


def _oiio_text(text: str, width: int, height: int) -> np.ndarray | None:
    """(height, width) float coverage of `text` drawn by OIIO, or None if it cannot."""
    try:
        import OpenImageIO as oiio

        buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 1, oiio.FLOAT))
        size = max(8, height - 7)
        ok = oiio.ImageBufAlgo.render_text(buf, 6, height - 6, text, size, "DroidSans",
                                           (1.0,))
        if not ok:
            return None
        cover = np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(height, width)
    except Exception:  # no OIIO text support in this build: use the bitmap font
        return None
    return np.clip(cover, 0.0, 1.0) if text.strip() == "" or cover.max() > 0 else None


def bitmap_text(text: str, width: int, height: int, scale: int = 2) -> np.ndarray:
    """(height, width) float coverage (0 or 1) of `text` in the built-in 5 x 7 font,
    upper case, each font pixel `scale` x `scale` pixels, 1 font pixel between glyphs,
    vertically centred, starting 6 pixels from the left; clipped at the right."""
    out = np.zeros((height, width), np.float64)
    glyph_h, glyph_w = 7 * scale, 5 * scale
    y0 = max(0, (height - glyph_h) // 2)
    x = 6
    for ch in text.upper():
        rows = _FONT.get(ch, _FONT["?"])
        bits = np.array([[int(b) for b in row] for row in rows], np.float64)
        big = np.kron(bits, np.ones((scale, scale)))
        x1 = min(width, x + glyph_w)
        y1 = min(height, y0 + glyph_h)
        if x1 <= x:
            break
        out[y0:y1, x:x1] = np.maximum(out[y0:y1, x:x1], big[:y1 - y0, :x1 - x])
        x += glyph_w + scale
    return out


def _font(spec: str) -> dict[str, tuple[str, ...]]:
    table = {}
    for line in spec.strip().splitlines():
        ch, rows = line[0], line[2:].split()
        table[ch] = tuple(rows)
    table[" "] = ("00000",) * 7
    return table


#: 5 x 7 glyphs: character, then its 7 rows top to bottom (1 = ink).
_FONT = _font("""
A 01110 10001 10001 11111 10001 10001 10001
B 11110 10001 10001 11110 10001 10001 11110
C 01110 10001 10000 10000 10000 10001 01110
D 11110 10001 10001 10001 10001 10001 11110
E 11111 10000 10000 11110 10000 10000 11111
F 11111 10000 10000 11110 10000 10000 10000
G 01110 10001 10000 10111 10001 10001 01111
H 10001 10001 10001 11111 10001 10001 10001
I 01110 00100 00100 00100 00100 00100 01110
J 00111 00010 00010 00010 00010 10010 01100
K 10001 10010 10100 11000 10100 10010 10001
L 10000 10000 10000 10000 10000 10000 11111
M 10001 11011 10101 10101 10001 10001 10001
N 10001 10001 11001 10101 10011 10001 10001
O 01110 10001 10001 10001 10001 10001 01110
P 11110 10001 10001 11110 10000 10000 10000
Q 01110 10001 10001 10001 10101 10010 01101
R 11110 10001 10001 11110 10100 10010 10001
S 01111 10000 10000 01110 00001 00001 11110
T 11111 00100 00100 00100 00100 00100 00100
U 10001 10001 10001 10001 10001 10001 01110
V 10001 10001 10001 10001 10001 01010 00100
W 10001 10001 10001 10101 10101 10101 01010
X 10001 10001 01010 00100 01010 10001 10001
Y 10001 10001 01010 00100 00100 00100 00100
Z 11111 00001 00010 00100 01000 10000 11111
0 01110 10001 10011 10101 11001 10001 01110
1 00100 01100 00100 00100 00100 00100 01110
2 01110 10001 00001 00010 00100 01000 11111
3 11111 00010 00100 00010 00001 10001 01110
4 00010 00110 01010 10010 11111 00010 00010
5 11111 10000 11110 00001 00001 10001 01110
6 00110 01000 10000 11110 10001 10001 01110
7 11111 00001 00010 00100 01000 01000 01000
8 01110 10001 10001 01110 10001 10001 01110
9 01110 10001 10001 01111 00001 00010 01100
. 00000 00000 00000 00000 00000 01100 01100
, 00000 00000 00000 00000 01100 00100 01000
: 00000 01100 01100 00000 01100 01100 00000
- 00000 00000 00000 11111 00000 00000 00000
= 00000 00000 11111 00000 11111 00000 00000
( 00010 00100 01000 01000 01000 00100 00010
) 01000 00100 00010 00010 00010 00100 01000
/ 00000 00001 00010 00100 01000 10000 00000
% 11000 11001 00010 00100 01000 10011 00011
? 01110 10001 00001 00010 00100 00000 00100
""")


# ------------------------------------------------------------------------------------------
# the whole preview
# ------------------------------------------------------------------------------------------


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
    from .imagefile import write_image

    p = Path(path)
    if p.suffix.lower() != ".png":
        raise InputError("a preview is written as PNG; give a path ending in .png", p)
    meta = {"oiio:ColorSpace": "sRGB"}
    if info:
        meta["bakecli:preview"] = json.dumps(info, sort_keys=True, separators=(",", ":"))
    return write_image(p, np.ascontiguousarray(image, np.uint8), meta)
