"""bakecli batch: manifest parsing and validation, local worker processes and a Dask
LocalCluster; a batch's maps are byte for byte those of the same single bakes."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli import BakeSettings, batch
from bakecli.batch import load_manifest, parse_manifest, run_local
from bakecli.errors import InputError
from bakecli.mesh.meshio import MeshArrays, write_mesh

SCHEMA = Path(__file__).resolve().parents[1] / "bakecli" / "schemas" / "batch.json"
MANIFEST = """
[defaults]
size = 32
samples = 1
maps = ["normal-tangent", "height"]

[[job]]
low = "src/a_low.obj"
high = "src/a_high.ply"
out = "out"

[[job]]
name = "b-png"
low = "src/b_low.obj"
high = ["src/b_high.ply"]
out = "out"
format = "png"
samples = 4

[[job]]
name = "broken"
low = "src/missing_low.obj"
high = "src/a_high.ply"
out = "out"
"""




@pytest.fixture(scope="module")
def project(tmp_path_factory):
    """A folder with two small pairs (b's bumps twice a's) and the manifest."""
    root = tmp_path_factory.mktemp("batch")
    (root / "src").mkdir()
    for name, amp in (("a", 0.02), ("b", 0.04)):
        low, high, _, _ = heightfield_pair(n=61, amplitude=amp)
        write_mesh(low, root / "src" / f"{name}_low.obj")
        write_mesh(high, root / "src" / f"{name}_high.ply")
    (root / "bake.toml").write_text(MANIFEST)
    return root


def test_manifest_defaults_overrides_and_paths(project):
    jobs = load_manifest(project / "bake.toml")
    assert [j.name for j in jobs] == ["a_low", "b-png", "broken"]
    a, b, _ = jobs
    assert a.low == str(project / "src" / "a_low.obj")
    assert b.high == (str(project / "src" / "b_high.ply"),)
    assert a.out == b.out == str(project / "out")
    assert a.settings == BakeSettings(size=32, samples=1, maps=("normal-tangent", "height"))
    assert b.settings.format == "png" and b.settings.samples == 4 and b.settings.size == (32, 32)
    # presets and the keys that are not plain fields
    jobs = parse_manifest({"defaults": {"target": "unreal", "height-range": [-1, 2],
                                        "size": "64x32"},
                           "job": [{"low": "/m/l.obj", "high": "h.ply", "out": "o",
                                    "no-groups": True, "bit-depth": 16, "cage": "c.obj",
                                    "exr-compression": "rle"}]},
                          Path("/base"))
    s = jobs[0].settings
    assert s.y_down is True and s.groups is False and s.height_range == (-1.0, 2.0)
    assert s.size == (64, 32) and s.bit_depth == 16 and s.cage == "/base/c.obj"
    assert s.exr_compression == "rle"
    assert jobs[0].low == "/m/l.obj" and jobs[0].high == ("/base/h.ply",)


@pytest.mark.parametrize("data,message", [
    ({"job": [{"low": "l.obj", "high": "h.ply"}]}, "job 1: missing 'out'"),
    ({"job": [{"low": "l", "high": "h", "out": "o", "colour": 1}]}, "unknown setting(s) colour"),
    ({"defaults": {"samples": 3}, "job": [{"low": "l", "high": "h", "out": "o"}]},
     "--samples 3 is not one of"),
    ({"job": [{"low": "l", "high": "h", "out": "o", "padding": "wide"}]}, "invalid setting"),
    ({"job": [{"low": "l", "high": "h", "out": "o", "exr-compression": "dwaa"}]},
     "--exr-compression 'dwaa' is not one of"),
    ({"job": [{"low": "x/l.obj", "high": "h", "out": "o"}, {"low": "y/l.obj", "high": "h",
                                                            "out": "o", "name": "two"}]},
     "would write the same files as job 1"),
    ({"job": [{"low": "l", "high": "h", "out": "o", "name": "n"},
              {"low": "m", "high": "h", "out": "o", "name": "n"}]}, "name 'n' is also job 1's"),
    ({"defaults": {"low": "l"}, "job": [{"high": "h", "out": "o"}]}, "belongs in each"),
    ({"jobs": []}, "unknown table(s) jobs"),
    ({"job": []}, "no [[job]]"),
])
def test_manifest_errors(data, message):
    with pytest.raises(InputError) as exc:
        parse_manifest(data, Path("/base"), "m.toml")
    assert message in str(exc.value) and str(exc.value).startswith("m.toml: ")


def test_bad_manifest_exits_2(tmp_path, capsys):
    (tmp_path / "m.toml").write_text("[[job]\nlow = 1")
    code, _, err = run_main(["batch", tmp_path / "m.toml"], capsys)
    assert code == 2 and "m.toml: cannot read manifest" in err
    code, _, err = run_main(["batch", tmp_path / "none.toml"], capsys)
    assert code == 2 and "none.toml: manifest does not exist" in err


def single_bakes(project: Path) -> dict[str, bytes]:
    """The maps of jobs a and b made by two plain `bake` calls, for comparison."""
    from bakecli import bake

    ref = project / "single"
    for name, extra in (("a", {}), ("b", {"format": "png", "samples": 4})):
        settings = BakeSettings(**{"size": 32, "samples": 1, "maps": ("normal-tangent",
                                                                        "height"), **extra})
        bake(str(project / "src" / f"{name}_low.obj"), [str(project / "src" / f"{name}_high.ply")],
             settings, out_dir=ref, threads=1)
    return {p.name: p.read_bytes() for p in sorted(ref.iterdir())}


def test_local_workers_bake_and_report_failures(project, tmp_path, capsys):
    code, out, err = run_main(["batch", project / "bake.toml", "-j", 2, "--json"], capsys)
    doc = json.loads(out)
    jsonschema.validate(doc, json.loads(SCHEMA.read_text()))
    assert code == 1 and "1 of 3 jobs failed: broken" in err
    assert [j["ok"] for j in doc["jobs"]] == [True, True, False]
    assert doc["jobs_failed"] == 1 and not doc["ok"]
    broken = doc["jobs"][2]
    assert "missing_low.obj: low-poly file does not exist" in broken["error"]
    assert broken["exit_code"] == 2
    made = {p.name: p.read_bytes() for p in sorted((project / "out").iterdir())}
    assert made == single_bakes(project)  # the same bytes as single bakes
    assert doc["jobs"][1]["stats"]["rays"] == 4 * 32 * 32


def test_serial_run_in_process(project, tmp_path):
    jobs = load_manifest(project / "bake.toml")[:1]
    jobs = [batch.Job(j.name, j.low, j.high, str(tmp_path), j.settings) for j in jobs]
    done = []
    reports = run_local(jobs, 1, done.append)
    assert reports == done and reports[0]["ok"]
    assert reports[0]["files"] == [str(tmp_path / "a_low_normal_tangent.exr"),
                                   str(tmp_path / "a_low_height.exr")]


def test_dask_scheduler(project, tmp_path, capsys):
    from dask import distributed  # in the dev extra

    manifest = tmp_path / "bake.toml"
    text = MANIFEST.replace('"src/', f'"{project}/src/').replace('out = "out"', 'out = "dask"')
    manifest.write_text(text)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        code, out, err = run_main(["batch", manifest, "--scheduler", cluster.scheduler_address,
                                   "--json"], capsys)
    doc = json.loads(out)
    jsonschema.validate(doc, json.loads(SCHEMA.read_text()))
    assert code == 1 and [j["ok"] for j in doc["jobs"]] == [True, True, False]
    made = {p.name: p.read_bytes() for p in sorted((tmp_path / "dask").iterdir())}
    assert made == single_bakes(project)


def test_dask_errors_are_input_errors(project, monkeypatch):
    jobs = load_manifest(project / "bake.toml")
    monkeypatch.setattr(batch, "DASK_CONNECT_TIMEOUT", 1)
    t0 = time.perf_counter()
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        batch.run_dask(jobs, "tcp://127.0.0.1:9")
    assert time.perf_counter() - t0 < 15
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # not installed
    with pytest.raises(InputError, match=r"pip install 'bakecli\[dask\]'"):
        batch.run_dask(jobs, "tcp://127.0.0.1:9")


def test_far_apart_job_fails_alone(tmp_path, capsys):
    low, high, _, _ = heightfield_pair(n=31)
    far = MeshArrays(high.positions + np.array([0, 0, 9.0]), high.faces)
    write_mesh(low, tmp_path / "q_low.obj")
    write_mesh(far, tmp_path / "far.ply")
    (tmp_path / "m.toml").write_text(
        '[defaults]\nsize = 16\nsamples = 1\n[[job]]\nlow = "q_low.obj"\nhigh = "far.ply"\n'
        'out = "o"\n')
    code, out, err = run_main(["batch", tmp_path / "m.toml"], capsys)
    assert code == 1 and "FAILED q_low: " in err and "100.0% of rays missed" in err
    assert out == ""
