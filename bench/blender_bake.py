"""blender_bake.py: Blender's side of `bench.py --blender`, one timed process (bpy venv).

Runs in the bpy venv (.venv-blender, `make bench-blender` builds it), never in bakecli's:
    python bench/blender_bake.py JOB.json
JOB gives `low`, `high`, `out`, `size`, `samples`, `front`, `rear`, `padding` and,
optionally, `margin_type` (default EXTEND).

What a user who wants Blender fast does, in one process: import both meshes (Blender's
own OBJ and PLY importers, in the file's axes), shade them smooth as bakecli shades a
mesh without normals (smooth_like_bakecli; the bench's files have none), Cycles on the
CPU with every thread, `samples` samples per texel, no denoising, then two NORMAL bakes,
selected to active, OBJECT then TANGENT space (Blender cannot bake a height map), each
into a float image of `size` x `size`, with bakecli's ray reach (cage_extrusion = front,
max_ray_distance = front + rear) and `padding` texels of margin by EXTEND (each empty
texel takes its nearest baked texel's value, bakecli's padding rule). The images are
saved as EXR (Image.save: float, uncompressed) to `out/blender_normal_object.exr` and
`out/blender_normal_tangent.exr`.

The scene set-up and the bake call are tests_blender/blender_scene.py's (import_mesh,
cycles_cpu, bake_normal), shared, not copied. What differs from that test's bake, and
why: two maps in one process instead of one (the bench's workload); the smoothing (the
test's OBJs carry normals, the bench's do not); a bare image node as the bake target
(the test's material also feeds the map into a Normal Map node for its renders, which a
bake does not need); the EXTEND margin (bakecli's rule; the test keeps Blender's
default); no PNG copy.

Writes `out/blender_stages.json`: seconds of this process's own stages (import bpy, mesh
imports, each bake, each save), from this script's clock.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

T_START = time.perf_counter()
import bpy  # noqa: E402  (timed: the import is part of the process's cost)

T_BPY = time.perf_counter()
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests_blender"))
from blender_scene import bake_normal, cycles_cpu, import_mesh, reset_scene  # noqa: E402

#: The bake's (normal_space, file stem) in bake order.
MAPS = (("OBJECT", "blender_normal_object"), ("TANGENT", "blender_normal_tangent"))


def smooth_like_bakecli(obj: bpy.types.Object, *, weld: bool) -> None:
    """Shade a mesh that came without normals as bakecli does (normals.vertex_normals):
    angle-weighted smooth vertex normals, welded across split vertices. The OBJ and PLY
    importers leave such a mesh flat-shaded, which would bake the low-poly's facets into
    the tangent map and cast its rays along face normals. `weld` merges the vertices that
    share a position (the low-poly's UV seams; Blender keeps UVs per corner, so they
    stay), which the bench's high-poly, one icosphere, does not need. A mesh with the
    file's own normals is left as imported."""
    mesh = obj.data
    if mesh.has_custom_normals:
        return
    if weld:
        import bmesh

        bm = bmesh.new()
        bm.from_mesh(mesh)
        bmesh.ops.remove_doubles(bm, verts=bm.verts, dist=1e-6)
        bm.to_mesh(mesh)
        bm.free()
    mesh.shade_smooth()


def stage_clock(t_start: float, t_bpy: float) -> tuple[dict, Callable[[str], None]]:
    """The stages' seconds, starting with bpy's import (`t_start` to `t_bpy`), and
    lap(stage), which records the seconds since the last lap under `stage`."""
    stages = {"import_bpy": t_bpy - t_start}
    t0 = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        stages[stage] = now - t0
        t0 = now

    return stages, lap


def load_pair(job: dict, lap: Callable[[str], None], smooth: bool = True
              ) -> tuple[bpy.types.Object, bpy.types.Object]:
    """The job's low- and high-poly imported (and shaded as bakecli shades them unless
    not `smooth`), each stage lapped."""
    low = import_mesh(job["low"])
    lap("import_low")
    high = import_mesh(job["high"])
    lap("import_high")
    if smooth:
        smooth_like_bakecli(low, weld=True)
        smooth_like_bakecli(high, weld=False)
    lap("smooth")
    return low, high


def image_node(low: bpy.types.Object) -> bpy.types.Node:
    """The active image node of a fresh material on `low`: where a bake writes."""
    mat = bpy.data.materials.new("bake_target")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    node = nodes.new("ShaderNodeTexImage")  # the bake writes into the active image node
    nodes.active = node
    low.data.materials.clear()
    low.data.materials.append(mat)
    return node


def main(job: dict) -> None:
    stages, lap = stage_clock(T_START, T_BPY)
    reset_scene()
    scene = bpy.context.scene
    cycles_cpu(scene, int(job["samples"]))
    lap("setup")
    low, high = load_pair(job, lap)
    size = int(job["size"])
    node = image_node(low)
    for space, stem in MAPS:
        image = bpy.data.images.new(stem, size, size, float_buffer=True, alpha=False)
        image.colorspace_settings.name = "Non-Color"
        node.image = image
        lap(f"image_{space.lower()}")
        bake_normal(scene, low, high, space, front=float(job["front"]),
                    rear=float(job["rear"]), margin=int(job["padding"]),
                    margin_type=job.get("margin_type", "EXTEND"))
        lap(f"bake_{space.lower()}")
        image.filepath_raw = str(Path(job["out"]) / f"{stem}.exr")
        image.file_format = "OPEN_EXR"
        image.save()
        lap(f"save_{space.lower()}")
    stages["threads"] = scene.render.threads
    (Path(job["out"]) / "blender_stages.json").write_text(json.dumps(stages))


if __name__ == "__main__":
    main(json.loads(Path(sys.argv[-1]).read_text()))
