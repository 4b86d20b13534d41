//! Solves: the session's solver options and tolerances changed by the request's overrides, judged.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded, json_body};
use crate::session::error::ErrorCode;
pub use crate::session::manager::SolutionView;
use crate::session::solve::SolveOverrides;
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/solve",
    tag = "solve",
    params(("id" = String, Path, description = "Session id")),
    request_body(content = SolveOverrides, description = "Overrides of the session's solver options and tolerances; `{}` solves with the session's"),
    responses(
        (status = 200, description = "The solution, stored; GET …/extrinsics returns it until the next solve", body = SolutionView),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "An override of the wrong type, unknown or out of its range, named in the message (`invalid_body`), or too few / degenerate usable pairs (`degenerate_pairs`)", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn solve(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Json<SolutionView>, ApiError> {
    let overrides = SolveOverrides::from_json(json_body(body)?)
        .map_err(|e| ApiError::unprocessable(ErrorCode::InvalidBody, e))?;
    Ok(Json(s.manager.solve(&session, &overrides).await?))
}
