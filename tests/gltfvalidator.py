"""gltfvalidator.py: the Khronos glTF validator (npm package gltf-validator), found or
installed at test time, and run on a file.

The package is installed with npm into ``$XDG_CACHE_HOME/bakecli-tests/npm`` (default
~/.cache), once, at the pinned version. Without node the tests skip (nothing to run the
validator with); with node, a failed install is a test failure, not a skip.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

VERSION = "2.0.0-dev.3.10"
_SCRIPT = r"""
const path = require('path');
const fs = require('fs');
const validator = require(path.join(process.argv[1], 'node_modules', 'gltf-validator'));
const data = new Uint8Array(fs.readFileSync(process.argv[2]));
validator.validateBytes(data, {uri: path.basename(process.argv[2]), maxIssues: 200})
  .then((report) => { process.stdout.write(JSON.stringify(report)); })
  .catch((error) => { process.stderr.write(String(error)); process.exit(1); });
"""


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed: nothing to run the glTF validator with")
    return node


@functools.cache
def _prefix() -> Path:
    """The npm prefix holding gltf-validator at `VERSION` (installed on first use)."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    prefix = base / "bakecli-tests" / "npm"
    package = prefix / "node_modules" / "gltf-validator" / "package.json"
    if package.exists() and json.loads(package.read_text()).get("version") == VERSION:
        return prefix
    npm = shutil.which("npm")
    if npm is None:
        pytest.fail("node is installed but npm is not: cannot install gltf-validator")
    prefix.mkdir(parents=True, exist_ok=True)
    cmd = [npm, "install", "--prefix", str(prefix), "--no-audit", "--no-fund",
           "--loglevel=error", f"gltf-validator@{VERSION}"]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{' '.join(cmd)} took over 600 s")
    if done.returncode != 0 or not package.exists():
        pytest.fail(f"installing gltf-validator failed: {' '.join(cmd)}\n{done.stderr}")
    return prefix


def validate(path: str | os.PathLike) -> dict:
    """The validator's report on the glTF/GLB file at `path` (its JSON document:
    ``issues`` with numErrors, numWarnings, numInfos, numHints and messages; ``info``)."""
    node = _node()
    done = subprocess.run([node, "-e", _SCRIPT, str(_prefix()), str(path)],
                          capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        pytest.fail(f"gltf-validator could not run on {path}: {done.stderr}")
    return json.loads(done.stdout)
