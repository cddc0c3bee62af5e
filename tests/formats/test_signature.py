"""Signed bundles: only a bundle signed by the trusted key, unchanged since, loads where a
public key is required (issue 29, item 3)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from edge_runtime.synthetic.model import make_synthetic_bundle
from edge_runtime.synthetic.scene import default_camera
from nerfoot.errors import InputError
from nerfoot.formats.bundle import load_bundle
from nerfoot.formats.signature import sign_bundle, write_signing_key
from nerfoot.geometry import Footprint

pytestmark = pytest.mark.gateway


@pytest.fixture(scope="module")
def signed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A bundle signed with a fresh key: (bundle, signing key, public key)."""
    root = tmp_path_factory.mktemp("signed")
    bundle = root / "bundle"
    footprint = Footprint.rectangle(-0.3, 0.4, -0.25, 0.25)
    make_synthetic_bundle(bundle, {"cam0": default_camera()}, footprint)
    public = write_signing_key(root / "signing.key")
    sign_bundle(bundle, root / "signing.key")
    return bundle, root / "signing.key", public


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "nerfoot.cli", *args], capture_output=True, text=True, check=False
    )


def test_a_signed_bundle_verifies_and_names_its_signer(signed: tuple[Path, Path, Path]) -> None:
    bundle, _, public = signed
    loaded = load_bundle(bundle, verify_models=False, public_key=public)
    assert loaded.signed_by == public.read_text().strip()
    assert len(loaded.sha256) == 64
    done = _cli("bundle", "verify", str(bundle), "--public-key", str(public), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["public_key"] == loaded.signed_by


def test_unsigned_foreign_and_changed_bundles_are_refused(
    signed: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    bundle, _, public = signed
    unsigned = shutil.copytree(bundle, tmp_path / "unsigned")
    (unsigned / "bundle.sig").unlink()
    with pytest.raises(InputError, match=r"bundle\.sig: the bundle is not signed"):
        load_bundle(unsigned, verify_models=False, public_key=public)

    other = write_signing_key(tmp_path / "other.key")
    with pytest.raises(InputError, match=r"bundle\.sig: public_key: signed by another key"):
        load_bundle(bundle, verify_models=False, public_key=other)

    changed = shutil.copytree(bundle, tmp_path / "changed")
    meta = json.loads((changed / "bundle.json").read_text())
    meta["robot"]["footprint_m"][0][0] -= 0.05  # a footprint shrunk by 5 cm, hashes intact
    (changed / "bundle.json").write_text(json.dumps(meta))
    with pytest.raises(InputError, match=r"bundle\.sig: signature: does not match bundle\.json"):
        load_bundle(changed, verify_models=False, public_key=public)
    done = _cli("bundle", "verify", str(changed), "--public-key", str(public))
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "does not match bundle.json" in done.stderr


def test_keygen_writes_a_private_key_600_and_refuses_to_overwrite(tmp_path: Path) -> None:
    done = _cli("bundle", "keygen", "--out", str(tmp_path / "k"))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "k").stat().st_mode & 0o777 == 0o600
    assert len(bytes.fromhex((tmp_path / "k.pub").read_text())) == 32
    again = _cli("bundle", "keygen", "--out", str(tmp_path / "k"))
    assert again.returncode == 2 and "refusing to overwrite" in again.stderr
