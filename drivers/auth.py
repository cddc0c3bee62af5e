"""Message authentication: truncated HMAC-SHA256 under the per-robot key."""

from __future__ import annotations

import hashlib
import hmac


def tag(key: bytes, domain: bytes, data: bytes, size: int) -> bytes:
    """The first `size` bytes of HMAC-SHA256(key, domain || data).

    `domain` separates the encodings (wire frames, CAN frames) so that bytes valid in one
    can never be valid in another.
    """
    return hmac.new(key, domain + data, hashlib.sha256).digest()[:size]


def check(key: bytes, domain: bytes, data: bytes, received: bytes) -> bool:
    """Whether `received` is the truncated tag of `data` (constant-time comparison)."""
    return hmac.compare_digest(tag(key, domain, data, len(received)), received)
