"""Log formats: a terminal's, the journal's and JSON, one event per line in the last two.

Under systemd, stderr goes to the journal line by line, so a traceback printed over
several lines would become several entries. `JournalFormatter` folds every event onto one
line and prefixes it with its syslog priority (`<3>`), which journald reads
(`SyslogLevelPrefix=`, on by default), so `journalctl -p err` finds errors. JSON comes from
python-json-logger and carries, besides time, level, logger and message, the fields a
call passes in `extra` (`robot`, `camera`, `reason`: `LOG_FIELDS`).
"""

from __future__ import annotations

import logging
import os
from typing import Literal

from pythonjsonlogger.json import JsonFormatter

LogFormat = Literal["auto", "text", "journal", "json"]
LOG_FORMATS: tuple[LogFormat, ...] = ("auto", "text", "journal", "json")
LOG_FIELDS = ("robot", "camera", "reason")
"""the structured fields the gateway's key events carry (stops, cameras, refusals)"""

_TEXT = "%(asctime)s %(levelname).1s %(name)s: %(message)s"
_PRIORITY = {
    logging.CRITICAL: 2,
    logging.ERROR: 3,
    logging.WARNING: 4,
    logging.INFO: 6,
    logging.DEBUG: 7,
}


class JournalFormatter(logging.Formatter):
    """`<priority>logger: message`, the traceback folded in: one event, one line (journald
    stamps the time itself)."""

    def __init__(self) -> None:
        super().__init__("%(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        """The record on one line, with its syslog priority prefix."""
        text = super().format(record).replace("\n", " \\n ")
        priority = _PRIORITY.get(record.levelno, 6 if record.levelno < logging.WARNING else 3)
        return f"<{priority}>{text}"


def stderr_is_journal() -> bool:
    """Whether stderr is the journal's stream: systemd names it in `$JOURNAL_STREAM` as
    `device:inode`, and a child whose stderr was redirected inherits the variable, so the
    two are compared (as systemd.exec(5) advises)."""
    try:
        device, inode = (int(v) for v in os.environ.get("JOURNAL_STREAM", "").split(":"))
        st = os.fstat(2)
    except (ValueError, OSError):
        return False
    return (st.st_dev, st.st_ino) == (device, inode)


def formatter(kind: LogFormat) -> logging.Formatter:
    """The formatter for `kind`; `auto` is `journal` where stderr is the journal's, else
    `text`."""
    if kind == "auto":
        kind = "journal" if stderr_is_journal() else "text"
    if kind == "journal":
        return JournalFormatter()
    if kind == "json":
        return JsonFormatter(
            "%(asctime)s %(levelname)s %(name)s %(message)s",
            rename_fields={"levelname": "level", "name": "logger", "asctime": "time"},
            json_ensure_ascii=False,
        )
    return logging.Formatter(_TEXT, datefmt="%H:%M:%S")
