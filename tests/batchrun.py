"""batchrun.py: many ``bakecli`` commands in one child process, each through the real
entry point (`bakecli.cli.main.main`), with file descriptors 1 and 2 redirected per
command, so what a C library (libpng, OpenEXR) writes to stderr is caught with bakecli's
own lines.

Run as ``python tests/batchrun.py CASES.json RESULTS.json``: CASES is a list of argument
lists; RESULTS gets, per case, {"args", "code", "stdout", "stderr", "seconds"}. The
caller sets the limits (RLIMIT_AS in the child, a timeout) and measures the peak RSS.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time


def run_one(args: list[str], out_fd: int, err_fd: int) -> tuple[int, float]:
    """`main(args)` with fds 1 and 2 on `out_fd` and `err_fd`; (exit code, seconds)."""
    from bakecli.cli.main import main

    saved_fds = os.dup(1), os.dup(2)
    saved_handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    start = time.perf_counter()
    try:
        main(list(args))
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    finally:
        seconds = time.perf_counter() - start
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved_fds[0], 1)
        os.dup2(saved_fds[1], 2)
        for fd in saved_fds:
            os.close(fd)
        for sig, handler in saved_handlers.items():
            signal.signal(sig, handler)
    return code, seconds


def main(cases_path: str, results_path: str) -> None:
    with open(cases_path) as fh:
        cases = json.load(fh)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for args in cases:
            out_path, err_path = os.path.join(tmp, "out"), os.path.join(tmp, "err")
            with open(out_path, "wb") as out, open(err_path, "wb") as err:
                code, seconds = run_one(args, out.fileno(), err.fileno())
            with open(out_path, "rb") as out, open(err_path, "rb") as err:
                stdout = out.read().decode("utf-8", "replace")
                stderr = err.read().decode("utf-8", "replace")
            results.append({"args": args, "code": code, "stdout": stdout, "stderr": stderr,
                            "seconds": seconds})
    with open(results_path, "w") as fh:
        json.dump(results, fh)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
