//! Radar frame and LiDAR scan uploads: decoded, detected on the DSP pool, recorded.

use super::error::{ApiError, ErrorBody};
use super::{AppState, Loaded, bytes_body, run_dsp};
use crate::formats::npy::{self, NpyArray, NpyData};
use crate::lidar::{self, LidarOutcome, PointCloud};
use crate::radar::config::Sampling;
use crate::radar::{Cube, TagOutcome};
use crate::session::model::{DetectionRecord, FrameMeta, NewDetection, Sensor, Session};
use axum::Json;
use axum::body::Bytes;
use axum::extract::{FromRequestParts, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

/// What every upload route starts from: its session, query, idempotency key, media type and
/// body (read once, within the body limit).
pub struct Upload {
    session: Session,
    query: UploadQuery,
    key: Option<String>,
    media_type: String,
    body: Bytes,
}

impl axum::extract::FromRequest<AppState> for Upload {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, s: &AppState) -> Result<Upload, ApiError> {
        let (mut parts, body) = req.into_parts();
        let Loaded(session) = Loaded::from_request_parts(&mut parts, s).await?;
        let Query(query) =
            <Query<UploadQuery> as axum::extract::FromRequestParts<AppState>>::from_request_parts(
                &mut parts, s,
            )
            .await
            .map_err(|r| ApiError::malformed(r.body_text()))?;
        let key = idempotency_key(&parts.headers)?;
        let media_type = media_type(&parts.headers);
        let req = axum::extract::Request::from_parts(parts, body);
        let body = bytes_body(Bytes::from_request(req, s).await)?;
        Ok(Upload {
            session,
            query,
            key,
            media_type,
            body,
        })
    }
}

/// A request body of raw bytes, for the document only.
#[derive(utoipa::ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct Binary(#[allow(dead_code)] Vec<u8>);

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct UploadQuery {
    /// The position this frame belongs to; without it the session pairs by stillness.
    position: Option<i64>,
    /// Capture time (s) on a clock shared by both sensors; without it, the receive time.
    timestamp: Option<f64>,
    /// Sample type of an `application/octet-stream` body: int16 (default for real sampling),
    /// float32, float64, complex64 (default for complex sampling).
    dtype: Option<String>,
}

fn media_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        })
        .unwrap_or_default()
}

fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    match headers.get("idempotency-key") {
        None => Ok(None),
        Some(v) => {
            let k = v
                .to_str()
                .map_err(|_| ApiError::malformed("Idempotency-Key must be ASCII"))?;
            if k.is_empty() || k.len() > 200 {
                return Err(ApiError::malformed(
                    "Idempotency-Key must be 1–200 characters",
                ));
            }
            Ok(Some(k.to_string()))
        }
    }
}

/// A raw little-endian body shaped by the session's radar config.
fn raw_cube(bytes: &[u8], session: &Session, dtype: Option<&str>) -> Result<NpyArray, ApiError> {
    let c = &session.config.radar;
    let shape = vec![c.rx_antennas, c.chirps_per_frame, c.samples_per_chirp];
    let n = shape.iter().product::<usize>();
    let default = if c.sampling == Sampling::Real {
        "int16"
    } else {
        "complex64"
    };
    let dtype = dtype.unwrap_or(default);
    let size = match dtype {
        "int16" => 2,
        "float32" => 4,
        "float64" | "complex64" => 8,
        other => {
            return Err(ApiError::unprocessable(
                "unsupported_dtype",
                format!("dtype `{other}` (int16, float32, float64, complex64)"),
            ));
        }
    };
    if bytes.len() != n * size {
        return Err(ApiError::unprocessable(
            "shape_mismatch",
            format!(
                "{} bytes, but {shape:?} of {dtype} needs {}",
                bytes.len(),
                n * size
            ),
        ));
    }
    let f32s = |b: &[u8]| {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect::<Vec<_>>()
    };
    let data = match dtype {
        "int16" => NpyData::I16(
            bytes
                .chunks_exact(2)
                .map(|c| i16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ),
        "float32" => NpyData::F32(f32s(bytes)),
        "float64" => NpyData::F64(
            bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                .collect(),
        ),
        _ => NpyData::C64(
            f32s(bytes)
                .chunks_exact(2)
                .map(|c| rustfft::num_complex::Complex32::new(c[0], c[1]))
                .collect(),
        ),
    };
    Ok(NpyArray { shape, data })
}

fn record_detection_response(record: DetectionRecord) -> Response {
    let found = record.xy_m.is_some();
    if found {
        (StatusCode::OK, Json(record)).into_response()
    } else {
        let reason = record
            .detail
            .get("reason")
            .and_then(|r| r.as_str())
            .unwrap_or("not found")
            .to_string();
        let detail = serde_json::to_value(&record).unwrap_or_default();
        ApiError::unprocessable(
            "fiducial_not_found",
            format!("no fiducial in this frame: {reason}"),
        )
        .with_detail(detail)
        .into_response()
    }
}

/// Stores one upload's detection and answers with it (422 when nothing was found). A retry
/// with a used `Idempotency-Key` answers with the first record; the same key on a different
/// upload is a conflict.
async fn record(
    s: &AppState,
    up: &Upload,
    sensor: Sensor,
    xy_m: Option<[f64; 2]>,
    outcome: &impl Serialize,
    frame: FrameMeta,
) -> Result<Response, ApiError> {
    let detail = serde_json::to_value(outcome).map_err(|e| ApiError::internal(e.to_string()))?;
    let record = s
        .store
        .add_detection(NewDetection {
            session_id: up.session.id.clone(),
            sensor,
            position: up.query.position,
            timestamp_s: up.query.timestamp,
            xy_m,
            detail,
            frame: frame.clone(),
            idempotency_key: up.key.clone(),
        })
        .await?;
    let outcome = match (
        &record.xy_m,
        record.detail.get("reason").and_then(|r| r.as_str()),
    ) {
        (Some(_), _) => "found",
        (None, Some(reason)) => reason,
        (None, None) => "not_found",
    };
    crate::telemetry::detection(sensor.as_str(), outcome);
    if up.key.is_some()
        && (record.sensor != sensor
            || record.position != up.query.position
            || record.timestamp_s != up.query.timestamp
            || record.frame != frame)
    {
        return Err(ApiError::conflict(format!(
            "Idempotency-Key `{}` was used for a different upload (detection {})",
            up.key.as_deref().unwrap_or_default(),
            record.id
        )));
    }
    Ok(record_detection_response(record))
}

fn check_timestamp(q: &UploadQuery) -> Result<(), ApiError> {
    match q.timestamp {
        Some(t) if !t.is_finite() => Err(ApiError::malformed(
            "`timestamp` must be a finite number of seconds",
        )),
        _ => Ok(()),
    }
}

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/radar",
    tag = "uploads",
    params(("id" = String, Path, description = "Session id"), UploadQuery,
        ("Idempotency-Key" = Option<String>, Header, description = "A client retry with the same key stores nothing new and answers with the first record")),
    request_body(description = "One radar frame, rx × chirps × samples", content(
        (Binary = "application/x-npy"),
        (Binary = "application/octet-stream"),
    )),
    responses(
        (status = 200, description = "The tag was found; the detection is stored", body = DetectionRecord),
        (status = 400, description = "Malformed query or header", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 409, description = "The Idempotency-Key was used for a different upload", body = ErrorBody),
        (status = 413, description = "Body over the limit", body = ErrorBody),
        (status = 415, description = "Unsupported media type", body = ErrorBody),
        (status = 422, description = "`fiducial_not_found` (stored; `detail` is the record), or an unusable frame: `invalid_frame`, `shape_mismatch`, `unsupported_dtype`", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn upload_radar(State(s): State<AppState>, mut up: Upload) -> Result<Response, ApiError> {
    check_timestamp(&up.query)?;
    let array = match up.media_type.as_str() {
        "application/x-npy" => npy::read(&up.body)
            .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?,
        "application/octet-stream" => raw_cube(&up.body, &up.session, up.query.dtype.as_deref())?,
        other => {
            return Err(ApiError::unsupported_media(format!(
                "radar frames are application/x-npy or application/octet-stream, not `{other}`"
            )));
        }
    };
    let frame = FrameMeta {
        bytes: up.body.len() as u64,
        media_type: up.media_type.clone(),
        dtype: Some(array.data.dtype_name().to_string()),
        shape: array.shape.clone(),
    };
    up.body = Bytes::new();
    let cube = Cube::from_npy(array, &up.session.config.radar)
        .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?;
    let det = s.tag_detector(&up.session)?;
    let outcome = run_dsp(&s, move || det.detect(&cube, &mut det.workspace()))
        .await?
        .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?;
    let xy = match &outcome {
        TagOutcome::Found(d) => Some([d.x_m, d.y_m]),
        TagOutcome::NotFound(_) => None,
    };
    record(&s, &up, Sensor::Radar, xy, &outcome, frame).await
}

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/lidar",
    tag = "uploads",
    params(("id" = String, Path, description = "Session id"), UploadQuery,
        ("Idempotency-Key" = Option<String>, Header, description = "A client retry with the same key stores nothing new and answers with the first record")),
    request_body(description = "One LiDAR scan: N×3 or N×4 .npy, or PCD (ascii, binary, binary_compressed)", content(
        (Binary = "application/x-npy"),
        (Binary = "application/x-pcd"),
    )),
    responses(
        (status = 200, description = "The fiducial was found; the detection is stored", body = DetectionRecord),
        (status = 400, description = "Malformed query or header", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 409, description = "The Idempotency-Key was used for a different upload", body = ErrorBody),
        (status = 413, description = "Body over the limit", body = ErrorBody),
        (status = 415, description = "Unsupported media type", body = ErrorBody),
        (status = 422, description = "`fiducial_not_found` (stored; `detail` is the record), or an unusable scan: `invalid_scan`", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn upload_lidar(State(s): State<AppState>, mut up: Upload) -> Result<Response, ApiError> {
    check_timestamp(&up.query)?;
    let cloud = match up.media_type.as_str() {
        "application/x-npy" => npy::read(&up.body)
            .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))
            .and_then(|a| {
                PointCloud::from_npy(a)
                    .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))
            })?,
        "application/x-pcd" => PointCloud::from_pcd(&up.body)
            .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))?,
        other => {
            return Err(ApiError::unsupported_media(format!(
                "LiDAR scans are application/x-npy or application/x-pcd, not `{other}`"
            )));
        }
    };
    let frame = FrameMeta {
        bytes: up.body.len() as u64,
        media_type: up.media_type.clone(),
        dtype: None,
        shape: vec![cloud.points.len(), 3],
    };
    up.body = Bytes::new();
    let cfg = up.session.config.lidar.clone();
    let outcome = run_dsp(&s, move || lidar::detect(&cloud, &cfg)).await?;
    let xy = match &outcome {
        LidarOutcome::Found(d) => Some([d.x_m, d.y_m]),
        LidarOutcome::NotFound(_) => None,
    };
    record(&s, &up, Sensor::Lidar, xy, &outcome, frame).await
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DetectionQuery {
    /// Only this sensor's detections: radar or lidar.
    sensor: Option<String>,
}

#[utoipa::path(
    get,
    path = "/v1/sessions/{id}/detections",
    tag = "uploads",
    params(("id" = String, Path, description = "Session id"), DetectionQuery),
    responses(
        (status = 200, description = "Every recorded detection, found or not, in the order stored", body = Vec<DetectionRecord>),
        (status = 400, description = "Malformed query", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn list_detections(
    State(s): State<AppState>,
    Loaded(session): Loaded,
    query: Result<Query<DetectionQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Vec<DetectionRecord>>, ApiError> {
    let Query(q) = query.map_err(|r| ApiError::malformed(r.body_text()))?;
    let sensor = match q.sensor.as_deref() {
        None => None,
        Some(name) => Some(Sensor::parse(name).ok_or_else(|| {
            ApiError::malformed(format!("`sensor` is radar or lidar, not `{name}`"))
        })?),
    };
    let mut all = s.store.list_detections(&session.id).await?;
    if let Some(sensor) = sensor {
        all.retain(|d| d.sensor == sensor);
    }
    Ok(Json(all))
}
