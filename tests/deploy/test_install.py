"""deploy/install.sh into a staging root (DESTDIR), as on a gateway: the pinned versions
installed, the modes a site relies on, and a re-run that keeps the site's config and keys
(issue 29, item 2). The install is real: a virtual environment and pip, from the pins."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement

REPO = Path(__file__).parents[2]
DEPLOY = REPO / "deploy"
CONSTRAINTS = DEPLOY / "gateway-constraints.txt"


def _pins() -> dict[str, str]:
    """Package name (normalised) -> pinned version, from the constraints file."""
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[_normal(name)] = version
    return pins


def _normal(name: str) -> str:
    return name.lower().replace("_", "-")


def _install(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "DESTDIR": str(root), "PYTHON": sys.executable}
    return subprocess.run(
        ["bash", str(DEPLOY / "install.sh"), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_every_gateway_dependency_is_pinned_within_its_range() -> None:
    pins = _pins()
    with (REPO / "pyproject.toml").open("rb") as f:
        dependencies = tomllib.load(f)["project"]["dependencies"]
    for text in dependencies:
        requirement = Requirement(text)
        version = pins.get(_normal(requirement.name))
        assert version is not None, f"{requirement.name} is not pinned in {CONSTRAINTS.name}"
        assert requirement.specifier.contains(version), f"{requirement.name}=={version}: {text}"
    assert "torch" not in pins  # the gateway installs without torch


@pytest.mark.slow
def test_a_staged_install_pins_versions_sets_modes_and_keeps_site_files(tmp_path: Path) -> None:
    root = tmp_path / "stage"
    etc, venv = root / "etc" / "nerfoot", root / "opt" / "nerfoot" / "venv"
    units = root / "etc" / "systemd" / "system"
    # a site installed before: its config, a zenoh file and its token edited, a stale unit
    site = {
        etc / "edge.toml": b"# this site's config\n",
        etc / "zenoh" / "edge-tls.json5": b"{}\n",
        etc / "keys" / "http.token": b"ab" * 32 + b"\n",
    }
    for path, content in site.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    units.mkdir(parents=True)
    (units / "nerfoot-edge.service").write_text("# stale\n")

    done = _install(root)
    assert done.returncode == 0, done.stderr
    assert {path: path.read_bytes() for path in site} == site  # the site's files untouched
    for unit in ("nerfoot-edge.service", "nerfoot-robot@.service"):  # the project's units
        assert (units / unit).read_bytes() == (DEPLOY / unit).read_bytes()
    assert (_mode(etc), _mode(etc / "keys")) == (0o750, 0o700)
    zenoh_files = sorted((etc / "zenoh").glob("*.json5"))
    assert [z.name for z in zenoh_files] == sorted(
        z.name for z in (DEPLOY / "zenoh").glob("*.json5")
    )
    assert all(_mode(z) == 0o640 for z in zenoh_files if z not in site)

    frozen = subprocess.run(
        [str(venv / "bin" / "pip"), "freeze", "--exclude", "nerfoot"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.splitlines()
    installed = {_normal(n): v for n, v in (line.split("==") for line in frozen)}
    assert installed == _pins()  # exactly the pinned set: nothing more, nothing else
    subprocess.run([str(venv / "bin" / "nerfoot"), "--help"], capture_output=True, check=True)


def test_bad_options_are_refused_with_one_line(tmp_path: Path) -> None:
    for args, word in ((["--wheels", "x"], "--wheels"), (["--config", "nope.toml"], "nope.toml")):
        done = _install(tmp_path / "stage", *args)
        assert done.returncode == 2
        assert len(done.stderr.splitlines()) == 1 and word in done.stderr
    assert not (tmp_path / "stage").exists()  # refused before anything is made
