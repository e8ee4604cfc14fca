"""Raw session files, verbatim, content-addressed by SHA-256: the :class:`RawStore` interface.

The database keeps only names and checksums (``session_files``); the bytes live here. Keys are the lowercase
hex SHA-256 of the content, so the same file uploaded twice is stored once, a write can be repeated safely,
and a reader can verify what it got.

:class:`LocalRawStore` keeps files under ``<data dir>/raw/ab/cd/<sha256>``. An S3-compatible object store
would implement the same methods with the same keys (``put`` = PUT if absent, ``get`` = GET, a staging prefix
for uploads); nothing else in throwlab knows where the bytes are. :class:`RawStoreConfig` is what worker
processes receive to open the store themselves (it pickles; a store object need not).

Uploads go through a staging area
---------------------------------
An upload's files are checked and written in a worker process, and referenced by the database only when the
server commits the session. Writing them straight into the store would leave them there, unreferenced, when
the upload fails afterwards (a full disk, a duplicate, a crash), and a clean-up could not tell them from the
same bytes another upload is about to commit. So an upload **stages** its files under
``raw/.staging/<upload id>/`` (:meth:`LocalRawStore.stage`); the server **promotes** them into the store inside
the transaction that commits the session (:meth:`LocalRawStore.promote`, under the database's single writer)
and **discards** the staging folder at the end, whatever happened (:meth:`LocalRawStore.discard`). A failed
upload leaves nothing; a crash leaves a staging folder, swept at the next start.

Garbage collection
------------------
Files no session refers to (a crash between a promotion and its commit, a direct :meth:`put` whose commit
never came, a deleted session, ``.partial-`` files of an interrupted write) are collected by
:func:`throwlab.services.sessions.collect_raw_garbage` at start-up and periodically. It is safe against
concurrent writers because

- it decides and deletes each batch while holding the database's writer, so no promotion and commit can run
  in between (a file is either committed — and kept — or not yet promoted);
- it deletes only files older than a grace period, and :meth:`put` of a file already there renews its time;
  the check of the time and the delete happen under an exclusive ``flock`` on the store's root folder, and
  ``put`` holds it shared, so a ``put`` that finds the file is never followed by its deletion.

Every folder is mode 0700 and every file 0600 (see :mod:`throwlab.store.lock`).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import shutil
import tempfile
import threading
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Protocol

from .lock import PRIVATE_DIR_MODE, PRIVATE_FILE_MODE, create_private_dirs, make_private_dir

#: The staging area of uploads, inside the store's root (the same file system: promoting is a rename).
STAGING_DIR = ".staging"
#: Temporary files of a write in progress (renamed into place when complete).
PARTIAL_PREFIX = ".partial-"
_KEY = re.compile(r"^[0-9a-f]{64}$")
_UPLOAD_ID = re.compile(r"^[0-9a-f]{8,64}$")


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

    def begin_upload(self) -> str:
        """A new upload id; its staging area is spared by sweeps until :meth:`discard`."""

    def stage(self, upload_id: str, data: bytes) -> str:
        """Write ``data`` to the staging area of upload ``upload_id``; returns its SHA-256 hex key."""

    def promote(self, upload_id: str, keys: Iterable[str], placed: list) -> None:
        """Move staged files into the store (those already stored stay as they are); appends what it placed to
        ``placed`` (for :meth:`unplace`)."""

    def unplace(self, placed: list) -> None:
        """Undo a :meth:`promote` whose transaction did not commit."""

    def discard(self, upload_id: str) -> None:
        """Remove upload ``upload_id``'s staging area and whatever is left in it."""


@dataclass(frozen=True)
class RawStoreConfig:
    """Enough to open a raw store in another process: ``kind`` "local" with a ``root`` folder."""

    kind: str
    root: str

    def open(self) -> RawStore:
        if self.kind == "local":
            return LocalRawStore(Path(self.root))
        raise ValueError(f"unknown raw store kind {self.kind!r}")


@dataclass(frozen=True)
class Placed:
    """A file :meth:`LocalRawStore.promote` moved into the store: its key and the identity of what it placed."""

    key: str
    inode: int
    mtime_ns: int


@dataclass(frozen=True)
class SweepReport:
    """What a sweep of the store removed: staging folders, ``.partial-`` files, folders' modes tightened."""

    staging: int
    partials: int
    tightened: int


def _check_key(sha256: str) -> str:
    if not isinstance(sha256, str) or not _KEY.match(sha256):
        raise ValueError(f"not a SHA-256 hex key: {sha256!r}")
    return sha256


def _check_upload_id(upload_id: str) -> str:
    if not isinstance(upload_id, str) or not _UPLOAD_ID.match(upload_id):
        raise ValueError(f"not an upload id (8-64 lowercase hex digits): {upload_id!r}")
    return upload_id


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class LocalRawStore:
    """Files under ``root/ab/cd/<sha256>``, written through a temporary file, fsynced and renamed; uploads
    staged under ``root/.staging/<upload id>/`` (see the module docstring)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        make_private_dir(self.root)
        self._active: set[str] = set()       # uploads begun through this object and not yet discarded
        self._active_lock = threading.Lock()

    @property
    def config(self) -> RawStoreConfig:
        return RawStoreConfig("local", str(self.root))

    def _path(self, sha256: str) -> Path:
        _check_key(sha256)
        return self.root / sha256[:2] / sha256[2:4] / sha256

    def _staging(self, upload_id: str) -> Path:
        return self.root / STAGING_DIR / _check_upload_id(upload_id)

    @contextlib.contextmanager
    def _gc_lock(self, exclusive: bool) -> Iterator[None]:
        fd = os.open(self.root, os.O_RDONLY | os.O_DIRECTORY)  # a folder can be flock()ed: no lock file
        try:
            fcntl.flock(fd, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
            yield
        finally:
            os.close(fd)  # releases the lock

    @staticmethod
    def _mkdirs(path: Path) -> None:
        """``path``'s missing folders, each mode 0700."""
        create_private_dirs(path)

    def _write_file(self, directory: Path, data: bytes) -> Path:
        """``data`` in a new ``.partial-`` file of ``directory`` (mode 0600), fsynced; returns its path. The
        caller renames it into place; on any error nothing is left behind."""
        self._mkdirs(directory)
        fd, tmp = tempfile.mkstemp(prefix=PARTIAL_PREFIX, dir=directory)  # mkstemp: mode 0600
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return Path(tmp)

    def put(self, data: bytes) -> str:
        key = sha256_hex(data)
        path = self._path(key)
        with self._gc_lock(exclusive=False):
            try:
                if path.stat().st_size == len(data):
                    os.utime(path)  # in use again: the garbage collector's grace period starts over
                    return key
            except FileNotFoundError:
                pass
            tmp = self._write_file(path.parent, data)
            try:
                os.replace(tmp, path)
            except BaseException:
                tmp.unlink(missing_ok=True)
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

    # ---------------------------------------------------------------------------------------------- uploads

    def begin_upload(self) -> str:
        upload_id = uuid.uuid4().hex
        with self._active_lock:
            self._active.add(upload_id)
        return upload_id

    def stage(self, upload_id: str, data: bytes) -> str:
        key = sha256_hex(data)
        folder = self._staging(upload_id)
        self._mkdirs(folder)
        target = folder / key
        if target.exists():
            return key
        tmp = self._write_file(folder, data)
        os.replace(tmp, target)
        return key

    def promote(self, upload_id: str, keys: Iterable[str], placed: list) -> None:
        """Call inside the write transaction that commits the references to ``keys`` (the database's single
        writer serialises it with the garbage collector). The placed files and their folders are fsynced
        before the commit makes them visible."""
        folder = self._staging(upload_id)
        dirs: set[Path] = set()
        for key in dict.fromkeys(keys):
            dest = self._path(key)
            src = folder / key
            try:
                staged_size = src.stat().st_size
            except FileNotFoundError:
                staged_size = None
            try:
                if staged_size is None or dest.stat().st_size == staged_size:
                    continue  # the same bytes are stored already (the staged copy goes with the staging folder)
            except FileNotFoundError:
                if staged_size is None:
                    raise RawDataError(f"raw file {key} of upload {upload_id} is no longer staged") from None
            new_dirs = not dest.parent.is_dir()
            self._mkdirs(dest.parent)
            os.replace(src, dest)
            st = dest.stat()
            placed.append(Placed(key, st.st_ino, st.st_mtime_ns))
            dirs.add(dest.parent)
            if new_dirs:
                dirs.update((dest.parent.parent, self.root))
        for d in dirs:
            _fsync_dir(d)

    def unplace(self, placed: list) -> None:
        """Remove the files a :meth:`promote` placed, unless a :meth:`put` found and renewed one meanwhile."""
        with self._gc_lock(exclusive=True):
            for p in placed:
                path = self._path(p.key)
                try:
                    st = path.stat()
                except FileNotFoundError:
                    continue
                if (st.st_ino, st.st_mtime_ns) == (p.inode, p.mtime_ns):
                    path.unlink(missing_ok=True)

    def discard(self, upload_id: str) -> None:
        shutil.rmtree(self._staging(upload_id), ignore_errors=True)
        with self._active_lock:
            self._active.discard(upload_id)

    # ------------------------------------------------------------------------------------ garbage collection

    def sweep(self, older_than_epoch: float | None, staging_older_than_epoch: float | None) -> SweepReport:
        """Remove ``.partial-`` files older than ``older_than_epoch`` and staging folders older than
        ``staging_older_than_epoch`` (None: every one — at start-up, when no upload is in flight), sparing the
        uploads begun through this object and not discarded yet; make every folder 0700 and file 0600 that is
        not (an older version's). Returns what it did."""
        staging = partials = tightened = 0
        stage_root = self.root / STAGING_DIR
        with self._active_lock:
            active = set(self._active)
        if stage_root.is_dir():
            for d in stage_root.iterdir():
                if d.name in active:
                    continue
                try:
                    if staging_older_than_epoch is None or d.stat().st_mtime < staging_older_than_epoch:
                        shutil.rmtree(d) if d.is_dir() else d.unlink()
                        staging += 1
                except FileNotFoundError:
                    continue
        for dirpath, dirnames, filenames in os.walk(self.root):
            here = Path(dirpath)
            if here == self.root:
                dirnames[:] = [d for d in dirnames if d != STAGING_DIR]
            tightened += _tighten(here, PRIVATE_DIR_MODE)
            for name in filenames:
                p = here / name
                try:
                    if name.startswith(PARTIAL_PREFIX):
                        if older_than_epoch is None or p.stat().st_mtime < older_than_epoch:
                            p.unlink()
                            partials += 1
                        continue
                    tightened += _tighten(p, PRIVATE_FILE_MODE)
                except FileNotFoundError:
                    continue
        if stage_root.is_dir():
            tightened += _tighten(stage_root, PRIVATE_DIR_MODE)
        return SweepReport(staging, partials, tightened)

    def keys_older_than(self, epoch: float) -> Iterator[str]:
        """Keys of the stored files last written (or renewed by :meth:`put`) before ``epoch``."""
        for first in sorted(self.root.iterdir()):
            if len(first.name) != 2 or not first.is_dir():
                continue
            for second in sorted(first.iterdir()):
                if not second.is_dir():
                    continue
                for p in second.iterdir():
                    if not _KEY.match(p.name):
                        continue
                    try:
                        if p.stat().st_mtime < epoch:
                            yield p.name
                    except FileNotFoundError:
                        continue

    def delete_unused(self, keys: Iterable[str], older_than_epoch: float) -> list[str]:
        """Delete each of ``keys`` still older than ``older_than_epoch`` (checked again under the exclusive
        lock, so a concurrent :meth:`put` that found the file keeps it); returns the keys deleted. The caller
        has made sure — holding the database's writer — that no session refers to them."""
        deleted = []
        with self._gc_lock(exclusive=True):
            for key in keys:
                path = self._path(key)
                try:
                    if path.stat().st_mtime >= older_than_epoch:
                        continue
                    path.unlink()
                except FileNotFoundError:
                    continue
                deleted.append(key)
        return deleted


def _tighten(path: Path, mode: int) -> int:
    try:
        if path.stat().st_mode & 0o7777 != mode:
            os.chmod(path, mode)
            return 1
    except OSError as exc:
        if exc.errno not in (errno.ENOENT, errno.EPERM):
            raise
    return 0
