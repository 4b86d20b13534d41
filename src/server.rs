//! `run(config, listener, shutdown)`: the service on an already bound listener, so tests can
//! start it on port 0.

use crate::api::http::{AppState, app};
use crate::api::zenoh::ZenohApi;
use crate::config::ServiceConfig;
use crate::session::manager::Manager;
use hyper_util::rt::{TokioExecutor, TokioIo, TokioTimer};
use hyper_util::server::conn::auto::Builder;
use hyper_util::server::graceful::GracefulShutdown;
use hyper_util::service::TowerToHyperService;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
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
        .with_body_timeouts(crate::api::http::BodyTimeouts {
            stall: Duration::from_secs_f64(config.body_stall_timeout_s),
            total: Duration::from_secs_f64(config.body_timeout_s),
        })
        .with_tokens(&config.tokens);
    let zenoh = if config.zenoh.enabled {
        Some(ZenohApi::start(&config.zenoh, manager.clone(), config.max_body_bytes).await?)
    } else {
        None
    };
    tracing::info!(addr = %listener.local_addr()?, data = %config.data_dir.display(), zenoh = config.zenoh.enabled, "caltag serving");
    let streams = manager.clone();
    let shutdown = async move {
        shutdown.await;
        streams.end_streams();
    };
    serve(listener, app(state), &config, shutdown).await;
    if let Some(z) = zenoh {
        z.close().await;
    }
    manager.close();
    store.close().await;
    tracing::info!("caltag stopped; store flushed");
    Ok(())
}

/// Accepts connections until `shutdown`, then lets open ones finish their requests. A
/// connection must send a request's headers within `header_timeout_s`, counted from when it
/// opens or goes idle after a response, so a client that connects and says nothing, or keeps
/// an idle connection, is closed.
async fn serve(
    listener: TcpListener,
    app: axum::Router,
    config: &ServiceConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) {
    let mut builder = Builder::new(TokioExecutor::new());
    builder
        .http1()
        .timer(TokioTimer::new())
        .header_read_timeout(Duration::from_secs_f64(config.header_timeout_s));
    builder
        .http2()
        .timer(TokioTimer::new())
        .keep_alive_interval(Duration::from_secs_f64(config.header_timeout_s))
        .keep_alive_timeout(Duration::from_secs_f64(config.header_timeout_s));
    let graceful = GracefulShutdown::new();
    tokio::pin!(shutdown);
    loop {
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    tracing::warn!(error = %e, "accepting a connection");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let service = TowerToHyperService::new(app.clone());
        let connection = builder
            .serve_connection_with_upgrades(TokioIo::new(stream), service)
            .into_owned();
        let connection = graceful.watch(connection);
        tokio::spawn(async move {
            if let Err(e) = connection.await {
                tracing::debug!(error = %e, "connection closed");
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
}
