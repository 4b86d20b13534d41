//! What a live view needs beyond the records: change notices as server-sent events, each radar
//! detection's region map, and the coverage of the field of view with where to go next.

use super::correspondences::TagQuery;
use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded};
use crate::calib::evaluate::{Sector, sectors};
use crate::radar::tag::RegionMap;
use crate::session::events::{EventKind, SessionEvent};
use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::stream::{self, Stream};
use serde::Serialize;
use std::convert::Infallible;
use std::time::Duration;
use tokio::sync::broadcast::error::RecvError;

/// One server-sent event as it crosses the wire (the document's schema of the stream's
/// messages; the stream writes these two fields itself).
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct StreamEvent {
    /// The event's name.
    pub event: EventKind,
    /// A `SessionEvent` as JSON, whose `kind` is `event`.
    #[schema(content_media_type = "application/json")]
    pub data: String,
}

/// Open event streams per replica at most; more answer 503 (each holds a connection and a
/// place in the notice channel).
pub const MAX_STREAMS: usize = 64;

/// A comment line this often keeps proxies from closing an idle stream.
const KEEP_ALIVE: Duration = Duration::from_secs(15);

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/events",
    tag = "live",
    params(("id" = String, Path, description = "Session id")),
    description = "Server-sent events (`text/event-stream`), one per change of the session once it is durable: `detection` (a frame or scan stored, found or not; `detection_id`, `sensor`), `correspondence` (one excluded, re-included or dropped), `solution` (a solve stored). Each event's data is a `SessionEvent` whose `kind` is the event's name; fetch what changed through the other routes. The first event, `ready`, says the subscription is in place. `resync` means notices were missed (the client fell behind): reload everything. Only this replica's changes are sent. The stream ends when the service stops.",
    responses(
        (status = 200, description = "The event stream", content_type = "text/event-stream", body = StreamEvent),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 503, description = "`unavailable`: too many open streams", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn events(State(s): State<AppState>, Loaded(session): Loaded) -> Response {
    if s.manager.watchers() >= MAX_STREAMS {
        return ApiError::unavailable(format!(
            "{MAX_STREAMS} event streams are open on this replica; retry later"
        ))
        .into_response();
    }
    let rx = s.manager.subscribe();
    let closing = s.manager.closing();
    let id = session.id;
    let own = |kind: EventKind| {
        Event::default()
            .event(kind.as_str())
            .json_data(SessionEvent {
                session_id: String::new(),
                kind,
                detection_id: None,
                sensor: None,
            })
            .expect("a notice serialises")
    };
    let ready = own(EventKind::Ready);
    let notices = stream::unfold(
        (rx, closing, id),
        move |(mut rx, mut closing, id)| async move {
            loop {
                if *closing.borrow() {
                    return None;
                }
                let next = tokio::select! {
                    r = rx.recv() => r,
                    _ = closing.changed() => return None,
                };
                let event = match next {
                    Ok(e) if e.session_id == id => Event::default()
                        .event(e.kind.as_str())
                        .json_data(&e)
                        .unwrap_or_else(|_| own(EventKind::Resync)),
                    Ok(_) => continue,
                    Err(RecvError::Lagged(_)) => own(EventKind::Resync),
                    Err(RecvError::Closed) => return None,
                };
                return Some((Ok::<Event, Infallible>(event), (rx, closing, id)));
            }
        },
    );
    let all = stream::once(async move { Ok(ready) });
    let body: std::pin::Pin<Box<dyn Stream<Item = Result<Event, Infallible>> + Send>> =
        Box::pin(futures_util::StreamExt::chain(all, notices));
    Sse::new(body)
        .keep_alive(KeepAlive::new().interval(KEEP_ALIVE))
        .into_response()
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/detections/{n}/map",
    tag = "live",
    params(("id" = String, Path, description = "Session id"), ("n" = i64, Path, description = "The radar detection's id"), TagQuery),
    description = "The range–Doppler region a radar detection was searched in, pooled to at most 64 × 64 cells (JSON under 64 KB), with the search outline and the harmonics found: what the dashboard draws.",
    responses(
        (status = 200, description = "The tag's map", body = RegionMap),
        (status = 400, description = "Malformed path or query", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session, no such detection, or one without a map (a LiDAR scan, a lost sample, a tag the config does not have)", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn region_map(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    path: Result<Path<(String, i64)>, PathRejection>,
    query: Result<Query<TagQuery>, QueryRejection>,
) -> Result<Json<RegionMap>, ApiError> {
    let Path((_, n)) = path.map_err(|r| ApiError::malformed(r.body_text()))?;
    let tag = super::correspondences::tag_of(query)?;
    let text = s.manager.region_maps(&session, n).await?.ok_or_else(|| {
        ApiError::not_found(format!(
            "detection {n} of session {} has no region map (not a stored radar detection)",
            session.id
        ))
    })?;
    let maps: Vec<RegionMap> = s
        .manager
        .run_dsp(move || serde_json::from_str(&text))
        .await?
        .map_err(|e| ApiError::internal(format!("stored region map unreadable: {e}")))?;
    maps.into_iter()
        .find(|m| m.tag == tag)
        .map(Json)
        .ok_or_else(|| ApiError::not_found(format!("detection {n} has no map of tag {tag}")))
}

/// The field of view's nine sectors with the usable correspondences in each, and the one to
/// fill next.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Coverage {
    /// Near, mid, far (thirds of `solver.max_range_m`) by right, centre, left (beyond ±20°).
    pub sectors: Vec<Sector>,
    /// The emptiest sector (the first of equals in the order near, mid, far; right, centre,
    /// left), where the tag should stand next; `None` once every sector holds two.
    pub next: Option<Sector>,
    /// Usable correspondences (radar side found, not excluded), over all tags.
    pub positions: usize,
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/coverage",
    tag = "live",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "Correspondences per sector and where to place the tag next (radar frame)", body = Coverage),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn coverage(
    State(s): State<AppState>,
    Loaded(session): Loaded,
) -> Result<Json<Coverage>, ApiError> {
    let all = s.manager.correspondences(&session).await?;
    let radar: Vec<[f64; 2]> = all
        .iter()
        .filter(|c| !c.excluded && c.lidar.is_some())
        .filter_map(|c| c.radar.as_ref().map(|r| [r.x_m, r.y_m]))
        .collect();
    let sectors = sectors(radar.iter().copied(), session.config.solver.max_range_m);
    let next = sectors
        .iter()
        .filter(|s| s.count < 2)
        .min_by_key(|s| s.count)
        .cloned();
    Ok(Json(Coverage {
        sectors,
        next,
        positions: radar.len(),
    }))
}
