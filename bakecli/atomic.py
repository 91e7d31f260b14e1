"""atomic.py: every file bakecli writes, written atomically and committed as a set.

This module is the transaction layer under every output file (maps, previews, meshes,
reports): it knows nothing of images. `bakecli.imagefile` (OpenImageIO image I/O), the
mesh writers and the CLI's report writers write into the temp paths it hands out.

Every write goes to a temporary file in the destination folder (`atomic_path`), which
the writer checks (`imagefile.write_image` reads an image back; `write_bytes_verified`
checks a byte count), is flushed to disk, and is renamed over the destination only then,
so a reader never sees a half-written file.

A set of files (a bake's maps, `atomic_batch`) is renamed into place under an exclusive
lock on their folder (`folder_lock`) after a journal listing the renames is on disk; a
run killed between the renames leaves the journal, and the next bakecli run writing into
that folder completes the renames (the temp files are complete and verified) before
anything else. So whenever no ``.bakecli-journal.*`` file is in a folder, its maps are
one set. The same lock guards the sweep of temp files of bakecli's own pattern left by
killed runs (`sweep_stale_temp_files`). Also here: the up-front checks of an output
folder and of file name lengths (`check_output_folder`, `check_name_lengths`) and a
deadline past which a commit renames nothing (`commit_deadline`).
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
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

from .errors import BakeFailed, InputError
from .fsnames import library_path
from .interrupts import commit_guard, committed, on_interrupt_cleanup

T = TypeVar("T")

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

    A destination folder whose name is not UTF-8 (`-o o_\\xff`) is reached through
    ``/proc/self/fd`` in the path yielded (`fsnames.library_path`): OpenImageIO takes
    UTF-8 names only; the temp file's own name always is (`_temp_affixes`).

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
            with library_path(tmp, create=True) as name:  # a folder name not UTF-8
                yield name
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
    ``.tmp<ext>`` around 8 random characters; a byte of the name that is not UTF-8 is
    ``_`` there (the writers, OpenImageIO, open the temp file by a UTF-8 name:
    `fsnames.library_path`)."""
    def utf8(text: str) -> str:
        return "".join("_" if "\udc80" <= ch <= "\udcff" else ch for ch in text)

    return f".{utf8(dest.stem)}.", f".tmp{utf8(dest.suffix)}"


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
    destination). A file name in `data` that is not UTF-8 (surrogate escapes) is
    written as the bytes it stands for (a --depfile names the files as they are)."""
    raw = data.encode("utf-8", "surrogateescape") if isinstance(data, str) else data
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
    destination is touched. A batch opened inside another joins it (a --udim bake's
    tiles are one set).
    """
    if _batch.get() is not None:  # inside another batch: these files are part of it
        yield
        return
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
