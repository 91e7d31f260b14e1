"""inputs: what the bake's first stage accepts and refuses.

- `load_inputs`: meshes built in memory are taken as they are (the same objects) after
  the checks a file gets on load (no faces, indices out of range, NaN: refused, naming
  the role); paths are loaded; a list of high-polys is combined, each keeping its part
  names; an empty list and a missing cage are refused.
- `check_memory`: the estimate is `memory_needed`'s closed form (bytes per texel of the
  maps kept whole, an encoded copy, 512 MiB fixed, 256 MiB for streamed writers); a bake
  is refused one byte over what is available and passes at exactly that; streamed maps
  lower the memory estimate but not the address-space one (ulimit -v); the address
  space is asked for the bake's threads.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from analytic import unit_quad

from bakecli import inputs
from bakecli.errors import BakeFailed, InputError
from bakecli.inputs import STREAM_RESERVE, check_memory, load_inputs, memory_needed
from bakecli.mesh.meshio import MeshArrays
from bakecli.settings import BakeSettings

MiB = 2**20
QUAD_OBJ = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n" \
           "f 1/1 2/2 3/3\nf 1/1 3/3 4/4\n"


def _plane(z: float, name: str) -> MeshArrays:
    q = unit_quad()
    return MeshArrays(q.positions + [0, 0, z], q.faces, q.normals, q.uvs, part_names=[name])


def test_meshes_in_memory_are_taken_as_given():
    low, high = unit_quad(), _plane(0.01, "detail")
    got = load_inputs(low, high, BakeSettings(size=16))
    assert got[0] is low and got[1] is high and got[2] is None


def test_a_list_of_high_polys_is_combined_keeping_part_names():
    a, b = _plane(0.01, "a_high"), _plane(0.02, "b_high")
    _, high, _ = load_inputs(unit_quad(), [a, b], BakeSettings(size=16))
    assert high.part_names == ["a_high", "b_high"]
    assert np.array_equal(high.positions, np.concatenate([a.positions, b.positions]))
    assert np.array_equal(high.faces, np.concatenate([a.faces, b.faces + 4]))
    assert high.face_part.tolist() == [0, 0, 1, 1]
    single = _plane(0.03, "c")
    assert load_inputs(unit_quad(), [single], BakeSettings(size=16))[1] is single


def test_paths_are_loaded(tmp_path):
    (tmp_path / "crate_low.obj").write_text(QUAD_OBJ)
    (tmp_path / "crate_high.obj").write_text(QUAD_OBJ.replace("v 0 0 0", "v 0 0 0.5"))
    (tmp_path / "crate_cage.obj").write_text(QUAD_OBJ)
    low, high, cage = load_inputs(tmp_path / "crate_low.obj", str(tmp_path / "crate_high.obj"),
                                  BakeSettings(size=16, cage=str(tmp_path / "crate_cage.obj")))
    assert low.path == str(tmp_path / "crate_low.obj")
    assert high.path == str(tmp_path / "crate_high.obj")
    assert cage is not None and cage.path == str(tmp_path / "crate_cage.obj")
    assert len(low.faces) == len(high.faces) == len(cage.faces) == 2
    assert high.positions[:, 2].max() == 0.5
    # a file and a mesh in memory, combined: the file's parts keep their names
    _, both = load_inputs(low, [tmp_path / "crate_high.obj", _plane(0.2, "extra")],
                          BakeSettings(size=16))[:2]
    assert both.part_names == ["crate_high", "extra"] and len(both.faces) == 4


def test_no_high_poly_is_refused():
    with pytest.raises(InputError, match="no high-poly mesh given"):
        load_inputs(unit_quad(), [], BakeSettings(size=16))


def test_a_missing_cage_is_refused(tmp_path):
    with pytest.raises(InputError, match="cage file does not exist"):
        load_inputs(unit_quad(), _plane(0.01, "h"),
                    BakeSettings(size=16, cage=str(tmp_path / "cage.obj")))


def _broken(kind: str) -> MeshArrays:
    q = unit_quad()
    if kind == "nan":
        pos = q.positions.copy()
        pos[2, 1] = np.nan
        return MeshArrays(pos, q.faces, q.normals, q.uvs)
    if kind == "index":
        return MeshArrays(q.positions, [[0, 1, 4]], q.normals, q.uvs)
    return MeshArrays(q.positions, np.zeros((0, 3), int), q.normals, q.uvs)


@pytest.mark.parametrize("kind, message", [
    ("nan", "has NaN or infinite positions at 1 of its 4 vertices"),
    ("index", "has face indices outside its 4 vertices"),
    ("empty", "has no triangles"),
])
@pytest.mark.parametrize("role", ["low-poly", "high-poly"])
def test_meshes_in_memory_get_the_checks_of_a_file(kind, message, role):
    bad, good = _broken(kind), _plane(0.01, "h")
    low, high = (bad, good) if role == "low-poly" else (good, bad)
    with pytest.raises(InputError, match=f"^{role} {message}"):
        load_inputs(low, high, BakeSettings(size=16))
    if role == "high-poly" and kind != "empty":  # also when combined from a list (the bad
        # one's vertices last: the counts are of the combined mesh)
        with pytest.raises(InputError, match="^high-poly " + re.sub(r"\d+", r"\\d+", message)):
            load_inputs(good, [good, bad], BakeSettings(size=16))


# ---------------------------------------------------------------------- memory


@pytest.mark.parametrize("maps, streamed, per_texel", [
    (("normal-object", "normal-tangent", "height"), (), 6 + 28 + 17),
    (("height",), (), 6 + 4 + 5),
    (("normal-object",), (), 6 + 12 + 9),
    (("normal-object", "height"), ("normal-object",), 6 + 4 + 5),
    (("normal-object", "height"), ("normal-object", "height"), 6),
])
def test_memory_needed_closed_form(maps, streamed, per_texel):
    settings = BakeSettings(size=(300, 200), maps=maps)
    fixed = 512 * MiB + (STREAM_RESERVE if streamed else 0)
    assert memory_needed(settings, list(streamed)) == 300 * 200 * per_texel + fixed


@pytest.fixture
def machine(monkeypatch):
    """The machine's figures, set by the test: memory available, address space left (None:
    no limit), and the thread counts the address space was asked for."""
    state = {"memory": None, "space": None, "asked": []}
    monkeypatch.setattr(inputs, "available_memory", lambda: state["memory"])

    def space(threads):
        state["asked"].append(threads)
        return state["space"]

    monkeypatch.setattr(inputs, "address_space_left", space)
    monkeypatch.setattr(inputs, "available_cores", lambda: 5)
    return state


SETTINGS = BakeSettings(size=(1000, 1000), maps=("normal-object", "height"))


def test_memory_exactly_enough_passes_one_byte_less_fails(machine):
    need = memory_needed(SETTINGS, [])
    machine["memory"] = need
    check_memory(SETTINGS)
    machine["memory"] = need - 1
    with pytest.raises(BakeFailed) as info:
        check_memory(SETTINGS)
    assert str(info.value) == (f"a 1000x1000 bake of normal-object, height needs about "
                               f"{need / 2**30:.1f} GiB of memory; this machine has "
                               f"{(need - 1) / 2**30:.1f} GiB available")


def test_unknown_memory_and_no_limit_pass(machine):
    check_memory(BakeSettings(size=(16384, 16384)))
    assert machine["asked"] == [5]  # all cores when --threads is not given


def test_streamed_maps_need_less_memory(machine):
    """At 4096 the kept maps' 30 bytes a texel outweigh the streamed writers' 256 MiB."""
    settings = SETTINGS.replace(size=4096)
    streamed = ["normal-object", "height"]
    machine["memory"] = memory_needed(settings, streamed)
    assert machine["memory"] < memory_needed(settings, [])
    check_memory(settings, streamed)
    with pytest.raises(BakeFailed, match="this machine has"):
        check_memory(settings)


def test_the_address_space_is_held_to_the_maps_kept_whole(machine):
    """Under ulimit -v even a streamed bake needs the estimate of maps kept whole."""
    settings = SETTINGS.replace(threads=3)
    need_whole = memory_needed(settings, [])
    machine["memory"] = 10 * need_whole
    machine["space"] = need_whole
    check_memory(settings, ["normal-object", "height"])
    assert machine["asked"] == [3]
    machine["space"] = need_whole - 1
    with pytest.raises(BakeFailed) as info:
        check_memory(settings, ["normal-object", "height"])
    assert "the address-space limit (ulimit -v) leaves" in str(info.value)
    assert f"needs about {need_whole / 2**30:.1f} GiB" in str(info.value)
