"""Logs for journald: one event per line with its syslog priority, or JSON carrying the
robot, camera and reason as fields (issue 29, item 5)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from nerfoot.logs import JournalFormatter, formatter

pytestmark = pytest.mark.gateway


def _record() -> logging.LogRecord:
    """A stop event with a two-line exception, as the robot channel would log it."""
    logger = logging.getLogger("edge_runtime.robot")
    try:
        raise ValueError("two\nlines")
    except ValueError:
        info = sys.exc_info()
    record = logger.makeRecord(
        logger.name, logging.ERROR, __file__, 1, "robot %s: STOP (%s)", ("r1", "x"), info
    )
    record.robot, record.reason = "r1", "stale_frame"
    return record


def test_journal_lines_carry_the_priority_and_fold_tracebacks() -> None:
    line = JournalFormatter().format(_record())
    assert line.startswith("<3>edge_runtime.robot: robot r1: STOP (x)")
    assert "\n" not in line and "ValueError: two \\n lines" in line


def test_json_lines_carry_the_fields() -> None:
    event = json.loads(formatter("json").format(_record()))
    assert event["level"] == "ERROR" and event["logger"] == "edge_runtime.robot"
    assert event["message"] == "robot r1: STOP (x)"
    assert (event["robot"], event["reason"]) == ("r1", "stale_frame")
    assert "ValueError" in event["exc_info"]


def test_auto_is_the_journal_only_where_stderr_is_the_journal(tmp_path: Path) -> None:
    """A real process whose stderr is a file named in `$JOURNAL_STREAM` logs journal lines;
    the same variable with stderr elsewhere (a redirected child) logs text."""
    err = tmp_path / "stderr"
    code = (
        "import logging; from nerfoot.cli import configure_logging; "
        "configure_logging(0, False); logging.getLogger('x').warning('hello')"
    )
    with err.open("w") as f:
        st = os.fstat(f.fileno())
        env = {**os.environ, "JOURNAL_STREAM": f"{st.st_dev}:{st.st_ino}"}
        subprocess.run([sys.executable, "-c", code], stderr=f, env=env, check=True)
    assert err.read_text() == "<4>x: hello\n"
    other = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert other.stderr.strip().endswith("W x: hello")
