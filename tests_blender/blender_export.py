"""blender_export.py: Blender (bpy) as the producer of FBX and USD files (issue 25).

Run with the bpy venv's python:

    python blender_export.py convert OUT FILE [FILE ...]
        each OBJ or PLY imported as Blender's importers read a Y-up file (forward -Z, up
        Y: the OBJ importer's default, asked of the PLY importer too), then exported as
        OUT/STEM.fbx (Blender's FBX exporter: Y up, its unit scale applied), OUT/STEM.usdc
        and OUT/STEM.usda (its USD exporter: a Z-up stage), each with the file's normals,
        UVs and triangle order (a mesh without normals shaded smooth);
    python blender_export.py convert-bench OUT FILE [FILE ...]
        the same, written as FBX, USDC and glb (the load table of bench/load_bench.py);
    python blender_export.py textured OUT
        a textured plate: an 8 x 8 grid (2 x 2, Y up) whose material's Base Color is an
        Image Texture of OUT/albedo.png and whose Normal is a Normal Map node of
        OUT/normal.png (Non-Color), both made beforehand; written as
        OUT/textured_high.fbx (relative texture paths), OUT/embedded_high.fbx (the
        textures embedded in it), OUT/textured_high.usda (its UsdPreviewSurface, the
        textures kept where they are, relative paths) and OUT/textured_high.usdz (the
        textures packaged);
    python blender_export.py multi OUT
        a multi-part asset built here, two parts with object transforms (rotated,
        scaled, moved): door_low / door_high (a box, and a bevelled, subdivided one) and
        knob_low / knob_high (an icosphere at two levels), UV-unwrapped lows; written as
        OUT/multi_low.* and OUT/multi_high.* in FBX, USDC and glb (Blender's glTF
        exporter: +Y up, nodes named after the objects), smooth shaded.

Prints one JSON line per file written: {"file": ..., "export_s": ...}.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import bpy


def _clear() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _import(path: Path) -> None:
    if path.suffix.lower() == ".ply":
        bpy.ops.wm.ply_import(filepath=str(path), forward_axis="NEGATIVE_Z", up_axis="Y")
    else:
        bpy.ops.wm.obj_import(filepath=str(path), forward_axis="NEGATIVE_Z", up_axis="Y")


def _export(stem: Path, kinds: tuple[str, ...]) -> None:
    for kind in kinds:
        target = stem.with_suffix("." + kind)
        t = time.perf_counter()
        if kind == "fbx":
            bpy.ops.export_scene.fbx(filepath=str(target), use_selection=True,
                                     axis_forward="-Z", axis_up="Y", apply_unit_scale=True,
                                     bake_anim=False, add_leaf_bones=False)
        elif kind in ("usdc", "usda"):
            bpy.ops.wm.usd_export(filepath=str(target), selected_objects_only=True,
                                  export_animation=False, export_normals=True,
                                  export_uvmaps=True, export_materials=False)
        elif kind == "glb":
            bpy.ops.export_scene.gltf(filepath=str(target), export_format="GLB",
                                      use_selection=True, export_yup=True,
                                      export_apply=False, export_animations=False)
        sys.stdout.write(json.dumps({"file": str(target),
                                     "export_s": time.perf_counter() - t}) + "\n")


def convert(out: Path, files: list[Path], kinds=("fbx", "usdc", "usda")) -> None:
    for path in files:
        _clear()
        _import(path)
        for obj in bpy.context.scene.objects:
            if obj.type == "MESH" and not obj.data.has_custom_normals:
                obj.data.shade_smooth()  # a file without normals: smooth, as a sculpt
        bpy.ops.object.select_all(action="SELECT")
        _export(out / path.stem, kinds)


def _object(name: str, mesh_op, location, rotation, scale, **kw):
    mesh_op(**kw)
    obj = bpy.context.active_object
    obj.name = name
    obj.data.name = name + "_mesh"
    obj.location, obj.rotation_euler, obj.scale = location, rotation, scale
    return obj


def multi(out: Path) -> None:
    _clear()
    door = dict(location=(0.2, -0.1, 0.3), rotation=(0.3, 0.1, 0.7), scale=(1.0, 0.6, 0.15))
    knob = dict(location=(1.4, 0.2, -0.2), rotation=(0.0, 0.5, 0.0), scale=(0.3, 0.3, 0.3))
    lows = [_object("door_low", bpy.ops.mesh.primitive_cube_add, **door, size=2.0),
            _object("knob_low", bpy.ops.mesh.primitive_ico_sphere_add, **knob,
                    subdivisions=2, radius=1.0)]
    for obj in lows:
        bpy.context.view_layer.objects.active = obj
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.smart_project(island_margin=0.02)
        bpy.ops.mesh.quads_convert_to_tris()
        bpy.ops.object.mode_set(mode="OBJECT")
    # the two lows share one texture: the door's islands in the left half, the knob's in
    # the right (smart_project fills [0, 1] for each)
    for obj, (scale, du) in zip(lows, ((0.49, 0.0), (0.49, 0.51)), strict=True):
        for loop in obj.data.uv_layers.active.data:
            loop.uv = (loop.uv[0] * scale + du, loop.uv[1] * scale)
    highs = [_object("door_high", bpy.ops.mesh.primitive_cube_add, **door, size=2.04),
             _object("knob_high", bpy.ops.mesh.primitive_ico_sphere_add, **knob,
                     subdivisions=5, radius=1.02)]
    bevel = highs[0].modifiers.new("bevel", "BEVEL")
    bevel.width, bevel.segments = 0.08, 4
    sub = highs[0].modifiers.new("sub", "SUBSURF")
    sub.levels = 2
    bpy.context.view_layer.objects.active = highs[0]
    bpy.ops.object.modifier_apply(modifier="bevel")
    bpy.ops.object.modifier_apply(modifier="sub")
    for obj in lows + highs:
        obj.data.shade_smooth()
    for side, objects in (("low", lows), ("high", highs)):
        bpy.ops.object.select_all(action="DESELECT")
        for obj in objects:
            obj.select_set(True)
        bpy.context.view_layer.objects.active = objects[0]
        _export(out / f"multi_{side}", ("fbx", "usdc", "glb"))


def textured(out: Path) -> None:
    _clear()
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=8, y_subdivisions=8, size=2.0)
    obj = bpy.context.active_object
    obj.name = "plate_high"
    mat = bpy.data.materials.new("plate")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes["Principled BSDF"]
    color = nodes.new("ShaderNodeTexImage")
    color.image = bpy.data.images.load(str(out / "albedo.png"))
    links.new(color.outputs["Color"], bsdf.inputs["Base Color"])
    normal = nodes.new("ShaderNodeTexImage")
    normal.image = bpy.data.images.load(str(out / "normal.png"))
    normal.image.colorspace_settings.name = "Non-Color"
    normal_map = nodes.new("ShaderNodeNormalMap")
    links.new(normal.outputs["Color"], normal_map.inputs["Color"])
    links.new(normal_map.outputs["Normal"], bsdf.inputs["Normal"])
    obj.data.materials.append(mat)
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    target = out / "textured_high.fbx"
    bpy.ops.export_scene.fbx(filepath=str(target), use_selection=True, axis_forward="-Z",
                             axis_up="Y", apply_unit_scale=True, bake_anim=False,
                             add_leaf_bones=False, path_mode="RELATIVE")
    embedded = out / "embedded_high.fbx"
    bpy.ops.export_scene.fbx(filepath=str(embedded), use_selection=True, axis_forward="-Z",
                             axis_up="Y", apply_unit_scale=True, bake_anim=False,
                             add_leaf_bones=False, path_mode="COPY", embed_textures=True)
    usd = out / "textured_high.usda"
    bpy.ops.wm.usd_export(filepath=str(usd), selected_objects_only=True,
                          export_animation=False, export_normals=True, export_uvmaps=True,
                          export_materials=True, generate_preview_surface=True,
                          export_textures_mode="KEEP", relative_paths=True)
    usdz = out / "textured_high.usdz"
    bpy.ops.wm.usd_export(filepath=str(usdz), selected_objects_only=True,
                          export_animation=False, export_normals=True, export_uvmaps=True,
                          export_materials=True, generate_preview_surface=True,
                          export_textures_mode="NEW", relative_paths=True)
    for written in (target, embedded, usd, usdz):
        sys.stdout.write(json.dumps({"file": str(written)}) + "\n")


def main() -> None:
    command, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    if command == "convert":
        convert(out, [Path(p) for p in sys.argv[3:]])
    elif command == "convert-bench":  # the load table's files (bench/load_bench.py)
        convert(out, [Path(p) for p in sys.argv[3:]], ("fbx", "usdc", "glb"))
    elif command == "multi":
        multi(out)
    elif command == "textured":
        textured(out)
    else:
        raise SystemExit(f"unknown command {command!r}")


if __name__ == "__main__":
    main()
