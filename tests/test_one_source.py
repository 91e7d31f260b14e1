"""One concept, one place (issue 16, the maps-and-settings half): the CLI's choices, the
batch keys and the engine presets come from bakecli.settings; map metadata is written and
read back through bakecli.mapfile; the CLI's output and verbosity rules hold for every
command."""

from __future__ import annotations

import dataclasses
import inspect
import json
from pathlib import Path

import click
import numpy as np
import pytest
from analytic import heightfield_pair
from clitools import run_main

from bakecli import settings as st
from bakecli.batch import SETTING_KEYS, SPECIAL_KEYS, parse_manifest
from bakecli.cli.main import cli
from bakecli.displace import displace_mesh, sample_bilinear
from bakecli.errors import InputError
from bakecli.heightmap import height_to_normal
from bakecli.imagefile import write_image
from bakecli.mapfile import (
    BACKGROUNDS,
    Conventions,
    bake_metadata,
    conventions_metadata,
    read_map,
    recorded_conventions,
)
from bakecli.mesh.meshio import write_mesh


def _params(name: str) -> dict[str, click.Parameter]:
    command = cli.get_command(click.Context(cli), name)
    return {p.name: p for p in command.params}


def _choices(name: str, param: str) -> list[str]:
    return list(_params(name)[param].type.choices)


# ---------------------------------------------------------------- settings: one source

def test_click_choices_are_the_settings_tuples() -> None:
    """Every choice list of bake, convert and height2normal is a settings.py tuple."""
    expected = {
        "fmt": list(st.FORMATS), "exr_compression": list(st.EXR_COMPRESSIONS),
        "normal_encoding": list(st.NORMAL_ENCODINGS), "tangent_basis": list(st.TANGENT_BASES),
        "bitangent": list(st.BITANGENT_MODES), "target": sorted(st.TARGETS),
        "unwrap": list(st.UNWRAP_MODES), "ray_normals": list(st.RAY_NORMALS),
        "hit": list(st.HIT_MODES), "samples": [str(s) for s in st.SAMPLE_COUNTS],
        "bit_depth": sorted({str(d) for ds in st.BIT_DEPTHS.values() for d in ds}, key=int),
    }
    for param, choices in expected.items():
        assert _choices("bake", param) == choices, param
    for param in ("fmt", "exr_compression", "normal_encoding", "tangent_basis",
                  "bitangent", "target", "bit_depth"):
        assert _choices("convert", param) == expected[param], param
    assert _choices("convert", "to") == list(st.SPACES)
    for param in ("fmt", "exr_compression", "normal_encoding", "bit_depth"):
        assert _choices("height2normal", param) == expected[param], param


def test_bake_defaults_are_the_settings_defaults() -> None:
    params = _params("bake")
    defaults = st.BakeSettings()
    assert params["maps"].default == ",".join(defaults.maps)
    assert params["samples"].default == str(defaults.samples)
    assert params["unwrap"].default == defaults.unwrap
    assert params["ray_normals"].default == defaults.ray_normals
    assert params["hit"].default == defaults.hit


def test_batch_keys_are_the_bake_settings_and_the_bake_options() -> None:
    """A manifest takes every BakeSettings field by name, and every setting option of
    `bakecli bake` is one of them or a key of its own (target, no_groups)."""
    fields = {f.name for f in dataclasses.fields(st.BakeSettings)} - {"groups", "extra"}
    assert set(SETTING_KEYS) == fields
    cli_only = {"low", "high", "out_dir", "config", "as_json", "depfile", "export_tangents",
                "fmt"}
    for name in _params("bake"):
        if name in cli_only:
            continue
        assert name in SETTING_KEYS or name in SPECIAL_KEYS, name
    assert "format" in SETTING_KEYS  # the bake's --format, its parameter named fmt


@pytest.mark.parametrize("target", sorted(st.TARGETS))
def test_a_target_preset_resolves_alike_in_batch_and_bake(target: str) -> None:
    y_down, bitangent, basis = st.resolve_target(target)
    assert (y_down, bitangent) == st.TARGETS[target]
    assert basis == st.TARGET_TANGENT_BASES.get(target, "mikktspace")
    job = parse_manifest({"job": [{"low": "l.obj", "high": "h.ply", "out": "o",
                                   "target": target}]}, Path("/base"))[0]
    assert (job.settings.y_down, job.settings.bitangent, job.settings.tangent_basis) == (
        y_down, bitangent, basis)
    # a setting given beside the preset wins over it, in both
    flipped = not y_down
    assert st.resolve_target(target, flipped)[0] is flipped
    job = parse_manifest({"job": [{"low": "l.obj", "high": "h.ply", "out": "o",
                                   "target": target, "y_down": flipped}]}, Path("/base"))[0]
    assert job.settings.y_down is flipped


def test_unknown_target_names_the_choices() -> None:
    with pytest.raises(InputError, match="target 'quake' is not one of blender, gltf"):
        st.resolve_target("quake")


@pytest.mark.parametrize("size,texels", [((2048, 2048), 16), ((2048, 1024), 16),
                                         ((100, 100), 2), ((16384, 64), 128), ((320, 1), 2)])
def test_padding_default(size: tuple[int, int], texels: int) -> None:
    """max(2, round(max(size) / 128)): the bake's default and convert's."""
    assert st.default_padding(size) == texels
    assert st.BakeSettings(size=size).padding_texels == texels


def test_height_range_parsed_once() -> None:
    """A string (CLI, manifest), a list (TOML) or a tuple (library) reads alike."""
    for given in ("-0.5,2", [-0.5, 2], (-0.5, 2.0)):
        assert st.parse_height_range(given) == (-0.5, 2.0)
        assert st.BakeSettings(height_range=given).height_range == (-0.5, 2.0)
    for bad in ("1", "a,b", "1,2,3", [1]):
        with pytest.raises(InputError, match="is not LO,HI"):
            st.parse_height_range(bad)
    with pytest.raises(InputError, match="the low end must be below the high"):
        st.parse_height_range("2,1")


def test_wrap_default_is_one_for_displace_and_height2normal() -> None:
    assert st.WRAP_DEFAULT is True
    assert _params("displace")["wrap"].default is st.WRAP_DEFAULT
    assert _params("height2normal")["wrap"].default is st.WRAP_DEFAULT
    for fn in (height_to_normal, sample_bilinear, displace_mesh):
        assert inspect.signature(fn).parameters["wrap"].default is st.WRAP_DEFAULT


def test_height2normal_wraps_by_default(tmp_path: Path, capsys) -> None:
    """Without --wrap/--clamp the borders take their neighbours from the opposite border
    (before: clamped), and the map says so."""
    h = np.zeros((8, 8), np.float32)
    h[:, 0] = 1.0  # a ridge along the left border: only wrap sees it from the right one
    src = write_image(tmp_path / "h.exr", h)
    code, _, _ = run_main(["-q", "height2normal", src, "-o", tmp_path / "n.exr"], capsys)
    assert code == 0
    m = read_map(tmp_path / "n.exr")
    assert m.settings["wrap"] is True
    np.testing.assert_allclose(m.values, height_to_normal(h, wrap=True), atol=1e-6)
    # the right border's right neighbour is the ridge (column 0): rising heights towards
    # +U tilt its normal towards -U; clamped, that column would be flat (x = 0)
    assert m.values[0, -1, 0] < -0.5
    assert height_to_normal(h, wrap=False)[0, -1, 0] == 0


# ---------------------------------------------------------------- displace --high

def test_displace_takes_high_like_preview_and_compare_stays_hidden() -> None:
    params = _params("displace")
    assert "--high" in params["high"].opts and not params["high"].hidden
    assert params["high_alias"].opts == ["--compare"] and params["high_alias"].hidden
    assert "--high" in _params("preview")["high"].opts
    help_text = cli.get_command(click.Context(cli), "displace").get_help(click.Context(cli))
    assert "--high" in help_text and "--compare" not in help_text.replace(
        "(--compare, the old name", "")


@pytest.fixture(scope="module")
def small_bake(tmp_path_factory):
    """A heightfield pair baked at 16 texels: (folder, low, high, height map)."""
    from bakecli import BakeSettings, bake

    root = tmp_path_factory.mktemp("one_source")
    paths = [root / "q_low.obj", root / "q_high.ply"]
    for mesh, path in zip(heightfield_pair(n=21)[:2], paths, strict=True):
        write_mesh(mesh, path)
    result = bake(str(paths[0]), [str(paths[1])],
                  BakeSettings(size=16, samples=1, maps=("height",)), out_dir=root / "maps")
    return root, *paths, Path(result.files[0])


def test_displace_compare_is_high(small_bake, capsys) -> None:
    root, low, high, height = small_bake
    outs = {}
    for flag in ("--high", "--compare"):
        code, out, _ = run_main(["-q", "displace", low, height, "-o", root / f"d{flag}.obj",
                                 "--level", "1", flag, high, "--json"], capsys)
        assert code == 0
        outs[flag] = {k: v for k, v in json.loads(out).items()
                      if k not in ("seconds", "output")}
    assert outs["--high"] == outs["--compare"] and "mean" in outs["--high"]
    code, _, err = run_main(["displace", low, height, "-o", root / "x.obj", "--high", high,
                             "--compare", low], capsys)
    assert code == 2 and "--compare is the old name of --high" in err


# ---------------------------------------------------------------- output rule

def test_written_files_go_to_stderr_for_bake_and_batch(small_bake, tmp_path, capsys) -> None:
    """The rule (cli/options.say): stdout only for what was asked (--json), every written
    file one `bakecli: wrote PATH` line on stderr, and -q silences them."""
    root, low, high, _ = small_bake
    (tmp_path / "m.toml").write_text(
        f'[[job]]\nlow = "{low}"\nhigh = "{high}"\nout = "{tmp_path / "b"}"\n'
        'size = 16\nsamples = 1\nmaps = ["height", "normal-tangent"]\n')
    for args in (["batch", tmp_path / "m.toml"],
                 ["bake", low, high, "-o", tmp_path / "s", "--size", 16, "--samples", 1,
                  "--maps", "height,normal-tangent"]):
        code, out, err = run_main(args, capsys)
        assert code == 0 and out == ""
        wrote = [line for line in err.splitlines() if line.startswith("bakecli: wrote ")]
        folder = tmp_path / ("b" if args[0] == "batch" else "s")
        assert sorted(line.split("wrote ", 1)[1] for line in wrote) == sorted(
            str(p) for p in folder.iterdir())
        code, out, err = run_main(["-q", *args], capsys)
        assert code == 0 and out == "" and err == ""


# ---------------------------------------------------------------- traceback level

@pytest.mark.parametrize("flags,traceback", [
    ([], False), (["-v"], False), (["-vv"], True), (["-vvv"], True),
    (["--verbose", "--verbose"], True), (["-v", "-v"], True), (["-vv", "-q"], False),
])
def test_traceback_level_is_clicks_count(flags, traceback, monkeypatch, capsys) -> None:
    """Before: the boundary looked for "-vv" in argv, so -vvv and --verbose --verbose gave
    no traceback. Now it reads the count click parsed (less -q)."""
    import bakecli.info

    def broken(path):
        raise RuntimeError("a bug")

    monkeypatch.setattr(bakecli.info, "describe_map", broken)
    if traceback:
        with pytest.raises(RuntimeError, match="a bug"):
            run_main([*flags, "info", "x.exr"], capsys)
    else:
        code, _, err = run_main([*flags, "info", "x.exr"], capsys)
        assert code == 1 and "internal error: RuntimeError: a bug (run with -vv" in err
        assert "Traceback" not in err


# ---------------------------------------------------------------- mapfile: one place

def test_conventions_written_and_read_in_one_place(tmp_path: Path) -> None:
    """`conventions_metadata` writes what `recorded_conventions` reads; the attribute
    wins over the stored settings, and nothing recorded reads as None."""
    for y_down in (False, True):
        for bitangent in st.BITANGENT_MODES:
            for basis in st.TANGENT_BASES:
                meta = {f"bakecli:{k}": v for k, v in
                        conventions_metadata(y_down, bitangent, basis).items()}
                assert recorded_conventions(meta, {}) == Conventions(y_down, bitangent, basis)
    contradicting = {"y_down": True, "bitangent": "per-vertex", "tangent_basis": "mikktspace"}
    meta = {"bakecli:convention": "opengl-y-up", "bakecli:bitangent": "per-pixel",
            "bakecli:tangent_basis": "mikktspace-blender"}
    assert recorded_conventions(meta, contradicting) == Conventions(
        False, "per-pixel", "mikktspace-blender")
    assert recorded_conventions({}, contradicting) == Conventions(True, "per-vertex",
                                                                  "mikktspace")
    assert recorded_conventions({"bakecli:convention": "sideways"}, {}) == Conventions()
    n = np.zeros((2, 2, 3), np.float32)
    n[..., 2] = 0.5  # encoded (0, 0, 0)
    path = write_image(tmp_path / "n.exr", n, bake_metadata("normal-tangent", "{}"))
    m = read_map(path)
    assert m.recorded == Conventions() and (m.y_down, m.bitangent, m.tangent_basis) == (
        False, "per-pixel", "mikktspace")


def test_height_range_for_a_png_without_one(tmp_path: Path) -> None:
    codes = np.array([[0, 65535], [32768, 0]], np.uint16)
    path = write_image(tmp_path / "h.png", codes)
    assert read_map(path).units == "normalised"
    m = read_map(path, height_range=(-1.0, 3.0))
    assert m.units == "object" and m.height_range == (-1.0, 3.0)
    np.testing.assert_allclose(m.values, -1.0 + codes / 65535 * 4.0, atol=1e-6)
    stored = write_image(tmp_path / "r.png", codes,
                         bake_metadata("height", "{}", {"height_range": [0.0, 1.0]}))
    assert read_map(stored, height_range=(-1.0, 3.0)).height_range == (0.0, 1.0)
    with pytest.raises(InputError, match="the low end must be below the high"):
        read_map(path, height_range=(3.0, -1.0))
    # the file's own range is checked alike, naming the file
    for raw, message in (("[1, 1]", "the low end must be below the high"),
                         ("[0, 1e300]", "within"), ("[0]", "is not \\[lo, hi\\]")):
        bad = write_image(tmp_path / "bad.png", codes, {"bakecli:height_range": raw})
        with pytest.raises(InputError, match=message) as exc:
            read_map(bad)
        assert str(exc.value).startswith(str(bad))


def test_backgrounds_are_one_table() -> None:
    """The bake fills with (each kind's `MapKind.background`, which the accumulator
    reads), compare masks out and convert writes (mapfile.BACKGROUNDS) the same
    background: the table is made from the kinds."""
    from bakecli.maps import KINDS

    assert BACKGROUNDS == {name: kind.background_value for name, kind in KINDS.items()}
    assert {n: BACKGROUNDS[n] for n in ("normal-object", "normal-tangent", "height")} == {
        "normal-object": (0.0, 0.0, 0.0), "normal-tangent": (0.0, 0.0, 1.0), "height": 0.0}


def test_info_schema_enums_are_the_settings_and_mapfile_tables() -> None:
    """The --json schema of `info` names the values settings.py and mapfile.py define."""
    from bakecli.mapfile import CONVENTION_TAGS, NORMAL_ENCODING_TAGS

    schema = json.loads((Path(st.__file__).parent / "schemas" / "info.json").read_text())
    props = schema["properties"]
    meta = props["bakecli"]["properties"]
    stored = meta["settings"]["properties"]
    assert props["normal_encoding"]["enum"] == list(st.NORMAL_ENCODINGS)
    assert meta["normal_encoding"]["enum"] == list(NORMAL_ENCODING_TAGS.values())
    assert meta["convention"]["enum"] == [CONVENTION_TAGS[False], CONVENTION_TAGS[True]]
    assert meta["bitangent"]["enum"] == list(st.BITANGENT_MODES)
    assert stored["normal_encoding"]["enum"] == list(st.NORMAL_ENCODINGS)
    assert stored["format"]["enum"] == list(st.FORMATS)
    assert stored["exr_compression"]["enum"] == list(st.EXR_COMPRESSIONS)
    # null: an EXR bake without --bit-depth (each kind's own depth, Codec.exr_bits)
    assert stored["bit_depth"]["enum"] == sorted({d for ds in st.BIT_DEPTHS.values()
                                                  for d in ds}) + [None]
