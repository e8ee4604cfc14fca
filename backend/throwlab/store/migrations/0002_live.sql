-- migrate: foreign_keys=off
-- 0002: live sessions (docs/live_api.md). sessions.status gains 'live' (recording in progress); a live
-- session's stream is kept in live_streams until it ends.
--
-- SQLite cannot change a CHECK constraint, so `sessions` is rebuilt the documented way
-- (https://www.sqlite.org/lang_altertable.html#otheralter; store/migrate.py turns foreign keys off around
-- this script and runs PRAGMA foreign_key_check before committing): new table, copy every row with its id,
-- drop the old one, rename, recreate its indexes and the two jobs triggers whose bodies name `sessions` (a
-- rename refuses to run while a trigger refers to a missing table). The AUTOINCREMENT counter is carried
-- over, so ids of deleted sessions are still never reused. The other tables' foreign keys name `sessions`
-- and keep pointing at the rebuilt table.

DROP TRIGGER jobs_status_insert;
DROP TRIGGER jobs_status_update;

CREATE TABLE new_sessions (
    id                INTEGER PRIMARY KEY AUTOINCREMENT,
    athlete_id        INTEGER NOT NULL REFERENCES athletes(id),
    setup_id          INTEGER REFERENCES sensor_setups(id) ON DELETE SET NULL,
    recorded_at       TEXT NOT NULL,
    source            TEXT NOT NULL,        -- 'upload:<file name>', 'demo', 'live', …
    notes             TEXT NOT NULL DEFAULT '',
    digest            TEXT NOT NULL,        -- SHA-256 over the sorted (name, sha256) of its files ('live:…' while live)
    status            TEXT NOT NULL CHECK (status IN ('live', 'queued', 'analysing', 'analysed', 'failed')),
    upload_warnings   TEXT NOT NULL DEFAULT '[]',   -- JSON list: what the reader accepted but noticed
    analysis_json     TEXT,                 -- the session part of the result (alignment, stills, warnings)
    analysis_version  TEXT,
    analysed_at       TEXT,
    uploaded_by       INTEGER REFERENCES users(id) ON DELETE SET NULL,
    created_at        TEXT NOT NULL,
    UNIQUE (athlete_id, digest)
);
INSERT INTO sqlite_sequence (name, seq) SELECT 'new_sessions', seq FROM sqlite_sequence WHERE name = 'sessions';
INSERT INTO new_sessions (id, athlete_id, setup_id, recorded_at, source, notes, digest, status, upload_warnings,
                          analysis_json, analysis_version, analysed_at, uploaded_by, created_at)
    SELECT id, athlete_id, setup_id, recorded_at, source, notes, digest, status, upload_warnings, analysis_json,
           analysis_version, analysed_at, uploaded_by, created_at FROM sessions;
DROP TABLE sessions;
ALTER TABLE new_sessions RENAME TO sessions;
CREATE INDEX sessions_athlete_time ON sessions(athlete_id, recorded_at);
CREATE INDEX sessions_time ON sessions(recorded_at);

-- As in 0001: a session's status follows its newest job: queued → analysing → analysed | failed.
CREATE TRIGGER jobs_status_insert AFTER INSERT ON jobs BEGIN
    UPDATE sessions SET status = CASE NEW.status WHEN 'queued' THEN 'queued' WHEN 'running' THEN 'analysing'
        WHEN 'done' THEN 'analysed' ELSE 'failed' END
    WHERE id = NEW.session_id;
END;
CREATE TRIGGER jobs_status_update AFTER UPDATE OF status ON jobs
WHEN NEW.id = (SELECT max(id) FROM jobs WHERE session_id = NEW.session_id) BEGIN
    UPDATE sessions SET status = CASE NEW.status WHEN 'queued' THEN 'queued' WHEN 'running' THEN 'analysing'
        WHEN 'done' THEN 'analysed' ELSE 'failed' END
    WHERE id = NEW.session_id;
END;

-- The stream of a live session: its raw file (relative to the data folder) while it records, the ball mass
-- for the analysis, and the parse counts (docs/live_api.md "Stats"; refreshed while it streams, final once
-- ended). ended_at is set in the transaction that queues the session's analysis job.
CREATE TABLE live_streams (
    session_id    INTEGER PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    path          TEXT NOT NULL,
    ball_mass_kg  REAL NOT NULL DEFAULT 0 CHECK (ball_mass_kg >= 0 AND ball_mass_kg <= 1),
    stats_json    TEXT NOT NULL DEFAULT '{}',
    created_at    TEXT NOT NULL,
    ended_at      TEXT
);

-- No analysis job for a session whose stream is still open: its samples are still arriving (ending the
-- stream sets ended_at first, then queues the job in the same transaction).
CREATE TRIGGER jobs_not_while_live BEFORE INSERT ON jobs
WHEN EXISTS (SELECT 1 FROM live_streams ls WHERE ls.session_id = NEW.session_id AND ls.ended_at IS NULL) BEGIN
    SELECT RAISE(ABORT, 'this session is live: end its stream (POST /api/v1/live/{id}/end) before analysing it');
END;
