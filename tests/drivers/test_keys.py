"""Key files: hex or raw, refused when others may read them, never echoed in errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from drivers import KeyFileError, generate_key, load_key, write_key

pytestmark = pytest.mark.gateway


def make(path: Path, data: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_hex_and_raw_keys_load(tmp_path: Path) -> None:
    key = generate_key()
    assert load_key(make(tmp_path / "hex", key.hex().encode() + b"\n")) == key
    assert load_key(make(tmp_path / "raw", key)) == key
    assert load_key(make(tmp_path / "spaced", b"  " + key.hex().upper().encode() + b"\r\n")) == key


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660, 0o644])
def test_readable_by_others_is_refused(tmp_path: Path, mode: int) -> None:
    key = generate_key()
    path = make(tmp_path / "k", key.hex().encode(), mode)
    with pytest.raises(KeyFileError, match="chmod 600") as err:
        load_key(path)
    assert key.hex() not in str(err.value)


@pytest.mark.parametrize("data", [b"", b"abc", bytes(31), bytes(33), b"zz" * 32, b"00" * 31])
def test_wrong_size_or_bad_hex_is_refused(tmp_path: Path, data: bytes) -> None:
    with pytest.raises(KeyFileError, match="32 raw bytes or 64 hex digits"):
        load_key(make(tmp_path / "k", data))


def test_missing_file_and_folder_are_refused(tmp_path: Path) -> None:
    with pytest.raises(KeyFileError, match="cannot read"):
        load_key(tmp_path / "absent")
    (tmp_path / "dir").mkdir(mode=0o700)
    with pytest.raises(KeyFileError):
        load_key(tmp_path / "dir")


def test_write_key_is_private_and_will_not_overwrite(tmp_path: Path) -> None:
    key = generate_key()
    path = tmp_path / "new.key"
    write_key(path, key)
    assert path.stat().st_mode & 0o777 == 0o600
    assert load_key(path) == key
    with pytest.raises(KeyFileError, match="exists"):
        write_key(path, generate_key())
    write_key(path, other := generate_key(), overwrite=True)
    assert load_key(path) == other
    assert [p.name for p in tmp_path.iterdir()] == ["new.key"]
