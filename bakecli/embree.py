"""embree.py: the Embree 4 library that embreex bundles, called directly.

Why not only embreex's Python API: its `TriangleMesh` copies the mesh element by element
(0.7 s for 1.3M triangles), and each `run()` call returns fresh numpy arrays that the
baker then has to copy and index while holding the GIL. Here the high-poly's float32
vertex and uint32 index arrays are *shared* with Embree (no copy), and rays are traced
by numba kernels that call Embree's packet intersection (below) without the GIL, so the
cast runs on every core at the speed of native Embree. embreex stays the package that
ships and loads Embree; if its bundled library cannot be found (another wheel layout),
callers fall back to embreex's API (`available()` is False).

Rays are traced in packets of W = 16 (`rtcIntersect16`) on CPUs with AVX-512, else 8
(`rtcIntersect8`), without RTC_RAY_QUERY_FLAG_COHERENT. Embree's coherent packet
traversal loses hits: on a 192-triangle torus baked onto a rippled 262k-triangle torus
(512x512, 1 sample) 1,572 of 252,004 rays missed with the flag in 16-wide packets and 0
without it, and with 40% ray distances some coherent rays returned a surface behind the
one they should have hit (t 2.25 where a ray traced alone hits at t 1.54). A coherent
hit can be wrong, so re-tracing only the missed lanes would not make it right.
Incoherent packets hit exactly what `rtcIntersect1` hits, ray by ray (same primitive,
same t, u, v; tests/test_single_ray.py). The packet is RTCRayHitW in
structure-of-arrays layout, aligned to 4W bytes: field k of lane j is 32-bit word W k +
j, with fields 0-2 org, 3 tnear, 4-6 dir, 7 time, 8 tfar, 9 mask, 10 id, 11 flags, 12-14
Ng, 15 u, 16 v, 17 primID, 18 geomID, 19 instID[0] (then instPrimID where the library has
it). A single ray's RTCRayHit is the same layout with W = 1.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import threading
import time

import numpy as np

from ._numba import device, njit

_FORMAT_UINT3 = 0x5003
_FORMAT_FLOAT3 = 0x9003
_BUFFER_INDEX = 0
_BUFFER_VERTEX = 1
_GEOMETRY_TRIANGLE = 0
#: RTC_SCENE_FLAG_ROBUST: watertight traversal. Without it a ray exactly through an edge
#: shared by two triangles can slip between them (21 of 128 texel rays along the diagonal
#: of a flat grid did), losing the texel or baking the layer behind.
_SCENE_FLAG_ROBUST = 1 << 2
BUILD_QUALITY = {"low": 0, "medium": 1, "high": 2}

_lock = threading.Lock()
_api: dict | None = None


def _library_path() -> str | None:
    try:
        import embreex
    except ImportError:
        return None
    base = os.path.dirname(os.path.abspath(embreex.__file__))
    patterns = [os.path.join(base, "..", "embreex.libs", "libembree4*"),
                os.path.join(base, ".dylibs", "libembree4*"), os.path.join(base, "libembree4*"),
                os.path.join(base, "..", "embreex.libs", "embree4*.dll")]
    for pattern in patterns:
        found = sorted(glob.glob(pattern))
        if found:
            return found[0]
    return None


def _load() -> dict | None:
    """The ctypes functions of the bundled Embree, loaded once (None if unavailable)."""
    global _api
    with _lock:
        if _api is not None:
            return _api or None
        path = _library_path()
        if path is None:
            _api = {}
            return None
        # embreex loads the same library (and TBB) first, so its dependencies resolve
        import embreex.rtcore_scene  # noqa: F401

        lib = ctypes.CDLL(path)
        # the compiled ray loop calls rtcIntersect8 by symbol name (so numba can cache it)
        import llvmlite.binding
        from numba import types

        llvmlite.binding.load_library_permanently(path)
        global _rtc_intersect1, _rtc_intersect8, _rtc_intersect16
        signature = types.void(types.uintp, types.uintp, types.uintp, types.uintp)
        _rtc_intersect1 = types.ExternalFunction(
            "rtcIntersect1", types.void(types.uintp, types.uintp, types.uintp))
        _rtc_intersect8 = types.ExternalFunction("rtcIntersect8", signature)
        _rtc_intersect16 = types.ExternalFunction("rtcIntersect16", signature)
        global _rtc_occluded1, _rtc_occluded8, _rtc_occluded16
        _rtc_occluded1 = types.ExternalFunction(
            "rtcOccluded1", types.void(types.uintp, types.uintp, types.uintp))
        _rtc_occluded8 = types.ExternalFunction("rtcOccluded8", signature)
        _rtc_occluded16 = types.ExternalFunction("rtcOccluded16", signature)
        if llvmlite.binding.address_of_symbol("clock_gettime"):  # C library: Linux, macOS
            global _clock_gettime
            _clock_gettime = types.ExternalFunction(
                "clock_gettime", types.intc(types.intc, types.uintp))
        P = ctypes.c_size_t  # pointers travel as integers: numba passes them as intp

        def fn(name: str, res, *args):
            f = getattr(lib, name)
            f.restype = res
            f.argtypes = list(args)
            return f

        api = {
            "new_device": fn("rtcNewDevice", P, ctypes.c_char_p),
            "new_scene": fn("rtcNewScene", P, P),
            "release_scene": fn("rtcReleaseScene", None, P),
            "new_geometry": fn("rtcNewGeometry", P, P, ctypes.c_int),
            "shared_buffer": fn("rtcSetSharedGeometryBuffer", None, P, ctypes.c_int,
                                ctypes.c_uint, ctypes.c_int, P, P, P, P),
            "commit_geometry": fn("rtcCommitGeometry", None, P),
            "attach_geometry": fn("rtcAttachGeometry", ctypes.c_uint, P, P),
            "release_geometry": fn("rtcReleaseGeometry", None, P),
            "build_quality": fn("rtcSetSceneBuildQuality", None, P, ctypes.c_int),
            "scene_flags": fn("rtcSetSceneFlags", None, P, ctypes.c_int),
            "commit_scene": fn("rtcCommitScene", None, P),
            "device_error": fn("rtcGetDeviceError", ctypes.c_int, P),
        }
        api["device"] = api["new_device"](None)
        if not api["device"]:
            _api = {}
            return None
        _api = api
        return api


def available() -> bool:
    """True when the bundled Embree library can be called directly."""
    return _load() is not None


def clock_available() -> bool:
    """True when compiled loops can time themselves (`monotonic_seconds`)."""
    return _load() is not None and _clock_gettime is not None


class Scene:
    """A committed Embree scene over one triangle mesh, sharing our arrays (no copy).

    positions (V, 3) float, already shifted (float32 is taken as given); faces (F, 3)
    int. `quality` is Embree's BVH build quality: "medium" builds fast, "high" builds a
    better tree (~2x the build time) that traces faster; worth it for many rays.
    """

    def __init__(self, positions: np.ndarray, faces: np.ndarray, quality: str = "medium"):
        api = _load()
        if api is None:
            raise RuntimeError("the Embree library bundled with embreex was not found")
        self._api = api
        n_v = len(positions)
        # Embree reads vertices with 16-byte loads: pad the buffer by one float
        self._verts = np.zeros(n_v * 3 + 1, np.float32)
        self._verts[: n_v * 3] = np.asarray(positions, np.float32).ravel()
        self._faces = np.ascontiguousarray(faces, dtype=np.uint32)
        dev = api["device"]
        self.handle = api["new_scene"](dev)
        geom = api["new_geometry"](dev, _GEOMETRY_TRIANGLE)
        api["shared_buffer"](geom, _BUFFER_VERTEX, 0, _FORMAT_FLOAT3,
                             self._verts.ctypes.data, 0, 12, n_v)
        api["shared_buffer"](geom, _BUFFER_INDEX, 0, _FORMAT_UINT3,
                             self._faces.ctypes.data, 0, 12, len(self._faces))
        api["commit_geometry"](geom)
        api["attach_geometry"](self.handle, geom)
        api["release_geometry"](geom)
        api["build_quality"](self.handle, BUILD_QUALITY[quality])
        api["scene_flags"](self.handle, _SCENE_FLAG_ROBUST)
        api["commit_scene"](self.handle)  # builds the BVH, on all cores (TBB)
        err = api["device_error"](dev)
        if err != 0:
            raise RuntimeError(f"Embree error {err} building the scene")

    def __del__(self) -> None:
        handle = getattr(self, "handle", 0)
        if handle:
            self._api["release_scene"](handle)
            self.handle = 0

    def intersect(self, origins: np.ndarray, dirs: np.ndarray, tnear: np.ndarray,
                  tfar: np.ndarray, prim: np.ndarray, t: np.ndarray, u: np.ndarray,
                  v: np.ndarray, back: np.ndarray, *, rule: int = 0, eps: float = 0.0,
                  single: bool = False) -> int:
        """The hit of each ray in (tnear, tfar] that `rule` chooses (RULE_FIRST or
        RULE_FRONT, see `trace_rule`; eps, object units, is how far past a passed back
        face the ray goes on), written into prim (-1 = miss), t, u, v and back (the hit
        is on a back face). Returns how many rays met a back face first.

        origins, dirs (n, 3) float32 (dirs unit); tnear, tfar (n,) float32. single: each
        ray traced alone (rtcIntersect1), the reference the packets are tested against.
        Runs without the GIL: call it from several threads on disjoint slices.
        """
        W = 1 if single else packet_width()
        return _intersect_loop(self.handle, W, origins, dirs, tnear, tfar, prim, t, u, v,
                               back, rule, np.float32(eps), *packet_buffers(W))


_rtc_intersect1 = None
_rtc_intersect8 = None  # numba ExternalFunctions, bound by symbol name in _load()
_rtc_intersect16 = None
_rtc_occluded1 = None  # rtcOccluded*: the same packets, answering only "blocked?"
_rtc_occluded8 = None
_rtc_occluded16 = None
_clock_gettime = None  # the C library's, for timing the ray stage inside compiled loops
#: The C library's CLOCK_MONOTONIC (1 on Linux, 6 on macOS).
_CLOCK_MONOTONIC = getattr(time, "CLOCK_MONOTONIC", 1)

#: RTCIntersectArguments.flags: RTC_RAY_QUERY_FLAG_INCOHERENT (0). Not
#: RTC_RAY_QUERY_FLAG_COHERENT (1 << 16), which loses hits (see the module docstring).
_QUERY_FLAGS = 0
#: RTC_FEATURE_FLAG_ALL, in RTCIntersectArguments.feature_mask (what
#: rtcInitIntersectArguments sets)
_FEATURE_FLAG_ALL = 0xFFFFFFFF


@functools.lru_cache(maxsize=1)
def packet_width() -> int:
    """Rays per Embree packet: 16 where the CPU has AVX-512, else 8.

    Incoherent packets (see the module docstring), measured on the bench rays at 1024 x
    1024, 4 samples (1.3M-triangle high-poly, one thread, AVX-512 CPU, a shared machine:
    best of 5): 16-wide 3.0 Mrays/s, 8-wide 3.3, rays one by one (rtcIntersect1) 3.1;
    the coherent 16-wide packets used before ran at 4.8 and lost hits. 16 is kept: the
    widths are within the machine's noise. A CPU without AVX-512 has no 16-wide vectors,
    so it gets 8.
    """
    try:
        import llvmlite.binding

        if llvmlite.binding.get_host_cpu_features().get("avx512f"):
            return 16
    except Exception:  # an unknown host: the width every x86-64 Embree build runs well
        pass
    return 8


@njit(cache=True, nogil=True)
def _intersect_loop(handle, W, origins, dirs, tnear, tfar, prim, t, u, v, back, rule,
                    eps, rf, ru, valid, args, lane_tmax, kept_words, kept,
                    lane_back):  # pragma: no cover
    n = origins.shape[0]
    first_back = 0
    for s in range(0, n, W):
        m = min(W, n - s)
        for j in range(m):
            i = s + j
            set_ray(rf, ru, valid, W, j, origins[i, 0], origins[i, 1], origins[i, 2],
                    dirs[i, 0], dirs[i, 1], dirs[i, 2], tnear[i], tfar[i])
            lane_tmax[j] = tfar[i]
        first_back += trace_rule(handle, W, m, rf, ru, valid, args, rule, eps, lane_tmax,
                                 kept_words, kept, lane_back)
        for j in range(m):
            prim[s + j], t[s + j], u[s + j], v[s + j] = lane_hit(rf, ru, W, j)
            back[s + j] = lane_back[j]
    return first_back


@device
def set_ray(rf, ru, valid, W, j, ox, oy, oz, dx, dy, dz, tnear, tfar):  # pragma: no cover
    """Put a ray (origin, unit direction, [tnear, tfar]) into lane j of a packet."""
    valid[j] = -1
    rf[j] = ox
    rf[W + j] = oy
    rf[2 * W + j] = oz
    rf[3 * W + j] = tnear
    rf[4 * W + j] = dx
    rf[5 * W + j] = dy
    rf[6 * W + j] = dz
    rf[7 * W + j] = 0.0  # time
    rf[8 * W + j] = tfar
    ru[9 * W + j] = 0xFFFFFFFF  # mask: every geometry
    ru[10 * W + j] = 0  # id
    ru[11 * W + j] = 0  # flags
    ru[18 * W + j] = 0xFFFFFFFF  # geomID: no hit yet
    ru[19 * W + j] = 0xFFFFFFFF  # instID[0]


@device
def set_origin(rf, ru, W, ox, oy, oz, tnear):  # pragma: no cover
    """Put one origin and tnear into every lane of a packet, with the fields `set_ray`
    writes that no query changes (time, mask, id, flags): a packet of rays from one
    point then needs only `set_direction` per ray."""
    for j in range(W):
        rf[j] = ox
        rf[W + j] = oy
        rf[2 * W + j] = oz
        rf[3 * W + j] = tnear
        rf[7 * W + j] = 0.0  # time
        ru[9 * W + j] = 0xFFFFFFFF  # mask: every geometry
        ru[10 * W + j] = 0  # id
        ru[11 * W + j] = 0  # flags


@device
def set_direction(rf, ru, W, j, dx, dy, dz, tfar):  # pragma: no cover
    """Lane j's unit direction and tfar, and no hit yet, in a packet whose origins
    `set_origin` wrote (an occlusion query overwrites tfar, an intersection tfar and
    the hit)."""
    rf[4 * W + j] = dx
    rf[5 * W + j] = dy
    rf[6 * W + j] = dz
    rf[8 * W + j] = tfar
    ru[18 * W + j] = 0xFFFFFFFF  # geomID: no hit yet
    ru[19 * W + j] = 0xFFFFFFFF  # instID[0]


@device
def trace_packet(handle, W, m, rf, valid, args):  # pragma: no cover
    """Trace the first m lanes of a packet (the others are switched off)."""
    for j in range(m, W):
        valid[j] = 0
    trace_valid(handle, W, rf, valid, args)


@device
def trace_valid(handle, W, rf, valid, args):  # pragma: no cover
    """Trace the lanes of a packet that `valid` switches on (-1). A packet of W = 1 is
    one RTCRayHit, traced alone by rtcIntersect1 when its lane is on."""
    vptr, ptr, aptr = valid.ctypes.data, rf.ctypes.data, args.ctypes.data
    if W == 16:
        _rtc_intersect16(vptr, handle, ptr, aptr)
    elif W == 8:
        _rtc_intersect8(vptr, handle, ptr, aptr)
    elif valid[0] != 0:
        _rtc_intersect1(handle, ptr, aptr)


@device
def occluded_valid(handle, W, rf, valid, args):  # pragma: no cover
    """Occlusion queries for the lanes of a packet that `valid` switches on (-1), in the
    ray layout of `set_ray` (RTCRayW: the first 12 fields; RTCOccludedArguments have the
    layout of the intersect arguments, `packet_buffers`' args). Afterwards a lane's tfar
    (word 8 W + j) is -inf where something lies in [tnear, tfar] (`lane_occluded`)."""
    vptr, ptr, aptr = valid.ctypes.data, rf.ctypes.data, args.ctypes.data
    if W == 16:
        _rtc_occluded16(vptr, handle, ptr, aptr)
    elif W == 8:
        _rtc_occluded8(vptr, handle, ptr, aptr)
    elif valid[0] != 0:
        _rtc_occluded1(handle, ptr, aptr)


@device
def lane_occluded(rf, W, j):  # pragma: no cover
    """True when lane j's occlusion query found geometry (Embree sets tfar to -inf)."""
    return rf[8 * W + j] < 0.0


@device
def monotonic_seconds(clock):  # pragma: no cover - compiled
    """Seconds on the monotonic clock, read into `clock` (2 int64: s, ns), from a
    compiled loop (numba has no clock of its own); about 20 ns a call."""
    _clock_gettime(_CLOCK_MONOTONIC, clock.ctypes.data)
    return clock[0] + clock[1] * 1e-9


@device
def lane_hit(rf, ru, W, j):  # pragma: no cover
    """Lane j's hit after tracing: (primID, or -1 for a miss; t, u, v). Every field is
    read whether or not the ray hit (see shading.sample_frame on branches in device
    functions)."""
    hit = ru[18 * W + j] != 0xFFFFFFFF
    prim = np.int64(ru[17 * W + j])
    t = rf[8 * W + j]
    u = rf[15 * W + j]
    v = rf[16 * W + j]
    zero = np.float32(0.0)
    return (prim if hit else -1), (t if hit else zero), (u if hit else zero), (
        v if hit else zero)


#: How many surfaces the front rule passes on one ray before it gives up (it then
#: keeps the ray's first hit). Bounded, so a degenerate scene cannot loop forever.
MAX_BACK_LAYERS = 8
#: RULE_FIRST: the first surface the ray meets. RULE_FRONT: the first one it meets from
#: the front (see `trace_rule`).
RULE_FIRST = 0
RULE_FRONT = 1


@device
def lane_backface(rf, ru, W, j):  # pragma: no cover
    """True when lane j hit a face from behind: Embree's geometric normal Ng (the
    counter-clockwise normal, unnormalised) points along the ray (dot > 0)."""
    d = (rf[12 * W + j] * rf[4 * W + j] + rf[13 * W + j] * rf[5 * W + j]
         + rf[14 * W + j] * rf[6 * W + j])
    return ru[18 * W + j] != 0xFFFFFFFF and d > 0.0


def packet_buffers(W: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                   np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Buffers for one packet of W rays, allocated by numpy and passed to the kernels:
    (rf, ru, valid, args, lane_tmax, kept_words, kept, lane_back).

    rf, ru: the RTCRayHitW as float32 and uint32 views of the same words. It is
    structure-of-arrays, aligned to 4W bytes: 12 ray fields of W lanes (org xyz, tnear,
    dir xyz, time, tfar, mask, id, flags), then the hit (Ng xyz, u, v, primID, geomID,
    instID, ...), each field W consecutive 32-bit words. valid: the lane mask (-1
    active, 0 idle), aligned alike. args: the RTCIntersectArguments (flags, feature mask,
    then null context/filter/intersect: incoherent). lane_tmax, kept_words, kept: what
    `trace_rule` keeps per lane (the ray's tmax, the words of its first back-face hit:
    tfar, Ng xyz, u, v, primID, geomID, and whether it has one); lane_back: whether the
    lane's hit is on a back face.

    Allocated here, not inside the kernels: numba compiles ``np.zeros`` once per element
    type and shape, about 1 s of a first bake for the tile kernel's buffers."""
    align = 4 * W
    buf = np.zeros(24 * W + W, np.float32)
    off = ((align - buf.ctypes.data % align) % align) // 4
    rf = buf[off: off + 22 * W]
    vbuf = np.zeros(2 * W, np.int32)
    voff = ((align - vbuf.ctypes.data % align) % align) // 4
    args = np.zeros(16, np.uint32)
    args[0] = _QUERY_FLAGS
    args[1] = _FEATURE_FLAG_ALL
    return (rf, rf.view(np.uint32), vbuf[voff: voff + W], args, np.zeros(W, np.float32),
            np.zeros((W, 8), np.uint32), np.zeros(W, np.bool_), np.zeros(W, np.bool_))


@device
def trace_rule(handle, W, m, rf, ru, valid, args, rule, eps, lane_tmax, kept_words,
               kept, back):  # pragma: no cover
    """Trace the first m lanes of a packet under a hit rule; afterwards each lane holds
    the hit the rule chose (read it with `lane_hit`) and back[j] says whether that hit is
    on a back face. Returns how many rays met a back face first (passed or kept).

    RULE_FIRST: the first hit. RULE_FRONT: the first hit on a front face. A ray whose
    hit is a back face started inside the high-poly (inside the other lip, the other
    foot, another shell): it is traced on from the same origin, its tnear just past that
    hit (t + eps, object units), to its tmax (`lane_tmax`), at most MAX_BACK_LAYERS
    times. A ray that finds no front face in reach keeps its first hit, a back face
    (back[j] True), so a high-poly with a few inward-wound faces still bakes there.
    """
    trace_packet(handle, W, m, rf, valid, args)
    first_back = 0
    for j in range(m):
        back[j] = lane_backface(rf, ru, W, j)
        if back[j]:
            first_back += 1
    if rule != RULE_FRONT or first_back == 0:
        return first_back
    for j in range(W):
        kept[j] = False
    for _ in range(MAX_BACK_LAYERS):
        again = False
        for j in range(W):
            valid[j] = 0
            if j < m and back[j]:
                if not kept[j]:
                    kept[j] = True
                    kept_words[j, 0] = ru[8 * W + j]
                    for k in range(7):
                        kept_words[j, 1 + k] = ru[(12 + k) * W + j]
                rf[3 * W + j] = rf[8 * W + j] + eps  # tnear: just past this hit
                rf[8 * W + j] = lane_tmax[j]
                ru[17 * W + j] = 0xFFFFFFFF
                ru[18 * W + j] = 0xFFFFFFFF
                ru[19 * W + j] = 0xFFFFFFFF
                valid[j] = -1
                again = True
        if not again:
            break
        trace_valid(handle, W, rf, valid, args)
        for j in range(m):
            back[j] = valid[j] != 0 and lane_backface(rf, ru, W, j)
    for j in range(m):
        # no front face in reach (a miss, or back faces to the last layer): the first hit
        if kept[j] and (ru[18 * W + j] == 0xFFFFFFFF or lane_backface(rf, ru, W, j)):
            ru[8 * W + j] = kept_words[j, 0]
            for k in range(7):
                ru[(12 + k) * W + j] = kept_words[j, 1 + k]
            back[j] = True
        else:
            back[j] = False
    return first_back


__all__ = ["MAX_BACK_LAYERS", "RULE_FIRST", "RULE_FRONT", "Scene", "available",
           "clock_available", "lane_backface", "lane_hit", "lane_occluded",
           "monotonic_seconds", "occluded_valid",
           "packet_buffers", "packet_width", "set_direction", "set_origin", "set_ray",
           "trace_packet", "trace_rule",
           "trace_valid"]
