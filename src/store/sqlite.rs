//! The embedded backend: one SQLite file under the data directory, WAL journal with
//! `synchronous = FULL`, so a committed transaction has been fsynced before the call returns.

use super::{BoxFuture, Page, Store, StoreError, now_s};
use crate::session::model::{
    DetectionRecord, FrameMeta, NewDetection, NewSession, Override, Sensor, Session, SessionConfig,
    SolutionRecord,
};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::path::Path;
use std::time::Duration;

pub struct SqliteStore {
    pool: SqlitePool,
}

fn backend(e: sqlx::Error) -> StoreError {
    StoreError::Backend(e.to_string())
}

fn corrupt(what: &str, e: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt(format!("{what}: {e}"))
}

impl SqliteStore {
    /// Opens (creating if needed) `dir/caltag.db` and applies the migrations.
    pub async fn open(dir: &Path) -> Result<SqliteStore, StoreError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| StoreError::Backend(format!("creating {}: {e}", dir.display())))?;
        let opts = SqliteConnectOptions::new()
            .filename(dir.join("caltag.db"))
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(opts)
            .await
            .map_err(backend)?;
        sqlx::migrate!("./migrations/sqlite")
            .run(&pool)
            .await
            .map_err(|e| StoreError::Backend(format!("migrations: {e}")))?;
        Ok(SqliteStore { pool })
    }

    /// Flushes the WAL into the database file; for a clean shutdown.
    async fn shutdown(&self) {
        let _ = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&self.pool)
            .await;
        self.pool.close().await;
    }

    async fn session(&self, id: &str) -> Result<Session, StoreError> {
        let row = sqlx::query(
            "SELECT id, station, vehicle, config, created_at FROM sessions WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await
        .map_err(backend)?
        .ok_or_else(|| StoreError::SessionNotFound(id.to_string()))?;
        session_from_row(&row)
    }

    async fn require_session(&self, id: &str) -> Result<(), StoreError> {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM sessions WHERE id = $1")
            .bind(id)
            .fetch_one(&self.pool)
            .await
            .map_err(backend)?;
        if n == 0 {
            return Err(StoreError::SessionNotFound(id.to_string()));
        }
        Ok(())
    }
}

fn session_from_row(row: &sqlx::sqlite::SqliteRow) -> Result<Session, StoreError> {
    let config: String = row.get("config");
    Ok(Session {
        id: row.get("id"),
        station: row.get("station"),
        vehicle: row.get("vehicle"),
        config: serde_json::from_str::<SessionConfig>(&config)
            .map_err(|e| corrupt("session config", e))?,
        created_at_s: row.get("created_at"),
    })
}

fn detection_from_row(row: &sqlx::sqlite::SqliteRow) -> Result<DetectionRecord, StoreError> {
    let sensor: String = row.get("sensor");
    let detail: String = row.get("detail");
    let frame: String = row.get("frame");
    let (x, y): (Option<f64>, Option<f64>) = (row.get("x"), row.get("y"));
    Ok(DetectionRecord {
        id: row.get("id"),
        session_id: row.get("session_id"),
        sensor: Sensor::parse(&sensor).ok_or_else(|| corrupt("sensor", &sensor))?,
        position: row.get("position"),
        timestamp_s: row.get("timestamp"),
        received_at_s: row.get("received_at"),
        xy_m: x.zip(y).map(|(x, y)| [x, y]),
        detail: serde_json::from_str(&detail).map_err(|e| corrupt("detection detail", e))?,
        frame: serde_json::from_str::<FrameMeta>(&frame)
            .map_err(|e| corrupt("frame metadata", e))?,
    })
}

/// The store's clock in seconds since the epoch, with sub-second resolution (a literal macro:
/// sqlx only takes static SQL).
macro_rules! now_sql {
    () => {
        "((julianday('now') - 2440587.5) * 86400.0)"
    };
}

/// A detections query with every column `detection_from_row` reads (a literal: sqlx only takes
/// static SQL).
macro_rules! select_detections {
    ($tail:literal) => {
        concat!(
            "SELECT id, session_id, sensor, position, timestamp, received_at, x, y, detail, frame FROM detections ",
            $tail
        )
    };
}

impl Store for SqliteStore {
    fn create_session(&self, new: NewSession) -> BoxFuture<'_, Result<Session, StoreError>> {
        Box::pin(async move {
            let s = Session {
                id: new.id.clone().unwrap_or_else(super::new_id),
                station: new.station,
                vehicle: new.vehicle,
                config: new.config,
                created_at_s: now_s(),
            };
            let config =
                serde_json::to_string(&s.config).map_err(|e| corrupt("session config", e))?;
            sqlx::query("INSERT INTO sessions (id, station, vehicle, config, created_at) VALUES ($1, $2, $3, $4, $5)")
                .bind(&s.id)
                .bind(&s.station)
                .bind(&s.vehicle)
                .bind(config)
                .bind(s.created_at_s)
                .execute(&self.pool)
                .await
                .map_err(|e| match &e {
                    sqlx::Error::Database(d) if d.is_unique_violation() => {
                        StoreError::SessionExists(s.id.clone())
                    }
                    _ => backend(e),
                })?;
            Ok(s)
        })
    }

    fn get_session<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<Session, StoreError>> {
        Box::pin(self.session(id))
    }

    fn list_sessions<'a>(
        &'a self,
        station: Option<&'a str>,
        after: Option<&'a str>,
        limit: usize,
    ) -> BoxFuture<'a, Result<Page<Session>, StoreError>> {
        Box::pin(async move {
            let limit = limit.clamp(1, 1000);
            // The cursor is the last item's (created_at, id): stable under concurrent inserts.
            let (after_t, after_id) = match after {
                Some(c) => super::parse_cursor(c)?,
                None => (f64::NEG_INFINITY, String::new()),
            };
            let rows = sqlx::query(
                "SELECT id, station, vehicle, config, created_at FROM sessions
                 WHERE ($1 IS NULL OR station = $1) AND (created_at > $2 OR (created_at = $2 AND id > $3))
                 ORDER BY created_at, id LIMIT $4",
            )
            .bind(station)
            .bind(after_t)
            .bind(after_id)
            .bind(limit as i64 + 1)
            .fetch_all(&self.pool)
            .await
            .map_err(backend)?;
            let mut items = rows
                .iter()
                .map(session_from_row)
                .collect::<Result<Vec<_>, _>>()?;
            let next = if items.len() > limit {
                items.truncate(limit);
                items.last().map(super::cursor)
            } else {
                None
            };
            Ok(Page { items, next })
        })
    }

    fn delete_session<'a>(&'a self, id: &'a str) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            let r = sqlx::query("DELETE FROM sessions WHERE id = $1")
                .bind(id)
                .execute(&self.pool)
                .await
                .map_err(backend)?;
            if r.rows_affected() == 0 {
                return Err(StoreError::SessionNotFound(id.to_string()));
            }
            Ok(())
        })
    }

    fn add_detection(
        &self,
        new: NewDetection,
    ) -> BoxFuture<'_, Result<DetectionRecord, StoreError>> {
        Box::pin(async move {
            self.require_session(&new.session_id).await?;
            let detail =
                serde_json::to_string(&new.detail).map_err(|e| corrupt("detection detail", e))?;
            let frame =
                serde_json::to_string(&new.frame).map_err(|e| corrupt("frame metadata", e))?;
            let (x, y) = new.xy_m.map_or((None, None), |p| (Some(p[0]), Some(p[1])));
            let (fence_station, fence_owner) = new
                .fence
                .as_ref()
                .map_or((None, None), |f| (Some(&f.station), Some(&f.owner)));
            let inserted = sqlx::query(concat!(
                "INSERT INTO detections (session_id, sensor, position, timestamp, received_at, found, x, y, detail, frame, idempotency_key)
                 SELECT $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11
                 WHERE $12 IS NULL OR EXISTS (
                     SELECT 1 FROM station_leases
                     WHERE station = $12 AND owner = $13 AND expires_at > ",
                now_sql!(),
                ")
                 ON CONFLICT (session_id, idempotency_key) DO NOTHING"
            ))
            .bind(&new.session_id)
            .bind(new.sensor.as_str())
            .bind(new.position)
            .bind(new.timestamp_s)
            .bind(now_s())
            .bind(new.xy_m.is_some())
            .bind(x)
            .bind(y)
            .bind(detail)
            .bind(frame)
            .bind(&new.idempotency_key)
            .bind(fence_station)
            .bind(fence_owner)
            .execute(&self.pool)
            .await
            .map_err(backend)?;
            let row = if inserted.rows_affected() == 1 {
                sqlx::query(select_detections!("WHERE id = $1"))
                    .bind(inserted.last_insert_rowid())
                    .fetch_one(&self.pool)
                    .await
                    .map_err(backend)?
            } else {
                let lost = || StoreError::LeaseLost(fence_station.cloned().unwrap_or_default());
                let Some(key) = &new.idempotency_key else {
                    return Err(lost());
                };
                sqlx::query(select_detections!(
                    "WHERE session_id = $1 AND idempotency_key = $2"
                ))
                .bind(&new.session_id)
                .bind(key)
                .fetch_optional(&self.pool)
                .await
                .map_err(backend)?
                .ok_or_else(lost)?
            };
            detection_from_row(&row)
        })
    }

    fn list_detections<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Vec<DetectionRecord>, StoreError>> {
        Box::pin(async move {
            self.require_session(session_id).await?;
            let rows = sqlx::query(select_detections!("WHERE session_id = $1 ORDER BY id"))
                .bind(session_id)
                .fetch_all(&self.pool)
                .await
                .map_err(backend)?;
            rows.iter().map(detection_from_row).collect()
        })
    }

    fn set_override<'a>(
        &'a self,
        session_id: &'a str,
        position: i64,
        state: Option<Override>,
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            self.require_session(session_id).await?;
            match state {
                Some(o) => {
                    let s = match o {
                        Override::Excluded => "excluded",
                        Override::Dropped => "dropped",
                    };
                    sqlx::query(
                        "INSERT INTO correspondence_overrides (session_id, position, state) VALUES ($1, $2, $3)
                         ON CONFLICT (session_id, position) DO UPDATE SET state = excluded.state",
                    )
                    .bind(session_id)
                    .bind(position)
                    .bind(s)
                    .execute(&self.pool)
                    .await
                    .map_err(backend)?;
                }
                None => {
                    sqlx::query("DELETE FROM correspondence_overrides WHERE session_id = $1 AND position = $2")
                        .bind(session_id)
                        .bind(position)
                        .execute(&self.pool)
                        .await
                        .map_err(backend)?;
                }
            }
            Ok(())
        })
    }

    fn list_overrides<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Vec<(i64, Override)>, StoreError>> {
        Box::pin(async move {
            self.require_session(session_id).await?;
            let rows = sqlx::query("SELECT position, state FROM correspondence_overrides WHERE session_id = $1 ORDER BY position")
                .bind(session_id)
                .fetch_all(&self.pool)
                .await
                .map_err(backend)?;
            rows.iter()
                .map(|r| {
                    let state: String = r.get("state");
                    let o = match state.as_str() {
                        "excluded" => Override::Excluded,
                        "dropped" => Override::Dropped,
                        other => return Err(corrupt("override state", other)),
                    };
                    Ok((r.get("position"), o))
                })
                .collect()
        })
    }

    fn add_solution<'a>(
        &'a self,
        session_id: &'a str,
        solution: serde_json::Value,
    ) -> BoxFuture<'a, Result<SolutionRecord, StoreError>> {
        Box::pin(async move {
            self.require_session(session_id).await?;
            let t = now_s();
            let text = serde_json::to_string(&solution).map_err(|e| corrupt("solution", e))?;
            let r = sqlx::query(
                "INSERT INTO solutions (session_id, created_at, solution) VALUES ($1, $2, $3)",
            )
            .bind(session_id)
            .bind(t)
            .bind(text)
            .execute(&self.pool)
            .await
            .map_err(backend)?;
            Ok(SolutionRecord {
                id: r.last_insert_rowid(),
                session_id: session_id.to_string(),
                created_at_s: t,
                solution,
            })
        })
    }

    fn latest_solution<'a>(
        &'a self,
        session_id: &'a str,
    ) -> BoxFuture<'a, Result<Option<SolutionRecord>, StoreError>> {
        Box::pin(async move {
            self.require_session(session_id).await?;
            let row = sqlx::query("SELECT id, session_id, created_at, solution FROM solutions WHERE session_id = $1 ORDER BY id DESC LIMIT 1")
                .bind(session_id)
                .fetch_optional(&self.pool)
                .await
                .map_err(backend)?;
            row.map(|r| {
                let text: String = r.get("solution");
                Ok(SolutionRecord {
                    id: r.get("id"),
                    session_id: r.get("session_id"),
                    created_at_s: r.get("created_at"),
                    solution: serde_json::from_str(&text).map_err(|e| corrupt("solution", e))?,
                })
            })
            .transpose()
        })
    }

    fn acquire_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
        ttl_s: f64,
    ) -> BoxFuture<'a, Result<bool, StoreError>> {
        Box::pin(async move {
            let r = sqlx::query(concat!(
                "INSERT INTO station_leases (station, owner, expires_at) VALUES ($1, $2, ",
                now_sql!(),
                " + $3)
                 ON CONFLICT (station) DO UPDATE SET owner = excluded.owner, expires_at = excluded.expires_at
                 WHERE station_leases.owner = excluded.owner OR station_leases.expires_at <= ",
                now_sql!()
            ))
            .bind(station)
            .bind(owner)
            .bind(ttl_s)
            .execute(&self.pool)
            .await
            .map_err(backend)?;
            Ok(r.rows_affected() == 1)
        })
    }

    fn release_lease<'a>(
        &'a self,
        station: &'a str,
        owner: &'a str,
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            sqlx::query("DELETE FROM station_leases WHERE station = $1 AND owner = $2")
                .bind(station)
                .bind(owner)
                .execute(&self.pool)
                .await
                .map_err(backend)?;
            Ok(())
        })
    }

    fn close(&self) -> BoxFuture<'_, ()> {
        Box::pin(self.shutdown())
    }

    fn ping(&self) -> BoxFuture<'_, Result<(), StoreError>> {
        Box::pin(async move {
            sqlx::query("SELECT 1")
                .execute(&self.pool)
                .await
                .map_err(backend)?;
            Ok(())
        })
    }
}
