"""mesh/: mesh files in and out, as plain arrays.

meshio
    `MeshArrays`, the one in-memory mesh of the package; `load_mesh` (OBJ, PLY, STL,
    glTF/GLB, OFF, with the checks every input mesh passes), `write_mesh`.
meshread
    PLY and OBJ read straight into numpy arrays without importing trimesh (the arrays
    trimesh gave, bit for bit), and the one reading of PLY headers (`ply_header`).
glb
    The writer (and reader, for tests) of a low-poly with its MikkTSpace tangents as
    binary glTF (``--export-tangents``).

Import the modules themselves (``from bakecli.mesh.meshio import load_mesh``): this
package re-exports nothing.
"""
