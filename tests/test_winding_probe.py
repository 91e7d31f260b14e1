"""The winding probe (winding.inside_out) traces through the tile stage's entry
(`tiles.Tracer`): on a bake of the fused pass with that pass's kernel (so a default bake
compiles no staged-path kernel for it), counting exactly what the staged path counts:
hits and back-face hits."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hitpairs import belt_and_shells, closed_mouth, inside_out, touching_feet

import bakecli
from bakecli import winding
from bakecli.mesh.meshio import MeshArrays, load_mesh

ROOT = Path(__file__).resolve().parent.parent


def _flipped_shell() -> tuple[MeshArrays, MeshArrays]:
    low, high = touching_feet()
    faces = high.faces.copy()
    faces[len(faces) // 2:] = faces[len(faces) // 2:, ::-1]
    return low, MeshArrays(high.positions, faces, None, high.uvs)


def _spot(flip: bool) -> tuple[MeshArrays, MeshArrays]:
    low = load_mesh(ROOT / "sample_assets" / "spot_low.obj")
    high = load_mesh(ROOT / "sample_assets" / "spot_high.ply")
    return low, inside_out(high) if flip else high


PAIRS = {"spot": lambda: _spot(False), "spot_inside_out": lambda: _spot(True),
         "closed_mouth": closed_mouth, "belt_and_shells": belt_and_shells,
         "flipped_shell": _flipped_shell}


@pytest.mark.parametrize("name", PAIRS)
def test_fused_probe_counts_what_the_staged_probe_counts(name, monkeypatch):
    low, high = PAIRS[name]()
    counts = {}
    real_report = winding._report_inside_out
    real_probe = winding.inside_out

    def probe(low, tracer, high_path=""):
        assert tracer.fused, "a default bake of one scene runs the fused pass"
        for f in (True, False):
            found = []
            monkeypatch.setattr(winding, "_report_inside_out",
                                lambda *a, seen=found: seen.append(a[:2]) or real_report(*a))
            verdict = real_probe(low, dataclasses.replace(tracer, fused=f), high_path)
            counts[f] = (found[0], verdict)
        monkeypatch.setattr(winding, "_report_inside_out", real_report)
        return counts[True][1]

    monkeypatch.setattr(winding, "inside_out", probe)
    result = bakecli.bake(low, high, bakecli.BakeSettings(size=64, samples=1))
    (hits, back), verdict = counts[True]
    assert counts[True] == counts[False]
    assert hits > 0
    assert verdict == result.stats["high_winding_reversed"] == (name == "spot_inside_out")
    if name in ("spot_inside_out", "flipped_shell"):
        assert back > 0.3 * hits


def test_a_default_bake_compiles_no_staged_ray_kernel(tmp_path):
    """In a fresh process, a default bake (fused pass, winding probe included) never
    compiles or loads embree._intersect_loop or raygen's array kernel."""
    import subprocess
    import sys

    code = """
import bakecli, sys
from bakecli import embree, raygen
bakecli.bake(sys.argv[1], sys.argv[2], bakecli.BakeSettings(size=64, samples=1))
print([f.__name__ for f in (embree._intersect_loop, raygen._ray_kernel)
       if getattr(f, 'dispatcher', None) and f.dispatcher().signatures])
"""
    proc = subprocess.run([sys.executable, "-c", code, str(ROOT / "sample_assets" /
                                                         "crate_low.obj"),
                           str(ROOT / "sample_assets" / "crate_high.ply")],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "[]"
