"""batch.py: the bake jobs of a TOML manifest, run in worker processes or on Dask.

Manifest
--------
::

    [defaults]                 # any bake option, by its long name (- or _)
    size = 1024
    maps = ["normal-tangent", "height"]
    format = "png"

    [[job]]
    name = "crate"             # optional; default: the low-poly's file stem
    low = "crate_low.obj"
    high = "crate_high.ply"    # a path or a list of paths
    out = "out"                # output folder
    samples = 9                # settings here override [defaults]

Relative paths (low, high, out, cage) resolve against the manifest's folder. Every job is
validated before any runs: a bad manifest (syntax, unknown key, invalid setting, missing
low/high/out, two jobs writing the same files) is an `InputError` (exit 2). A job that fails
when it runs (a missing mesh, too many misses) is reported with its message while the
others complete.

Execution: each job is one full `bakecli.bake`, whose writes are atomic, so an
interrupted or failed job never leaves a partial map. Locally the jobs run in a pool of
processes started with 'forkserver' (or 'spawn'): forking a process that already runs
Embree or numba threads is unsafe. With a Dask scheduler address the jobs are submitted
to that cluster; its workers need bakecli installed and the same paths visible.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import BakeError, InputError
from .samefile import file_key
from .settings import BakeSettings, read_toml, resolve_target
from .system import available_cores

log = logging.getLogger("bakecli")

#: Manifest keys naming bake settings: the BakeSettings fields, which are the bake's
#: option long names with - as _ (`groups` and `extra` are set through the keys below).
SETTING_KEYS = tuple(f.name for f in dataclasses.fields(BakeSettings)
                     if f.name not in ("groups", "extra"))
#: Keys with a meaning of their own, as the bake's options: `target` (engine preset),
#: `no_groups`.
SPECIAL_KEYS = ("target", "no_groups")
JOB_KEYS = ("name", "low", "high", "out")
#: Seconds a job process gets to remove its temp files after a SIGTERM, before SIGKILL.
WORKER_STOP_S = 0.6
#: Seconds to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = 20
#: Seconds a Dask batch waits while the cluster has no worker before it fails the
#: unfinished jobs (a cluster whose workers all died would otherwise be waited on for
#: ever, silently); `bakecli batch --no-worker-timeout`.
DASK_NO_WORKER_TIMEOUT = 60.0
#: Seconds between two looks at the cluster (workers present, tasks running too long).
DASK_POLL = 1.0


@dataclass(frozen=True)
class Job:
    """One bake of a manifest: absolute paths and validated settings (picklable)."""

    name: str
    low: str
    high: tuple[str, ...]
    out: str
    settings: BakeSettings = field(default_factory=BakeSettings)


def load_manifest(path: str | os.PathLike) -> list[Job]:
    """Parse and validate a manifest file into jobs. Raises `InputError` naming it."""
    p = Path(path)
    data = read_toml(p, "manifest")
    return parse_manifest(data, p.resolve().parent, str(p))


def parse_manifest(data: dict[str, Any], base: Path, where: str = "manifest") -> list[Job]:
    """Jobs from a parsed manifest; relative paths resolve against `base`."""
    unknown = set(data) - {"defaults", "job"}
    if unknown:
        tables = sorted(k for k in unknown if isinstance(data[k], (dict, list)))
        values = sorted(k for k in unknown if k not in tables)
        words = ([f"unknown setting(s) {', '.join(values)} above the tables"] if values
                 else []) + ([f"unknown table(s) {', '.join(tables)}"] if tables else [])
        raise InputError(f"{'; '.join(words)}; a manifest has [defaults] and [[job]] "
                         "entries, and settings go in them", where)
    defaults = data.get("defaults", {})
    entries = data.get("job", [])
    if not isinstance(defaults, dict):
        raise InputError("[defaults] must be a table", where)
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise InputError("jobs must be [[job]] tables", where)
    if not entries:
        raise InputError("no [[job]] in the manifest", where)
    for key in defaults:
        if _norm(key) in JOB_KEYS:
            raise InputError(f"[defaults]: {key!r} belongs in each [[job]]", where)
    jobs: list[Job] = []
    seen_names: dict[str, int] = {}
    seen_outputs: dict[tuple[str, str], str] = {}
    for i, entry in enumerate(entries, 1):
        label = f"job {i}" + (f" ({entry['name']!r})" if "name" in entry else "")
        job = _job(defaults, entry, base, where, label)
        if job.name in seen_names:
            raise InputError(f"{label}: name {job.name!r} is also job {seen_names[job.name]}'s; "
                             "give each job its own name", where)
        seen_names[job.name] = i
        key = (file_key(job.out), Path(job.low).stem)  # sub/../out and symlinks too
        if key in seen_outputs:
            raise InputError(f"{label}: would write the same files as {seen_outputs[key]} "
                             f"({job.out}/{key[1]}_*)", where)
        seen_outputs[key] = label
        jobs.append(job)
    _refuse_outputs_over_inputs(jobs, where)
    return jobs


def _refuse_outputs_over_inputs(jobs: list[Job], where: str) -> None:
    """No job may write a file that is any job's input (one job's <low>_unwrapped.obj
    overwrote another's high-poly): files compared by inode or resolved path."""
    from .outnames import planned_outputs

    inputs: dict[tuple, tuple[int, str]] = {}
    for i, job in enumerate(jobs, 1):
        for src in (job.low, *job.high, job.settings.cage):
            if src:
                inputs.setdefault(file_key(src), (i, src))
    for i, job in enumerate(jobs, 1):
        for out in planned_outputs(job.low, Path(job.out), job.settings):
            hit = inputs.get(file_key(out))
            if hit is not None:
                raise InputError(f"job {i} ({job.name!r}) would overwrite {out}, an input of "
                                 f"job {hit[0]} ({hit[1]})", where)


def _norm(key: str) -> str:
    return key.strip().replace("-", "_")


def _normed(table: dict, where: str, label: str) -> dict:
    """`table`'s keys normalised (`_norm`); one setting spelt twice (``bit-depth`` and
    ``bit_depth``) is an `InputError`, not one of them silently ignored."""
    out: dict[str, Any] = {}
    spelt: dict[str, str] = {}
    for key, value in table.items():
        norm = _norm(key)
        if norm in spelt:
            raise InputError(f"{label}: setting {key!r} is also given as {spelt[norm]!r}; "
                             "give it once", where)
        spelt[norm] = key
        out[norm] = value
    return out


def _job(defaults: dict, entry: dict, base: Path, where: str, label: str) -> Job:
    merged = _normed(defaults, where, "[defaults]")
    merged.update(_normed(entry, where, label))
    for key in ("low", "high", "out"):
        if key not in merged:
            raise InputError(f"{label}: missing {key!r}", where)
    unknown = set(merged) - set(SETTING_KEYS) - set(SPECIAL_KEYS) - set(JOB_KEYS)
    if unknown:
        raise InputError(f"{label}: unknown setting(s) {', '.join(sorted(unknown))}", where)

    def path_of(value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise InputError(f"{label}: {key!r} must be a path string", where)
        p = Path(value).expanduser()
        return str(p if p.is_absolute() else base / p)

    high = merged["high"]
    highs = high if isinstance(high, list) else [high]
    if not highs:
        raise InputError(f"{label}: 'high' lists no mesh", where)
    fields = {k: v for k, v in merged.items() if k in SETTING_KEYS}
    if "cage" in fields and fields["cage"] is not None:
        fields["cage"] = path_of(fields["cage"], "cage")
    if merged.get("no_groups"):
        fields["groups"] = False
    if isinstance(fields.get("size"), list):
        fields["size"] = tuple(fields["size"])
    try:
        y_down, bitangent, basis = resolve_target(
            merged.get("target"), fields.get("y_down"), fields.get("bitangent"),
            fields.get("tangent_basis"))
        fields.update({k: v for k, v in (("y_down", y_down), ("bitangent", bitangent),
                                         ("tangent_basis", basis)) if v is not None})
        settings = BakeSettings(**fields)
    except InputError as exc:
        raise InputError(f"{label}: {exc}", where) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label}: invalid setting ({exc})", where) from None
    low = path_of(merged["low"], "low")
    name = merged.get("name", Path(low).stem)
    if not isinstance(name, str) or not name:
        raise InputError(f"{label}: 'name' must be a non-empty string", where)
    return Job(name, low, tuple(path_of(h, "high") for h in highs),
               path_of(merged["out"], "out"), settings)


def run_job(job: Job, timeout: float | None = None) -> dict[str, Any]:
    """Bake one job; never raises for a failed bake. Returns a JSON-able report: name, ok,
    files, seconds and stats, or error (the one-line message) and exit_code.

    `timeout` (seconds from now, --job-timeout): a bake still running then commits
    nothing (`atomic.commit_deadline`): a Dask task cannot be stopped once a worker
    runs it, so without this the maps of a job reported as timed out would still land."""
    from .atomic import commit_deadline
    from .pipeline import bake

    t0 = time.perf_counter()
    report: dict[str, Any] = {"name": job.name, "low": job.low, "high": list(job.high),
                              "out": job.out}
    try:
        with commit_deadline(timeout, f"took longer than --job-timeout {timeout:g} s"
                             if timeout else ""):
            result = bake(job.low, list(job.high), job.settings, out_dir=job.out,
                          keep_maps=False)
    except BakeError as exc:
        report.update(ok=False, error=str(exc), exit_code=exc.exit_code)
    except Exception as exc:  # a bug or an OS failure: this job fails, the others go on
        report.update(ok=False, error=f"{type(exc).__name__}: {exc}", exit_code=1)
    else:
        report.update(ok=True, files=list(result.files), stats=result.stats)
    report["seconds"] = round(time.perf_counter() - t0, 4)
    return report


def _run_job_in_worker(job: Job) -> dict[str, Any]:
    """`run_job` in a pool process: a SIGTERM / SIGINT (from `run_local`'s stop, or a
    Ctrl-C to the process group) ends it within a fraction of a second, its temp files
    removed, silently (the parent reports the interruption)."""
    from .interrupts import call_interruptibly

    return call_interruptibly(run_job, job, message=lambda name: None)


def _stop_workers(processes: list[Any]) -> None:
    """SIGTERM to the pool's processes; after `WORKER_STOP_S` a SIGKILL to any left."""
    for proc in processes:
        proc.terminate()
    deadline = time.monotonic() + WORKER_STOP_S
    for proc in processes:
        proc.join(max(0.0, deadline - time.monotonic()))
    for proc in processes:
        if proc.is_alive():
            proc.kill()


def _failed(job: Job, message: str) -> dict[str, Any]:
    return {"name": job.name, "low": job.low, "high": list(job.high), "out": job.out,
            "ok": False, "error": message, "exit_code": 1, "seconds": 0.0}


def _init_worker(level: int) -> None:
    """Worker processes log like the CLI: 'bakecli: message' on stderr."""
    from .logs import configure_logging

    configure_logging(level)


def run_local(jobs: list[Job], workers: int = 1,
              on_done: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run `jobs` in `workers` processes (in this process when 1); reports in job order.

    A job without an explicit `threads` setting gets cpu_count / workers threads, so the
    pool does not oversubscribe the machine (the thread count never changes the maps).
    When a signal ends the run (interrupts.py), the running jobs are stopped with it, not
    waited for: each removes its temp files, and the maps it had not committed are not
    replaced.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    workers = max(1, min(int(workers), len(jobs)))
    per_job = max(1, available_cores() // workers)
    jobs = [j if j.settings.threads else Job(j.name, j.low, j.high, j.out,
                                             j.settings.replace(threads=per_job))
            for j in jobs]
    reports: list[dict[str, Any] | None] = [None] * len(jobs)
    if workers == 1:
        for i, job in enumerate(jobs):
            reports[i] = run_job(job)
            if on_done:
                on_done(reports[i])
        return reports  # type: ignore[return-value]
    from .interrupts import on_interrupt

    _quiet_resource_tracker()
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method),
                             initializer=_init_worker,
                             initargs=(logging.getLogger("bakecli").getEffectiveLevel(),)
                             ) as pool:
        futures = {pool.submit(_run_job_in_worker, job): i for i, job in enumerate(jobs)}
        forget = on_interrupt(lambda: _stop_workers(mp.active_children()))
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                try:
                    reports[i] = fut.result()
                except Exception as exc:  # the worker process died (killed, crashed)
                    reports[i] = _failed(jobs[i], f"worker process died ({exc or type(exc)})")
                if on_done:
                    on_done(reports[i])
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            forget()
    return reports  # type: ignore[return-value]


#: The -W option that silences multiprocessing's resource tracker (see below).
_TRACKER_QUIET = "ignore::UserWarning:multiprocessing.resource_tracker"


def _quiet_resource_tracker() -> None:
    """Keep the pool's semaphore clean-up off stderr. A signal ends the run at once
    (interrupts.py exits without unwinding the pool), so multiprocessing's resource
    tracker process removes the pool's named semaphores itself and warns ("leaked
    semaphore objects") on the stderr it shares with us: a second line after the one
    that says the run was interrupted. The tracker takes its warning filters from the -W
    options it is started with, which multiprocessing copies from sys.warnoptions; it
    starts with the pool, so the option must be there first."""
    import sys

    if _TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_QUIET)


def run_dask(jobs: list[Job], scheduler: Any,
             on_done: Callable[[dict[str, Any]], None] | None = None, *,
             job_timeout: float | None = None,
             no_worker_timeout: float = DASK_NO_WORKER_TIMEOUT) -> list[dict[str, Any]]:
    """Submit `jobs` to the Dask cluster at `scheduler` (an address such as
    tcp://host:8786, or a Cluster object); reports in job order.

    Bounded waiting: every `DASK_POLL` seconds the cluster is asked for its workers and
    running tasks. With no worker for `no_worker_timeout` seconds every unfinished job
    fails ("no Dask worker for N s"); a job running longer than `job_timeout` seconds
    (from when a worker started it) fails and its task is cancelled. A failed job is a
    report with ok false, as for any failed bake (the CLI names it and exits 1).
    """
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("--scheduler needs Dask distributed: pip install 'bakecli[dask]'"
                         ) from None
    import uuid

    try:
        client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT, set_as_default=False)
    except Exception as exc:  # OSError, TimeoutError, ValueError for a bad address
        raise InputError(f"cannot connect to the Dask scheduler ({exc})", str(scheduler)
                         ) from None
    reports: list[dict[str, Any] | None] = [None] * len(jobs)
    tag = uuid.uuid4().hex[:8]
    with client:
        futures = {client.submit(run_job, job, job_timeout, key=f"bakecli-{job.name}-{tag}",
                                 pure=False): i
                   for i, job in enumerate(jobs)}

        def finish(fut, report: dict[str, Any]) -> None:
            reports[futures[fut]] = report
            if on_done:
                on_done(report)

        try:
            _wait_bounded(client, futures, jobs, finish, job_timeout, no_worker_timeout)
        except BaseException:
            client.cancel(list(futures))
            raise
    return reports  # type: ignore[return-value]


def _wait_bounded(client: Any, futures: dict, jobs: list[Job], finish: Callable,
                  job_timeout: float | None, no_worker_timeout: float) -> None:
    """Collect the results of `futures` ({future: job index}) as they finish, calling
    ``finish(future, report)`` for each, within the bounds `run_dask` documents."""
    pending = set(futures)
    started: dict[str, float] = {}
    alone_since: float | None = None
    looked = 0.0
    while pending:
        done = {fut for fut in pending if fut.done()}  # local state: no round trip
        if not done:
            time.sleep(0.1)
        for fut in done:
            pending.discard(fut)
            try:
                report = fut.result()
            except Exception as exc:  # the task failed on the worker (worker lost...)
                report = _failed(jobs[futures[fut]], f"Dask task failed "
                                                     f"({type(exc).__name__}: {exc})")
            finish(fut, report)
        now = time.monotonic()
        if not pending or now - looked < DASK_POLL:
            continue
        looked = now
        alone_since = None if client.nthreads() else (alone_since or now)
        if alone_since is not None and now - alone_since >= no_worker_timeout:
            client.cancel(list(pending))
            for fut in sorted(pending, key=futures.get):
                finish(fut, _failed(jobs[futures[fut]], f"not run: no Dask worker for "
                                                        f"{no_worker_timeout:g} s"))
            return
        if job_timeout is not None:
            running = {key for keys in client.processing().values() for key in keys}
            for fut in list(pending):
                if fut.key in running:
                    started.setdefault(fut.key, now)
                if fut.key in started and now - started[fut.key] > job_timeout:
                    pending.discard(fut)
                    client.cancel([fut])
                    finish(fut, _failed(jobs[futures[fut]], f"took longer than "
                                                            f"--job-timeout {job_timeout:g} s"))
