//! The embedded backend: one SQLite file under the data directory, WAL journal with
//! `synchronous = FULL`, so a committed transaction has been fsynced before the call returns.

use sqlx::SqlitePool;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use std::path::Path;
use std::time::Duration;

pub struct SqliteStore {
    pool: SqlitePool,
}

/// Written beside `caltag.db` once the database exists: from then on a missing or empty
/// database is damage (a lost volume, a truncated file), not a fresh start.
const MARKER: &str = "caltag.store";

impl SqliteStore {
    /// Opens (creating if needed) `dir/caltag.db`, checks it and applies the migrations.
    pub async fn open(dir: &Path) -> Result<SqliteStore, StoreError> {
        SqliteStore::open_with(dir, false).await
    }

    /// As [`SqliteStore::open`]; with `init`, a directory that held a database may start empty.
    /// Without it, an empty `caltag.db` or a missing one where the marker says one existed is
    /// refused, as is a database that fails SQLite's `quick_check`.
    pub async fn open_with(dir: &Path, init: bool) -> Result<SqliteStore, StoreError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| StoreError::Backend(format!("creating {}: {e}", dir.display())))?;
        let db = dir.join("caltag.db");
        let marker = dir.join(MARKER);
        let size = std::fs::metadata(&db).ok().map(|m| m.len());
        if !init {
            let damage = match size {
                Some(0) => Some("empty (0 bytes)"),
                None if marker.exists() => Some("missing"),
                _ => None,
            };
            if let Some(damage) = damage {
                return Err(StoreError::Corrupt(format!(
                    "{} is {damage}, but {} held a database: restore caltag.db (and caltag.db-wal \
                     if there is one) from a backup, or start with --init to begin an empty store",
                    db.display(),
                    dir.display()
                )));
            }
        }
        let opts = SqliteConnectOptions::new()
            .filename(&db)
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let damaged = |what: String| {
            StoreError::Corrupt(format!(
                "{} is damaged ({what}): restore it from a backup, or move it aside and start \
                 with --init to begin an empty store",
                db.display()
            ))
        };
        let pool = SqlitePoolOptions::new()
            .max_connections(4)
            .connect_with(opts)
            .await
            .map_err(|e| damaged(e.to_string()))?;
        let check: Vec<String> = sqlx::query_scalar("PRAGMA quick_check")
            .fetch_all(&pool)
            .await
            .map_err(|e| damaged(e.to_string()))?;
        if check.first().map(String::as_str) != Some("ok") {
            return Err(damaged(format!("quick_check: {}", check.join("; "))));
        }
        sqlx::migrate!("./migrations/sqlite")
            .run(&pool)
            .await
            .map_err(|e| StoreError::Backend(format!("migrations: {e}")))?;
        if !marker.exists() {
            std::fs::write(
                &marker,
                "caltag.db lives here; see README (Service, storage)\n",
            )
            .and_then(|()| std::fs::File::open(&marker)?.sync_all())
            .map_err(|e| StoreError::Backend(format!("writing {}: {e}", marker.display())))?;
        }
        Ok(SqliteStore { pool })
    }

    /// Flushes the WAL into the database file; for a clean shutdown.
    async fn shutdown(&self) {
        let _ = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
            .execute(&self.pool)
            .await;
        self.pool.close().await;
    }
}

// Seconds since the epoch by SQLite's clock, with sub-second resolution. No row lock: SQLite
// runs one writer at a time, so the fence's check and the insert cannot interleave with a
// takeover.
super::sql::sql_store!(
    SqliteStore,
    row = SqliteRow,
    now = "((julianday('now') - 2440587.5) * 86400.0)",
    lease_lock = ""
);
