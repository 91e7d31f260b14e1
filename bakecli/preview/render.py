"""render.py: the renderer of a preview's modes: primary rays, normal mapping, parallax.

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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..mesh.meshio import MeshArrays
from ..settings import PREVIEW_MODES as MODES
from .camera import Camera
from .color import to_srgb8
from .light import Shading, shade
from .maps import PreviewMaps

if TYPE_CHECKING:
    from ..frames import LowFrames


#: Modes that need a height map.
HEIGHT_MODES = ("parallax", "pom", "displacement")


#: Lower bound of the view vector's component along the surface normal in the parallax
#: modes (about 84 degrees from the normal): keeps the UV offset finite at grazing angles.
MIN_VIEW_COS = 0.1


#: Default tessellation of the displacement mode: edges this many pixels long at the
#: distance of the bounding sphere's centre.
DISPLACE_EDGE_PIXELS = 2.0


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
            from ..shading import interpolate, normalize_rows

            n = normalize_rows(interpolate(s.normal, face, bary))
        else:
            n = self._mapped_normals(mode, face, bary, view)
        return self._compose(hit, shade(n, view, self.light, self.shading,
                                        self._map_at(self.maps.ao, face, bary),
                                        self._map_at(self.maps.base, face, bary)))

    def _map_at(self, image: np.ndarray | None, face: np.ndarray, bary: np.ndarray
                ) -> np.ndarray | None:
        """A map (the ao map, the base colours) at the hits' uv (bilinear, repeat), or
        None without one."""
        from ..displace import sample_bilinear
        from ..shading import interpolate

        if image is None:
            return None
        assert self._uv is not None
        uv = interpolate(self._uv.uv, face, bary).astype(np.float64)
        return sample_bilinear(image, uv).astype(np.float64)

    def _hits_low(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._low_hits is None:
            from ..frames import low_frames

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
        from ..raycast import HighScene

        scene = HighScene(mesh.positions, mesh.faces)
        tmax = np.full(len(self.dirs), self.far, np.float32)
        hits = scene.cast(self.origins, self.dirs, tmax)
        hit = hits.face >= 0
        bary = np.stack([hits.u[hit], hits.v[hit]], axis=1)
        return hits.face[hit], bary, hit

    def _render_mesh(self, mesh: MeshArrays) -> Render:
        """A mesh shaded with its own normals (the file's, else angle-weighted smooth)."""
        from ..normals import vertex_normals
        from ..shading import interpolate, normalize_rows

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
            from ..displace import displace_mesh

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
        from ..displace import sample_bilinear
        from ..shading import interpolate, normalize_rows, tangent_to_object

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
        from ..shading import interpolate, normalize_rows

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
        from ..displace import sample_bilinear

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
        from ..udim import value_span

        lo, hi = (v * self.height_scale for v in value_span(self.maps.height))
        z_top, z_bot = max(lo, hi), min(lo, hi)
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
