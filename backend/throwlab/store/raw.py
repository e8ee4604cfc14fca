"""Raw session files, verbatim, content-addressed by SHA-256: the :class:`RawStore` interface.

The database keeps only names and checksums (``session_files``); the bytes live here. Keys are the lowercase
hex SHA-256 of the content, so the same file uploaded twice is stored once, a write can be repeated safely,
and a reader can verify what it got. Putting files first and committing the metadata afterwards means a
crash in between leaves at most an unreferenced file, never a session without its data.

:class:`LocalRawStore` keeps files under ``<data dir>/raw/ab/cd/<sha256>``. An S3-compatible object store
would implement the same four methods with the same keys (``put`` = PUT if absent, ``get`` = GET); nothing
else in throwlab knows where the bytes are. :class:`RawStoreConfig` is what worker processes receive to open
the store themselves (it pickles; a store object need not).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol


def sha256_hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class RawDataError(RuntimeError):
    """A stored file is missing or no longer matches its checksum."""


class RawStore(Protocol):
    """Where raw files live. Every method is safe to call from any process."""

    def put(self, data: bytes) -> str:
        """Store ``data`` (no-op if already there); returns its SHA-256 hex key."""

    def get(self, sha256: str) -> bytes:
        """The bytes stored under ``sha256``, verified; raises :class:`RawDataError` if missing or corrupt."""

    def exists(self, sha256: str) -> bool:
        """Whether ``sha256`` is stored."""

    def delete(self, sha256: str) -> None:
        """Remove ``sha256`` (no-op if absent). Callers make sure no session refers to it."""


@dataclass(frozen=True)
class RawStoreConfig:
    """Enough to open a raw store in another process: ``kind`` "local" with a ``root`` folder."""

    kind: str
    root: str

    def open(self) -> RawStore:
        if self.kind == "local":
            return LocalRawStore(Path(self.root))
        raise ValueError(f"unknown raw store kind {self.kind!r}")


def _check_key(sha256: str) -> str:
    if len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256):
        raise ValueError(f"not a SHA-256 hex key: {sha256!r}")
    return sha256


class LocalRawStore:
    """Files under ``root/ab/cd/<sha256>``, written through a temporary file, fsynced and renamed."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    @property
    def config(self) -> RawStoreConfig:
        return RawStoreConfig("local", str(self.root))

    def _path(self, sha256: str) -> Path:
        _check_key(sha256)
        return self.root / sha256[:2] / sha256[2:4] / sha256

    def put(self, data: bytes) -> str:
        key = sha256_hex(data)
        path = self._path(key)
        if path.exists() and path.stat().st_size == len(data):
            return key
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".partial-", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return key

    def get(self, sha256: str) -> bytes:
        path = self._path(sha256)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise RawDataError(f"raw file {sha256} is missing from {self.root}") from None
        if sha256_hex(data) != sha256:
            raise RawDataError(f"raw file {sha256} in {self.root} does not match its checksum (damaged)")
        return data

    def exists(self, sha256: str) -> bool:
        return self._path(sha256).exists()

    def delete(self, sha256: str) -> None:
        self._path(sha256).unlink(missing_ok=True)
