"""logs.py: bakecli's messages go to stderr as ``bakecli: message`` (stdout is for data)."""

from __future__ import annotations

import logging
import sys

LOGGER = "bakecli"


class _OneLine(logging.Formatter):
    """``<prefix>message``, one line whatever the message holds: its control
    characters and undecodable bytes escaped (a file name with a newline, `errors.shown`),
    a library's message of several lines joined (`errors.one_line`); a traceback
    (``log.exception``, -vv) follows on lines of its own."""

    def __init__(self, prefix: str) -> None:
        super().__init__()
        self.prefix = prefix

    def formatMessage(self, record: logging.LogRecord) -> str:  # noqa: N802 - logging's
        from .errors import one_line, shown

        text = record.getMessage()
        return self.prefix + (shown(text) if record.name == LOGGER else one_line(text))


#: Loggers of the libraries bakecli calls, and the prefix their records get after
#: ``bakecli: ``: Python's warnings (numpy's RuntimeWarnings, a library's UserWarning:
#: `logging.captureWarnings`) and trimesh's own messages ("failed to process extension
#: KHR_draco_mesh_compression"), which would otherwise reach stderr unprefixed (Python's
#: last-resort handler, warnings.showwarning).
LIBRARY_LOGGERS = {"py.warnings": "python warning: ", "trimesh": "trimesh: "}


def configure_logging(level: int) -> None:
    """Send the "bakecli" logger to stderr at `level`, replacing earlier handlers (a CLI
    run, or a batch worker process, configures it once). Every line starts with
    ``bakecli: ``: the libraries' loggers (`LIBRARY_LOGGERS`) go through the same
    one-line format, shown from -v on (`level` INFO or lower): what bakecli has to say
    about a file it says itself, in its own words."""
    logger = logging.getLogger(LOGGER)
    logger.handlers[:] = [_handler("bakecli: ")]
    logger.setLevel(level)
    logger.propagate = False
    logging.captureWarnings(True)
    for name, prefix in LIBRARY_LOGGERS.items():
        library = logging.getLogger(name)
        library.handlers[:] = [_handler(f"bakecli: {prefix}")]
        library.setLevel(logging.WARNING if level <= logging.INFO else logging.CRITICAL + 1)
        library.propagate = False


def _handler(prefix: str) -> logging.Handler:
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine(prefix))
    return handler
