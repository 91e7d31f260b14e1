"""logs.py: bakecli's messages go to stderr as ``bakecli: message`` (stdout is for data)."""

from __future__ import annotations

import logging
import sys

LOGGER = "bakecli"


class _OneLine(logging.Formatter):
    """``bakecli: message``, one line whatever the message holds: its control
    characters and undecodable bytes escaped (a file name with a newline, `errors.shown`);
    a traceback (``log.exception``, -vv) follows on lines of its own."""

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 - logging's
        from .errors import shown

        return "bakecli: " + shown(record.getMessage())


def configure_logging(level: int) -> None:
    """Send the "bakecli" logger to stderr at `level`, replacing earlier handlers (a CLI
    run, or a batch worker process, configures it once)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine("bakecli: %(message)s"))
    logger = logging.getLogger(LOGGER)
    logger.handlers[:] = [handler]
    logger.setLevel(level)
    logger.propagate = False
