//! Correspondences: one per position, explicit or found by stillness; exclude or drop one.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded, json_body};
use crate::session::model::{Override, Session};
use crate::session::pairing::{self, Correspondence};
use crate::store::Store;
use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use serde::Deserialize;

/// Correspondences of a session as pairing makes them now.
pub async fn correspondences(
    store: &dyn Store,
    session: &Session,
) -> Result<Vec<Correspondence>, ApiError> {
    let detections = store.list_detections(&session.id).await?;
    let overrides = store.list_overrides(&session.id).await?;
    Ok(pairing::correspondences(
        &detections,
        &overrides,
        &session.config.pairing,
    ))
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/correspondences",
    tag = "correspondences",
    params(("id" = String, Path, description = "Session id")),
    responses(
        (status = 200, description = "Explicit positions in order, then automatic ones in time order", body = Vec<Correspondence>),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn list_correspondences(
    State(s): State<AppState>,
    Loaded(session): Loaded,
) -> Result<Json<Vec<Correspondence>>, ApiError> {
    Ok(Json(correspondences(s.store.as_ref(), &session).await?))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchCorrespondence {
    /// Leave the position out of solves (true) or put it back (false).
    excluded: bool,
}

async fn find_position(
    s: &AppState,
    session: &Session,
    k: i64,
) -> Result<Correspondence, ApiError> {
    correspondences(s.store.as_ref(), session)
        .await?
        .into_iter()
        .find(|c| c.position == k)
        .ok_or_else(|| ApiError::not_found(format!("no correspondence at position {k}")))
}

#[utoipa::path(
    patch,
    path = "/v1/sessions/{id}/correspondences/{k}",
    tag = "correspondences",
    params(("id" = String, Path, description = "Session id"), ("k" = i64, Path, description = "Position")),
    request_body = PatchCorrespondence,
    responses(
        (status = 200, description = "The correspondence as it now is", body = Correspondence),
        (status = 400, description = "Malformed JSON or position", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session or position", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Body is not {\"excluded\": bool}", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn patch_correspondence(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    path: Result<Path<(String, i64)>, PathRejection>,
    body: Result<Json<PatchCorrespondence>, JsonRejection>,
) -> Result<Json<Correspondence>, ApiError> {
    let Path((_, k)) = path.map_err(|r| ApiError::malformed(r.body_text()))?;
    let req = json_body(body)?;
    find_position(&s, &session, k).await?;
    s.store
        .set_override(&session.id, k, req.excluded.then_some(Override::Excluded))
        .await?;
    find_position(&s, &session, k).await.map(Json)
}

#[utoipa::path(
    delete,
    path = "/v1/sessions/{id}/correspondences/{k}",
    tag = "correspondences",
    params(("id" = String, Path, description = "Session id"), ("k" = i64, Path, description = "Position")),
    responses(
        (status = 204, description = "Dropped: its detections no longer form a correspondence"),
        (status = 400, description = "Malformed position", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session or position", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn drop_correspondence(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    path: Result<Path<(String, i64)>, PathRejection>,
) -> Result<StatusCode, ApiError> {
    let Path((_, k)) = path.map_err(|r| ApiError::malformed(r.body_text()))?;
    find_position(&s, &session, k).await?;
    s.store
        .set_override(&session.id, k, Some(Override::Dropped))
        .await?;
    Ok(StatusCode::NO_CONTENT)
}
