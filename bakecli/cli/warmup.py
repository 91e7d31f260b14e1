"""warmup.py: `bakecli warmup`, compile every kernel into the kernel cache (bakecli.warmup)."""

from __future__ import annotations

import click

from .options import echo_json, json_option


@click.command("warmup")
@click.option("--threads", type=click.IntRange(min=1), default=None, metavar="N",
              help="Worker threads for the warm-up bakes (default all cores).")
@json_option
def command(threads, as_json) -> None:
    """Compile every kernel once, for CI images and Dockerfiles.

    Bakes a small synthetic pair through every compiled path (the fused tile pass, the
    staged path, PNG and EXR output, convert both ways) so that later bakes load their
    kernels from the cache instead of compiling them. Prints the cache folder (stdout)
    and how many kernels were compiled or found cached (stderr). The cache folder is
    $BAKECLI_CACHE_DIR, else $NUMBA_CACHE_DIR, else ~/.cache/bakecli, with one
    numba-<key> folder per content of bakecli's sources and numba version.

    \b
    Example (Dockerfile):
      RUN bakecli warmup
    """
    from ..warmup import warm_up

    report = warm_up(threads)
    if as_json:
        echo_json({"ok": True, **report.as_dict()})
        return
    click.echo(report.cache_dir)
    click.echo(f"bakecli: {report.kernels} kernels ready in {report.seconds:.1f} s: "
               f"{report.compiled} compiled now, {report.loaded} loaded from the cache",
               err=True)
