"""`bakecli warmup` compiles every kernel: afterwards, in a fresh process, the commands
compile nothing (numba's cache log, NUMBA_DEBUG_CACHE, shows no kernel saved)."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from test_bad_input import BAKECLI

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "sample_assets"


def _run(args: list[str], env: dict, cwd: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run([BAKECLI, *args], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return proc


@pytest.fixture(scope="module")
def warmed(tmp_path_factory) -> tuple[dict, dict, Path]:
    """A fresh kernel cache filled by `bakecli warmup --json`: (env, report, work dir)."""
    work = tmp_path_factory.mktemp("warmup")
    env = dict(os.environ, BAKECLI_CACHE_DIR=str(work / "cache"))
    env.pop("NUMBA_DEBUG_CACHE", None)
    report = json.loads(_run(["warmup", "--json"], env, work).stdout)
    return env, report, work


def test_warmup_reports_the_cache_it_filled(warmed):
    env, report, work = warmed
    assert report["ok"] is True
    folder = Path(report["cache_dir"])
    assert folder.parent == work / "cache" and folder.name.startswith("numba-")
    assert report["compiled"] == report["kernels"] > 10 and report["loaded"] == 0
    # one .nbc per cached specialisation (several may share a dispatcher's one .nbi)
    assert len(list(folder.rglob("*.nbc"))) >= report["kernels"] - 1  # callees inlined
    again = json.loads(_run(["warmup", "--json"], env, work).stdout)
    assert again["compiled"] == 0 and again["loaded"] > 10
    assert again["cache_dir"] == report["cache_dir"]
    plain = _run(["warmup"], env, work)
    assert plain.stdout.strip() == report["cache_dir"]
    assert "0 compiled now" in plain.stderr


COMMANDS = {
    "bake": ["bake", str(ASSETS / "crate_low.obj"), str(ASSETS / "crate_high.ply"),
             "-o", "maps", "--size", "128"],
    "bake-png-nearest": ["bake", str(ASSETS / "drum_low.obj"), str(ASSETS / "drum_high.ply"),
                         "-o", "png", "--size", "128", "--samples", "9", "--format", "png",
                         "--hit", "nearest", "--ignore-backfaces", "--debug-rays"],
    "convert": ["convert", "maps/crate_low_normal_object.exr",
                str(ASSETS / "crate_low.obj"), "-o", "t.png", "--to", "tangent"],
    "height2normal": ["height2normal", "maps/crate_low_height.exr", "-o", "n.png"],
}


def test_after_warmup_commands_compile_nothing(warmed):
    env, _, work = warmed
    env = dict(env, NUMBA_DEBUG_CACHE="1")
    for name, args in COMMANDS.items():
        log = _run(["-q", *args], env, work).stdout
        assert "data saved" not in log, (name, log)
    assert "data loaded" in _run(["-q", *COMMANDS["bake"]], env, work).stdout
