"""Ed25519 signatures of model bundles: who vouches for the bundle a gateway drives with.

A bundle's hashes say its files are the ones `bundle.json` lists; they say nothing of who
made `bundle.json`. `bundle.sig` beside it holds an Ed25519 signature (RFC 8032, from the
`cryptography` package) over the exact bytes of `bundle.json`, which carries the sha256 of
every model file, the footprint and the cameras: everything a gateway acts on. A gateway
with `bundle.public_key` set refuses a bundle that is unsigned, signed by another key, or
changed since it was signed (a `nerfoot calibrate` after signing: sign again).

Keys are 32-byte files in the project's one key-file format (`drivers.keys`: 64 hex
digits, mode 600): the signing key is the Ed25519 private seed; the public key, 32 bytes
in hex as well, may be world-readable and goes to every gateway.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from drivers.errors import KeyFileError
from drivers.keys import load_key, write_key
from nerfoot.atomic import write_json, write_text
from nerfoot.errors import InputError

SIGNATURE_JSON = "bundle.sig"
SIGNATURE_FORMAT = "nerfoot-bundle-signature/1"
_RAW = serialization.Encoding.Raw, serialization.PublicFormat.Raw


@dataclass(frozen=True)
class Signed:
    """What a new signature vouches for."""

    public_key: str
    """the signer's public key, hex (its identity)"""
    bundle_sha256: str
    """sha256 of the signed bundle.json"""

    def to_json(self) -> dict[str, str]:
        """For --json and /status."""
        return {"public_key": self.public_key, "bundle_sha256": self.bundle_sha256}


def write_signing_key(path: Path, *, overwrite: bool = False) -> Path:
    """A new Ed25519 signing key at `path` (mode 600) and its public key at `path`.pub;
    returns the public key's path."""
    private = Ed25519PrivateKey.generate()
    seed = private.private_bytes(
        serialization.Encoding.Raw, serialization.PrivateFormat.Raw, serialization.NoEncryption()
    )
    public_path = path.with_name(path.name + ".pub")
    if public_path.exists() and not overwrite:
        raise InputError("public key file exists; refusing to overwrite it", path=public_path)
    try:
        write_key(path, seed, overwrite=overwrite)
    except KeyFileError as exc:
        raise InputError(str(exc)) from None
    write_text(public_path, private.public_key().public_bytes(*_RAW).hex() + "\n")
    public_path.chmod(0o644)
    return public_path


def load_public_key(path: Path) -> Ed25519PublicKey:
    """The public key in `path` (64 hex digits); InputError naming the file otherwise."""
    try:
        raw = bytes.fromhex(path.read_text(encoding="ascii").strip())
        return Ed25519PublicKey.from_public_bytes(raw)
    except OSError as exc:
        raise InputError(f"cannot read public key: {exc.strerror}", path=path) from None
    except (UnicodeDecodeError, ValueError):
        raise InputError("not an Ed25519 public key (64 hex digits)", path=path) from None


def sign_bundle(root: Path, key_path: Path) -> Signed:
    """Sign `root`/bundle.json with the signing key at `key_path`; writes bundle.sig
    atomically."""
    try:
        private = Ed25519PrivateKey.from_private_bytes(load_key(key_path))
    except KeyFileError as exc:
        raise InputError(str(exc)) from None
    meta = root / "bundle.json"
    try:
        data = meta.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", path=meta) from None
    public = private.public_key().public_bytes(*_RAW).hex()
    signature = {
        "format": SIGNATURE_FORMAT,
        "algorithm": "ed25519",
        "public_key": public,
        "signature": private.sign(data).hex(),
    }
    write_json(root / SIGNATURE_JSON, signature)
    return Signed(public, hashlib.sha256(data).hexdigest())


def verify_signature(root: Path, bundle_json: bytes, public_key: Path) -> str:
    """Check `root`/bundle.sig against the bytes of bundle.json as they were read for
    loading (never read twice: what is verified is what is used) and the trusted public
    key at `public_key`; returns the signer's public key (hex). InputError naming
    bundle.sig and the field otherwise."""
    trusted = load_public_key(public_key)
    path = root / SIGNATURE_JSON
    try:
        raw: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("the bundle is not signed (bundle.public_key is set)", path=path) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"unreadable JSON ({exc})", path=path) from None
    if not isinstance(raw, dict) or raw.get("format") != SIGNATURE_FORMAT:
        raise InputError(f"expected format {SIGNATURE_FORMAT!r}", path=path, field="format")
    if raw.get("algorithm") != "ed25519":
        raise InputError("only ed25519 is accepted", path=path, field="algorithm")
    expected = trusted.public_bytes(*_RAW).hex()
    if raw.get("public_key") != expected:
        raise InputError(
            f"signed by another key ({str(raw.get('public_key'))[:16]}..., trusted "
            f"{expected[:16]}...)",
            path=path,
            field="public_key",
        )
    try:
        trusted.verify(bytes.fromhex(str(raw.get("signature"))), bundle_json)
    except (ValueError, InvalidSignature):
        raise InputError(
            "does not match bundle.json (changed since it was signed?)",
            path=path,
            field="signature",
        ) from None
    return expected
