"""`nerfoot bundle keygen|sign|verify`: who vouches for a bundle (Ed25519, docs/operations.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from nerfoot.cli.tree import CommandTree, emit_json


def register(tree: CommandTree) -> None:
    """Add `bundle keygen`, `bundle sign` and `bundle verify`."""
    keygen = tree.command(
        "keygen",
        run_keygen,
        group="bundle",
        help="write a new Ed25519 signing key (mode 600) and its public key (KEY.pub)",
    )
    keygen.add_argument("--out", type=Path, required=True, help="signing key file to create")
    keygen.add_argument("--force", action="store_true", help="overwrite existing files")
    sign = tree.command(
        "sign", run_sign, group="bundle", help="sign a bundle's bundle.json (writes bundle.sig)"
    )
    sign.add_argument("bundle", type=Path, help="nerfoot-bundle folder")
    sign.add_argument("--key", type=Path, required=True, help="signing key (bundle keygen)")
    sign.add_argument("--json", action="store_true", help="one JSON object on stdout")
    verify = tree.command(
        "verify",
        run_verify,
        group="bundle",
        help="verify a bundle in full: hashes, models, and its signature by a trusted key",
    )
    verify.add_argument("bundle", type=Path, help="nerfoot-bundle folder")
    verify.add_argument(
        "--public-key", type=Path, required=True, help="the trusted public key (KEY.pub)"
    )
    verify.add_argument("--json", action="store_true", help="one JSON object on stdout")


def run_keygen(args: argparse.Namespace) -> int:
    """Write a signing key and its public key."""
    from nerfoot.formats.signature import write_signing_key  # noqa: PLC0415

    public = write_signing_key(args.out, overwrite=args.force)
    print(f"wrote {args.out} (signing key, mode 600: keep it off gateways) and {public}")
    return 0


def run_sign(args: argparse.Namespace) -> int:
    """Sign the bundle."""
    from nerfoot.formats.signature import sign_bundle  # noqa: PLC0415

    signed = sign_bundle(args.bundle, args.key)
    if args.json:
        emit_json(signed.to_json())
    else:
        print(f"signed {args.bundle} (bundle.json sha256 {signed.bundle_sha256[:16]}...)")
    return 0


def run_verify(args: argparse.Namespace) -> int:
    """Load the bundle as a gateway with `bundle.public_key` would."""
    from nerfoot.formats.bundle import load_bundle  # noqa: PLC0415

    bundle = load_bundle(args.bundle, public_key=args.public_key)
    result = {
        "ok": True,
        "robot": bundle.spec.robot.name,
        "bundle_sha256": bundle.sha256,
        "public_key": bundle.signed_by,
    }
    if args.json:
        emit_json(result)
    else:
        print(f"{args.bundle}: verified, signed by {bundle.signed_by}")
    return 0
