"""__main__.py: the console command's entry point (``bakecli``, ``python -m bakecli``).

Its first act is to answer SIGINT and SIGTERM: until the CLI installs its own handling
(`interrupts.call_interruptibly`, in `cli.main.main`), a signal ends the process at once
with the line and the 128 + its number that a signal at any later moment gives
(`interrupts.interrupted_message`). Nothing has been written by then, so there is
nothing to clean up, where before a SIGINT
during the CLI's imports (about 0.1 s, longer on a loaded machine) printed a
KeyboardInterrupt traceback and died of the signal. Only the interpreter's own start-up
(``site``) comes before this module runs.
"""

from __future__ import annotations

import os
import signal
import sys

from .interrupts import interrupted_message


def _exit_at_once(signum: int, _frame) -> None:
    try:
        sys.stderr.write(interrupted_message(signal.Signals(signum).name) + "\n")
        sys.stderr.flush()
    finally:
        os._exit(128 + signum)


def main() -> None:
    """Answer signals, then run the CLI (`cli.main.main`, which takes signals over)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:  # nohup's ignored signals stay
            signal.signal(sig, _exit_at_once)
    from .cli.main import main as cli_main

    cli_main()


if __name__ == "__main__":
    main()
