"""identity.py: are this tree's maps byte for byte those of another commit?

Runs one fixed list of commands (bakes of the sample pairs in several formats, depths,
codecs, encodings and presets, with --debug-rays and --export-tangents; convert,
height2normal, displace, check and info on their outputs) through this tree and through
the bakecli/ of REF (`git archive`, put first on PYTHONPATH, as bench.py --against does),
each in its own empty folder with relative output paths, then compares every file the
two runs wrote. Exit 0 when every file is equal, 1 otherwise (each difference named).

Usage: python bench/identity.py [--against REF] [--keep DIR]

Commands whose options changed meaning between the trees must say what they mean in
both: height2normal's borders are given as --clamp / --wrap (the default became wrap in
issue 16). `displace --json` output drops its "seconds".
"""

from __future__ import annotations

import argparse
import filecmp
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "sample_assets"

#: (command line, file its stdout goes to or None). Paths are relative to the run folder.
COMMANDS = [
    (["-q", "bake", "{a}/crate_low.obj", "{a}/crate_high.ply", "-o", "exr", "--size", "256",
      "--samples", "4", "--debug-rays", "--threads", "2"], None),
    (["-q", "bake", "{a}/crate_low.obj", "{a}/crate_high.ply", "-o", "png", "--size",
      "256x128", "--samples", "1", "--format", "png", "--target", "unreal",
      "--export-tangents", "--threads", "2"], None),
    (["-q", "bake", "{a}/drum_low.obj", "{a}/drum_high.ply", "-o", "drum", "--size", "192",
      "--samples", "9", "--format", "png", "--bit-depth", "8", "--height-range",
      "-0.05,0.05", "--target", "blender", "--threads", "2"], None),
    (["-q", "bake", "{a}/spot_low.obj", "{a}/spot_high.ply", "-o", "spot", "--size", "256",
      "--bit-depth", "16", "--exr-compression", "piz", "--normal-encoding", "raw",
      "--threads", "2"], None),
    (["-q", "convert", "exr/crate_low_normal_object.exr", "{a}/crate_low.obj", "-o",
      "conv_t.png", "--to", "tangent", "--target", "godot"], None),
    (["-q", "convert", "png/crate_low_normal_tangent.png", "{a}/crate_low.obj", "-o",
      "conv_o.exr", "--to", "object"], None),
    (["-q", "height2normal", "exr/crate_low_height.exr", "-o", "h2n_clamp.exr", "--clamp",
      "--strength", "3"], None),
    (["-q", "height2normal", "png/crate_low_height.png", "-o", "h2n_wrap.png", "--wrap",
      "--method", "sobel"], None),
    (["-q", "displace", "{a}/crate_low.obj", "exr/crate_low_height.exr", "-o", "disp.obj",
      "--level", "2", "--wrap", "--json"], "disp.json"),
    (["check", "exr/crate_low_normal_tangent.exr", "exr/crate_low_normal_tangent.exr",
      "--json"], "check.json"),
    (["info", "png/crate_low_height.png", "--json"], "info.json"),
]


def export_tree(ref: str, dest: Path) -> Path:
    """REF's bakecli/ (tracked files only) unpacked below `dest`."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "bakecli"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def run_all(folder: Path, pythonpath: Path | None) -> None:
    """Every command of `COMMANDS` in `folder`, with bakecli from `pythonpath` (None:
    this tree's install)."""
    folder.mkdir(parents=True)
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    entry = "import sys; from bakecli.cli.main import main; main(sys.argv[1:])"
    for args, stdout in COMMANDS:
        argv = [a.format(a=ASSETS) for a in args]
        proc = subprocess.run([sys.executable, "-c", entry, *argv], cwd=folder, env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"{folder.name}: {' '.join(argv)} exited {proc.returncode}: "
                             f"{proc.stderr.strip()}")
        if stdout:
            lines = [line for line in proc.stdout.splitlines() if '"seconds"' not in line]
            (folder / stdout).write_text("\n".join(lines) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", default="bead5d8", metavar="REF",
                        help="commit to compare with (default bead5d8, before issue 16)")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR",
                        help="run in DIR (kept) instead of a temporary folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bakecli-identity-") as tmp:
        work = args.keep or Path(tmp)
        ref = export_tree(args.against, Path(tmp))
        run_all(work / "ref", ref)
        run_all(work / "this", None)
        ref_files = sorted(p.relative_to(work / "ref") for p in (work / "ref").rglob("*")
                           if p.is_file())
        this_files = sorted(p.relative_to(work / "this") for p in (work / "this").rglob("*")
                            if p.is_file())
        bad = [str(f) for f in ref_files
               if f in this_files and not filecmp.cmp(work / "ref" / f, work / "this" / f,
                                                      shallow=False)]
        only = sorted(set(map(str, ref_files)) ^ set(map(str, this_files)))
        for f in bad:
            print(f"differs: {f}")
        for f in only:
            print(f"in one tree only: {f}")
        print(f"{len(ref_files)} files of {args.against} compared with this tree: "
              f"{len(bad)} differ, {len(only)} in one tree only")
        return 1 if bad or only else 0


if __name__ == "__main__":
    sys.exit(main())
