"""blender_ao_bake.py: Blender's side of bench/ao_bench.py, one AO bake in one process.

Runs in the bpy venv (.venv-blender, the Makefile's BLENDER_STAMP rule builds it), never
in bakecli's:
    python bench/blender_ao_bake.py JOB.json
JOB gives `low`, `high`, `out`, `size`, `samples`, `ao_distance`, `front`, `rear`,
`padding`, `stem` (the file name, without .exr) and, optionally, `smooth` (default true),
`max_bounces` (default: Blender's, left as it is) and `margin_type` (default EXTEND).

The set-up is bench/blender_bake.py's (the normal-map column of issue 17) with the bake
type changed: import both meshes (Blender's OBJ and PLY importers, the files' axes), shade
them smooth as bakecli shades a mesh without normals (blender_bake.smooth_like_bakecli),
Cycles on the CPU with every thread, `samples` samples per texel, no adaptive sampling,
no denoising (tests_blender/blender_scene.cycles_cpu), then one AO bake, selected to
active, into a float image of `size` x `size` (Non-Color), with bakecli's ray reach
(cage_extrusion = front, max_ray_distance = front + rear) and `padding` texels of margin
by EXTEND (bakecli's padding rule). Saved as `out/<stem>.exr` (Image.save: float,
uncompressed).

The AO distance: Cycles' AO pass (what bake type 'AO' bakes) casts its rays to
`kernel_data.integrator.ao_bounces_distance`, which Blender's sync (sync_integrator)
sets from the scene's World, `world.light_settings.distance` (10.0 when the scene has
no World). A factory-empty scene has none, so this script gives it one and sets that
distance; the objects' own `cycles.ao_distance` (a Fast GI setting; 0 = the World's) is
left at 0. Each Cycles sample of a bake is one jittered position in the texel and one
cosine-weighted AO ray from the high-poly's hit, around its shading normal: `samples`
samples = `samples` AO rays per texel. The low-poly (the active object) is hidden from
the bake's render by Blender itself (object_bake_api: OB_HIDE_RENDER on it), so only the
high-poly occludes.

Writes `out/<stem>_stages.json`: seconds of this process's own stages (import bpy, mesh
imports, the bake call, the save), from this script's clock, and the settings it read
back from bpy after the bake (world distance, samples, threads, bounces).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

T_START = time.perf_counter()
import bpy  # noqa: E402  (timed: the import is part of the process's cost)

T_BPY = time.perf_counter()
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests_blender"))
sys.path.insert(0, str(HERE))
from blender_bake import smooth_like_bakecli  # noqa: E402
from blender_scene import cycles_cpu, import_mesh, reset_scene  # noqa: E402


def bake_ao(scene: bpy.types.Scene, low: bpy.types.Object, high: bpy.types.Object, *,
            front: float, rear: float, margin: int, margin_type: str) -> None:
    """Cycles' AO bake of `high` onto `low` (selected to active) into the active image
    node of `low`'s material, with bakecli's ray reach, as blender_scene.bake_normal sets
    it for a normal bake."""
    bake = scene.render.bake
    bake.use_selected_to_active = True
    bake.use_cage = False
    bake.cage_extrusion = float(front)
    bake.max_ray_distance = float(front) + float(rear)
    bake.margin = int(margin)
    bake.margin_type = margin_type
    bake.use_clear = True
    bake.target = "IMAGE_TEXTURES"
    bpy.ops.object.select_all(action="DESELECT")
    high.hide_render = False
    high.select_set(True)
    low.select_set(True)
    bpy.context.view_layer.objects.active = low
    bpy.ops.object.bake(type="AO")


def main(job: dict) -> None:
    stages = {"import_bpy": T_BPY - T_START}
    t0 = time.perf_counter()

    def lap(stage: str) -> None:
        nonlocal t0
        now = time.perf_counter()
        stages[stage] = now - t0
        t0 = now

    reset_scene()
    scene = bpy.context.scene
    cycles_cpu(scene, int(job["samples"]))
    if job.get("max_bounces") is not None:
        scene.cycles.max_bounces = int(job["max_bounces"])
    world = scene.world or bpy.data.worlds.new("ao_world")
    scene.world = world
    world.light_settings.distance = float(job["ao_distance"])
    lap("setup")
    low = import_mesh(job["low"])
    lap("import_low")
    high = import_mesh(job["high"])
    lap("import_high")
    if job.get("smooth", True):
        smooth_like_bakecli(low, weld=True)
        smooth_like_bakecli(high, weld=False)
    lap("smooth")
    size = int(job["size"])
    mat = bpy.data.materials.new("bake_target")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    node = nodes.new("ShaderNodeTexImage")  # the bake writes into the active image node
    nodes.active = node
    low.data.materials.clear()
    low.data.materials.append(mat)
    image = bpy.data.images.new(job["stem"], size, size, float_buffer=True, alpha=False)
    image.colorspace_settings.name = "Non-Color"
    node.image = image
    lap("image")
    bake_ao(scene, low, high, front=float(job["front"]), rear=float(job["rear"]),
            margin=int(job["padding"]), margin_type=job.get("margin_type", "EXTEND"))
    lap("bake")
    image.filepath_raw = str(Path(job["out"]) / f"{job['stem']}.exr")
    image.file_format = "OPEN_EXR"
    image.save()
    lap("save")
    settings = {"world_ao_distance": scene.world.light_settings.distance,
                "high_object_ao_distance": high.cycles.ao_distance,
                "samples": scene.cycles.samples, "threads": scene.render.threads,
                "max_bounces": scene.cycles.max_bounces,
                "use_fast_gi": scene.cycles.use_fast_gi,
                "cage_extrusion": scene.render.bake.cage_extrusion,
                "max_ray_distance": scene.render.bake.max_ray_distance,
                "margin": scene.render.bake.margin,
                "margin_type": scene.render.bake.margin_type}
    (Path(job["out"]) / f"{job['stem']}_stages.json").write_text(
        json.dumps({"stages": stages, "settings": settings}))


if __name__ == "__main__":
    main(json.loads(Path(sys.argv[-1]).read_text()))
