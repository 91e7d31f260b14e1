"""File names as POSIX holds them: any bytes but NUL and "/" (issue 27).

A low-poly named ``low_\\xff\\xfe.obj`` (not UTF-8) or an output folder ``o_\\xff`` bakes
(OpenImageIO's Python API takes UTF-8 names only: the temp files are reached through
``/proc/self/fd``), and every line on stderr stays one line starting ``bakecli:``
whatever a name holds (a newline, an escape character, undecodable bytes: escaped by
`errors.shown`). Names with bytes that are not UTF-8 are passed to the child as
surrogate-escaped str, which subprocess encodes back to those bytes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from test_bad_input import (
    HIGH_OBJ,
    LOW_OBJ,
    MAPS,
    QUAD_F,
    QUAD_P,
    SMALL,
    assert_clean_failure,
    obj_text,
    run_bake,
    temp_files,
    write,
)

from bakecli.errors import InputError, one_line, shown

#: b"\xff\xfe" as Python holds it in a str (surrogate escapes)
FF_FE = os.fsdecode(b"\xff\xfe")
FF = os.fsdecode(b"\xff")


def stderr_lines(proc) -> list[str]:
    """stderr's lines, each of which must start with ``bakecli: ``."""
    lines = proc.stderr.splitlines()
    assert all(line.startswith("bakecli: ") for line in lines), proc.stderr
    assert "Traceback" not in proc.stderr
    return lines


def wrote(proc) -> list[str]:
    return [line.removeprefix("bakecli: wrote ") for line in stderr_lines(proc)
            if line.startswith("bakecli: wrote ")]


def test_shown_escapes_what_would_split_or_garble_a_line():
    assert shown("plain/ü name.obj") == "plain/ü name.obj"
    assert shown(f"low_{FF_FE}.obj") == "low_\\xff\\xfe.obj"
    assert shown(b"low_\xff.obj") == "low_\\xff.obj"
    assert shown(Path("a\nb\tc\rd")) == "a\\nb\\tc\\rd"
    assert shown("x\x1b[31my\x7f\x85\u2028\u202e") == "x\\x1b[31my\\x7f\\x85\\u2028\\u202e"
    assert shown("back\\slash") == "back\\slash"
    # a library's multi-line message is joined; what is left of control bytes escaped
    assert one_line("first\n  second\x1b\n\n") == "first; second\\x1b"
    # an InputError names its file on the same line
    assert str(InputError("is bad", "a\nb.obj")) == "a\\nb.obj: is bad"


def test_low_poly_name_not_utf8(tmp_path):
    """``low_\\xff\\xfe.obj`` bakes (was exit 1 "internal error: TypeError: create():
    incompatible function arguments" from OpenImageIO); its maps carry the same bytes,
    and the wrote lines show them escaped."""
    low = write(tmp_path / f"low_{FF_FE}.obj", LOW_OBJ)
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / "out"
    proc = run_bake(low, high, "-o", out, *SMALL)
    assert proc.returncode == 0, proc.stderr
    names = sorted(os.listdir(os.fsencode(out)))
    assert names == sorted(b"low_\xff\xfe" + m.encode()[3:] for m in MAPS)
    assert sorted(wrote(proc)) == sorted(f"{out}/low_\\xff\\xfe{m[3:]}" for m in MAPS)
    assert temp_files(tmp_path) == []


def test_output_folder_name_not_utf8(tmp_path):
    """``-o o_\\xff`` with a PNG bake of a low-poly without UVs (xatlas, the unwrapped
    OBJ), --export-tangents (the glb) and a --depfile there: every file written, the
    depfile naming them by their bytes."""
    low = write(tmp_path / "nouv.obj", obj_text(QUAD_P, QUAD_F))
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / f"o_{FF}"
    dep = out / f"d{FF}.d"
    proc = run_bake(low, high, "-o", out, *SMALL, "--format", "png", "--export-tangents",
                    "--depfile", dep, "--json")
    assert proc.returncode == 0, proc.stderr
    stderr_lines(proc)
    doc = json.loads(proc.stdout)
    expected = {"nouv_height.png", "nouv_normal_object.png", "nouv_normal_tangent.png",
                "nouv_unwrapped.obj", "nouv_tangents.glb"}
    assert {Path(f).name for f in doc["files"]} == expected
    assert set(os.listdir(out)) == expected | {dep.name}
    rule = dep.read_bytes()
    assert rule.startswith(os.fsencode(out) + b"/") and b"nouv.obj" in rule
    assert temp_files(tmp_path) == []


def test_newline_in_a_name_does_not_split_a_line(tmp_path):
    """``low\\nx.obj``: three wrote lines, each one line (a newline in a file name split
    each ``bakecli: wrote`` line in two, the second unprefixed)."""
    low = write(tmp_path / "low\nx.obj", LOW_OBJ)
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / "out"
    proc = run_bake(low, high, "-o", out, *SMALL)
    assert proc.returncode == 0, proc.stderr
    assert sorted(wrote(proc)) == sorted(f"{out}/low\\nx{m[3:]}" for m in MAPS)


@pytest.mark.parametrize("name", ["hi\ngh.obj", "hi\x1b[2Jgh.obj", f"hi{FF}gh.obj"])
def test_a_failure_naming_a_strange_file_is_one_line(tmp_path, name):
    """A missing high-poly with a newline, a terminal escape or a byte that is not
    UTF-8 in its name: one line naming it escaped."""
    low = write(tmp_path / "low.obj", LOW_OBJ)
    proc = run_bake(low, tmp_path / name, "-o", tmp_path / "out", *SMALL)
    assert_clean_failure(proc, 2, shown(tmp_path / name), "high-poly file does not exist")


def test_no_proc_fd_is_a_one_line_input_error(tmp_path, monkeypatch, capsys):
    """Where no UTF-8 name reaches the file (no /proc/self/fd): exit 2, one line naming
    it, nothing left behind."""
    from test_bad_input import run_main

    import bakecli.fsnames as fsnames

    monkeypatch.setattr(fsnames, "PROC_FD", str(tmp_path / "no-proc"))
    low = write(tmp_path / "low.obj", LOW_OBJ)
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / f"o_{FF}"
    proc = run_main(capsys, low, high, "-o", out, *SMALL)
    assert_clean_failure(proc, 2, "not UTF-8", "o_\\xff/", out=out)


def test_maps_named_not_utf8_are_read(tmp_path):
    """The image readers take any name too (OpenImageIO opens it by another name of the
    same file): info, check and height2normal on a map called ``h_\\xff\\xfe.exr``."""
    import subprocess
    import sys

    low = write(tmp_path / "low.obj", LOW_OBJ)
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / "out"
    assert run_bake(low, high, "-o", out, *SMALL).returncode == 0
    source = out / "low_height.exr"
    odd = tmp_path / f"h_{FF_FE}.exr"
    odd.write_bytes(source.read_bytes())
    cli = [sys.executable, "-m", "bakecli.cli.main"]

    def run(*args):
        return subprocess.run([*cli, *map(str, args)], capture_output=True, text=True,
                              errors="surrogateescape", timeout=120)

    info = run("info", odd)
    assert info.returncode == 0, info.stderr
    assert info.stdout.startswith(f"{tmp_path}/h_\\xff\\xfe.exr: ")
    check = run("check", odd, source, "--json")
    assert check.returncode == 0 and json.loads(check.stdout)["ok"], check.stderr
    h2n = run("height2normal", odd, "-o", tmp_path / "n.png")
    assert h2n.returncode == 0, h2n.stderr
    stderr_lines(h2n)


def test_a_depfile_cannot_name_a_file_with_a_line_break(tmp_path):
    """make cannot express a line break in a rule's file name: --depfile refuses before
    the bake (exit 2, one line), and writes no map."""
    low = write(tmp_path / "lo\nw.obj", LOW_OBJ)
    high = write(tmp_path / "high.obj", HIGH_OBJ)
    out = tmp_path / "out"
    proc = run_bake(low, high, "-o", out, *SMALL, "--depfile", tmp_path / "bake.d")
    assert proc.returncode == 2, proc.stderr
    assert len(stderr_lines(proc)) == 1 and "line break" in proc.stderr
    assert not out.exists() and not (tmp_path / "bake.d").exists()
