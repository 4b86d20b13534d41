//! The latest solution as JSON (with the 4×4 transform and quaternion), YAML, a URDF robot,
//! a ROS 2 static transform (command or parameters file) or Autoware's calibration YAML.

use super::error::{ApiError, ErrorBody};
use super::solve::SolutionView;
use super::{AppState, Loaded};
use crate::session::export::{self, Extrinsics, Format};
use axum::Json;
use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FramesQuery {
    /// The parent (LiDAR) frame id; the session's `export.parent_frame` when absent.
    parent: Option<String>,
    /// The child (radar) frame id; the session's `export.child_frame` when absent.
    child: Option<String>,
    /// Only `json` here; the other forms have a path each (`…/extrinsics/urdf`, …).
    format: Option<String>,
}

/// `pass` or `fail` on every extrinsics answer, whatever its format.
pub const VERDICT_HEADER: &str = "caltag-verdict";

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/extrinsics",
    tag = "solve",
    params(("id" = String, Path, description = "Session id"), FramesQuery),
    responses(
        (status = 200, description = "The latest solution and its transform; header `caltag-verdict: pass|fail`", body = Extrinsics),
        (status = 400, description = "A frame name tf2 would refuse, or a `format` other than json (each text form has its own path)", body = ErrorBody),
        (status = 404, description = "Unknown session, or no solution yet", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn get_extrinsics(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    query: Result<Query<FramesQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|r| ApiError::malformed(r.body_text()))?;
    if let Some(f) = q.format.as_deref().filter(|f| *f != "json") {
        let format = Format::parse(f).map_err(ApiError::malformed)?;
        return Err(ApiError::malformed(format!(
            "format `{f}` has its own path: GET /v1/sessions/{}/extrinsics/{}",
            session.id,
            format.name()
        )));
    }
    let (sol, pose) = latest(&s, &session, &q).await?;
    let verdict = [(VERDICT_HEADER, pose.verdict())];
    let transform = pose.transform();
    Ok((
        verdict,
        Json(Extrinsics {
            solution: sol,
            transform,
        }),
    )
        .into_response())
}

/// The latest solution and its pose in the asked frames.
async fn latest(
    s: &AppState,
    session: &crate::store::model::Session,
    q: &FramesQuery,
) -> Result<(SolutionView, export::Pose), ApiError> {
    let id = &session.id;
    let sol = s.manager.latest_solution(session).await?.ok_or_else(|| {
        ApiError::not_found(format!(
            "session {id} has no solution yet: POST …/solve first"
        ))
    })?;
    let pose = sol.pose(session, (q.parent.as_deref(), q.child.as_deref()))?;
    Ok((sol, pose))
}

async fn text(
    s: AppState,
    session: crate::store::model::Session,
    query: Result<Query<FramesQuery>, QueryRejection>,
    format: Format,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|r| ApiError::malformed(r.body_text()))?;
    let (_, pose) = latest(&s, &session, &q).await?;
    Ok((
        [(VERDICT_HEADER, pose.verdict())],
        [(header::CONTENT_TYPE, format.media_type())],
        export::render(format, &pose),
    )
        .into_response())
}

/// One text export: its handler, path and media type, documented alike.
macro_rules! text_export {
    ($name:ident, $format:expr, $path:literal, $media:literal, $what:literal) => {
        #[utoipa::path(
            get,
            path = $path,
            tag = "solve",
            params(("id" = String, Path, description = "Session id"), FramesQuery),
            responses(
                (status = 200, description = $what, content_type = $media, body = String),
                (status = 400, description = "A frame name tf2 would refuse", body = ErrorBody),
                (status = 404, description = "Unknown session, or no solution yet", body = ErrorBody),
            ),
            security((), ("station_token" = [])),
        )]
        pub async fn $name(
            State(s): State<AppState>,
            Loaded(session): Loaded,
            query: Result<Query<FramesQuery>, QueryRejection>,
        ) -> Result<Response, ApiError> {
            text(s, session, query, $format).await
        }
    };
}

text_export!(
    get_yaml,
    Format::Yaml,
    "/v1/sessions/{id}/extrinsics/yaml",
    "application/yaml",
    "The latest solution as YAML: verdict, frames, translation, rotation (rpy and quaternion)"
);
text_export!(
    get_urdf,
    Format::Urdf,
    "/v1/sessions/{id}/extrinsics/urdf",
    "application/xml",
    "A URDF robot: the parent and child links and the fixed joint between them"
);
text_export!(
    get_tf,
    Format::Tf,
    "/v1/sessions/{id}/extrinsics/tf",
    "text/plain",
    "`ros2 run tf2_ros static_transform_publisher --x … --qw … --frame-id … --child-frame-id …`"
);
text_export!(
    get_tf_params,
    Format::TfParams,
    "/v1/sessions/{id}/extrinsics/tf-params",
    "application/yaml",
    "A ROS 2 parameters file for static_transform_publisher (translation.*, rotation.*)"
);
text_export!(
    get_autoware,
    Format::Autoware,
    "/v1/sessions/{id}/extrinsics/autoware",
    "application/yaml",
    "Autoware's sensor_kit_calibration.yaml: parent → child → x, y, z, roll, pitch, yaw"
);
