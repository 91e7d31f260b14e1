"""batch.py: `bakecli batch MANIFEST.toml [-j N] [--scheduler ADDRESS]` (bakecli.batch)."""

from __future__ import annotations

import click

from .options import echo_json, json_option, say


@click.command("batch")
@click.argument("manifest", type=click.Path())
@click.option("-j", "--jobs", "workers", type=click.IntRange(min=1), default=1,
              show_default=True, metavar="N", help="Bake N jobs at once, each in its own "
              "process (threads are shared out among them).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Submit the jobs to this Dask distributed scheduler (tcp://host:8786) "
              "instead of running them here; needs bakecli[dask].")
@click.option("--job-timeout", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="S", help="With --scheduler: fail a job that runs longer than S "
              "seconds on its worker (default: no limit).")
@click.option("--no-worker-timeout", type=click.FloatRange(min=0, min_open=True),
              default=60.0, show_default=True, metavar="S", help="With --scheduler: fail the "
              "unfinished jobs when the cluster has had no worker for S seconds.")
@json_option
def command(manifest, workers, scheduler, job_timeout, no_worker_timeout,
            as_json) -> None:
    """Run the bake jobs of MANIFEST (TOML: [defaults] and [[job]] entries).

    Each job is a full bake (low, high, out, and any bake setting overriding the
    defaults); relative paths are relative to the manifest. A failed job is reported and
    makes the exit code 1; the other jobs still run. A bad manifest exits 2.

    \b
    Example manifest:
      [defaults]
      size = 1024
      maps = ["normal-tangent", "height"]
      [[job]]
      low = "crate_low.obj"
      high = "crate_high.ply"
      out = "out"
    """
    from ..batch import load_manifest, run_dask, run_local
    from ..errors import BakeFailed

    jobs = load_manifest(manifest)

    def on_done(report: dict) -> None:
        if as_json:
            return
        if report["ok"]:
            say(f"ok     {report['name']}: {len(report['files'])} files, "
                f"{report['seconds']:.2f} s")
            for f in report["files"]:
                say(f"wrote {f}")
        else:
            say(f"FAILED {report['name']}: {report['error']}")

    if scheduler:
        reports = run_dask(jobs, scheduler, on_done, job_timeout=job_timeout,
                           no_worker_timeout=no_worker_timeout)
    else:
        reports = run_local(jobs, workers, on_done)
    failed = [r for r in reports if not r["ok"]]
    if as_json:
        echo_json({"ok": not failed, "jobs": reports, "jobs_failed": len(failed),
                   "jobs_total": len(reports)})
    if failed:
        names = ", ".join(r["name"] for r in failed)
        raise BakeFailed(f"{len(failed)} of {len(reports)} jobs failed: {names}")
