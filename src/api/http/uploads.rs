//! Radar frame and LiDAR scan uploads: decoded, detected on the DSP pool, recorded.

use super::error::{ApiError, ErrorBody};
use super::{AppState, BodyPermit, Loaded};
use crate::formats::npy::{self, NpyArray};
use crate::radar::Cube;
use crate::session::error::ErrorCode;
use crate::session::ingest::{self, ScanFormat, ScanLimits};
use crate::session::manager::{self, UploadMeta};
use crate::store::model::{DetectionRecord, FrameMeta, Sensor, Session};
use axum::Json;
use axum::body::{Body, Bytes};
use axum::extract::{FromRequestParts, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use http_body_util::BodyExt;
use serde::Deserialize;

/// What every upload route starts from: its session, query, idempotency key, media type and
/// the body, not yet read: a radar frame is decoded as it arrives, straight into the cube's
/// buffer, and every body waits for room in the in-flight budget before it is read.
pub struct Upload {
    session: Session,
    query: UploadQuery,
    key: Option<String>,
    media_type: String,
    content_length: Option<u64>,
    body: Body,
}

impl Upload {
    fn meta(&self) -> UploadMeta {
        UploadMeta {
            position: self.query.position,
            timestamp_s: self.query.timestamp,
            idempotency_key: self.key.clone(),
            ..UploadMeta::default()
        }
    }

    fn too_large(&self, s: &AppState, bytes: u64) -> ApiError {
        ApiError::too_large(format!(
            "body of {bytes} bytes is over the {}-byte limit",
            s.max_body_bytes
        ))
    }

    /// The whole body (LiDAR scans). Room in the body budget is taken as the bytes arrive (a
    /// MiB at a time), so a client that declares a large body and trickles it holds only what
    /// it sent, and only until the body timeouts run out.
    async fn bytes(&mut self, s: &AppState) -> Result<(Bytes, BodyPermit), ApiError> {
        const STEP: usize = 1 << 20;
        let limit = s.max_body_bytes;
        if let Some(n) = self.content_length.filter(|&n| n > limit as u64) {
            return Err(self.too_large(s, n));
        }
        let mut permit = s.reserve_body(STEP.min(limit)).await?;
        let mut held = STEP;
        let mut body = std::mem::take(&mut self.body);
        let mut out: Vec<u8> = Vec::new();
        let deadline = tokio::time::Instant::now() + s.body_timeouts.total;
        while let Some(data) = next_chunk(&mut body, s, deadline).await? {
            if out.len() + data.len() > limit {
                return Err(self.too_large(s, (out.len() + data.len()) as u64));
            }
            while out.len() + data.len() > held {
                permit.grow(s.reserve_body(STEP).await?);
                held += STEP;
            }
            out.extend_from_slice(&data);
        }
        Ok((Bytes::from(out), permit))
    }

    /// A radar frame (`.npy` or raw), decoded chunk by chunk into its final buffer. A `.npy`
    /// header is checked against the session's radar before any of the payload is kept, and
    /// room for the payload is reserved once its size is known.
    async fn radar_frame(&mut self, s: &AppState) -> Result<(NpyArray, u64, BodyPermit), ApiError> {
        let limit = s.max_body_bytes as u64;
        if let Some(n) = self.content_length.filter(|&n| n > limit) {
            return Err(self.too_large(s, n));
        }
        // A raw frame's length is fixed by the session's shape; a `.npy` states its own.
        let raw = self.media_type == "application/octet-stream";
        let decode_error = |e: npy::NpyError| match e {
            npy::NpyError::LengthMismatch { .. } if raw => {
                ApiError::unprocessable(ErrorCode::ShapeMismatch, e.to_string())
            }
            e => ApiError::unprocessable(ErrorCode::InvalidFrame, e.to_string()),
        };
        let (mut reader, mut permit) = match self.media_type.as_str() {
            "application/x-npy" => (npy::NpyReader::new(Default::default()), None),
            "application/octet-stream" => {
                let r = manager::raw_reader(&self.session, self.query.dtype.as_deref())?;
                let need = r.header().map_or(0, |h| h.payload_bytes);
                // A body of the wrong length is that, whatever the limit (as over Zenoh).
                if let (Some(n), Some(h)) = (self.content_length, r.header())
                    && n != need as u64
                {
                    let e = npy::NpyError::LengthMismatch {
                        shape: h.shape.clone(),
                        dtype: h.dtype.to_string(),
                        expected: need,
                        actual: n as usize,
                    };
                    return Err(ApiError::unprocessable(
                        ErrorCode::ShapeMismatch,
                        format!(
                            "{e} (application/octet-stream is raw samples; a .npy file is \
                             application/x-npy)"
                        ),
                    ));
                }
                if need as u64 > limit {
                    return Err(self.too_large(s, need as u64));
                }
                let p = s.reserve_body(need).await?;
                let mut r = r;
                r.reserve().map_err(decode_error)?;
                (r, Some(p))
            }
            other => {
                return Err(ApiError::unsupported_media(format!(
                    "radar frames are application/x-npy or application/octet-stream, not `{other}`"
                )));
            }
        };
        let mut body = std::mem::take(&mut self.body);
        let mut received = 0u64;
        let deadline = tokio::time::Instant::now() + s.body_timeouts.total;
        while let Some(data) = next_chunk(&mut body, s, deadline).await? {
            received += data.len() as u64;
            if received > limit {
                return Err(self.too_large(s, received));
            }
            reader.push(&data).map_err(decode_error)?;
            if permit.is_none()
                && let Some(h) = reader.header()
            {
                Cube::check_shape(&h.shape, &self.session.config.radar)
                    .map_err(|e| ApiError::unprocessable(ErrorCode::InvalidFrame, e.to_string()))?;
                if h.payload_bytes as u64 > limit {
                    return Err(self.too_large(s, h.payload_bytes as u64));
                }
                permit = Some(s.reserve_body(h.payload_bytes).await?);
                reader.reserve().map_err(decode_error)?;
            }
        }
        let array = reader.finish().map_err(decode_error)?;
        let permit = permit.ok_or_else(|| ApiError::internal("frame without a reservation"))?;
        Ok((array, received, permit))
    }
}

/// The body's next data, waiting at most the stall timeout and never past `deadline`; `None`
/// at its end.
async fn next_chunk(
    body: &mut Body,
    s: &AppState,
    deadline: tokio::time::Instant,
) -> Result<Option<Bytes>, ApiError> {
    let t = s.body_timeouts;
    loop {
        let wait = t
            .stall
            .min(deadline.saturating_duration_since(tokio::time::Instant::now()));
        let frame = match tokio::time::timeout(wait, body.frame()).await {
            Ok(None) => return Ok(None),
            Ok(Some(f)) => f.map_err(|e| {
                if std::error::Error::source(&e)
                    .is_some_and(|c| c.is::<http_body_util::LengthLimitError>())
                {
                    ApiError::too_large(format!("body over the {}-byte limit", s.max_body_bytes))
                } else {
                    ApiError::malformed(format!("reading the body: {e}"))
                }
            })?,
            Err(_) if tokio::time::Instant::now() >= deadline => {
                return Err(ApiError::timeout(format!(
                    "the body did not arrive within {} s",
                    t.total.as_secs()
                )));
            }
            Err(_) => {
                return Err(ApiError::timeout(format!(
                    "no body bytes for {} s",
                    t.stall.as_secs()
                )));
            }
        };
        if let Ok(data) = frame.into_data() {
            return Ok(Some(data));
        }
    }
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
        let content_length = parts
            .headers
            .get(header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse().ok());
        Ok(Upload {
            session,
            query,
            key,
            media_type,
            content_length,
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

/// 200 when the upload found a fiducial (with several tags: at least one, each tag's outcome
/// in `detail.tags`), else the stored record as a `fiducial_not_found` error's detail.
fn record_detection_response(record: DetectionRecord) -> Response {
    let found = !record.detail.sightings().is_empty();
    if found {
        (StatusCode::OK, Json(record)).into_response()
    } else {
        let reason = record.detail.reason().unwrap_or("not found");
        let detail = serde_json::to_value(&record).unwrap_or_default();
        ApiError::unprocessable(
            ErrorCode::FiducialNotFound,
            format!("no fiducial in this frame: {reason}"),
        )
        .with_detail(detail)
        .into_response()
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
        (status = 200, description = "The tag was found (several tags: at least one; `detail.tags` holds each tag's outcome); the detection is stored", body = DetectionRecord),
        (status = 400, description = "Malformed query or header", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 409, description = "The Idempotency-Key was used for a different upload", body = ErrorBody),
        (status = 408, description = "`request_timeout`: the body stalled or took too long", body = ErrorBody),
        (status = 413, description = "Body over the limit", body = ErrorBody),
        (status = 415, description = "Unsupported media type", body = ErrorBody),
        (status = 422, description = "`fiducial_not_found` (stored; `detail` is the record), or an unusable frame: `invalid_frame`, `shape_mismatch`, `unsupported_dtype`", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn upload_radar(State(s): State<AppState>, mut up: Upload) -> Result<Response, ApiError> {
    manager::check_timestamp(up.query.timestamp)?;
    let (array, bytes, _room) = up.radar_frame(&s).await?;
    let frame = FrameMeta {
        bytes,
        media_type: up.media_type.clone(),
        dtype: Some(array.data.dtype_name().to_string()),
        shape: array.shape.clone(),
    };
    let record = s
        .manager
        .record_radar(&up.session, array, frame, &up.meta())
        .await?;
    Ok(record_detection_response(record))
}

#[utoipa::path(
    post,
    path = "/v1/sessions/{id}/lidar",
    tag = "uploads",
    params(("id" = String, Path, description = "Session id"), UploadQuery,
        ("Idempotency-Key" = Option<String>, Header, description = "A client retry with the same key stores nothing new and answers with the first record")),
    description = "The scan is detected merged with the session's earlier scans of its dwell: those of the same `position`, or, without one, those taken within `pairing.lidar_merge_window_s`; at most `pairing.lidar_merge_scans` scans. The detection's `scans` says how many merged.",
    request_body(description = "One LiDAR scan: N×3 or N×4 .npy, PCD (ascii, binary, binary_compressed), or a ROS 2 sensor_msgs/msg/PointCloud2 in CDR (as rmw_zenoh publishes it); at most max_body_bytes / 12 points, and a compressed PCD expands to at most max_body_bytes", content(
        (Binary = "application/x-npy"),
        (Binary = "application/x-pcd"),
        (Binary = "application/octet-stream"),
        (Binary = "application/x-ros2-pointcloud2-cdr"),
    )),
    responses(
        (status = 200, description = "The fiducial was found (several tags: `detail.boards` holds every board); the detection is stored", body = DetectionRecord),
        (status = 400, description = "Malformed query or header", body = ErrorBody),
        (status = 401, description = "Missing or unknown token", body = ErrorBody),
        (status = 403, description = "Another station's session", body = ErrorBody),
        (status = 404, description = "Unknown session", body = ErrorBody),
        (status = 409, description = "The Idempotency-Key was used for a different upload", body = ErrorBody),
        (status = 408, description = "`request_timeout`: the body stalled or took too long", body = ErrorBody),
        (status = 413, description = "Body over the limit", body = ErrorBody),
        (status = 415, description = "Unsupported media type", body = ErrorBody),
        (status = 422, description = "`fiducial_not_found` (stored; `detail` is the record), or an unusable scan: `invalid_scan`", body = ErrorBody),
    ),
    security((), ("station_token" = [])),
)]
pub async fn upload_lidar(State(s): State<AppState>, mut up: Upload) -> Result<Response, ApiError> {
    manager::check_timestamp(up.query.timestamp)?;
    let sniffed = up.media_type == "application/octet-stream";
    let named = ScanFormat::from_media_type(&up.media_type);
    if named.is_none() && !sniffed {
        return Err(ApiError::unsupported_media(format!(
            "LiDAR scans are {} or application/octet-stream (recognised by their first bytes), not `{}`",
            ScanFormat::MEDIA_TYPES.join(", "),
            up.media_type
        )));
    }
    let (body, _room) = up.bytes(&s).await?;
    let format = named.unwrap_or_else(|| ScanFormat::sniff(&body));
    let limits = ScanLimits::for_body_limit(s.max_body_bytes);
    // What a compressed PCD will expand to counts in the body budget too, before it is made.
    let _expanded = match crate::formats::pcd::declared_expansion(&body) {
        Some(n) if format == ScanFormat::Pcd && n <= limits.max_decompressed_bytes => {
            Some(s.try_reserve_body(n)?)
        }
        _ => None,
    };
    let (cloud, frame) = s
        .manager
        .run_dsp(move || ingest::decode_scan(&body, format, limits))
        .await??;
    let record = s
        .manager
        .record_lidar(&up.session, cloud, frame, &up.meta())
        .await?;
    Ok(record_detection_response(record))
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
    Ok(Json(s.manager.detections(&session, sensor).await?))
}
