"""Online, consistent backup of a throwlab server's data, and restore (issue 13.3).

A plain ``cp`` of the database while the server runs can give a copy without the WAL's recent pages (an empty
database that still passes ``integrity_check``). A backup here is a folder:

- ``throwlab.db``: SQLite's online backup API (``sqlite3.Connection.backup``) from a read-only connection —
  a consistent snapshot of the database at one instant, taken while the server keeps writing;
- ``raw/``: every raw file that snapshot references (``session_files``), copied from the content-addressed
  store and checked against its SHA-256 (files uploaded after the snapshot are not referenced and not needed);
- ``data/``: the stream files of sessions still live, under their path in the data folder (append-only: a
  restored one may hold a few bytes more than the snapshot knows, which the live hub reads as unacknowledged
  data; a stream kept outside the data folder, ``THROWLAB_LIVE_DIR``, is listed in the manifest, not copied);
- ``secret_key``: the key that signs logins and tokens (without it every session and token is void);
- ``manifest.json``: what it holds (counts, schema version, throwlab version, time).

Everything is written 0600 / 0700. :func:`restore` puts a backup in place for a database that does not exist
yet (the server must not be running on it): the database, its data folder with raw/, live/ and the key.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from .lock import make_private_dir

MANIFEST = "manifest.json"
DB_NAME = "throwlab.db"
SECRET_KEY_FILE = "secret_key"


class BackupError(RuntimeError):
    """A backup or restore that cannot be done; the message says why and what to do."""


@dataclass(frozen=True)
class BackupSummary:
    path: Path
    sessions: int
    throws: int
    raw_files: int
    raw_bytes: int
    live_files: int


def _raw_path(root: Path, sha256: str) -> Path:
    return root / sha256[:2] / sha256[2:4] / sha256


def _private_copy(src: Path, dst: Path, own_parent: bool = True) -> None:
    """Copy ``src`` to ``dst`` as a 0600 file, fsynced; its folder made 0700 when it is ours (``own_parent``),
    else only created if missing (a user's folder keeps its mode)."""
    if own_parent:
        make_private_dir(dst.parent)
    else:
        dst.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "wb") as out, open(src, "rb") as f:
        shutil.copyfileobj(f, out, 1 << 20)
        out.flush()
        os.fsync(out.fileno())


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _counts(conn: sqlite3.Connection) -> tuple[int, int, int]:
    sessions = conn.execute("SELECT COUNT(*) FROM sessions").fetchone()[0]
    throws = conn.execute("SELECT COUNT(*) FROM throws").fetchone()[0]
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    return int(sessions), int(throws), int(version)


def backup(db: Path, data_dir: Path, out: Path) -> BackupSummary:
    """Back up the database ``db`` and its data folder ``data_dir`` into the new folder ``out`` (see the module
    docstring). Safe while the server runs. BackupError when the database is missing or ``out`` exists."""
    db, data_dir, out = Path(db), Path(data_dir), Path(out)
    if not db.is_file():
        raise BackupError(f"{db}: no such database")
    if out.exists() and any(out.iterdir()):
        raise BackupError(f"{out} exists and is not empty: back up into a new folder")
    make_private_dir(out)
    target = out / DB_NAME
    src = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=30.0)
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.close(fd)
        dst = sqlite3.connect(target)
        try:
            src.backup(dst, pages=1024)           # consistent: restarts if the source changes mid-copy
            check = dst.execute("PRAGMA integrity_check").fetchone()[0]
            if check != "ok":
                raise BackupError(f"the copy of {db} failed its integrity check: {check}")
            sessions, throws, version = _counts(dst)
            keys = [r[0] for r in dst.execute("SELECT DISTINCT sha256 FROM session_files ORDER BY sha256")]
            live = [r[0] for r in dst.execute("SELECT path FROM live_streams WHERE ended_at IS NULL")] \
                if dst.execute("SELECT 1 FROM sqlite_master WHERE name = 'live_streams'").fetchone() else []
        finally:
            dst.close()
    finally:
        src.close()
    raw_root, n_bytes = data_dir / "raw", 0
    for key in keys:
        src_file = _raw_path(raw_root, key)
        if not src_file.is_file():
            raise BackupError(f"raw file {key} that the database references is missing from {raw_root}")
        dst_file = _raw_path(out / "raw", key)
        _private_copy(src_file, dst_file)
        if _sha256_file(dst_file) != key:
            raise BackupError(f"raw file {key} in {raw_root} does not match its SHA-256: the store is damaged")
        n_bytes += dst_file.stat().st_size
    n_live, outside = 0, []
    for rel in live:
        p = Path(rel)
        if p.is_absolute() or ".." in p.parts:
            outside.append(rel)
        elif (data_dir / p).is_file():
            _private_copy(data_dir / p, out / "data" / p)
            n_live += 1
    secret = data_dir / SECRET_KEY_FILE
    if secret.is_file():
        _private_copy(secret, out / SECRET_KEY_FILE)
    from throwlab import __version__
    manifest = {"format": 1, "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "throwlab_version": __version__, "schema_version": version, "sessions": sessions,
                "throws": throws, "raw_files": len(keys), "raw_bytes": n_bytes, "live_files": n_live,
                "live_files_not_copied": outside, "secret_key": secret.is_file()}
    fd = os.open(out / MANIFEST, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        json.dump(manifest, f, indent=1)
    return BackupSummary(out, sessions, throws, len(keys), n_bytes, n_live)


def restore(backup_dir: Path, db: Path, data_dir: Path) -> BackupSummary:
    """Put the backup ``backup_dir`` in place as the database ``db`` (which must not exist) and its data folder
    ``data_dir`` (new or empty). BackupError when it is not a backup or the target is in use."""
    backup_dir, db, data_dir = Path(backup_dir), Path(db), Path(data_dir)
    try:
        manifest = json.loads((backup_dir / MANIFEST).read_text())
    except (OSError, ValueError) as e:
        raise BackupError(f"{backup_dir} is not a throwlab backup (no readable {MANIFEST}: {e})") from e
    if db.exists():
        raise BackupError(f"{db} exists: restore into a new database path (and move the old one away yourself)")
    if data_dir.exists() and any(data_dir.iterdir()):
        raise BackupError(f"{data_dir} exists and is not empty: restore into a new data folder")
    make_private_dir(data_dir)
    _private_copy(backup_dir / DB_NAME, db, own_parent=False)
    raw_files = 0
    for f in sorted((backup_dir / "raw").rglob("*")) if (backup_dir / "raw").is_dir() else []:
        if f.is_file():
            _private_copy(f, data_dir / "raw" / f.relative_to(backup_dir / "raw"))
            raw_files += 1
    live_files = 0
    for f in sorted((backup_dir / "data").rglob("*")) if (backup_dir / "data").is_dir() else []:
        if f.is_file():
            _private_copy(f, data_dir / f.relative_to(backup_dir / "data"))
            live_files += 1
    if (backup_dir / SECRET_KEY_FILE).is_file():
        _private_copy(backup_dir / SECRET_KEY_FILE, data_dir / SECRET_KEY_FILE)
    conn = sqlite3.connect(db)
    try:
        check = conn.execute("PRAGMA integrity_check").fetchone()[0]
        sessions, throws, _ = _counts(conn)
    finally:
        conn.close()
    if check != "ok" or sessions != manifest.get("sessions") or raw_files != manifest.get("raw_files"):
        raise BackupError(f"the restored database does not match the backup's manifest (integrity {check}, "
                          f"{sessions} sessions / {manifest.get('sessions')}, {raw_files} raw files / "
                          f"{manifest.get('raw_files')})")
    return BackupSummary(db, sessions, throws, raw_files, sum(
        f.stat().st_size for f in (data_dir / "raw").rglob("*") if f.is_file()) if raw_files else 0, live_files)
