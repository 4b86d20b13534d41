//! Solves: the session's solver options overlaid with the request's, judged by tolerances.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded, json_body};
use crate::calib::SolveOptions;
use crate::session::error::ErrorCode;
pub use crate::session::manager::SolutionView;
use crate::session::model::Tolerances;
use axum::Json;
use axum::extract::State;
use axum::extract::rejection::JsonRejection;
use serde::Serialize;

/// The request: any of the solver options (overriding the session's for this solve) and
/// optionally `tolerances` (likewise).
#[derive(Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct SolveRequest {
    #[serde(flatten)]
    pub options: Option<SolveOptions>,
    pub tolerances: Option<Tolerances>,
}

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/solve",
    tag = "solve",
    params(("id" = String, Path, description = "Session id")),
    request_body(content = SolveRequest, description = "Overrides of the session's solver options and tolerances; `{}` solves with the session's"),
    responses(
        (status = 200, description = "The solution, stored; GET …/extrinsics returns it until the next solve", body = SolutionView),
        (status = 400, description = "Malformed JSON", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Invalid options (`invalid_body`) or too few / degenerate usable pairs (`degenerate_pairs`)", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn solve(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Json<SolutionView>, ApiError> {
    let overlay = match json_body(body)? {
        serde_json::Value::Object(m) => m,
        serde_json::Value::Null => Default::default(),
        _ => {
            return Err(ApiError::unprocessable(
                ErrorCode::InvalidBody,
                "solve options must be a JSON object",
            ));
        }
    };
    Ok(Json(s.manager.solve(&session, overlay).await?))
}
