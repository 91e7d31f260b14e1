"""secondary_bench.py: the secondary ray stage (ao) of a bake against raw Embree on the
same rays (`make bench`'s last table, or `python bench/secondary_bench.py`).

The bake: the bench pair (bench.py's workload) at SIZE x SIZE, 4 samples, `--maps ao
--ao-distance 0.5`, default --ao-rays, in this process (the library, maps kept whole),
best of 3; its figure is the secondary stage's seconds (CPU seconds / threads, as the
bake reports it). While it bakes, the hit samples each tile hands to
`secondary.shade_secondary` are recorded; from them the same occlusion rays are made
(`secondary.hit_basis`, `direction_table`, `onb`, `cosine_direction`, `texel_rotation`:
the bake's own functions; directions below the hit triangle's plane are left out, as the bake leaves
them out), packed into Embree packets before the clock starts, and traced with
rtcOccluded on the bake's threads, best of 3. ratio = raw seconds / the stage's seconds
(1 = the stage costs what Embree alone costs on its rays).
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numba
import numpy as np

from bakecli.embree import occluded_valid
from bakecli.secondary import (
    MAX_SAMPLES,
    cosine_direction,
    direction_table,
    hit_basis,
    onb,
    texel_rotation,
)

HERE = Path(__file__).resolve().parent
SIZE, SAMPLES, DISTANCE = 1024, 4, 0.5


@numba.njit(nogil=True)
def _emit(hits, texel, sample, hit_face, hit_u, hit_v, high_normals, face_normals,
          texel_base, n_rays, eps, table, origins, dirs):
    """The occlusion rays of the recorded hit samples, as the bake makes them."""
    m = 0
    for i in range(hits.shape[0]):
        px, py, pz, nx, ny, nz, gx, gy, gz = hit_basis(
            hits, i, hit_face[i], hit_u[i], hit_v[i], high_normals, face_normals)
        r1, cr, sr = texel_rotation(texel_base + texel[i])
        t0, t1, t2, b0, b1, b2 = onb(nx, ny, nz)
        for k in range(n_rays):
            u1, c, s = table[sample[i] * n_rays + k]
            dx, dy, dz = cosine_direction(u1, c, s, r1, cr, sr, t0, t1, t2, b0, b1, b2, nx,
                                          ny, nz)
            if dx * gx + dy * gy + dz * gz <= 0.0:
                continue
            origins[m, 0], origins[m, 1], origins[m, 2] = (px + eps * gx, py + eps * gy,
                                                           pz + eps * gz)
            dirs[m, 0], dirs[m, 1], dirs[m, 2] = dx, dy, dz
            m += 1
    return m


@numba.njit(nogil=True)
def _occlude(handle, W, buf, n, valid, args):
    for p in range(-(-n // W)):
        for j in range(W):
            valid[j] = -1 if p * W + j < n else 0
        base = p * 22 * W
        occluded_valid(handle, W, buf[base: base + 22 * W], valid, args)


def measure(low_path: Path, high_path: Path, size: int = SIZE, runs: int = 3) -> dict:
    """{"rays", "stage_s", "raw_s", "ratio", ...}: see the module docstring."""
    import bakecli
    from bakecli import secondary
    from bakecli.embree import packet_buffers, packet_width

    settings = bakecli.BakeSettings(size=size, samples=SAMPLES, maps=("ao",),
                                    ao_distance=DISTANCE)
    real = secondary.shade_secondary
    recorded: list = []

    def recorder(hits, texel, sample, face, bary, hit_face, hit_u, hit_v, group, handles,
                 texel_base, high_normals, face_normals, frames, sums, **kw):
        recorded.append((hits, texel, sample, hit_face, hit_u, hit_v, None,
                         int(texel_base), high_normals, face_normals, kw))
        return real(hits, texel, sample, face, bary, hit_face, hit_u, hit_v, group, handles,
                    texel_base, high_normals, face_normals, frames, sums, **kw)

    stage = []
    result = None
    for run in range(runs):
        secondary.shade_secondary = recorder if run == 0 else real
        try:
            result = bakecli.bake(low_path, [high_path], settings)
        finally:
            secondary.shade_secondary = real
        stage.append(result.stats["timings"]["secondary"])
    tiles = list(recorded)
    from bench import _raw_kernels

    pack = _raw_kernels()["pack"]  # the primary rays' packer (bench.py)
    W = packet_width()
    rays = []
    for hits, texel, sample, hf, hu, hv, _, base, hn, fn, kw in tiles:
        n = len(hits) * kw["rays"]
        origins, dirs = np.empty((n, 3), np.float32), np.empty((n, 3), np.float32)
        m = _emit(hits, texel, sample, hf, hu, hv, hn, fn, base, kw["rays"], kw["eps"],
                  direction_table(kw["rays"] * MAX_SAMPLES), origins, dirs)
        rays.append((origins[:m], dirs[:m], kw["ao_distance"]))
    n_rays = sum(len(r[0]) for r in rays)
    threads = result.plan.threads
    # the scene: built again as the bake builds it (a bake's scenes are freed when it
    # returns, so the handles recorded above are gone)
    from bakecli.frames import low_frames, with_normals
    from bakecli.mesh.meshio import load_mesh
    from bakecli.plan import make_plan
    from bakecli.winding import prepare_high

    low = with_normals(load_mesh(low_path))
    plan = make_plan(settings, low.positions, ())
    side = prepare_high(low, load_mesh(high_path), low_frames(low, tangents=False), plan)
    handle = side.occluders[0].direct.handle

    def trace(job) -> float:
        buf, n = job
        valid, args = packet_buffers(W)[2:4]
        t0 = time.perf_counter()
        _occlude(handle, W, buf, n, valid, args)
        return time.perf_counter() - t0

    raw = float("inf")
    for _ in range(3):
        jobs = []
        for origins, dirs, dist in rays:
            words = -(-len(origins) // W) * 22 * W
            blob = np.zeros(words + 16 * W, np.float32)
            off = ((4 * W - blob.ctypes.data % (4 * W)) % (4 * W)) // 4
            buf = blob[off: off + words]
            pack(origins, dirs, np.full(len(origins), dist, np.float32), W, buf)
            jobs.append((buf, len(origins)))
        with ThreadPoolExecutor(threads) as pool:
            raw = min(raw, sum(pool.map(trace, jobs)) / threads)
    best = min(stage)
    return {"size": size, "samples": SAMPLES, "ao_rays": settings.ao_rays,
            "secondary_rays": result.stats["secondary_rays"], "rays_rebuilt": n_rays,
            "stage_s": best, "stage_s_all": [round(s, 3) for s in stage], "raw_s": raw,
            "stage_mrays_s": n_rays / best / 1e6, "raw_mrays_s": n_rays / raw / 1e6,
            "ratio": raw / best, "threads": threads, "packet": W}


def print_table(doc: dict) -> None:
    print(f"secondary rays (ao, --ao-distance {DISTANCE}, {doc['ao_rays']} rays a sample, "
          f"{doc['size']}x{doc['size']}, {doc['samples']} spp, {doc['threads']} threads, "
          f"packets of {doc['packet']}):")
    print(f"  rays {doc['secondary_rays']:,} (rebuilt {doc['rays_rebuilt']:,}); stage "
          f"{doc['stage_s']:.3f} s ({doc['stage_mrays_s']:.2f} Mrays/s; runs "
          f"{doc['stage_s_all']}), raw Embree on the same rays {doc['raw_s']:.3f} s "
          f"({doc['raw_mrays_s']:.2f} Mrays/s); ratio {doc['ratio']:.2f}")


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    from bench import make_workload

    print_table(measure(*make_workload()))
