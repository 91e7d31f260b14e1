"""usd.py: USD meshes (.usd, .usda, .usdc, .usdz) read with Pixar's usd-core, as parts.

usd-core (``pxr``, Pixar's own build of OpenUSD) is the reference implementation: it
composes a stage as every DCC and renderer does (sublayers, references, payloads,
variants, native instancing), reads all three encodings and usdz packages, and returns
its arrays as buffers numpy takes without a copy. No other package in the lists reads
USD composition.

What a part is: each visible ``Mesh`` prim of the composed stage at the default time
(instance proxies included: an instanced prim gives one part per instance), named after
its object: the parent Xform when the mesh is its only child (Blender, Maya and Houdini
write an object as an Xform holding its shape), else the prim itself; positions through
its local-to-world transform, normals through the inverse transpose. The stage is
converted on load to bakecli's convention for scene formats: right-handed, +Y up, metres
(a Z-up stage is turned -90 degrees about X, as Blender's and most DCCs' Y-up exports
do; points are scaled by ``metersPerUnit``). A ``leftHanded`` mesh has its winding
reversed. Normals: the ``primvars:normals`` primvar, else the ``normals`` attribute, at
any interpolation; UVs: the ``texCoord2f`` primvar named ``st`` (the USD convention),
else the first such primvar by name, or the one `uv_set` names; colours:
``displayColor`` (or the first ``color3f``/``color4f`` primvar) when it varies over the
mesh, with ``displayOpacity`` as alpha; materials: the ``materialBind`` geometry
subsets' bound materials, else the mesh's, and the textures a bound UsdPreviewSurface
reads (`_material_textures`: its diffuseColor and normal UsdUVTexture files, found, not
read; a usdz package's copied out of it). Polygons are triangulated as fans (`polygons.py`).

Refused before the stage is composed: a layer that names (as a sublayer, reference or
payload) a file that is missing or outside the folder of the file given (an absolute
path elsewhere, ``..``), each one named; in a usdz package, a name that is not inside
the package. Warned about, never baked: animation (the default time is read), skinning
and blend shapes, subdivision surfaces (the control mesh is read, not subdivided), NURBS
and curves, point instancers.
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .polygons import PolygonMesh, TrianglePart, corner_part

log = logging.getLogger("bakecli")

#: Z up to Y up (row vectors: p @ _Z_UP): (x, y, z) -> (x, z, -y).
_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


@contextlib.contextmanager
def _quiet_stderr():
    """USD's C++ diagnostics (TF warnings) go to file descriptor 2 as multi-line text:
    they are held back while a file is read, so a bad file gives bakecli's one line."""
    import sys

    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _layer_problem(path: Path) -> str | None:
    """The first composition dependency (sublayer, reference, payload) of `path`'s
    layers that is missing or outside its folder, worded; layers are opened only once
    judged safe, so no file outside the folder is read."""
    return _walk_layers(path)[1]


def layer_files(path: Path) -> list[str]:
    """The layer files a (non-usdz) USD file composes besides itself, each once, as far
    as they are safe to open (`_layer_problem`): what a --depfile lists with it."""
    seen, _ = _walk_layers(path)
    root = path.resolve()
    return sorted(str(p) for p in seen if p != root)


def _walk_layers(path: Path) -> tuple[set[Path], str | None]:
    """(the layers opened, the first problem or None): `path`'s layers and what they
    compose, depth first, stopping at the first dependency missing or outside its
    folder (`_layer_problem`)."""
    from pxr import Sdf

    root = path.resolve().parent
    seen: set[Path] = set()
    todo = [path.resolve()]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        layer = Sdf.Layer.FindOrOpen(str(current))
        if layer is None:
            return seen, f"its layer {current.name} cannot be read"
        for asset in layer.GetCompositionAssetDependencies():
            if not asset or "[" in asset:  # inside a usdz package
                continue
            target = Path(asset) if os.path.isabs(asset) else current.parent / asset
            target = target.resolve()
            if root not in target.parents and target != root:
                return seen, (f"it refers to {asset!r}, outside its folder (only files "
                              "beside it or below are read)")
            if not target.is_file():
                return seen, f"it refers to {asset!r}, which does not exist"
            if target.suffix.lower() in (".usd", ".usda", ".usdc"):
                todo.append(target)
    return seen, None


def _package_problem(path: Path) -> str | None:
    """`_layer_problem` for a usdz package: its layers may name files inside it only
    (relative names, anchored in the package); an absolute name or one that climbs out
    (``..``) is refused. Layers inside the package are judged before they are opened."""
    from pxr import Sdf

    seen, todo = set(), [str(path.resolve())]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        layer = Sdf.Layer.FindOrOpen(current)
        if layer is None:
            return f"its layer {current.rsplit('[', 1)[-1].rstrip(']')} cannot be read"
        for asset in layer.GetCompositionAssetDependencies():
            if not asset:
                continue
            if os.path.isabs(asset) or ".." in Path(asset).parts or "://" in asset:
                return (f"it refers to {asset!r}, outside its package (a usdz may name "
                        "the files it holds only)")
            todo.append(layer.ComputeAbsolutePath(asset))
    return None


def _primvar(api, name: str):
    pv = api.GetPrimvar(name)
    return pv if pv and pv.HasAuthoredValue() else None


def _per_corner(values: np.ndarray, interpolation: str, corner_point: np.ndarray,
                counts: np.ndarray) -> np.ndarray | None:
    """Values of a primvar or attribute, one row per corner, from its interpolation."""
    n_corners, n_faces = len(corner_point), len(counts)
    if interpolation == "faceVarying" and len(values) == n_corners:
        return values
    if interpolation in ("vertex", "varying") and len(values) > corner_point.max(initial=0):
        return values[corner_point]
    if interpolation == "uniform" and len(values) == n_faces:
        return np.repeat(values, counts, axis=0)
    if interpolation == "constant" and len(values) >= 1:
        return np.repeat(values[:1], n_corners, axis=0)
    return None


def _primvar_corners(pv, corner_point, counts, width: int) -> np.ndarray | None:
    """A primvar's (indexed or not) values per corner, (C, width) float64, or None."""
    values = pv.ComputeFlattened()
    if values is None:
        return None
    values = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    if values.shape[1] < width:
        return None
    return _per_corner(values[:, :width], pv.GetInterpolation(), corner_point, counts)


def _uv_primvar(api, uv_set: str | None, name: str, path: Path, role: str):
    from pxr import Sdf

    uv_types = (Sdf.ValueTypeNames.TexCoord2fArray, Sdf.ValueTypeNames.TexCoord2dArray,
                Sdf.ValueTypeNames.Float2Array, Sdf.ValueTypeNames.Double2Array)
    sets = sorted((pv for pv in api.GetPrimvars() if pv.GetTypeName() in uv_types
                   and pv.HasAuthoredValue()), key=lambda pv: pv.GetPrimvarName())
    names = [str(pv.GetPrimvarName()) for pv in sets]
    if uv_set is not None:
        if uv_set not in names:
            listed = ", ".join(repr(n) for n in names) or "none"
            raise InputError(f"{role}: mesh {name!r} has no UV set {uv_set!r} (its sets: "
                             f"{listed})", path)
        return sets[names.index(uv_set)]
    if "st" in names:
        return sets[names.index("st")]
    return sets[0] if sets else None


def _colors(api, corner_point, counts) -> np.ndarray | None:
    """RGBA per corner from displayColor (or the first colour primvar) when it is not
    constant, alpha from displayOpacity (1 where there is none)."""
    from pxr import Sdf

    colour_types = (Sdf.ValueTypeNames.Color3fArray, Sdf.ValueTypeNames.Color4fArray)
    candidates = [pv for pv in api.GetPrimvars() if pv.GetTypeName() in colour_types
                  and pv.HasAuthoredValue() and pv.GetInterpolation() != "constant"]
    candidates.sort(key=lambda pv: (pv.GetPrimvarName() != "displayColor",
                                    str(pv.GetPrimvarName())))
    if not candidates:
        return None
    pv = candidates[0]
    width = 4 if pv.GetTypeName() == Sdf.ValueTypeNames.Color4fArray else 3
    rgb = _primvar_corners(pv, corner_point, counts, width)
    if rgb is None:
        return None
    if width == 4:
        return rgb
    alpha = None
    opacity = _primvar(api, "displayOpacity")
    if opacity is not None and pv.GetPrimvarName() == "displayColor":
        alpha = _primvar_corners(opacity, corner_point, counts, 1)
    return np.c_[rgb, np.ones(len(rgb)) if alpha is None else alpha[:, 0]]


def _materials(prim, n_faces: int, bound_materials: dict | None = None
               ) -> tuple[np.ndarray | None, list[str] | None]:
    """Each face's material (materialBind subsets, else the mesh's binding); each bound
    material is also kept in `bound_materials` (name -> UsdShade.Material)."""
    from pxr import UsdGeom, UsdShade

    found = {} if bound_materials is None else bound_materials

    def bound(p) -> str | None:
        material, _ = UsdShade.MaterialBindingAPI(p).ComputeBoundMaterial()
        if not material:
            return None
        found.setdefault(material.GetPrim().GetName(), material)
        return material.GetPrim().GetName()

    subsets = UsdGeom.Subset.GetGeomSubsets(UsdGeom.Imageable(prim), "face",
                                            "materialBind")
    own = bound(prim)
    if not subsets:
        return (None, None) if own is None else (np.zeros(n_faces, np.int32), [own])
    names = [own or ""]
    face_material = np.zeros(n_faces, np.int32)
    for subset in subsets:
        indices = np.asarray(subset.GetIndicesAttr().Get() or [], dtype=np.int64)
        name = bound(subset.GetPrim()) or subset.GetPrim().GetName()
        if name not in names:
            names.append(name)
        indices = indices[(indices >= 0) & (indices < n_faces)]
        face_material[indices] = names.index(name)
    return face_material, names


def _prim_mesh(prim, cache, up: np.ndarray, scale: float, uv_set: str | None,
               path: Path, role: str) -> PolygonMesh | None:
    """One Mesh prim in world space (+Y up, metres), per corner."""
    from pxr import UsdGeom

    mesh = UsdGeom.Mesh(prim)
    name = _part_name(prim)
    points = mesh.GetPointsAttr().Get()
    counts = mesh.GetFaceVertexCountsAttr().Get()
    indices = mesh.GetFaceVertexIndicesAttr().Get()
    if points is None or counts is None or indices is None or len(points) == 0:
        return None
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    corner_point = np.asarray(indices, dtype=np.int64)
    if (counts < 0).any() or counts.sum() != len(corner_point):
        raise InputError(f"{role}: mesh {name!r} has face vertex counts that sum to "
                         f"{int(counts.sum())}, not its {len(corner_point)} indices", path)
    if len(corner_point) and (corner_point.min() < 0 or corner_point.max() >= len(points)):
        raise InputError(f"{role}: mesh {name!r} has face vertex indices outside its "
                         f"{len(points)} points", path)
    api = UsdGeom.PrimvarsAPI(prim)
    normals = None
    pv = _primvar(api, "normals")
    if pv is not None:
        normals = _primvar_corners(pv, corner_point, counts, 3)
    elif mesh.GetNormalsAttr().HasAuthoredValue():
        values = np.asarray(mesh.GetNormalsAttr().Get(), dtype=np.float64).reshape(-1, 3)
        normals = _per_corner(values, mesh.GetNormalsInterpolation(), corner_point, counts)
    uv_pv = _uv_primvar(api, uv_set, name, path, role)
    uvs = None if uv_pv is None else _primvar_corners(uv_pv, corner_point, counts, 2)
    colors = _colors(api, corner_point, counts)
    bound_materials: dict = {}
    face_material, material_names = _materials(prim, len(counts), bound_materials)
    matrix = np.array(cache.GetLocalToWorldTransform(prim), dtype=np.float64)
    a = matrix[:3, :3] @ up * scale
    t = matrix[3, :3] @ up * scale
    det = float(np.linalg.det(a))
    if not (np.isfinite(a).all() and np.isfinite(t).all() and abs(det) > 1e-30):
        raise InputError(f"{role}: prim {str(prim.GetPath())!r} has a singular or "
                         "non-finite transform", path)
    left = mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded
    return PolygonMesh(name, points, corner_point, counts, normals, uvs, colors,
                       face_material, material_names, (det < 0) != left, (a, t),
                       _material_textures(bound_materials, path))


#: UsdUVTexture wrap tokens -> `textures.Sampler` wraps ("black", outside the texture
#: reads black, is read as clamp: the edge texel, not black).
_USD_WRAPS = {"repeat": "repeat", "clamp": "clamp", "mirror": "mirror", "black": "clamp"}


def _material_textures(materials: dict, path: Path) -> dict:
    """The textures of bound materials (name -> UsdShade.Material) whose surface is a
    UsdPreviewSurface: the UsdUVTexture files its ``diffuseColor`` and ``normal`` inputs
    are connected to (`_texture_ref`), as `textures.MaterialTextures`."""
    from .textures import MaterialTextures

    out = {}
    for name, material in materials.items():
        try:
            surface = material.ComputeSurfaceSource()[0]
        except Exception:  # noqa: BLE001 - a broken network reads as none
            continue
        if not surface or surface.GetIdAttr().Get() != "UsdPreviewSurface":
            continue
        refs = [_texture_ref(surface, which, path) for which in ("diffuseColor", "normal")]
        if any(refs):
            out[name] = MaterialTextures(refs[0], refs[1])
    return out


def _packaged_bytes(resolved: str, package: Path) -> bytes | None:
    """The bytes of a file inside a usdz package (``pkg.usdz[textures/a.png]``, as the
    stage resolved it), read through usd-core's resolver, or None: not there, or larger
    than the package itself (a package holds its files stored, not compressed)."""
    from pxr import Ar

    try:
        with _quiet_stderr():
            asset = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
        if not asset or asset.GetSize() > package.stat().st_size:
            return None
        return bytes(asset.GetBuffer())
    except Exception:  # noqa: BLE001 - any resolver failure: the texture is unreadable
        return None


def _texture_ref(surface, which: str, path: Path):
    """A `textures.TextureRef` of the UsdUVTexture that input `which` of UsdPreviewSurface
    `surface` is connected to, or None: its ``inputs:file`` as the stage resolved it
    (inside the folder of the file given, else a problem), its wraps (`_USD_WRAPS`),
    and for a normal map the scale s that its ``inputs:scale`` / ``inputs:bias`` make
    of x and y when they decode s (2 c - 1) (Blender writes 2 and -1: s = 1)."""
    from pxr import UsdShade

    from .textures import Sampler, TextureRef, inside_folder

    inp = surface.GetInput(which)
    if not inp or not inp.HasConnectedSource():
        return None
    source = UsdShade.Shader(inp.GetConnectedSource()[0].GetPrim())
    if not source or source.GetIdAttr().Get() != "UsdUVTexture":
        return None
    file_input = source.GetInput("file")
    asset = file_input.Get() if file_input else None
    if asset is None or not asset.path:
        return None

    def token(name: str, default: str) -> str:
        value = source.GetInput(name).Get() if source.GetInput(name) else None
        return _USD_WRAPS.get(str(value), default)

    sampler = Sampler((token("wrapS", "repeat"), token("wrapT", "repeat")))
    scale = 1.0
    if which == "normal":
        s = source.GetInput("scale").Get() if source.GetInput("scale") else None
        b = source.GetInput("bias").Get() if source.GetInput("bias") else None
        if s is not None and b is not None and abs(s[0] - s[1]) < 1e-9 and abs(
                b[0] + s[0] / 2) < 1e-9 and abs(b[1] + s[1] / 2) < 1e-9 and s[0] > 0:
            scale = float(s[0]) / 2.0
    common = {"sampler": sampler, "scale": scale}
    resolved = asset.resolvedPath or ""
    if "[" in resolved:  # inside a usdz package: its bytes, through the stage's resolver
        data = _packaged_bytes(resolved, path)
        if data is None:
            return TextureRef(str(path), asset.path, problem="it cannot be read from the "
                              "usdz package", **common)
        return TextureRef(str(path), f"{asset.path} (in the package)", data=data, **common)
    name = os.path.relpath(resolved, path.parent) if resolved else asset.path
    found, problem = inside_folder(path.parent, name)
    return TextureRef(str(path), asset.path, path=found, problem=problem, **common)


def _part_name(prim) -> str:
    """The name of a Mesh prim's part: its parent's when that is an Xform holding only
    this prim (the object of a DCC's export: Blender writes /root/door_low/door_low_mesh,
    Maya and Houdini alike), else its own."""
    from pxr import UsdGeom

    parent = prim.GetParent()
    if parent and parent.IsA(UsdGeom.Xform) and len(parent.GetAllChildren()) == 1:
        return parent.GetName()
    return prim.GetName()


def _stage_features(stage) -> list[str]:
    """What the stage holds that a bake reads nothing of, worded for the warning."""
    from pxr import Usd

    kinds: dict[str, int] = {}
    animated = 0
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        kind = prim.GetTypeName()
        if kind in ("SkelRoot", "Skeleton", "BlendShape", "NurbsPatch", "NurbsCurves",
                    "BasisCurves", "PointInstancer", "HermiteCurves"):
            kinds[kind] = kinds.get(kind, 0) + 1
        if kind == "Mesh":
            scheme = prim.GetAttribute("subdivisionScheme").Get()
            if scheme not in (None, "none"):
                kinds["subdivision"] = kinds.get("subdivision", 0) + 1
            attr = prim.GetAttribute("points")
            animated += bool(attr and attr.GetNumTimeSamples() > 1)
    found = []
    if animated or stage.HasAuthoredTimeCodeRange():
        found.append("animation (the default time is read)")
    if kinds.get("SkelRoot") or kinds.get("Skeleton"):
        found.append("skinning (the unposed mesh is read)")
    if kinds.get("BlendShape"):
        found.append("blend shapes (the base mesh is read)")
    if kinds.get("subdivision"):
        found.append(f"{kinds['subdivision']} subdivision surface(s) (the control mesh is "
                     "read, not subdivided)")
    curves = sum(kinds.get(k, 0) for k in ("NurbsPatch", "NurbsCurves", "BasisCurves",
                                           "HermiteCurves"))
    if curves:
        found.append(f"{curves} NURBS patch(es) or curve(s) (not meshes: not read)")
    if kinds.get("PointInstancer"):
        found.append(f"{kinds['PointInstancer']} point instancer(s) (their instances are "
                     "not read)")
    return found


def read_usd(path: Path, role: str = "mesh", uv_set: str | None = None
             ) -> list[TrianglePart]:
    """The Mesh prims of a USD file as triangle parts, in stage order (see the module
    docstring). Raises `InputError` naming the file for what usd-core cannot read, for
    a dependency missing or outside its folder, and for a stage without meshes."""
    from pxr import Tf, Usd, UsdGeom

    path = Path(path)
    try:
        with _quiet_stderr():
            problem = (_layer_problem(path) if path.suffix.lower() != ".usdz"
                       else _package_problem(path))
            stage = None if problem else Usd.Stage.Open(str(path))
    except Tf.ErrorException as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
        reason = lines[0].split(" : ", 1)[-1].strip("'") if lines else "unreadable"
        raise InputError(f"cannot read {role}: not a valid USD file ({reason[:200]})",
                         path) from None
    if problem:
        raise InputError(f"cannot read {role}: {problem}", path)
    for what in _stage_features(stage):
        log.warning("%s: %s holds %s", path, role, what)
    up = _Z_UP if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z else np.eye(3)
    scale = float(UsdGeom.GetStageMetersPerUnit(stage) or 1.0)
    cache = UsdGeom.XformCache(Usd.TimeCode.Default())
    meshes = []
    for prim in stage.Traverse(Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.Mesh) and UsdGeom.Imageable(prim).ComputeVisibility() != "invisible":
            m = _prim_mesh(prim, cache, up, scale, uv_set, path, role)
            if m is not None:
                meshes.append(m)
    names = [m.name for m in meshes]
    parts = [corner_part(m) for m in meshes]
    for part, name in zip(parts, names, strict=True):
        part.name = name
    dropped = sum(p.dropped for p in parts)
    if dropped:
        log.warning("%s: %s has %d point or line faces (fewer than 3 corners); not read",
                    path, role, dropped)
    return [p for p in parts if len(p.faces)]
