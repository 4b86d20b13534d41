//! Sessions: create, list (paginated, by station), read, delete.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Caller, Loaded, json_body};
pub use crate::session::manager::CreateSession;
use crate::store::model::Session;
use axum::Json;
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Query, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};

#[utoipa::path(
    post,
    path = "/v1/sessions",
    tag = "sessions",
    request_body(content = CreateSession, example = json!({
        "station": "eol-1",
        "vehicle": "WVW00000000000042",
        "radar": crate::radar::RadarConfig::paper(),
    })),
    responses(
        (status = 201, description = "The session, stored", body = Session, links(
            ("GetSession" = (operation_id = "get_session", parameters(("id" = "$response.body#/id")))),
            ("DeleteSession" = (operation_id = "delete_session", parameters(("id" = "$response.body#/id")))),
            ("UploadRadar" = (operation_id = "upload_radar", parameters(("id" = "$response.body#/id")))),
            ("UploadLidar" = (operation_id = "upload_lidar", parameters(("id" = "$response.body#/id")))),
            ("ListDetections" = (operation_id = "list_detections", parameters(("id" = "$response.body#/id")))),
            ("ListCorrespondences" = (operation_id = "list_correspondences", parameters(("id" = "$response.body#/id")))),
            ("Solve" = (operation_id = "solve", parameters(("id" = "$response.body#/id")))),
            ("GetExtrinsics" = (operation_id = "get_extrinsics", parameters(("id" = "$response.body#/id")))),
        )),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 401, description = "Tokens are on and none (or an unknown one) was sent", body = ErrorBody),
        (status = 403, description = "The token belongs to another station", body = ErrorBody),
        (status = 409, description = "The chosen `id` is taken", body = ErrorBody),
        (status = 413, description = "Body over the limit", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Invalid configuration (`invalid_config`) or body (`invalid_body`)", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn create_session(
    State(s): State<AppState>,
    axum::Extension(caller): axum::Extension<Caller>,
    body: Result<Json<CreateSession>, JsonRejection>,
) -> Result<(StatusCode, Json<Session>), ApiError> {
    let req = json_body(body)?;
    if let Some(st) = &caller.0
        && *st != req.station
    {
        return Err(ApiError::forbidden(format!(
            "this token belongs to station `{st}`, not `{}`",
            req.station
        )));
    }
    Ok((StatusCode::CREATED, Json(s.manager.create(req).await?)))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Only this station's sessions (with tokens on, always the caller's).
    station: Option<String>,
    /// The `next` cursor of the previous page.
    after: Option<String>,
    /// Page size, 1–1000 (default 100).
    #[param(minimum = 1, maximum = 1000)]
    limit: Option<usize>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct SessionPage {
    /// Oldest first.
    items: Vec<Session>,
    /// Cursor of the next page; absent on the last.
    next: Option<String>,
}

#[utoipa::path(
    get,
    path = "/v1/sessions",
    tag = "sessions",
    params(ListQuery),
    responses(
        (status = 200, description = "One page of sessions", body = SessionPage),
        (status = 400, description = "Malformed query", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Asked for another station's sessions", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn list_sessions(
    State(s): State<AppState>,
    axum::Extension(caller): axum::Extension<Caller>,
    query: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Json<SessionPage>, ApiError> {
    let Query(q) = query.map_err(|r| ApiError::malformed(r.body_text()))?;
    let station = match (&caller.0, q.station) {
        (Some(own), Some(asked)) if *own != asked => {
            return Err(ApiError::forbidden(format!(
                "this token belongs to station `{own}`"
            )));
        }
        (Some(own), _) => Some(own.clone()),
        (None, asked) => asked,
    };
    let page = s
        .manager
        .store()
        .list_sessions(
            station.as_deref(),
            q.after.as_deref().filter(|c| !c.is_empty()),
            match q.limit {
                None => 100,
                Some(n @ 1..=1000) => n,
                Some(n) => {
                    return Err(ApiError::malformed(format!(
                        "`limit` must be 1–1000, not {n}"
                    )));
                }
            },
        )
        .await?;
    Ok(Json(SessionPage {
        items: page.items,
        next: page.next,
    }))
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}",
    tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "The session", body = Session),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn get_session(Loaded(session): Loaded) -> Json<Session> {
    Json(session)
}

#[utoipa::path(
    delete,
    path = "/v1/sessions/{id}",
    tag = "sessions",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 204, description = "Deleted with everything recorded in it"),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn delete_session(
    State(s): State<AppState>,
    Loaded(session): Loaded,
) -> Result<StatusCode, ApiError> {
    s.manager.delete(&session.id).await?;
    Ok(StatusCode::NO_CONTENT)
}
