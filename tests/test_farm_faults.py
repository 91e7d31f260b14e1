"""Faults a build farm meets (issue 15): lost or wrong maps, hangs, errors not on one line.

Every case runs the real ``bakecli`` console script in a child process and asserts the
exit code, exactly one ``bakecli: error:`` line on stderr naming the file and the
problem, no traceback, inputs and earlier outputs byte-identical and no temp file left.
Faults are real: ``ulimit -f`` (RLIMIT_FSIZE in the child, SIGXFSZ ignored as Python
does, so write(2) fails with EFBIG as on a full disk), a small tmpfs (root only),
SIGKILL with a rename slowed down through `bakecli.atomic._rename`.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_bad_input import BAKECLI, LOW_OBJ, obj_text, temp_files, write

#: 256 px PNG maps of the bumpy high-poly are 90-220 KB, far over an 8 KiB file limit.
PNG256 = ["--size", "256", "--samples", "1", "--format", "png"]
PNG_MAPS = ["low_height.png", "low_normal_object.png", "low_normal_tangent.png"]


def bumpy_obj(n: int = 48, seed: int = 1) -> str:
    """A high-poly grid over the unit quad (z = 0.01 + 0.004 x uniform noise): noisy maps
    that deflate badly, so their PNGs are large."""
    xs = np.linspace(-0.1, 1.1, n)
    x, y = np.meshgrid(xs, xs)
    z = 0.01 + 0.004 * np.random.default_rng(seed).random(x.shape)
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a = i * n + j
            faces += [(a, a + 1, a + n + 1), (a, a + n + 1, a + n)]
    return obj_text(np.c_[x.ravel(), y.ravel(), z.ravel()], faces)


@pytest.fixture(scope="module")
def assets(tmp_path_factory) -> Path:
    """A folder with low.obj, high.obj (bumpy), ref/: a 256 px PNG bake of them, and ref4/:
    its tangent map at 4 samples (a map to compare with)."""
    root = tmp_path_factory.mktemp("farm")
    write(root / "low.obj", LOW_OBJ)
    write(root / "high.obj", bumpy_obj())
    for folder, extra in (("ref", []), ("ref4", ["--samples", "4", "--maps",
                                                 "normal-tangent"])):
        proc = bakecli("bake", root / "low.obj", root / "high.obj", "-o", root / folder,
                       *PNG256, *extra)
        assert proc.returncode == 0, proc.stderr
    return root


def bakecli(*args, preexec_fn=None, timeout: float = 120, cwd=None,
            **kwargs) -> subprocess.CompletedProcess:
    """Run ``bakecli ARGS`` in a child process; its exit code and text output."""
    return subprocess.run([BAKECLI, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=preexec_fn, cwd=cwd, **kwargs)


def file_limit(nbytes: int):
    """preexec_fn: the child may not write files over `nbytes` (``ulimit -f``)."""
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return limit


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (hidden ones included) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(proc: subprocess.CompletedProcess, code: int, *needles: str) -> str:
    """Exit `code`, one ``bakecli: error:`` line on stderr holding every needle."""
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("bakecli: error: "), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def png_is_complete(path: Path) -> bool:
    from bakecli.imagefile import png_problem

    return png_problem(path) is None


# ---------------------------------------------------- 1. a failed write never replaces


def _earlier(assets: Path, tmp_path: Path) -> tuple[Path, dict[str, bytes]]:
    """A copy of the reference bake in tmp_path/out, and its bytes."""
    out = tmp_path / "out"
    out.mkdir()
    for p in (assets / "ref").iterdir():
        (out / p.name).write_bytes(p.read_bytes())
    return out, snapshot(out)


def test_bake_png_over_the_file_size_limit(assets, tmp_path):
    """ulimit -f 8 KiB: libpng reports success on the short write; before, exit 0 and three
    8 KiB unreadable PNGs replaced the good maps. Now exit 1 naming the map, earlier
    maps untouched."""
    out, before = _earlier(assets, tmp_path)
    proc = bakecli("bake", assets / "low.obj", assets / "high.obj", "-o", out, *PNG256,
                   preexec_fn=file_limit(8192))
    one_error_line(proc, 1, str(out / "low_"), "writing failed", "truncated")
    assert snapshot(out) == before
    assert all(png_is_complete(out / m) for m in PNG_MAPS)


@pytest.mark.parametrize("command", ["height2normal", "convert", "check-heatmap", "preview"])
def test_tools_over_the_file_size_limit(assets, tmp_path, command):
    """The same for every other command writing a PNG, with the limit at half its
    output's size: its earlier output stays."""
    ref = assets / "ref"
    target = tmp_path / "result.png"
    args = {
        "height2normal": ["height2normal", ref / "low_height.png", "-o", target],
        "convert": ["convert", ref / "low_normal_object.png", assets / "low.obj", "-o",
                    target, "--to", "tangent"],
        "check-heatmap": ["check", assets / "ref4" / "low_normal_tangent.png",
                          ref / "low_normal_tangent.png", "--heatmap", target,
                          "--max-mean-deg", "180", "--max-p99-deg", "180"],
        "preview": ["preview", assets / "low.obj", "--normal-map",
                    ref / "low_normal_tangent.png", "--mode", "normal", "--size", "256",
                    "-o", target],
    }[command]
    first = bakecli(*args)
    assert first.returncode == 0, first.stderr
    size = target.stat().st_size
    before = snapshot(tmp_path)
    proc = bakecli(*args, preexec_fn=file_limit(size // 2))
    one_error_line(proc, 1, str(target), "writing failed")
    assert snapshot(tmp_path) == before


def test_bake_exr_over_the_file_size_limit(assets, tmp_path):
    """ulimit -f at half the streamed EXR's size: the map is cut short, the bake exits 1
    naming it ("writing failed"), and the earlier map stays. OpenEXR reports this short
    write itself (libpng does not); `imagefile.exr_problem`, the structure check a
    streamed EXR gets after it is closed, is the second guard (its own tests are in
    test_exr_compression.py)."""
    out = tmp_path / "out"
    args = ("bake", assets / "low.obj", assets / "high.obj", "-o", out, "--size", "256",
            "--samples", "1", "--maps", "normal-tangent")
    first = bakecli(*args)
    assert first.returncode == 0, first.stderr
    (made,) = list(out.iterdir())
    before = snapshot(out)
    proc = bakecli(*args, preexec_fn=file_limit(made.stat().st_size // 2))
    one_error_line(proc, 1, str(made), "writing failed")
    assert snapshot(out) == before


def _mount_tmpfs(path: Path, size: str) -> None:
    path.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root (the ulimit -f tests cover the same path)")
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip()}")


@pytest.mark.parametrize("free_kib", [48, 96])
def test_bake_png_on_a_nearly_full_tmpfs(assets, tmp_path, free_kib):
    """A real ENOSPC: a 2 MB tmpfs holding the earlier maps and a filler file that leaves
    `free_kib` free (caught before this change too, on this kernel: a regression guard)."""
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "2m")
    try:
        out, _ = _earlier(assets, disk)
        vfs = os.statvfs(disk)
        (disk / "filler").write_bytes(b"\0" * (vfs.f_bavail * vfs.f_frsize - free_kib * 1024))
        before = snapshot(out)
        proc = bakecli("bake", assets / "low.obj", assets / "high.obj", "-o", out, *PNG256,
                       "--samples", "4", "--threads", "1")  # maps unlike the earlier ones
        one_error_line(proc, 1, str(out / "low_"), "writing failed")
        assert snapshot(out) == before
    finally:
        subprocess.run(["umount", str(disk)], check=True)


# ------------------------------------------- 1. a map set is replaced as one set, or not

#: bakecli's main() with every rename of a file into the output folder ($BAKECLI_OUT)
#: slowed by $SLOW_RENAME seconds; "renamed DEST" on stderr after each.
_SLOW_RENAMES = """
import os, sys, time
real = os.replace
out = os.path.realpath(os.environ["BAKECLI_OUT"])
def slow(src, dst, **kw):
    real(src, dst, **kw)
    if os.path.dirname(os.path.realpath(dst)) == out:
        sys.stderr.write(f"renamed {dst}\\n")
        sys.stderr.flush()
        time.sleep(float(os.environ["SLOW_RENAME"]))
os.replace = slow
from bakecli.cli.main import main
sys.argv[0] = "bakecli"
main()
"""


def slowed(out: Path, seconds: float, *args) -> subprocess.Popen:
    """Start a bakecli with slowed renames into `out`."""
    env = {**os.environ, "BAKECLI_OUT": str(out), "SLOW_RENAME": str(seconds)}
    return subprocess.Popen([sys.executable, "-c", _SLOW_RENAMES, *map(str, args)],
                            stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)


def test_sigkill_between_renames_then_the_next_run_completes_the_set(assets, tmp_path):
    """SIGKILL after the first of three renames. Before: normal_object from the new bake,
    the other two from the old one, for good. Now the commit's journal stays behind and
    the next bakecli writing into the folder (here height2normal, another file) completes
    the renames first: the folder then holds exactly the new bake's maps."""
    out, before = _earlier(assets, tmp_path)
    low, high = assets / "low.obj", assets / "high.obj"
    new_args = [*PNG256, "--samples", "4"]
    fresh = bakecli("bake", low, high, "-o", tmp_path / "fresh", *new_args)
    assert fresh.returncode == 0, fresh.stderr
    proc = slowed(out, 60, "bake", low, high, "-o", out, *new_args)
    try:
        line = proc.stderr.readline()
        assert line.startswith("renamed "), line + proc.stderr.read()
        proc.kill()
    finally:
        proc.wait(timeout=30)
    assert any(n.startswith(".bakecli-journal.") for n in os.listdir(out)), os.listdir(out)
    after = bakecli("height2normal", assets / "ref" / "low_height.png", "-o",
                    out / "extra.png")
    assert after.returncode == 0, after.stderr
    expected = snapshot(tmp_path / "fresh")
    got = snapshot(out)
    assert sorted(got) == sorted([*expected, "extra.png"])
    assert {k: got[k] for k in expected} == expected
    assert before != expected


def test_two_bakes_into_one_folder_leave_one_set(assets, tmp_path):
    """Two bakes (--y-down and not) into one folder at once, renames slowed to 0.3 s so
    that unlocked commits interleave. Before: maps from both. Now the folder lock makes
    the commits one after the other: the folder holds one bake's three maps."""
    low, high = assets / "low.obj", assets / "high.obj"
    sets = {}
    for name, extra in (("up", []), ("down", ["--y-down"])):
        proc = bakecli("bake", low, high, "-o", tmp_path / name, *PNG256, *extra)
        assert proc.returncode == 0, proc.stderr
        sets[name] = snapshot(tmp_path / name)
    out = tmp_path / "out"
    procs = [slowed(out, 0.3, "bake", low, high, "-o", out, *PNG256, *extra)
             for extra in ([], ["--y-down"])]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    got = snapshot(out)
    assert got in (sets["up"], sets["down"]), {k: (v == sets["up"].get(k),
                                                   v == sets["down"].get(k))
                                               for k, v in got.items()}


_SLOW_FLUSH = """
import sys, time
import bakecli.atomic as atomic
real, calls = atomic._fsync, []
def slow(path):
    calls.append(path)
    if len(calls) == 2:
        sys.stderr.write("flushing\\n"); sys.stderr.flush()
        time.sleep(60)
    real(path)
atomic._fsync = slow
from bakecli.cli.main import main
sys.argv[0] = "bakecli"
main()
"""


def test_temp_files_of_a_killed_bake_are_swept(assets, tmp_path):
    """SIGKILL while the second map flushes leaves hidden ``.<map>.<random>.tmp.png``
    files. Before: no later run removed them. Now the next commit into the folder
    removes those of bakecli's own pattern whose writer is gone (lock free, untouched
    for STALE_TEMP_SECONDS: aged here with utime); a younger one and a foreign file stay."""
    out, before = _earlier(assets, tmp_path)
    low, high = assets / "low.obj", assets / "high.obj"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_FLUSH, "bake", low, high, "-o",
                             out, *PNG256, "--threads", "1"], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, text=True)
    try:
        assert proc.stderr.readline() == "flushing\n"
        proc.kill()
    finally:
        proc.wait(timeout=30)
    left = temp_files(out)  # the maps streamed so far and the one being flushed
    assert len(left) >= 2, left
    old = time.time() - 3600
    for p in left:
        os.utime(p, (old, old))
    young = out / ".low_height.abcd1234.tmp.png"
    young.write_bytes(b"x")
    foreign = out / ".notes.tmp"
    foreign.write_bytes(b"mine")
    proc = bakecli("bake", low, high, "-o", out, *PNG256)
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [*PNG_MAPS, young.name, foreign.name])
    assert {k: v for k, v in snapshot(out).items() if k in PNG_MAPS} == before


# --------------------------------------------------- 1. an output is never an input


@pytest.fixture
def work(assets, tmp_path) -> Path:
    """tmp_path with copies of the meshes and the reference maps (inputs to overwrite)."""
    for p in [assets / "low.obj", assets / "high.obj", *(assets / "ref").iterdir()]:
        (tmp_path / p.name).write_bytes(p.read_bytes())
    (tmp_path / "ref4.png").write_bytes((assets / "ref4" / "low_normal_tangent.png")
                                        .read_bytes())
    return tmp_path


def _symlink(work: Path, target: str) -> str:
    (work / "link").mkdir()
    os.symlink(work / target, work / "link" / "alias.png")
    return "link/../link/alias.png"


@pytest.mark.parametrize("spelling", ["plain", "symlink"])
@pytest.mark.parametrize("case", ["preview", "check-heatmap", "convert", "height2normal"])
def test_an_output_equal_to_an_input_is_refused(work, case, spelling):
    """Before: preview -o equal to its --normal-map and check --heatmap equal to a compared
    map overwrote the map, exit 0. Now exit 2 naming the output, every file untouched;
    the same through a symlink and a ``..`` (compared by inode)."""
    victim = {"preview": "low_normal_tangent.png", "check-heatmap": "ref4.png",
              "convert": "low_normal_object.png", "height2normal": "low_height.png"}[case]
    out = victim if spelling == "plain" else _symlink(work, victim)
    args = {
        "preview": ["preview", "low.obj", "--normal-map", "low_normal_tangent.png",
                    "--mode", "normal", "--size", "64", "-o", out],
        "check-heatmap": ["check", "low_normal_tangent.png", "ref4.png", "--heatmap", out,
                          "--max-mean-deg", "180", "--max-p99-deg", "180"],
        "convert": ["convert", "low_normal_object.png", "low.obj", "--to", "tangent", "-o",
                    out],
        "height2normal": ["height2normal", "low_height.png", "-o", out],
    }[case]
    before = snapshot(work)
    proc = bakecli(*args, cwd=work)
    one_error_line(proc, 2, out, "would overwrite", victim)
    assert snapshot(work) == before


@pytest.mark.parametrize("what", ["map", "config", "mesh"])
def test_depfile_equal_to_a_map_or_the_config_is_refused(work, what):
    """Before: --depfile equal to a map the bake writes turned the map into a Makefile
    rule, and equal to --config overwrote the config (exit 0). Now exit 2 before the
    bake, nothing written."""
    (work / "bake.toml").write_text('format = "png"\nsize = 256\nsamples = 1\n')
    depfile = {"map": "out/low_height.png", "config": "bake.toml", "mesh": "high.obj"}[what]
    (work / "out").mkdir()
    (work / "out" / "low_height.png").write_bytes((work / "low_height.png").read_bytes())
    before = snapshot(work)
    proc = bakecli("bake", "low.obj", "high.obj", "-o", "out", "--config", "bake.toml",
                   "--depfile", depfile, cwd=work)
    one_error_line(proc, 2, depfile, "--depfile")
    assert snapshot(work) == before


def test_depfile_folder_is_checked_before_the_bake(work):
    """Before: the depfile's folder was checked after the maps were replaced (exit 2 with
    new maps in place). Now nothing is replaced."""
    (work / "out").mkdir()
    for m in PNG_MAPS:
        (work / "out" / m).write_bytes((work / m).read_bytes())
    (work / "blocker").write_text("a file where the depfile's folder should be")
    before = snapshot(work)
    proc = bakecli("bake", "low.obj", "high.obj", "-o", "out", *PNG256, "--samples", "4",
                   "--depfile", "blocker/low.d", cwd=work)
    one_error_line(proc, 2, "blocker")
    assert snapshot(work) == before


def test_depfile_escapes_colons_for_make(work):
    """A file name with ':' used to stop make ("multiple target patterns"); now `make`
    reads the rule, and it names the real files."""
    (work / "a:b_low.obj").write_bytes((work / "low.obj").read_bytes())
    proc = bakecli("bake", "a:b_low.obj", "high.obj", "-o", "out", "--size", "16",
                   "--samples", "1", "--maps", "height", "--depfile", "out/a.d", cwd=work)
    assert proc.returncode == 0, proc.stderr
    (work / "Makefile").write_text("include out/a.d\n")
    make = subprocess.run(["make", "-pn", "-f", "Makefile"], cwd=work, capture_output=True,
                          text=True)
    assert make.returncode == 0, make.stderr
    assert "out/a\\:b_low_height.exr: a\\:b_low.obj high.obj" in make.stdout or \
        "out/a:b_low_height.exr: a:b_low.obj high.obj" in make.stdout, make.stdout[-2000:]


def _manifest(work: Path, jobs: list[dict]) -> Path:
    lines = ["[defaults]", "size = 16", "samples = 1", ""]
    for job in jobs:
        lines.append("[[job]]")
        lines += [f"{k} = {v!r}".replace("'", '"') for k, v in job.items()]
        lines.append("")
    return write(work / "jobs.toml", "\n".join(lines))


@pytest.mark.parametrize("spelling", ["dotdot", "symlink"])
def test_batch_same_output_folder_spelt_twice_is_refused(work, spelling):
    """Before: 'out' and 'sub/../out' (or a symlink to out) were two folders to the check,
    and two jobs wrote the same files. Now exit 2 naming the manifest, nothing baked."""
    (work / "sub").mkdir()
    (work / "out").mkdir()
    if spelling == "symlink":
        os.symlink(work / "out", work / "alias")
    other = "sub/../out" if spelling == "dotdot" else "alias"
    manifest = _manifest(work, [{"name": "a", "low": "low.obj", "high": "high.obj",
                                 "out": "out"},
                                {"name": "b", "low": "low.obj", "high": "high.obj",
                                 "out": other}])
    before = snapshot(work)
    proc = bakecli("batch", manifest, cwd=work)
    one_error_line(proc, 2, "jobs.toml", "would write the same files")
    assert snapshot(work) == before


def test_batch_job_output_over_another_jobs_input_is_refused(work):
    """Before: job a's <low>_unwrapped.obj overwrote job b's high-poly. Now exit 2."""
    (work / "low_unwrapped.obj").write_bytes((work / "high.obj").read_bytes())
    manifest = _manifest(work, [{"name": "a", "low": "low.obj", "high": "high.obj",
                                 "out": "."},
                                {"name": "b", "low": "low.obj", "high": "low_unwrapped.obj",
                                 "out": "b"}])
    before = snapshot(work)
    proc = bakecli("batch", manifest, cwd=work)
    one_error_line(proc, 2, "jobs.toml", "would overwrite", "low_unwrapped.obj")
    assert snapshot(work) == before


# ----------------------------------------------- 1. ranges and extents that cannot encode


@pytest.mark.parametrize("args,needle", [
    (["bake", "low.obj", "high.obj", "-o", "out", "--format", "png", "--size", "16",
      "--height-range", "0,inf", "--json"], "--height-range 0.0,inf"),
    (["bake", "low.obj", "high.obj", "-o", "out", "--format", "png", "--size", "16",
      "--height-range", "0,1e308"], "--height-range 0.0,1e+308"),
    (["bake", "low.obj", "high.obj", "-o", "out", "--format", "png", "--size", "16",
      "--height-range", "1,1.00000001"], "too narrow"),
    (["height2normal", "low_height.png", "-o", "out/n.png", "--extent", "1e-300"],
     "extent 1e-300x1e-300 cannot encode slopes"),
], ids=["inf", "1e308", "narrow", "extent"])
def test_ranges_that_cannot_encode_are_refused(work, args, needle):
    """Before: 0,inf and 0,1e308 wrote all-zero height PNGs (and Infinity in --json), the
    tiny extent NaN normals, exit 0. Now exit 2, nothing written."""
    before = snapshot(work)
    proc = bakecli(*args, cwd=work)
    one_error_line(proc, 2, needle)
    assert snapshot(work) == before


# ------------------------------------------------------ 1. UVs in the file are used


def test_glb_with_uvs_and_no_material_bakes_with_its_uvs(work):
    """A valid GLB whose primitive has TEXCOORD_0 and no material (as --export-tangents
    writes). Before: trimesh dropped the UVs, the bake unwrapped (exit 0,
    low_unwrapped.obj) and the maps did not match the asset. Now its UVs are used: the
    maps equal those of the same low-poly as OBJ, texel for texel."""
    from bakecli.imagefile import read_image
    from bakecli.mesh.glb import write_glb
    from bakecli.mesh.meshio import load_mesh

    write_glb(work / "low.glb", load_mesh(work / "low.obj"))
    for low in ("low.obj", "low.glb"):
        proc = bakecli("bake", low, "high.obj", "-o", f"out_{low[-3:]}", "--size", "32",
                       "--samples", "1", cwd=work)
        assert proc.returncode == 0, proc.stderr
    assert sorted(os.listdir(work / "out_glb")) == sorted(os.listdir(work / "out_obj"))
    for name in os.listdir(work / "out_obj"):
        a, b = read_image(work / "out_obj" / name)[0], read_image(work / "out_glb" / name)[0]
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("face,needle", [("f 1 3 4", "line 11: a face without vt"),
                                         ("f 1/1 3/3 4/9", "line 11: vt 9 of 4")],
                         ids=["face-without-vt", "vt-out-of-range"])
@pytest.mark.parametrize("unwrap", ["auto", "never"])
def test_obj_faces_that_cannot_use_their_vt_are_named(work, face, needle, unwrap):
    """Before: the UVs of the whole file were dropped and the mesh re-unwrapped (exit 0),
    or with --unwrap never the false 'low-poly has no UVs'. Now exit 2 naming the line."""
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "vn 0 0 1\nf 1/1 2/2 3/3\n" + face + "\n")
    write(work / "holey_low.obj", text)
    before = snapshot(work)
    proc = bakecli("bake", "holey_low.obj", "high.obj", "-o", "out", "--size", "16",
                   "--unwrap", unwrap, cwd=work)
    one_error_line(proc, 2, "holey_low.obj", "texture coordinates (vt) that cannot be used",
                   needle)
    assert snapshot(work) == before


# ------------------------------------------------------- 3. hangs and runaway memory


@pytest.mark.parametrize("case", ["info", "check", "height2normal", "convert", "preview",
                                  "displace", "config", "manifest"])
def test_a_fifo_as_an_input_is_refused_at_once(work, case):
    """Before: a FIFO as an image blocked forever in open(2), ignoring SIGTERM; as
    --config or a manifest it blocked too. Now exit 2 within the timeout, one line."""
    os.mkfifo(work / "pipe")
    args = {
        "info": ["info", "pipe"],
        "check": ["check", "pipe", "low_height.png"],
        "height2normal": ["height2normal", "pipe", "-o", "n.png"],
        "convert": ["convert", "pipe", "low.obj", "--to", "tangent", "-o", "n.png"],
        "preview": ["preview", "low.obj", "--normal-map", "pipe", "-o", "p.png"],
        "displace": ["displace", "low.obj", "pipe", "-o", "d.obj"],
        "config": ["bake", "low.obj", "high.obj", "-o", "out", "--config", "pipe"],
        "manifest": ["batch", "pipe"],
    }[case]
    what = {"config": "config file", "manifest": "manifest"}.get(case, "image")
    before = snapshot(work)
    proc = bakecli(*args, cwd=work, timeout=30)
    one_error_line(proc, 2, "pipe", f"{what} is not a regular file (a FIFO)")
    assert snapshot(work) == before


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
@pytest.mark.parametrize("as_what", ["config", "manifest"])
def test_an_endless_device_as_config_or_manifest_is_refused(work, device, as_what):
    """Before: read until the kernel killed it (~23 GB). Now exit 2 at once."""
    args = (["bake", "low.obj", "high.obj", "-o", "out", "--config", device]
            if as_what == "config" else ["batch", device])
    proc = bakecli(*args, cwd=work, timeout=30)
    one_error_line(proc, 2, device, "is not a regular file (a device)")
    assert not (work / "out").exists()


def test_a_config_over_the_size_cap_is_refused(work):
    from bakecli.inputfile import MAX_TOML_BYTES

    with open(work / "big.toml", "wb") as f:
        f.truncate(MAX_TOML_BYTES + 1)  # sparse: no disk used
    proc = bakecli("bake", "low.obj", "high.obj", "-o", "out", "--config", "big.toml",
                   cwd=work)
    one_error_line(proc, 2, "big.toml", "config file is 16 MiB, over the 16 MiB")


def test_a_truncated_png_input_is_one_line(work):
    """Before: libpng's own 'libpng error: ...' line came before bakecli's (two lines)."""
    data = (work / "low_normal_object.png").read_bytes()
    (work / "cut.png").write_bytes(data[: len(data) // 2])
    proc = bakecli("info", "cut.png", cwd=work)
    one_error_line(proc, 2, "cut.png", "truncated")


def test_max_edge_absurdly_small_is_refused_up_front(work):
    """Before: no triangle limit until after a subdivision round (runs of 50+ s and
    gigabytes, then out of memory). Now exit 2 from the lower bound, in seconds."""
    t0 = time.monotonic()
    proc = bakecli("displace", "low.obj", "low_height.png", "-o", "d.obj", "--max-edge",
                   "1e-9", cwd=work)
    one_error_line(proc, 2, "--max-edge 1e-09 would make at least", "triangles (limit")
    assert time.monotonic() - t0 < 30
    assert not (work / "d.obj").exists()


def test_memory_guard_counts_the_address_space_limit(work):
    """ulimit -v 1.4 GB and a 4096 px bake. Before: 'LLVM ERROR: out of memory' or an
    abort (exit 127), not one line. Now exit 1 up front naming the limit."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (1400 * 2**20, 1400 * 2**20))

    proc = bakecli("bake", "low.obj", "high.obj", "-o", "out", "--size", "4096",
                   "--samples", "1", preexec_fn=limit, cwd=work)
    one_error_line(proc, 1, "4096x4096 bake", "the address-space limit (ulimit -v) leaves")
    assert not (work / "out").exists()


# ------------------------------------------------------------- 5. PLY triangle strips


def _grid(n: int = 24, seed: int = 3):
    """A bumpy grid over the unit quad: (positions (n*n, 3), the rows as strips
    [b0, a0, b1, a1, ...] (a = row i, b = row i + 1), and the same triangles written
    out by hand: (b_j, a_j, b_j+1) and (b_j+1, a_j, a_j+1), counter-clockwise from +z)."""
    xs = np.linspace(-0.1, 1.1, n)
    x, y = np.meshgrid(xs, xs)
    z = 0.01 + 0.004 * np.random.default_rng(seed).random(x.shape)
    # float32 values, so that the PLY (float properties) and the OBJ hold the same points
    pos = np.c_[x.ravel(), y.ravel(), z.ravel()].astype(np.float32).astype(np.float64)
    strips, faces = [], []
    for i in range(n - 1):
        a, b = i * n + np.arange(n), (i + 1) * n + np.arange(n)
        strips.append(np.ravel(np.c_[b, a]))
        for j in range(n - 1):
            faces += [(b[j], a[j], b[j + 1]), (b[j + 1], a[j], a[j + 1])]
    return pos, strips, faces


def _strip_ply(pos, strips, binary: bool) -> bytes:
    head = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\n"
            f"element vertex {len(pos)}\nproperty float x\nproperty float y\n"
            "property float z\n")
    if binary:  # one strip per row, as separate elements
        head += f"element tristrips {len(strips)}\nproperty list int int vertex_indices\n"
        body = pos.astype("<f4").tobytes() + b"".join(
            np.r_[len(s), s].astype("<i4").tobytes() for s in strips)
        return (head + "end_header\n").encode() + body
    joined = np.concatenate([np.r_[s, -1] for s in strips])[:-1]  # -1 restarts
    head += "element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
    rows = [" ".join(repr(float(v)) for v in p) for p in pos]
    return (head + "\n".join(rows) + "\n" + " ".join(map(str, [len(joined), *joined]))
            + "\n").encode()


@pytest.mark.parametrize("binary", [False, True], ids=["ascii", "binary"])
def test_ply_triangle_strips_bake_like_their_triangles(work, binary):
    """Before: 'high-poly has no triangles (only points, lines or nothing)', exit 2. Now
    the strips (-1 restarts, alternating winding) bake the maps of the same triangles
    written as an OBJ, texel for texel."""
    from bakecli.imagefile import read_image

    pos, strips, faces = _grid()
    write(work / "strips_high.ply", _strip_ply(pos, strips, binary))
    write(work / "tris_high.obj", obj_text(pos, faces))
    for high in ("strips_high.ply", "tris_high.obj"):
        proc = bakecli("bake", "low.obj", high, "-o", f"out_{high[:5]}", "--size", "32",
                       "--samples", "1", cwd=work)
        assert proc.returncode == 0, proc.stderr
    for name in os.listdir(work / "out_tris_"):
        a = read_image(work / "out_tris_" / name)[0]
        b = read_image(work / "out_strip" / name)[0]
        np.testing.assert_array_equal(a, b)


def test_strips_to_triangles_winding_and_restarts():
    from bakecli.mesh.meshio import strips_to_triangles

    tri = strips_to_triangles([np.array([0, 1, 2, 3, -1, 4, 5, 6, 6, 7])])
    assert tri.tolist() == [[0, 1, 2], [2, 1, 3], [4, 5, 6]]  # degenerate joins dropped


def test_junk_meshes_are_judged_by_their_header_first(work):
    """A 100 MB all-zero .ply (sparse: no disk used). Before: 11.8 s and 964 MB RSS here
    to be told 'Not a ply file'. Now refused from its first bytes: its peak RSS is that of
    the same command on a 1 KiB junk file (the interpreter and its imports, 147-219 MB
    with the day's packages) within 50 MB, and one line."""
    rss = {}
    for name, size in (("tiny_high.ply", 1024), ("zeros_high.ply", 100 * 2**20)):
        with open(work / name, "wb") as f:
            f.truncate(size)
        proc, rss[name] = _peak_rss_run(work, "bake", "low.obj", name, "-o", "out",
                                        "--size", "16")
        one_error_line(proc, 2, name, "not a valid PLY file (it does not start with")
    assert rss["zeros_high.ply"] - rss["tiny_high.ply"] < 50 * 1024, rss


def _peak_rss_run(work: Path, *args: str) -> tuple[subprocess.CompletedProcess, int]:
    """`bakecli *args` in `work` under /usr/bin/time: the run (time's line removed from
    its stderr) and its peak RSS in KiB."""
    proc = subprocess.run(["/usr/bin/time", "-f", "%M", BAKECLI, *args], cwd=work,
                          capture_output=True, text=True, timeout=120)
    *lines, rss_kb = proc.stderr.splitlines()
    lines = [ln for ln in lines if not ln.startswith("Command exited")]
    return (subprocess.CompletedProcess(proc.args, proc.returncode, proc.stdout,
                                        "\n".join(lines)), int(rss_kb))


def test_a_2gb_junk_obj_is_judged_by_its_first_mib(work):
    """A 2 GiB all-zero .obj (sparse). Before: read whole (2 GiB) to find its first NUL
    byte. Now its first MiB is enough: one line, and the peak RSS of the same command on
    a 16-byte junk OBJ within 50 MB."""
    junk = work / "zeros_high.obj"
    with open(junk, "wb") as f:
        f.truncate(2 * 2**30)
    proc, rss_kb = _peak_rss_run(work, "bake", "low.obj", junk.name, "-o", "out",
                                 "--size", "16")
    one_error_line(proc, 2, "zeros_high.obj", "not a text OBJ file (binary data at byte 0)")
    (work / "tiny_high.obj").write_bytes(bytes(16))
    _, baseline_kb = _peak_rss_run(work, "bake", "low.obj", "tiny_high.obj", "-o", "out",
                                   "--size", "16")
    assert rss_kb - baseline_kb < 50 * 1024, (rss_kb, baseline_kb)


@pytest.mark.parametrize("limit", ["memory", "address space"])
def test_a_mesh_too_large_to_load_is_refused_before_reading(work, monkeypatch, limit):
    """A mesh file whose load needs more memory than the process may use (measured: 8
    bytes a byte of OBJ) is refused up front with the estimate, not killed halfway: here
    with the limits set to 1 MiB, as MemAvailable or ulimit -v would."""
    from bakecli import system
    from bakecli.errors import InputError
    from bakecli.mesh import meshio

    if limit == "memory":
        monkeypatch.setattr(system, "available_memory", lambda: 2**20)
    else:
        monkeypatch.setattr(system, "address_space_left", lambda threads: 2**20)
    mesh = work / "big.obj"
    write(mesh, bumpy_obj(n=64))  # ~250 KB: ~2 MB to load
    with pytest.raises(InputError, match=r"big\.obj.*needs about 0\.0 GiB of memory to load"):
        meshio.load_mesh(mesh, role="high-poly")
    monkeypatch.undo()
    assert len(meshio.load_mesh(mesh, role="high-poly").faces) == 2 * 63 * 63


@pytest.mark.parametrize("case", ["ply-counts", "glb-length", "stl-count"])
def test_headers_that_claim_more_than_the_file_holds(work, case):
    import struct

    data = {
        "ply-counts": b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000\n"
                      b"property float x\nproperty float y\nproperty float z\nelement face 1"
                      b"\nproperty list uchar int vertex_indices\nend_header\n" + bytes(4000),
        "glb-length": b"glTF" + struct.pack("<II", 2, 10**9) + bytes(100),
        "stl-count": bytes(80) + struct.pack("<I", 10**8) + bytes(500),
    }[case]
    name = {"ply-counts": "c_high.ply", "glb-length": "c_high.glb",
            "stl-count": "c_high.stl"}[case]
    write(work / name, data)
    proc = bakecli("bake", "low.obj", name, "-o", "out", "--size", "16", cwd=work)
    one_error_line(proc, 2, name, "declares", "truncated")
    assert not (work / "out").exists()


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def test_the_unwrap_child_dies_with_its_bake_and_its_folder_is_swept(work):
    """A bake of a 28k-triangle low-poly without UVs (xatlas runs for minutes in a child
    process), SIGKILL-ed once the child runs. Before: the child was orphaned and ran on,
    and its temp folder stayed. Now the kernel kills the child with its parent
    (PR_SET_PDEATHSIG), and the next unwrap removes the folder of the dead bake."""
    import tempfile

    n = 120
    xs = np.linspace(0, 1, n)
    x, y = np.meshgrid(xs, xs)
    z = 0.05 * np.random.default_rng(0).random(x.shape)
    faces = [(i * n + j, i * n + j + 1, i * n + j + n + 1) for i in range(n - 1)
             for j in range(n - 1)]
    faces += [(i * n + j, i * n + j + n + 1, i * n + j + n) for i in range(n - 1)
              for j in range(n - 1)]
    write(work / "nouv_low.obj", obj_text(np.c_[x.ravel(), y.ravel(), z.ravel()], faces))
    proc = subprocess.Popen([BAKECLI, "bake", "nouv_low.obj", "high.obj", "-o", "out",
                             "--size", "16"], cwd=work, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    child = None
    while child is None:
        assert proc.poll() is None and time.monotonic() < deadline
        for c in _children(proc.pid):
            try:
                if b"bakecli.unwrap" in Path(f"/proc/{c}/cmdline").read_bytes():
                    child = c
            except OSError:
                pass
        time.sleep(0.05)
    folders = sorted(Path(tempfile.gettempdir()).glob(f"bakecli-unwrap-{proc.pid}-*"))
    assert folders
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 10
    while Path(f"/proc/{child}").exists():
        stat = Path(f"/proc/{child}/stat").read_text() if Path(f"/proc/{child}").exists() \
            else ""
        if ") Z " in stat:
            break  # a zombie: dead, waiting for init to reap it
        assert time.monotonic() < deadline, "the xatlas child outlived its bake"
        time.sleep(0.05)
    assert all(f.exists() for f in folders)  # SIGKILL: nobody could remove it yet
    write(work / "quad_low.obj", obj_text([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
                                          [[0, 1, 2], [0, 2, 3]]))
    after = bakecli("bake", "quad_low.obj", "high.obj", "-o", "out2", "--size", "16",
                    "--samples", "1", cwd=work)
    assert after.returncode == 0, after.stderr
    assert not any(f.exists() for f in folders)


def test_absurd_coordinates_are_refused_up_front(work):
    """A one-triangle OBJ at 1e30 without UVs. Before: xatlas hung at 2.1 GB for up to
    600 s. Now exit 2 at once, naming the file."""
    write(work / "huge_low.obj", "v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n")
    proc = bakecli("bake", "huge_low.obj", "high.obj", "-o", "out", "--size", "16",
                   cwd=work, timeout=60)
    one_error_line(proc, 2, "huge_low.obj", "positions beyond +-1e+15")


# --------------------------------------- 4. errors on one line, with the right code


@pytest.mark.parametrize("case", ["vt-one-component", "flag-not-bool", "face-index-0"])
def test_input_errors_that_were_internal_errors(work, case):
    """Before: 'vt 0' (one component, allowed by OBJ) was an internal IndexError (exit 1),
    'y-down = 1' in a config an AttributeError (exit 1), 'f 0/1 1/2 2/3' '100% of rays
    missed'. Now 'vt u' reads as v = 0 (here a zero-area layout, so the bake says no
    texel is covered), the others exit 2 naming the file and the line or key."""
    if case == "vt-one-component":
        write(work / "vt_low.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0\nvt 1\nvt 0.5\n"
                                   "f 1/1 2/2 3/3\n")
        proc = bakecli("bake", "vt_low.obj", "high.obj", "-o", "out", "--size", "16",
                       "--samples", "1", cwd=work)
        # read as v = 0: a layout of zero area, reported as such (not an IndexError)
        one_error_line(proc, 1, "vt_low.obj", "no texel of the map is covered")
        return
    if case == "flag-not-bool":
        write(work / "yd.toml", "y-down = 1\n")
        proc = bakecli("bake", "low.obj", "high.obj", "-o", "out", "--config", "yd.toml",
                       cwd=work)
        one_error_line(proc, 2, "yd.toml", "'y-down' = 1 must be true or false")
    else:
        write(work / "f0_low.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                                   "f 0/1 1/2 2/3\n")
        proc = bakecli("bake", "f0_low.obj", "high.obj", "-o", "out", cwd=work)
        one_error_line(proc, 2, "f0_low.obj", "line 7", "index 0")
    assert not (work / "out").exists()


@pytest.mark.parametrize("command", ["bake", "check", "info", "batch"])
def test_json_prints_one_document_on_every_exit(work, command):
    """Before: --json printed nothing on exit 2 (docs/pipelines.md promises a document on
    failure). Now stdout is one JSON document with "ok": false and the exit code."""
    import json

    args = {"bake": ["bake", "low.obj", "missing.obj", "-o", "out", "--json"],
            "check": ["check", "missing.png", "low_height.png", "--json"],
            "info": ["info", "missing.png", "--json"],
            "batch": ["batch", "missing.toml", "--json"]}[command]
    proc = bakecli(*args, cwd=work)
    one_error_line(proc, 2, "missing.")
    doc = json.loads(proc.stdout)
    assert doc["ok"] is False and doc["exit_code"] == 2 and "missing." in doc["error"]
    if command != "info":  # the schema shipped for the command admits the document
        from importlib.resources import files

        import jsonschema

        jsonschema.validate(doc, json.loads((files("bakecli") / "schemas" /
                                             f"{command}.json").read_text()))


@pytest.mark.parametrize("command", ["convert", "height2normal", "displace"])
def test_quiet_silences_the_wrote_lines(work, command):
    """Before: -q left 'bakecli: wrote ...' on stderr for these three. Now stderr is
    empty on success."""
    args = {"convert": ["convert", "low_normal_object.png", "low.obj", "--to", "tangent",
                        "-o", "t.png"],
            "height2normal": ["height2normal", "low_height.png", "-o", "n.png"],
            "displace": ["displace", "low.obj", "low_height.png", "-o", "d.obj",
                         "--level", "1"]}[command]
    proc = bakecli("-q", *args, cwd=work)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""


def test_a_name_too_long_is_refused_before_the_bake(work):
    """A 240-character low-poly stem. Before: baked fully, then 'File name too long'
    blaming the folder, and an empty output folder left. Now exit 2 up front naming the
    map, no folder created."""
    stem = "x" * 236 + "_low"
    (work / f"{stem}.obj").write_bytes((work / "low.obj").read_bytes())
    proc = bakecli("bake", f"{stem}.obj", "high.obj", "-o", "out", "--size", "16",
                   cwd=work)
    one_error_line(proc, 2, f"{stem}_normal_object.exr", "file name too long")
    assert not (work / "out").exists()


# ------------------------------------------------------------ 3. Dask: bounded waits


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def scheduler(tmp_path):
    """A real Dask scheduler on 127.0.0.1 (its own process, no worker), stopped by PID."""
    pytest.importorskip("distributed")
    port = _free_port()
    dask_cli = str(Path(sys.executable).with_name("dask"))
    proc = subprocess.Popen([dask_cli, "scheduler", "--host", "127.0.0.1", "--port",
                             str(port), "--no-dashboard"], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    address = f"tcp://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    import socket

    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
    started: list[subprocess.Popen] = []

    def add_worker() -> subprocess.Popen:
        w = subprocess.Popen([dask_cli, "worker", address, "--nthreads", "1", "--no-nanny",
                              "--no-dashboard"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
        started.append(w)
        return w

    yield address, add_worker
    for p in [*started, proc]:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout=30)


def test_dask_batch_without_workers_fails_within_the_bound(work, scheduler):
    """A scheduler with no worker. Before: the batch waited for ever, silently. Now after
    --no-worker-timeout (3 s here) each unfinished job is named as failed, exit 1."""
    address, _ = scheduler
    manifest = _manifest(work, [{"name": "a", "low": "low.obj", "high": "high.obj",
                                 "out": "out_a"},
                                {"name": "b", "low": "low.obj", "high": "high.obj",
                                 "out": "out_b"}])
    t0 = time.monotonic()
    proc = bakecli("batch", manifest, "--scheduler", address, "--no-worker-timeout", "3",
                   cwd=work, timeout=120)
    seconds = time.monotonic() - t0
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert "bakecli: FAILED a: not run: no Dask worker for 3 s" in lines, lines
    assert "bakecli: FAILED b: not run: no Dask worker for 3 s" in lines, lines
    assert lines[-1] == "bakecli: error: 2 of 2 jobs failed: a, b"
    assert seconds < 60
    assert not (work / "out_a").exists() and not (work / "out_b").exists()


def test_dask_job_timeout_fails_the_slow_job(work, scheduler):
    """One worker, one long job (a 2048 px, 16-sample bake) and --job-timeout 3: the job
    is failed by name about 3 s after the worker started it, exit 1."""
    address, add_worker = scheduler
    add_worker()
    manifest = _manifest(work, [{"name": "slow", "low": "low.obj", "high": "high.obj",
                                 "out": "out_slow", "size": 2048, "samples": 16}])
    proc = bakecli("batch", manifest, "--scheduler", address, "--job-timeout", "3",
                   cwd=work, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "bakecli: FAILED slow: took longer than --job-timeout 3 s" in proc.stderr
    # the worker's bake runs on after the client gave up on it (a Dask task cannot be
    # stopped): wait until it has finished (its streamed maps' hidden temp files are
    # gone), then no map of it may have landed
    out = work / "out_slow"
    give_up = time.monotonic() + 240
    while out.exists() and time.monotonic() < give_up and any(
            p.name.startswith(".") for p in out.iterdir()):
        time.sleep(0.2)
    assert not out.exists() or not [p.name for p in out.iterdir()
                                    if p.name.endswith(".exr")], list(out.iterdir())


def _glb_with_node(work: Path, node: dict) -> Path:
    """The test low-poly as GLB (bakecli.glb) with `node` merged into its node."""
    import json
    import struct

    from bakecli.mesh.glb import write_glb
    from bakecli.mesh.meshio import load_mesh

    path = write_glb(work / "m_low.glb", load_mesh(work / "low.obj"))
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20: 20 + length])
    doc["nodes"][0].update(node)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + length:]
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest))
                     + struct.pack("<I4s", len(text), b"JSON") + text + rest)
    return path


@pytest.mark.parametrize("node", [{"matrix": [0.0] * 16}, {"scale": [0.0, 0.0, 0.0]}],
                         ids=["zero-matrix", "zero-scale"])
def test_a_singular_glb_node_transform_is_one_line(work, node):
    """Before: numpy RuntimeWarnings on stderr (several lines) and a bake of a point.
    Now exit 2, one line naming the node."""
    _glb_with_node(work, node)
    proc = bakecli("bake", "m_low.glb", "high.obj", "-o", "out", "--size", "16", cwd=work)
    one_error_line(proc, 2, "m_low.glb", "singular transform")


def test_displace_refuses_a_normal_map_as_height(work):
    """Before: displace took the normal map's first channel as heights (exit 0). Now exit
    2 naming the map and its kind."""
    proc = bakecli("displace", "low.obj", "low_normal_tangent.png", "-o", "d.obj",
                   "--level", "1", cwd=work)
    one_error_line(proc, 2, "low_normal_tangent.png", "is a normal-tangent map")
    assert not (work / "d.obj").exists()


def test_a_zero_light_direction_reads_as_numbers(work):
    """Before: 'light direction (np.float64(0.0), ...)'. Now the numbers as typed."""
    proc = bakecli("preview", "low.obj", "--normal-map", "low_normal_tangent.png", "--mode",
                   "normal", "--size", "16", "--light", "0,0,0", "-o", "p.png", cwd=work)
    one_error_line(proc, 2, "--light 0,0,0 must be a non-zero")


@pytest.mark.parametrize("what", ["depfile", "unwrapped-obj"])
def test_text_outputs_over_the_file_size_limit(work, what):
    """Under a file size limit of half the depfile's (or the unwrapped OBJ's) size the bake
    fails naming the file that could not be written, and every earlier file stays.
    Before, the unwrap case said only 'File too large' (the unwrap's own temp file)."""
    if what == "depfile":  # 40 high-poly files with long names: a depfile over 5 KB
        highs = [f"{i:02d}" + "h" * 120 + ".obj" for i in range(40)]
        for h in highs:
            (work / h).write_bytes((work / "high.obj").read_bytes())
        args = ["bake", "low.obj", *highs, "-o", "out", "--size", "16", "--samples", "1",
                "--depfile", "out/x.d", "--maps", "height"]
        target = work / "out" / "x.d"
    else:
        write(work / "quad_low.obj", obj_text([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]],
                                              [[0, 1, 2], [0, 2, 3]]))
        args = ["bake", "quad_low.obj", "high.obj", "-o", "out", "--size", "16",
                "--samples", "1", "--maps", "height"]
        target = work / "out" / "quad_low_unwrapped.obj"
    first = bakecli(*args, cwd=work)
    assert first.returncode == 0, first.stderr
    before = snapshot(work)
    limit = target.stat().st_size // 2
    if what == "depfile":  # the map itself must fit, so that the depfile is what fails
        assert (work / "out" / "low_height.exr").stat().st_size < limit
        needles = [target.name, "writing failed"]
    else:  # the unwrap's own temp file is the first too large: named as such
        needles = ["cannot write the unwrap's input (File too large)"]
    proc = bakecli(*args, cwd=work, preexec_fn=file_limit(limit))
    one_error_line(proc, 1, *needles)
    assert snapshot(work) == before
