//! The latest solution as JSON, YAML, a URDF joint, or a ROS 2 static transform.

use super::error::{ApiError, ErrorBody};
use super::solve::SolutionView;
use super::{AppState, Loaded};
use crate::session::export::{self, Format};
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FormatQuery {
    /// json (default), yaml, urdf or tf.
    format: Option<String>,
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/extrinsics",
    tag = "solve",
    params(("id" = String, Path, description = "Session id"), FormatQuery),
    responses(
        (status = 200, description = "The latest solution", content(
            (SolutionView = "application/json"),
            (String = "application/yaml"),
            (String = "application/xml"),
            (String = "text/plain"),
        )),
        (status = 400, description = "Unknown format", body = ErrorBody),
        (status = 404, description = "Unknown session, or no solution yet", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn get_extrinsics(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    query: Result<Query<FormatQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|r| ApiError::malformed(r.body_text()))?;
    let format =
        Format::parse(q.format.as_deref().unwrap_or("json")).map_err(ApiError::malformed)?;
    let id = &session.id;
    let sol = s.manager.latest_solution(&session).await?.ok_or_else(|| {
        ApiError::not_found(format!(
            "session {id} has no solution yet: POST …/solve first"
        ))
    })?;
    if format == Format::Json {
        return Ok(Json(sol).into_response());
    }
    let pose = sol.pose(id);
    Ok((
        [(header::CONTENT_TYPE, format.media_type())],
        export::render(format, &pose),
    )
        .into_response())
}
