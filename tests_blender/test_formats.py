"""test_formats.py: Blender as the producer of FBX and USD (issue 25), in `make test-blender`.

Blender (bpy, its own venv: `$BAKECLI_BPY_PYTHON`, as test_blender.py) imports the sample
pairs (sample_assets/: crate, drum, and spot with the UVs bakecli's unwrap gives it) and
exports each side as FBX, USDC and USDA (blender_export.py convert), and builds a
two-part asset with _low/_high objects under rotated, scaled transforms, exported as
FBX, USDC and glb (blender_export.py multi). bakecli bakes each pair from Blender's files
and from the originals (the OBJ/PLY, or the multi asset's glb); the tangent- and
object-space maps must cover the same texels and agree within 0.01 degrees on average.
The table goes to out/test-blender/formats.md.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_blender import ASSETS, RESULTS, _bpy_python

import bakecli
from bakecli import BakeSettings
from bakecli.mesh.meshio import load_mesh, write_mesh
from bakecli.unwrap import unwrap

EXPORT = Path(__file__).with_name("blender_export.py")
SETTINGS = BakeSettings(size=(256, 256), samples=4, maps=("normal-tangent", "normal-object"))
#: The mean angle, degrees, within which maps baked from Blender's files must agree.
MEAN_DEG = 0.01
_TABLE: dict[tuple[str, str], tuple[float, float, float]] = {}


def _export(command: str, out: Path, *files: Path) -> None:
    proc = subprocess.run([_bpy_python(), str(EXPORT), command, str(out), *map(str, files)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("formats")
    sources = [ASSETS / f"{p}_{s}.{'obj' if s == 'low' else 'ply'}"
               for p in ("crate", "drum") for s in ("low", "high")]
    spot = out / "src" / "spot_low.obj"  # Spot has no UVs: xatlas's, written once
    spot.parent.mkdir()
    write_mesh(unwrap(load_mesh(ASSETS / "spot_low.obj"), resolution=256), spot)
    _export("convert", out, *sources, spot, ASSETS / "spot_high.ply")
    _export("multi", out)
    return out


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


CASES = [(p, k) for p in ("crate", "drum", "spot") for k in ("fbx", "usdc", "usda")]
CASES += [("multi", "fbx"), ("multi", "usdc")]


@pytest.mark.parametrize(("pair", "kind"), CASES)
def test_bakes_from_blenders_files_equal_the_originals(exported, pair, kind):
    if pair == "multi":
        original = (exported / "multi_low.glb", exported / "multi_high.glb")
    else:
        low = exported / "src" / "spot_low.obj" if pair == "spot" else ASSETS / f"{pair}_low.obj"
        original = (low, ASSETS / f"{pair}_high.ply")
    reference = bakecli.bake(original[0], [original[1]], SETTINGS)
    other = bakecli.bake(exported / f"{pair}_low.{kind}", [exported / f"{pair}_high.{kind}"],
                         SETTINGS)
    assert np.array_equal(reference.covered, other.covered)
    means = []
    for name in SETTINGS.maps:
        a = _angles(reference.maps[name][reference.covered], other.maps[name][other.covered])
        means.append(float(a.mean()))
        assert a.mean() < MEAN_DEG, (pair, kind, name, a.mean(), a.max())
    _TABLE[pair, kind] = (*means, int(reference.covered.sum()))
    _write_table()


def _write_table() -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows = ["| pair | Blender's file | tangent map, mean deg | object map, mean deg | "
            "covered texels |", "|---|---|---:|---:|---:|"]
    rows += [f"| {p} | {k} | {t:.5f} | {o:.5f} | {c} |"
             for (p, k), (t, o, c) in sorted(_TABLE.items())]
    (RESULTS / "formats.md").write_text("\n".join(rows) + "\n")
