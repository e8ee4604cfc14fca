-- 0001: the whole first schema. Times are ISO 8601 UTC text ('2024-05-01T17:03:00Z') unless the column
-- name ends in _epoch (seconds since 1970, REAL). Per-throw metrics are columns (filtered and sorted);
-- the full analysis result (output contract) is a compressed blob beside them in throw_results.
-- AUTOINCREMENT: ids are never reused (a re-analysed session's new throws get new ids).

CREATE TABLE users (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    email         TEXT NOT NULL UNIQUE COLLATE NOCASE,
    name          TEXT NOT NULL,
    role          TEXT NOT NULL CHECK (role IN ('admin', 'coach', 'staff', 'player')),
    password_hash TEXT NOT NULL,            -- argon2id (argon2-cffi)
    active        INTEGER NOT NULL DEFAULT 1 CHECK (active IN (0, 1)),
    created_at    TEXT NOT NULL
);

-- Browser logins: the cookie holds a random token, the table only its SHA-256.
CREATE TABLE auth_sessions (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    user_id        INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    token_hash     TEXT NOT NULL UNIQUE,
    created_at     TEXT NOT NULL,
    expires_epoch  REAL NOT NULL
);
CREATE INDEX auth_sessions_user ON auth_sessions(user_id);

-- Bearer tokens for scripts (shown once at creation; the table only has the SHA-256).
CREATE TABLE api_tokens (
    id             INTEGER PRIMARY KEY AUTOINCREMENT,
    user_id        INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    name           TEXT NOT NULL,
    token_hash     TEXT NOT NULL UNIQUE,
    created_at     TEXT NOT NULL,
    expires_epoch  REAL,                    -- NULL = no expiry
    last_used_at   TEXT,
    revoked_at     TEXT
);
CREATE INDEX api_tokens_user ON api_tokens(user_id);

-- A team and its flag rules (NULL switches a rule off).
CREATE TABLE teams (
    id                   INTEGER PRIMARY KEY AUTOINCREMENT,
    name                 TEXT NOT NULL UNIQUE,
    created_at           TEXT NOT NULL,
    varus_limit_nm       REAL,              -- flag a throw whose peak elbow varus torque exceeds this
    varus_baseline_pct   REAL,              -- ... or exceeds the athlete's baseline by this many percent
    baseline_min_throws  INTEGER NOT NULL DEFAULT 10,   -- earlier throws needed before a baseline counts
    baseline_window      INTEGER NOT NULL DEFAULT 50    -- baseline = median of this many earlier throws
);

-- Coaches and staff belong to teams; players reach a team through their athlete.
CREATE TABLE team_members (
    team_id  INTEGER NOT NULL REFERENCES teams(id) ON DELETE CASCADE,
    user_id  INTEGER NOT NULL REFERENCES users(id) ON DELETE CASCADE,
    PRIMARY KEY (team_id, user_id)
);
CREATE INDEX team_members_user ON team_members(user_id, team_id);

CREATE TABLE athletes (
    id            INTEGER PRIMARY KEY AUTOINCREMENT,
    team_id       INTEGER NOT NULL REFERENCES teams(id),
    user_id       INTEGER UNIQUE REFERENCES users(id) ON DELETE SET NULL,   -- the linked player account
    name          TEXT NOT NULL,
    handedness    TEXT NOT NULL CHECK (handedness IN ('right', 'left')),
    body_mass_kg  REAL NOT NULL,
    body_json     TEXT NOT NULL,            -- session.json's "athlete" object, every value explicit
    created_at    TEXT NOT NULL
);
CREATE INDEX athletes_team ON athletes(team_id);

CREATE TABLE sensors (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    team_id     INTEGER NOT NULL REFERENCES teams(id),
    serial      TEXT NOT NULL UNIQUE,
    model       TEXT NOT NULL DEFAULT '',
    created_at  TEXT NOT NULL
);
CREATE INDEX sensors_team ON sensors(team_id);

-- Every calibration a sensor had; the newest is the current one.
CREATE TABLE sensor_calibrations (
    id                INTEGER PRIMARY KEY AUTOINCREMENT,
    sensor_id         INTEGER NOT NULL REFERENCES sensors(id) ON DELETE CASCADE,
    calibration_json  TEXT NOT NULL,        -- one IMU's calibration (formats.calibration_json)
    sha256            TEXT NOT NULL,
    created_at        TEXT NOT NULL,
    created_by        INTEGER REFERENCES users(id) ON DELETE SET NULL
);
CREATE INDEX sensor_calibrations_sensor ON sensor_calibrations(sensor_id, id);

-- An athlete's sensor placement for a day; later sessions of the same day may reuse it. The alignment
-- (R_seg_imu of each segment) is filled in from the first analysed session that uses the setup.
CREATE TABLE sensor_setups (
    id                   INTEGER PRIMARY KEY AUTOINCREMENT,
    athlete_id           INTEGER NOT NULL REFERENCES athletes(id),
    date                 TEXT NOT NULL,     -- YYYY-MM-DD
    upper_arm_sensor_id  INTEGER REFERENCES sensors(id),
    forearm_sensor_id    INTEGER REFERENCES sensors(id),
    placement_json       TEXT NOT NULL DEFAULT '{}',
    alignment_json       TEXT,
    created_at           TEXT NOT NULL,
    created_by           INTEGER REFERENCES users(id) ON DELETE SET NULL
);
CREATE INDEX sensor_setups_athlete ON sensor_setups(athlete_id, date);

CREATE TABLE sessions (
    id                INTEGER PRIMARY KEY AUTOINCREMENT,
    athlete_id        INTEGER NOT NULL REFERENCES athletes(id),
    setup_id          INTEGER REFERENCES sensor_setups(id) ON DELETE SET NULL,
    recorded_at       TEXT NOT NULL,
    source            TEXT NOT NULL,        -- 'upload:<file name>', 'demo', 'live', …
    notes             TEXT NOT NULL DEFAULT '',
    digest            TEXT NOT NULL,        -- SHA-256 over the sorted (name, sha256) of its files
    status            TEXT NOT NULL CHECK (status IN ('queued', 'analysing', 'analysed', 'failed')),
    upload_warnings   TEXT NOT NULL DEFAULT '[]',   -- JSON list: what the reader accepted but noticed
    analysis_json     TEXT,                 -- the session part of the result (alignment, stills, warnings)
    analysis_version  TEXT,
    analysed_at       TEXT,
    uploaded_by       INTEGER REFERENCES users(id) ON DELETE SET NULL,
    created_at        TEXT NOT NULL,
    UNIQUE (athlete_id, digest)
);
CREATE INDEX sessions_athlete_time ON sessions(athlete_id, recorded_at);
CREATE INDEX sessions_time ON sessions(recorded_at);

-- The raw files of a session, verbatim in the raw store under their SHA-256.
CREATE TABLE session_files (
    session_id  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name        TEXT NOT NULL,
    sha256      TEXT NOT NULL,
    size        INTEGER NOT NULL,
    PRIMARY KEY (session_id, name)
);
CREATE INDEX session_files_sha ON session_files(sha256);

CREATE TABLE throws (
    id                          INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id                  INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    athlete_id                  INTEGER NOT NULL REFERENCES athletes(id),
    recorded_at                 TEXT NOT NULL,     -- the session's, copied for sorting and date filters
    idx                         INTEGER NOT NULL,  -- the throw's index in the session
    start_s                     REAL NOT NULL,
    end_s                       REAL NOT NULL,
    release_s                   REAL,
    peak_elbow_varus_torque_nm  REAL,
    peak_shoulder_ir_torque_nm  REAL,
    peak_ir_velocity_dps        REAL,
    peak_elbow_extension_dps    REAL,
    peak_pronation_dps          REAL,
    peak_elbow_force_n          REAL,
    peak_forearm_speed_dps      REAL,
    arm_slot_deg                REAL,     -- forearm above horizontal at release, frontal plane (services.metrics)
    quality                     TEXT NOT NULL CHECK (quality IN ('ok', 'warn', 'bad')),
    analysis_version            TEXT NOT NULL,
    UNIQUE (session_id, idx)
);
CREATE INDEX throws_athlete_time ON throws(athlete_id, recorded_at);
CREATE INDEX throws_time ON throws(recorded_at);
CREATE INDEX throws_varus ON throws(peak_elbow_varus_torque_nm);
CREATE INDEX throws_shoulder_ir ON throws(peak_shoulder_ir_torque_nm);
CREATE INDEX throws_ir_velocity ON throws(peak_ir_velocity_dps);
CREATE INDEX throws_extension ON throws(peak_elbow_extension_dps);
CREATE INDEX throws_pronation ON throws(peak_pronation_dps);
CREATE INDEX throws_elbow_force ON throws(peak_elbow_force_n);
CREATE INDEX throws_arm_slot ON throws(arm_slot_deg);

-- One throw of the output contract, as zlib-compressed UTF-8 JSON.
CREATE TABLE throw_results (
    throw_id  INTEGER PRIMARY KEY REFERENCES throws(id) ON DELETE CASCADE,
    encoding  TEXT NOT NULL DEFAULT 'json+zlib',
    result    BLOB NOT NULL
);

-- Flags: a rule (source 'rule', created_by NULL) or a person (source 'manual', with a note).
CREATE TABLE flags (
    id              INTEGER PRIMARY KEY AUTOINCREMENT,
    throw_id        INTEGER REFERENCES throws(id) ON DELETE SET NULL,
    session_id      INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    athlete_id      INTEGER NOT NULL REFERENCES athletes(id),
    source          TEXT NOT NULL CHECK (source IN ('rule', 'manual')),
    rule            TEXT,                   -- 'varus_limit' | 'varus_baseline' for rule flags
    reason          TEXT NOT NULL,
    value           REAL,
    threshold       REAL,
    created_by      INTEGER REFERENCES users(id) ON DELETE SET NULL,
    created_at      TEXT NOT NULL,
    resolved_at     TEXT,
    resolved_by     INTEGER REFERENCES users(id) ON DELETE SET NULL,
    resolution_note TEXT
);
CREATE INDEX flags_throw ON flags(throw_id, resolved_at);
CREATE INDEX flags_athlete ON flags(athlete_id, created_at);
CREATE INDEX flags_session ON flags(session_id);

-- The persistent job queue (jobs.queue.SQLiteJobQueue).
CREATE TABLE jobs (
    id                  INTEGER PRIMARY KEY AUTOINCREMENT,
    kind                TEXT NOT NULL DEFAULT 'analyze',
    session_id          INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    status              TEXT NOT NULL CHECK (status IN ('queued', 'running', 'done', 'failed')),
    stage               TEXT NOT NULL DEFAULT '',
    progress            REAL NOT NULL DEFAULT 0,    -- 0–1
    attempts            INTEGER NOT NULL DEFAULT 0, -- runs started (a crash-interrupted run counts)
    max_attempts        INTEGER NOT NULL DEFAULT 3,
    error               TEXT,
    lease_owner         TEXT,                       -- the server instance running it
    lease_expires_epoch REAL,
    created_by          INTEGER REFERENCES users(id) ON DELETE SET NULL,
    created_at          TEXT NOT NULL,
    started_at          TEXT,
    finished_at         TEXT,
    updated_at          TEXT NOT NULL
);
CREATE INDEX jobs_status ON jobs(status, id);
CREATE INDEX jobs_session ON jobs(session_id, id);
CREATE UNIQUE INDEX jobs_one_active_per_session ON jobs(session_id) WHERE status IN ('queued', 'running');

-- A session's status follows its newest job: queued → analysing → analysed | failed.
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
