-- Sessions, every detection (frame metadata, not the frame), correspondence overrides, solutions.
-- The same tables as migrations/sqlite/0001_init.sql, in PostgreSQL's types.
CREATE TABLE sessions (
    id          TEXT PRIMARY KEY,
    station     TEXT NOT NULL,
    vehicle     TEXT,
    config      TEXT NOT NULL,
    created_at  DOUBLE PRECISION NOT NULL
);
CREATE INDEX sessions_by_station ON sessions (station, created_at, id);
CREATE INDEX sessions_by_time ON sessions (created_at, id);

CREATE TABLE detections (
    id               BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    session_id       TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    sensor           TEXT NOT NULL CHECK (sensor IN ('radar', 'lidar')),
    position         BIGINT,
    timestamp        DOUBLE PRECISION,
    received_at      DOUBLE PRECISION NOT NULL,
    found            BOOLEAN NOT NULL,
    x                DOUBLE PRECISION,
    y                DOUBLE PRECISION,
    detail           TEXT NOT NULL,
    frame            TEXT NOT NULL,
    idempotency_key  TEXT,
    UNIQUE (session_id, idempotency_key)
);
CREATE INDEX detections_by_session ON detections (session_id, id);

CREATE TABLE correspondence_overrides (
    session_id  TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    position    BIGINT NOT NULL,
    state       TEXT NOT NULL CHECK (state IN ('excluded', 'dropped')),
    PRIMARY KEY (session_id, position)
);

CREATE TABLE solutions (
    id          BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
    session_id  TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
    created_at  DOUBLE PRECISION NOT NULL,
    solution    TEXT NOT NULL
);
CREATE INDEX solutions_by_session ON solutions (session_id, id);
