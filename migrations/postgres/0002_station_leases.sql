-- Which replica owns a station's Zenoh key space, until when (seconds since the epoch, by the
-- database's clock, so replicas' clocks never need to agree).
CREATE TABLE station_leases (
    station     TEXT PRIMARY KEY,
    owner       TEXT NOT NULL,
    expires_at  DOUBLE PRECISION NOT NULL
);
