"""raycast.py: cast rays at the high-poly with Embree (embreex) and report the hits.

The high-poly is held in float32, shifted so its bounding-box centre is the origin
(float32 has 24 bits of mantissa: a model 1000 units from the origin would otherwise
lose its sub-millimetre detail). Ray origins are shifted the same way; distances are
unchanged by a shift.

Embree's hit barycentrics (u, v) weight the triangle's corners as
``(1 - u - v) * p0 + u * p1 + v * p2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Rays per embree call: large enough that per-call overhead stays under 2%, small enough
#: to stay in cache and to interleave threads.
CHUNK = 32768
#: How many surfaces a ray may pass through when it is looking past back faces or for the
#: nearest hit (`cast_selected`). Bounded, so a degenerate scene cannot loop forever.
MAX_LAYERS = 8


@dataclass
class Hits:
    """Per-ray results. face is -1 where the ray missed (then t, u, v are meaningless).

    face : (n,) int64 index into the high-poly's faces.
    t : (n,) float32 distance from the origin along the unit direction, object units.
    u, v : (n,) float32 Embree barycentrics of the hit.
    backface : (n,) bool, the hit face's geometric normal points along the ray.
    started_inside : how many rays met a back face first (under the front rule they are
        traced on past it, so `backface` counts only those that found no front face).
    """

    face: np.ndarray
    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    backface: np.ndarray
    started_inside: int = 0


#: The hit rules `HighScene.cast` applies in one traversal (see embree.trace_rule).
RULES = {"first": 0, "front": 1}


class HighScene:
    """An Embree scene over one set of high-poly triangles, built once and reused.

    Parameters
    ----------
    positions : (V, 3) float, object units.
    faces : (F, 3) int.
    face_ids : (F,) int, what to report as the hit face (e.g. the index in a bigger mesh);
        defaults to 0..F-1.
    """

    def __init__(self, positions: np.ndarray, faces: np.ndarray,
                 face_ids: np.ndarray | None = None, center: np.ndarray | None = None,
                 quality: str = "medium") -> None:
        from . import embree

        if center is None:
            center = scene_center(positions)
        self.center = np.asarray(center, np.float64)
        verts = np.ascontiguousarray(positions - self.center, dtype=np.float32)
        tris = np.ascontiguousarray(faces, dtype=np.int32)
        self.face_ids = (np.arange(len(faces)) if face_ids is None else np.asarray(face_ids))
        self._identity = _is_identity(self.face_ids)
        self.n_faces = len(faces)
        self._verts, self._tris = verts, tris
        self._face_normals_cache: np.ndarray | None = None
        #: how far past a passed surface a ray goes on, object units
        self.eps = 1e-5 * max(1.0, float(np.abs(verts).max()) if len(verts) else 1.0)
        self._direct = None
        self._scene = None
        if not len(tris):
            return
        if embree.available():
            # shared buffers, rays traced by a compiled loop without the GIL
            self._direct = embree.Scene(verts, tris, quality=quality)
            return
        from embreex.mesh_construction import TriangleMesh
        from embreex.rtcore_scene import EmbreeScene

        # robust=True (RTC_SCENE_FLAG_ROBUST): without it a ray exactly through an edge
        # shared by two triangles can pass between them, which loses the texel or, worse,
        # bakes the layer behind (seen in 21 of 128 texel rays along the diagonal of a
        # flat grid). It costs ~10% of the ray casting time (117k-triangle crate).
        self._scene = EmbreeScene(robust=True)
        TriangleMesh(self._scene, verts, tris)
        # commit the BVH now, on one thread, before rays run concurrently
        probe = np.zeros((1, 3), np.float32)
        self._scene.run(probe, np.array([[0, 0, 1]], np.float32), output=1)

    @property
    def direct(self):
        """The `embree.Scene` traced directly by compiled loops, or None (the embreex
        fallback, or no triangles)."""
        return self._direct

    @property
    def identity_ids(self) -> bool:
        """True when Embree's primID is already the reported face index."""
        return self._identity

    @property
    def _face_normals(self) -> np.ndarray:
        """(F, 3) float32 unnormalised geometric normals, to tell back faces from front."""
        if self._face_normals_cache is None:
            from .normals import face_normals

            self._face_normals_cache = face_normals(
                self._verts.astype(np.float64), self._tris).astype(np.float32)
        return self._face_normals_cache

    def cast(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray, *,
             centered: bool = False, backfaces: bool = True, single: bool = False,
             rule: str = "first") -> Hits:
        """The hit of each ray within [0, tmax] that `rule` chooses: "first" (the first
        surface met) or "front" (the first met from the front; see embree.trace_rule).
        origins/dirs (n, 3), dirs unit length.

        centered : the origins are already minus `self.center` (float32, as raygen makes
            them), which saves a copy.
        backfaces : compute `Hits.backface` (the direct binding always does, from
            Embree's geometric normal; the embreex fallback only when asked).
        single : trace each ray alone (`rtcIntersect1`) instead of in packets: the
            reference the packets are tested against (the same hits, slower). embreex's
            own API, the fallback, always traces rays alone.
        """
        n = len(origins)
        face = np.full(n, -1, dtype=np.int64)
        t = np.zeros(n, np.float32)
        u = np.zeros(n, np.float32)
        v = np.zeros(n, np.float32)
        back = np.zeros(n, bool)
        if self.n_faces == 0 or n == 0:
            return Hits(face, t, u, v, back)
        org = np.ascontiguousarray(origins if centered else origins - self.center,
                                   dtype=np.float32)
        dirs32 = np.ascontiguousarray(dirs, dtype=np.float32)
        tmax32 = np.ascontiguousarray(tmax, dtype=np.float32)
        if self._direct is not None:
            prim = np.empty(n, np.int64)
            inside = self._direct.intersect(org, dirs32, np.zeros(n, np.float32), tmax32,
                                            prim, t, u, v, back, rule=RULES[rule],
                                            eps=self.eps, single=single)
            face = prim if self._identity else np.where(
                prim >= 0, self.face_ids[np.maximum(prim, 0)], -1)
            return Hits(face, t, u, v, back, inside)
        self._cast_embreex(org, dirs32, tmax32, face, t, u, v)
        if not (backfaces or rule == "front"):
            return Hits(face, t, u, v, back)
        back = self._backfacing(face, dirs32)
        if rule != "front":
            return Hits(face, t, u, v, back, int(back.sum()))
        return self._front_embreex(org, dirs32, tmax32, Hits(face, t, u, v, back))

    def _backfacing(self, face: np.ndarray, dirs32: np.ndarray) -> np.ndarray:
        """(n,) bool: the hit face's geometric normal points along the ray."""
        back = np.zeros(len(face), bool)
        hit = face >= 0
        local = face if self._identity else np.searchsorted(self.face_ids, face)
        fn = self._face_normals[local[hit]]
        back[hit] = np.einsum("ij,ij->i", fn, dirs32[hit]) > 0
        return back

    def _front_embreex(self, org, dirs32, tmax32, first: Hits) -> Hits:
        """The front rule over embreex's API: rays whose hit is a back face are cast on
        from just past it (embreex has no tnear: from a moved origin), as
        embree.trace_rule does; those that find no front face keep `first`."""
        from .embree import MAX_BACK_LAYERS

        out = Hits(first.face.copy(), first.t.copy(), first.u.copy(), first.v.copy(),
                   first.backface.copy(), int(first.backface.sum()))
        active = np.flatnonzero(first.backface)
        start = first.t[active].astype(np.float64) + self.eps
        for _ in range(MAX_BACK_LAYERS):
            if not len(active):
                break
            o = (org[active] + dirs32[active] * start[:, None]).astype(np.float32)
            n = len(active)
            face, t = np.full(n, -1, np.int64), np.zeros(n, np.float32)
            u, v = np.zeros(n, np.float32), np.zeros(n, np.float32)
            self._cast_embreex(o, dirs32[active],
                               np.maximum(tmax32[active] - start, 0).astype(np.float32),
                               face, t, u, v)
            back = self._backfacing(face, dirs32[active])
            front = (face >= 0) & ~back
            idx = active[front]
            out.face[idx], out.t[idx] = face[front], (start[front] + t[front]).astype(np.float32)
            out.u[idx], out.v[idx], out.backface[idx] = u[front], v[front], False
            go_on = back
            start = start[go_on] + t[go_on] + self.eps
            active = active[go_on]
        return out

    def _cast_embreex(self, org, dirs32, tmax32, face, t, u, v) -> None:
        """The fallback: embreex's own API, in chunks; fills face/t/u/v in place."""
        n = len(org)
        for s in range(0, n, CHUNK):
            e = min(n, s + CHUNK)
            r = self._scene.run(org[s:e], dirs32[s:e], dists=tmax32[s:e], output=1)
            prim = r["primID"]
            hit = prim >= 0
            face[s:e] = np.where(hit, self.face_ids[np.maximum(prim, 0)], -1)
            t[s:e] = r["tfar"]
            u[s:e] = r["u"]
            v[s:e] = r["v"]

    def cast_selected(
        self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray, *,
        skip_backfaces: bool = False, nearest_to: np.ndarray | None = None,
        centered: bool = False, backfaces: bool = True,
    ) -> Hits:
        """Cast with hit selection.

        skip_backfaces : a hit on a face seen from behind is passed through.
        nearest_to : (n,) float32, the distance along each ray of the low-poly surface;
            when given, of all accepted hits within [0, tmax] the one nearest to it wins
            (the `--hit nearest` rule) instead of the first one.
        Rays are re-cast from just past a rejected or recorded hit, at most MAX_LAYERS
        times.
        """
        if not skip_backfaces and nearest_to is None:
            return self.cast(origins, dirs, tmax, centered=centered, backfaces=backfaces)
        n = len(origins)
        best = Hits(np.full(n, -1, np.int64), np.zeros(n, np.float32), np.zeros(n, np.float32),
                    np.zeros(n, np.float32), np.zeros(n, bool))
        best_err = np.full(n, np.inf)
        start = np.zeros(n, np.float64)  # distance already travelled along the ray
        active = np.arange(n)
        eps = self.eps
        for _ in range(MAX_LAYERS):
            if len(active) == 0:
                break
            o = origins[active] + dirs[active] * start[active, None]
            h = self.cast(o, dirs[active], np.maximum(tmax[active] - start[active], 0),
                          centered=centered)
            hit = h.face >= 0
            t_total = start[active] + h.t
            ok = hit & ~(skip_backfaces & h.backface)
            if nearest_to is None:
                take = ok
            else:
                err = np.abs(t_total - nearest_to[active])
                take = ok & (err < best_err[active])
                best_err[active[take]] = err[take]
            idx = active[take]
            best.face[idx] = h.face[take]
            best.t[idx] = t_total[take]
            best.u[idx] = h.u[take]
            best.v[idx] = h.v[take]
            best.backface[idx] = h.backface[take]
            # first-hit mode stops at the first accepted hit; nearest mode keeps going
            go_on = hit & (~ok if nearest_to is None else np.ones_like(ok))
            start[active[go_on]] = t_total[go_on] + eps
            active = active[go_on]
        return best


def scene_center(positions: np.ndarray) -> np.ndarray:
    """The bounding-box centre of `positions` (the shift that keeps float32 precise)."""
    if len(positions) == 0:
        return np.zeros(3)
    return (positions.min(axis=0) + positions.max(axis=0)) * 0.5


def _is_identity(ids: np.ndarray) -> bool:
    return len(ids) == 0 or (ids[0] == 0 and ids[-1] == len(ids) - 1)
