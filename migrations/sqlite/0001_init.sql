-- Sessions, every detection (frame metadata, not the frame), correspondence overrides, solutions.
CREATE TABLE sessions (
    id          TEXT PRIMARY KEY,
    station     TEXT NOT NULL,
    vehicle     TEXT,
    config      TEXT NOT NULL,
    created_at  REAL NOT NULL
);
CREATE INDEX sessions_by_station ON sessions (station, created_at, id);

CREATE TABLE detections (
    id               INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id       TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    sensor           TEXT NOT NULL CHECK (sensor IN ('radar', 'lidar')),
    position         INTEGER,
    timestamp        REAL,
    received_at      REAL NOT NULL,
    found            INTEGER NOT NULL,
    x                REAL,
    y                REAL,
    detail           TEXT NOT NULL,
    frame            TEXT NOT NULL,
    idempotency_key  TEXT,
    UNIQUE (session_id, idempotency_key)
);
CREATE INDEX detections_by_session ON detections (session_id, id);

CREATE TABLE correspondence_overrides (
    session_id  TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    position    INTEGER NOT NULL,
    state       TEXT NOT NULL CHECK (state IN ('excluded', 'dropped')),
    PRIMARY KEY (session_id, position)
);

CREATE TABLE solutions (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id  TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    created_at  REAL NOT NULL,
    solution    TEXT NOT NULL
);
CREATE INDEX solutions_by_session ON solutions (session_id, id);
