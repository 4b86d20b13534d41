-- Which replica owns a station's Zenoh key space, until when (seconds since the epoch). The
-- embedded store has one process, so its leases only matter for parity with PostgreSQL.
CREATE TABLE station_leases (
    station     TEXT PRIMARY KEY,
    owner       TEXT NOT NULL,
    expires_at  REAL NOT NULL
);
