"""blender_scene.py: what a Blender user does with a bakecli bake, scripted in bpy.

Runs in the bpy venv (`make test-blender` builds it; bpy needs numpy < 2 there), never in
bakecli's own: it imports nothing from bakecli. One JSON job on the command line says
what to do; results go to files in the job's `out` folder, read by test_blender.py.

    python blender_scene.py tangents JOB.json   # Mesh.calc_tangents() -> tangents.npz
    python blender_scene.py render JOB.json     # Blender's bake + renders -> PNGs
    python blender_scene.py texture JOB.json    # Blender's EMIT bake + unlit renders

Meshes are imported with Blender's own importers, axes kept as in the file (forward +Y,
up +Z: no rotation, so the tangents are computed on the very numbers bakecli read), the
OBJ's UVs and normals (custom split normals) as written. Renders are Cycles on the CPU:
direct light from one sun per view (no bounces, black world), a white diffuse surface,
8-bit sRGB PNGs with the Standard view transform and a transparent film, whose alpha
tells which pixels show the object.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import bpy
import numpy as np


def reset_scene() -> None:
    """An empty scene with factory settings (no default cube, camera or light)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)


def import_mesh(path: str) -> bpy.types.Object:
    """One mesh object from an OBJ or PLY file, in the file's own axes (Blender's own
    importers). Shared with bench/blender_bake.py."""
    before = set(bpy.data.objects)
    if path.lower().endswith(".obj"):
        bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z",
                              use_split_objects=False, use_split_groups=False)
    elif path.lower().endswith(".ply"):
        bpy.ops.wm.ply_import(filepath=path, forward_axis="Y", up_axis="Z")
    else:
        raise SystemExit(f"{path}: only OBJ and PLY are imported here")
    new = [o for o in bpy.data.objects if o not in before and o.type == "MESH"]
    if len(new) != 1:
        raise SystemExit(f"{path}: expected one mesh object, Blender imported {len(new)}")
    return new[0]


def _loop_array(mesh: bpy.types.Mesh, collection, attr: str, width: int,
                dtype=np.float32) -> np.ndarray:
    """(len(collection), width) array of one attribute, read with foreach_get."""
    out = np.zeros(len(collection) * width, dtype)
    collection.foreach_get(attr, out)
    return out.reshape(len(collection), width) if width > 1 else out


def tangents(job: dict) -> None:
    """Blender's MikkTSpace (Mesh.calc_tangents) on the low-poly, per corner.

    Writes `out/tangents.npz`: corner_positions, corner_normals (Blender's corner
    normals, i.e. the file's normals as imported), corner_uvs, tangents, bitangent_sign,
    all (C, ...) float32 in Blender's loop order, and face_loop_start, face_loop_total."""
    reset_scene()
    obj = import_mesh(job["low"])
    me = obj.data
    uv_name = me.uv_layers.active.name
    me.calc_tangents(uvmap=uv_name)
    vert = _loop_array(me, me.loops, "vertex_index", 1, np.int32)
    pos = _loop_array(me, me.vertices, "co", 3)[vert]
    np.savez(
        Path(job["out"]) / "tangents.npz",
        corner_positions=pos,
        corner_normals=_loop_array(me, me.corner_normals, "vector", 3),
        corner_uvs=_loop_array(me, me.uv_layers[uv_name].uv, "vector", 2),
        tangents=_loop_array(me, me.loops, "tangent", 3),
        bitangent_sign=_loop_array(me, me.loops, "bitangent_sign", 1),
        face_loop_start=_loop_array(me, me.polygons, "loop_start", 1, np.int32),
        face_loop_total=_loop_array(me, me.polygons, "loop_total", 1, np.int32),
    )


def cycles_cpu(scene: bpy.types.Scene, samples: int) -> None:
    """Cycles on the CPU with every thread (threads_mode AUTO), `samples` samples per
    pixel (per texel in a bake), no adaptive sampling, no denoising, seed 0. Shared with
    bench/blender_bake.py."""
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(samples)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.seed = 0
    scene.render.threads_mode = "AUTO"


def _setup_render(scene: bpy.types.Scene, job: dict) -> None:
    """Cycles on the CPU, small and deterministic: direct light only, fixed seed."""
    cycles_cpu(scene, int(job.get("samples", 16)))
    scene.cycles.max_bounces = 0
    scene.cycles.use_light_tree = False
    size = job.get("render_size", 256)
    scene.render.resolution_x = scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "8"
    world = bpy.data.worlds.new("black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0, 0, 0, 1)
    scene.world = world


def _material(name: str, image: bpy.types.Image | None, uv_name: str) -> bpy.types.Material:
    """A white diffuse material; with `image`, the image in a tangent-space Normal Map node
    (Non-Color, the way a normal map is plugged in)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (0.8, 0.8, 0.8, 1.0)
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    if image is not None:
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Linear"
        nmap = nodes.new("ShaderNodeNormalMap")
        nmap.space = "TANGENT"
        nmap.uv_map = uv_name
        links.new(tex.outputs["Color"], nmap.inputs["Color"])
        links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
        nodes.active = tex
    return mat


def _load_map(path: str) -> bpy.types.Image:
    """A normal map image as a user loads it: colour space Non-Color."""
    image = bpy.data.images.load(path, check_existing=False)
    image.colorspace_settings.name = "Non-Color"
    return image


def bake_normal(scene: bpy.types.Scene, low: bpy.types.Object, high: bpy.types.Object,
                space: str, *, front: float, rear: float, margin: int,
                margin_type: str | None = None) -> None:
    """Cycles' NORMAL bake of `high` onto `low` (selected to active) into the active
    image node of `low`'s material, with bakecli's ray reach: rays start `front` object
    units out along the low-poly's normals (cage_extrusion) and reach `front + rear`
    from there (max_ray_distance), i.e. `rear` inside. `space` is "TANGENT" or "OBJECT"
    (+X +Y +Z swizzle, OpenGL green up); `margin` texels of padding, by `margin_type`
    (None: Blender's default, ADJACENT_FACES). Samples per texel: scene.cycles.samples.
    Shared with bench/blender_bake.py."""
    bake = scene.render.bake
    bake.normal_space = space
    bake.normal_r, bake.normal_g, bake.normal_b = "POS_X", "POS_Y", "POS_Z"
    bake_selected_to_active(scene, low, high, "NORMAL", front=front, rear=rear,
                            margin=margin, margin_type=margin_type)


def bake_selected_to_active(scene: bpy.types.Scene, low: bpy.types.Object,
                            high: bpy.types.Object, bake_type: str, *, front: float,
                            rear: float, margin: int, margin_type: str | None = None
                            ) -> None:
    """Cycles' bake of type `bake_type` ("NORMAL", "AO", ...) of `high` onto `low`
    (selected to active) into the active image node of `low`'s material, with bakecli's
    ray reach and padding as `bake_normal` describes them; the type's own settings are
    the caller's. Shared with bench/blender_ao_bake.py."""
    bake = scene.render.bake
    bake.use_selected_to_active = True
    bake.use_cage = False
    bake.cage_extrusion = float(front)
    bake.max_ray_distance = float(front) + float(rear)
    bake.margin = int(margin)
    if margin_type is not None:
        bake.margin_type = margin_type
    bake.use_clear = True
    bake.target = "IMAGE_TEXTURES"
    bpy.ops.object.select_all(action="DESELECT")
    high.hide_render = False
    high.select_set(True)
    low.select_set(True)
    bpy.context.view_layer.objects.active = low
    bpy.ops.object.bake(type=bake_type)


def _blender_bake(scene, low, high, job: dict) -> bpy.types.Image:
    """Blender's own tangent-space bake of `high` onto `low` (selected to active), with
    the bake's ray reach: extrusion `front`, ray length `front + rear` (object units),
    `bake_samples` samples per texel and the bake's padding as margin. Saved as
    `out/blender_bake.exr` (float, as Blender writes normal maps: n/2 + 1/2) and
    `out/blender_bake.png` (16-bit)."""
    width, height = job["bake_size"]
    image = bpy.data.images.new("blender_bake", width, height, float_buffer=True,
                                alpha=False)
    image.colorspace_settings.name = "Non-Color"
    low.data.materials.clear()
    low.data.materials.append(_material("blender_bake", image, low.data.uv_layers.active.name))
    scene.cycles.samples = int(job.get("bake_samples", 4))
    bake_normal(scene, low, high, "TANGENT", front=float(job["front"]),
                rear=float(job["rear"]), margin=int(job["padding"]))
    image.filepath_raw = str(Path(job["out"]) / "blender_bake.exr")
    image.file_format = "OPEN_EXR"
    image.save()
    # and as a 16-bit PNG, which `bakecli check` reads as a normal map (rgb = n/2 + 1/2)
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGB", "16"
    image.save_render(str(Path(job["out"]) / "blender_bake.png"), scene=scene)
    settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGBA", "8"
    scene.cycles.samples = int(job.get("samples", 16))
    return image


def _camera_and_sun(scene, center: np.ndarray, radius: float, azimuth: float,
                    elevation: float) -> None:
    """A camera orbiting `center` at (azimuth, elevation) degrees (Z up) that frames a
    sphere of `radius`, and a sun from beside and above the camera."""
    az, el = math.radians(azimuth), math.radians(elevation)
    direction = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                          math.sin(el)])
    cam_data = bpy.data.cameras.new("cam")
    cam_data.lens_unit = "FOV"
    cam_data.angle = math.radians(35.0)
    cam = bpy.data.objects.new("cam", cam_data)
    scene.collection.objects.link(cam)
    distance = radius / math.sin(cam_data.angle / 2) * 1.05
    cam.location = center + direction * distance
    cam.rotation_euler = _look_rotation(-direction)
    scene.camera = cam
    sun_data = bpy.data.lights.new("sun", "SUN")
    sun_data.energy = 3.0
    sun_data.angle = 0.0
    sun = bpy.data.objects.new("sun", sun_data)
    scene.collection.objects.link(sun)
    # the sun shines from 30 degrees to the camera's side and 25 degrees above it, so
    # every face the camera sees is lit and the relief still casts visible shading
    sun_az, sun_el = az + math.radians(30.0), el + math.radians(25.0)
    light_dir = -np.array([math.cos(sun_el) * math.cos(sun_az),
                           math.cos(sun_el) * math.sin(sun_az), math.sin(sun_el)])
    sun.rotation_euler = _look_rotation(light_dir)


def _look_rotation(forward: np.ndarray):
    """Euler rotation that points an object's -Z along `forward`, with +Y up-ish (Z up)."""
    from mathutils import Vector

    return Vector(tuple(float(x) for x in forward)).to_track_quat("-Z", "Y").to_euler()


def _clear_views(scene) -> None:
    """Remove the cameras and suns of the previous view."""
    for obj in list(scene.collection.objects):
        if obj.type in ("CAMERA", "LIGHT"):
            bpy.data.objects.remove(obj, do_unlink=True)


def _render_views(scene, low, high, materials: dict, job: dict) -> None:
    """Per view of the job, the high-poly and the low-poly with each of `materials`:
    `out/<name>_view<i>.png`, their names in `out/render.json`."""
    lo = np.array([min(v.co[i] for v in low.data.vertices) for i in range(3)])
    hi = np.array([max(v.co[i] for v in low.data.vertices) for i in range(3)])
    center, radius = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)
    written = {}
    for i, (azimuth, elevation) in enumerate(job["views"]):
        _clear_views(scene)
        _camera_and_sun(scene, center, radius, azimuth, elevation)
        for name in ["high", *materials]:
            high.hide_render = name != "high"
            low.hide_render = name == "high"
            if name != "high":
                low.data.materials.clear()
                low.data.materials.append(materials[name])
            path = Path(job["out"]) / f"{name}_view{i}.png"
            scene.render.filepath = str(path)
            bpy.ops.render.render(write_still=True)
            written.setdefault(name, []).append(str(path))
    (Path(job["out"]) / "render.json").write_text(json.dumps(written, indent=1))


def _render_scene(job: dict):
    """(scene, low, high): an empty scene set up to render (`_setup_render`) with the
    job's low- and high-poly imported."""
    reset_scene()
    scene = bpy.context.scene
    _setup_render(scene, job)
    return scene, import_mesh(job["low"]), import_mesh(job["high"])


def render(job: dict) -> None:
    """Blender's bake of the pair, then per view the high-poly and the low-poly with
    each normal map: `out/<name>_view<i>.png` for name in high, flat, blender_bake and
    the job's `maps` keys. Writes `out/render.json` with the file names."""
    scene, low, high = _render_scene(job)
    uv_name = low.data.uv_layers.active.name
    high.data.materials.append(_material("high", None, uv_name))
    bake_image = _blender_bake(scene, low, high, job)
    materials = {"flat": _material("flat", None, uv_name),
                 "blender_bake": _material("blender_bake", bake_image, uv_name)}
    for name, path in job["maps"].items():
        materials[name] = _material(name, _load_map(path), uv_name)
    _render_views(scene, low, high, materials, job)


def _emission_material(name: str, image: bpy.types.Image | None, uv_name: str,
                       grey: float = 0.5) -> bpy.types.Material:
    """An unlit material whose colour is `image` (sampled Linear, with the UV map
    `uv_name`) or a flat `grey`: what a render shows is the texture alone, no shading.
    The image node is the active one (a bake writes into it)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    emit = nodes.new("ShaderNodeEmission")
    emit.inputs["Strength"].default_value = 1.0
    emit.inputs["Color"].default_value = (grey, grey, grey, 1.0)
    links.new(emit.outputs["Emission"], out.inputs["Surface"])
    if image is not None:
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = image
        tex.interpolation = "Linear"
        uv = nodes.new("ShaderNodeUVMap")
        uv.uv_map = uv_name
        links.new(uv.outputs["UV"], tex.inputs["Vector"])
        links.new(tex.outputs["Color"], emit.inputs["Color"])
        nodes.active = tex
    return mat


def texture(job: dict) -> None:
    """The texture transfer as a Blender user checks it: the high-poly with its texture
    (an sRGB image, unlit), Blender's own transfer of it onto the low-poly (an EMIT bake,
    selected to active, with the bake's ray reach, samples and padding, into an 8-bit
    sRGB image: `out/blender_emit.png`), and the low-poly with bakecli's texture map
    (job `map`, loaded as sRGB) and with flat grey; rendered from each view:
    `out/<name>_view<i>.png`, names in `out/render.json`."""
    scene, low, high = _render_scene(job)
    uv_low = low.data.uv_layers.active.name
    high.data.materials.append(_emission_material(
        "high", bpy.data.images.load(job["texture"], check_existing=False),
        high.data.uv_layers.active.name))
    width, height = job["bake_size"]
    baked = bpy.data.images.new("blender_emit", width, height, alpha=False)
    low.data.materials.clear()
    low.data.materials.append(_emission_material("blender_emit", baked, uv_low))
    scene.cycles.samples = int(job.get("bake_samples", 4))
    bake_selected_to_active(scene, low, high, "EMIT", front=float(job["front"]),
                            rear=float(job["rear"]), margin=int(job["padding"]))
    baked.filepath_raw = str(Path(job["out"]) / "blender_emit.png")
    baked.file_format = "PNG"
    baked.save()
    scene.cycles.samples = int(job.get("samples", 16))
    materials = {"blender_emit": _emission_material("blender_emit_render", baked, uv_low),
                 "bakecli": _emission_material("bakecli", bpy.data.images.load(
                     job["map"], check_existing=False), uv_low),
                 "grey": _emission_material("grey", None, uv_low)}
    _render_views(scene, low, high, materials, job)


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    command, job_path = argv
    {"tangents": tangents, "render": render, "texture": texture}[command](
        json.loads(Path(job_path).read_text()))
