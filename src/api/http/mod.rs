//! The REST API under `/v1`, built by [`app`] so tests can drive it with `oneshot`.

pub mod error;
mod extrinsics;

use crate::calib::{self, Pair, SolveOptions};
use crate::formats::npy::{self, NpyArray, NpyData};
use crate::lidar::{self, LidarOutcome, PointCloud};
use crate::radar::config::Sampling;
use crate::radar::{Cube, TagDetector, TagOutcome};
use crate::session::model::{
    DetectionRecord, FrameMeta, NewDetection, NewSession, Override, Sensor, Session, SessionConfig,
};
use crate::store::Store;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, JsonRejection};
use axum::extract::{DefaultBodyLimit, Path, Query, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, patch, post};
use axum::{Json, Router};
use error::ApiError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};
use tokio::sync::Semaphore;

/// Shared by every request.
#[derive(Clone)]
pub struct AppState {
    pub store: Arc<dyn Store>,
    /// Bounds concurrent detections to the DSP threads.
    pub dsp: Arc<Semaphore>,
    pub max_body_bytes: usize,
    /// Bearer token → station; empty: no authentication.
    tokens: Arc<HashMap<String, String>>,
    /// Detectors (FFT plans, windows) built once per session.
    detectors: Arc<Mutex<HashMap<String, Arc<TagDetector>>>>,
}

impl AppState {
    pub fn new(store: Arc<dyn Store>, dsp_threads: usize, max_body_bytes: usize) -> AppState {
        AppState {
            store,
            dsp: Arc::new(Semaphore::new(dsp_threads.max(1))),
            max_body_bytes,
            tokens: Arc::new(HashMap::new()),
            detectors: Arc::new(Mutex::new(HashMap::new())),
        }
    }

    /// Station tokens (station → token); with any, every `/v1` request needs a bearer token
    /// and a station sees only its own sessions.
    pub fn with_tokens(mut self, tokens: &BTreeMap<String, String>) -> AppState {
        self.tokens = Arc::new(
            tokens
                .iter()
                .map(|(station, token)| (token.clone(), station.clone()))
                .collect(),
        );
        self
    }

    fn tag_detector(&self, session: &Session) -> Result<Arc<TagDetector>, ApiError> {
        let mut cache = self
            .detectors
            .lock()
            .map_err(|_| ApiError::internal("detector cache poisoned"))?;
        if let Some(d) = cache.get(&session.id) {
            return Ok(d.clone());
        }
        let d = Arc::new(
            TagDetector::new(&session.config.radar)
                .map_err(|e| ApiError::unprocessable("invalid_config", e.to_string()))?,
        );
        // Bounded: a station works on a handful of sessions at a time.
        if cache.len() >= 256 {
            cache.clear();
        }
        cache.insert(session.id.clone(), d.clone());
        Ok(d)
    }
}

/// The authenticated station, when tokens are configured.
#[derive(Debug, Clone)]
struct Caller(Option<String>);

/// Authentication and per-station isolation for every `/v1` route.
async fn authorize(
    State(s): State<AppState>,
    mut req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let path = req.uri().path().to_string();
    if s.tokens.is_empty() || !path.starts_with("/v1/") {
        req.extensions_mut().insert(Caller(None));
        return next.run(req).await;
    }
    let token = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    let Some(station) = token.and_then(|t| s.tokens.get(t)).cloned() else {
        return ApiError::unauthorized(
            "a valid `Authorization: Bearer <station token>` is required",
        )
        .into_response();
    };
    let id = path
        .strip_prefix("/v1/sessions/")
        .and_then(|rest| rest.split('/').next());
    if let Some(id) = id
        && let Ok(session) = s.store.get_session(id).await
        && session.station != station
    {
        return ApiError::forbidden(format!("session {id} belongs to another station"))
            .into_response();
    }
    req.extensions_mut().insert(Caller(Some(station)));
    next.run(req).await
}

pub fn app(state: AppState) -> Router {
    let limit = state.max_body_bytes;
    Router::new()
        .route(
            "/healthz",
            get(|| async { Json(serde_json::json!({"status": "ok"})) }),
        )
        .route("/readyz", get(readyz))
        .route("/v1/sessions", post(create_session).get(list_sessions))
        .route("/v1/sessions/{id}", get(get_session).delete(delete_session))
        .route("/v1/sessions/{id}/radar", post(upload_radar))
        .route("/v1/sessions/{id}/lidar", post(upload_lidar))
        .route(
            "/v1/sessions/{id}/correspondences",
            get(list_correspondences),
        )
        .route(
            "/v1/sessions/{id}/correspondences/{k}",
            patch(patch_correspondence).delete(drop_correspondence),
        )
        .route("/v1/sessions/{id}/solve", post(solve))
        .route(
            "/v1/sessions/{id}/extrinsics",
            get(extrinsics::get_extrinsics),
        )
        .fallback(|| async { ApiError::not_found("no such route") })
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            authorize,
        ))
        .layer(axum::middleware::from_fn(log_request))
        .layer(DefaultBodyLimit::max(limit))
        .with_state(state)
}

/// One structured log line per request.
async fn log_request(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let (method, path) = (req.method().clone(), req.uri().path().to_string());
    let start = std::time::Instant::now();
    let resp = next.run(req).await;
    tracing::info!(%method, path, status = resp.status().as_u16(), ms = start.elapsed().as_secs_f64() * 1e3, "request");
    resp
}

async fn readyz(State(s): State<AppState>) -> Result<Json<serde_json::Value>, ApiError> {
    s.store.ping().await?;
    Ok(Json(serde_json::json!({"status": "ready"})))
}

fn json_body<T>(body: Result<Json<T>, JsonRejection>) -> Result<T, ApiError> {
    body.map(|Json(v)| v).map_err(|r| match r.status() {
        StatusCode::UNSUPPORTED_MEDIA_TYPE => ApiError::unsupported_media(r.body_text()),
        StatusCode::PAYLOAD_TOO_LARGE => ApiError::too_large(r.body_text()),
        StatusCode::UNPROCESSABLE_ENTITY => ApiError::unprocessable("invalid_body", r.body_text()),
        _ => ApiError::malformed(r.body_text()),
    })
}

fn bytes_body(body: Result<Bytes, BytesRejection>) -> Result<Bytes, ApiError> {
    body.map_err(|r| match r.status() {
        StatusCode::PAYLOAD_TOO_LARGE => ApiError::too_large(r.body_text()),
        _ => ApiError::malformed(r.body_text()),
    })
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    pub station: String,
    pub vehicle: Option<String>,
    pub radar: crate::radar::RadarConfig,
    #[serde(default)]
    pub lidar: lidar::LidarConfig,
    #[serde(default)]
    pub solver: SolveOptions,
}

async fn create_session(
    State(s): State<AppState>,
    axum::Extension(caller): axum::Extension<Caller>,
    body: Result<Json<CreateSession>, JsonRejection>,
) -> Result<(StatusCode, Json<Session>), ApiError> {
    let req = json_body(body)?;
    if let Some(st) = &caller.0
        && *st != req.station
    {
        return Err(ApiError::forbidden(format!(
            "this token belongs to station `{st}`, not `{}`",
            req.station
        )));
    }
    if req.station.trim().is_empty() || req.station.len() > 128 {
        return Err(ApiError::unprocessable(
            "invalid_body",
            "`station` must be 1–128 characters",
        ));
    }
    req.radar
        .validate()
        .map_err(|e| ApiError::unprocessable("invalid_config", e.to_string()))?;
    req.lidar
        .validate()
        .map_err(|e| ApiError::unprocessable("invalid_config", e))?;
    let new = NewSession {
        station: req.station,
        vehicle: req.vehicle,
        config: SessionConfig {
            radar: req.radar,
            lidar: req.lidar,
            solver: req.solver,
        },
    };
    Ok((
        StatusCode::CREATED,
        Json(s.store.create_session(new).await?),
    ))
}

#[derive(Debug, Deserialize)]
struct ListQuery {
    station: Option<String>,
    after: Option<String>,
    limit: Option<usize>,
}

#[derive(Debug, Serialize)]
struct SessionPage {
    items: Vec<Session>,
    next: Option<String>,
}

async fn list_sessions(
    State(s): State<AppState>,
    axum::Extension(caller): axum::Extension<Caller>,
    Query(q): Query<ListQuery>,
) -> Result<Json<SessionPage>, ApiError> {
    let station = match (&caller.0, q.station) {
        (Some(own), Some(asked)) if *own != asked => {
            return Err(ApiError::forbidden(format!(
                "this token belongs to station `{own}`"
            )));
        }
        (Some(own), _) => Some(own.clone()),
        (None, asked) => asked,
    };
    let page = s
        .store
        .list_sessions(
            station.as_deref(),
            q.after.as_deref(),
            q.limit.unwrap_or(100),
        )
        .await?;
    Ok(Json(SessionPage {
        items: page.items,
        next: page.next,
    }))
}

async fn get_session(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Session>, ApiError> {
    Ok(Json(s.store.get_session(&id).await?))
}

async fn delete_session(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    s.store.delete_session(&id).await?;
    if let Ok(mut c) = s.detectors.lock() {
        c.remove(&id);
    }
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Debug, Deserialize)]
struct UploadQuery {
    position: Option<i64>,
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

#[derive(Debug, Serialize)]
struct DetectionResponse {
    #[serde(flatten)]
    record: DetectionRecord,
}

fn record_detection_response(record: DetectionRecord) -> Response {
    let found = record.xy_m.is_some();
    if found {
        (StatusCode::OK, Json(DetectionResponse { record })).into_response()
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

/// Stores one upload's detection and answers with it (422 when nothing was found).
#[allow(clippy::too_many_arguments)]
async fn record(
    s: &AppState,
    session_id: String,
    sensor: Sensor,
    q: &UploadQuery,
    xy_m: Option<[f64; 2]>,
    outcome: &impl Serialize,
    frame: FrameMeta,
    idempotency_key: Option<String>,
) -> Result<Response, ApiError> {
    let detail = serde_json::to_value(outcome).map_err(|e| ApiError::internal(e.to_string()))?;
    let record = s
        .store
        .add_detection(NewDetection {
            session_id,
            sensor,
            position: q.position,
            timestamp_s: q.timestamp,
            xy_m,
            detail,
            frame,
            idempotency_key,
        })
        .await?;
    Ok(record_detection_response(record))
}

async fn run_dsp<T: Send + 'static>(
    s: &AppState,
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    let _permit = s
        .dsp
        .acquire()
        .await
        .map_err(|_| ApiError::unavailable("shutting down"))?;
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::internal(format!("detection task failed: {e}")))
}

async fn upload_radar(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let session = s.store.get_session(&id).await?;
    let bytes = bytes_body(body)?;
    let key = idempotency_key(&headers)?;
    let mt = media_type(&headers);
    let array = match mt.as_str() {
        "application/x-npy" => npy::read(&bytes)
            .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?,
        "application/octet-stream" => raw_cube(&bytes, &session, q.dtype.as_deref())?,
        other => {
            return Err(ApiError::unsupported_media(format!(
                "radar frames are application/x-npy or application/octet-stream, not `{other}`"
            )));
        }
    };
    let frame = FrameMeta {
        bytes: bytes.len() as u64,
        media_type: mt,
        dtype: Some(array.data.dtype_name().to_string()),
        shape: array.shape.clone(),
    };
    drop(bytes);
    let cube = Cube::from_npy(array, &session.config.radar)
        .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?;
    let det = s.tag_detector(&session)?;
    let outcome = run_dsp(&s, move || det.detect(&cube, &mut det.workspace()))
        .await?
        .map_err(|e| ApiError::unprocessable("invalid_frame", e.to_string()))?;
    let xy = match &outcome {
        TagOutcome::Found(d) => Some([d.x_m, d.y_m]),
        TagOutcome::NotFound(_) => None,
    };
    record(&s, id, Sensor::Radar, &q, xy, &outcome, frame, key).await
}

async fn upload_lidar(
    State(s): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let session = s.store.get_session(&id).await?;
    let bytes = bytes_body(body)?;
    let key = idempotency_key(&headers)?;
    let mt = media_type(&headers);
    let cloud = match mt.as_str() {
        "application/x-npy" => npy::read(&bytes)
            .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))
            .and_then(|a| {
                PointCloud::from_npy(a)
                    .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))
            })?,
        "application/x-pcd" => PointCloud::from_pcd(&bytes)
            .map_err(|e| ApiError::unprocessable("invalid_scan", e.to_string()))?,
        other => {
            return Err(ApiError::unsupported_media(format!(
                "LiDAR scans are application/x-npy or application/x-pcd, not `{other}`"
            )));
        }
    };
    let frame = FrameMeta {
        bytes: bytes.len() as u64,
        media_type: mt,
        dtype: None,
        shape: vec![cloud.points.len(), 3],
    };
    drop(bytes);
    let cfg = session.config.lidar.clone();
    let outcome = run_dsp(&s, move || lidar::detect(&cloud, &cfg)).await?;
    let xy = match &outcome {
        LidarOutcome::Found(d) => Some([d.x_m, d.y_m]),
        LidarOutcome::NotFound(_) => None,
    };
    record(&s, id, Sensor::Lidar, &q, xy, &outcome, frame, key).await
}

/// One sensor's aggregate at a position.
#[derive(Debug, Clone, Serialize)]
pub struct SideAggregate {
    /// Per-axis median of the found detections (robust to a stray frame).
    pub x_m: f64,
    pub y_m: f64,
    pub found: usize,
    pub frames: usize,
    /// Standard deviation of the found detections (m).
    pub spread_m: [f64; 2],
}

#[derive(Debug, Clone, Serialize)]
pub struct Correspondence {
    pub position: i64,
    pub radar: Option<SideAggregate>,
    pub lidar: Option<SideAggregate>,
    pub excluded: bool,
}

fn aggregate(records: &[&DetectionRecord]) -> Option<SideAggregate> {
    let pts: Vec<[f64; 2]> = records.iter().filter_map(|r| r.xy_m).collect();
    if pts.is_empty() {
        return None;
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let n = pts.len() as f64;
    let std = |k: usize| {
        let m = pts.iter().map(|p| p[k]).sum::<f64>() / n;
        (pts.iter().map(|p| (p[k] - m).powi(2)).sum::<f64>() / n).sqrt()
    };
    Some(SideAggregate {
        x_m: median(pts.iter().map(|p| p[0]).collect()),
        y_m: median(pts.iter().map(|p| p[1]).collect()),
        found: pts.len(),
        frames: records.len(),
        spread_m: [std(0), std(1)],
    })
}

/// Correspondences by position from the explicit `position` of each upload, overrides applied.
pub async fn correspondences(store: &dyn Store, id: &str) -> Result<Vec<Correspondence>, ApiError> {
    let detections = store.list_detections(id).await?;
    let overrides: BTreeMap<i64, Override> = store.list_overrides(id).await?.into_iter().collect();
    let mut by_pos: BTreeMap<i64, (Vec<&DetectionRecord>, Vec<&DetectionRecord>)> = BTreeMap::new();
    for d in &detections {
        if let Some(p) = d.position {
            let e = by_pos.entry(p).or_default();
            match d.sensor {
                Sensor::Radar => e.0.push(d),
                Sensor::Lidar => e.1.push(d),
            }
        }
    }
    Ok(by_pos
        .into_iter()
        .filter(|(p, _)| overrides.get(p) != Some(&Override::Dropped))
        .map(|(p, (r, l))| Correspondence {
            position: p,
            radar: aggregate(&r),
            lidar: aggregate(&l),
            excluded: overrides.get(&p) == Some(&Override::Excluded),
        })
        .collect())
}

async fn list_correspondences(
    State(s): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Vec<Correspondence>>, ApiError> {
    Ok(Json(correspondences(s.store.as_ref(), &id).await?))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PatchCorrespondence {
    excluded: bool,
}

async fn patch_correspondence(
    State(s): State<AppState>,
    Path((id, k)): Path<(String, i64)>,
    body: Result<Json<PatchCorrespondence>, JsonRejection>,
) -> Result<Json<Correspondence>, ApiError> {
    let req = json_body(body)?;
    let current = correspondences(s.store.as_ref(), &id).await?;
    if !current.iter().any(|c| c.position == k) {
        return Err(ApiError::not_found(format!(
            "no correspondence at position {k}"
        )));
    }
    s.store
        .set_override(&id, k, req.excluded.then_some(Override::Excluded))
        .await?;
    let updated = correspondences(s.store.as_ref(), &id).await?;
    updated
        .into_iter()
        .find(|c| c.position == k)
        .map(Json)
        .ok_or_else(|| ApiError::internal("correspondence vanished"))
}

async fn drop_correspondence(
    State(s): State<AppState>,
    Path((id, k)): Path<(String, i64)>,
) -> Result<StatusCode, ApiError> {
    let current = correspondences(s.store.as_ref(), &id).await?;
    if !current.iter().any(|c| c.position == k) {
        return Err(ApiError::not_found(format!(
            "no correspondence at position {k}"
        )));
    }
    s.store
        .set_override(&id, k, Some(Override::Dropped))
        .await?;
    Ok(StatusCode::NO_CONTENT)
}

async fn solve(
    State(s): State<AppState>,
    Path(id): Path<String>,
    body: Result<Json<serde_json::Value>, JsonRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let session = s.store.get_session(&id).await?;
    let overlay = json_body(body)?;
    let mut opts = serde_json::to_value(&session.config.solver)
        .map_err(|e| ApiError::internal(e.to_string()))?;
    match overlay {
        serde_json::Value::Object(m) => {
            for (k, v) in m {
                opts[k] = v;
            }
        }
        serde_json::Value::Null => {}
        _ => {
            return Err(ApiError::unprocessable(
                "invalid_body",
                "solve options must be a JSON object",
            ));
        }
    }
    let opts: SolveOptions = serde_json::from_value(opts)
        .map_err(|e| ApiError::unprocessable("invalid_body", e.to_string()))?;
    let corr = correspondences(s.store.as_ref(), &id).await?;
    let used: Vec<&Correspondence> = corr
        .iter()
        .filter(|c| !c.excluded && c.radar.is_some() && c.lidar.is_some())
        .collect();
    let pairs: Vec<Pair> = used
        .iter()
        .map(|c| {
            let (r, l) = (
                c.radar.as_ref().expect("filtered"),
                c.lidar.as_ref().expect("filtered"),
            );
            Pair {
                radar: [r.x_m, r.y_m],
                lidar: [l.x_m, l.y_m],
            }
        })
        .collect();
    let solution = calib::solve(&pairs, &opts)
        .map_err(|e| ApiError::unprocessable("degenerate_pairs", e.to_string()))?;
    let mut value =
        serde_json::to_value(&solution).map_err(|e| ApiError::internal(e.to_string()))?;
    value["positions"] = serde_json::json!(used.iter().map(|c| c.position).collect::<Vec<_>>());
    let record = s.store.add_solution(&id, value).await?;
    let mut out = record.solution;
    out["solution_id"] = serde_json::json!(record.id);
    out["created_at_s"] = serde_json::json!(record.created_at_s);
    Ok(Json(out))
}
