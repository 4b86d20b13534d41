//! The SQL both backends share: every query and row decoding of the [`Store`](super::Store)
//! methods, written once and expanded per backend by [`sql_store!`], so that a fix to one
//! backend's semantics (idempotency, fencing, paging) cannot miss the other. A backend supplies
//! its pool, its row type, its connection setup, `shutdown`, and two dialect fragments: the
//! store's clock in seconds and the row lock taken on a lease while fencing a write.

use super::StoreError;

pub(super) fn backend(e: sqlx::Error) -> StoreError {
    StoreError::Backend(e.to_string())
}

pub(super) fn corrupt(what: &str, e: impl std::fmt::Display) -> StoreError {
    StoreError::Corrupt(format!("{what}: {e}"))
}

/// A detections query with every column the decoder reads (a literal: sqlx only takes static
/// SQL).
macro_rules! select_detections {
    ($tail:literal) => {
        concat!(
            "SELECT id, session_id, sensor, position, timestamp, received_at, x, y, detail, frame, idempotency_key FROM detections ",
            $tail
        )
    };
}
pub(super) use select_detections;

/// Implements [`Store`](super::Store) for `$store` (a struct with a `pool` field and an
/// `async fn shutdown(&self)`), whose rows are `$row`. `now` is an SQL expression of the
/// store's clock in seconds since the epoch (the database's, so replicas agree on lease
/// expiry); `lease_lock` is appended to the fence's lease lookup (PostgreSQL's `FOR SHARE`
/// keeps a takeover from committing between the check and the insert; SQLite serialises
/// writers anyway).
macro_rules! sql_store {
    ($store:ty, row = $row:ty, now = $now:literal, lease_lock = $lock:literal) => {
        use $crate::store::model::{
            DetectionDetail, DetectionRecord, FrameMeta, NewDetection, NewSession, Override,
            Sensor, Session, SessionConfig, SolutionRecord,
        };
        use $crate::store::sql::{backend, corrupt, select_detections};
        use $crate::store::{BoxFuture, Page, Store, StoreError, now_s};
        use sqlx::Row;

        fn session_from_row(row: &$row) -> Result<Session, StoreError> {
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

        fn detection_from_row(row: &$row) -> Result<DetectionRecord, StoreError> {
            let sensor: String = row.get("sensor");
            let detail: String = row.get("detail");
            let frame: String = row.get("frame");
            let (x, y): (Option<f64>, Option<f64>) = (row.get("x"), row.get("y"));
            let sensor = Sensor::parse(&sensor).ok_or_else(|| corrupt("sensor", &sensor))?;
            Ok(DetectionRecord {
                id: row.get("id"),
                session_id: row.get("session_id"),
                sensor,
                position: row.get("position"),
                timestamp_s: row.get("timestamp"),
                received_at_s: row.get("received_at"),
                xy_m: x.zip(y).map(|(x, y)| [x, y]),
                detail: DetectionDetail::stored(sensor, &detail)
                    .map_err(|e| corrupt("detection detail", e))?,
                frame: serde_json::from_str::<FrameMeta>(&frame)
                    .map_err(|e| corrupt("frame metadata", e))?,
                idempotency_key: row.get("idempotency_key"),
            })
        }

        impl $store {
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

        impl Store for $store {
            fn create_session(
                &self,
                new: NewSession,
            ) -> BoxFuture<'_, Result<Session, StoreError>> {
                Box::pin(async move {
                    let s = Session {
                        id: new.id.clone().unwrap_or_else($crate::store::new_id),
                        station: new.station,
                        vehicle: new.vehicle,
                        config: new.config,
                        created_at_s: now_s(),
                    };
                    let config = serde_json::to_string(&s.config)
                        .map_err(|e| corrupt("session config", e))?;
                    sqlx::query(
                        "INSERT INTO sessions (id, station, vehicle, config, created_at)
                         VALUES ($1, $2, $3, $4, $5)",
                    )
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

            fn get_session<'a>(
                &'a self,
                id: &'a str,
            ) -> BoxFuture<'a, Result<Session, StoreError>> {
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
                    // The cursor is the last item's (created_at, id): stable under concurrent
                    // inserts.
                    let (after_t, after_id) = match after {
                        Some(c) => $crate::store::parse_cursor(c)?,
                        None => (f64::NEG_INFINITY, String::new()),
                    };
                    let rows = sqlx::query(
                        "SELECT id, station, vehicle, config, created_at FROM sessions
                         WHERE ($1 IS NULL OR station = $1)
                           AND (created_at > $2 OR (created_at = $2 AND id > $3))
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
                        items.last().map($crate::store::cursor)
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
                    let detail = serde_json::to_string(&new.detail)
                        .map_err(|e| corrupt("detection detail", e))?;
                    let frame = serde_json::to_string(&new.frame)
                        .map_err(|e| corrupt("frame metadata", e))?;
                    let (x, y) = new.xy_m.map_or((None, None), |p| (Some(p[0]), Some(p[1])));
                    let (fence_station, fence_owner) = new
                        .fence
                        .as_ref()
                        .map_or((None, None), |f| (Some(&f.station), Some(&f.owner)));
                    let inserted = sqlx::query(concat!(
                        "INSERT INTO detections (session_id, sensor, position, timestamp, received_at, found, x, y, detail, frame, idempotency_key, region_maps)
                         SELECT $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $14
                         WHERE CAST($12 AS TEXT) IS NULL OR EXISTS (
                             SELECT 1 FROM station_leases
                             WHERE station = $12 AND owner = $13 AND expires_at > ",
                        $now,
                        $lock,
                        ")
                         ON CONFLICT (session_id, idempotency_key) DO NOTHING
                         RETURNING id"
                    ))
                    .bind(&new.session_id)
                    .bind(new.sensor.as_str())
                    .bind(new.position)
                    .bind(new.timestamp_s)
                    .bind(new.received_at_s.unwrap_or_else(now_s))
                    .bind(new.xy_m.is_some())
                    .bind(x)
                    .bind(y)
                    .bind(detail)
                    .bind(frame)
                    .bind(&new.idempotency_key)
                    .bind(fence_station)
                    .bind(fence_owner)
                    .bind(&new.region_maps)
                    .fetch_optional(&self.pool)
                    .await
                    .map_err(backend)?;
                    let row = if let Some(inserted) = inserted {
                        sqlx::query(select_detections!("WHERE id = $1"))
                            .bind(inserted.get::<i64, _>("id"))
                            .fetch_one(&self.pool)
                            .await
                            .map_err(backend)?
                    } else {
                        // Nothing inserted: a duplicate of a stored upload, or the fence held.
                        let lost =
                            || StoreError::LeaseLost(fence_station.cloned().unwrap_or_default());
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
                    let rows =
                        sqlx::query(select_detections!("WHERE session_id = $1 ORDER BY id"))
                            .bind(session_id)
                            .fetch_all(&self.pool)
                            .await
                            .map_err(backend)?;
                    rows.iter().map(detection_from_row).collect()
                })
            }

            fn region_maps<'a>(
                &'a self,
                session_id: &'a str,
                detection_id: i64,
            ) -> BoxFuture<'a, Result<Option<String>, StoreError>> {
                Box::pin(async move {
                    self.require_session(session_id).await?;
                    let row = sqlx::query(
                        "SELECT region_maps FROM detections WHERE session_id = $1 AND id = $2",
                    )
                    .bind(session_id)
                    .bind(detection_id)
                    .fetch_optional(&self.pool)
                    .await
                    .map_err(backend)?;
                    Ok(row.and_then(|r| r.get::<Option<String>, _>("region_maps")))
                })
            }

            fn set_override<'a>(
                &'a self,
                session_id: &'a str,
                position: i64,
                tag: usize,
                state: Option<Override>,
            ) -> BoxFuture<'a, Result<(), StoreError>> {
                let tag = i64::try_from(tag).unwrap_or(i64::MAX);
                Box::pin(async move {
                    self.require_session(session_id).await?;
                    match state {
                        Some(o) => {
                            let s = match o {
                                Override::Excluded => "excluded",
                                Override::Dropped => "dropped",
                            };
                            sqlx::query(
                                "INSERT INTO correspondence_overrides (session_id, position, tag, state)
                                 VALUES ($1, $2, $3, $4)
                                 ON CONFLICT (session_id, position, tag) DO UPDATE SET state = excluded.state",
                            )
                            .bind(session_id)
                            .bind(position)
                            .bind(tag)
                            .bind(s)
                            .execute(&self.pool)
                            .await
                            .map_err(backend)?;
                        }
                        None => {
                            sqlx::query(
                                "DELETE FROM correspondence_overrides
                                 WHERE session_id = $1 AND position = $2 AND tag = $3",
                            )
                            .bind(session_id)
                            .bind(position)
                            .bind(tag)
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
            ) -> BoxFuture<'a, Result<Vec<crate::store::OverrideRow>, StoreError>> {
                Box::pin(async move {
                    self.require_session(session_id).await?;
                    let rows = sqlx::query(
                        "SELECT position, tag, state FROM correspondence_overrides
                         WHERE session_id = $1 ORDER BY position, tag",
                    )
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
                            let tag: i64 = r.get("tag");
                            let tag = usize::try_from(tag)
                                .map_err(|_| corrupt("override tag", tag))?;
                            Ok((r.get("position"), tag, o))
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
                    let text =
                        serde_json::to_string(&solution).map_err(|e| corrupt("solution", e))?;
                    let r = sqlx::query(
                        "INSERT INTO solutions (session_id, created_at, solution)
                         VALUES ($1, $2, $3) RETURNING id",
                    )
                    .bind(session_id)
                    .bind(t)
                    .bind(text)
                    .fetch_one(&self.pool)
                    .await
                    .map_err(backend)?;
                    Ok(SolutionRecord {
                        id: r.get("id"),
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
                    let row = sqlx::query(
                        "SELECT id, session_id, created_at, solution FROM solutions
                         WHERE session_id = $1 ORDER BY id DESC LIMIT 1",
                    )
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
                            solution: serde_json::from_str(&text)
                                .map_err(|e| corrupt("solution", e))?,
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
                    // Racing replicas serialise on the row ON CONFLICT locks; each re-checks the
                    // WHERE against the winner's row, so one of them gets an expired lease.
                    let row = sqlx::query(concat!(
                        "INSERT INTO station_leases (station, owner, expires_at) VALUES ($1, $2, ",
                        $now,
                        " + $3)
                         ON CONFLICT (station) DO UPDATE SET owner = excluded.owner, expires_at = excluded.expires_at
                         WHERE station_leases.owner = excluded.owner OR station_leases.expires_at <= ",
                        $now,
                        " RETURNING owner"
                    ))
                    .bind(station)
                    .bind(owner)
                    .bind(ttl_s)
                    .fetch_optional(&self.pool)
                    .await
                    .map_err(backend)?;
                    Ok(row.is_some())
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
    };
}
pub(super) use sql_store;
