"""interrupts.py: SIGINT and SIGTERM end a run within a fraction of a second, at any moment.

Python runs a signal handler only in the main thread, between bytecodes: a main thread
inside an import, a numba compile (seconds in LLVM) or a library call that swallows
exceptions (``except BaseException`` in an import) would postpone or lose the signal.
So the work runs in a worker thread (`call_interruptibly`) and the main thread only waits,
waking every `POLL_S` (the kernel may deliver the signal to any thread; the main thread's
wait is not always interrupted). On the first signal the main thread:

1. takes `commit_guard`: a commit in progress (the renames of a map set, a few system
   calls) ends first, and no temp file or rename starts after this point;
2. runs the `on_interrupt` callbacks (e.g. batch stops its job processes);
3. runs the `on_interrupt_cleanup` functions: the removal of the temp files of
   unfinished writes (`atomic.remove_temp_files`, registered when atomic loads);
4. prints one line and ends the process with 128 + signum (`os._exit`: the worker thread,
   perhaps in the middle of a compile or a tile, is not waited for).

Maps already renamed into place by this run stay (each set is complete); the message says
how many files were written when there were any.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

#: How often (seconds) the waiting main thread wakes to run pending signal handlers.
POLL_S = 0.05
HANDLED = (signal.SIGINT, signal.SIGTERM)

#: Held around every temp-file creation and rename of `atomic`, and by the main thread
#: from a signal until the process ends.
commit_guard = threading.RLock()
#: Destinations renamed into place by this process (for the interrupt message).
committed: list[str] = []
_callbacks: list[Callable[[], None]] = []
#: Step 3 of a stop, after the callbacks (atomic registers its temp-file removal).
_cleanups: list[Callable[[], None]] = []
#: What a stop prints on stdout after its line (the CLI's --json document), or None.
_documents: list[Callable[[str, int], str | None]] = []


class _Signalled(BaseException):
    """Raised in the main thread by the handler; carries the signal number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def on_interrupt_document(make: Callable[[str, int], str | None]) -> None:
    """When a signal ends the run, also print ``make(line, exit_code)`` (unless None) on
    stdout after the stderr line: `--json` promises one document on every exit."""
    _documents.append(make)


def on_interrupt(callback: Callable[[], None]) -> Callable[[], None]:
    """Run `callback` (in the main thread, `commit_guard` held) when a signal ends the
    run; returns a function that unregisters it."""
    _callbacks.append(callback)
    return lambda: _callbacks.remove(callback) if callback in _callbacks else None


def on_interrupt_cleanup(cleanup: Callable[[], None]) -> None:
    """Run `cleanup` when a signal ends the run, after the `on_interrupt` callbacks (step
    3 of the module docstring), for as long as the process lives."""
    _cleanups.append(cleanup)


def _handler(signum: int, frame: object) -> None:
    """First signal: raise in the main thread's wait; later ones are ignored (the exit
    that the first one started takes milliseconds)."""
    for sig in HANDLED:
        signal.signal(sig, signal.SIG_IGN)
    raise _Signalled(signum)


def call_interruptibly(fn: Callable[..., Any], *args: Any,
                       message: Callable[[str], str | None] | None = None,
                       until_exit: bool = False) -> Any:
    """``fn(*args)`` in a worker thread, with SIGINT / SIGTERM ending the process within
    about `POLL_S` (see the module docstring); its result, or its exception re-raised.

    Signals the parent set to be ignored (``nohup``, a background job of a
    non-interactive shell) stay ignored. Called off the main thread (no handlers can be
    installed there) it simply calls `fn`. `message` turns the signal name into the line
    printed on stderr (default: `interrupted_message`; None prints nothing).
    `until_exit`: keep handling signals this way after `fn` returned, while the process
    shuts down (the CLI: a SIGTERM just after the final renames still gets its line and
    128 + signum, not the default action; the CLI then ends with `exit_now`, before
    the interpreter's finalization puts the default actions back); otherwise the
    earlier handlers are put back.
    """
    if threading.current_thread() is not threading.main_thread():
        return fn(*args)
    outcome: dict[str, Any] = {}

    def work() -> None:
        try:
            outcome["value"] = fn(*args)
        except BaseException as exc:  # handed to the main thread, raised there
            outcome["error"] = exc

    saved = {sig: signal.getsignal(sig) for sig in HANDLED}
    worker = threading.Thread(target=work, name="bakecli-work", daemon=True)
    late = False
    try:
        for sig, old in saved.items():
            if old is not signal.SIG_IGN:
                signal.signal(sig, _handler)
        worker.start()
        while worker.is_alive():
            worker.join(POLL_S)
        if until_exit:  # here, so that a signal while they are swapped is caught below
            for sig, old in saved.items():
                if old is not signal.SIG_IGN:
                    signal.signal(sig, _late_handler)
            late = True
    except (_Signalled, KeyboardInterrupt) as exc:
        signum = exc.signum if isinstance(exc, _Signalled) else signal.SIGINT
        _stop(signum, message or interrupted_message)
    finally:
        for sig, old in saved.items():
            if until_exit and old is not signal.SIG_IGN:
                if not late:
                    signal.signal(sig, _late_handler)
            elif old is not None:
                signal.signal(sig, old)
    if "error" in outcome:
        raise outcome["error"]
    return outcome.get("value")


def exit_now(code: int | None) -> None:
    """End the process with `code` at once, as the console command does after its run:
    the atexit functions run and stdout and stderr are flushed while the signal
    handlers of `call_interruptibly(until_exit=True)` still hold, then `os._exit`.

    The interpreter's own finalization would first put back the default signal actions
    (CPython's signal module does so before it tears the modules down, which takes a
    while with numba, llvmlite and Embree loaded): a SIGINT landing then, after the maps
    were in place, killed the process by the signal, with no line and no exit 130.
    Nothing is left for that finalization to do: every file bakecli writes is complete
    and renamed (atomic.py) before the command returns. A stdout that cannot take the
    rest of the output (a closed pipe) makes a successful run exit 1, with a line."""
    import atexit

    code = 0 if code is None else int(code)
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
    except (OSError, ValueError) as exc:
        if code == 0:
            code = 1
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.write(f"bakecli: error: cannot write to stdout "
                                 f"({getattr(exc, 'strerror', None) or exc})\n")
    with contextlib.suppress(OSError, ValueError):
        sys.stderr.flush()
    os._exit(code)


def _late_handler(signum: int, frame: object) -> None:
    """A signal after the work returned (`until_exit`): the same stop, at once."""
    _stop(signum, interrupted_message)


def interrupted_message(name: str) -> str:
    """The one line for a run ended by signal `name` (e.g. "SIGTERM")."""
    written = len(committed)
    after = f" after writing {written} file{'s' * (written != 1)}" if written else ""
    return f"bakecli: interrupted ({name}){after}; no partial files left"


def _stop(signum: int, message: Callable[[str], str | None]) -> None:
    """Steps 1-4 of the module docstring; never returns."""
    code = 128 + int(signum)
    err, out = sys.stderr, sys.stdout
    try:
        commit_guard.acquire()  # held until the process ends
        _silence_the_worker()
        for callback in list(_callbacks):
            try:
                callback()
            except Exception:  # one failed callback must not keep the process alive
                pass
        for cleanup in list(_cleanups):
            cleanup()
        line = message(signal.Signals(signum).name)
        if line is not None:
            err.write(line + "\n")
            err.flush()
        for make in _documents:
            doc = make((line or "").removeprefix("bakecli: "), code)
            if doc is not None:
                out.write(doc + "\n")
                out.flush()
    finally:
        os._exit(code)


def _silence_the_worker() -> None:
    """From here on the worker thread's messages go nowhere: a job that the stop made
    fail must not report a failure of its own. What it printed before is flushed."""
    import logging

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    logging.disable(logging.CRITICAL)
    sink = open(os.devnull, "w")  # noqa: SIM115 - open until the process ends
    sys.stdout = sys.stderr = sink
