//! Correspondences: one per position and tag, explicit or found by stillness; exclude or drop
//! one.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded, json_body};
use crate::session::pairing::Correspondence;
use crate::store::model::Override;
use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use serde::Deserialize;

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
    Ok(Json(s.manager.correspondences(&session).await?))
}

/// Which tag's correspondence at the position.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct TagQuery {
    /// The tag's index in the radar config; 0 (the only one with one tag) when absent.
    #[param(minimum = 0, maximum = 5)]
    tag: Option<usize>,
}

pub(crate) fn tag_of(q: Result<Query<TagQuery>, QueryRejection>) -> Result<usize, ApiError> {
    let Query(q) = q.map_err(|r| ApiError::malformed(r.body_text()))?;
    Ok(q.tag.unwrap_or(0))
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatchCorrespondence {
    /// Leave the position's tag out of solves (true) or put it back (false).
    excluded: bool,
}

#[utoipa::path(
    patch,
    path = "/v1/sessions/{id}/correspondences/{k}",
    tag = "correspondences",
    params(("id" = String, Path, description = "Session id"), ("k" = i64, Path, description = "Position"), TagQuery),
    request_body = PatchCorrespondence,
    responses(
        (status = 200, description = "The correspondence as it now is", body = Correspondence),
        (status = 400, description = "Malformed JSON, position or tag", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session, or no correspondence of that tag at the position", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Body is not {\"excluded\": bool}", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn patch_correspondence(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    path: Result<Path<(String, i64)>, PathRejection>,
    query: Result<Query<TagQuery>, QueryRejection>,
    body: Result<Json<PatchCorrespondence>, JsonRejection>,
) -> Result<Json<Correspondence>, ApiError> {
    let Path((_, k)) = path.map_err(|r| ApiError::malformed(r.body_text()))?;
    let tag = tag_of(query)?;
    let req = json_body(body)?;
    s.manager
        .set_override(&session, k, tag, req.excluded.then_some(Override::Excluded))
        .await?;
    Ok(Json(s.manager.correspondence(&session, k, tag).await?))
}

#[utoipa::path(
    delete,
    path = "/v1/sessions/{id}/correspondences/{k}",
    tag = "correspondences",
    params(("id" = String, Path, description = "Session id"), ("k" = i64, Path, description = "Position"), TagQuery),
    responses(
        (status = 204, description = "Dropped: its detections no longer form a correspondence"),
        (status = 400, description = "Malformed position or tag", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session, or no correspondence of that tag at the position", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn drop_correspondence(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    path: Result<Path<(String, i64)>, PathRejection>,
    query: Result<Query<TagQuery>, QueryRejection>,
) -> Result<StatusCode, ApiError> {
    let Path((_, k)) = path.map_err(|r| ApiError::malformed(r.body_text()))?;
    let tag = tag_of(query)?;
    s.manager
        .set_override(&session, k, tag, Some(Override::Dropped))
        .await?;
    Ok(StatusCode::NO_CONTENT)
}
