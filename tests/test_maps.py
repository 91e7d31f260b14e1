"""bakecli/maps: the map kinds' registry, the MapKind declaration's checks, and the
codecs' round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import bakecli.maps as maps
from bakecli.maps import DEFAULT_MAPS, KINDS, MAP_NAMES
from bakecli.maps.codecs import HEIGHTS, NORMALS, UNIT, decode_normals, decode_unit
from bakecli.maps.kind import COUNTS, FINAL, MEAN, MapKind


def test_every_module_in_kinds_is_a_kind_in_its_order() -> None:
    folder = Path(maps.__file__).parent / "kinds"
    modules = {p.stem for p in folder.glob("*.py")} - {"__init__"}
    assert {n.replace("-", "_") for n in KINDS} == modules
    assert MAP_NAMES == tuple(sorted(KINDS, key=lambda n: KINDS[n].order))
    assert DEFAULT_MAPS == ("normal-object", "normal-tangent", "height")
    assert len({k.file_name for k in KINDS.values()}) == len(KINDS)


def test_a_declaration_that_contradicts_itself_is_refused() -> None:
    base = dict(name="x", file_name="x", order=99, summary="", channels=1, codec=UNIT,
                background=(0.0,), sample=COUNTS, combine=FINAL,
                from_counts=lambda h, c: h / c)
    MapKind(**base)
    for change, message in (({"from_counts": None}, "from_counts"),
                            ({"sample": "height"}, "from_counts"),
                            ({"background": (0.0, 0.0)}, "background"),
                            ({"combine": "median"}, "combine"),
                            ({"sample": "curvature"}, "sample"),
                            ({"sample": "height", "from_counts": None}, "combine"),
                            ({"padding_from": "hits"}, "padding_from"),
                            ({"records": ("colour",)}, "records")):
        with pytest.raises(ValueError, match=message):
            MapKind(**{**base, **change})
    assert MapKind(**{**base, "sample": "height", "combine": MEAN,
                      "from_counts": None}).shape((8, 4)) == (4, 8)


@pytest.mark.parametrize("fmt, depth", [("exr", 32), ("exr", 16), ("png", 16), ("png", 8)])
def test_unit_values_round_trip(fmt, depth) -> None:
    values = np.linspace(0, 1, 257, dtype=np.float32).reshape(1, -1)
    pixels, extra = UNIT.encode(values, fmt, depth)
    assert extra == {}
    back = decode_unit(pixels, fmt == "exr")
    step = {32: 0, 16: 2.0 ** -11 if fmt == "exr" else 0.5 / 65535, 8: 0.5 / 255}[depth]
    assert np.abs(back - values).max() <= step + 1e-7  # half a code, and float32 rounding
    assert back[0, 0] == 0 and back[0, -1] == 1


def test_normals_and_heights_round_trip() -> None:
    rng = np.random.default_rng(1)
    n = rng.normal(size=(4, 5, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    for encoding in ("encoded", "raw"):
        pixels, extra = NORMALS.encode(n, "exr", 32, normal_encoding=encoding)
        np.testing.assert_allclose(decode_normals(pixels, True, encoding), n, atol=1e-7)
    pixels, _ = NORMALS.encode(n, "png", 16)
    np.testing.assert_allclose(decode_normals(pixels, False, "encoded"), n, atol=1 / 65535)
    h = rng.uniform(-2, 3, size=(4, 5)).astype(np.float32)
    pixels, extra = HEIGHTS.encode(h, "png", 16, height_range=(-2.0, 3.0))
    assert extra == {"height_range": [-2.0, 3.0]}
    np.testing.assert_allclose(-2 + pixels / 65535 * 5, h, atol=2.5 / 65535)
    assert HEIGHTS.needs_whole_map("png", None) and not HEIGHTS.needs_whole_map("exr", None)
    assert not UNIT.needs_whole_map("png", None)


def test_the_kinds_load_without_numpy() -> None:
    """settings.py reads the kinds, and `bakecli --help` imports settings: the kinds and
    their codecs must not import numpy (it would put 0.2-0.3 s of imports before the CLI
    installs its signal handlers, where a SIGINT ends in a traceback)."""
    import subprocess
    import sys

    code = ("import sys\nfrom bakecli.cli.main import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\nimport bakecli.maps, bakecli.settings\n"
            "print('numpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip().splitlines()[-1] == "False", out.stdout + out.stderr
