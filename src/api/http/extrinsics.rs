//! The latest solution as JSON (with the 4×4 transform and quaternion), YAML, a URDF robot,
//! a ROS 2 static transform (command or parameters file) or Autoware's calibration YAML.

use super::error::{ApiError, ErrorBody};
use super::solve::SolutionView;
use super::{AppState, Loaded};
use crate::session::export::{self, Format};
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FormatQuery {
    /// json (default), yaml, urdf, tf, tf-params or autoware.
    format: Option<String>,
    /// The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
    parent: Option<String>,
    /// The child (radar) frame id; the session's `export.child_frame` when absent.
    child: Option<String>,
}

/// The latest solution with its transform in the forms a JSON client uses.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Extrinsics {
    #[serde(flatten)]
    pub solution: SolutionView,
    pub transform: export::Transform,
}

/// `pass` or `fail` on every extrinsics answer, whatever its format.
pub const VERDICT_HEADER: &str = "caltag-verdict";

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/extrinsics",
    tag = "solve",
    params(("id" = String, Path, description = "Session id"), FormatQuery),
    responses(
        (status = 200, description = "The latest solution", content(
            (Extrinsics = "application/json"),
            (String = "application/yaml"),
            (String = "application/xml"),
            (String = "text/plain"),
        )),
        (status = 400, description = "Unknown format, or a frame name tf2 would refuse", body = ErrorBody),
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
    let pose = sol.pose(&session, (q.parent.as_deref(), q.child.as_deref()))?;
    let verdict = [(VERDICT_HEADER, pose.verdict())];
    if format == Format::Json {
        let transform = pose.transform();
        return Ok((
            verdict,
            Json(Extrinsics {
                solution: sol,
                transform,
            }),
        )
            .into_response());
    }
    Ok((
        verdict,
        [(header::CONTENT_TYPE, format.media_type())],
        export::render(format, &pose),
    )
        .into_response())
}
