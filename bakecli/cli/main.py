"""main.py: the `bakecli` command group, logging, and the single error boundary.

Exit codes: 0 ok; 1 the bake failed its own checks (e.g. too many rays missed, `check`
found a difference over its limits); 2 usage or input error (bad option, unreadable or
invalid file). Errors are one line on stderr; a traceback only with -vv.
Subcommands are imported when they run, so `bakecli --help` does not load numpy.
"""

from __future__ import annotations

import importlib
import logging
import sys

import click

from .._version import __version__
from ..logs import configure_logging

#: The -v count (less the -q count) from which a failure shows its traceback: -vv, also
#: spelled -v -v, --verbose --verbose or -vvv.
TRACEBACK_VERBOSITY = 2
#: The verbosity the group parsed for the running command (click's counts, set by `cli`);
#: the error boundary in `_run` reads it after click has unwound.
_verbosity = 0

#: subcommand -> (module, one-line help). Modules are imported only when needed.
COMMANDS = {
    "bake": ("bakecli.cli.bake", "Bake maps of high-poly meshes onto a low-poly's UVs."),
    "convert": ("bakecli.cli.convert", "Convert a normal map between object and tangent space."),
    "height2normal": ("bakecli.cli.height2normal", "Make a normal map from a height map."),
    "preview": ("bakecli.cli.preview", "Render a preview of a bake applied to the low-poly."),
    "displace": ("bakecli.cli.displace", "Tessellate a low-poly and displace it by a height map."),
    "check": ("bakecli.cli.check", "Compare a baked map with a reference map (CI checks)."),
    "info": ("bakecli.cli.info", "Show a map's size, format, value ranges and bake settings."),
    "batch": ("bakecli.cli.batch", "Run the bake jobs of a TOML manifest, in parallel."),
    "warmup": ("bakecli.cli.warmup", "Compile every kernel into the kernel cache (CI images)."),
}


class LazyGroup(click.Group):
    """A group whose subcommands are imported on first use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (mod, _) in COMMANDS.items() if _module_exists(mod)]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS or not _module_exists(COMMANDS[name][0]):
            return None
        module = importlib.import_module(COMMANDS[name][0])
        return module.command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _module_exists(module: str) -> bool:
    from importlib.util import find_spec

    return find_spec(module) is not None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="bakecli")
@click.option("-v", "--verbose", count=True, help="More messages on stderr (-vv: debug, "
              "tracebacks).")
@click.option("-q", "--quiet", count=True, help="Fewer messages on stderr (-q: errors only).")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: int) -> None:
    """bakecli: bake normal and height maps from high-poly meshes onto a low-poly.

    Maps are MikkTSpace tangent-space or object-space normal maps and height maps, as EXR
    (raw values) or PNG (linear, rgb = n * 0.5 + 0.5). Exit codes: 0 ok, 1 the bake failed
    its checks, 2 usage or input error.

    \b
    Example:
      bakecli bake crate_low.obj crate_high.ply -o out --size 2048 --samples 4
    """
    global _verbosity
    if ctx.invoked_subcommand != "batch":
        _collector_off(ctx)
    verbosity = _verbosity = verbose - quiet
    ctx.ensure_object(dict)
    ctx.obj["verbosity"] = verbosity
    level = max(logging.DEBUG, logging.WARNING - 10 * verbosity)
    if verbosity < 0:
        level = logging.ERROR
    configure_logging(level)


def _collector_off(ctx: click.Context) -> None:
    """Turn Python's cyclic garbage collector off while the command of `ctx` runs; as it
    was again when the context closes (a program or test calling the CLI in-process
    keeps its own setting).

    Each of its passes walks the objects it tracks, and a command's imports, kernel
    loads and compiles (numpy, numba) create them by the hundred thousand: in the 256
    crate bake its passes took 49 ms of a 0.8 s warm process and 1.24 s of a cold one,
    numba compiling (measured with gc.callbacks). One command's garbage is freed by
    reference counting (the maps, the meshes); the few cycles it leaves wait for the
    collector's passes once it is on again, or for the process's exit. Not for `batch`,
    which runs many bakes in one process."""
    import gc

    if gc.isenabled():
        gc.disable()
        ctx.call_on_close(gc.enable)


def _fail(args: list[str], message: str, code: int, kind: str = "error: ") -> int:
    """A failed run: ``bakecli: <kind><message>`` on stderr, and `code` to exit with; with --json
    also one document on stdout, {"ok": false, "error", "exit_code"}, unless the command
    printed its own (docs/pipelines.md promises a document on every exit)."""
    from ..errors import shown
    from . import options

    message = shown(message)  # one line: a file name's newline or bytes escaped
    click.echo(f"bakecli: {kind}{message}", err=True)
    if "--json" in args and not options.json_printed:
        options.echo_json({"ok": False, "error": message, "exit_code": code})
    return code


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the CLI and turn every failure into one line + exit code.

    Every failure is one line on stderr, ``bakecli: error: [PATH: ]problem``, and an exit
    code: 2 for a usage or input error (click's usage errors included: their usual
    three-line "Usage: ... Try ... Error: ..." block is folded into one line), 1 for a bake
    that failed its checks or any other failure, 128 + N for signal N (130 SIGINT, 143
    SIGTERM) after the temp files of unfinished writes are removed. Tracebacks only at -vv.

    The command runs in a worker thread while the main thread waits for signals, so
    SIGINT / SIGTERM end the run within a fraction of a second even during imports or
    kernel compilation (interrupts.py), and, as the console command (`argv` None), up to
    the moment the process ends (`interrupts.exit_now`); called with `argv` (tests, a
    program) it raises SystemExit as before.
    """
    from .._numba import skip_blas_probe
    from ..interrupts import call_interruptibly, exit_now, on_interrupt_document

    skip_blas_probe()

    args = sys.argv[1:] if argv is None else list(argv)
    if "--json" in args:
        on_interrupt_document(_interrupted_document)
    code = call_interruptibly(_run, args, until_exit=True)
    if argv is None:  # the console command: a signal up to the very end gets 128 + N
        exit_now(code)
    sys.exit(code)


def _interrupted_document(message: str, code: int) -> str | None:
    """The --json document of a run a signal ended, unless the command printed its own."""
    import json

    from . import options

    if options.json_printed:
        return None
    return json.dumps({"ok": False, "error": message, "exit_code": code}, sort_keys=True,
                      indent=2)


def _run(args: list[str]) -> int:
    """The CLI on `args` behind the error boundary of `main`; the exit code."""
    from ..errors import EXIT_BAKE_FAILED, EXIT_INPUT_ERROR, BakeError, one_line

    global _verbosity
    _verbosity = 0
    try:
        cli.main(args=args, prog_name="bakecli", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.NoArgsIsHelpError as exc:  # `bakecli` alone: the help
        exc.show()
        return exc.exit_code
    except click.ClickException as exc:
        hint = ""
        if isinstance(exc, click.UsageError) and exc.ctx is not None:
            hint = f" (see '{exc.ctx.command_path} --help')"
        return _fail(args, f"{one_line(exc.format_message())}{hint}", exc.exit_code)
    except click.Abort:  # click's wrapper of an EOF at a prompt
        click.echo("bakecli: aborted", err=True)
        return 130
    except BakeError as exc:
        return _fail(args, one_line(str(exc)), exc.exit_code)
    except MemoryError:
        return _fail(args, "out of memory; try a smaller --size", EXIT_BAKE_FAILED)
    except OSError as exc:
        if _verbosity >= TRACEBACK_VERBOSITY:
            raise
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        return _fail(args, f"{where}{one_line(exc.strerror or str(exc))}",
                     EXIT_INPUT_ERROR if isinstance(exc, (FileNotFoundError, PermissionError,
                                                          IsADirectoryError))
                     else EXIT_BAKE_FAILED)
    except Exception as exc:  # a bug: one line unless -vv
        if _verbosity >= TRACEBACK_VERBOSITY:
            raise
        return _fail(args, f"{type(exc).__name__}: {one_line(str(exc))} (run with -vv for "
                     "the traceback)", EXIT_BAKE_FAILED, "internal error: ")
    return 0


if __name__ == "__main__":
    main()
