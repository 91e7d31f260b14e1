"""Faults and interruptions: a full disk, SIGINT / SIGTERM mid-bake, too little memory.

What must hold every time: a clean one-line error and exit code, no temp file
(``.*.tmp*``) left, and the maps of an earlier complete bake at the destination
byte-identical (a bake's maps are replaced all together or not at all).
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_bad_input import (
    BAKECLI,
    HIGH_OBJ,
    LOW_OBJ,
    MAPS,
    SMALL,
    assert_clean_failure,
    run_bake,
    run_main,
    temp_files,
    write,
)


@pytest.fixture
def meshes(tmp_path: Path) -> tuple[Path, Path]:
    return write(tmp_path / "low.obj", LOW_OBJ), write(tmp_path / "high.obj", HIGH_OBJ)


@pytest.fixture
def earlier(meshes, tmp_path) -> tuple[Path, dict[str, bytes]]:
    """An output folder holding the complete maps of an earlier 16 px bake, and their
    bytes."""
    low, high = meshes
    out = tmp_path / "out"
    proc = run_bake(low, high, "-o", out, *SMALL)
    assert proc.returncode == 0, proc.stderr
    return out, snapshot(out)


def snapshot(out: Path) -> dict[str, bytes]:
    """The files in `out` and their bytes; a file that vanishes while it is read (the
    bake's writability probe, created and deleted at once) is not one of them."""
    found = {}
    for p in sorted(out.iterdir()):
        with contextlib.suppress(FileNotFoundError):
            found[p.name] = p.read_bytes()
    return found


def assert_untouched(out: Path, before: dict[str, bytes]) -> None:
    """The folder holds exactly the earlier maps, byte for byte, and no temp file."""
    assert sorted(before) == MAPS
    assert snapshot(out) == before
    assert temp_files(out) == []


# -------------------------------------------------------------------------- disk full


def _fail_second_fsync(monkeypatch, error: int = errno.ENOSPC) -> list[str]:
    """Make the second file's flush fail like a full disk; returns the paths flushed."""
    import bakecli.atomic as atomic

    real = atomic._fsync
    calls: list[str] = []

    def flush(path: str) -> None:
        calls.append(path)
        if len(calls) == 2:
            assert os.path.getsize(path) > 0 and len(temp_files(Path(path).parent)) >= 2
            raise OSError(error, os.strerror(error))
        real(path)

    monkeypatch.setattr(atomic, "_fsync", flush)
    return calls


def test_disk_full_library(meshes, earlier, monkeypatch):
    """ENOSPC on the second map: BakeFailed naming it; the first map, already written to
    its temp file, is dropped too, and the earlier bake's maps are untouched."""
    import bakecli
    from bakecli.errors import BakeFailed

    low, high = meshes
    out, before = earlier
    calls = _fail_second_fsync(monkeypatch)
    with pytest.raises(BakeFailed, match=r"low_\w+\.exr: writing failed \(No space left on "
                                         r"device\)"):
        bakecli.bake(low, high, bakecli.BakeSettings(size=(32, 32), samples=1, threads=1),
                     out_dir=out)
    assert len(calls) == 2
    assert_untouched(out, before)


def test_disk_full_cli(meshes, earlier, monkeypatch, capsys):
    """The same through main(): exit 1, one line naming the map and ENOSPC."""
    low, high = meshes
    out, before = earlier
    _fail_second_fsync(monkeypatch)
    proc = run_main(capsys, low, high, "-o", out, "--size", "32", "--threads", "1")
    assert_clean_failure(proc, 1, "writing failed (No space left on device)", str(out))
    assert_untouched(out, before)


def test_write_fails_in_a_real_process(meshes, earlier):
    """A real failing write(2): the child may not write files over 8 kB (RLIMIT_FSIZE, with
    SIGXFSZ ignored, so write returns EFBIG as a full disk returns ENOSPC). Works for any
    user on any file system."""
    low, high = meshes
    out, before = earlier

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))

    proc = run_bake(low, high, "-o", out, "--size", "256", "--samples", "1",
                    preexec_fn=limit)
    assert_clean_failure(proc, 1, str(out), "writing failed")
    assert_untouched(out, before)


def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0:
        return False
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True)
    return proc.returncode == 0


def test_disk_full_on_a_tiny_tmpfs(meshes, tmp_path):
    """A real ENOSPC: a 24 KiB tmpfs holds a 16 px bake, not a 512 px one."""
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "24k"):
        pytest.skip("mounting a tmpfs needs root (test_write_fails_in_a_real_process and "
                    "test_disk_full_* cover the same path without it)")
    try:
        low, high = meshes
        out = disk / "out"
        assert run_bake(low, high, "-o", out, *SMALL).returncode == 0
        before = snapshot(out)
        proc = run_bake(low, high, "-o", out, "--size", "512", "--samples", "1")
        line = assert_clean_failure(proc, 1, str(out), "writing failed")
        assert "the disk is full" in line or "No space left" in line, line
        assert_untouched(out, before)
    finally:
        subprocess.run(["umount", str(disk)], check=True)


# ------------------------------------------------------------------------ interrupts


def _handler_installed(pid: int, sig: int) -> bool:
    """True once process `pid` catches `sig` (Linux: SigCgt in /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True  # no /proc: rely on the fixed delay alone
    caught = int(re.search(r"^SigCgt:\s*([0-9a-f]+)", status, re.M).group(1), 16)
    return bool(caught >> (sig - 1) & 1)


def _start(cmd: list[str], sig: int, env: dict | None = None) -> subprocess.Popen:
    """Start `cmd` and return once bakecli's own code answers signals: SIGTERM caught,
    which Python never does by itself (its SIGINT handler, installed while the
    interpreter starts, would pass for bakecli's; a SIGINT then, inside ``site``, is the
    interpreter's to handle, and under load that start-up alone took over 0.3 s).
    `bakecli.__main__` catches both first thing."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    deadline = time.monotonic() + 30
    while not (_handler_installed(proc.pid, sig)
               and _handler_installed(proc.pid, signal.SIGTERM)):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "bakecli never installed its signal handler"
        time.sleep(0.005)
    return proc


def _interrupt(proc: subprocess.Popen, sig: int) -> tuple[int, str, float]:
    """Send `sig`; (exit code, stderr, seconds until the process ended)."""
    assert proc.poll() is None, "the bake ended before it could be interrupted"
    t0 = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, err, time.monotonic() - t0


#: A signal must end the run within this many seconds, at any moment (issue 14/15).
SIGNAL_DEADLINE_S = 1.0
#: Seconds after the process started: in Python's start-up and imports (trimesh, scipy:
#: 1.05-1.4 s was where signals used to be swallowed), and, cold, in the kernel compiles.
DELAYS = (0.0, 0.3, 0.7, 1.1, 1.3, 2.0, 4.0)


@pytest.mark.parametrize("cache", ["cold", "warm"])
def test_signal_at_any_moment(meshes, earlier, tmp_path, cache):
    """A 2048 px, 16-sample bake (tens of seconds), SIGTERM and SIGINT in turn at swept
    moments: with an empty kernel cache (imports, then numba compiling) and with a warm
    one. Each ends within SIGNAL_DEADLINE_S with 128 + signum and one line, and leaves
    the earlier maps as they were."""
    low, high = meshes
    out, before = earlier
    cmd = [BAKECLI, "bake", str(low), str(high), "-o", str(out), "--size", "2048",
           "--samples", "16"]
    seen = []
    for n, delay in enumerate(DELAYS):
        sig = (signal.SIGTERM, signal.SIGINT)[n % 2]
        env = dict(os.environ)
        if cache == "cold":
            env["BAKECLI_CACHE_DIR"] = str(tmp_path / f"cache{n}")
        t0 = time.monotonic()
        proc = _start(cmd, sig, env)
        time.sleep(max(0.0, delay - (time.monotonic() - t0)))
        code, err, seconds = _interrupt(proc, sig)
        seen.append((delay, signal.Signals(sig).name, round(seconds, 3)))
        assert code == 128 + sig, (delay, err)
        assert seconds < SIGNAL_DEADLINE_S, seen
        assert err.splitlines() == [f"bakecli: interrupted ({signal.Signals(sig).name}); "
                                    "no partial files left"], (delay, err)
        assert_untouched(out, before)
    sys.stderr.write(f"{cache}: (delay s, signal, seconds to exit) {seen}\n")  # with -s


#: bakecli's main() holding still for a minute just after the maps were renamed into
#: place (the renames are the last thing a bake does to the output folder).
_AFTER_COMMIT = """
import contextlib, sys, time
import bakecli.atomic as atomic
real = atomic.atomic_batch
@contextlib.contextmanager
def then_wait():
    with real():
        yield
    time.sleep(60)
atomic.atomic_batch = then_wait
from bakecli.cli.main import main
sys.argv[0] = "bakecli"
main()
"""


def test_sigterm_after_the_final_renames(meshes, earlier):
    """The new maps are in place: SIGTERM still ends the run with 143 and one line that
    says the files were written (not a silent exit), and the maps are the new ones."""
    low, high = meshes
    out, before = earlier
    proc = _start([sys.executable, "-c", _AFTER_COMMIT, "bake", str(low), str(high), "-o",
                   str(out), "--size", "32", "--samples", "1"], signal.SIGTERM)
    deadline = time.monotonic() + 120
    while snapshot(out) == before or temp_files(out):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(0.1)
    code, err, seconds = _interrupt(proc, signal.SIGTERM)
    assert code == 143, err
    assert seconds < SIGNAL_DEADLINE_S
    assert err.splitlines() == ["bakecli: interrupted (SIGTERM) after writing 3 files; no "
                                "partial files left"]
    after = snapshot(out)
    assert sorted(after) == MAPS and temp_files(out) == []
    assert all(after[name] != before[name] for name in MAPS)  # 32 px maps, not 16 px


def _descendants(pid: int) -> list[int]:
    """Process ids of every descendant of `pid` (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def test_sigterm_stops_the_running_jobs_of_batch(meshes, tmp_path):
    """`batch -j 2` with two long jobs, SIGTERM once both run: the job processes are
    stopped, not waited for; exit 143 within the deadline plus the jobs' stop time, one
    line, the earlier maps of both jobs untouched, no temp file, no process left."""
    import bakecli.batch

    low, high = meshes
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert run_bake(low, high, "-o", out, *SMALL).returncode == 0
    before = [snapshot(out) for out in outs]
    manifest = tmp_path / "m.toml"
    manifest.write_text("[defaults]\nsize = 2048\nsamples = 16\n" + "".join(
        f'[[job]]\nname = "{out.name}"\nlow = "{low}"\nhigh = "{high}"\nout = "{out}"\n'
        for out in outs))
    proc = _start([BAKECLI, "batch", str(manifest), "-j", "2"], signal.SIGTERM)
    deadline = time.monotonic() + 60
    while len([p for p in _descendants(proc.pid) if _handler_installed(p, signal.SIGTERM)
               ]) < 2:  # both job processes inside their bake
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the jobs never started"
        time.sleep(0.05)
    time.sleep(1.0)
    family = _descendants(proc.pid)
    code, err, seconds = _interrupt(proc, signal.SIGTERM)
    assert code == 143, err
    assert seconds < SIGNAL_DEADLINE_S + bakecli.batch.WORKER_STOP_S
    assert err.splitlines() == ["bakecli: interrupted (SIGTERM); no partial files left"]
    deadline = time.monotonic() + 5  # multiprocessing's helpers exit on their own
    while [p for p in family if Path(f"/proc/{p}").exists()]:
        assert time.monotonic() < deadline, "processes left running"
        time.sleep(0.05)
    for out, earlier_maps in zip(outs, before, strict=True):
        assert_untouched(out, earlier_maps)


#: bakecli's main() with the second map's flush slowed down to a minute: the signal lands
#: while one map is complete in its temp file (waiting for the batch to commit) and the
#: next is on disk, unflushed.
_SLOW_WRITES = """
import sys, time
import bakecli.atomic as atomic
real, calls = atomic._fsync, []
def slow(path):
    calls.append(path)
    if len(calls) == 2:
        time.sleep(60)
    real(path)
atomic._fsync = slow
from bakecli.cli.main import main
sys.argv[0] = "bakecli"
main()
"""


def test_sigterm_while_writing_removes_temp_files(meshes, earlier):
    low, high = meshes
    out, before = earlier
    proc = _start([sys.executable, "-c", _SLOW_WRITES, "bake", str(low), str(high), "-o",
                   str(out), "--size", "64", "--samples", "1", "--threads", "1"],
                  signal.SIGTERM)
    deadline = time.monotonic() + 60
    while len(temp_files(out)) < 2:  # map 1 complete, map 2 written, flush pending
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    code, err, seconds = _interrupt(proc, signal.SIGTERM)
    assert code == 143, err
    assert seconds < 3.0
    assert err.splitlines() == ["bakecli: interrupted (SIGTERM); no partial files left"]
    assert_untouched(out, before)


# ---------------------------------------------------------------------- memory guard


def test_memory_guard_fails_up_front(monkeypatch):
    """With 1 GiB available an 8192 px bake of three maps (float32 buffers alone: 8192^2 x
    28 bytes = 1.75 GiB) is refused before any file is read: the meshes do not exist."""
    import bakecli
    import bakecli.inputs as inputs
    from bakecli.errors import BakeFailed

    monkeypatch.setattr(inputs, "available_memory", lambda: 1 << 30)
    with pytest.raises(BakeFailed) as info:
        bakecli.bake("no_such_low.obj", "no_such_high.obj",
                     bakecli.BakeSettings(size=(8192, 8192)), out_dir="no_such_folder")
    msg = str(info.value)
    need = float(re.search(r"needs about ([0-9.]+) GiB", msg).group(1))
    assert need >= 8192**2 * 28 / 2**30
    assert "8192x8192" in msg and "this machine has 1.0 GiB available" in msg
    assert not Path("no_such_folder").exists()


def test_memory_guard_through_the_cli(meshes, tmp_path, monkeypatch, capsys):
    import bakecli.inputs as inputs

    low, high = meshes
    monkeypatch.setattr(inputs, "available_memory", lambda: 1 << 30)
    proc = run_main(capsys, low, high, "-o", tmp_path / "out", "--size", "16384",
                    "--maps", "height")
    line = assert_clean_failure(proc, 1, "16384x16384 bake of height needs about",
                                "this machine has 1.0 GiB available", out=tmp_path / "out")
    need = float(re.search(r"needs about ([0-9.]+) GiB", line).group(1))
    assert need >= 16384**2 * 4 / 2**30  # the height buffer alone is 1 GiB


def test_memory_guard_passes_what_fits(meshes, tmp_path, monkeypatch):
    import bakecli
    import bakecli.inputs as inputs

    low, high = meshes
    monkeypatch.setattr(inputs, "available_memory", lambda: 1 << 30)
    result = bakecli.bake(low, high, bakecli.BakeSettings(size=(16, 16), samples=1))
    assert result.hit.all()


def test_available_memory_is_plausible():
    from bakecli.system import available_memory

    avail = available_memory()
    assert avail is None or 0 < avail <= os.sysconf("SC_PHYS_PAGES") * os.sysconf(
        "SC_PAGE_SIZE")


def test_atomic_batches_of_two_threads_stay_apart(tmp_path):
    """Two bakes in threads of one process (a Dask worker runs several) each commit their
    own files: a write in one thread never joins the batch another thread has open (it
    did, with one global list of batches: a bake returned ok with its maps never renamed,
    and deleted when the other bake failed); a writer thread joins its caller's batch only
    through `in_this_batch`."""
    import contextlib
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from bakecli.atomic import atomic_batch, atomic_path, in_this_batch

    def put(name: str) -> None:
        with atomic_path(tmp_path / name) as tmp:
            Path(tmp).write_text(name)

    opened, release = threading.Event(), threading.Event()

    def long_batch() -> None:
        with contextlib.suppress(RuntimeError), atomic_batch():
            put("a.txt")
            opened.set()
            release.wait(30)
            raise RuntimeError("bake a failed")  # its temp file goes, nothing renamed

    a = threading.Thread(target=long_batch)
    a.start()
    opened.wait(30)
    put("b.txt")  # no batch in this thread: committed at once
    assert (tmp_path / "b.txt").read_text() == "b.txt"
    with atomic_batch():
        with ThreadPoolExecutor(2) as pool:
            pool.submit(in_this_batch(put), "c.txt").result()
        assert not (tmp_path / "c.txt").exists()  # waits for this batch's end
    assert (tmp_path / "c.txt").read_text() == "c.txt"
    release.set()
    a.join(30)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.txt", "c.txt"]


def test_json_gets_its_document_when_a_signal_ends_the_run(meshes, earlier):
    """`--json` promises one document on stdout on every exit: a SIGTERM during the bake
    prints {"ok": false, "error": <the stderr line>, "exit_code": 143} (before: nothing)."""
    import json

    low, high = meshes
    out, before = earlier
    proc = _start([BAKECLI, "bake", str(low), str(high), "-o", str(out), "--size", "2048",
                   "--samples", "16", "--json"], signal.SIGTERM)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=10)
    assert proc.returncode == 143, err
    doc = json.loads(stdout)
    assert doc == {"ok": False, "exit_code": 143,
                   "error": "interrupted (SIGTERM); no partial files left"}
    assert err.splitlines() == ["bakecli: interrupted (SIGTERM); no partial files left"]
    assert_untouched(out, before)


def test_a_commit_past_its_deadline_renames_nothing(tmp_path):
    """`commit_deadline` (batch --job-timeout, for a Dask task that cannot be stopped once
    it runs): a map set finished after the deadline fails and leaves the earlier files
    and no temp file; within the deadline it commits as usual."""
    from bakecli.atomic import atomic_batch, atomic_path, commit_deadline
    from bakecli.errors import BakeFailed

    def put(name: str, text: str) -> None:
        with atomic_path(tmp_path / name) as tmp:
            Path(tmp).write_text(text)

    put("a.txt", "earlier")
    with pytest.raises(BakeFailed, match="took too long"):
        with commit_deadline(0.0, "took too long"), atomic_batch():
            put("a.txt", "late")
            put("b.txt", "late")
            time.sleep(0.01)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    assert (tmp_path / "a.txt").read_text() == "earlier"
    with commit_deadline(60.0, "took too long"), atomic_batch():
        put("a.txt", "new")
    assert (tmp_path / "a.txt").read_text() == "new"


def test_a_signal_leaves_no_output_folder_it_created(meshes, tmp_path):
    """SIGTERM once a 2048 px bake into a new folder (new/sub) has opened its streamed
    maps there: the run ends with its line, and neither folder is left (before: both,
    empty, as the immediate exit skipped their removal)."""
    low, high = meshes
    out = tmp_path / "new" / "sub"
    proc = _start([BAKECLI, "bake", str(low), str(high), "-o", str(out), "--size", "2048",
                   "--samples", "16"], signal.SIGTERM)
    deadline = time.monotonic() + 120
    while not (out.exists() and any(out.iterdir())):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the bake never opened its maps"
        time.sleep(0.01)
    code, err, seconds = _interrupt(proc, signal.SIGTERM)
    assert code == 143 and seconds < SIGNAL_DEADLINE_S, (code, err, seconds)
    assert err.splitlines() == ["bakecli: interrupted (SIGTERM); no partial files left"]
    assert not (tmp_path / "new").exists()


#: bakecli's console entry point, in a child whose teardown (`window`: "atexit" or
#: "finalization") holds still for 30 s after writing `marker`, after the command ran.
#: "finalization" is a module global's __del__: it runs as the interpreter tears down
#: __main__, after CPython has put back the default signal actions.
_SLOW_EXIT = """
import atexit, sys, time
marker, window = sys.argv[1], sys.argv[2]
del sys.argv[1:3]
def hold():
    open(marker, "w").close()
    time.sleep(30)
class Held:
    def __del__(self):
        hold()
if window == "atexit":
    atexit.register(hold)
else:
    held = Held()
from bakecli.cli.main import main
sys.argv[0] = "bakecli"
main()
"""


@pytest.mark.parametrize("window", ["atexit", "finalization"])
def test_sigint_after_the_command_returned(meshes, earlier, tmp_path, window):
    """The maps are in place and the command has returned: a SIGINT while the process
    ends still gets exit 130 and its line, or finds the process already gone (exit 0),
    never a death by the signal with no line (before: the interpreter's finalization
    had put SIGINT's default action back, and the process died of it, -2)."""
    low, high = meshes
    out, before = earlier
    marker = tmp_path / f"{window}.marker"
    proc = subprocess.Popen([sys.executable, "-c", _SLOW_EXIT, str(marker), window, "bake",
                             str(low), str(high), "-o", str(out), "--size", "32",
                             "--samples", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not marker.exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    if marker.exists():
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    lines = err.splitlines()
    assert all(line.startswith("bakecli: ") for line in lines), err
    assert proc.returncode in (0, 130), (proc.returncode, err)
    if marker.exists():
        assert proc.returncode == 130, err
        assert lines[-1] == ("bakecli: interrupted (SIGINT) after writing 3 files; no "
                             "partial files left")
    assert window == "atexit" or not marker.exists(), "the interpreter's teardown ran"
    after = snapshot(out)
    assert sorted(after) == MAPS and temp_files(out) == []
    assert all(after[name] != before[name] for name in MAPS)
