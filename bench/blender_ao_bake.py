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
from blender_bake import image_node, load_pair, stage_clock  # noqa: E402
from blender_scene import bake_selected_to_active, cycles_cpu, reset_scene  # noqa: E402


def main(job: dict) -> None:
    stages, lap = stage_clock(T_START, T_BPY)
    reset_scene()
    scene = bpy.context.scene
    cycles_cpu(scene, int(job["samples"]))
    if job.get("max_bounces") is not None:
        scene.cycles.max_bounces = int(job["max_bounces"])
    world = scene.world or bpy.data.worlds.new("ao_world")
    scene.world = world
    world.light_settings.distance = float(job["ao_distance"])
    lap("setup")
    low, high = load_pair(job, lap, smooth=job.get("smooth", True))
    size = int(job["size"])
    node = image_node(low)
    image = bpy.data.images.new(job["stem"], size, size, float_buffer=True, alpha=False)
    image.colorspace_settings.name = "Non-Color"
    node.image = image
    lap("image")
    # Cycles' AO bake with bakecli's ray reach, as blender_scene.bake_normal bakes normals
    bake_selected_to_active(scene, low, high, "AO", front=float(job["front"]),
                            rear=float(job["rear"]), margin=int(job["padding"]),
                            margin_type=job.get("margin_type", "EXTEND"))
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
