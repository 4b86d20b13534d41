//! The fleet backend: a shared PostgreSQL, so any number of replicas serve any session. A
//! call returns after its transaction committed (PostgreSQL's default `synchronous_commit`
//! flushes the WAL first); the unique (session, idempotency key) constraint makes a retried or
//! concurrent duplicate upload one row, whichever replica it reached.

use sqlx::PgPool;
use sqlx::postgres::{PgPoolOptions, PgRow};
use std::time::Duration;

pub struct PostgresStore {
    pool: PgPool,
}

impl PostgresStore {
    /// Connects to `url` (`postgres://user@host:port/db`) with a pool of `max_connections`
    /// and applies the migrations (concurrent replicas serialise on sqlx's migration lock).
    pub async fn connect(url: &str, max_connections: u32) -> Result<PostgresStore, StoreError> {
        let pool = PgPoolOptions::new()
            .max_connections(max_connections.max(1))
            .acquire_timeout(Duration::from_secs(10))
            .connect(url)
            .await
            .map_err(|e| StoreError::Backend(format!("connecting to PostgreSQL: {e}")))?;
        sqlx::migrate!("./migrations/postgres")
            .run(&pool)
            .await
            .map_err(|e| StoreError::Backend(format!("migrations: {e}")))?;
        Ok(PostgresStore { pool })
    }

    async fn shutdown(&self) {
        self.pool.close().await;
    }
}

// The wall clock (`clock_timestamp()`, not the transaction's start, which a long transaction
// would hold back). FOR SHARE holds the lease row until the fenced insert commits, so a
// takeover (an UPDATE of that row) cannot commit in between.
super::sql::sql_store!(
    PostgresStore,
    row = PgRow,
    now = "extract(epoch FROM clock_timestamp())",
    lease_lock = " FOR SHARE"
);
