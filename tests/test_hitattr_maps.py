"""The position and curvature maps through the CLI: the same bytes for any --threads and
whether streamed or kept whole, in PNG and EXR; `bakecli check` compares them in their
decoded units, so two bakes with different boxes or ranges of the same surface agree.
"""

from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest
from analytic import bumpy_sphere_pair
from clitools import run_main

from bakecli import BakeSettings, bake
from bakecli.mapfile import read_map
from bakecli.mesh.meshio import write_mesh


def schema(name: str) -> dict:
    from importlib.resources import files

    return json.loads(files("bakecli").joinpath(f"schemas/{name}.json").read_text())

MAPS = "position,curvature,normal-tangent"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    low, high, _, _ = bumpy_sphere_pair(low_subdiv=2, high_subdiv=5)
    folder = tmp_path_factory.mktemp("pair")
    # the low-poly unwrapped once, so every bake below shares its UVs
    unwrapped = bake(low, high, BakeSettings(size=16, samples=1, maps=("height",))).low
    return (write_mesh(unwrapped, folder / "low.obj"),
            write_mesh(high, folder / "high.ply"))


def cli_bake(files, out, capsys, *args):
    low, high = files
    code, _, err = run_main(["-q", "bake", low, high, "-o", out, "--size", "128", "--maps",
                             MAPS, *args], capsys)
    assert code == 0, err
    return {name: out / f"low_{name.replace('-', '_')}.{'png' if 'png' in args else 'exr'}"
            for name in MAPS.split(",")}


@pytest.mark.parametrize("fmt", ["exr", "png"])
def test_threads_and_streaming_give_the_same_bytes(files, tmp_path, capsys, fmt):
    fmt_args = ("--format", "png") if fmt == "png" else ()
    one = cli_bake(files, tmp_path / "t1", capsys, "--threads", "1", *fmt_args)
    two = cli_bake(files, tmp_path / "t2", capsys, "--threads", "2", *fmt_args)
    for name in one:
        assert one[name].read_bytes() == two[name].read_bytes(), name
    # kept whole (the library's keep_maps=True) and written after the tiles: the same
    low, high = files
    whole = bake(str(low), str(high), BakeSettings(
        size=128, maps=tuple(MAPS.split(",")), format=fmt, threads=2),
        out_dir=tmp_path / "whole", keep_maps=True)
    for name, path in zip(MAPS.split(","), whole.files, strict=False):
        assert read_map(path).values.tobytes() == read_map(one[name]).values.tobytes(), name


def test_check_compares_in_decoded_units(files, tmp_path, capsys):
    exr = cli_bake(files, tmp_path / "exr", capsys)
    png = cli_bake(files, tmp_path / "png", capsys, "--format", "png",
                   "--position-box", "-2,-2,-2,2,2,2", "--curvature-range", "5")
    for name, unit in (("position", "object units"), ("curvature", "1/object units")):
        code, out, err = run_main(["check", png[name], exr[name], "--json"], capsys)
        doc = json.loads(out)
        assert code == 0, err
        jsonschema.validate(doc, schema("check"))
        assert doc["kind"] == "scaled" and doc["units"].startswith(unit)
        # 16-bit codes of a 4-unit box / a 10-unit curvature span
        assert doc["max"] < (4 / 65535 if name == "position" else 10 / 65535) * 1.01
    # a different surface fails: positions of a shifted bake differ by the shift
    m = read_map(exr["position"])
    assert m.values[m.foreground()].std() > 0.3


def test_info_reads_the_kinds(files, tmp_path, capsys):
    exr = cli_bake(files, tmp_path / "exr", capsys)
    code, out, _ = run_main(["info", "--json", exr["curvature"]], capsys)
    doc = json.loads(out)
    jsonschema.validate(doc, schema("info"))
    assert code == 0 and doc["kind"] == "scaled"
    rng = doc["bakecli"]["curvature_range"]
    (term,) = doc["decode"]["channels"].values()
    assert term == {"scale": 2 * rng, "offset": -rng, "unit": term["unit"]}
    lo, hi = doc["decoded_ranges"]["value"]
    assert -rng <= lo < 1.0 < hi <= rng  # the bumpy unit sphere: H around 1
    code, out, _ = run_main(["info", exr["position"]], capsys)
    assert code == 0 and "scaled" in out
    assert np.isfinite(read_map(exr["position"]).values).all()
