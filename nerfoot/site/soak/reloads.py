"""Bundle reloads under the soak: signed copies swapped in live, and a tampered one refused.

The gateway runs the bundle behind a symbolic link, with `bundle.public_key` set, as a
deployment does (docs/operations.md, "Reload without a restart"). A reload points the link at
the next bundle and asks the gateway over zenoh, as `nerfoot edge reload` does. The good
bundles are signed copies of the soak's bundle that differ in a note, so each swap changes
the running hash; the tampered one is a signed copy whose footprint was shrunk after
signing. A reload is answered when the gateway's answer is the expected one (`ok` with the
new bundle's hash, or `refused`, the old one still running) and the robot drives again
within the resume bound.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.signature import SIGNATURE_JSON, sign_bundle, write_signing_key

GOOD = ("bundle-a", "bundle-b")
"""The good copies, taken in turn."""
TAMPERED = "bundle-tampered"
TAMPER_M = 0.05
"""How far (m) the tampered copy's first footprint vertex moves along -x: the kind of edit
an attacker would make to the footprint (any change at all fails the signature)."""


class SoakBundles:
    """The soak's signed bundle copies in `folder`, and the link the gateway runs."""

    def __init__(self, source: Path, folder: Path) -> None:
        self.link = folder / "bundle"
        key = folder / "signing.key"
        self.public_key = write_signing_key(key)
        for i, name in enumerate(GOOD):
            _copy(source, folder / name, note=f"soak bundle {i}")
            sign_bundle(folder / name, key)
        _copy(folder / GOOD[0], folder / TAMPERED, note="tampered")
        sign_bundle(folder / TAMPERED, key)
        meta = json.loads((folder / TAMPERED / "bundle.json").read_text())
        meta["robot"]["footprint_m"][0][0] -= TAMPER_M
        (folder / TAMPERED / "bundle.json").write_text(json.dumps(meta))
        self.sha256 = {name: load_bundle(folder / name).sha256 for name in GOOD}
        self.current = GOOD[0]
        """the good copy the gateway runs"""
        self.point(self.current)

    def point(self, name: str) -> None:
        """Point the link at bundle `name`, atomically (a rename over the old link)."""
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(self.link.parent / name)
        tmp.replace(self.link)

    def next_good(self) -> str:
        """The good copy the gateway is not running."""
        return next(name for name in GOOD if name != self.current)


def _copy(source: Path, target: Path, note: str) -> None:
    """A copy of bundle `source` whose bundle.json carries `note` (another hash)."""
    shutil.copytree(source, target, ignore=shutil.ignore_patterns(SIGNATURE_JSON))
    meta = json.loads((target / "bundle.json").read_text())
    meta.setdefault("metrics", {})["note"] = note
    (target / "bundle.json").write_text(json.dumps(meta))


@dataclass
class ReloadRecord:
    """One reload asked of the gateway, and what came of it."""

    tampered: bool
    t: float = 0.0
    """when it was asked (the host's monotonic clock)"""
    result: str | None = None
    """the gateway's answer: ok, refused, rejected (None: no answer)"""
    running_ok: bool = False
    """the bundle running after it is the expected one (the new one, or the old one)"""
    resume_s: float | None = None
    """answer to the next non-zero setpoint (None: no driving within the bound)"""
    reload_s: float | None = None
    """request to answer"""

    def answered(self, resume_bound_s: float) -> bool:
        """The expected answer, the expected bundle running, driving again in the bound."""
        expected = "refused" if self.tampered else "ok"
        resumed = self.resume_s is not None and self.resume_s <= resume_bound_s
        return self.result == expected and self.running_ok and resumed


@dataclass
class ReloadTally:
    """Every reload of a soak."""

    resume_bound_s: float
    records: list[ReloadRecord] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """`{requested, tampered, answered, max_reload_s, max_resume_s}`."""
        reloads = [r.reload_s for r in self.records if r.reload_s is not None]
        resumes = [r.resume_s for r in self.records if r.resume_s is not None]
        return {
            "requested": len(self.records),
            "tampered": sum(r.tampered for r in self.records),
            "answered": sum(r.answered(self.resume_bound_s) for r in self.records),
            "max_reload_s": round(max(reloads), 2) if reloads else None,
            "max_resume_s": round(max(resumes), 2) if resumes else None,
        }

    def all_answered(self) -> bool:
        """Every reload answered as expected."""
        return all(r.answered(self.resume_bound_s) for r in self.records)
