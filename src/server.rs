//! `run(config, listener, shutdown)`: the service on an already bound listener, so tests can
//! start it on port 0.

use crate::api::http::{AppState, app};
use crate::api::zenoh::ZenohApi;
use crate::config::ServiceConfig;
use crate::session::manager::Manager;
use std::future::Future;
use std::sync::Arc;
use tokio::net::TcpListener;

#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Store(#[from] crate::store::StoreError),
    #[error("serving: {0}")]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Zenoh(#[from] crate::api::zenoh::ZenohError),
}

/// Serves until `shutdown` resolves, lets in-flight requests finish, then checkpoints the store.
pub async fn run(
    config: ServiceConfig,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServerError> {
    let store = crate::store::open(
        config.database_url.as_deref(),
        &config.data_dir,
        config.database_max_connections,
        config.init,
    )
    .await?;
    let manager = Arc::new(Manager::new(store.clone(), config.dsp_threads()));
    let state = AppState::new(manager.clone(), config.max_body_bytes)
        .with_body_budget(config.max_inflight_body_bytes())
        .with_tokens(&config.tokens);
    let zenoh = if config.zenoh.enabled {
        Some(ZenohApi::start(&config.zenoh, manager.clone(), config.max_body_bytes).await?)
    } else {
        None
    };
    tracing::info!(addr = %listener.local_addr()?, data = %config.data_dir.display(), zenoh = config.zenoh.enabled, "caltag serving");
    axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await?;
    if let Some(z) = zenoh {
        z.close().await;
    }
    manager.close();
    store.close().await;
    tracing::info!("caltag stopped; store flushed");
    Ok(())
}
