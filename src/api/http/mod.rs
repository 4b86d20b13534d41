//! The REST API under `/v1`, built by [`app`] so tests can drive it with `oneshot`.

mod correspondences;
pub mod error;
mod extrinsics;
pub mod live;
pub mod openapi;
mod sessions;
mod solve;
mod ui;
mod uploads;

use crate::session::error::ErrorCode;
use crate::session::manager::Manager;
use crate::store::model::Session;
use axum::extract::rejection::JsonRejection;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, patch, post};
use axum::{Json, Router};
use error::ApiError;
use std::collections::BTreeMap;
use std::sync::Arc;

/// Longest an upload waits for room in the body budget.
pub const BUDGET_WAIT: std::time::Duration = std::time::Duration::from_secs(30);

/// Room for request bodies in memory, in KiB (see `max_inflight_body_bytes`).
#[derive(Clone)]
struct BodyBudget {
    permits: Arc<tokio::sync::Semaphore>,
    kib: usize,
    /// Requests waiting for room now (this state's own count; the gauge is process-wide).
    waiting: Arc<std::sync::atomic::AtomicUsize>,
}

impl BodyBudget {
    /// `bytes`, but never less than one body of `max_body_bytes`, so every body can be read.
    fn new(bytes: usize, max_body_bytes: usize) -> BodyBudget {
        let kib = bytes.max(max_body_bytes).div_ceil(1024);
        BodyBudget {
            permits: Arc::new(tokio::sync::Semaphore::new(kib)),
            kib,
            waiting: Arc::default(),
        }
    }
}

/// Counts one waiter for as long as it lives.
struct Waiting<'a>(&'a std::sync::atomic::AtomicUsize);

impl<'a> Waiting<'a> {
    fn enter(n: &'a std::sync::atomic::AtomicUsize) -> Waiting<'a> {
        n.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Waiting(n)
    }
}

impl Drop for Waiting<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

/// Shared by every request.
#[derive(Clone)]
pub struct AppState {
    pub manager: Arc<Manager>,
    pub max_body_bytes: usize,
    body_budget: BodyBudget,
    body_timeouts: BodyTimeouts,
    /// (bearer token, station); empty: no authentication.
    tokens: Arc<Vec<(String, String)>>,
}

impl AppState {
    pub fn new(manager: Arc<Manager>, max_body_bytes: usize) -> AppState {
        // Installed before the first request, so nothing is counted into the void.
        crate::telemetry::handle();
        AppState {
            manager,
            max_body_bytes,
            body_budget: BodyBudget::new(max_body_bytes.saturating_mul(4), max_body_bytes),
            body_timeouts: BodyTimeouts::default(),
            tokens: Arc::new(Vec::new()),
        }
    }

    pub fn with_body_timeouts(mut self, t: BodyTimeouts) -> AppState {
        self.body_timeouts = t;
        self
    }

    /// At most `bytes` of request bodies in memory at once (at least one largest body).
    pub fn with_body_budget(mut self, bytes: usize) -> AppState {
        self.body_budget = BodyBudget::new(bytes, self.max_body_bytes);
        self
    }

    /// Room left in the body budget (bytes) and how many requests are waiting for room now (or
    /// taking it).
    pub fn body_budget_now(&self) -> (usize, usize) {
        (
            self.body_budget.permits.available_permits() * 1024,
            self.body_budget
                .waiting
                .load(std::sync::atomic::Ordering::SeqCst),
        )
    }

    /// Waits until `bytes` more of request body fit in memory, at most [`BUDGET_WAIT`] (then 503
    /// with `Retry-After`).
    pub(crate) async fn reserve_body(&self, bytes: usize) -> Result<BodyPermit, ApiError> {
        let kib = self.budget_kib(bytes)?;
        let _waiting = crate::telemetry::Gauge::body_waiting();
        let _counted = Waiting::enter(&self.body_budget.waiting);
        let acquire = self.body_budget.permits.clone().acquire_many_owned(kib);
        match tokio::time::timeout(BUDGET_WAIT, acquire).await {
            Ok(Ok(p)) => Ok(BodyPermit(p)),
            Ok(Err(_)) => Err(ApiError::unavailable("shutting down")),
            Err(_) => Err(ApiError::unavailable(format!(
                "no room for {bytes} bytes in the in-flight body budget within {} s; retry",
                BUDGET_WAIT.as_secs()
            ))),
        }
    }

    /// Room for `bytes` more now, or 503: for a request that already holds room, so that
    /// requests never wait on one another while each holds part of the budget.
    pub(crate) fn try_reserve_body(&self, bytes: usize) -> Result<BodyPermit, ApiError> {
        let kib = self.budget_kib(bytes)?;
        self.body_budget
            .permits
            .clone()
            .try_acquire_many_owned(kib)
            .map(BodyPermit)
            .map_err(|_| {
                ApiError::unavailable(format!(
                    "no room for {bytes} more bytes in the in-flight body budget; retry"
                ))
            })
    }

    fn budget_kib(&self, bytes: usize) -> Result<u32, ApiError> {
        let kib = bytes.div_ceil(1024).clamp(1, self.body_budget.kib);
        u32::try_from(kib).map_err(|_| ApiError::too_large("body too large"))
    }

    /// Station tokens (station → token); with any, every `/v1` request needs a bearer token
    /// and a station sees only its own sessions.
    pub fn with_tokens(mut self, tokens: &BTreeMap<String, String>) -> AppState {
        self.tokens = Arc::new(
            tokens
                .iter()
                .map(|(station, token)| (token.clone(), station.clone()))
                .collect(),
        );
        self
    }

    /// The station whose token this is. Every token is compared, each in time independent of
    /// where the bytes differ, so the answer's timing tells nothing about any token.
    fn station_of(&self, presented: &str) -> Option<String> {
        let mut found = None;
        for (token, station) in self.tokens.iter() {
            if constant_time_eq(token.as_bytes(), presented.as_bytes()) {
                found = Some(station.clone());
            }
        }
        found
    }
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = u8::from(a.len() != b.len());
    for i in 0..a.len().max(b.len()) {
        diff |= a.get(i).copied().unwrap_or(0) ^ b.get(i).copied().unwrap_or(0xff);
    }
    std::hint::black_box(diff) == 0
}

/// The credentials of `Authorization: Bearer <token>`; the scheme is case-insensitive.
fn bearer(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim().split_once(char::is_whitespace)?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim())
        .filter(|t| !t.is_empty())
}

/// Room reserved for one request body; released when dropped.
pub(crate) struct BodyPermit(tokio::sync::OwnedSemaphorePermit);

impl BodyPermit {
    fn grow(&mut self, more: BodyPermit) {
        self.0.merge(more.0);
    }
}

/// How long a request body may stall and take in all: a client that stops sending, or trickles,
/// gives its room in the body budget back when they run out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyTimeouts {
    /// Longest wait for the next bytes of a body.
    pub stall: std::time::Duration,
    /// Longest time from the first wait to the last byte.
    pub total: std::time::Duration,
}

impl Default for BodyTimeouts {
    fn default() -> Self {
        BodyTimeouts {
            stall: std::time::Duration::from_secs(30),
            total: std::time::Duration::from_secs(120),
        }
    }
}

/// The authenticated station, when tokens are configured.
#[derive(Debug, Clone)]
pub(crate) struct Caller(pub(crate) Option<String>);

/// Authentication and per-station isolation for every `/v1` route.
async fn authorize(
    State(s): State<AppState>,
    mut req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let path = req.uri().path().to_string();
    if s.tokens.is_empty() || !path.starts_with("/v1/") {
        req.extensions_mut().insert(Caller(None));
        return next.run(req).await;
    }
    let token = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer);
    let Some(station) = token.and_then(|t| s.station_of(t)) else {
        return ApiError::unauthorized(
            "a valid `Authorization: Bearer <station token>` is required",
        )
        .into_response();
    };
    let id = path
        .strip_prefix("/v1/sessions/")
        .and_then(|rest| rest.split('/').next());
    if let Some(id) = id {
        // Only an unknown session goes on without the check (its handler answers 404); a store
        // that cannot answer now fails the request rather than skip the station check.
        match s.manager.session(id).await {
            Ok(session) if session.station != station => {
                return ApiError::forbidden(format!("session {id} belongs to another station"))
                    .into_response();
            }
            Ok(session) => {
                req.extensions_mut().insert(session);
            }
            Err(crate::session::manager::SessionError::Store(
                crate::store::StoreError::SessionNotFound(_),
            )) => {}
            Err(e) => return ApiError::from(e).into_response(),
        }
    }
    req.extensions_mut().insert(Caller(Some(station)));
    next.run(req).await
}

/// The session named by the path, loaded once per request (by [`authorize`] when tokens are on).
pub struct Loaded(pub Session);

impl axum::extract::FromRequestParts<AppState> for Loaded {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        s: &AppState,
    ) -> Result<Loaded, ApiError> {
        if let Some(session) = parts.extensions.get::<Session>() {
            return Ok(Loaded(session.clone()));
        }
        let id = parts
            .uri
            .path()
            .strip_prefix("/v1/sessions/")
            .and_then(|rest| rest.split('/').next())
            .ok_or_else(|| ApiError::internal("route without a session id"))?;
        Ok(Loaded(s.manager.session(id).await?))
    }
}

pub fn app(state: AppState) -> Router {
    let limit = state.max_body_bytes;
    Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/metrics", get(metrics))
        .route(
            "/v1/sessions",
            post(sessions::create_session).get(sessions::list_sessions),
        )
        .route(
            "/v1/sessions/{id}",
            get(sessions::get_session).delete(sessions::delete_session),
        )
        .route("/v1/sessions/{id}/radar", post(uploads::upload_radar))
        .route("/v1/sessions/{id}/lidar", post(uploads::upload_lidar))
        .route(
            "/v1/sessions/{id}/detections",
            get(uploads::list_detections),
        )
        .route(
            "/v1/sessions/{id}/correspondences",
            get(correspondences::list_correspondences),
        )
        .route(
            "/v1/sessions/{id}/correspondences/{k}",
            patch(correspondences::patch_correspondence)
                .delete(correspondences::drop_correspondence),
        )
        .route(
            "/v1/sessions/{id}/detections/{n}/map",
            get(live::region_map),
        )
        .route("/v1/sessions/{id}/events", get(live::events))
        .route("/v1/sessions/{id}/coverage", get(live::coverage))
        .route("/ui", get(ui::index))
        .route("/ui/sessions/{id}", get(ui::session))
        .route("/ui/assets/{file}", get(ui::asset))
        .route("/v1/sessions/{id}/solve", post(solve::solve))
        .route(
            "/v1/sessions/{id}/extrinsics",
            get(extrinsics::get_extrinsics),
        )
        .route(
            "/v1/sessions/{id}/extrinsics/yaml",
            get(extrinsics::get_yaml),
        )
        .route(
            "/v1/sessions/{id}/extrinsics/urdf",
            get(extrinsics::get_urdf),
        )
        .route("/v1/sessions/{id}/extrinsics/tf", get(extrinsics::get_tf))
        .route(
            "/v1/sessions/{id}/extrinsics/tf-params",
            get(extrinsics::get_tf_params),
        )
        .route(
            "/v1/sessions/{id}/extrinsics/autoware",
            get(extrinsics::get_autoware),
        )
        .merge(
            utoipa_swagger_ui::SwaggerUi::new("/docs")
                .url("/openapi.json", openapi::ApiDoc::openapi_doc()),
        )
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async {
            ApiError::method_not_allowed("this route does not take that method")
        })
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            authorize,
        ))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            panic_response,
        ))
        .route_layer(axum::middleware::from_fn(log_request))
        .layer(DefaultBodyLimit::max(limit))
        .with_state(state)
}

/// One structured log line per request.
async fn log_request(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let (method, path) = (req.method().clone(), req.uri().path().to_string());
    // The route template, not the path: one series per route, not per session.
    let route = req
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map_or("unmatched", |m| m.as_str())
        .to_string();
    let start = std::time::Instant::now();
    let resp = next.run(req).await;
    let seconds = start.elapsed().as_secs_f64();
    let status = resp.status().as_u16();
    crate::telemetry::request(method.as_str(), &route, status, seconds);
    let path = crate::telemetry::clip(&path);
    tracing::info!(%method, %path, status, ms = seconds * 1e3, "request");
    resp
}

#[derive(serde::Serialize, utoipa::ToSchema)]
pub struct Status {
    /// `ok` (alive) or `ready` (the store answers).
    pub status: String,
}

#[utoipa::path(
    get,
    path = "/healthz",
    tag = "operations",
    responses((status = 200, description = "The process is up", body = Status)),
)]
pub async fn healthz() -> Json<Status> {
    Json(Status {
        status: "ok".into(),
    })
}

#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses((status = 200, description = "Prometheus text exposition: requests, latencies, detections by outcome, DSP queue depth, store errors", body = String, content_type = "text/plain")),
)]
pub async fn metrics() -> Response {
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        crate::telemetry::render(),
    )
        .into_response()
}

/// A panicking handler answers 500 in the API's error shape; the server stays up.
pub fn panic_response(err: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let what = err
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| err.downcast_ref::<&str>().copied())
        .unwrap_or("unknown panic");
    tracing::error!(panic = %crate::telemetry::clip(what), "handler panicked");
    ApiError::internal("the request failed inside the service; it has been logged").into_response()
}

#[utoipa::path(
    get,
    path = "/readyz",
    tag = "operations",
    responses(
        (status = 200, description = "The store answers", body = Status),
        (status = 503, description = "The store does not answer", body = error::ErrorBody),
    ),
)]
pub async fn readyz(State(s): State<AppState>) -> Result<Json<Status>, ApiError> {
    s.manager.ping().await?;
    Ok(Json(Status {
        status: "ready".into(),
    }))
}

pub(crate) fn json_body<T>(body: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|Json(v)| v).map_err(|r| match r.status() {
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ApiError::unsupported_media(r.body_text()),
        StatusCode::PAYLOAD_TOO_LARGE => ApiError::too_large(r.body_text()),
        StatusCode::UNPROCESSABLE_ENTITY => {
            ApiError::unprocessable(ErrorCode::InvalidBody, r.body_text())
        }
        _ => ApiError::malformed(r.body_text()),
    })
}
