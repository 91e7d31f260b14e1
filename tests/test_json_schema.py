"""`bake --json` output against the schema shipped in bakecli/schemas/bake.json, for a
real bake (ok) and a failed one (ok: false, exit 1, the document still printed)."""

from __future__ import annotations

import json
import sys
from importlib.resources import files
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli.mesh.meshio import MeshArrays, write_mesh


def schema(name: str) -> dict:
    return json.loads((files("bakecli") / "schemas" / f"{name}.json").read_text())




@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    low, high, _, _ = heightfield_pair(n=61)
    far = MeshArrays(high.positions + np.array([0.0, 0.0, 5.0]), high.faces, high.normals)
    return (write_mesh(low, folder / "quad_low.obj"), write_mesh(high, folder / "quad_high.ply"),
            write_mesh(far, folder / "far_high.ply"))


@pytest.mark.parametrize("name", ["bake", "check", "batch", "info"])
def test_schemas_are_valid_draft_2020_12(name):
    jsonschema.Draft202012Validator.check_schema(schema(name))


def test_bake_json_validates(pair, tmp_path, capsys):
    low, high, _ = pair
    code, out, err = run_main(["bake", low, high, "-o", tmp_path, "--size", 32, "--samples", 4,
                               "--maps", "normal-object,height", "--format", "png", "--json"],
                              capsys)
    assert code == 0
    doc = json.loads(out)  # exactly one document on stdout, nothing else
    jsonschema.validate(doc, schema("bake"))
    assert doc["ok"] is True and doc["size"] == [32, 32] and doc["samples"] == 4
    # the quad covers the whole map: every texel covered, 4 rays each, none missed
    assert doc["texels_covered"] == 32 * 32 and doc["rays"] == 4 * 32 * 32
    assert doc["rays_missed"] == 0 and doc["miss_fraction"] == 0
    assert sorted(Path(f).name for f in doc["files"]) == ["quad_low_height.png",
                                                          "quad_low_normal_object.png"]
    assert all(Path(f).is_file() for f in doc["files"])
    assert doc["height_min"] <= doc["height_range"][0] <= doc["height_range"][1]
    assert doc["height_range"][1] <= doc["height_max"] <= 0.02 + 1e-6
    assert "bakecli:" not in err  # --json: no summary lines


def test_failed_bake_prints_ok_false(pair, tmp_path, capsys):
    low, _, far = pair
    code, out, err = run_main(["bake", low, far, "-o", tmp_path / "o", "--size", 16,
                               "--samples", 1, "--json"], capsys)
    assert code == 1
    doc = json.loads(out)
    jsonschema.validate(doc, schema("bake"))
    assert doc["ok"] is False and "missed" in doc["error"]
    assert doc["rays"] == 16 * 16 and doc["rays_missed"] == doc["rays"]
    assert "bakecli: error:" in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_schema_rejects_what_it_should():
    s = schema("bake")
    ok_doc = {"ok": True, "version": "0", "size": [1, 1], "samples": 1, "rays": 1,
              "rays_missed": 0, "miss_fraction": 0.0, "backface_hits": 0,
              "backface_fraction": 0.0, "rays_started_inside": 0, "hit_rule": "front",
              "texels_covered": 1, "texels_hit": 1,
              "front": 0.1, "rear": 0.1, "files": [], "timings": {}, "seconds": 0.1}
    jsonschema.validate(ok_doc, s)
    for broken in ({k: v for k, v in ok_doc.items() if k != "files"},  # ok needs files
                   {k: v for k, v in ok_doc.items() if k != "backface_hits"},
                   {**ok_doc, "hit_rule": "last"},
                   {**ok_doc, "miss_fraction": 1.5}, {**ok_doc, "samples": 3},
                   {"ok": False}, {**ok_doc, "size": [0, 4]}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(broken, s)


def test_config_file_options_win(pair, tmp_path, capsys):
    low, high, _ = pair
    config = tmp_path / "bake.toml"
    config.write_text(f'[bake]\nout = "{tmp_path / "from_config"}"\nsize = 16\nsamples = 1\n'
                      'maps = ["height"]\nbit-depth = 16\nformat = "png"\n')
    code, out, _ = run_main(["bake", low, high, "--config", config, "--size", 24, "--json",
                             "--depfile", tmp_path / "d.d"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["size"] == [24, 24] and doc["samples"] == 1  # option wins
    assert doc["files"] == [str(tmp_path / "from_config" / "quad_low_height.png")]
    rule = (tmp_path / "d.d").read_text().splitlines()[0]
    assert rule == f"{doc['files'][0]}: {low} {high} {config}"  # the config is an input
    config.write_text("sise = 16\n")
    code, _, err = run_main(["bake", low, high, "-o", tmp_path, "--config", config], capsys)
    assert code == 2 and "bake.toml: unknown setting 'sise'" in err


def test_quiet_and_no_progress_bar_off_a_terminal(pair, tmp_path, capsys):
    low, high, _ = pair
    code, out, err = run_main(["-q", "bake", low, high, "-o", tmp_path, "--size", 16,
                               "--samples", 1], capsys)
    assert code == 0 and out == "" and err == ""
    code, out, err = run_main(["bake", low, high, "-o", tmp_path, "--size", 16, "--samples",
                               1], capsys)
    # stderr is not a terminal here: summary lines, no tqdm bar
    assert code == 0 and out == "" and "wrote" in err and "tile" not in err


def test_progress_bar_on_a_terminal(pair, tmp_path, capsys, monkeypatch):
    from bakecli import plan

    low, high, _ = pair
    monkeypatch.setattr(plan, "TILE_SAMPLES", 16 * 4)  # 4 tiles of 4 rows
    capsys.readouterr()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    code, out, err = run_main(["bake", low, high, "-o", tmp_path, "--size", 16, "--samples",
                               1, "--threads", 1], capsys)
    assert code == 0 and out == "" and "/4 [" in err and "tile/s" in err  # tqdm: 4 tiles
    code, out, err = run_main(["bake", low, high, "-o", tmp_path, "--size", 16, "--samples",
                               1, "--json"], capsys)
    assert code == 0 and "tile" not in err  # --json: no bar


@pytest.mark.parametrize("args", [(), ("--format", "png"), ("--normal-encoding", "raw")],
                         ids=["exr", "png", "raw"])
def test_info_json_validates_with_the_normal_encoding(pair, tmp_path, capsys, args):
    low, high, _ = pair
    code, _, err = run_main(["bake", low, high, "-o", tmp_path, "--size", 16, "--samples", 1,
                             "--maps", "normal-object,height", *args], capsys)
    assert code == 0, err
    ext = "png" if "png" in args else "exr"
    for name in ("normal_object", "height"):
        code, out, err = run_main(["info", tmp_path / f"quad_low_{name}.{ext}", "--json"],
                                  capsys)
        assert code == 0, err
        doc = json.loads(out)
        jsonschema.validate(doc, schema("info"))
        if name == "height":
            assert "normal_encoding" not in doc and "normal_encoding" not in doc["bakecli"]
        else:
            raw = "raw" in args
            assert doc["normal_encoding"] == ("raw" if raw else "encoded")
            assert doc["bakecli"]["normal_encoding"] == ("raw" if raw else "n*0.5+0.5")
