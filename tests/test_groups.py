"""Bake groups: which low-poly part sees which high-poly parts, by name.

Name rules are checked against hand-written expectations; the end-to-end case bakes two
low parts at the same place against their own high parts plus a shared, unsuffixed one
and checks every texel's height against the surface it must see.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
from analytic import grid_mesh

from bakecli import BakeSettings, bake
from bakecli.groups import faces_of_parts, group_key, match_groups
from bakecli.mesh.meshio import MeshArrays, combine


@pytest.mark.parametrize("name, key", [
    ("door_low", ("door", "low")),
    ("Door_Low.001", ("door", "low")),
    ("DOOR_HIGH", ("door", "high")),
    ("door_lo", ("door", "low")),
    ("door_hi_2", ("door", "high")),
    ("door-high", ("door", "high")),
    ("door.high", ("door", "high")),
    ("door high 3", ("door", "high")),
    ("big_door_high", ("big_door", "high")),
    ("door_high_low", ("door_high", "low")),  # the last suffix counts
    (" lid_hi ", ("lid", "high")),
    ("Door_Lo", ("door", "low")),
    ("door_LO.002", ("door", "low")),
    ("DOOR_lo_3", ("door", "low")),
    ("door_high2", ("door", "high")),
    ("Door_HI.010", ("door", "high")),
])
def test_group_key_reads_role_suffixes(name, key):
    assert group_key(name) == key


@pytest.mark.parametrize("name", ["door", "low", "high", "slow", "doorhigh", "door_higher",
                                  "hi_door", "mesh", ""])
def test_names_without_a_role_suffix_have_no_key(name):
    assert group_key(name) is None


def test_parts_match_by_key_case_insensitively():
    groups = match_groups(["a_low", "B_LO"], ["b_high", "A_High"])
    assert sorted(groups) == [([0], [1]), ([1], [0])]


def test_numbered_parts_join_the_group_of_their_key():
    """Blender's duplicates (.001) and numbered exports (_2) of one key, low and high, in
    any case and either suffix form, make one group; a shared part joins it."""
    groups = match_groups(["door_low.001", "Door_LO_2", "lid_lo"],
                          ["DOOR_HI.001", "screws", "door_high_2", "Lid_High.003"])
    assert sorted(groups) == [([0, 1], [0, 1, 2]), ([2], [1, 3])]


def test_unsuffixed_high_parts_are_shared_by_every_group():
    groups = match_groups(["a_low", "b_low"], ["a_high", "bolts", "b_high", "b_hi.001"])
    assert sorted(groups) == [([0], [0, 1]), ([1], [1, 2, 3])]


def test_unmatched_low_parts_see_every_high_part(caplog):
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        groups = match_groups(["a_low", "c_low", "plain"], ["a_high", "b_high"])
    assert sorted(groups) == [([0], [0]), ([1, 2], [0, 1])]
    assert "'c_low'" in caplog.text and "'plain'" not in caplog.text


def test_no_names_make_one_group_without_warnings(caplog):
    with caplog.at_level(logging.WARNING, logger="bakecli"):
        assert match_groups(["mesh"], ["mesh", "mesh"]) == [([0], [0, 1])]
        assert match_groups(["crate_low"], ["spot_high"]) == [([0], [0])]
    assert caplog.text == ""


def test_faces_of_parts():
    face_part = np.array([0, 1, 2, 1, 0], np.int32)
    assert faces_of_parts(face_part, [1, 2]).tolist() == [False, True, True, True, False]


def _plane(z: float, lo: float, hi: float, name: str) -> MeshArrays:
    x, y, faces = grid_mesh(5, 0.0, 1.0)
    x, y = lo + x * (hi - lo), -0.1 + 1.23 * y  # cells not square: no diagonal on u = v
    return MeshArrays(np.stack([x, y, np.full_like(x, z)], 1), faces,
                      np.tile([0.0, 0.0, 1.0], (len(x), 1)), part_names=[name])


def _low_part(u0: float, name: str) -> MeshArrays:
    """The unit quad at z = 0 with UVs in the half [u0, u0 + 0.5] of the map."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    uv = np.stack([u0 + 0.5 * pos[:, 0], pos[:, 1]], axis=1)
    return MeshArrays(pos, np.array([[0, 1, 2], [0, 2, 3]]), np.tile([0.0, 0, 1], (4, 1)),
                      uv, part_names=[name])


def test_each_group_sees_its_own_and_the_shared_high_parts():
    """Two low quads at one place; a_high at z = 0.01, b_high at z = 0.015, and a shared
    'rim' at z = 0.02 over x > 0.75. Part a must bake 0.01 (0.02 on the rim), part b
    0.015 (0.02 on the rim); without groups both bake the outermost, 0.015."""
    low = combine([_low_part(0.0, "a_low"), _low_part(0.5, "b_low")])
    high = combine([_plane(0.01, -0.1, 1.1, "a_high"), _plane(0.015, -0.1, 1.1, "b_high"),
                    _plane(0.02, 0.75, 1.1, "rim")])
    settings = BakeSettings(size=(128, 64), samples=1, maps=("height",))
    result = bake(low, high, settings)
    h = result.maps["height"]
    x = ((np.arange(128) % 64) + 0.5) / 64  # each half of the map spans the quad's x
    rim = x > 0.75
    expect = np.where(rim, 0.02, np.where(np.arange(128) < 64, 0.01, 0.015))
    assert np.allclose(h, expect[None, :], atol=1e-6)
    assert result.stats["texels_missed"] == 0
    mixed = bake(low, high, settings, groups=False)
    assert np.allclose(mixed.maps["height"], np.where(rim, 0.02, 0.015)[None, :], atol=1e-6)
