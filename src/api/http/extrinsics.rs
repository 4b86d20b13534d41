//! The latest solution as JSON, YAML, a URDF joint, or a ROS 2 static transform.

use super::AppState;
use super::error::ApiError;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
pub struct FormatQuery {
    format: Option<String>,
}

pub async fn get_extrinsics(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<FormatQuery>,
) -> Result<Response, ApiError> {
    let record = s.store.latest_solution(&id).await?.ok_or_else(|| {
        ApiError::not_found(format!(
            "session {id} has no solution yet: POST …/solve first"
        ))
    })?;
    let v = &record.solution;
    let num = |k: &str| v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
    let (x, y, yaw) = (num("x_m"), num("y_m"), num("yaw_rad"));
    let rmse = num("rmse_m");
    let text =
        |ct: &'static str, body: String| ([(header::CONTENT_TYPE, ct)], body).into_response();
    Ok(match q.format.as_deref().unwrap_or("json") {
        "json" => axum::Json(record.solution.clone()).into_response(),
        "yaml" => text(
            "application/yaml",
            format!(
                "# CalTag extrinsic: p_lidar = R(yaw) p_radar + t\nsession: {id}\nsolution_id: {}\nparent_frame: lidar\nchild_frame: radar\ntranslation: {{x: {x}, y: {y}, z: 0.0}}\nrotation: {{roll: 0.0, pitch: 0.0, yaw: {yaw}}}\nrmse_m: {rmse}\n",
                record.id
            ),
        ),
        "urdf" => text(
            "application/xml",
            format!(
                "<joint name=\"lidar_to_radar\" type=\"fixed\">\n  <parent link=\"lidar\"/>\n  <child link=\"radar\"/>\n  <origin xyz=\"{x} {y} 0\" rpy=\"0 0 {yaw}\"/>\n</joint>\n"
            ),
        ),
        "tf" => text(
            "text/plain",
            format!(
                "ros2 run tf2_ros static_transform_publisher --x {x} --y {y} --z 0 --roll 0 --pitch 0 --yaw {yaw} --frame-id lidar --child-frame-id radar\n"
            ),
        ),
        other => {
            return Err(ApiError::malformed(format!(
                "unknown format `{other}` (json, yaml, urdf, tf)"
            )));
        }
    })
}
