"""imagefile.py: write and read images with OpenImageIO, atomically, with their attributes.

This module moves pixels and attributes; what they mean (the normal and height
encodings, ``bakecli:normal_encoding``) is decided in `bakecli.mapfile`, which encodes
and decodes every map through the functions here. PNGs are written *linear* (never
sRGB-encoded). Row 0 of every array and file is the top of the texture (v = 1).

Every write goes to a temporary file in the destination folder, is read back and
checked (`verify_image`: every PNG chunk's CRC, the zlib stream's exact length, the
pixels equal to what was meant to be written), and is renamed over the destination only
then, so a reader never sees a half-written map, even where the writer library misses a
short write (libpng under a full disk or ``ulimit -f``).

A set of files (a bake's maps) is renamed into place under an exclusive lock on their
folder (`folder_lock`) after a journal listing the renames is on disk; a run killed
between the renames leaves the journal, and the next bakecli run writing into that
folder completes the renames (the temp files are complete and verified) before anything
else. So whenever no ``.bakecli-journal.*`` file is in a folder, its maps are one set.
The same lock guards the sweep of temp files of bakecli's own pattern left by killed
runs (`sweep_stale_temp_files`).
"""

from __future__ import annotations

import contextlib
import contextvars
import fcntl
import functools
import json
import os
import re
import stat
import struct
import tempfile
import time
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .errors import BakeFailed, InputError
from .errors import one_line as _one_line
from .interrupts import commit_guard, committed, on_interrupt_cleanup

T = TypeVar("T")

IMAGE_EXTENSIONS = (".exr", ".png", ".tif", ".tiff")
#: Temp files an unfinished `atomic_path` holds, for `remove_temp_files` (signal handlers).
_live_temp_files: set[str] = set()
#: The innermost open `atomic_batch` of this context: its (temp, destination) renames
#: waiting for commit, or None. A context variable, not a global: two bakes running in
#: threads of one process (a Dask worker's) each keep their own batch; a bake's writer
#: threads join it by running in a copy of its context (`in_this_batch`).
_batch: contextvars.ContextVar[list[tuple[str, Path]] | None] = contextvars.ContextVar(
    "bakecli_atomic_batch", default=None)
#: Temp files are named ``.<stem>.<random>.tmp<ext>``: hidden, and never a valid map name.
TEMP_GLOB = ".*.tmp*"
#: The exact pattern of `atomic_path`'s temp names (mkstemp's 8 random characters), so
#: that the sweep removes only files bakecli made.
_TEMP_NAME = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp(\.[A-Za-z0-9]+)?$")
#: Journals of renames in progress: ``.bakecli-journal.<random>.json`` (see the module
#: docstring).
_JOURNAL_NAME = re.compile(r"^\.bakecli-journal\.[A-Za-z0-9_]{8}\.json$")
#: Open, flock-ed file descriptors of live temp files: a sweep skips a temp file whose
#: lock is held (its writer is alive).
_temp_locks: dict[str, int] = {}


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[str]:
    """Yield a temp path beside `dest` (same extension); rename it onto `dest` on success.

    The temp file lives in the destination folder (a rename is atomic only within one
    file system) and is flushed to disk (fsync) before the rename, so `dest` is at every
    moment either the earlier complete file or the new complete file, even across a crash
    or a full disk (ENOSPC often surfaces only at flush time). The caller checks what it
    wrote inside the block (`write_image` reads the image back): an exception there
    leaves `dest` as it was. On any exception, or an interrupt, the temp file is removed;
    an `OSError` while writing (a full disk: ENOSPC; a file size limit: EFBIG) becomes
    `BakeFailed` naming `dest`. Inside an `atomic_batch` the rename waits for the batch
    to end. The rename itself is `commit_renames` (folder lock, stale temp sweep).

    While the block runs the temp file is flock-ed, so that a sweep by another process
    knows its writer is alive. The file gets the usual mode for new files (0666 less the
    umask), not mkstemp's 0600, so a build farm's other users can read the maps.

    Raises `InputError` naming the folder when it cannot be created or written.
    """
    dest = Path(dest)
    folder = dest.parent if str(dest.parent) else Path(".")
    with commit_guard:  # a signal's cleanup sees every temp file created (interrupts.py)
        try:
            folder.mkdir(parents=True, exist_ok=True)
            prefix, suffix = _temp_affixes(dest)
            fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=suffix, dir=folder)
        except OSError as exc:
            raise InputError(f"cannot write to output folder ({exc.strerror or exc})",
                             folder) from None
        _live_temp_files.add(tmp)
        _temp_locks[tmp] = fd
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with contextlib.suppress(OSError):
            os.fchmod(fd, 0o666 & ~_umask())
        try:
            yield tmp
            _fsync(tmp)
            batch = _batch.get()
            if batch is None:
                commit_renames([(tmp, dest)])
        except OSError as exc:  # ENOSPC, EFBIG, EIO...: name the destination, not the temp
            raise BakeFailed(f"{dest}: writing failed ({exc.strerror or exc})") from None
        if batch is not None:
            batch.append((tmp, dest))
    except BaseException:
        _drop_temp(tmp)
        raise


def _temp_affixes(dest: Path) -> tuple[str, str]:
    """mkstemp's prefix and suffix for the temp file of `dest`: ``.<stem>.`` and
    ``.tmp<ext>`` around 8 random characters."""
    return f".{dest.stem}.", f".tmp{dest.suffix}"


def check_name_lengths(paths: list[Path]) -> None:
    """Fail up front when a file name, or its temp name (14 bytes longer), is over the
    file system's limit (NAME_MAX, 255 bytes on most): a 240-character low-poly name
    baked fully, then failed blaming the folder ("File name too long"). Raises
    `InputError` naming the file."""
    for path in paths:
        path = Path(path)
        probe = path.parent if str(path.parent) else Path(".")
        while not probe.exists() and probe.parent != probe:
            probe = probe.parent
        try:
            limit = os.pathconf(probe, "PC_NAME_MAX")
        except (OSError, ValueError):
            limit = 255
        prefix, suffix = _temp_affixes(path)
        need = len(os.fsencode(prefix)) + 8 + len(os.fsencode(suffix))
        if need > limit:
            raise InputError(f"file name too long: its temp name is {need} bytes, the file "
                             f"system allows {limit}; use a shorter name", path)


def write_bytes_verified(tmp: str | os.PathLike, data: bytes | str) -> None:
    """Write `data` (str as UTF-8) to the temp file `tmp` of an `atomic_path` and check
    that the file holds exactly that many bytes, so that a short write cannot be
    renamed over anything (raises OSError, which `atomic_path` reports naming the
    destination)."""
    raw = data.encode() if isinstance(data, str) else data
    Path(tmp).write_bytes(raw)
    size = os.path.getsize(tmp)
    if size != len(raw):
        raise OSError(f"the written file holds {size} of {len(raw)} bytes")


def _drop_temp(tmp: str) -> None:
    """Remove temp file `tmp` (if still there) and release its lock."""
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    _release_temp(tmp)


def _release_temp(tmp: str) -> None:
    """Forget temp file `tmp`: close its flock-ed descriptor."""
    _live_temp_files.discard(tmp)
    fd = _temp_locks.pop(tmp, None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.close(fd)


@contextlib.contextmanager
def atomic_batch() -> Iterator[None]:
    """Write several files all-or-nothing: every `atomic_path` inside renames at the end.

    A bake's maps belong together; if the third map fails (full disk, interrupt) the first
    two must not replace the maps of an earlier bake either, or a build would pair a new
    normal map with an old height map. Inside the block each file is written completely to
    its temp file; the renames happen together when the block ends without an exception
    (`commit_renames`: under the folder's lock, after a journal is on disk), with
    a SIGINT/SIGTERM waiting for those few system calls (the run then ends just after the
    commit). On an exception every temp file of the batch is removed and no
    destination is touched.
    """
    batch: list[tuple[str, Path]] = []
    token = _batch.set(batch)
    try:
        yield
    except BaseException:
        for tmp, _ in batch:
            _drop_temp(tmp)
        raise
    finally:
        _batch.reset(token)
    try:
        commit_renames(batch)
    except BakeFailed:  # past its deadline (commit_deadline): nothing was renamed
        for tmp, _ in batch:
            _drop_temp(tmp)
        raise
    except OSError as exc:  # rare (the files are written): drop what was not renamed
        for tmp, _ in batch:
            _drop_temp(tmp)
        dest = next((d for t, d in batch if t == getattr(exc, "filename", None)), batch[0][1])
        raise BakeFailed(f"{dest}: writing failed ({exc.strerror or exc})") from None


#: (monotonic deadline, message) after which this context commits nothing, or None.
_deadline: contextvars.ContextVar[tuple[float, str] | None] = contextvars.ContextVar(
    "bakecli_commit_deadline", default=None)


@contextlib.contextmanager
def commit_deadline(seconds: float | None, message: str) -> Iterator[None]:
    """Inside the block, a commit (`commit_renames`) later than `seconds` from now fails
    with `BakeFailed(message)` and renames nothing: its temp files are dropped and the
    earlier files stay. None: no deadline."""
    token = _deadline.set(None if seconds is None else (time.monotonic() + seconds, message))
    try:
        yield
    finally:
        _deadline.reset(token)


def in_this_batch(fn: Callable[..., T]) -> Callable[..., T]:
    """`fn`, to run in another thread as part of the caller's open `atomic_batch` (its
    files join that batch): submit `in_this_batch(fn)` to a thread pool, one call per
    task (each gets its own copy of the caller's context)."""
    def run(*args: Any, **kwargs: Any) -> T:
        return ctx.run(fn, *args, **kwargs)

    ctx = contextvars.copy_context()
    return run


def _rename(tmp: str, dest: str | os.PathLike) -> None:
    """One rename of a commit (a seam for the tests that slow it down)."""
    os.replace(tmp, dest)


def commit_renames(renames: list[tuple[str, Path]]) -> None:
    """Rename finished temp files onto their destinations, folder by folder, as one set.

    For each folder (in sorted order, so two processes never wait on each other): take
    its lock (`folder_lock`), finish the renames of any journal a killed run left
    (`recover_journals`), remove stale temp files (`sweep_stale_temp_files`), then, for
    more than one file, write and flush a journal of the renames, rename in order, flush
    the folder and delete the journal. SIGINT/SIGTERM are held back meanwhile. A SIGKILL
    between two renames leaves the journal, and the next commit into the folder completes
    the set. Raises OSError (with `filename` set to the temp file) when a rename fails.
    """
    deadline = _deadline.get()
    if deadline is not None and time.monotonic() > deadline[0]:
        raise BakeFailed(deadline[1])
    by_folder: dict[Path, list[tuple[str, Path]]] = {}
    for tmp, dest in renames:
        by_folder.setdefault(Path(tmp).parent, []).append((tmp, Path(dest)))
    with commit_guard:  # a signal waits for the whole set (interrupts.py)
        for folder in sorted(by_folder):
            pending = by_folder[folder]
            with folder_lock(folder):
                recover_journals(folder)
                sweep_stale_temp_files(folder)
                journal = _write_journal(folder, pending) if len(pending) > 1 else None
                for tmp, dest in pending:
                    try:
                        _rename(tmp, dest)
                    except OSError as exc:
                        exc.filename = tmp
                        raise
                    _release_temp(tmp)
                    committed.append(str(dest))
                if journal is not None:
                    _fsync_folder(folder)
                    os.unlink(journal)


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive flock on the folder itself (no lock file is left behind): the
    commits of two bakes into one folder happen one after the other, never interleaved."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def _write_journal(folder: Path, renames: list[tuple[str, Path]]) -> str:
    """Write and flush ``.bakecli-journal.<random>.json``: the renames (names within
    `folder`) about to happen."""
    fd, path = tempfile.mkstemp(prefix=".bakecli-journal.", suffix=".json", dir=folder)
    doc = {"renames": [[Path(t).name, d.name] for t, d in renames]}
    with os.fdopen(fd, "w") as f:
        f.write(json.dumps(doc))
        f.flush()
        os.fsync(f.fileno())
    _fsync_folder(folder)
    return path


def recover_journals(folder: str | os.PathLike) -> list[str]:
    """Complete the renames of journals that a killed commit left in `folder` (call with
    the folder lock held): each listed temp file still there is renamed onto its
    destination (it was complete and verified before the journal was written). Returns
    the destinations renamed. An unreadable journal is removed with its temp files left
    for the sweep, so the earlier maps stay."""
    folder = Path(folder)
    done: list[str] = []
    for name in sorted(os.listdir(folder)):
        if not _JOURNAL_NAME.match(name):
            continue
        journal = folder / name
        try:
            renames = json.loads(journal.read_text())["renames"]
        except (OSError, ValueError, KeyError, TypeError):
            renames = []
        for tmp_name, dest_name in renames:
            if "/" in tmp_name or "/" in dest_name or not _TEMP_NAME.match(tmp_name):
                continue  # only bakecli's own temp files, only in this folder
            with contextlib.suppress(FileNotFoundError):
                os.replace(folder / tmp_name, folder / dest_name)
                done.append(str(folder / dest_name))
        _fsync_folder(folder)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(journal)
    return done


#: Seconds a temp file must be untouched before a sweep may remove it (besides its lock
#: being free): covers the instant between mkstemp and flock in another process.
STALE_TEMP_SECONDS = 60.0


def sweep_stale_temp_files(folder: str | os.PathLike) -> list[str]:
    """Delete temp files of bakecli's own name pattern in `folder` whose writer is gone
    (their flock is free and they are older than `STALE_TEMP_SECONDS`): what a SIGKILL-ed
    bake or Dask worker leaves. Call with the folder lock held. Returns the paths
    removed."""
    removed: list[str] = []
    now = time.time()
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        if not _TEMP_NAME.match(name) or path in _live_temp_files:
            continue
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode) or now - st.st_mtime < STALE_TEMP_SECONDS:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.unlink(path)
            removed.append(path)
        except OSError:
            continue  # its writer holds the lock: alive
        finally:
            os.close(fd)
    return removed


def _fsync_folder(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (renames, a new journal) to disk."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def remove_temp_files() -> None:
    """Delete every temp file an unfinished `atomic_path` still holds (signal handlers)."""
    for tmp in list(_live_temp_files):
        _drop_temp(tmp)


on_interrupt_cleanup(remove_temp_files)


def check_output_folder(folder: str | os.PathLike) -> None:
    """Fail up front, before a long bake, when maps could not be written into `folder`.

    A folder that does not exist is fine when it can be created: the nearest existing
    ancestor must be a writable folder (nothing is created here; `atomic_path` creates the
    folder when the first map is written, so a failed bake leaves no empty folder).
    Writability is probed by creating and deleting a temp file, which, unlike
    ``os.access``, also sees read-only mounts, ACLs and full inode tables.

    Raises `InputError` naming the folder (or the file in its way).
    """
    target = Path(folder)
    probe = target  # the folder, or its nearest existing ancestor
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        where = "" if probe == target else f" ({probe} is in the way)"
        raise InputError(f"output folder is a file, not a folder{where}", target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".bakecli-probe.", suffix=".tmp", dir=probe)
    except OSError as exc:
        what = "write to output folder" if probe == target else (
            f"create output folder in {probe}")
        raise InputError(f"cannot {what} ({exc.strerror or exc})", target) from None
    os.close(fd)
    os.unlink(tmp)


def _disk_space_hint(path: str, nbytes: int) -> str:
    """"; the disk is full (N KiB free)" when the file system of `path` has less room
    than the uncompressed pixels (OpenImageIO's errors do not carry the errno)."""
    try:
        st = os.statvfs(os.path.dirname(os.path.abspath(path)))
    except OSError:
        return ""
    free = st.f_bavail * st.f_frsize
    return f"; the disk is full ({free // 1024} KiB free)" if free < nbytes else ""


@functools.cache
def _umask() -> int:
    """The process umask, read once (reading it means setting it and putting it back,
    which would race with threads creating files if done on every write)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync(path: str) -> None:
    """Flush a finished file to disk; a failure here (ENOSPC, EIO) fails the write."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def quantize(unit: np.ndarray, bit_depth: int, scale: float = 1.0,
             offset: float = 0.0) -> np.ndarray:
    """Values ``unit * scale + offset`` in [0, 1] -> uint8 / uint16, rounded to the nearest
    code (clipped outside [0, 1]). Works in row chunks, so an 8K map needs no full-size
    float temporary."""
    top = (1 << bit_depth) - 1
    unit = np.asarray(unit)
    out = np.empty(unit.shape, np.uint8 if bit_depth == 8 else np.uint16)
    if unit.ndim == 0:
        out[()] = np.rint(np.clip(unit * scale + offset, 0.0, 1.0) * top)
        return out
    rows = max(1, (1 << 22) // max(1, unit[0].size))  # bounded temporaries for 8K maps
    for r in range(0, len(unit), rows):
        chunk = unit[r: r + rows] * np.float32(scale)
        chunk += np.float32(offset)
        np.clip(chunk, 0.0, 1.0, out=chunk)
        chunk *= top
        out[r: r + rows] = np.rint(chunk, out=chunk)
    return out


def write_image(
    path: str | os.PathLike,
    pixels: np.ndarray,
    metadata: dict[str, str] | None = None,
    *,
    compression: str = "zip",
) -> Path:
    """Write (H, W) or (H, W, C) pixels to `path` atomically; dtype picks the file type.

    uint8 / uint16 / float16 / float32 arrays are written as they are. `metadata` keys
    become image attributes (EXR header strings, PNG text chunks). `compression` is the
    EXR codec (settings.EXR_COMPRESSIONS, all lossless); PNGs are always deflated.
    """
    import OpenImageIO as oiio

    dest = Path(path)
    pix = np.ascontiguousarray(pixels if pixels.ndim == 3 else pixels[..., None])
    spec = image_spec(dest, pix.shape, pix.dtype, metadata, compression)
    with atomic_path(dest) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise InputError(f"cannot write images of type {dest.suffix!r}"
                             f"{_oiio_reason()}", dest)
        ok = out.open(tmp, spec) and out.write_image(pix)
        ok = out.close() and ok  # EXR and PNG writers flush (and may fail) on close
        _fail_unless_written(dest, tmp, ok, out, pix.nbytes,
                             lambda: written_image_problem(tmp, pix))
    return dest


def _fail_unless_written(dest: Path, tmp: str, ok: bool, out: Any, nbytes: int,
                         problem: Callable[[], str | None]) -> None:
    """Raise `BakeFailed` naming `dest` when the writer `out` reported a failure (`ok`
    false) or the file at `tmp` reads back wrong (`problem()`), with a disk-space hint
    for `nbytes` of pixels (0: unknown)."""
    import OpenImageIO as oiio

    if not ok:
        err = out.geterror() or oiio.geterror()
        raise BakeFailed(f"{dest}: writing failed ({_one_line(err) or 'unknown error'})"
                         f"{_disk_space_hint(tmp, nbytes)}")
    why = problem()
    if why:
        raise BakeFailed(f"{dest}: writing failed (the written file {why})"
                         f"{_disk_space_hint(tmp, nbytes)}")


def _oiio_reason() -> str:
    """OpenImageIO's own words on why it made no writer (e.g. a plugin that could not be
    loaded under ``ulimit -v``), as " (...)", or "" when it gave none."""
    import OpenImageIO as oiio

    why = _one_line(oiio.geterror())[:160]
    return f" ({why})" if why else ""


def image_spec(dest: Path, shape: tuple[int, int, int], dtype: np.dtype,
               metadata: dict[str, str] | None, compression: str):
    """The OpenImageIO ImageSpec of a map file: (H, W, C) pixels of `dtype`, channels
    RGB or Y, linear, `metadata` as attributes, `compression` the EXR codec. One place
    for `write_image` and `stream_image`, so a file streamed in row bands gets the same
    header, hence the same bytes, as one written whole."""
    import OpenImageIO as oiio

    h, w, c = shape
    type_desc = {
        np.dtype(np.uint8): oiio.UINT8, np.dtype(np.uint16): oiio.UINT16,
        np.dtype(np.float16): oiio.HALF, np.dtype(np.float32): oiio.FLOAT,
    }[np.dtype(dtype)]
    spec = oiio.ImageSpec(w, h, c, type_desc)
    if c == 3:
        spec.channelnames = ("R", "G", "B")
    elif c == 1:
        spec.channelnames = ("Y",)
    spec.attribute("oiio:ColorSpace", "Linear")
    spec.attribute("Software", "bakecli")
    # OIIO stamps EXRs with the current DateTime unless it is set; an empty value writes
    # none, so the same bake gives byte-identical files (a caller may still pass one)
    spec.attribute("DateTime", "")
    if dest.suffix.lower() == ".exr":
        spec.attribute("compression", compression)
    for key, value in (metadata or {}).items():
        spec.attribute(key, str(value))
    return spec


class ImageStream:
    """An image file being written in row bands, top to bottom (`stream_image`)."""

    def __init__(self, dest: Path, tmp: str, out, height: int) -> None:
        self.dest, self.tmp, self._out, self.height = dest, tmp, out, height
        self.rows = 0  # rows written so far

    def write(self, pixels: np.ndarray) -> None:
        """Append (n, W, C) or (n, W) pixels (the file's dtype) below the rows written.
        OpenImageIO compresses them without holding the GIL."""
        import OpenImageIO as oiio

        pix = np.ascontiguousarray(pixels if pixels.ndim == 3 else pixels[..., None])
        end = self.rows + len(pix)
        if end > self.height:
            raise ValueError(f"{self.dest}: {end} rows written to an image of {self.height}")
        if len(pix) and not self._out.write_scanlines(self.rows, end, 0, pix):
            err = self._out.geterror() or oiio.geterror()
            why = _one_line(err) or "unknown error"
            raise BakeFailed(f"{self.dest}: writing failed ({why})"
                             f"{_disk_space_hint(self.tmp, pix.nbytes)}")
        self.rows = end


@contextlib.contextmanager
def stream_image(path: str | os.PathLike, shape: tuple[int, ...], dtype: np.dtype,
                 metadata: dict[str, str] | None = None, *, compression: str = "zip"
                 ) -> Iterator[ImageStream]:
    """Write an (H, W[, C]) image band by band: yields an `ImageStream`, whose `write`
    appends rows; the file is complete, and renamed onto `path` (`atomic_path`: inside an
    `atomic_batch`, when the batch ends), only when every row was written and the block
    ends without an exception. The bytes equal `write_image`'s for the same pixels (the
    scanline writers of EXR and PNG compress the same row blocks either way), while only
    one band of the pixels need exist at a time: an 8K bake stays in bounded memory."""
    import OpenImageIO as oiio

    dest = Path(path)
    full = (shape[0], shape[1], shape[2] if len(shape) == 3 else 1)
    spec = image_spec(dest, full, dtype, metadata, compression)
    with atomic_path(dest) as tmp:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise InputError(f"cannot write images of type {dest.suffix!r}"
                             f"{_oiio_reason()}", dest)
        if not out.open(tmp, spec):
            raise BakeFailed(f"{dest}: writing failed "
                             f"({_one_line(out.geterror() or oiio.geterror())})")
        stream = ImageStream(dest, tmp, out, full[0])
        try:
            yield stream
        except BaseException:
            out.close()
            raise
        ok = out.close()  # EXR and PNG writers flush (and may fail) on close
        if stream.rows != full[0]:
            raise BakeFailed(f"{dest}: writing failed ({stream.rows} of {full[0]} rows)")
        _fail_unless_written(dest, tmp, ok, out, 0, lambda: written_stream_problem(tmp, full))


#: Rows compared at a time when a written image is read back (bounded memory at 8K).
_VERIFY_ROWS = 256


def written_image_problem(path: str, pix: np.ndarray) -> str | None:
    """Why the image file at `path` is not exactly `pix` ((H, W, C), the dtype written),
    or None when it is: a PNG must pass `png_problem` (every chunk complete, CRCs right,
    the image data exactly as long as its header says), then any image must open with
    the right size, channels and type and read back bit for bit equal, in bands of
    `_VERIFY_ROWS` rows. Catches what libpng misses: a short write under a full disk or
    ``ulimit -f`` leaves a truncated file while every call reports success."""
    return _read_back_problem(path, pix.shape, pix)


def written_stream_problem(path: str, shape: tuple[int, int, int]) -> str | None:
    """`written_image_problem` for a streamed image, whose pixels were released band by
    band: the same structure, size and channel checks, and every row must decode (a
    truncated or corrupt file fails there), without the bit-for-bit comparison."""
    return _read_back_problem(path, shape, None)


def _read_back_problem(path: str, shape: tuple[int, ...], pix: np.ndarray | None
                       ) -> str | None:
    import OpenImageIO as oiio

    if os.path.getsize(path) == 0:
        return "is empty"
    if path.lower().endswith(".png"):
        problem = png_problem(path)
        if problem:
            return problem
    h, w, c = shape
    inp = oiio.ImageInput.open(path)
    if inp is None:
        return f"cannot be read back ({_one_line(oiio.geterror())[:160]})"
    try:
        spec = inp.spec()
        if (spec.width, spec.height, spec.nchannels) != (w, h, c):
            return (f"reads back as {spec.width}x{spec.height}x{spec.nchannels}, not "
                    f"{w}x{h}x{c}")
        bits = None if pix is None else pix.view(f"u{pix.dtype.itemsize}")
        for y0 in range(0, h, _VERIFY_ROWS):
            y1 = min(h, y0 + _VERIFY_ROWS)
            band = inp.read_scanlines(0, 0, y0, y1, 0, 0, c, format=spec.format)
            if band is None:
                return f"cannot be read back ({_one_line(inp.geterror())[:160]})"
            if bits is None:
                continue
            band = np.asarray(band).reshape(y1 - y0, w, c)
            if band.dtype != pix.dtype or not np.array_equal(
                    band.view(bits.dtype), bits[y0:y1]):
                return f"does not read back as written (rows {y0}-{y1 - 1} differ)"
    finally:
        inp.close()
    return None


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: Channels per PNG colour type (grey, RGB, palette, grey + alpha, RGBA).
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def png_problem(path: str | os.PathLike) -> str | None:
    """Why the PNG file at `path` is incomplete or corrupt, or None: the signature, every
    chunk's length within the file and its CRC, IHDR first, IEND present, and the
    inflated image data exactly the length the header implies (non-interlaced:
    height x (1 + row bytes)). Reads the file once, inflating in 1 MiB pieces, without
    libpng (whose error messages go to stderr)."""
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if f.read(8) != _PNG_SIGNATURE:
            return "is not a PNG file (bad signature)"
        inflate = zlib.decompressobj()
        raw, header, ended = 0, None, False
        while not ended:
            head = f.read(8)
            if len(head) < 8:
                return "is truncated (it ends before the IEND chunk)"
            length, kind = struct.unpack(">I4s", head)
            name = kind.decode("latin-1")
            if length > size - f.tell() - 4:
                return f"is truncated (its {name} chunk is cut off)"
            data = f.read(length)
            crc = int.from_bytes(f.read(4), "big")
            if zlib.crc32(data, zlib.crc32(kind)) != crc:
                return f"is corrupt (its {name} chunk fails its CRC)"
            if header is None and kind != b"IHDR":
                return "is corrupt (it does not start with IHDR)"
            if kind == b"IHDR":
                header = struct.unpack(">IIBBBBB", data[:13])
            elif kind == b"IDAT":
                try:
                    while data and not inflate.eof:
                        raw += len(inflate.decompress(data, 1 << 20))
                        data = inflate.unconsumed_tail
                except zlib.error:
                    return "is corrupt (its image data does not inflate)"
            ended = kind == b"IEND"
    w, h, depth, colour, _, _, interlace = header
    if not inflate.eof:
        return "is truncated (its image data ends early)"
    if interlace == 0 and colour in _PNG_CHANNELS:
        need = h * (1 + (w * _PNG_CHANNELS[colour] * depth + 7) // 8)
        if raw != need:
            return f"is corrupt (its image data holds {raw} bytes, its header needs {need})"
    return None


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, str], bool]:
    """Read an image: (pixels (H, W, C) in the file's own dtype, metadata, is_float).

    Raises `InputError` naming the file when it is missing or unreadable.
    """
    import OpenImageIO as oiio

    p = Path(path)
    if not p.exists():
        raise InputError("image file does not exist", p)
    if p.is_dir():
        raise InputError("is a directory, not an image", p)
    from .inputfile import MAX_IMAGE_BYTES, check_regular_file

    check_regular_file(p, "image", MAX_IMAGE_BYTES)
    if p.suffix.lower() == ".png" or _has_png_signature(p):
        problem = png_problem(p)  # before libpng, whose errors go to stderr
        if problem:
            raise InputError(f"cannot read image (the file {problem})", p)
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        msg = oiio.geterror().strip().splitlines()
        raise InputError(f"cannot read image ({msg[0][:160] if msg else 'unknown format'})", p)
    try:
        spec = inp.spec()
        fmt = spec.format.basetype
        is_float = fmt in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
        pixels = inp.read_image(format="float" if is_float else spec.format)
        if pixels is None:
            raise InputError(f"cannot read image ({inp.geterror()[:160]})", p)
        meta = {a.name: str(a.value) for a in spec.extra_attribs}
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    return pixels, meta, is_float


def _has_png_signature(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == _PNG_SIGNATURE
