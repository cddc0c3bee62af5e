"""The systemd units as systemd's own tools see them: `systemd-analyze verify` clean and
an exposure of 2.5 or less in `systemd-analyze security --offline=yes` (issue 29).

The units name /opt/nerfoot/venv/bin/nerfoot, which `verify` requires to exist: each unit
is checked as a copy with only that path pointed at a stub executable, nothing else
changed.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

pytestmark = [
    pytest.mark.gateway,
    pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze"),
]

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
INSTALLED = "/opt/nerfoot/venv/bin/nerfoot"
MAX_EXPOSURE = 2.5
UNITS = sorted(p.name for p in DEPLOY.glob("*.service"))


def _staged(unit: str, tmp_path: Path) -> Path:
    stub = tmp_path / "nerfoot"
    stub.write_text("#!/bin/sh\n")
    stub.chmod(0o755)
    name = unit.replace("@.", "@husky1.")  # a template is checked as one instance
    staged = tmp_path / name
    staged.write_text((DEPLOY / unit).read_text().replace(INSTALLED, str(stub)))
    return staged


def test_the_robot_and_gateway_units_ship() -> None:
    assert {"nerfoot-edge.service", "nerfoot-robot@.service"} <= set(UNITS)


@pytest.mark.parametrize("unit", UNITS)
def test_unit_verifies_clean(unit: str, tmp_path: Path) -> None:
    done = subprocess.run(
        ["systemd-analyze", "verify", str(_staged(unit, tmp_path))],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0 and not done.stderr.strip(), done.stderr


@pytest.mark.parametrize("unit", UNITS)
def test_unit_exposure_is_low(unit: str, tmp_path: Path) -> None:
    done = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", str(_staged(unit, tmp_path))],
        capture_output=True,
        text=True,
        check=False,
    )
    found = re.search(r"Overall exposure level for \S+: ([0-9.]+)", done.stdout)
    assert found is not None, done.stdout[-500:] + done.stderr
    assert float(found.group(1)) <= MAX_EXPOSURE, done.stdout
