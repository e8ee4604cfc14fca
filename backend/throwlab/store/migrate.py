"""Numbered schema migrations: ``migrations/NNNN_name.sql``, applied in order, each in one transaction.

``schema_migrations(version, name, applied_at)`` records what was applied. Numbers start at 1 and have no
gaps; a database newer than the code (a version this code does not know) is refused rather than guessed at.

Rebuilding a table (SQLite cannot alter a CHECK constraint) follows SQLite's documented twelve steps
(https://www.sqlite.org/lang_altertable.html#otheralter): foreign keys off *outside* the transaction (the
pragma is a no-op inside one, and ``DROP TABLE`` of a parent with foreign keys on would cascade-delete every
child row), create ``new_X``, copy, drop ``X``, rename ``new_X`` to ``X``, recreate its indexes and the triggers
that mention it, ``PRAGMA foreign_key_check``, commit, foreign keys back on. A migration asks for this with the
line ``-- migrate: foreign_keys=off`` among its first lines; :func:`migrate` then does the pragma steps around
it and refuses to commit when ``foreign_key_check`` finds a dangling reference.
"""

from __future__ import annotations

import re
import sqlite3
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

MIGRATIONS_DIR = Path(__file__).with_name("migrations")
_NAME = re.compile(r"^(\d{4})_([a-z0-9_]+)\.sql$")
#: The directive (in a migration's first lines) to run it with foreign key enforcement off (a table rebuild).
FOREIGN_KEYS_OFF = "-- migrate: foreign_keys=off"
_DIRECTIVE_LINES = 10


@dataclass(frozen=True)
class Migration:
    version: int
    name: str
    sql: str

    @property
    def foreign_keys_off(self) -> bool:
        """Whether the migration asks to run with foreign keys off (:data:`FOREIGN_KEYS_OFF`)."""
        return any(line.strip() == FOREIGN_KEYS_OFF for line in self.sql.splitlines()[:_DIRECTIVE_LINES])


def available(directory: Path = MIGRATIONS_DIR) -> list[Migration]:
    """The migrations in ``directory``, by version; raises ValueError on a bad name, a gap or a duplicate."""
    found: list[Migration] = []
    for p in sorted(directory.iterdir()):
        if p.suffix != ".sql":
            continue
        m = _NAME.match(p.name)
        if not m:
            raise ValueError(f"{p.name}: migrations are named NNNN_lowercase_name.sql")
        found.append(Migration(int(m.group(1)), m.group(2), p.read_text(encoding="utf-8")))
    found.sort(key=lambda m: m.version)
    for i, m in enumerate(found, start=1):
        if m.version != i:
            raise ValueError(f"migration numbers must run 1, 2, 3, … without gaps; expected {i:04d}, "
                             f"found {m.version:04d}_{m.name}.sql")
    return found


def applied_versions(conn: sqlite3.Connection) -> list[int]:
    exists = conn.execute("SELECT 1 FROM sqlite_master WHERE type='table' AND name='schema_migrations'").fetchone()
    if not exists:
        return []
    return [r[0] for r in conn.execute("SELECT version FROM schema_migrations ORDER BY version")]


def migrate(conn: sqlite3.Connection, directory: Path = MIGRATIONS_DIR) -> list[int]:
    """Apply every migration not yet applied; returns the versions applied now (empty when up to date).

    ``conn`` must be in autocommit mode (``isolation_level=None``, as :func:`throwlab.store.db.connect` makes
    it). Each migration and its ``schema_migrations`` row commit together or not at all."""
    conn.execute("CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY, name TEXT NOT NULL, "
                 "applied_at TEXT NOT NULL)")
    done = set(applied_versions(conn))
    migrations = available(directory)
    unknown = sorted(done - {m.version for m in migrations})
    if unknown:
        raise RuntimeError(f"the database has schema version {max(unknown)}, newer than this throwlab knows "
                           f"({len(migrations)}); upgrade throwlab")
    now = datetime.now(timezone.utc).isoformat(timespec="seconds")
    new = []
    for m in migrations:
        if m.version in done:
            continue
        _apply(conn, m, now)
        new.append(m.version)
    return new


def _apply(conn: sqlite3.Connection, m: Migration, now: str) -> None:
    """One migration and its ``schema_migrations`` row in one transaction (foreign keys off around it if the
    migration asks; then no dangling reference may remain)."""
    script = (f"BEGIN IMMEDIATE;\n{m.sql}\n;\nINSERT INTO schema_migrations (version, name, applied_at) "
              f"VALUES ({m.version}, '{m.name}', '{now}');\n")
    fk_before = conn.execute("PRAGMA foreign_keys").fetchone()[0]
    if m.foreign_keys_off:
        conn.execute("PRAGMA foreign_keys = OFF")
    try:
        conn.executescript(script)  # leaves the transaction open: checked below, then committed
        if m.foreign_keys_off:
            dangling = conn.execute("PRAGMA foreign_key_check").fetchall()
            if dangling:
                raise RuntimeError(f"migration {m.version:04d}_{m.name}: {len(dangling)} row(s) would break a "
                                   f"foreign key (first: table {dangling[0][0]}, rowid {dangling[0][1]}, refers "
                                   f"to {dangling[0][2]}); nothing was changed")
        conn.execute("COMMIT")
    except BaseException:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        raise
    finally:
        if m.foreign_keys_off:
            conn.execute(f"PRAGMA foreign_keys = {'ON' if fk_before else 'OFF'}")
