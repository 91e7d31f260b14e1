"""secondary_bench.py: the secondary ray stage (ao) of a bake against raw Embree on the
same rays (`make bench`'s last table, or `python bench/secondary_bench.py`).

The bake: the bench pair (bench.py's workload) at SIZE x SIZE, 4 samples, `--maps ao
--ao-distance 0.5`, default --ao-rays, in this process (the library, maps kept whole).
While it bakes, the hit samples each tile hands to `secondary.shade_secondary` are
recorded. Then, on the same high-poly scene built again as the bake builds it:

- the stage: `shade_secondary` run again on each recorded tile (the bake's own kernel:
  directions made, packets filled, rtcOccluded, the sums);
- raw Embree: the same occlusion rays made beforehand (`secondary.hit_basis`,
  `direction_table`, `onb`, `cosine_direction`, `texel_scramble`: the bake's own
  functions; directions below the hit triangle's plane left out, as the bake leaves them
  out), packed into Embree packets before the clock starts, and traced with rtcOccluded.

Both on one thread, timed in CPU seconds (time.thread_time: the cores are shared, and
wall time counts what other processes take), alternating, best of 3. ratio = raw seconds
/ the stage's seconds (1 = the stage costs what Embree alone costs on its rays). The
bake's own stage seconds (its threads, wall) are printed beside them.
"""

from __future__ import annotations

import sys
import time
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
    texel_scramble,
)

HERE = Path(__file__).resolve().parent
SIZE, SAMPLES, DISTANCE = 1024, 4, 0.5


@numba.njit(nogil=True)
def _emit(hits, texel, sample, hit_face, hit_u, hit_v, high_normals, face_normals,
          texel_base, n_rays, eps, bits, azimuth, origins, dirs):
    """The occlusion rays of the recorded hit samples, as the bake makes them."""
    m = 0
    for i in range(hits.shape[0]):
        px, py, pz, nx, ny, nz, gx, gy, gz = hit_basis(
            hits, i, hit_face[i], hit_u[i], hit_v[i], high_normals, face_normals)
        mask, cr, sr = texel_scramble(texel_base + texel[i])
        t0, t1, t2, b0, b1, b2 = onb(nx, ny, nz)
        for k in range(n_rays):
            p = sample[i] * n_rays + k
            dx, dy, dz = cosine_direction(bits[p], azimuth[p, 0], azimuth[p, 1], mask, cr, sr,
                                          t0, t1, t2, b0, b1, b2, nx, ny, nz)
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

    def recorder(*args, **kw):
        # the tile's own arrays copied (its buffers are reused); the high-poly's shared
        recorded.append((tuple(a.copy() for a in args[:9]) + args[9:], kw))
        return real(*args, **kw)

    secondary.shade_secondary = recorder
    try:
        result = bakecli.bake(low_path, [high_path], settings)
    finally:
        secondary.shade_secondary = real
    bake_stage = result.stats["timings"]["secondary"]
    # the scene, built again as the bake builds it (a bake's scenes are freed when it
    # returns, so the handles recorded above are gone): the same rays meet the same tree
    from bakecli.frames import low_frames, with_normals
    from bakecli.mesh.meshio import load_mesh
    from bakecli.plan import make_plan
    from bakecli.winding import prepare_high

    low = with_normals(load_mesh(low_path))
    plan = make_plan(settings, low.positions, ())
    side = prepare_high(low, load_mesh(high_path), low_frames(low, tangents=False), plan)
    handle = side.occluders[0].direct.handle
    handles = np.array([handle], np.int64)
    from bench import _raw_kernels

    pack = _raw_kernels()["pack"]  # the primary rays' packer (bench.py)
    W = packet_width()
    packed = []
    for args, kw in recorded:
        hits, texel, sample, _, _, hf, hu, hv, _, _, base, hn, fn = args[:13]
        n = len(hits) * kw["rays"]
        origins, dirs = np.empty((n, 3), np.float32), np.empty((n, 3), np.float32)
        m = _emit(hits, texel, sample, hf, hu, hv, hn, fn, int(base), kw["rays"], kw["eps"],
                  *direction_table(kw["rays"] * MAX_SAMPLES), origins, dirs)
        words = -(-m // W) * 22 * W
        blob = np.zeros(words + 16 * W, np.float32)
        off = ((4 * W - blob.ctypes.data % (4 * W)) % (4 * W)) // 4
        packed.append((blob[off: off + words], m, origins[:m], dirs[:m], kw["ao_distance"]))
    n_rays = sum(p[1] for p in packed)

    def stage_once() -> float:
        spent = 0.0
        for args, kw in recorded:
            args = list(args)
            args[9] = handles  # the live scene
            args[14] = {k: np.zeros_like(v) for k, v in args[14].items()}
            t0 = time.thread_time()
            real(*args, **kw)
            spent += time.thread_time() - t0
        return spent

    def raw_once() -> float:
        spent = 0.0
        valid, qargs = packet_buffers(W)[2:4]
        for buf, m, origins, dirs, dist in packed:
            pack(origins, dirs, np.full(m, dist, np.float32), W, buf)  # before the clock
            t0 = time.thread_time()
            _occlude(handle, W, buf, m, valid, qargs)
            spent += time.thread_time() - t0
        return spent

    stage_once(), raw_once()  # warm: compiled, caches filled
    stage, raw = [], []
    for _ in range(runs):  # alternating, one thread, CPU seconds (not wall: shared cores)
        stage.append(stage_once())
        raw.append(raw_once())
    best_stage, best_raw = min(stage), min(raw)
    return {"size": size, "samples": SAMPLES, "ao_rays": settings.ao_rays,
            "secondary_rays": result.stats["secondary_rays"], "rays_rebuilt": n_rays,
            "stage_s": best_stage, "stage_s_all": [round(x, 3) for x in stage],
            "raw_s": best_raw, "raw_s_all": [round(x, 3) for x in raw],
            "stage_mrays_s": n_rays / best_stage / 1e6, "raw_mrays_s": n_rays / best_raw / 1e6,
            "ratio": best_raw / best_stage, "bake_stage_s": bake_stage,
            "threads": result.plan.threads, "packet": W}


def print_table(doc: dict) -> None:
    print(f"secondary rays (ao, --ao-distance {DISTANCE}, {doc['ao_rays']} rays a sample, "
          f"{doc['size']}x{doc['size']}, {doc['samples']} spp, {doc['threads']} threads, "
          f"packets of {doc['packet']}):")
    print(f"  rays {doc['secondary_rays']:,} (rebuilt {doc['rays_rebuilt']:,}); one thread, "
          f"CPU s, best of {len(doc['stage_s_all'])} alternating: stage "
          f"{doc['stage_s']:.3f} s ({doc['stage_mrays_s']:.2f} Mrays/s; runs "
          f"{doc['stage_s_all']}), raw Embree on the same rays {doc['raw_s']:.3f} s "
          f"({doc['raw_mrays_s']:.2f} Mrays/s; runs {doc['raw_s_all']}); ratio "
          f"{doc['ratio']:.2f} (the bake's own stage on {doc['threads']} threads: "
          f"{doc['bake_stage_s']:.2f} s)")


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    from bench import make_workload

    print_table(measure(*make_workload()))
