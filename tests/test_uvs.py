"""uvs: what check_uvs reports and warns about a UV layout, and when unwrap_if_needed
unwraps.

- `check_uvs` on hand-built layouts whose counts are known: faces with a UV outside
  [0, 1] (beyond a 1e-6 tolerance; on the border is inside), faces of zero UV area
  (collinear or repeated UVs; a tiny but real area is not zero), and the warning that
  names the file and the count, given only when something lies outside.
- `unwrap_if_needed` under auto / always / never, with and without UVs and with a cage:
  which calls unwrap (recorded by a stand-in), with what resolution and padding, and what
  is refused. One real unwrap (xatlas in its child process) of a tetrahedron: UVs in
  [0, 1], the same triangles in space, and a layout check_uvs finds clean.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from bakecli import unwrap as unwrap_module
from bakecli.errors import InputError
from bakecli.mesh.meshio import MeshArrays
from bakecli.settings import BakeSettings
from bakecli.uvs import check_uvs, unwrap_if_needed


def _mesh_of_uv_triangles(uv_triangles, path: str = "") -> MeshArrays:
    """One face per UV triangle (3, 2), each with its own 3 vertices in the plane z = 0."""
    uv = np.asarray(uv_triangles, float).reshape(-1, 2)
    pos = np.tile([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], (len(uv) // 3, 1))
    faces = np.arange(len(uv)).reshape(-1, 3)
    return MeshArrays(pos, faces, None, uv, path=path)


INSIDE = [[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]]
BORDER = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]  # on the border: inside
JUST_OVER = [[0.0, 0.0], [1.0 + 1e-7, 0.0], [0.5, 1.0]]  # within the tolerance: inside


@pytest.mark.parametrize("triangles, outside, zero", [
    ([INSIDE], 0, 0),
    ([INSIDE, BORDER, JUST_OVER], 0, 0),
    ([[[0.2, 0.2], [1.5, 0.2], [0.5, 0.8]]], 1, 0),  # u > 1
    ([[[0.2, -0.2], [0.8, 0.2], [0.5, 0.8]]], 1, 0),  # v < 0
    ([[[1.1, 1.1], [1.9, 1.1], [1.5, 1.9]]], 1, 0),  # a whole tile over: wraps
    ([[[0.2, 0.2], [1.0 + 1e-5, 0.2], [0.5, 0.8]]], 1, 0),  # just beyond the tolerance
    ([[[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]]], 0, 1),  # collinear
    ([[[0.3, 0.3], [0.3, 0.3], [0.7, 0.2]]], 0, 1),  # two corners at one UV
    ([[[0.3, 0.3], [0.3 + 1e-6, 0.3], [0.3, 0.3 + 1e-6]]], 0, 0),  # tiny, but an area
    ([[[-0.5, 0.5], [1.5, 0.5], [0.5, 0.5]]], 1, 1),  # both at once
    ([INSIDE, [[2, 0], [3, 0], [2, 1]], [[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]],
      [[-1, -1], [0, 0], [1, 1]]], 2, 2),
])
def test_check_uvs_counts_faces_outside_and_of_zero_area(triangles, outside, zero):
    report = check_uvs(_mesh_of_uv_triangles(triangles))
    assert report == {"faces_outside_unit_square": outside, "faces_zero_uv_area": zero}


def test_check_uvs_warns_with_the_file_and_the_count(caplog):
    tris = [INSIDE, [[0.2, 0.2], [1.5, 0.2], [0.5, 0.8]], INSIDE,
            [[0.2, -3], [0.8, 0.2], [0.5, 0.8]], INSIDE]
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        check_uvs(_mesh_of_uv_triangles(tris, path="crate_low.obj"))
    assert len(caplog.records) == 1
    assert "crate_low.obj: 2 of 5 faces have UVs outside [0, 1]" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        check_uvs(_mesh_of_uv_triangles(tris[:2]))
    assert "low-poly: 1 of 2 faces" in caplog.text


def test_check_uvs_is_silent_for_a_layout_inside_the_unit_square(caplog):
    with caplog.at_level(logging.DEBUG, logger="bakecli"):
        report = check_uvs(_mesh_of_uv_triangles(
            [INSIDE, BORDER, JUST_OVER, [[0.1, 0.1], [0.5, 0.5], [0.9, 0.9]]]))
    assert report["faces_zero_uv_area"] == 1  # counted for the stats, not warned about
    assert caplog.text == ""


def _tetrahedron(uvs: bool, path: str = "") -> MeshArrays:
    pos = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    faces = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    uv = np.array([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9], [0.5, 0.4]]) if uvs else None
    return MeshArrays(pos, faces, None, uv, path=path)


@pytest.fixture
def unwrap_calls(monkeypatch):
    """unwrap replaced by a recorder (no xatlas): returns the mesh with UVs at 0.5."""
    calls = []

    def fake(mesh, *, resolution, padding):
        calls.append((mesh, resolution, padding))
        return MeshArrays(mesh.positions, mesh.faces, mesh.normals,
                          np.full((len(mesh.positions), 2), 0.5))

    monkeypatch.setattr(unwrap_module, "unwrap", fake)
    return calls


@pytest.mark.parametrize("mode", ["auto", "never"])
def test_a_low_poly_with_uvs_keeps_them_unless_always(unwrap_calls, mode):
    low = _tetrahedron(uvs=True)
    out, unwrapped = unwrap_if_needed(low, None, BakeSettings(size=64, unwrap=mode))
    assert out is low and unwrapped is False
    assert unwrap_calls == []


@pytest.mark.parametrize("mode, uvs", [("auto", False), ("always", False), ("always", True)])
def test_unwrap_runs_when_asked_or_when_there_are_no_uvs(unwrap_calls, mode, uvs):
    low = _tetrahedron(uvs=uvs)
    out, unwrapped = unwrap_if_needed(low, None, BakeSettings(size=(300, 500), padding=10,
                                                              unwrap=mode))
    assert unwrapped is True
    assert len(unwrap_calls) == 1
    mesh, resolution, padding = unwrap_calls[0]
    assert mesh is low
    assert (resolution, padding) == (500, 5)  # the larger side; half the edge padding
    assert np.all(out.uvs == 0.5)


@pytest.mark.parametrize("size, padding, expect", [
    (64, 3, 2),  # half of 3 is 1: never under 2
    (64, 0, 2),
    (2048, None, 8),  # the default padding at 2048 is 16
    ((1024, 4096), None, 16),  # default at 4096: 32
])
def test_unwrap_padding_is_half_the_edge_padding_at_least_two(unwrap_calls, size, padding,
                                                              expect):
    unwrap_if_needed(_tetrahedron(uvs=False), None,
                     BakeSettings(size=size, padding=padding))
    assert unwrap_calls[0][1:] == (max(BakeSettings(size=size).size), expect)


def test_no_uvs_under_never_is_refused(unwrap_calls):
    with pytest.raises(InputError, match=r"^low\.obj: low-poly has no UVs and --unwrap is "
                                         r"never$") as info:
        unwrap_if_needed(_tetrahedron(uvs=False, path="low.obj"), None,
                         BakeSettings(size=64, unwrap="never"))
    assert info.value.path == "low.obj"
    assert unwrap_calls == []


@pytest.mark.parametrize("mode, uvs", [("auto", False), ("always", True)])
def test_a_cage_refuses_an_unwrap(unwrap_calls, mode, uvs):
    low = _tetrahedron(uvs=uvs, path="low.obj")
    with pytest.raises(InputError, match="--cage needs a low-poly with UVs"):
        unwrap_if_needed(low, _tetrahedron(uvs=False), BakeSettings(size=64, unwrap=mode))
    assert unwrap_calls == []


def test_a_cage_with_uvs_on_the_low_poly_is_fine(unwrap_calls):
    low = _tetrahedron(uvs=True)
    assert unwrap_if_needed(low, _tetrahedron(uvs=False), BakeSettings(size=64)) == (low, False)


def test_xatlas_unwraps_a_tetrahedron_in_its_child_process():
    low = _tetrahedron(uvs=False, path="tet.obj")
    out, unwrapped = unwrap_if_needed(low, None, BakeSettings(size=64))
    assert unwrapped is True and out.uvs is not None
    assert out.uvs.shape == (len(out.positions), 2)
    assert np.all((out.uvs >= 0) & (out.uvs <= 1))
    assert len(out.faces) == 4 and len(out.positions) >= 4  # split at seams, never fewer
    # every output vertex is an input vertex, and the faces are the same triangles in space
    assert all((low.positions == p).all(axis=1).any() for p in out.positions)
    key = sorted(tuple(sorted(map(tuple, t))) for t in out.positions[out.faces])
    assert key == sorted(tuple(sorted(map(tuple, t))) for t in low.positions[low.faces])
    assert check_uvs(out) == {"faces_outside_unit_square": 0, "faces_zero_uv_area": 0}
    assert out.path == "tet.obj"
